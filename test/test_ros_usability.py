"""What a ROS user meets: parameters described, one subscription per topic, diagnostics.

The nodes run in this process on one rclpy context and talk over real DDS on loopback with
a probe node: ``ros2 param describe`` reads the same descriptors, ``ros2 topic info`` the
same graph.
"""

import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.msg import ParameterType
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from tau_haptics_ros import kinematics
from tau_haptics_ros.control.base import ControllerError
from tau_haptics_ros.control.config import DEFAULTS, load_params
from tau_haptics_ros.control.loop import WallLoop
from tau_haptics_ros.resources import config_path
from tau_haptics_ros.ros.conversions import array_to_pose_msg, pose_msg_to_array
from tau_haptics_ros.ros.linearizer import LinearizerNode
from tau_haptics_ros.ros.qos import LATCHED
from tau_haptics_ros.ros.tau_sim import TauSimNode
from tau_haptics_ros.ros.wall_controller import WallControllerNode

SETPOINT = [0.01, -0.01, 0.005, 0.02, -0.01, 0.03]
#: Each node's enumerations and every value they take.
ENUMS = {'wall_controller': {'controller': ('lqr', 'pid'), 'lqr.estimator': ('none', 'kalman')},
         'linearizer': {'method': ('auto', 'analytic', 'fd')},
         'tau_sim': {'mode': ('lockstep', 'free'), 'sensing': ('ideal', 'realistic')}}
#: Numeric parameters that take any value of their type (no range to declare).
UNBOUNDED = {'disturbance.start_times', 'disturbance.wrenches', 'initial_pose'}
#: Declared by rclpy itself on every node.
RCLPY_OWN = {'use_sim_time', 'start_type_description_service'}


@pytest.fixture
def nodes(ros_node):
    """Create the three nodes on the probe's context; destroy them after the test."""
    made = {'wall_controller': WallControllerNode(context=ros_node.context),
            'linearizer': LinearizerNode(context=ros_node.context),
            'tau_sim': TauSimNode(context=ros_node.context)}
    executor = SingleThreadedExecutor(context=ros_node.context)
    for node in (ros_node, *made.values()):
        executor.add_node(node)
    # before any spin: no device state, no subscriber matched yet
    initial = {name: node._diagnosis()[:2] for name, node in made.items()}
    yield made, executor, initial
    executor.shutdown()
    for node in made.values():
        node.destroy_node()


def _spin(executor, predicate, timeout):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and not predicate():
        executor.spin_once(timeout_sec=0.02)
    return predicate()


def test_every_parameter_of_every_node_says_what_it_is(nodes):
    """Meaning, unit where it has one, a range for numbers, the values of enumerations."""
    made, _, _ = nodes
    for node_name, node in made.items():
        names = sorted(set(node._parameters) - RCLPY_OWN)
        assert len(names) >= 5, (node_name, names)
        for name, desc in zip(names, node.describe_parameters(names)):
            text = desc.description
            assert len(text) >= 15 and 'see config' not in text, (node_name, name, text)
            if desc.type in (ParameterType.PARAMETER_DOUBLE, ParameterType.PARAMETER_INTEGER) \
                    and name not in UNBOUNDED:
                assert desc.floating_point_range or desc.integer_range, (node_name, name)
            for value in ENUMS[node_name].get(name, ()):
                assert f"'{value}'" in text, (node_name, name, value, text)
    # the controller's torque limit is bounded by the URDF's effort limit (TAU: 2 N m)
    ctrl = made['wall_controller']
    limit = ctrl.describe_parameters(['torque_limit'])[0].floating_point_range[0]
    assert limit.to_value == pytest.approx(ctrl.loop.mech.torque_limits.min())
    assert ctrl.describe_parameters(['urdf'])[0].read_only


