"""The paper's experiment over ROS 2: tau_sim, linearizer and wall_controller as processes.

The nodes run as separate processes on loopback, the simulated device in lockstep. This
process records every topic into a rosbag2 (mcap, through rosbags) from rclpy raw
subscriptions, so the bag holds exactly the bytes that went over DDS.

Sequence: start the linearizer (LQR only) and the wall controller; publish the wall
set-point (TCP at home) until the controller reports ready on ``wall_controller/status``;
start tau_sim, which begins once the controller and this recorder subscribe its
``joint_states``; wait for ``tau_sim/status`` to say done, and for every state and its
answer to be recorded (a lockstep run loses none: the recorder takes the device's
transient-local history, see :mod:`.qos`); stop the nodes; write the bag.
"""

import contextlib
import json
import os
import pathlib
import subprocess
import time

import rclpy
from geometry_msgs.msg import PoseStamped, WrenchStamped
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String

from ..bag import visual_messages, write_bag
from ..sim.scenario import push_wrench
from . import system
from .conversions import array_to_pose_msg
from .qos import LATCHED, RECORD_LATCHED, RECORD_VOLATILE
from .runner import make_executor

__all__ = ['TOPICS', 'PER_STATE', 'ros_environment', 'run_ros_experiment', 'sim_push_args',
           'list_param', 'mechanism_args', 'NodeStatuses', 'Recorder', 'start_node',
           'stop_nodes', 'spin_until', 'graph_node', 'experiment_commands']

#: Every topic of the experiment: (message class, rosbag2 type name, transient local: the
#: publisher keeps a history that a late subscriber asks for, see :mod:`.qos`).
TOPICS = {
    '/joint_states': (JointState, 'sensor_msgs/msg/JointState', True),
    '/effort_controller/commands': (Float64MultiArray, 'std_msgs/msg/Float64MultiArray', False),
    '/joint_commands': (JointState, 'sensor_msgs/msg/JointState', False),
    '/tcp_pose': (PoseStamped, 'geometry_msgs/msg/PoseStamped', True),
    '/tcp_wrench': (WrenchStamped, 'geometry_msgs/msg/WrenchStamped', False),
    '/tau_sim/handle_wrench': (WrenchStamped, 'geometry_msgs/msg/WrenchStamped', True),
    '/clock': (Clock, 'rosgraph_msgs/msg/Clock', True),
    '/wall_setpoint': (PoseStamped, 'geometry_msgs/msg/PoseStamped', False),
    '/linear_model/A': (Float64MultiArray, 'std_msgs/msg/Float64MultiArray', True),
    '/linear_model/B': (Float64MultiArray, 'std_msgs/msg/Float64MultiArray', True),
    '/linear_model/C': (Float64MultiArray, 'std_msgs/msg/Float64MultiArray', True),
    '/linear_model/D': (Float64MultiArray, 'std_msgs/msg/Float64MultiArray', True),
    '/linear_model/operating_point': (JointState, 'sensor_msgs/msg/JointState', True),
    '/linear_model/pose': (PoseStamped, 'geometry_msgs/msg/PoseStamped', True),
    '/wall_controller/status': (String, 'std_msgs/msg/String', True),
    '/tau_sim/status': (String, 'std_msgs/msg/String', True),
    '/robot_description': (String, 'std_msgs/msg/String', True),
}


#: The topics with one message per state of a lockstep run (the device's, and the answers).
PER_STATE = ('/joint_states', '/tcp_pose', '/clock', '/effort_controller/commands',
             '/joint_commands')

LOCKSTEP_STATE_TIMEOUT = 5.0  # s: wall_controller's state_timeout in lockstep runs


def ros_environment():
    """Environment for the node processes: DDS on loopback, this run's ROS_DOMAIN_ID."""
    env = dict(os.environ)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env.setdefault('ROS_DOMAIN_ID', str(100 + os.getpid() % 100))
    env['PYTHONUNBUFFERED'] = '1'
    return env


