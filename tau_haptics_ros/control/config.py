"""Controller configuration: the ROS parameter files, read the same way offline and in nodes.

The parameter files (config/lqr.yaml, config/pid.yaml) hold one node's ``ros__parameters``;
nested keys become dotted parameter names (``lqr.position_weight``), as in ROS 2.
"""

import math

import yaml

from .base import ControllerError
from .lqr import LqrController, LqrWeights
from .pid import PidController, PidTargets

__all__ = ['DEFAULTS', 'RANGES', 'load_params', 'flatten', 'validate_params',
           'build_controller', 'lqr_weights', 'pid_targets']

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
    'state_timeout': 0.05,
    'setpoint_speed': 0.2,
    'workspace.half_side': 0.025,
    'workspace.half_angle': 0.17453292519943295,
}

#: Accepted closed ranges of the numeric parameters (SI units), checked by
#: :func:`validate_params` and declared as ROS parameter ranges by the node.
RANGES = {
    'period': (1e-4, 0.1),
    'torque_limit': (1e-3, 50.0),
    'lqr.position_weight': (0.0, 1e20),
    'lqr.velocity_weight': (0.0, 1e20),
    'lqr.integral_weight': (0.0, 1e20),
    'lqr.effort_weight': (1e-12, 1e20),
    'lqr.setpoint_weight': (0.0, 1.0),
    'pid.natural_frequency': (1.0, 1000.0),
    'pid.damping': (0.1, 2.0),
    'pid.pole_ratio': (0.1, 10.0),
    'pid.setpoint_weight_b': (0.0, 1.0),
    'pid.setpoint_weight_c': (0.0, 1.0),
    'pid.derivative_filter_n': (1.0, 1000.0),
    'pid.tracking_ratio': (0.01, 100.0),
    'state_timeout': (1e-3, 10.0),
    'setpoint_speed': (1e-3, 10.0),
    'workspace.half_side': (1e-4, 0.2),
    'workspace.half_angle': (1e-4, 1.5707963267948966),
}

_UNITS = {
    'period': 's', 'torque_limit': 'N m', 'lqr.position_weight': '1/rad^2',
    'lqr.velocity_weight': 's^2/rad^2', 'lqr.integral_weight': '1/(rad s)^2',
    'lqr.effort_weight': '1/(N m)^2 (R = effort_weight I must be positive definite)',
    'pid.natural_frequency': 'rad/s', 'state_timeout': 's', 'setpoint_speed': 'rad/s',
    'workspace.half_side': 'm', 'workspace.half_angle': 'rad',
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
    for name, value in params.items():
        # PyYAML (YAML 1.1) reads 1.0e8 as a string; ROS 2's parser reads it as a double
        if isinstance(DEFAULTS.get(name), float) and isinstance(value, str):
            try:
                params[name] = float(value)
            except ValueError:
                pass
    unknown = sorted(set(params) - set(DEFAULTS))
    if unknown:
        raise ControllerError(f'{path}: unknown parameters {unknown}; known: {sorted(DEFAULTS)}')
    return {**DEFAULTS, **params}


def validate_params(params):
    """Check every controller parameter; return a complete copy (defaults filled in).

    Raises
    ------
    ControllerError
        An unknown parameter, a value of the wrong type or outside :data:`RANGES`, or an
        unknown controller name; the message names the parameter, the value and what is
        expected.
    """
    unknown = sorted(set(params) - set(DEFAULTS))
    if unknown:
        raise ControllerError(f'unknown parameters {unknown}; known: {sorted(DEFAULTS)}')
    out = {**DEFAULTS, **params}
    if out['controller'] not in ('lqr', 'pid'):
        raise ControllerError(f"controller: {out['controller']!r}, expected 'lqr' or 'pid'")
    names = out['joint_names']
    if (isinstance(names, str) or not all(isinstance(n, str) and n for n in names)
            or len(set(names)) != len(names) or not names):
        raise ControllerError(f'joint_names: {names!r}, expected a list of distinct joint '
                              f'names')
    for name, (lo, hi) in RANGES.items():
        value = out[name]
        unit = _UNITS.get(name, '')
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ControllerError(f'{name}: {value!r} is not a number, expected {lo:g}..{hi:g} '
                                  f'{unit}'.rstrip())
        if not (math.isfinite(value) and lo <= value <= hi):
            raise ControllerError(f'{name}: {value!r} is outside the accepted range '
                                  f'{lo:g}..{hi:g} {unit}'.rstrip())
    return out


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
    params = validate_params(params)
    kind = params['controller']
    period = float(params['period'])
    limit = float(params['torque_limit'])
    names = list(params['joint_names'])
    if kind == 'lqr':
        return LqrController(names, period, limit, lqr_weights(params), model, anti_windup)
    return PidController(names, period, limit, pid_targets(params), model, anti_windup)
