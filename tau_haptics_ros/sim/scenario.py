"""The paper's experiment (Section V): a stiff wall at the TCP's home, pushed with 5 N.

The TCP starts at its home (TAU's: the origin), or at another pose of the mechanism's
workspace, at rest, in contact with the wall; a force along z steps from 0
to 5 N at 0.05 s, stays 0.25 s and returns to 0; 0.6 s are simulated. That is the ``ideal``
sensing (the paper's world). Under ``realistic`` sensing (``sim/sensing.py``'s preset:
encoder counts, the driver's velocity, one period of delay, friction, a torque DAC, the
user's hand) the controllers are the ones designed for it (``config/<kind>_realistic.yaml``)
and the same push starts at 0.3 s, after 0.3 s at rest in which the torque noise at rest is
measured. Any wrench (N, N m, at the TCP, world axes) can replace the push. The wall controller is
the same :class:`~tau_haptics_ros.control.loop.WallLoop` that runs in the ``wall_controller``
node, the device the same :class:`~tau_haptics_ros.sim.device.VirtualDevice` that runs in
``tau_sim``, so offline and ROS runs compute the same thing. Metrics are computed from a
record (arrays of samples), however it was obtained: offline here, or read from a bag.
"""

import numpy as np

from .. import dynamics, kinematics
from ..control.config import load_params
from ..control.loop import WallLoop
from ..control.requirements import (PUSH_END, PUSH_N, PUSH_START, PUSH_STOP,
                                    disturbance_metrics, step_checks, step_directions,
                                    step_tests)
from ..linear import linearize
from ..resources import config_path
from .closed_loop import run_device
from .device import SUBSTEPS, VirtualDevice, WrenchProfile
from .hand import held_handle_force
from .sensing import device_config

__all__ = ['PAPER_TABLE_III', 'PUSH', 'PUSH_REALISTIC', 'SENSING', 'paper_profile',
           'paper_setup', 'run_experiment', 'record_metrics', 'realism_metrics',
           'controller_file', 'sensing_name', 'push_of', 'push_wrench', 'step_compliance',
           'table_iii', 'format_table_iii', 'HOME_POSE', 'wall_configuration', 'params_for',
           'torque_floor']

#: The paper's disturbance: 5 N along z at the TCP from 0.05 s to 0.30 s; 0.6 s simulated.
PUSH = {'force_n': PUSH_N, 'start_s': PUSH_START, 'stop_s': PUSH_STOP, 'duration_s': PUSH_END,
        'axis': 2}
#: The same push under realistic sensing, after 0.3 s at rest (the rest noise's window).
PUSH_REALISTIC = {**PUSH, 'start_s': 0.3, 'stop_s': 0.55, 'duration_s': 0.85}
#: The sensing presets an experiment runs in (``sim/sensing.py``'s PRESETS).
SENSING = ('ideal', 'realistic')
HOME_POSE = np.zeros(6)
#: s after the start before the torque noise at rest is measured (the start's transient)
REST_FROM = 0.1


def sensing_name(sensing):
    """Return ``'ideal'`` or ``'realistic'`` for a preset name or a DeviceConfig.

    An ideal DeviceConfig is ``ideal``, any other ``realistic``; an unknown name is refused.
    """
    if not isinstance(sensing, str):
        return 'ideal' if sensing.is_ideal else 'realistic'
    if sensing not in SENSING:
        raise ValueError(f'sensing: {sensing!r}, expected one of {SENSING}')
    return sensing


def controller_file(kind, sensing='ideal'):
    """Return the parameter file name of a controller designed for ``sensing``.

    ``sensing`` is a preset name or a DeviceConfig (see :func:`sensing_name`).
    """
    sensing = sensing_name(sensing)
    return f'{kind}.yaml' if sensing == 'ideal' else f'{kind}_{sensing}.yaml'


def push_of(sensing='ideal', wrench=None):
    """Return the push (a dict like PUSH) of an experiment; ``wrench`` (6 values) replaces it.

    The push dict then holds ``wrench`` [fx, fy, fz, mx, my, mz] (N, N m, at the TCP, world
    axes) instead of ``force_n`` and ``axis``, acting over the same 0.25 s.
    """
    base = PUSH if sensing_name(sensing) == 'ideal' else PUSH_REALISTIC
    if wrench is None:
        return dict(base)
    w = np.asarray(wrench, dtype=float).reshape(-1)
    if w.shape != (6,) or not np.all(np.isfinite(w)) or not w.any():
        raise ValueError(f'wrench: expected 6 finite values fx fy fz (N) mx my mz (N m), not '
                         f'all zero, got {np.asarray(wrench).tolist()}')
    push = {k: v for k, v in base.items() if k not in ('force_n', 'axis')}
    push['wrench'] = w.tolist()
    return push