class Recorder:
    """Raw subscriptions to every topic; messages kept as (topic, type, t_ns, bytes).

    Each subscription asks for its publisher's durability (the history of a transient-local
    one, so that nothing is lost to discovery) with a deep queue (:mod:`.qos`).
    """

    def __init__(self, node):
        self.node = node
        self.messages = []
        self.latest = {}
        self.counts = dict.fromkeys(TOPICS, 0)
        for topic, (cls, type_name, transient) in TOPICS.items():
            qos = RECORD_LATCHED if transient else RECORD_VOLATILE
            node.create_subscription(
                cls, topic, lambda data, t=topic, n=type_name: self._store(t, n, data), qos,
                raw=True)

    def _store(self, topic, type_name, data):
        self.messages.append((topic, type_name, time.time_ns(), bytes(data)))
        self.latest[topic] = data
        self.counts[topic] += 1

    def has(self, count, topics=PER_STATE):
        """Tell whether each of ``topics`` has ``count`` messages recorded (no more, no less).

        Raises
        ------
        RuntimeError
            A topic has more than ``count``: a lockstep run answers each state once.
        """
        extra = {t: self.counts[t] for t in topics if self.counts[t] > count}
        if extra:
            raise RuntimeError(f'recorded more than {count} messages: {extra}')
        return all(self.counts[t] == count for t in topics)

    def status(self, topic):
        from rclpy.serialization import deserialize_message
        data = self.latest.get(topic)
        return None if data is None else json.loads(deserialize_message(data, String).data)


def start_node(command, log_dir, name, env):
    """Start a node's command line (:func:`.system.node_command`'s) as a process.

    Returns ``(process, log)``; the output goes to ``log_dir/<name>.log``.
    """
    log = open(pathlib.Path(log_dir) / f'{name}.log', 'w')
    try:
        return subprocess.Popen(list(command), env=env, stdout=log,
                                stderr=subprocess.STDOUT), log
    except BaseException:
        log.close()
        raise


@contextlib.contextmanager
def graph_node(name, env, executor_kind='single'):
    """Yield ``(node, executor)``: a node in a context of its own, in ``env``'s ROS domain.

    ``executor_kind`` is one of :data:`.runner.EXECUTORS`: 'single' (rclpy's Python
    SingleThreadedExecutor) or 'events' (its C++ EventsExecutor, which serves a 1 kHz
    subscription for a fraction of the CPU; serve it with ``spin_once``). The node, its
    executor and the context are shut down when the block ends.
    """
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=int(env['ROS_DOMAIN_ID']))
    node = rclpy.create_node(name, context=context)
    executor = make_executor(executor_kind, context=context)
    executor.add_node(node)
    try:
        yield node, executor
    finally:
        executor.remove_node(node)
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)


def spin_until(executor, predicate, limit, failure=None, step=0.02, tick=None):
    """Spin ``executor`` until ``predicate()`` holds, for at most ``limit`` s; True if it did.

    ``tick``, if given, is called before each check (to keep publishing, say). On time-out
    a ``failure`` message raises TimeoutError with it; without one, False is returned.
    """
    deadline = time.monotonic() + limit
    while True:
        if tick is not None:
            tick()
        if predicate():
            return True
        if time.monotonic() >= deadline:
            if failure is not None:
                raise TimeoutError(failure)
            return False
        executor.spin_once(timeout_sec=step)


def stop_nodes(procs):
    """Stop ``(process, log)`` pairs: SIGTERM, then SIGKILL after 10 s; close the logs."""
    for proc, log in procs:
        if proc.poll() is None:
            proc.terminate()
    for proc, log in procs:
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        log.close()


