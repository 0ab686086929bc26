"""The tau_sim node over real DDS: lockstep, missed steps, saturation, free-running mode."""

import json
import os

import numpy as np
import rclpy.executors
from rclpy.duration import Duration
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String

from rosutil import node_process
from tau_haptics_ros.ros.experiment import spin_until
from tau_haptics_ros.ros.qos import LATCHED, RECORD_LATCHED


class SimProbe:
    """Collects joint states and the status; publishes commands.

    It subscribes the states as a recorder does (the device's transient-local history), so
    that none is lost however late its side of discovery completes.
    """

    def __init__(self, node):
        self.states, self.status = [], None
        node.create_subscription(JointState, 'joint_states', self.states.append,
                                 RECORD_LATCHED)
        node.create_subscription(String, 'tau_sim/status',
                                 lambda m: setattr(self, 'status', json.loads(m.data)), LATCHED)
        self.cmd = node.create_publisher(Float64MultiArray, 'effort_controller/commands', 10)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=node.context)
        self.executor.add_node(node)

    def spin_until(self, predicate, timeout):
        return spin_until(self.executor, predicate, timeout, step=0.01)

    def done(self):
        return bool(self.status and self.status['done'])

    def matched(self, topic):
        """Return what the device's side of discovery has matched on ``topic`` (its status)."""
        return (self.status or {}).get('matched', {}).get(topic, 0)

    def all_states(self):
        """Tell whether the device is done and every state it sent (steps + 1) is here."""
        return self.done() and len(self.states) == self.status['steps'] + 1

    def answerer(self, torques, count=None):
        """Return a predicate for :meth:`spin_until` answering each new state, ``count`` at most.

        A state is answered once our commands publisher has matched the device (a command
        sent before would be lost); true when the device is done.
        """
        answered = 0

        def answer():
            nonlocal answered
            if (len(self.states) > answered and (count is None or answered < count)
                    and self.cmd.get_subscription_count() > 0):
                answered += 1
                self.cmd.publish(Float64MultiArray(data=list(torques)))
            return self.done()
        return answer


def test_lockstep_counts_missed_steps_and_saturates(ros_node, tmp_path):
    log = tmp_path / 'sim.log'
    # 13 steps: 10 answered (within the 1 s time-out, however loaded the machine), 3 not
    with node_process('tau_haptics_ros.ros.tau_sim', '-p', 'duration:=0.013', '-p',
                      'command_timeout:=1.0', '-p', 'sensing:=ideal', log_path=log):
        probe = SimProbe(ros_node)
        # answer the first 10 states with too much torque, then stop answering
        assert probe.spin_until(probe.answerer([5.0, -5.0, 0.5, 0.0, 0.0, 0.0], 10), 30.0), \
            log.read_text()
        assert probe.spin_until(probe.all_states, 10.0), (len(probe.states), probe.status)
        bad = Float64MultiArray(data=[1.0, 2.0])
        probe.cmd.publish(bad)
        assert probe.spin_until(lambda: probe.status['bad_commands'] == 1, 10.0), probe.status
    assert 'command ignored: expected 6 finite torques' in log.read_text()
    assert probe.status['steps'] == 13
    assert probe.status['missed_steps'] == 3  # the three steps nobody answered
    assert probe.status['late_commands'] == 0  # lockstep waits for the answer
    assert len(probe.states) == 14
    effort = np.array(probe.states[5].effort)
    names = list(probe.states[5].name)
    assert effort[names.index('chain1_azimuth')] == 2.0      # saturated at the limit
    assert effort[names.index('chain1_elevation')] == -2.0
    assert effort[names.index('chain2_azimuth')] == 0.5
    assert effort[names.index('chain1_elbow')] == 0.0        # passive
    t = [s.header.stamp.sec + 1e-9 * s.header.stamp.nanosec for s in probe.states]
    assert np.allclose(np.diff(t), 1e-3, atol=1e-9)


