"""The wall moved across the workspace: approached at the bounded speed, held, then pushed.

The "move" experiment (issue 13): the wall is held at the TCP's home (or at another start
pose), the device at rest there, ideal or realistic (``sensing``); at ``t1``
(:data:`MOVE_AT`) a set-point at another pose of the workspace is given; the wall loop
approaches it along a straight line in joint space with the fastest joint at
``setpoint_speed`` (rad/s); ``SETTLE`` s after the approach is planned to end, the paper's
push (5 N along z for 0.25 s, :data:`~tau_haptics_ros.sim.scenario.PUSH`) starts at ``t2``.
The push's window, 0.05 s at rest before it to 0.3 s after it, is the paper's experiment at
the new pose: Table II's disturbance checks are computed on it.

Where the LQR's gains at the new pose come from, as over ROS:

- ``redesign``: the model at the new pose at once (what the linearizer serves on the same
  set-point; over ROS it comes some periods later, the approach starting on home's gains);
- ``schedule``: K interpolated from a gain schedule at the new pose (no model at all);
- the PIDs are designed at their set-point by the loop itself, as always.

Metrics (:func:`move_metrics`) are computed from a record (samples), however it was made:
offline here, or rebuilt from a bag. Units SI: m, rad, s, rad/s, N m.
"""

import math

import numpy as np
import pinocchio as pin

from .. import kinematics
from ..control.requirements import PUSH_N, disturbance_metrics
from ..linear import linearize
from .closed_loop import run_device
from .device import SUBSTEPS
from .scenario import PUSH, paper_setup, params_for

__all__ = ['MOVE_AT', 'SETTLE', 'ARRIVE_TOL', 'MOVE_TOL', 'GAINS', 'move_timeline',
           'move_push', 'run_move', 'move_metrics', 'pose_error']

#: s: the far set-point is given at this simulated time (t1), after rest at home.
MOVE_AT = 0.1
#: s between the approach's planned end and the push's window (settling at the new pose).
SETTLE = 0.3
#: rad: a joint has arrived when it stays this close to its set-point (a tenth of Table
#: II's 1e-3 rad deviation under the push) until the push.
ARRIVE_TOL = 1e-4
#: rad: a joint has started to move when it is this far from where it rested.
MOVE_TOL = 1e-5
#: Where the LQR's gains at the new pose come from (see the module text).
GAINS = ('redesign', 'schedule')
#: s: the paper's push in its window: at rest before it, and from its start to the end.
_PRE = PUSH['start_s']
_TAIL = PUSH['duration_s'] - PUSH['start_s']


def move_timeline(mech, target, speed, start=None, t1=MOVE_AT, settle=SETTLE, period=1e-3):
    """Return the move's times: when it starts, when it should arrive, when it is pushed.

    Parameters
    ----------
    target, start : array_like
        TCP poses [px, py, pz, alpha, beta, gamma] (m, rad) in the mechanism's workspace;
        ``start`` defaults to the TCP's home.
    speed : float
        The loop's ``setpoint_speed`` (rad/s): the fastest joint's speed on the approach.

    Returns
    -------
    dict
        ``t1_s`` (the set-point given), ``planned_arrival_s`` (t1 + the largest joint step /
        speed), ``t2_s`` (the push starts: ``settle`` s after the planned arrival plus the
        push window's 0.05 s at rest, on a 0.05 s grid), ``duration_s`` (the push window's
        end), ``joint_step_rad`` (per actuated joint), ``target`` and ``start``.

    Raises
    ------
    ValueError
        A pose outside the workspace, or a speed that is not positive.
    KinematicsError
        A pose is not reachable.
    """
    if not (math.isfinite(speed) and speed > 0):
        raise ValueError(f'setpoint_speed: {speed!r} rad/s, expected a positive number')
    start = mech.tcp_home.copy() if start is None else mech.workspace.check(start)
    target = mech.workspace.check(target)
    q_start = kinematics.inverse_kinematics(mech, start)
    q_target = kinematics.inverse_kinematics(mech, target, q_guess=q_start)
    step = q_target[mech.actuated_idx] - q_start[mech.actuated_idx]
    planned = t1 + float(np.abs(step).max()) / speed
    t2 = math.ceil((planned + settle + _PRE) / 0.05 - 1e-9) * 0.05
    t2 = round(round(t2 / period) * period, 9)
    return {'t1_s': float(t1), 'planned_arrival_s': planned, 't2_s': t2,
            'duration_s': round(t2 + _TAIL, 9), 'joint_step_rad': step.tolist(),
            'target': target.tolist(), 'start': start.tolist()}