class NodeStatuses:
    """The latest status of ``wall_controller`` and ``tau_sim``, and whose it is.

    Statuses are latched, so a restarted node's subscribers first hear what its dead
    predecessor said last: each status names its process (``pid``), and only the status of
    the process started last (``pids``) counts (:meth:`current`). Subclasses hear each
    status in :meth:`_noted`. Creating one also offers the wall set-point at ``home`` (a
    TCP pose, m and rad; default TAU's, the origin): the
    nodes' set-point subscriptions are volatile (:data:`~.qos.SETPOINT`), so a latched
    publisher's history does not reach a controller started later; every ``OFFER_EVERY`` s
    (a timer of ``node``'s, served while the caller spins) the set-point is published again
    while the current controller's status does not hold it (``setpoint_pose``), so a
    controller that (re)starts gets it once its side of discovery has matched.
    """

    OFFER_EVERY = 0.2   # s

    NODES = ('wall_controller', 'tau_sim')

    def __init__(self, node, home=None):
        self.status = {}          # node name -> its latest status, whichever process sent it
        self.pids = {}            # node name -> pid of the process started last
        for name in self.NODES:
            node.create_subscription(String, f'/{name}/status',
                                     lambda m, n=name: self._on_status(n, m), LATCHED)
        self.home_pose = [0.0] * 6 if home is None else [float(v) for v in home]
        self.home = PoseStamped(pose=array_to_pose_msg(self.home_pose))
        self.home.header.frame_id = 'world'
        self.setpoint_pub = node.create_publisher(PoseStamped, '/wall_setpoint', LATCHED)
        self.setpoint_pub.publish(self.home)
        node.create_timer(self.OFFER_EVERY, self._offer_setpoint)

    def _offer_setpoint(self):
        held = self.current('wall_controller').get('setpoint_pose')
        if held is None or max(abs(a - b) for a, b in zip(held, self.home_pose)) > 1e-9:
            self.setpoint_pub.publish(self.home)

    def current(self, name):
        """Return the latest status of the ``name`` process started last ({} if none yet)."""
        status = self.status.get(name, {})
        return status if status.get('pid') == self.pids.get(name) else {}

    def _on_status(self, name, msg):
        self.status[name] = json.loads(msg.data)
        self._noted(name)

    def _noted(self, name):
        """Hear that ``name``'s status (``self.status[name]``) just came."""


def list_param(name, values):
    """Return a ``name:=[v0, v1, ...]`` parameter of floats, exactly as Python prints them."""
    return f"{name}:=[{', '.join(repr(float(v)) for v in values)}]"


def mechanism_args(mech, params):
    """Return the nodes' ``name:=value`` parameters for a mechanism and a wall pose.

    ``{'linearizer': [...], 'wall_controller': [...], 'tau_sim': [...]}``: the URDF for
    all three (they share one), the joints and torque limit of ``params`` (a flat
    parameter dict, :func:`~tau_haptics_ros.sim.scenario.params_for`'s) for the controller.
    """
    urdf = f'urdf:={mech.source}'
    names = ', '.join(params['joint_names'])
    return {'linearizer': [urdf], 'tau_sim': [urdf],
            'wall_controller': [urdf, f'joint_names:=[{names}]',
                                f"torque_limit:={float(params['torque_limit'])!r}"]}


def sim_push_args(push, sensing):
    """Return tau_sim's parameters (``name:=value``) for a push and a sensing preset.

    ``push`` is a dict like :data:`~tau_haptics_ros.sim.scenario.PUSH` (or with a
    ``wrench``); the parameters go over tau_sim's file.
    """
    wrench = push_wrench(push)
    return [f'sensing:={sensing}', f"duration:={push['duration_s']}",
            f"disturbance.start_times:=[{push['start_s']},{push['stop_s']}]",
            'disturbance.wrenches:=[' + ','.join(str(float(v)) for v in [*wrench] + [0.0] * 6)
            + ']']