def test_free_running_on_its_own_defaults_is_the_realistic_device(tau, ros_node, tmp_path):
    """tau_sim started on its own: free running, the realistic device's encoder counts."""
    from tau_haptics_ros.sim.sensing import PRESETS
    with node_process('tau_haptics_ros.ros.tau_sim', '-p', 'mode:=free', '-p',
                      'duration:=0.1', log_path=tmp_path / 'free.log'):
        probe = SimProbe(ros_node)
        assert probe.spin_until(probe.all_states, 30.0), (len(probe.states), probe.status)
    assert probe.status['steps'] == 100 and probe.status['missed_steps'] == 0
    # nobody answers: every period's command (none) misses its state
    assert probe.status['late_commands'] == 100
    assert probe.status['wall_time_s'] > 0
    assert probe.status['sensing'] == 'realistic' and probe.status['assembly_changed_s'] is None
    # make native built the C++ hot path (make NATIVE=0 test: TAU_HAPTICS_NATIVE=0, either)
    assert probe.status['physics_engine'] in (
        ('native',) if os.environ.get('TAU_HAPTICS_NATIVE', '1') != '0' else ('native', 'python'))
    assert len(probe.states) == 101   # at wall-clock rate, the first state and one a step
    # no command: gravity pulls the device away from home
    q0, q1 = np.array(probe.states[0].position), np.array(probe.states[-1].position)
    assert np.abs(q1 - q0).max() > 1e-4
    # the motors as their encoders report them: whole counts from home, offset half a count
    counts = PRESETS['realistic'].encoder_counts_per_rev
    for state in probe.states[::10]:
        names = list(state.name)
        for name, idx, reduction in zip(tau.actuated_joints, tau.actuated_idx,
                                        tau.reductions):
            delta = 2 * np.pi / (counts * reduction)
            level = (state.position[names.index(name)] - tau.q_home[idx]) / delta - 0.5
            assert abs(level - round(level)) < 1e-6, (name, level)


def test_tcp_wrench_moves_the_device_as_offline(tau, ros_node, tmp_path):
    """An external push on tcp_wrench, zero torque: the same motion as the offline device."""
    from geometry_msgs.msg import WrenchStamped
    from tau_haptics_ros.sim.device import VirtualDevice
    push = [0.0, 0.0, 20.0, 0.0, 0.0, 0.5]
    # the first state stays unanswered while the wrench is acknowledged: the device's
    # command time-out must cover that wait however loaded the machine (5 s did not, once,
    # at a load of 7.5 on 2 cores); a miss still fails the test, it only takes longer
    with node_process('tau_haptics_ros.ros.tau_sim', '-p', 'duration:=0.01', '-p',
                      'command_timeout:=30.0', '-p', 'sensing:=ideal',
                      log_path=tmp_path / 'sim.log'):
        probe = SimProbe(ros_node)
        wrench_pub = ros_node.create_publisher(WrenchStamped, 'tcp_wrench', 10)
        # both ends of tcp_wrench matched (ours, and the device's by its status), and the
        # device waiting for the answer to its first state
        assert probe.spin_until(lambda: wrench_pub.get_subscription_count() > 0
                                and probe.matched('tcp_wrench') > 0
                                and len(probe.states) > 0, 30.0), probe.status
        msg = WrenchStamped()
        msg.header.frame_id = 'world'
        (msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z,
         msg.wrench.torque.x, msg.wrench.torque.y, msg.wrench.torque.z) = push
        wrench_pub.publish(msg)
        # acknowledged: in the device's queue before any answer (the first step has it)
        assert wrench_pub.wait_for_all_acked(Duration(seconds=10))
        assert probe.spin_until(probe.answerer([0.0] * 6), 30.0)
        assert probe.spin_until(probe.all_states, 10.0), (len(probe.states), probe.status)
    assert probe.status['missed_steps'] == 0
    device = VirtualDevice(tau, 1e-3)          # the node's default rate, as shipped
    for _ in range(10):
        device.advance(np.zeros(6), push)
    final = probe.states[-1]
    assert np.abs(np.array(final.position) - device.q).max() < 1e-12
    assert np.abs(device.q - tau.q_home).max() > 1e-5  # it did move


def test_a_breakthrough_is_reported_stops_and_assembly(ros_node, tmp_path):
    """40 N along z with no torque: the device reports joints at their stops, a new assembly."""
    log = tmp_path / 'sim.log'
    with node_process('tau_haptics_ros.ros.tau_sim', '-p', 'duration:=0.55', '-p',
                      'command_timeout:=5.0', '-p', 'sensing:=realistic', '-p',
                      'disturbance.start_times:=[0.0]', '-p',
                      'disturbance.wrenches:=[0.0,0.0,40.0,0.0,0.0,0.0]', log_path=log):
        probe = SimProbe(ros_node)
        answered = probe.spin_until(probe.answerer([0.0] * 6), 60.0)
        assert answered, (probe.status, log.read_text())
    status = probe.status
    assert status['missed_steps'] == 0 and status['sensing'] == 'realistic'
    assert status['stop_events'] >= 1            # offline: chain1_ball_x at 0.16 s
    assert status['assembly_changed_s'] is not None and status['assembly_changed_s'] <= 0.55
    assert 'left its assembly branch' in log.read_text()


