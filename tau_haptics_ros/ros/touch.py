"""The touch scenario over ROS 2: the plane wall touched through the nodes, recorded to a bag.

The offline scenario (:mod:`tau_haptics_ros.sim.touch`) run by the three nodes as processes
on loopback, as :func:`.experiment.run_ros_experiment` runs the paper's (tau_sim in
lockstep; the system description's nodes and files, :mod:`.system`), with

- ``tau_sim``: ``scenario: touch``, ``touch.wall_pose`` the wall (sim/touch.py's user and
  hand; the device at rest 20 mm off the wall), ``duration`` the script's;
- ``wall_controller``: the parameters :func:`~tau_haptics_ros.sim.touch.touch_params` sets
  over the controller's file (``wall_mode: plane``, ...), the wall set-point published;
- ``linearizer`` (LQR): the model at the wall set-point. The linearizer serves the model
  at each set-point it hears, so over ROS the LQR is designed at the wall, not at the start
  pose as :func:`~tau_haptics_ros.sim.touch.run_touch` does by default (its ``model``
  argument runs the offline twin of a ROS run);
- tau_sim starts once the controller holds the plane with its law designed
  (:func:`plane_ready`: a plane wall has no set-point in joints before the first state).

The impedance wall (``controller: impedance``, config/impedance.yaml) runs as offline: its
own half-space through the wall set-point (``wall_mode: point``, no proxy), no model (the
linearizer is not started, as for the PIDs); the wall loop around it puts the wall at the
set-point at the first state (no approach) and watches its torques' saturation only. Its
contact (``engaged``: the law pushing) is not in the controller's status: the bag's states
are replayed through the same wall loop (:func:`impedance_contact`), whose torques must be
the bag's.

:func:`touch_record_from_bag` rebuilds from the bag alone the record that
:func:`~tau_haptics_ros.sim.touch.touch_metrics` measures: states, torques and the TCP as
:func:`~tau_haptics_ros.bag.record_from_bag` gives them; the force the hand put on the
handle from ``/tau_sim/handle_wrench``; the contact (``engaged`` per state, and the proxy's
engagements and releases) from ``/wall_controller/status``, which the controller publishes
at each start and end of a contact, stamped with the state it came at (``stamp_s``); the
script's phases from the time the user felt the wall (``/tau_sim/status``'s ``touch``).
What a bag does not hold: the controller's own time per command (``period_cost_us`` is
None) and the proxy's distance between its contact changes (``proxy_distance`` NaN).
"""

import json
import pathlib
import time
from types import SimpleNamespace

import numpy as np

from .. import kinematics
from ..bag import pose_to_array, read_messages, record_from_bag
from ..control.config import build_controller
from ..mechanism import Mechanism
from ..resources import urdf_path
from ..sim.scenario import params_for
from ..sim.touch import TouchScript, plot_touch, touch_metrics, touch_params, touch_report
from ..sim.touch import touch_start
from . import system
from .experiment import list_param, mechanism_args, run_ros_experiment

__all__ = ['ROS_TOUCH_CONTROLLERS', 'touch_node_args', 'run_ros_touch', 'plane_ready',
           'RecordedLoop', 'impedance_contact',
           'touch_record_from_bag', 'ros_touch_report']

#: The controllers the nodes run the touch scenario with (the wall controller's designs:
#: the plane wall under the LQR and the PIDs, and the impedance wall).
ROS_TOUCH_CONTROLLERS = system.CONTROLLERS


def touch_node_args(mech, kind, sensing='ideal', wall_pose=None):
    """Return the nodes' parameters for the touch scenario, and the wall and the duration.

    Returns
    -------
    dict
        ``node_args`` (node name -> ``name:=value`` list: the mechanism's
        (:func:`.experiment.mechanism_args`), the controller's parameters of
        :func:`~tau_haptics_ros.sim.touch.touch_params` that differ from its file's, the
        linearizer's operating point at the wall, tau_sim's scenario), ``wall_pose``
        (m, rad; default the TCP's home), ``start`` (the start pose), ``duration_s`` (the
        script's, a whole number of control periods) and ``params`` (the controller's flat
        parameters).
    """
    wall = mech.tcp_home.copy() if wall_pose is None else np.asarray(wall_pose, dtype=float)
    script, start, _ = touch_start(mech, wall)
    base = params_for(mech, kind, sensing)
    params = touch_params(mech, kind, sensing)
    period = float(params['period'])
    duration = int(round(script.duration / period)) * period
    args = mechanism_args(mech, params)
    args['wall_controller'] += [system.parameter_argument(name, value)
                                for name, value in params.items()
                                if name not in base or base[name] != value]
    # at the wall: the set-point's model, the one the linearizer serves once it hears it
    args['linearizer'].append(list_param('operating_point', wall))
    args['tau_sim'] += ['scenario:=touch', list_param('touch.wall_pose', wall),
                        f'duration:={duration!r}']
    return {'node_args': args, 'wall_pose': wall, 'start': start, 'duration_s': duration,
            'params': params}


