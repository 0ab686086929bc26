"""The paper's Table II and the measurements that check it, on closed-loop runs.

Step reference (each joint alone, from rest): overshoot < 2 %, 10-90 % rise time < 0.05 s,
2 % settling time < 0.1 s. Step force at the TCP: every joint's deviation < 1e-3 rad, the
TCP's position deviation < 1 mm and orientation deviation < 1e-3 rad on every axis.
"""

import numpy as np
import pinocchio as pin

from .. import dynamics, kinematics
from ..sim.closed_loop import run_closed_loop
from ..sim.device import SUBSTEPS, WrenchProfile

__all__ = ['TABLE_II', 'step_metrics', 'step_directions', 'step_tests', 'step_checks',
           'disturbance_metrics', 'disturbance_test', 'evaluate']

TABLE_II = {
    'overshoot_pct': 2.0,
    'rise_s': 0.05,
    'settling_s': 0.1,
    'joint_deviation_rad': 1e-3,
    'tcp_position_m': 1e-3,
    'tcp_orientation_rad': 1e-3,
}

STEP_RAD = 0.01
STEP_DURATION = 0.3
PUSH_N = 5.0
PUSH_START, PUSH_STOP, PUSH_END = 0.05, 0.30, 0.60


def step_metrics(t, y, y0, y1, band=0.02):
    """Overshoot (%), 10-90 % rise time (s) and settling time (s) of a step from y0 to y1.

    Settling: the last time the response is outside +-band of the step size, relative to the
    step's start; ``inf`` for rise if 90 % is never reached.
    """
    t, y = np.asarray(t, float), np.asarray(y, float)
    size = y1 - y0
    x = (y - y0) / size
    overshoot = max(0.0, float(x.max() - 1.0)) * 100.0
    above10 = np.nonzero(x >= 0.1)[0]
    above90 = np.nonzero(x >= 0.9)[0]
    rise = float(t[above90[0]] - t[above10[0]]) if len(above90) else float('inf')
    outside = np.nonzero(np.abs(x - 1.0) > band)[0]
    if len(outside) == 0:
        settling = 0.0
    elif outside[-1] == len(x) - 1:
        settling = float('inf')
    else:
        settling = float(t[outside[-1] + 1] - t[0])
    return {'overshoot_pct': overshoot, 'rise_s': rise, 'settling_s': settling}


def _hold(mech, controller, q_act, start=None):
    """Set the feed-forward for holding ``q_act``; reset there from rest at ``start``.

    ``start``: the configuration (every joint, rad) the device rests at; default home.
    """
    start = mech.q_home if start is None else start
    q = kinematics.solve_closure(mech, q_act, start)
    controller.set_feedforward(dynamics.equilibrium_torque(mech, q))
    controller.reset(q_act, q=start[mech.actuated_idx])


def _box_excess(mech, pose):
    """How far ``pose`` lies outside the mechanism's workspace box, in half-widths (0 inside)."""
    box = mech.workspace
    rel = np.abs(np.asarray(pose, float) - box.centre) / box.limits - 1.0
    return float(max(0.0, rel[list(box.axes)].max()))


def step_directions(mech, q_full=None, step=STEP_RAD):
    """Return the sign (+1 or -1) of each actuated joint's Table II step from ``q_full``.

    +1 (a step up by ``step`` rad) unless that step's end leaves the mechanism's workspace
    box (``mech.workspace``: the set-points the wall loop accepts) and the step down leaves
    it less (measured in half-widths of the box past its boundary): at a pose on the box's
    boundary the step goes toward the set-points the product accepts. Inside the box, at
    home for instance, every step is up. ``q_full``: every joint (rad), default home.
    """
    q_full = mech.q_home if q_full is None else np.asarray(q_full, float)
    q0 = q_full[mech.actuated_idx]
    signs = []
    for i in range(len(q0)):
        excess = {}
        for sign in (1.0, -1.0):
            try:
                pose, _ = kinematics.forward_kinematics(
                    mech, q0 + sign * step * np.eye(len(q0))[i], q_full)
                excess[sign] = _box_excess(mech, pose)
            except ValueError:                                 # no assembly there
                excess[sign] = float('inf')
        signs.append(-1.0 if excess[1.0] > 0.0 and excess[-1.0] < excess[1.0] else 1.0)
    return np.array(signs)


def step_tests(mech, controller, step=STEP_RAD, duration=STEP_DURATION, substeps=SUBSTEPS,
               q_full=None, config=None, directions=None):
    """Step of each joint's set-point alone by ``step`` rad, on the nonlinear plant.

    From rest at ``q_full`` (every joint, rad; default home), the operating point, on the
    device ``config`` (a DeviceConfig or preset name; None: ideal). ``directions``: the
    sign of each joint's step (default +1 for every joint; :func:`step_directions` gives
    the ones toward the workspace). Each result carries its signed ``step_rad``.
    """
    q_full = mech.q_home if q_full is None else np.asarray(q_full, float)
    q0 = q_full[mech.actuated_idx]
    directions = np.ones(controller.n) if directions is None else np.asarray(directions, float)
    tau0 = controller.feedforward.copy()
    results = []
    for i, name in enumerate(controller.joint_names):
        target = q0 + directions[i] * step * np.eye(controller.n)[i]
        _hold(mech, controller, target, q_full)
        run = run_closed_loop(mech, controller, duration, q0=q_full, substeps=substeps,
                              config=config)
        metrics = step_metrics(run['t'], run['q'][:, i], q0[i], target[i])
        metrics['joint'] = name
        metrics['step_rad'] = float(directions[i] * step)
        metrics['max_torque_nm'] = float(np.abs(run['tau']).max())
        results.append(metrics)
    controller.set_feedforward(tau0)
    return results


