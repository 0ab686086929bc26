"""Soak: the wall over ROS 2 in free (real-time) mode, on the realistic device, under load.

The three nodes run as separate processes on loopback: ``tau_sim`` in ``free`` mode (the
device advances at wall-clock rate with whatever command came last) under the ``realistic``
preset, the ``linearizer`` (for the LQR) and the ``wall_controller`` with
``config/<kind>_realistic.yaml`` (its own ``state_timeout``), beside ``load`` busy
processes. The user's hand pushes the TCP with ``force`` N for ``PUSH_DURATION`` s every
``push_every`` s from ``FIRST_PUSH`` s on, along +z, +x, -y, -z, +y, -x in turn (tau_sim's
scripted disturbance, so the push is in simulated time).

Sequence: start the load; start the linearizer (LQR only) and the wall controller; publish
the wall set-point (the TCP at home) until the controller holds it (the offer of
:class:`~.experiment.NodeStatuses`); once the controller reports itself ready, start
tau_sim, which begins once the controller and this monitor subscribe its
``joint_states``; wait for ``tau_sim/status`` to say done and for every TCP pose to be in;
stop the nodes and the load (always).

The wall is *lost* when, after ``SETTLE_S`` of simulated time, the TCP (``tcp_pose``: the
simulation's truth, not what the controller measures) leaves Table II's disturbance limits
around its first pose (position by more than 1 mm on any axis, orientation by more than
1e-3 rad on any axis of the rotation vector of R R0^T, as
:func:`~tau_haptics_ros.control.requirements.disturbance_metrics` measures it), or when
tau_sim reports that the device left its assembly branch, at any time. Statuses count only
from the processes this run started (their ``pid``): a latched status can outlive its node.
"""

import os
import pathlib
import subprocess
import sys
import time

import numpy as np
import pinocchio as pin
from geometry_msgs.msg import PoseStamped
from rclpy.serialization import deserialize_message

from ..control.requirements import TABLE_II
from . import system
from .conversions import pose_msg_to_array
from .experiment import (NodeStatuses, graph_node, list_param, ros_environment, spin_until,
                         start_node, stop_nodes)
from .qos import RECORD_LATCHED
from .runner import NICENESS_RANGE, REALTIME_PRIORITY_RANGE

__all__ = ['KINDS', 'PUSH_DIRECTIONS', 'PUSH_DURATION', 'FIRST_PUSH', 'SETTLE_S',
           'DEFAULT_REALTIME_PRIORITY', 'REAL_TIME_BUDGET_US',
           'push_profile', 'TcpWatch', 'offline_period_us', 'soak_commands', 'run_soak',
           'run_soaks', 'floor_commands', 'run_floor', 'late_fraction']

#: Controllers a soak runs.
KINDS = ('lqr', 'pid')
#: The pushes' directions in turn: (world axis, sign): +z, +x, -y, -z, +y, -x.
PUSH_DIRECTIONS = ((2, 1.0), (0, 1.0), (1, -1.0), (2, -1.0), (1, 1.0), (0, -1.0))
PUSH_DURATION = 0.25   # s of each push
FIRST_PUSH = 1.0       # s: simulated time of the first push
SETTLE_S = 0.5         # s of simulated time before the TCP is held to Table II's limits
READY_TIMEOUT = 120.0  # s for the controller to be ready (the LQR waits for its model)
DRAIN_TIMEOUT = 15.0   # s for the last TCP poses to come in after tau_sim is done
PROGRESS_EVERY = 5.0   # s of simulated time between progress lines
LOAD_CODE = 'while True: pass'
#: The nodes' SCHED_FIFO priority by default (ros2_control's controller manager asks for 50):
#: on the 2-core machine it held the wall in every minute-long run measured, niceness -20 not
#: in all (README, "Real time").
DEFAULT_REALTIME_PRIORITY = 50
#: us: the largest :func:`offline_period_us` of a machine that can run the loop at 1 kHz in
#: these Python nodes. The nodes compute what it times each period, and rclpy and Fast DDS
#: add some 0.1 ms of CPU per message on top (three to five messages a period). Measured on
#: 2-core VMs: about 130 us (the bench's sim_rtf_realistic 7.9) where the soaks held
#: (README), 560-580 us where the nodes fell behind (68-77 % late commands, RTF 0.74) and
#: the LQR lost the wall.
REAL_TIME_BUDGET_US = 250.0