def run_ros_touch(kind, out_dir, sensing='ideal', mech=None, wall_pose=None, timeout=300.0,
                  progress=None, name=None):
    """Run the touch scenario for one controller over ROS 2; return the run's summary.

    Parameters
    ----------
    kind : {'lqr', 'pid', 'impedance'}
    out_dir : path
        The bag goes to ``out_dir/<name>_bag``, node logs to ``out_dir/logs_<name>/``.
    sensing : {'ideal', 'realistic'}
        The device (tau_sim's preset, with a hand) and the controller's file for it.
    mech : Mechanism, optional
        Default: the installed TAU.
    wall_pose : array_like, optional
        The wall set-point (m, rad); default the TCP's home.
    name : str, optional
        Default ``touch_<kind>_<sensing>``.

    Returns
    -------
    dict
        :func:`.experiment.run_ros_experiment`'s summary with ``kind``, ``sensing``,
        ``wall_pose`` and ``duration_s``.
    """
    mech = Mechanism.from_urdf(urdf_path()) if mech is None else mech
    setup = touch_node_args(mech, kind, sensing, wall_pose)
    wall = setup['wall_pose']
    run = run_ros_experiment(kind, out_dir, timeout=timeout, progress=progress,
                             node_args=setup['node_args'], name=name or f'touch_{kind}_{sensing}',
                             sensing=sensing, setpoint=wall,
                             ready=lambda status: plane_ready(status, kind, wall))
    return {**run, 'kind': kind, 'sensing': sensing,
            'wall_pose': setup['wall_pose'].tolist(), 'duration_s': setup['duration_s']}


def plane_ready(status, kind, wall_pose):
    """Tell whether a wall controller's status says it can take the touch scenario's device.

    The plane at ``wall_pose`` held (``setpoint_pose``), no fault, and the LQR designed on
    its model (the PIDs are designed at the first state, where the plane wall starts; the
    impedance wall, its half-space at ``wall_pose``, needs no model).
    """
    held = status.get('setpoint_pose')
    return bool(held is not None and np.allclose(held, wall_pose, rtol=0.0, atol=1e-9)
                and status.get('mode') == 'waiting_for_state' and not status.get('fault')
                and (kind == 'pid' or status.get('designed')))


class RecordedLoop:
    """What :func:`~tau_haptics_ros.sim.touch.touch_metrics` reads of the wall loop, recorded.

    Parameters
    ----------
    engagements, releases : int
        The proxy's counts (the controller's last status).
    torque_limits : array_like
        N m, actuated order: the controller's.
    params : dict
        The controller's flat parameters (the proxy's mass and damping are reported).

    Attributes
    ----------
    touch : object
        ``touch.proxy.engagements`` and ``touch.proxy.releases``, as the loop's follower.
    """

    def __init__(self, engagements, releases, torque_limits, params, proxy=True):
        # without a proxy (the impedance wall), touch_metrics counts the record's contact
        self.touch = SimpleNamespace(proxy=SimpleNamespace(engagements=int(engagements),
                                                           releases=int(releases))) \
            if proxy else None
        self.torque_limits = np.asarray(torque_limits, dtype=float)
        self.params = dict(params)


def _stamp(header):
    return header.stamp.sec + 1e-9 * header.stamp.nanosec