def experiment_commands(kind, controller_params=None, sim_params=None, sim_args=(), pose=None,
                        node_args=None, linearizer=None, sensing='ideal'):
    """Return the command line of each node the experiment starts, by name, in start order.

    Each is the system description's (:func:`.system.node_command`: the variant ``kind``,
    ``sensing``, with tau_sim) with the experiment's parameters after the description's:
    the wall controller's lockstep watchdog, tau_sim's subscribers to wait for (the
    controller and the recorder), then ``sim_args``, ``pose``'s and ``node_args``'.
    ``controller_params`` and ``sim_params`` replace the description's parameter file of the
    wall controller and of tau_sim. The arguments are :func:`run_ros_experiment`'s.
    """
    linearizer = kind == 'lqr' if linearizer is None else linearizer
    extra = {name: list(args) for name, args in (node_args or {}).items()}
    if pose is not None:
        extra.setdefault('linearizer', []).append(list_param('operating_point', pose))
        extra.setdefault('tau_sim', []).append(list_param('initial_pose', pose))
    specs = {spec.name: spec for spec in system.node_specs(kind, sensing, sim=True)}
    commands = {}
    if linearizer:
        commands['linearizer'] = system.node_command(specs['linearizer'],
                                                     extra.get('linearizer', []))
    # lockstep: the device waits for each answer, so no wall-clock gap is a lost state;
    # the watchdog is set beyond any such wait (the fault tests set their own)
    commands['wall_controller'] = system.node_command(
        specs['wall_controller'],
        [f'state_timeout:={LOCKSTEP_STATE_TIMEOUT}', *extra.get('wall_controller', [])],
        files=[controller_params] if controller_params else None)
    commands['tau_sim'] = system.node_command(
        specs['tau_sim'], ['wait_for_subscribers:=2', *sim_args, *extra.get('tau_sim', [])],
        files=[sim_params] if sim_params else None)
    return commands