def push_profile(seconds, push_every=3.0, force=5.0):
    """Return tau_sim's scripted disturbance for a soak: ``(start_times, wrenches)``.

    A push of ``force`` N for ``PUSH_DURATION`` s every ``push_every`` s from ``FIRST_PUSH``
    s on while before ``seconds``, in the directions of ``PUSH_DIRECTIONS`` in turn; zero
    in between. ``wrenches`` holds 6 values (fx fy fz mx my mz) per start time.

    Raises
    ------
    ValueError
        ``push_every`` not longer than a push, or a non-finite or negative value.
    """
    values = np.array([seconds, push_every, force], dtype=float)
    if not np.all(np.isfinite(values)) or seconds <= 0 or force < 0:
        raise ValueError(f'soak: seconds {seconds} must be > 0 and force {force} N >= 0, '
                         f'both finite')
    if not push_every > PUSH_DURATION:
        raise ValueError(f'soak: push_every {push_every} s must be longer than a push '
                         f'({PUSH_DURATION} s)')
    times, wrenches = [0.0], [0.0] * 6
    k = 0
    while FIRST_PUSH + k * push_every < seconds:
        start = round(FIRST_PUSH + k * push_every, 9)
        axis, sign = PUSH_DIRECTIONS[k % len(PUSH_DIRECTIONS)]
        push = [0.0] * 6
        push[axis] = sign * float(force)
        times += [start, round(start + PUSH_DURATION, 9)]
        wrenches += push + [0.0] * 6
        k += 1
    return times, wrenches


class TcpWatch:
    """The TCP against Table II's disturbance limits around its first pose (ROS-free).

    Feed it poses [px, py, pz, alpha, beta, gamma] (m, rad) in time order with :meth:`add`;
    the deviations count from ``settle`` s of (simulated) time on.

    Attributes
    ----------
    max_dev_m, max_rot_rad : ndarray
        Largest position (m) and rotation-vector (rad) deviation per axis after ``settle``.
    lost_at, lost_reason : float or None, str or None
        The first time (s) the TCP was outside the limits after ``settle``, and how.
    """

    def __init__(self, settle=SETTLE_S, position_limit=TABLE_II['tcp_position_m'],
                 orientation_limit=TABLE_II['tcp_orientation_rad']):
        self.settle = settle
        self.position_limit = position_limit
        self.orientation_limit = orientation_limit
        self.p0 = self.r0 = None
        self.max_dev_m = np.zeros(3)
        self.max_rot_rad = np.zeros(3)
        self.samples = 0
        self.lost_at = None
        self.lost_reason = None

    def add(self, t, pose):
        """Take the pose at time ``t`` (s); the first one taken is the reference."""
        pose = np.asarray(pose, dtype=float)
        self.samples += 1
        if self.p0 is None:
            self.p0, self.r0 = pose[:3].copy(), pin.rpy.rpyToMatrix(pose[3:])
            return
        if t < self.settle:
            return
        dev = np.abs(pose[:3] - self.p0)
        rot = np.abs(pin.log3(pin.rpy.rpyToMatrix(pose[3:]) @ self.r0.T))
        np.maximum(self.max_dev_m, dev, out=self.max_dev_m)
        np.maximum(self.max_rot_rad, rot, out=self.max_rot_rad)
        if self.lost_at is None:
            if dev.max() > self.position_limit:
                self.lose(t, f'TCP {dev.max() * 1e3:.3f} mm from its first pose (limit '
                             f'{self.position_limit * 1e3:g} mm)')
            elif rot.max() > self.orientation_limit:
                self.lose(t, f'TCP rotated {rot.max():.2e} rad from its first pose (limit '
                             f'{self.orientation_limit:g} rad)')

    def lose(self, t, reason):
        """Record that the wall was lost at ``t`` (s) for ``reason``, unless it already was."""
        if self.lost_at is None:
            self.lost_at, self.lost_reason = float(t), reason


