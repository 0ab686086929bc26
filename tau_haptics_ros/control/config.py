"""Controller configuration: the ROS parameter files, read the same way offline and in nodes.

The parameter files (config/lqr.yaml, config/pid.yaml) hold one node's ``ros__parameters``;
nested keys become dotted parameter names (``lqr.position_weight``), as in ROS 2.
"""

import math

import yaml

from .base import ControllerError
from .lqr import LqrController, LqrWeights
from .pid import PidController, PidTargets

__all__ = ['DEFAULTS', 'load_params', 'flatten', 'build_controller', 'lqr_weights',
           'pid_targets']

#: Every parameter of the wall controller with its default (SI units).
DEFAULTS = {
    'controller': 'lqr',
    'urdf': '',
    'joint_names': ['chain1_azimuth', 'chain1_elevation', 'chain2_azimuth',
                    'chain2_elevation', 'chain3_azimuth', 'chain3_elevation'],
    'period': 0.001,
    'torque_limit': 2.0,
    'world_frame': 'world',
    'lqr.position_weight': 1.0e8,
    'lqr.velocity_weight': 1.0e4,
    'lqr.integral_weight': 1.0e12,
    'lqr.effort_weight': 1.0,
    'lqr.setpoint_weight': 0.0,
    'lqr.discrete': True,
    'pid.natural_frequency': 100.0,
    'pid.damping': 0.78,
    'pid.pole_ratio': 1.1,
    'pid.setpoint_weight_b': 0.0,
    'pid.setpoint_weight_c': 0.0,
    'pid.derivative_filter_n': 20.0,
    'pid.tracking_ratio': 1.0,
}


def flatten(tree, prefix=''):
    """Nested dict -> dotted keys, as ROS 2 names nested parameters."""
    out = {}
    for key, value in tree.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            out.update(flatten(value, name + '.'))
        else:
            out[name] = value
    return out


def load_params(path, node='wall_controller'):
    """Read a ROS 2 parameter file: the node's parameters over :data:`DEFAULTS`, flattened.

    Raises
    ------
    ControllerError
        The file has no ``<node>: ros__parameters:`` block or names unknown parameters.
    """
    with open(path, encoding='utf-8') as f:
        data = yaml.safe_load(f) or {}
    block = data.get(node, data.get(f'/{node}', {}))
    if not isinstance(block, dict) or 'ros__parameters' not in block:
        raise ControllerError(f'{path}: no "{node}: ros__parameters:" block')
    params = flatten(block['ros__parameters'])
    unknown = sorted(set(params) - set(DEFAULTS))
    if unknown:
        raise ControllerError(f'{path}: unknown parameters {unknown}; known: {sorted(DEFAULTS)}')
    return {**DEFAULTS, **params}


def lqr_weights(params):
    """Build the LQR weights from flat parameters."""
    return LqrWeights(position=float(params['lqr.position_weight']),
                      velocity=float(params['lqr.velocity_weight']),
                      integral=float(params['lqr.integral_weight']),
                      effort=float(params['lqr.effort_weight']),
                      setpoint_weight=float(params['lqr.setpoint_weight']),
                      discrete=bool(params['lqr.discrete']))


def pid_targets(params):
    """Build the PID design targets from flat parameters."""
    return PidTargets(natural_frequency=float(params['pid.natural_frequency']),
                      damping=float(params['pid.damping']),
                      pole_ratio=float(params['pid.pole_ratio']),
                      b=float(params['pid.setpoint_weight_b']),
                      c=float(params['pid.setpoint_weight_c']),
                      filter_n=float(params['pid.derivative_filter_n']),
                      tracking_ratio=float(params['pid.tracking_ratio']))


def build_controller(params, model=None, anti_windup=True):
    """Make the controller the parameters describe; design it on ``model`` if given."""
    kind = params['controller']
    period = float(params['period'])
    limit = float(params['torque_limit'])
    if not (math.isfinite(limit) and limit > 0):
        raise ControllerError(f'torque_limit: expected a positive torque in N m, got {limit!r}')
    names = list(params['joint_names'])
    if kind == 'lqr':
        return LqrController(names, period, limit, lqr_weights(params), model, anti_windup)
    if kind == 'pid':
        return PidController(names, period, limit, pid_targets(params), model, anti_windup)
    raise ControllerError(f"controller: {kind!r}, expected 'lqr' or 'pid'")