def test_torque_limit_beyond_the_urdf_effort_limit_is_refused(tau, nodes):
    """Offline and at run time: the reason names the value and the URDF's limit."""
    params = load_params(config_path('pid.yaml'))
    with pytest.raises(ControllerError, match=r"torque_limit: 2\.5 N m exceeds the URDF's"):
        WallLoop(tau, {**params, 'torque_limit': 2.5})
    loop = WallLoop(tau, params)
    with pytest.raises(ControllerError, match='expected at most 2.0'):
        loop.update_params({'torque_limit': 2.5})
    assert loop.params['torque_limit'] == 2.0
    made, _, _ = nodes
    ctrl = made['wall_controller']
    result = ctrl.set_parameters([Parameter('torque_limit', value=2.5)])[0]
    assert not result.successful and 'torque_limit' in result.reason
    assert ctrl.get_parameter('torque_limit').value == 2.0
    assert ctrl.set_parameters([Parameter('torque_limit', value=1.5)])[0].successful
    assert ctrl.loop.controller.torque_limits.max() == 1.5


def test_the_linearizer_serves_its_operating_point_when_it_is_set(tau, ros_node, nodes):
    """``ros2 param set /linearizer operating_point`` re-linearises; a served set-point sets it."""
    made, executor, _ = nodes
    lin = made['linearizer']
    poses = []
    ros_node.create_subscription(PoseStamped, 'linear_model/pose',
                                 lambda m: poses.append(pose_msg_to_array(m.pose)), LATCHED)
    assert _spin(executor, lambda: poses, 20.0)
    assert np.abs(poses[-1] - tau.tcp_home).max() < 1e-9
    assert np.allclose(lin.get_parameter('operating_point').value, tau.tcp_home, atol=1e-12)

    result = lin.set_parameters([Parameter('operating_point', value=SETPOINT)])[0]
    assert result.successful, result.reason
    assert _spin(executor, lambda: np.abs(poses[-1] - SETPOINT).max() < 1e-9, 10.0), poses[-1]
    q = kinematics.inverse_kinematics(tau, np.array(SETPOINT))
    assert np.allclose(lin.model.q0, q[tau.actuated_idx], atol=1e-9)
    assert list(lin.get_parameter('operating_point').value) == SETPOINT
    served = len(poses)

    # a pose the closure cannot reach: refused with the reason, the model and value stay
    result = lin.set_parameters([Parameter('operating_point',
                                           value=[0.0, 0.0, 0.19, 0.0, 0.0, 0.0])])[0]
    assert not result.successful and 'not served' in result.reason, result.reason
    assert list(lin.get_parameter('operating_point').value) == SETPOINT
    _spin(executor, lambda: False, 0.3)
    assert len(poses) == served

    # a served set-point is the parameter's value too
    pub = ros_node.create_publisher(PoseStamped, 'wall_setpoint', 10)
    msg = PoseStamped(pose=array_to_pose_msg([0.0, 0.0, -0.01, 0.0, 0.0, 0.0]))
    msg.header.frame_id = 'world'
    sent = [0.0]

    def taken():
        if time.monotonic() - sent[0] > 0.5:
            pub.publish(msg)
            sent[0] = time.monotonic()
        return lin.get_parameter('operating_point').value[2] == -0.01
    assert _spin(executor, taken, 10.0)
    assert _spin(executor, lambda: abs(poses[-1][2] + 0.01) < 1e-9, 5.0)