def run_ros_experiment(kind, out_dir, controller_params=None, sim_params=None, timeout=120.0,
                       progress=None, sim_args=(), pose=None, node_args=None, name=None,
                       linearizer=None, during=None, sensing='ideal', setpoint=None,
                       ready=None):
    """Run the experiment for one controller over ROS 2; return the bag path and a summary.

    Parameters
    ----------
    kind : {'lqr', 'pid'}
    out_dir : path
        The bag is written to ``out_dir/<kind>_bag`` (replaced if present), node logs to
        ``out_dir/logs_<kind>/``.
    controller_params, sim_params : path, optional
        Parameter files (default: the system description's, :mod:`.system`: the installed
        config/<kind>.yaml for the ideal device, config/<kind>_realistic.yaml for the
        realistic one, and config/tau_sim.yaml).
    progress : callable, optional
        Called with one line of text at each stage.
    sim_args : sequence of str
        ``name:=value`` parameters of tau_sim over its file (``sensing:=realistic``, a push).
    pose : array_like, optional
        The wall's TCP pose (m, rad): the set-point published, the linearizer's operating
        point and where tau_sim starts the device at rest. Default TAU's home, the origin.
    node_args : dict, optional
        More ``name:=value`` parameters per node name (:func:`mechanism_args`).
    name : str, optional
        The run's name in the bag's and logs' folder names (default ``kind``).
    linearizer : bool, optional
        Start the linearizer (default: for the LQR).
    during : callable, optional
        Called as ``during(recorder, setpoint_pub)`` while tau_sim runs, after every
        callback this process serves (a driver: publish a set-point once the simulated time
        passes some value, say; ``recorder.latest['/clock']`` holds the latest /clock's
        bytes). ``setpoint_pub`` is the latched ``/wall_setpoint`` publisher.
    sensing : {'ideal', 'realistic'}
        The system description's variant (:func:`.system.node_specs`): the controller's
        default file and tau_sim's preset (``sim_args`` go over it).
    setpoint : array_like, optional
        The wall set-point published (TCP pose, m and rad), when it is not ``pose`` (the
        touch scenario: the device starts off the wall); default ``pose``.
    ready : callable, optional
        ``ready(status)``: whether the wall controller's status (parsed) lets tau_sim start;
        default its ``ready`` (a plane wall has no set-point in joints before the first
        state: the touch scenario asks for the plane held and the law designed).

    The nodes' command lines are :func:`experiment_commands`'. With a hand on the device
    (tau_sim's status ``hand``) the run also waits for one ``/tau_sim/handle_wrench`` per
    period.
    """
    say = progress or (lambda line: None)
    out_dir = pathlib.Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    name = name or kind
    bag_path = out_dir / f'{name}_bag'
    if bag_path.exists():
        import shutil
        shutil.rmtree(bag_path)
    log_dir = out_dir / f'logs_{name}'
    linearizer = kind == 'lqr' if linearizer is None else linearizer
    log_dir.mkdir(exist_ok=True)
    env = ros_environment()
    commands = experiment_commands(kind, controller_params, sim_params, sim_args, pose,
                                   node_args, linearizer, sensing)

    with graph_node('experiment_recorder', env) as (node, executor):
        recorder = Recorder(node)
        # sent again until the controller is ready (its subscription is volatile: a latched
        # publisher's history does not reach it)
        setpoint_pub = node.create_publisher(PoseStamped, '/wall_setpoint', LATCHED)
        procs = []
        start = time.monotonic()

        def wait_for(predicate, limit, what):
            spin_until(executor, predicate, limit,
                       f'{kind}: {what} within {limit:.0f} s; node logs in {log_dir}')

        try:
            if linearizer:
                procs.append(start_node(commands['linearizer'], log_dir, 'linearizer', env))
            procs.append(start_node(commands['wall_controller'], log_dir, 'wall_controller',
                                    env))
            say(f'{name}: started {"linearizer and " if linearizer else ""}wall_controller')
            held = pose if setpoint is None else setpoint
            home = PoseStamped(pose=array_to_pose_msg([0.0] * 6 if held is None else held))
            home.header.frame_id = 'world'
            last_pub = [0.0]

            def controller_ready():
                if time.monotonic() - last_pub[0] > 0.5 and setpoint_pub.get_subscription_count():
                    setpoint_pub.publish(home)
                    last_pub[0] = time.monotonic()
                status = recorder.status('/wall_controller/status')
                return bool(status and (status['ready'] if ready is None else ready(status)))
            wait_for(controller_ready, 60.0, 'the wall controller was not ready')
            say(f'{kind}: wall_controller ready (holding the TCP at home); starting tau_sim')
            procs.append(start_node(commands['tau_sim'], log_dir, 'tau_sim', env))
            shown = [-1]

            def sim_done():
                status = recorder.status('/tau_sim/status')
                if status and status['started'] and status['steps'] // 200 != shown[0]:
                    shown[0] = status['steps'] // 200
                    say(f"{kind}: tau_sim at {status['sim_time_s']:.3f} s simulated "
                        f"({status['steps']} steps, {status['missed_steps']} missed)")
                return bool(status and status['done'])
            spin_until(executor, sim_done, timeout,
                       f'{kind}: tau_sim did not finish within {timeout:.0f} s; node logs in '
                       f'{log_dir}',
                       tick=None if during is None else lambda: during(recorder, setpoint_pub))
            status = recorder.status('/tau_sim/status')
            # every state (steps + the initial one) and its answer, however late the
            # recorder's share of the CPU brings them in (a lockstep run loses none)
            states = status['steps'] + 1
            # and, with a hand, its wrench over each period (one fewer: none after the last)
            wrenches = status['steps'] if status.get('hand') else 0

            def complete():
                return (recorder.has(states)
                        and recorder.has(wrenches, ('/tau_sim/handle_wrench',)))
            if not spin_until(executor, complete, 15.0):
                counts = {t: recorder.counts[t] for t in (*PER_STATE, '/tau_sim/handle_wrench')}
                raise RuntimeError(f'{kind}: the recording lost messages of the lockstep run: '
                                   f'{states} states, recorded {counts}; logs in {log_dir}')
        finally:
            stop_nodes(procs)
    # and /tf from the recorded joint states, so that a viewer draws the device moving
    write_bag(bag_path, recorder.messages + visual_messages(recorder.messages))
    wall = time.monotonic() - start
    say(f'{kind}: bag written to {bag_path} ({len(recorder.messages)} messages, {wall:.1f} s)')
    return {'bag': str(bag_path), 'missed_steps': status['missed_steps'],
            'steps': status['steps'], 'wall_time_s': wall, 'logs': str(log_dir)}
