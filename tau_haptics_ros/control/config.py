"""Controller configuration: the ROS parameter files, read the same way offline and in nodes.

The parameter files (config/lqr.yaml, config/pid.yaml: the paper's designs;
config/lqr_realistic.yaml and config/pid_realistic.yaml for the device with encoder counts
and a torque delay; config/lqr_workspace.yaml and config/pid_workspace.yaml: stiffer designs
with a reference trajectory, for walls anywhere in the workspace) hold one node's
``ros__parameters``; nested keys become dotted parameter names
(``lqr.position_weight``), as in ROS 2.

The parameters of the sampled-data designs (see control/lqr.py, estimator.py, sampled.py):

``delay_samples`` (int, 0..10, default 0)
    The device's measurement-to-torque delay in control periods that the design accounts
    for: the LQR takes the torques in flight as states, and every design (LQR, PIDs) is
    refused if its sampled closed loop is unstable at this delay. 0 with
    ``lqr.estimator: none`` is the paper's ideal design.
``encoder_resolution`` (rad at the joint, default 2 pi / (4096 * 80))
    One encoder count; the Kalman filter's measurement noise variance is its square / 12.
``integral_in_counts`` (bool, default false)
    The integral action (LQR and PIDs) rests while the joint reads a count next to the
    set-point (within half a count of ``encoder_resolution``) and integrates the measured
    error beyond (:meth:`~.base.Controller.integral_error`): on an encoder a set-point
    between two counts otherwise winds the integral up until the joint dithers between them
    (the torque noise at rest); false is the paper's law.
``lqr.estimator`` ('none' | 'kalman', default 'none')
    'none' feeds back the measured q and the reported qd; 'kalman' a steady-state Kalman
    estimate from the positions alone (the reported velocity is never used).
``lqr.process_noise`` (N m, default 0.1)
    Kalman: standard deviation of the white input-disturbance torque per period.
``lqr.disturbance_noise`` (N m, default 0)
    Kalman: standard deviation of the per-period change of a constant-disturbance torque
    state, estimated and cancelled; 0 leaves the state out.
``lqr.reference_headroom``, ``pid.reference_headroom`` (0..1, default 0)
    The fraction of the motors' torque headroom a set-point change may use to accelerate
    the reference trajectory the controller regulates to (control/trajectory.py); 0 is the
    paper's law, the set-point as it is.
``lqr.tcp_weight`` (>= 0, default 0), ``lqr.tcp_length`` (m/rad, default 1)
    The TCP's deviation weighed beside the joints' in the position and integral weights,
    through its Jacobian at the operating point, a translation of l theta weighing as a
    rotation of theta (control/lqr.py); 0 is the paper's, the joints alone.

The impedance wall (``controller: impedance``, control/impedance.py; config/impedance.yaml),
the conventional force-rendered baseline, designed on nothing (no linear model):

``impedance.stiffness`` (N/m, default 300), ``impedance.damping`` (N s/m, default 0)
    K and B of the force n (K d + B d') pushing the TCP out of the wall's half-space (d the
    penetration along the set-point pose's z axis n), zero on the free side, through the TCP
    Jacobian's transpose, with gravity compensation at the measured configuration. 300 N/m
    lies under TAU's sampled-data bound at 1 kHz, 2 b_n / T = 332 N/m for its damping along
    z (``python -m tau_haptics_ros compare``).

And of the gains over the workspace (control/schedule.py):

``gain_schedule`` (path, read-only in the node, default '': none)
    A :class:`~tau_haptics_ros.control.schedule.GainSchedule` file
    (``python -m tau_haptics_ros schedule --out FILE``). The LQR then gives every new wall
    set-point K interpolated at its pose at once, without waiting for a linear model. The
    file is refused at start-up unless it was built for this URDF's text and these design
    parameters (its key, :func:`~tau_haptics_ros.control.schedule.schedule_key`); PIDs, or
    an LQR with delay states or an estimator, refuse any schedule.

And of the wall's shape (control/wall.py; LQR and PIDs):

``wall_mode`` ('point' | 'plane', default 'point')
    'point': the TCP held at the set-point's pose (the paper's). 'plane': the set-point's
    position and z axis (the outward normal) are a plane; on its free side a proxy, a
    mass-damper (``wall.proxy_mass`` kg, ``wall.proxy_damping`` N s/m) driven by the user's
    force estimated from the model and the motion (a disturbance observer,
    ``wall.observer_hz``, ``wall.friction_compensation``), is followed by position control;
    at the plane the proxy stops (an impact braked within the motors' headroom) and is
    held, slides along it (``wall.friction``), and lets go when the user pulls by more than
    ``wall.release_force`` N (a new contact counts after ``wall.rearm_distance`` m off).
    ``wall.orientation`` 'hold' | 'free' (``wall.proxy_inertia``, ``wall.proxy_rot_damping``).
"""