def test_one_subscription_per_topic_and_every_set_point_publisher_compatible(ros_node, nodes):
    """A plain (volatile) and a latched set-point publisher: no incompatible QoS, both heard."""
    made, executor, _ = nodes
    listeners = []
    for name, node in made.items():
        topics = [s.topic_name for s in node.subscriptions]
        assert len(topics) == len(set(topics)), (name, sorted(topics))
        listeners += [name] if '/wall_setpoint' in topics else []
    assert {'linearizer', 'wall_controller'} <= set(listeners)
    n = len(listeners)
    incompatible = []
    callbacks = PublisherEventCallbacks(incompatible_qos=incompatible.append)
    plain = ros_node.create_publisher(PoseStamped, 'wall_setpoint', 10,
                                      event_callbacks=callbacks)
    latched = ros_node.create_publisher(PoseStamped, 'wall_setpoint', LATCHED,
                                        event_callbacks=callbacks)
    ctrl = made['wall_controller']
    # both sides of discovery, for both publishers and both nodes
    assert _spin(executor, lambda: plain.get_subscription_count() == n
                 and latched.get_subscription_count() == n
                 and ctrl.setpoint_sub.get_publisher_count() == 2, 20.0)
    infos = ros_node.get_subscriptions_info_by_topic('/wall_setpoint')
    per_node = sorted(i.node_name for i in infos)
    assert per_node == sorted(listeners), per_node     # one subscription per node
    for pub, pose in ((plain, [0.0, 0.0, -0.01, 0.0, 0.0, 0.0]),
                      (latched, [0.0, 0.0, 0.01, 0.0, 0.0, 0.0])):
        msg = PoseStamped(pose=array_to_pose_msg(pose))
        msg.header.frame_id = 'world'
        pub.publish(msg)
        assert _spin(executor, lambda: ctrl.loop.setpoint_pose is not None
                     and abs(ctrl.loop.setpoint_pose[2] - pose[2]) < 1e-12, 10.0)
    _spin(executor, lambda: False, 0.5)
    assert incompatible == []


def test_each_node_reports_on_diagnostics(ros_node, nodes):
    """OK / WARN / ERROR with the mode and counters as key-values, once a second at least."""
    made, executor, initial = nodes
    seen = {}

    def on(msg):
        for status in msg.status:
            seen.setdefault(status.name, []).append(status)
    ros_node.create_subscription(DiagnosticArray, '/diagnostics', on, 50)
    names = {'wall_controller: wall', 'linearizer: linear model',
             'tau_sim: simulated device'}

    def stepped():
        # tau_sim's first 'running' status goes out at once, before its first step: wait
        # for one that has stepped (the next change or the 1 Hz timer)
        last = {kv.key: kv.value for kv in seen['tau_sim: simulated device'][-1].values}
        return int(last.get('steps', 0)) > 0
    assert _spin(executor, lambda: names <= set(seen) and
                 all(len(seen[n]) >= 2 for n in names) and stepped(), 15.0), sorted(seen)
    # before the device ran: the controller and the device wait, each saying for what
    assert initial['wall_controller'][0] == DiagnosticStatus.WARN
    assert 'joint_states' in initial['wall_controller'][1]
    assert initial['tau_sim'][0] == DiagnosticStatus.WARN
    assert 'waiting for' in initial['tau_sim'][1]
    # then tau_sim (lockstep) and the controller run each other: all OK over DDS
    ctrl = seen['wall_controller: wall'][-1]
    values = {kv.key: kv.value for kv in ctrl.values}
    assert ctrl.level == DiagnosticStatus.OK and 'holds the wall' in ctrl.message, ctrl
    assert values['mode'] in ('holding', 'approaching') and values['rejected_states'] == '0'
    assert ctrl.hardware_id == 'tau'
    lin = seen['linearizer: linear model'][-1]
    assert lin.level == DiagnosticStatus.OK and 'serving the model' in lin.message
    sim = seen['tau_sim: simulated device'][-1]
    # (OK, or WARN naming the counters that grew: this process' one executor serves the
    # device and its controller in turn, so some commands answer an earlier state)
    assert sim.message.startswith('running (lockstep)'), sim
    assert (sim.level == DiagnosticStatus.OK) == (sim.message == 'running (lockstep)')
    values = {kv.key: kv.value for kv in sim.values}
    assert int(values['steps']) > 0 and values['started'] == 'true'


def test_every_controller_parameter_has_a_description():
    """The core's table covers every parameter the node declares (no generic fallback)."""
    from tau_haptics_ros.control.config import DESCRIPTIONS
    assert set(DESCRIPTIONS) == set(DEFAULTS)