class _Monitor(NodeStatuses):
    """This process's side of the graph: the set-point, the TCP poses and the statuses.

    The poses are kept as received (serialized) and measured at the end, so that the
    monitor takes as little CPU from the nodes as it can while they run. tau_sim starts once
    its ``tcp_pose`` has matched this subscription (``wait_for_pose_subscribers``): in free
    mode it publishes the pose only to the subscribers it has matched, so a monitor matched
    later misses the first poses for good (620 of 5001 once in CI, where tau_sim started on
    the monitor's ``joint_states`` subscription instead).
    """

    def __init__(self, node):
        self.poses = []           # serialized geometry_msgs/PoseStamped, in arrival order
        self.mode_counts = {}     # the running controller's statuses, per mode
        super().__init__(node)
        node.create_subscription(PoseStamped, '/tcp_pose', self.poses.append, RECORD_LATCHED,
                                 raw=True)

    def _noted(self, name):
        if name == 'wall_controller' and self.current(name):
            mode = self.status[name].get('mode')
            self.mode_counts[mode] = self.mode_counts.get(mode, 0) + 1

    def measure(self, settle=SETTLE_S):
        """Measure every pose received, in stamp order.

        Returns a :class:`TcpWatch` and the trace: times (K,) in s and poses (K, 6)
        [px, py, pz, alpha, beta, gamma] (m, rad; NaN where a pose was not finite).
        """
        watch = TcpWatch(settle)
        poses = []
        for data in self.poses:
            msg = deserialize_message(data, PoseStamped)
            poses.append((msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec, msg.pose))
        poses.sort(key=lambda item: item[0])
        trace = np.full((len(poses), 6), np.nan)
        for k, (t, pose) in enumerate(poses):
            try:
                trace[k] = pose_msg_to_array(pose)
            except ValueError as err:        # a non-finite pose: the simulation diverged
                watch.lose(t, str(err))
                continue
            watch.add(t, trace[k])
        return watch, np.array([t for t, _ in poses]), trace


def offline_period_us(kind, seconds=0.2, repeat=2):
    """Return what one control period of the soak's loop costs on this machine now (us).

    The paper's experiment offline under the ``realistic`` preset with
    ``config/<kind>_realistic.yaml`` (the realistic device's step and the wall loop's command:
    what tau_sim and wall_controller each compute per period), timed over ``seconds`` of
    simulated time, best of ``repeat``: beside :data:`REAL_TIME_BUDGET_US`, whether this
    machine can run the loop in real time at all.
    """
    from ..mechanism import Mechanism
    from ..resources import urdf_path
    from ..sim.closed_loop import run_device
    from ..sim.scenario import paper_setup
    mech = Mechanism.from_urdf(urdf_path())
    best = np.inf
    for _ in range(int(repeat)):
        loop, device = paper_setup(mech, kind, sensing='realistic')
        start = time.perf_counter()
        run_device(device, loop.command, seconds)
        best = min(best, time.perf_counter() - start)
    return 1e6 * best / round(seconds / loop.period)


def _start_load(count, niceness=0):
    def lower():
        os.nice(niceness)
    return [subprocess.Popen([sys.executable, '-c', LOAD_CODE], stdin=subprocess.DEVNULL,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                             preexec_fn=lower if niceness else None)
            for _ in range(int(count))]


def _stop_load(procs):
    for proc in procs:
        proc.kill()
    for proc in procs:
        proc.wait()


def _cpu_seconds(pid):
    # user + system CPU time of a running process (Linux /proc), or None
    try:
        fields = pathlib.Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    except (OSError, IndexError):
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def soak_commands(kind, seconds, push_every=3.0, force=5.0, niceness=0,
                  realtime_priority=DEFAULT_REALTIME_PRIORITY):
    """Return the command line of each node a soak starts, by name, in start order.

    Each is the system description's (:func:`.system.node_command`: the variant ``kind``,
    realistic, with tau_sim) with the soak's parameters after the description's: the
    scheduling of ``wall_controller`` and ``tau_sim``, and tau_sim's free mode, ``seconds``
    of simulated time (s), its subscribers to wait for (the controller on ``joint_states``,
    the monitor on ``tcp_pose``) and
    the pushes (:func:`push_profile`). The arguments are :func:`run_soak`'s (not checked
    here).
    """
    realtime = [f'realtime_priority:={int(realtime_priority)}', f'niceness:={int(niceness)}']
    seconds = float(seconds)
    times, wrenches = push_profile(seconds, push_every, force)
    specs = {spec.name: spec for spec in system.node_specs(kind, 'realistic', sim=True)}
    commands = {}
    if kind == 'lqr':
        commands['linearizer'] = system.node_command(specs['linearizer'])
    commands['wall_controller'] = system.node_command(specs['wall_controller'], realtime)
    commands['tau_sim'] = _free_sim_command(specs['tau_sim'], realtime, seconds, times,
                                            wrenches)
    return commands