import math

import yaml

from .base import ControllerError
from .estimator import KalmanSettings
from .impedance import ImpedanceController, ImpedanceGains
from .lqr import LqrController, LqrWeights
from .pid import PidController, PidTargets
from .sampled import ENCODER_RESOLUTION
from .wall import ORIENTATIONS, WALL_MODES

__all__ = ['DEFAULTS', 'RANGES', 'DESCRIPTIONS', 'READ_ONLY', 'ESTIMATORS', 'load_params',
           'flatten', 'validate_params', 'build_controller', 'lqr_weights', 'pid_targets',
           'kalman_settings', 'impedance_gains', 'CONTROLLERS']

#: Accepted values of ``controller``.
CONTROLLERS = ('lqr', 'pid', 'impedance')
#: Accepted values of ``lqr.estimator``.
ESTIMATORS = ('none', 'kalman')

#: Every parameter of the wall controller with its default (SI units).
DEFAULTS = {
    'controller': 'lqr',
    'urdf': '',
    'joint_names': ['chain1_azimuth', 'chain1_elevation', 'chain2_azimuth',
                    'chain2_elevation', 'chain3_azimuth', 'chain3_elevation'],
    'period': 0.001,
    'torque_limit': 2.0,
    'world_frame': 'world',
    'delay_samples': 0,
    'encoder_resolution': ENCODER_RESOLUTION,
    'integral_in_counts': False,
    'lqr.position_weight': 1.0e8,
    'lqr.velocity_weight': 1.0e4,
    'lqr.integral_weight': 1.0e12,
    'lqr.effort_weight': 1.0,
    'lqr.setpoint_weight': 0.0,
    'lqr.reference_headroom': 0.0,
    'lqr.tcp_weight': 0.0,
    'lqr.tcp_length': 1.0,
    'lqr.discrete': True,
    'lqr.estimator': 'none',
    'lqr.process_noise': 0.1,
    'lqr.disturbance_noise': 0.0,
    'pid.natural_frequency': 100.0,
    'pid.damping': 0.78,
    'pid.pole_ratio': 1.1,
    'pid.setpoint_weight_b': 0.0,
    'pid.setpoint_weight_c': 0.0,
    'pid.derivative_filter_n': 20.0,
    'pid.tracking_ratio': 1.0,
    'pid.reference_headroom': 0.0,
    'impedance.stiffness': 300.0,
    'impedance.damping': 0.0,
    'state_timeout': 0.05,
    'setpoint_speed': 0.2,
    'workspace.half_side': 0.0,      # m; 0: the URDF's <workspace> (may only narrow it)
    'workspace.half_angle': 0.0,     # rad; 0: the URDF's
    'loss.deviation': 1e-3,
    'loss.deviation_time': 0.0,      # s; 0: the wall's own (point 0.05; plane, impedance 0.1)
    'loss.saturation_time': 0.0,     # s; 0: the wall's own (point 0.02; plane, impedance 0.1)
    'loss.settle_time': 0.1,
    'fault.hold_time': 1.0,
    'fault.ramp_time': 1.0,
    'gain_schedule': '',             # path of a GainSchedule file; '': none
    'wall_mode': 'point',            # 'point': the TCP held at the set-point; 'plane'
    'wall.proxy_mass': 0.5,          # kg: apparent mass of the free side (plane)
    'wall.proxy_damping': 10.0,      # N s/m: apparent damping of the free side
    'wall.orientation': 'hold',      # 'hold' | 'free': the proxy's orientation
    'wall.proxy_inertia': 1e-3,      # kg m^2 (free orientation)
    'wall.proxy_rot_damping': 0.05,  # N m s/rad (free orientation)
    'wall.release_force': 0.5,       # N: pulling away by more releases the contact
    'wall.rearm_distance': 2e-4,     # m: off the plane before a new engagement counts
    'wall.friction': 0.0,            # Coulomb coefficient of the sliding (0: frictionless)
    'wall.observer_hz': 100.0,       # Hz: the force observer's low-pass
    'wall.friction_compensation': False,  # the URDF's motor friction off the estimate
}