def move_push(timeline):
    """Return the push (a dict like PUSH) of a move: the paper's, starting at ``t2``.

    On the realistic device the same force pushes the hand model (``sim/hand.py``), which
    pushes the handle: the device config, not the push, says so.
    """
    t2 = timeline['t2_s']
    return {**PUSH, 'start_s': t2, 'stop_s': round(t2 + PUSH['stop_s'] - PUSH['start_s'], 9),
            'duration_s': timeline['duration_s']}


def run_move(mech, kind, target, params=None, gains='redesign', schedule=None, t1=MOVE_AT,
             settle=SETTLE, substeps=SUBSTEPS, sensing='ideal', start=None, model_delay=0.0):
    """Run the move experiment offline for one controller; return its record and loop.

    Parameters
    ----------
    kind : {'lqr', 'pid'}
    target : array_like
        The far wall pose [px, py, pz, alpha, beta, gamma] (m, rad), in the workspace.
    params : dict, optional
        Flat controller parameters (default :func:`~tau_haptics_ros.sim.scenario.params_for`
        for ``sensing``).
    gains : {'redesign', 'schedule'}
        The LQR's gains at the new pose: designed on the model there, given at once (what
        the linearizer serves), or interpolated from ``schedule`` (a GainSchedule).
    sensing : {'ideal', 'realistic'} or DeviceConfig
        The device (``sim/sensing.py``); on the realistic one the push goes through the hand.
    start : array_like, optional
        The pose the wall is held at, the device at rest there, before the move (m, rad;
        default the TCP's home); the LQR's first model is linearised there.
    model_delay : float
        With ``gains='redesign'``, the new pose's model reaches the LQR this long (s) after
        the set-point (over ROS the linearizer's answer comes 1-4 periods after it; default
        0, at once). The LQR is re-designed mid-approach then.

    Returns
    -------
    (dict, WallLoop)
        The record of :func:`~tau_haptics_ros.sim.closed_loop.run_device` plus
        ``reference`` (K+1, n: the loop's reference, rad), ``mode`` (K+1 strings),
        ``setpoint`` (the target's actuated joints, rad), ``timeline``
        (:func:`move_timeline`), ``push``, ``faults``, ``kind`` and ``gains``.
    """
    if gains not in GAINS:
        raise ValueError(f'gains: {gains!r}, expected one of {GAINS}')
    if gains == 'schedule' and (schedule is None or kind != 'lqr'):
        raise ValueError("gains 'schedule': the LQR with a GainSchedule (schedule=...)")
    params = params_for(mech, kind, sensing) if params is None else params
    timeline = move_timeline(mech, target, float(params['setpoint_speed']), start=start,
                             t1=t1, settle=settle, period=float(params['period']))
    target = np.array(timeline['target'])
    push = move_push(timeline)
    loop, device = paper_setup(mech, kind, params, push=push, substeps=substeps,
                               sensing=sensing, pose=np.array(timeline['start']),
                               schedule=schedule if gains == 'schedule' else None)
    steps = int(round(timeline['duration_s'] / loop.period))
    reference = np.zeros((steps + 1, len(mech.actuated_idx)))
    modes = []
    moved, modelled = [False], [kind != 'lqr' or gains != 'redesign']

    def command(q, qd, t):
        if not moved[0] and t >= timeline['t1_s'] - 1e-12:
            moved[0] = True
            loop.set_target_pose(target)
        if moved[0] and not modelled[0] and t >= timeline['t1_s'] + model_delay - 1e-12:
            modelled[0] = True
            loop.set_model(linearize(mech, target))        # the linearizer's model
        tau = loop.command(q, qd, t)
        reference[len(modes)] = loop.reference
        modes.append(loop.mode)
        return tau

    record = run_device(device, command, timeline['duration_s'])
    record.update({'reference': reference, 'mode': modes, 'setpoint': loop.setpoint.copy(),
                   'timeline': timeline, 'push': push, 'kind': kind, 'gains': gains,
                   'faults': [dict(f) for f in loop.faults],
                   'joint_names': list(loop.controller.joint_names)})
    return record, loop