def _sim_node(context, mode):
    # a tau_sim node in this process on the realistic device, started by hand: its ticks and
    # its command callback are called in order, so the timing is exact and the machine's
    # load plays no part
    from rclpy.parameter import Parameter
    from tau_haptics_ros.ros.tau_sim import TauSimNode
    node = TauSimNode(context=context, namespace=mode, parameter_overrides=[
        Parameter('mode', value=mode), Parameter('sensing', value='realistic'),
        Parameter('duration', value=0.0)])
    node._ready_to_start = lambda: True
    return node


def _answer(node, stamp, torque):
    # the controller's stamped answer to the state of ``stamp``
    from builtin_interfaces.msg import Time
    msg = JointState(name=list(node.command_reader.names), effort=list(torque))
    msg.header.stamp = Time(sec=stamp[0], nanosec=stamp[1])
    node._on_stamped_command(serialize_message(msg))    # as the raw subscription takes it


def test_free_mode_on_time_is_lockstep_and_a_late_command_is_one_more_period(ros_node):
    """Free mode on time gives the lockstep device's states; a late answer costs one period.

    Free mode publishes each state at its tick and lets the command in hand act over the
    next period: that period is the realistic preset's one sample of delay, so answers on
    time give the lockstep device's states exactly; a late answer holds the last command
    one period more, and is counted.
    """
    rng = np.random.default_rng(7)
    torques = [np.zeros(6)] + [rng.uniform(-0.3, 0.3, 6) for _ in range(30)]
    free, lock = _sim_node(ros_node.context, 'free'), _sim_node(ros_node.context, 'lockstep')
    try:
        assert free.device.config.delay_samples == 0   # the tick's timing is the delay
        assert lock.device.config.delay_samples == 1
        free._free_tick()                 # the start: threads and status, no state yet
        assert free.awaited_stamp is None and free.started_at is None
        free._free_tick()                 # state 0 out, then the first period computed
        lock._watch()                     # state 0 out, waiting for its answer
        for k, tau in enumerate(torques):
            assert free.awaited_stamp == lock.awaited_stamp      # state k, both
            _answer(free, free.awaited_stamp, tau)
            free._free_tick()             # state k+1 out (answer k on time), k+2 computed
            _answer(lock, lock.awaited_stamp, tau)   # state k+1 computed and out
            assert free.device.steps == lock.device.steps + 1 == k + 2
            # the state out at this tick is the same on both: the lockstep device's is its
            # current one, the free device's the one before the period it computed ahead
            assert free.state_out[:2] == lock.state_out[:2], k
            assert np.array_equal(free.state_out[2], lock.state_out[2]), k     # position
            assert np.array_equal(free.state_out[3], lock.state_out[3]), k     # velocity
        assert free.late_commands == 0 and lock.late_commands == 0
        q_on_time = free.device.q.copy()
        free._free_tick()                 # no answer to the last state: late
        assert free.late_commands == 1 and free.late_run_max == 1
        # the last command acted one period more: the period after it is computed with it
        assert np.array_equal(free.device.applied, free.device._dac(torques[-1]))
        assert not np.array_equal(free.device.q, q_on_time)
    finally:
        free.destroy_node()
        lock.destroy_node()


def test_free_mode_waits_for_its_pose_subscriber_and_sends_it_every_pose(ros_node, tmp_path):
    """wait_for_pose_subscribers: free mode starts once tcp_pose has matched, pose 0 first.

    Free mode publishes the pose only to the subscribers it has matched; a monitor that
    tau_sim had not matched yet when it started on its joint_states subscribers lost the
    first 620 poses of a soak in CI.
    """
    from geometry_msgs.msg import PoseStamped
    with node_process('tau_haptics_ros.ros.tau_sim', '-p', 'mode:=free', '-p',
                      'duration:=0.1', '-p', 'wait_for_pose_subscribers:=1',
                      log_path=tmp_path / 'free.log'):
        probe = SimProbe(ros_node)
        # the states' subscriber and a command publisher are there: not enough
        assert probe.spin_until(lambda: probe.matched('joint_states') >= 1
                                and probe.matched('effort_controller/commands') >= 1, 30.0)
        probe.spin_until(lambda: False, 2.0)       # START_SETTLE (0.5 s) four times over
        assert probe.status['started'] is False, probe.status
        poses = []
        ros_node.create_subscription(PoseStamped, 'tcp_pose', poses.append, 10)
        assert probe.spin_until(probe.all_states, 30.0), (len(probe.states), probe.status)
        probe.spin_until(lambda: len(poses) == 101, 5.0)
    assert probe.status['steps'] == 100
    stamps = [p.header.stamp.sec + 1e-9 * p.header.stamp.nanosec for p in poses]
    assert len(poses) == 101 and stamps[0] == 0.0 and np.all(np.diff(stamps) > 0), stamps[:3]
    assert 'tcp_pose subscriber' in (tmp_path / 'free.log').read_text()