#: Parameters fixed at start-up (read-only in the node).
READ_ONLY = ('urdf', 'gain_schedule')

#: What each parameter is, with its unit (SI), as the node's parameter descriptions give it
#: (``ros2 param describe``); ranges come from :data:`RANGES`, enumerations from the text.
DESCRIPTIONS = {
    'controller': "the control law: 'lqr' (the centralised LQR with integral action, the "
                  "paper's MIMO design), 'pid' (six independent 2-DOF PIDs, its SISO one) or "
                  "'impedance' (the conventional force-rendered wall, the baseline: "
                  "impedance.*)",
    'urdf': 'URDF with loop closures; empty: the installed urdf/tau.urdf',
    'joint_names': "the actuated joints in command order (the URDF's actuated joints, in "
                   "its order); effort_controller/commands carries one torque per name",
    'period': 's: control period, one command per JointState (the design is sampled at it)',
    'torque_limit': "N m: every command is clipped to +/- this on every joint; at most the "
                    "URDF's <limit effort> of each actuated joint",
    'world_frame': 'frame_id accepted on wall_setpoint (an empty frame_id is accepted too)',
    'delay_samples': "control periods of measurement-to-torque delay the design accounts for "
                     "(0: the paper's ideal device)",
    'encoder_resolution': "rad at the joint: one encoder count (the Kalman filter's "
                          "measurement noise and integral_in_counts' dead zone)",
    'integral_in_counts': ('true: the integral action rests while the joint reads a count '
                           'next to the set-point (within half of encoder_resolution, rad), '
                           'so the loop comes to rest between two counts instead of '
                           "dithering; false: the paper's law"),
    'lqr.position_weight': '1/rad^2: LQR weight Q on the joint position error q - r',
    'lqr.velocity_weight': 's^2/rad^2: LQR weight Q on the joint velocity',
    'lqr.integral_weight': '1/(rad s)^2: LQR weight Q on the integral of r - q',
    'lqr.effort_weight': '1/(N m)^2: LQR weight R = effort_weight I on the torques (> 0)',
    'lqr.setpoint_weight': "b (0..1): the set-point's share in the proportional term; 0: a "
                           "step reaches q through the integrator only (the paper's)",
    'lqr.reference_headroom': "fraction (0..1) of each motor's torque headroom a set-point "
                              "change may use to accelerate the reference trajectory; 0: "
                              "the set-point as it is (the paper's law)",
    'lqr.tcp_weight': "beta: position and integral weights times (I + beta Jl^T Jl), Jl the "
                      "TCP Jacobian at the operating point; 0: the joints alone (the paper's)",
    'lqr.tcp_length': "m/rad: in the TCP term a translation of l theta weighs as a rotation "
                      "of theta (1: Table II's 1 mm against 1 mrad)",
    'lqr.discrete': 'true: designed on the zero-order-hold model at period; false: '
                    'continuous-time design',
    'lqr.estimator': "'none' (feed back the measured q and the reported qd) or 'kalman' (a "
                     "steady-state Kalman estimate from the positions alone)",
    'lqr.process_noise': 'N m: Kalman, standard deviation of the white input-disturbance '
                         'torque per period',
    'lqr.disturbance_noise': 'N m: Kalman, standard deviation of the per-period change of a '
                             'constant-disturbance torque state; 0: no such state',
    'pid.natural_frequency': 'rad/s: closed-loop natural frequency of each joint (the '
                             "paper's 100)",
    'pid.damping': "closed-loop damping ratio of each joint (the paper's 0.78)",
    'pid.pole_ratio': "the third closed-loop pole at -pole_ratio * natural_frequency (the "
                      "paper's 1.1)",
    'pid.setpoint_weight_b': "b (0..1): proportional set-point weight (the paper's 0)",
    'pid.setpoint_weight_c': "c (0..1): derivative set-point weight (the paper's 0)",
    'pid.derivative_filter_n': 'N: the derivative gain limited to N Kp (filter pole at N / Td)',
    'pid.tracking_ratio': 'anti-windup tracking time Tt = tracking_ratio * sqrt(Ti Td)',
    'pid.reference_headroom': "fraction (0..1) of each joint's own motor headroom a set-point "
                              "change may use to accelerate the reference trajectory; 0: "
                              "the set-point as it is (the paper's law)",
    'impedance.stiffness': 'N/m: K, the wall force per metre of penetration along the '
                           "set-point pose's z axis (controller: impedance)",
    'impedance.damping': 'N s/m: B, the wall force per m/s of penetration rate, only while '
                         'penetrating and never pulling (controller: impedance)',
    'state_timeout': 's (steady clock) without a trusted joint state before the safe torque '
                     '(gravity holding only)',
    'setpoint_speed': 'rad/s: a new set-point is approached at this speed (fastest joint)',
    'workspace.half_side': "m: set-points accepted within this box around the TCP's home, "
                           "per axis; 0: the URDF's <workspace>, which a value may only narrow",
    'workspace.half_angle': "rad: and within this angle per roll-pitch-yaw angle; 0: the "
                            "URDF's, which a value may only narrow",
    'loss.deviation': 'rad: a joint further than this from its set-point (for '
                      'loss.deviation_time) is a loss of the wall',
    'loss.deviation_time': ("s: how long a joint may stay beyond loss.deviation; 0: the "
                            "wall's own, 0.05 s for a point wall and 0.1 s for a plane wall "
                            "or the impedance wall (their impacts lag by about 1 mrad for "
                            "tens of ms)"),
    'loss.saturation_time': ("s: how long a torque may stay at torque_limit before a loss; 0: "
                             "the wall's own, 0.02 s for a point wall and 0.1 s for a plane "
                             "wall or the impedance wall (braking an impact at 50 mm/s holds "
                             "the motors' limit for tens of ms)"),
    'loss.settle_time': 's after a take-over or an approach before losses are looked for',
    'fault.hold_time': 's: after a loss, the gravity torque held before the ramp down',
    'fault.ramp_time': 's: then the torque ramped down to zero over this time',
    'gain_schedule': ("path of a gain schedule file (python -m tau_haptics_ros schedule); "
                      "empty: none. The LQR takes K interpolated at each new set-point from "
                      "it at once; refused at start-up if built for another URDF or other "
                      "design parameters"),
    'wall_mode': ("'point' (the TCP held at the wall set-point's pose) or 'plane' (the "
                  "set-point's position and z axis, the outward normal, define a plane: on "
                  "its free side the device follows the user, at it position control holds "
                  "the contact; control/wall.py)"),
    'wall.proxy_mass': 'kg: plane wall, the apparent mass of the free side (the proxy)',
    'wall.proxy_damping': 'N s/m: plane wall, the apparent damping of the free side',
    'wall.orientation': ("plane wall: 'hold' (the TCP's orientation at take-over held) or "
                         "'free' (driven by the estimated moment)"),
    'wall.proxy_inertia': 'kg m^2: plane wall, the proxy\'s inertia (free orientation)',
    'wall.proxy_rot_damping': ('N m s/rad: plane wall, the proxy\'s rotational damping (free '
                               'orientation)'),
    'wall.release_force': ('N: plane wall, the contact ends when the estimated force pulls '
                           'away from the plane by more'),
    'wall.rearm_distance': ('m: plane wall, the proxy leaves the plane by this before a new '
                            'engagement is counted (hysteresis)'),
    'wall.friction': ('plane wall, Coulomb coefficient of the virtual sliding friction (0: '
                      'frictionless)'),
    'wall.observer_hz': ("Hz: plane wall, cut-off of the force observer's low-pass (the "
                         "user's force estimated from the model and the motion)"),
    'wall.friction_compensation': ("plane wall: true takes the URDF's motor Coulomb friction "
                                   "off the force estimate (a device with friction)"),
}