def pose_error(pose, target):
    """Return the position error (m, norm) and the rotation angle (rad) of a pose to another."""
    pose, target = np.asarray(pose, float), np.asarray(target, float)
    rot = pin.rpy.rpyToMatrix(pose[3:]) @ pin.rpy.rpyToMatrix(target[3:]).T
    return float(np.linalg.norm(pose[:3] - target[:3])), float(np.linalg.norm(pin.log3(rot)))


def move_metrics(record, timeline, torque_limit=2.0):
    """Measure a move record (offline or a bag's): speeds, arrival, pose error, the push.

    ``record`` holds ``t``, ``q``, ``qd``, ``tau``, ``tcp`` and ``setpoint`` (the target's
    actuated joints); with ``reference`` (offline) the reference's speed and its arrival are
    measured too.

    Returns
    -------
    dict
        ``peak_joint_speed_rad_s`` (largest measured |qd| of any joint before the push),
        ``peak_reference_speed_rad_s`` (largest |change of the reference| / period, or None),
        ``moved_s`` (first sample from t1 on with a joint ``MOVE_TOL``, or twice as far as
        it moved at rest before t1 if that is more, from where it rested),
        ``reference_arrival_s`` (first sample the reference is at the set-point after t1, or
        None), ``arrival_s`` (first sample from which every joint stays within
        ``ARRIVE_TOL`` of the set-point until the push; None if never), ``move_s``
        (arrival - moved: the approach from its first motion, whenever the set-point came;
        over ROS it comes some periods after t1), ``tcp_error_before_push_m`` / ``_rad``
        (at the push's start) and
        ``tcp_error_final_m`` / ``_rad`` (last sample) against the target pose, and
        ``push``: :func:`~tau_haptics_ros.control.requirements.disturbance_metrics` of the
        push's window (its ``disturbance_checks`` are Table II's), ``meets_table_ii_push``.
    """
    t = np.asarray(record['t'])
    q, qd = np.asarray(record['q']), np.asarray(record['qd'])
    setpoint = np.asarray(record['setpoint'])
    t1, t2 = timeline['t1_s'], timeline['t2_s']
    eps = 1e-9
    before = t < t2 - eps
    out = {'peak_joint_speed_rad_s': float(np.abs(qd[before]).max())}
    ref = record.get('reference')
    out['peak_reference_speed_rad_s'] = out['reference_arrival_s'] = None
    if ref is not None:
        ref = np.asarray(ref)
        out['peak_reference_speed_rad_s'] = float(
            (np.abs(np.diff(ref[before], axis=0)).max(axis=1) / np.diff(t[before])).max())
        at = np.nonzero((t >= t1 - eps) & (np.abs(ref - setpoint).max(axis=1) == 0.0))[0]
        out['reference_arrival_s'] = float(t[at[0]]) if len(at) else None
    # the first motion after t1 beyond the rest's own (the realistic device's encoder limit
    # cycle moves a joint by about a count at rest; the ideal device not at all)
    rest = t < t1 - eps
    jitter = float(np.abs(q[rest] - q[0]).max()) if rest.any() else 0.0
    away = np.nonzero((t >= t1 - eps)
                      & (np.abs(q - q[0]).max(axis=1) > max(MOVE_TOL, 2.0 * jitter)))[0]
    out['moved_s'] = float(t[away[0]]) if len(away) else None
    off = np.abs(q - setpoint).max(axis=1) > ARRIVE_TOL
    outside = np.nonzero(off & before)[0]
    arrival = None
    if len(outside) and outside[-1] + 1 < np.count_nonzero(before):
        arrival = float(t[outside[-1] + 1])
    out['arrival_s'] = arrival
    out['move_s'] = None if arrival is None or out['moved_s'] is None else \
        arrival - out['moved_s']
    target = np.asarray(timeline['target'])
    k2 = int(np.nonzero(t >= t2 - eps)[0][0])
    out['tcp_error_before_push_m'], out['tcp_error_before_push_rad'] = pose_error(
        record['tcp'][k2], target)
    out['tcp_error_final_m'], out['tcp_error_final_rad'] = pose_error(record['tcp'][-1],
                                                                      target)
    window = t >= t2 - _PRE - eps
    push = disturbance_metrics({'q': q[window], 'tau': np.asarray(record['tau'])[window],
                                'tcp': np.asarray(record['tcp'])[window],
                                'setpoint': setpoint}, PUSH_N, PUSH['axis'], torque_limit)
    out['push'] = push
    out['meets_table_ii_push'] = all(push['disturbance_checks'].values())
    return out