def _free_sim_command(spec, realtime, seconds, times, wrenches):
    # tau_sim in free mode for ``seconds``, waiting for one state and one pose subscriber
    return system.node_command(
        spec, [*realtime, 'mode:=free', f'duration:={seconds!r}',
               'wait_for_subscribers:=1', 'wait_for_pose_subscribers:=1',
               list_param('disturbance.start_times', times),
               list_param('disturbance.wrenches', wrenches)])


def floor_commands(mech, seconds, niceness=0, realtime_priority=DEFAULT_REALTIME_PRIORITY):
    """Return the command lines of :func:`run_floor`'s nodes by name, in start order.

    ``echo``: the bare node answering on ``joint_commands`` (:mod:`.echo`, ``stamped``)
    with the equilibrium torque of ``mech`` at home (N m, its actuated joints), on sim time
    and at the soak's scheduling, as the wall controller runs; ``tau_sim``: the soak's
    (:func:`soak_commands`) without pushes.
    """
    from .. import dynamics
    realtime = [f'realtime_priority:={int(realtime_priority)}', f'niceness:={int(niceness)}']
    hold = dynamics.equilibrium_torque(mech, mech.q_home)
    names = ', '.join(mech.actuated_joints)
    echo = [sys.executable, '-m', 'tau_haptics_ros.ros.echo', '--ros-args',
            '-p', 'stamped:=true', '-p', f'joint_names:=[{names}]',
            '-p', list_param('effort', hold), '-p', 'use_sim_time:=true']
    for item in realtime:
        echo += ['-p', item]
    spec = system.node_spec('tau_sim', 'lqr', 'realistic', sim=True)
    return {'echo': echo,
            'tau_sim': _free_sim_command(spec, realtime, float(seconds), [0.0], [0.0] * 6)}


def late_fraction(status):
    """Return the states answered later than one period, or never, over all (0..1).

    ``status``: tau_sim's (``steps``, ``answered``, ``answered_late``; missing ones count 0).
    """
    steps = max(int(status.get('steps') or 0), 1)
    late = int(status.get('answered_late') or 0) + steps - int(status.get('answered') or 0)
    return max(late, 0) / steps


def _check_run(what, load, niceness, realtime_priority):
    # a run's load and the nodes' scheduling: whole numbers in their ranges, else ValueError
    if int(load) != load or load < 0:
        raise ValueError(f'{what}: load {load} must be a whole number of processes >= 0')
    for name, value, (low, high) in (('realtime_priority', realtime_priority,
                                      REALTIME_PRIORITY_RANGE),
                                     ('niceness', niceness, NICENESS_RANGE)):
        if int(value) != value or not low <= value <= high:
            raise ValueError(f'{what}: {name} {value} must be a whole number in '
                             f'{low}..{high}')