#: Accepted closed ranges of the numeric parameters (SI units), checked by
#: :func:`validate_params` and declared as ROS parameter ranges by the node.
RANGES = {
    'period': (1e-4, 0.1),
    'torque_limit': (1e-3, 50.0),
    'delay_samples': (0, 10),
    'encoder_resolution': (1e-9, 0.1),
    'lqr.position_weight': (0.0, 1e20),
    'lqr.velocity_weight': (0.0, 1e20),
    'lqr.integral_weight': (0.0, 1e20),
    'lqr.effort_weight': (1e-12, 1e20),
    'lqr.setpoint_weight': (0.0, 1.0),
    'lqr.reference_headroom': (0.0, 1.0),
    'lqr.tcp_weight': (0.0, 1e6),
    'lqr.tcp_length': (1e-6, 1e6),
    'lqr.process_noise': (1e-9, 1e3),
    'lqr.disturbance_noise': (0.0, 1e3),
    'pid.natural_frequency': (1.0, 1000.0),
    'pid.damping': (0.1, 2.0),
    'pid.pole_ratio': (0.1, 10.0),
    'pid.setpoint_weight_b': (0.0, 1.0),
    'pid.setpoint_weight_c': (0.0, 1.0),
    'pid.derivative_filter_n': (1.0, 1000.0),
    'pid.tracking_ratio': (0.01, 100.0),
    'pid.reference_headroom': (0.0, 1.0),
    'impedance.stiffness': (1.0, 1e7),
    'impedance.damping': (0.0, 1e4),
    'state_timeout': (1e-3, 10.0),
    'setpoint_speed': (1e-3, 10.0),
    'workspace.half_side': (0.0, 0.2),
    'workspace.half_angle': (0.0, 1.5707963267948966),
    'loss.deviation': (1e-6, 1.0),
    'loss.deviation_time': (0.0, 10.0),
    'loss.saturation_time': (0.0, 10.0),
    'loss.settle_time': (0.0, 10.0),
    'fault.hold_time': (0.0, 60.0),
    'fault.ramp_time': (0.0, 60.0),
    'wall.proxy_mass': (0.01, 100.0),
    'wall.proxy_damping': (0.0, 1e4),
    'wall.proxy_inertia': (1e-6, 1.0),
    'wall.proxy_rot_damping': (0.0, 100.0),
    'wall.release_force': (0.0, 100.0),
    'wall.rearm_distance': (0.0, 0.01),
    'wall.friction': (0.0, 10.0),
    'wall.observer_hz': (0.1, 1000.0),
}