def disturbance_metrics(record, force=PUSH_N, axis=2, torque_limit=2.0, wrench=None):
    """Deviations and torques of a push record, and the Table II checks they pass.

    ``record`` holds ``q``, ``tau`` (actuated joints), ``tcp`` poses and ``setpoint``: joint
    deviations are from the set-point, the TCP's from its first sample (orientation as the
    rotation vector relative to it, per axis). The push is ``force`` N along world ``axis``
    (0..2; 3..5 a moment in N m about x, y, z), or any ``wrench`` [fx, fy, fz, mx, my, mz].
    The rendered stiffness is the force over the largest TCP displacement along it
    (``stiffness_n_per_mm``, None without a force) and the moment over the largest rotation
    about it (``rotational_stiffness_nm_per_rad``, None without a moment).
    """
    if wrench is None:
        wrench = np.zeros(6)
        wrench[axis] = force
    wrench = np.asarray(wrench, dtype=float)
    dev = np.abs(record['q'] - record['setpoint']).max(axis=0)
    tcp = record['tcp']
    disp = tcp[:, :3] - tcp[0, :3]
    pos = np.abs(disp).max(axis=0)
    ref = pin.rpy.rpyToMatrix(tcp[0, 3:])
    rotvec = np.array([pin.log3(pin.rpy.rpyToMatrix(p[3:]) @ ref.T) for p in tcp])
    rot = np.abs(rotvec).max(axis=0)
    torque = np.abs(record['tau']).max(axis=0)
    f, m = np.linalg.norm(wrench[:3]), np.linalg.norm(wrench[3:])
    stiffness = rot_stiffness = None
    if f > 0:
        along = np.abs(disp @ (wrench[:3] / f)).max()
        stiffness = float(f / max(along * 1000, 1e-12))
    if m > 0:
        about = np.abs(rotvec @ (wrench[3:] / m)).max()
        rot_stiffness = float(m / max(about, 1e-12))
    return {
        'max_dev_rad': dev.tolist(),
        'max_torque_nm': torque.tolist(),
        'tcp_max_dev_mm': (pos * 1000).tolist(),
        'tcp_max_rot_rad': rot.tolist(),
        'stiffness_n_per_mm': stiffness,
        'rotational_stiffness_nm_per_rad': rot_stiffness,
        'samples': int(len(tcp)),
        'disturbance_checks': {
            'joint_deviation': bool(dev.max() < TABLE_II['joint_deviation_rad']),
            'tcp_position': bool(pos.max() < TABLE_II['tcp_position_m']),
            'tcp_orientation': bool(rot.max() < TABLE_II['tcp_orientation_rad']),
            'torque_limit': bool(torque.max() < torque_limit),
        },
    }


def step_checks(steps):
    """Table II's step-reference checks over the per-joint step metrics."""
    return {
        'overshoot': all(s['overshoot_pct'] < TABLE_II['overshoot_pct'] for s in steps),
        'rise': all(s['rise_s'] < TABLE_II['rise_s'] for s in steps),
        'settling': all(s['settling_s'] < TABLE_II['settling_s'] for s in steps),
    }


def disturbance_test(mech, controller, force=PUSH_N, start=PUSH_START, stop=PUSH_STOP,
                     end=PUSH_END, axis=2, substeps=SUBSTEPS, q_full=None):
    """Run the paper's push: ``force`` N along z at the TCP from ``start`` to ``stop``.

    The wall and the device at rest at ``q_full`` (every joint, rad; default home). Returns
    the run and its :func:`disturbance_metrics` (plus the largest closure residual).
    """
    q_full = mech.q_home if q_full is None else np.asarray(q_full, float)
    q0 = q_full[mech.actuated_idx]
    _hold(mech, controller, q0, q_full)
    push = WrenchProfile.step(force, start, stop, axis)
    run = run_closed_loop(mech, controller, end, q0=q_full, wrench=push, substeps=substeps)
    run['setpoint'] = q0
    metrics = disturbance_metrics(run, force, axis, float(controller.torque_limits.min()))
    metrics['closure_residual'] = run['closure_residual']
    return run, metrics


def evaluate(mech, controller, substeps=SUBSTEPS, q_full=None):
    """Both Table II tests at ``q_full`` (default home); ``meets_table_ii`` as measured."""
    steps = step_tests(mech, controller, substeps=substeps, q_full=q_full)
    _, dist = disturbance_test(mech, controller, substeps=substeps, q_full=q_full)
    checks = {**step_checks(steps), **dist['disturbance_checks']}
    return {'step': steps, 'disturbance': dist, 'checks': checks,
            'meets_table_ii': all(checks.values())}