def push_wrench(push):
    """Return the wrench [fx, fy, fz, mx, my, mz] (N, N m) a push dict applies."""
    if 'wrench' in push:
        return np.asarray(push['wrench'], dtype=float)
    wrench = np.zeros(6)
    wrench[push['axis']] = push['force_n']
    return wrench


#: Table III of the paper: per joint, max deviation (1e-5 rad) and max torque (N m).
PAPER_TABLE_III = {
    'mimo_dev_1e5_rad': [26.93, 7.92, 27.02, 8.46, 2.15, 11.33],
    'siso_dev_1e5_rad': [34.63, 17.70, 34.89, 16.65, 3.98, 9.86],
    'mimo_torque_nm': [0.77, 0.35, 0.77, 0.12, 0.02, 1.05],
    'siso_torque_nm': [0.81, 0.39, 0.79, 0.15, 0.09, 1.23],
}


def paper_profile(push=None):
    """Return the WrenchProfile of the paper's push (or of another dict like PUSH)."""
    p = PUSH if push is None else push
    return WrenchProfile([p['start_s'], p['stop_s']], [push_wrench(p), np.zeros(6)])


def wall_configuration(mech, pose=None):
    """Return ``(pose, q_full)``: the wall's TCP pose (default the TCP's home) and its joints.

    Raises
    ------
    ValueError
        The pose lies outside the mechanism's workspace box.
    KinematicsError
        It is not reachable.
    """
    if pose is None:
        return mech.tcp_home.copy(), mech.q_home.copy()
    pose = mech.workspace.check(pose)
    return pose, kinematics.inverse_kinematics(mech, pose)


def paper_setup(mech, kind, params=None, model=None, push=None, substeps=SUBSTEPS,
                sensing='ideal', pose=None, schedule=None, engine='auto'):
    """Return the experiment's wall loop, holding the wall, and its device with the push.

    Arguments as :func:`run_experiment`; nothing has run yet. The device rests at the
    wall's pose (``pose``, default the TCP's home), where the LQR's default model is
    linearised. ``engine``: the device's physics engine (``VirtualDevice``).
    """
    if params is None:
        params = params_for(mech, kind, sensing)
    pose, q_full = wall_configuration(mech, pose)
    loop = WallLoop(mech, params)
    if kind == 'lqr' and schedule is not None:
        loop.set_schedule(schedule)          # K interpolated at the pose, no model
    elif kind == 'lqr':
        loop.set_model(linearize(mech, q_full) if model is None else model)
    loop.set_target_pose(pose)
    if push is None:
        push = push_of(sensing)
    return loop, VirtualDevice(mech, loop.controller.period, substeps, q0=q_full,
                               profile=paper_profile(push), config=device_config(sensing),
                               engine=engine)


def params_for(mech, kind, sensing='ideal', path=None):
    """Return a controller's flat parameters for ``mech``.

    From ``path``, else the installed ``config/<kind>[_realistic].yaml`` with what belongs
    to the mechanism taken from its URDF (a parameter file is written for one device): the
    actuated joints' names, the smallest of their torque limits where the URDF gives one,
    and the URDF's path. TAU's own file is returned as it is.
    """
    if path is not None:
        return load_params(path)
    params = load_params(config_path(controller_file(kind, sensing)))
    if list(params['joint_names']) == list(mech.actuated_joints):
        return params
    limits = mech.torque_limits[np.isfinite(mech.torque_limits)]
    params['joint_names'] = list(mech.actuated_joints)
    if limits.size:
        params['torque_limit'] = float(limits.min())
    params['urdf'] = str(mech.source)
    return params