_UNITS = {
    'period': 's', 'torque_limit': 'N m', 'delay_samples': 'control periods',
    'encoder_resolution': 'rad', 'lqr.process_noise': 'N m', 'lqr.disturbance_noise': 'N m',
    'lqr.position_weight': '1/rad^2',
    'lqr.velocity_weight': 's^2/rad^2', 'lqr.integral_weight': '1/(rad s)^2',
    'lqr.effort_weight': '1/(N m)^2 (R = effort_weight I must be positive definite)',
    'lqr.reference_headroom': "fraction of each motor's torque headroom a set-point change "
                              "may use (0: no reference trajectory, the paper's law)",
    'lqr.tcp_weight': "beta: the position and integral weights times (I + beta Jl^T Jl), Jl "
                      "the TCP Jacobian at the operating point, translations over "
                      "lqr.tcp_length (0: the joints alone, the paper's)",
    'lqr.tcp_length': "m/rad: in the TCP term a translation of l theta weighs as a rotation "
                      "of theta (1: Table II's 1 mm against 1 mrad)",
    'pid.reference_headroom': "fraction of each joint's own motor headroom a set-point "
                              "change may use (0: no reference trajectory, the paper's law)",
    'impedance.stiffness': 'N/m (the wall stiffness K)',
    'impedance.damping': 'N s/m (the wall damping B)',
    'pid.natural_frequency': 'rad/s', 'state_timeout': 's', 'setpoint_speed': 'rad/s',
    'workspace.half_side': "m (0: the URDF's <workspace>)",
    'workspace.half_angle': "rad (0: the URDF's <workspace>)", 'loss.deviation': 'rad',
    'loss.deviation_time': 's', 'loss.saturation_time': 's', 'loss.settle_time': 's',
    'fault.hold_time': 's',
    'fault.ramp_time': 's',
    'wall.proxy_mass': 'kg', 'wall.proxy_damping': 'N s/m', 'wall.proxy_inertia': 'kg m^2',
    'wall.proxy_rot_damping': 'N m s/rad', 'wall.release_force': 'N',
    'wall.rearm_distance': 'm', 'wall.friction': '(Coulomb coefficient)',
    'wall.observer_hz': 'Hz',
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
    if out['controller'] not in CONTROLLERS:
        raise ControllerError(f"controller: {out['controller']!r}, expected "
                              f"{', '.join(repr(c) for c in CONTROLLERS)}")
    if out['wall_mode'] not in WALL_MODES:
        raise ControllerError(f"wall_mode: {out['wall_mode']!r}, expected one of "
                              f"{', '.join(repr(m) for m in WALL_MODES)}")
    if out['controller'] == 'impedance' and out['wall_mode'] != 'point':
        raise ControllerError(f"wall_mode: {out['wall_mode']!r} with controller 'impedance', "
                              f"expected 'point' (the impedance wall is a plane of its own: "
                              f"the set-point's position and z axis)")
    if out['wall.orientation'] not in ORIENTATIONS:
        raise ControllerError(f"wall.orientation: {out['wall.orientation']!r}, expected one "
                              f"of {', '.join(repr(m) for m in ORIENTATIONS)}")
    if not isinstance(out['wall.friction_compensation'], bool):
        raise ControllerError(f"wall.friction_compensation: "
                              f"{out['wall.friction_compensation']!r}, expected true or false")
    if out['lqr.estimator'] not in ESTIMATORS:
        raise ControllerError(f"lqr.estimator: {out['lqr.estimator']!r}, expected one of "
                              f"{', '.join(repr(e) for e in ESTIMATORS)}")
    delay = out['delay_samples']
    if isinstance(delay, bool) or not isinstance(delay, int):
        lo, hi = RANGES['delay_samples']
        raise ControllerError(f'delay_samples: {delay!r} is not a whole number, expected '
                              f'{lo}..{hi} control periods')
    if not isinstance(out['integral_in_counts'], bool):
        raise ControllerError(f"integral_in_counts: {out['integral_in_counts']!r}, expected "
                              f"true or false")
    for name in READ_ONLY:
        if not isinstance(out[name], str):
            raise ControllerError(f'{name}: {out[name]!r} is not a path (a string; empty: '
                                  f'none)')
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
                      discrete=bool(params['lqr.discrete']),
                      reference_headroom=float(params['lqr.reference_headroom']),
                      tcp_weight=float(params['lqr.tcp_weight']),
                      tcp_length=float(params['lqr.tcp_length']))