def run_soak(kind, seconds=60.0, load=2, out_dir='out', progress=None, push_every=3.0,
             force=5.0, load_nice=0, niceness=0,
             realtime_priority=DEFAULT_REALTIME_PRIORITY, period_us=None):
    """Soak one controller over ROS 2 in free mode under load (see the module text).

    Parameters
    ----------
    kind : {'lqr', 'pid'}
    seconds : float
        Simulated time tau_sim runs (s); in free mode about as long in wall time.
    load : int
        Busy processes beside the nodes.
    load_nice : int
        Their niceness (0: the nodes' priority; 19: below it).
    niceness, realtime_priority : int
        The scheduling of ``tau_sim`` and ``wall_controller`` (their parameters of the same
        names, see :mod:`.runner`): a real device's control computer runs its loop above
        its other work. Default SCHED_FIFO 50, niceness left as it is. Where it is refused
        the nodes run at normal priority and ``scheduling`` says why.
    out_dir : path
        Node logs go to ``out_dir/soak/logs_<kind>/``.
    progress : callable, optional
        Called with one line of text at each stage.
    push_every, force : float
        A push of ``force`` N every ``push_every`` s (:func:`push_profile`).
    period_us : float, optional
        :func:`offline_period_us` as the caller measured it just before (default: measured
        here).

    Returns
    -------
    dict
        ``lost`` (bool), ``lost_at_s`` and ``lost_reason`` (the first loss, or None),
        ``max_tcp_dev_mm`` and ``max_tcp_rot_rad`` (largest over the axes after the
        settling time), ``late_commands`` (tau_sim's count of periods at whose tick the
        latest command did not answer the state of the tick before), ``latency_us``
        (``p50``, ``p99``, ``p999``, ``max``: from a state leaving tau_sim to its command
        arriving there, us), ``answered`` and ``answered_late`` (states answered, and later
        than one period), ``late_fraction`` (:func:`late_fraction`), ``faults`` (the
        controller's ``faults_seen``, its last 10 faults: {t_s, reason}) and
        ``fault_count`` (all of them), ``steps``, ``sim_time_s``,
        ``wall_time_s`` (tau_sim's, first state to last), ``real_time_factor``,
        ``mode_counts`` (the controller's statuses per mode), ``controller_mode`` (its
        last), ``assembly_changed_s``, ``done``, ``poses`` (TCP poses received),
        ``first_pose_s`` (the first one's stamp, s of simulated time), ``pushes``,
        ``exited`` (nodes that ended on their own, with their exit codes),
        ``cpu_s`` (CPU seconds each node process and this monitor used, start to end),
        ``offline_period_us`` (:func:`offline_period_us`, measured before the load
        starts: this machine's speed beside :data:`REAL_TIME_BUDGET_US`),
        ``scheduling`` (per node: the outcome of its scheduling parameters, None if none),
        ``matched`` (per node: the peers its last status reported on each topic),
        ``trace`` (the TCP poses received: ``t`` (K,) s and ``pose`` (K, 6) m, rad, in an
        .npz) and ``logs``.

    Raises
    ------
    ValueError
        An unknown controller, or a bad push profile or load.
    TimeoutError
        The controller was not ready, or tau_sim did not start.
    RuntimeError
        A node exited while the soak waited for it.

    The nodes' command lines are :func:`soak_commands`'.
    """
    if kind not in KINDS:
        raise ValueError(f'soak: controller {kind!r}, expected one of {KINDS}')
    _check_run('soak', load, niceness, realtime_priority)
    seconds = float(seconds)
    times, wrenches = push_profile(seconds, push_every, force)
    commands = soak_commands(kind, seconds, push_every, force, niceness, realtime_priority)
    say = progress or (lambda line: None)
    log_dir = pathlib.Path(out_dir) / 'soak' / f'logs_{kind}'
    log_dir.mkdir(parents=True, exist_ok=True)
    env = ros_environment()
    period_us = offline_period_us(kind) if period_us is None else float(period_us)
    say(f'{kind}: one realistic period offline costs {period_us:.0f} us here (a 1 kHz loop '
        f'in these nodes needs at most {REAL_TIME_BUDGET_US:.0f})')
    busy = []
    procs = {}
    try:
        busy = _start_load(load, load_nice)
        say(f'{kind}: {len(busy)} busy processes started')
        # the C++ executor: it serves the 1 kHz poses for a fraction of the Python one's CPU
        with graph_node(f'soak_monitor_{kind}', env, 'events') as (node, executor):
            monitor = _Monitor(node)
            cpu_start = time.process_time()

            def start(name):
                procs[name] = start_node(commands[name], log_dir, name, env)
                monitor.pids[name] = procs[name][0].pid

            def exited():
                return {name: proc.returncode for name, (proc, _) in procs.items()
                        if proc.poll() is not None}

            def wait_for(predicate, limit, what):
                # a node that died ends the wait at once: it will not be ready later
                spin_until(executor, lambda: predicate() or exited(), limit,
                           f'{kind}: {what} within {limit:.0f} s; node logs in {log_dir}')
                if exited():
                    raise RuntimeError(f'{kind}: {what}: nodes exited {exited()}; node logs '
                                       f'in {log_dir}')

            if 'linearizer' in commands:
                start('linearizer')
            start('wall_controller')
            wait_for(lambda: monitor.current('wall_controller').get('ready'), READY_TIMEOUT,
                     'the wall controller was not ready')
            say(f'{kind}: wall_controller ready (holding the TCP at home); starting tau_sim '
                f'(free, realistic, {seconds:g} s, {len(times) // 2} pushes of {force:g} N)')
            start('tau_sim')
            wait_for(lambda: monitor.current('tau_sim').get('started'), READY_TIMEOUT,
                     'tau_sim did not start')
            shown = [-1]

            def sim_done():
                status = monitor.current('tau_sim')
                block = int(status.get('sim_time_s', 0.0) // PROGRESS_EVERY)
                if block != shown[0]:
                    shown[0] = block
                    say(f"{kind}: tau_sim at {status['sim_time_s']:.1f} s simulated "
                        f"({status['steps']} steps, {status['late_commands']} late commands, "
                        f"controller {monitor.current('wall_controller').get('mode')})")
                return bool(status.get('done')) or bool(exited())
            # free mode runs at wall-clock rate, or slower on a loaded machine
            spin_until(executor, sim_done, 3 * seconds + 60.0)
            status = monitor.current('tau_sim')
            if status.get('done'):
                # the last poses, however late the monitor's share of the CPU brings them
                spin_until(executor, lambda: len(monitor.poses) >= status['steps'] + 1,
                           DRAIN_TIMEOUT)
            # the last statuses (a fault reported at the end)
            spin_until(executor, lambda: False, 0.3)
            controller = monitor.current('wall_controller')
            status = monitor.current('tau_sim')
            ended = exited()
            scheduling = {'tau_sim': status.get('scheduling'),
                          'wall_controller': controller.get('scheduling')}
            matched = {'tau_sim': status.get('matched'),
                       'wall_controller': controller.get('matched')}
            mode_counts = dict(monitor.mode_counts)
            cpu = {name: _cpu_seconds(proc.pid) for name, (proc, _) in procs.items()}
            cpu['monitor'] = time.process_time() - cpu_start
            watch, t_trace, trace = monitor.measure()
    finally:
        stop_nodes(list(procs.values()))
        _stop_load(busy)
    trace_path = log_dir / 'tcp_trace.npz'
    np.savez_compressed(trace_path, t=t_trace, pose=trace)
    if status.get('assembly_changed_s') is not None:
        watch.lose(status['assembly_changed_s'], 'the device left its assembly branch')
    sim_time, wall_time = status.get('sim_time_s', 0.0), status.get('wall_time_s')
    result = {
        'controller': kind, 'seconds': seconds, 'load': int(load),
        'lost': watch.lost_at is not None, 'lost_at_s': watch.lost_at,
        'lost_reason': watch.lost_reason,
        'max_tcp_dev_mm': float(watch.max_dev_m.max() * 1e3),
        'max_tcp_rot_rad': float(watch.max_rot_rad.max()),
        'late_commands': status.get('late_commands'),
        'late_run_max': status.get('late_run_max'),
        'late_run_max_at_s': status.get('late_run_max_at_s'),
        'latency_us': status.get('latency_us'), 'answered': status.get('answered'),
        'answered_late': status.get('answered_late'), 'late_fraction': late_fraction(status),
        'faults': controller.get('faults_seen', []), 'fault_count': controller.get('faults'),
        'steps': status.get('steps', 0), 'sim_time_s': sim_time, 'wall_time_s': wall_time,
        'real_time_factor': sim_time / wall_time if wall_time else None,
        'mode_counts': mode_counts, 'controller_mode': controller.get('mode'),
        'assembly_changed_s': status.get('assembly_changed_s'),
        'done': bool(status.get('done')), 'poses': watch.samples,
        'first_pose_s': float(t_trace[0]) if len(t_trace) else None,
        'pushes': len(times) // 2, 'exited': ended, 'cpu_s': cpu,
        'offline_period_us': period_us,
        'niceness': int(niceness), 'realtime_priority': int(realtime_priority),
        'scheduling': scheduling, 'matched': matched,
        'trace': str(trace_path), 'logs': str(log_dir)}
    say(f"{kind}: {'LOST' if result['lost'] else 'held'}: TCP within "
        f"{result['max_tcp_dev_mm']:.3f} mm / {result['max_tcp_rot_rad']:.2e} rad, "
        f"{result['late_commands']} late commands in {result['steps']} steps, RTF "
        f"{result['real_time_factor'] or 0:.2f}, {result['fault_count']} faults")
    return result


def run_soaks(kinds=KINDS, seconds=60.0, load=2, out_dir='out', progress=None, load_nice=0,
              niceness=0, realtime_priority=DEFAULT_REALTIME_PRIORITY):
    """Soak several controllers one after the other (:func:`run_soak`).

    Returns ``{'seconds', 'load', 'load_nice', 'niceness', 'realtime_priority',
    'controllers': {kind: result}}``.
    """
    return {'seconds': float(seconds), 'load': int(load), 'load_nice': int(load_nice),
            'niceness': int(niceness), 'realtime_priority': int(realtime_priority),
            'controllers': {kind: run_soak(kind, seconds, load, out_dir, progress,
                                           load_nice=load_nice, niceness=niceness,
                                           realtime_priority=realtime_priority)
                            for kind in kinds}}


def run_floor(seconds=10.0, load=0, out_dir='out', progress=None, niceness=0,
              realtime_priority=DEFAULT_REALTIME_PRIORITY):
    """Run the soak's real-time loop with the control law taken out: tau_sim and a bare echo.

    tau_sim runs as in :func:`run_soak` (free mode, the realistic preset, ``seconds`` of
    simulated time, SCHED_FIFO ``realtime_priority``), without pushes; in place of the
    linearizer and the wall controller, the ``echo`` node answers each state on
    ``joint_commands`` at once with the gravity torque at home (:func:`floor_commands`),
    at the same scheduling; this process subscribes ``tcp_pose`` as the soak's monitor
    does, beside ``load`` busy processes. What tau_sim measures then is what DDS, rclpy,
    the executors and tau_sim's own period cost this machine: no controller in these nodes
    can answer sooner.

    Returns
    -------
    dict
        ``latency_us`` (``p50``, ``p99``, ``p999``, ``max``, us: from a state leaving
        tau_sim to its answer arriving there), ``answered``, ``answered_late``, ``steps``,
        ``late_fraction`` (states answered later than one period, or never, over all
        states), ``late_commands`` (tau_sim's count), ``real_time_factor``, ``seconds``,
        ``load``, ``scheduling`` (tau_sim's outcome of its scheduling parameters; the echo
        asks for the same), ``cpu_s`` and ``logs``.

    Raises
    ------
    ValueError
        A bad load or scheduling.
    TimeoutError, RuntimeError
        tau_sim did not start, or a node exited while the run waited for it.
    """
    from ..mechanism import Mechanism
    from ..resources import urdf_path
    _check_run('floor', load, niceness, realtime_priority)
    seconds = float(seconds)
    commands = floor_commands(Mechanism.from_urdf(urdf_path()), seconds, niceness,
                              realtime_priority)
    say = progress or (lambda line: None)
    log_dir = pathlib.Path(out_dir) / 'soak' / 'logs_floor'
    log_dir.mkdir(parents=True, exist_ok=True)
    env = ros_environment()
    busy, procs = [], {}
    try:
        busy = _start_load(load, 0)
        with graph_node('soak_monitor_floor', env, 'events') as (node, executor):
            monitor = _Monitor(node)
            cpu_start = time.process_time()
            for name in ('echo', 'tau_sim'):
                procs[name] = start_node(commands[name], log_dir, name, env)
                monitor.pids[name] = procs[name][0].pid

            def ended():
                return {name: proc.returncode for name, (proc, _) in procs.items()
                        if proc.poll() is not None}
            say(f'floor: tau_sim (free, realistic, {seconds:g} s) against the bare echo, '
                f'{len(busy)} busy processes')
            spin_until(executor, lambda: bool(monitor.current('tau_sim').get('done'))
                       or bool(ended()), 3 * seconds + READY_TIMEOUT,
                       f'floor: tau_sim did not finish; node logs in {log_dir}')
            status = monitor.current('tau_sim')
            if not status.get('done'):
                raise RuntimeError(f'floor: nodes exited {ended()}; node logs in {log_dir}')
            cpu = {name: _cpu_seconds(proc.pid) for name, (proc, _) in procs.items()}
            cpu['monitor'] = time.process_time() - cpu_start
    finally:
        stop_nodes(list(procs.values()))
        _stop_load(busy)
    wall_time = status.get('wall_time_s')
    result = {'seconds': seconds, 'load': int(load), 'latency_us': status.get('latency_us'),
              'answered': int(status.get('answered') or 0),
              'answered_late': status.get('answered_late'),
              'steps': status.get('steps'), 'late_fraction': late_fraction(status),
              'late_commands': status.get('late_commands'),
              'real_time_factor': status.get('sim_time_s', 0.0) / wall_time if wall_time
              else None,
              'scheduling': status.get('scheduling'), 'cpu_s': cpu, 'logs': str(log_dir)}
    say(f"floor: p999 {(result['latency_us'] or {}).get('p999', float('nan')):.0f} us, "
        f"late fraction {result['late_fraction']:.4f}")
    return result