def run_experiment(mech, kind, params=None, model=None, push=None, substeps=SUBSTEPS,
                   sensing='ideal', pose=None, schedule=None):
    """Run the paper's experiment offline for one controller; return its record.

    Parameters
    ----------
    kind : {'lqr', 'pid'}
    params : dict, optional
        Flat controller parameters (default: the installed ``config/<kind>.yaml``, or
        ``config/<kind>_realistic.yaml`` under realistic sensing).
    model : LinearModel, optional
        The LQR's design model (default: linearised at home, as the linearizer serves it).
    push : dict, optional
        Like PUSH (or :func:`push_of`'s, with a ``wrench``); default the sensing's push.
    sensing : {'ideal', 'realistic'} or DeviceConfig
        The device (``sim/sensing.py``); ideal reproduces the paper.
    pose : array_like, optional
        The wall's TCP pose [px, py, pz, alpha, beta, gamma] (m, rad), inside the
        mechanism's workspace; default the TCP's home. The device starts at rest there.
    schedule : GainSchedule, optional
        The LQR takes its gain interpolated at the pose (control/schedule.py) instead of a
        design on ``model``.
    """
    if push is None:
        push = push_of(sensing)
    loop, device = paper_setup(mech, kind, params, model, push, substeps, sensing, pose,
                               schedule)
    record = run_device(device, loop.command, push['duration_s'])
    record['setpoint'] = loop.setpoint.copy()
    record['joint_names'] = list(loop.controller.joint_names)
    record['push'] = dict(push)
    record['faults'] = [dict(f) for f in loop.faults]
    return record, loop


def record_metrics(record, force=PUSH['force_n'], axis=PUSH['axis'], torque_limit=2.0,
                   wrench=None):
    """Table III and Table II (disturbance part) numbers of a record (offline or a bag's).

    ``wrench`` (6 values, N and N m) replaces ``force`` along ``axis``: the stiffness is then
    along the force's direction and, for a moment, about its axis
    (``rotational_stiffness_nm_per_rad``).
    """
    return disturbance_metrics(record, force, axis, torque_limit, wrench)


def realism_metrics(record, loop, torque_limit=2.0):
    """Measure what a run on a real device adds: stability, torque noise at rest, faults.

    ``stable``: no fault, no assembly change, torques at their limit in under 1 % of the
    samples, and every joint back within Table II's 1e-3 rad of the set-point over the last
    0.1 s (no growing oscillation, no saturation chatter). ``rest_torque_rms_nm``: the RMS
    of the commanded torque about its mean, per joint, from REST_FROM s (or half-way to an
    earlier push) to the push (the largest joint, and ``rest_torque_rms_per_joint_nm``).
    """
    t, tau, q = record['t'], np.asarray(record['tau']), np.asarray(record['q'])
    push = record.get('push', PUSH)
    rest = (t >= min(REST_FROM, 0.5 * push['start_s'])) & (t < push['start_s'])
    if rest.sum() >= 10:
        window = tau[rest]
        rms = np.sqrt(np.mean((window - window.mean(axis=0)) ** 2, axis=0))
    else:
        rms = np.full(tau.shape[1], np.nan)
    saturated = float(np.mean(np.any(np.abs(tau) >= torque_limit - 1e-9, axis=1)))
    tail = t >= t[-1] - 0.1
    settled = float(np.abs(q[tail] - record['setpoint']).max())
    faults = list(record.get('faults', loop.faults if loop is not None else []))
    stable = (not faults and record.get('assembly_changed') is None and saturated < 0.01
              and settled < 1e-3)
    return {'stable': bool(stable), 'rest_torque_rms_nm': float(np.nanmax(rms)),
            'rest_torque_rms_per_joint_nm': rms.tolist(), 'saturated_fraction': saturated,
            'final_deviation_rad': settled, 'faults': faults,
            'assembly_changed_s': record.get('assembly_changed')}


def torque_floor(mech, q_full, push=None, sensing='ideal', period=1e-3):
    """Return the smallest largest torque (N m, per actuated joint) that holds the wall still.

    Holding the device at rest at ``q_full`` (every joint, rad) through the push takes, at
    each period, the equilibrium torque tau_g - (J S)^T w(t)
    (:func:`~tau_haptics_ros.dynamics.equilibrium_torque`), ``w`` the push as it reaches
    the TCP: on a device with a hand (``sensing``) the hand's force on a handle held still
    (:func:`~tau_haptics_ros.sim.hand.held_handle_force`: the preset's underdamped hand
    peaks at 1.5 times the user's force step), with the push's moments; else the push itself.
    The device's Coulomb friction, where simulated, can hold up to its level (N m) of it.
    Per joint, the largest remaining magnitude over the push is what any controller that
    keeps the TCP still must command at least: above the torque limit, no controller can
    hold the wall there within it. (A controller that meets Table II lets the TCP move
    less than 1 mm: the hand's spring then pushes at most k x 1 mm = 0.5 N less.)

    ``push`` as :func:`push_of` returns it (default the sensing's paper push).
    """
    config = device_config(sensing)
    push = push_of(sensing) if push is None else push
    profile = paper_profile(push)
    steps = int(round(push['duration_s'] / period))
    wrench = np.array([profile(k * period) for k in range(steps + 1)], dtype=float)
    if config.hand is not None:
        substeps = SUBSTEPS if config.physics_substeps is None else config.physics_substeps
        wrench[:, :3] = held_handle_force(config.hand, profile, steps, period, substeps)
    q_full = np.asarray(q_full, dtype=float)
    basis = kinematics.tangent_basis(mech, q_full)
    hold = dynamics.equilibrium_torque(mech, q_full, basis=basis)
    transpose = (kinematics.tcp_jacobian_full(mech, q_full) @ basis).T
    need = np.abs(hold[None, :] - wrench @ transpose.T)
    if config.coulomb_friction:
        need = np.maximum(need - mech.friction[None, :], 0.0)
    return need.max(axis=0)