def impedance_contact(record, mech, params, wall_pose, atol=1e-9):
    """Replay a run's states through the impedance wall loop; return its contact per state.

    A :class:`~tau_haptics_ros.control.loop.WallLoop` with ``params`` (the controller's)
    holding ``wall_pose`` answers ``record``'s states (``q``, ``qd``, ``t``: what the node
    received) in order; ``engaged`` after each is the law pushing (its normal force > 0),
    as :func:`~tau_haptics_ros.sim.touch.run_touch` records it offline.

    Returns
    -------
    numpy.ndarray
        bool per state.

    Raises
    ------
    ValueError
        A replayed torque differs from the recorded one by more than ``atol`` N m: the
        record is not this controller's run.
    """
    from ..control.loop import WallLoop
    loop = WallLoop(mech, params)
    loop.set_target_pose(np.asarray(wall_pose, dtype=float))
    engaged = np.zeros(len(record['t']), dtype=bool)
    for k, (q, qd, t) in enumerate(zip(record['q'], record['qd'], record['t'])):
        tau = loop.command(q, qd, t)
        if tau is None or np.abs(tau - record['tau'][k]).max() > atol:
            raise ValueError(f'the impedance wall loop replayed does not give the recorded '
                             f'torque at state {k} (t = {t:.3f} s): {tau} against '
                             f'{record["tau"][k].tolist()}')
        # the law pushing (in the fault reaction it is not called: no contact)
        engaged[k] = loop.mode != 'fault' and loop.controller.normal_force > 0.0
    return engaged


def touch_record_from_bag(path, mech, kind, sensing='ideal'):
    """Rebuild a touch run's record from a bag alone; return ``(record, loop)``.

    ``record`` is :func:`~tau_haptics_ros.bag.record_from_bag`'s with what
    :func:`~tau_haptics_ros.sim.touch.run_touch` adds: ``tcp_wrench`` (the hand's wrench
    over the period after each state, ``/tau_sim/handle_wrench``; the last row repeated),
    ``engaged`` (after each state's command: the latest ``/wall_controller/status`` stamped
    at or before it), ``proxy_distance`` (NaN), ``wall_point``, ``normal``, ``tangent``
    (of the ``/wall_setpoint`` before the run), ``phase`` (the script's, from
    ``t_touch_s`` of tau_sim's last status), ``q_start`` (every joint of the first
    ``/joint_states``), and ``statuses`` (the controller's, stamped, in order). ``loop`` is
    a :class:`RecordedLoop` (``kind`` and ``sensing`` give the controller's parameters,
    :func:`~tau_haptics_ros.sim.touch.touch_params`). For ``kind='impedance'`` (no proxy)
    ``engaged`` is the law pushing, the states replayed (:func:`impedance_contact`), and the
    loop has no proxy: :func:`~tau_haptics_ros.sim.touch.touch_metrics` counts the
    engagements and releases in ``engaged``, as offline.

    Raises
    ------
    ValueError
        The bag lacks the touch scenario's messages, a wrench does not follow a state, or the
        recorded contact changes do not add up to the proxy's counts (a status lost).
    """
    record = record_from_bag(path, mech)
    t = record['t']
    wrenches, statuses, setpoints, sim_status, q_start = [], [], [], None, None
    held = None                    # the set-point pose the controller held (its status')
    for topic, _, msg in read_messages(path, ['/joint_states', '/tau_sim/handle_wrench',
                                              '/wall_controller/status', '/wall_setpoint',
                                              '/tau_sim/status']):
        if topic == '/joint_states' and q_start is None:
            index = {n: i for i, n in enumerate(msg.name)}
            q_start = np.array([msg.position[index[n]] for n in mech.joint_names])
        elif topic == '/tau_sim/handle_wrench':
            w = msg.wrench
            wrenches.append((_stamp(msg.header), [w.force.x, w.force.y, w.force.z,
                                                  w.torque.x, w.torque.y, w.torque.z]))
        elif topic == '/wall_controller/status':
            status = json.loads(msg.data)
            held = status.get('setpoint_pose') or held
            if status.get('stamp_s') is not None:
                statuses.append(status)
        elif topic == '/wall_setpoint' and q_start is None:
            setpoints.append(pose_to_array(msg.pose))
        elif topic == '/tau_sim/status':
            sim_status = json.loads(msg.data)
    touch = (sim_status or {}).get('touch')
    if touch is None or not setpoints or len(wrenches) < len(t) - 1:
        raise ValueError(f'{path}: not a touch run (tau_sim status touch: {touch is not None}, '
                         f'set-points {len(setpoints)}, {len(wrenches)} handle wrenches for '
                         f'{len(t)} states)')
    wrench_t = np.array([s for s, _ in wrenches[:len(t) - 1]])
    if len(t) > 1 and np.abs(wrench_t - t[:-1]).max() > 1e-9:
        raise ValueError(f'{path}: /tau_sim/handle_wrench stamps do not follow the states')
    tcp_wrench = np.array([w for _, w in wrenches[:len(t) - 1]] or np.zeros((0, 6)))
    record['tcp_wrench'] = np.vstack([tcp_wrench, tcp_wrench[-1:]]) if len(tcp_wrench) \
        else np.zeros((len(t), 6))
    params = touch_params(mech, kind, sensing)
    if kind == 'impedance':
        # no proxy, and the law's contact is not in the status: the states replayed
        if held is None:
            raise ValueError(f'{path}: no wall_controller status holds a set-point')
        engaged = impedance_contact(record, mech, params, held)
        record.update(_touch_fields(record, engaged, setpoints[-1], touch, q_start, statuses))
        loop = RecordedLoop(0, 0, build_controller(params, mech=mech).torque_limits, params,
                            proxy=False)
        return record, loop
    # the contact after each state's command: the last status stamped at or before it
    engaged = np.zeros(len(t), dtype=bool)
    contact = [(s['stamp_s'], bool((s.get('wall') or {}).get('engaged', False)))
               for s in statuses]
    stamps = np.array([c[0] for c in contact])
    if contact:
        at = np.searchsorted(stamps, t + 1e-9, side='right') - 1
        values = np.array([c[1] for c in contact])
        engaged = np.where(at >= 0, values[np.maximum(at, 0)], False)
    last = next((s['wall'] for s in reversed(statuses) if s.get('wall')), None)
    engagements, releases = (0, 0) if last is None else (last['engagements'],
                                                         last['releases'])
    edges = np.diff(engaged.astype(int))
    seen = (int(np.count_nonzero(edges == 1) + engaged[0]), int(np.count_nonzero(edges == -1)))
    if seen != (engagements, releases):
        raise ValueError(f'{path}: the recorded contact changes ({seen[0]} starts, {seen[1]} '
                         f'ends) are not the proxy\'s counts ({engagements}, {releases}): a '
                         f'status was lost')
    record.update(_touch_fields(record, engaged, setpoints[-1], touch, q_start, statuses))
    loop = RecordedLoop(engagements, releases,
                        build_controller(params, mech=mech).torque_limits, params)
    return record, loop