def pid_targets(params):
    """Build the PID design targets from flat parameters."""
    return PidTargets(natural_frequency=float(params['pid.natural_frequency']),
                      damping=float(params['pid.damping']),
                      pole_ratio=float(params['pid.pole_ratio']),
                      b=float(params['pid.setpoint_weight_b']),
                      c=float(params['pid.setpoint_weight_c']),
                      filter_n=float(params['pid.derivative_filter_n']),
                      tracking_ratio=float(params['pid.tracking_ratio']),
                      reference_headroom=float(params['pid.reference_headroom']))


def kalman_settings(params):
    """Build the Kalman filter's noise model from flat parameters (None: no estimator)."""
    if params['lqr.estimator'] == 'none':
        return None
    return KalmanSettings(encoder_resolution=float(params['encoder_resolution']),
                          process_noise=float(params['lqr.process_noise']),
                          disturbance_noise=float(params['lqr.disturbance_noise']))


def impedance_gains(params):
    """Build the impedance wall's K (N/m) and B (N s/m) from flat parameters."""
    return ImpedanceGains(stiffness=float(params['impedance.stiffness']),
                          damping=float(params['impedance.damping']))


def build_controller(params, model=None, anti_windup=True, mech=None):
    """Make the controller the parameters describe; design it on ``model`` if given.

    The impedance wall needs no model (``model`` is only checked against its joints) but
    the mechanism its law computes the TCP on: ``mech``, else it comes unbound
    (:meth:`~tau_haptics_ros.control.impedance.ImpedanceController.bind`).

    Raises
    ------
    ControllerError
        A parameter is invalid, or (with ``model``) the design fails or is unstable at
        ``delay_samples`` (see :mod:`tau_haptics_ros.control.sampled`).
    """
    params = validate_params(params)
    kind = params['controller']
    period = float(params['period'])
    limit = float(params['torque_limit'])
    names = list(params['joint_names'])
    delay = int(params['delay_samples'])
    if kind == 'lqr':
        controller = LqrController(names, period, limit, lqr_weights(params), model,
                                   anti_windup, delay_samples=delay,
                                   estimator=kalman_settings(params))
    elif kind == 'impedance':
        controller = ImpedanceController(names, period, limit, impedance_gains(params), mech)
        if model is not None:
            controller.check_model(model)
    else:
        controller = PidController(names, period, limit, pid_targets(params), model,
                                   anti_windup, delay_samples=delay)
    if params['integral_in_counts']:
        controller.integral_quantum = float(params['encoder_resolution'])
    return controller