def step_compliance(mech, loop, sensing='ideal'):
    """Table II's step-reference part for the loop's controller (offline, nonlinear plant).

    The steps start at rest at the loop's wall (its set-point's configuration), on the
    ``sensing`` device (a preset name or DeviceConfig): the one the push ran on; each toward
    the workspace (:func:`~tau_haptics_ros.control.requirements.step_directions`: up, except
    where a step up would leave the box of set-points the loop accepts and a step down less).
    """
    steps = step_tests(mech, loop.controller, q_full=loop.q_full,
                       config=device_config(sensing),
                       directions=step_directions(mech, loop.q_full))
    return steps, step_checks(steps)


def table_iii(metrics_mimo, metrics_siso):
    """Our Table III (the paper's layout): per joint deviation (1e-5 rad), torque, ratios."""
    dev_m = np.array(metrics_mimo['max_dev_rad']) * 1e5
    dev_s = np.array(metrics_siso['max_dev_rad']) * 1e5
    tq_m = np.array(metrics_mimo['max_torque_nm'])
    tq_s = np.array(metrics_siso['max_torque_nm'])
    return {'mimo_dev_1e5_rad': dev_m.tolist(), 'siso_dev_1e5_rad': dev_s.tolist(),
            'dev_ratio': (dev_m / dev_s).tolist(), 'mimo_torque_nm': tq_m.tolist(),
            'siso_torque_nm': tq_s.tolist(), 'torque_ratio': (tq_m / tq_s).tolist()}


def format_table_iii(ours, paper=PAPER_TABLE_III):
    """Text of Table III, per joint: ours, beside the paper's numbers when ``paper`` is given.

    ``paper`` (default the paper's, TAU's six joints) is left out when None or when it has
    another number of joints than ``ours`` (another mechanism).
    """
    n = len(ours['mimo_dev_1e5_rad'])
    if paper is not None and len(paper['mimo_dev_1e5_rad']) != n:
        paper = None
    head = ('Table III: largest deviation (1e-5 rad) and largest torque (N m) per joint '
            'under the 5 N push; ratio = MIMO / SISO')
    cols = f"{'MIMO':>7}{'SISO':>7}{'ratio':>6}{'MIMO':>7}{'SISO':>7}{'ratio':>6}"
    if paper is None:
        lines = [head, f"{'joint':<8}{cols}"]
    else:
        lines = [head, f"{'':8}{'paper':^40}| {'ours':^40}", f"{'joint':<8}{cols} |{cols}"]
    for i in range(n):
        row = (f'{ours["mimo_dev_1e5_rad"][i]:7.2f}'
               f'{ours["siso_dev_1e5_rad"][i]:7.2f}{ours["dev_ratio"][i]:6.2f}'
               f'{ours["mimo_torque_nm"][i]:7.3f}{ours["siso_torque_nm"][i]:7.3f}'
               f'{ours["torque_ratio"][i]:6.2f}')
        if paper is None:
            lines.append(f'{i + 1:<8}{row}')
            continue
        pd_m, pd_s = paper['mimo_dev_1e5_rad'][i], paper['siso_dev_1e5_rad'][i]
        pt_m, pt_s = paper['mimo_torque_nm'][i], paper['siso_torque_nm'][i]
        lines.append(f'{i + 1:<8}{pd_m:7.2f}{pd_s:7.2f}{pd_m / pd_s:6.2f}{pt_m:7.2f}'
                     f'{pt_s:7.2f}{pt_m / pt_s:6.2f} |{row}')
    return '\n'.join(lines)