def _touch_fields(record, engaged, wall, touch, q_start, statuses):
    """Return what :func:`touch_record_from_bag` adds to the record, but the hand's wrench."""
    t = record['t']
    rotation = kinematics.pose_to_se3(wall).rotation
    script = TouchScript(touch['start_m'], touch['normal'], touch['tangent'])
    script.t_touch = touch['t_touch_s']
    return {'engaged': engaged, 'proxy_distance': np.full(len(t), np.nan),
            'wall_point': wall[:3].copy(), 'normal': rotation[:, 2].copy(),
            'tangent': rotation[:, 0].copy(),
            'phase': [script.phase(s) for s in t], 'q_start': q_start,
            'statuses': statuses, 't_touch_s': script.t_touch}


def ros_touch_report(mech, kinds=ROS_TOUCH_CONTROLLERS, sensing='ideal', out_dir='out',
                     figure=None, progress=None, timeout=300.0, wall_pose=None):
    """Run the touch scenario over ROS 2 for each controller; the report from the bags.

    The offline report's shape (:func:`~tau_haptics_ros.sim.touch.touch_report`: the same
    ``script`` and, per controller, :func:`~tau_haptics_ros.sim.touch.touch_metrics`'
    keys), every number computed from the controller's bag, plus ``ros``: per controller
    the bag, steps, missed steps and wall time (s) of the run. ``wall_pose``: the plane's
    pose (m, rad), default the TCP's home.
    """
    report = {**touch_report(mech, (), sensing, wall_pose=wall_pose), 'ros': {}}
    records = {}
    for kind in kinds:
        if kind not in ROS_TOUCH_CONTROLLERS:
            raise ValueError(f'controller {kind!r}: over ROS the touch scenario runs '
                             f'{ROS_TOUCH_CONTROLLERS} (the wall controller\'s designs)')
        begin = time.monotonic()
        run = run_ros_touch(kind, pathlib.Path(out_dir), sensing, mech, wall_pose=wall_pose,
                            timeout=timeout, progress=progress)
        record, loop = touch_record_from_bag(run['bag'], mech, kind, sensing)
        report['controllers'][kind] = touch_metrics(record, loop, mech)
        report['ros'][kind] = {'bag': run['bag'], 'steps': run['steps'],
                               'missed_steps': run['missed_steps'],
                               'wall_time_s': time.monotonic() - begin}
        records[kind] = record
    if figure and records:
        report['figure'] = str(plot_touch(records, figure))
    return report
