"""The linearizer node over real DDS: latched model, new set-points, unreachable ones."""

import time

import numpy as np
import rclpy.executors
from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from rosutil import node_process
from tau_haptics_ros.linear import linearize
from tau_haptics_ros.ros.conversions import array_to_pose_msg, msg_to_matrix
from tau_haptics_ros.ros.qos import LATCHED

SETPOINT = np.array([0.01, -0.02, 0.015, 0.05, -0.03, 0.02])


def _spin_executor(node, predicate, timeout):
    executor = rclpy.executors.SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and not predicate():
        executor.spin_once(timeout_sec=0.05)
    executor.remove_node(node)
    return predicate()


def test_linearizer_serves_latched_models(tau, ros_node, tmp_path):
    received = {'A': [], 'B': [], 'op': []}
    log = tmp_path / 'linearizer.log'
    with node_process('tau_haptics_ros.ros.linearizer', log_path=log):
        time.sleep(3.0)  # the node has published before anyone listens: latching must work
        ros_node.create_subscription(Float64MultiArray, 'linear_model/A',
                                     lambda m: received['A'].append(msg_to_matrix(m)), LATCHED)
        ros_node.create_subscription(Float64MultiArray, 'linear_model/B',
                                     lambda m: received['B'].append(msg_to_matrix(m)), LATCHED)
        ros_node.create_subscription(JointState, 'linear_model/operating_point',
                                     lambda m: received['op'].append(m), LATCHED)
        assert _spin_executor(ros_node, lambda: received['A'] and received['B']
                              and received['op'], 30.0), log.read_text()
        home = linearize(tau)
        assert np.abs(received['A'][-1] - home.A).max() <= 1e-12 * np.abs(home.A).max()
        assert np.abs(received['B'][-1] - home.B).max() <= 1e-12 * np.abs(home.B).max()
        op = received['op'][-1]
        assert list(op.name) == tau.actuated_joints
        assert np.allclose(op.effort, home.tau0, rtol=0, atol=1e-12)

        # latched, as a user's set-point publisher may be: the linearizer's one volatile
        # subscription matches it too; it hears what is sent once its own side of discovery
        # has matched, so the set-point is sent again until served (the same pose twice is
        # served once)
        pub = ros_node.create_publisher(PoseStamped, 'wall_setpoint', LATCHED)
        msg = PoseStamped(pose=array_to_pose_msg(SETPOINT))
        msg.header.frame_id = 'world'
        assert _spin_executor(ros_node, lambda: pub.get_subscription_count() > 0, 20.0)
        count = len(received['A'])
        sent = [0.0]

        def served():
            if time.monotonic() - sent[0] > 0.5:
                pub.publish(msg)
                sent[0] = time.monotonic()
            return len(received['A']) > count
        assert _spin_executor(ros_node, served, 20.0), log.read_text()
        _spin_executor(ros_node, lambda: False, 1.0)
        assert len(received['A']) == count + 1     # served once, however often it was sent
        moved = linearize(tau, SETPOINT)
        a_new = received['A'][-1]
        assert np.abs(a_new - moved.A).max() <= 1e-9 * np.abs(moved.A).max()
        assert np.abs(a_new - home.A).max() > 1e-3 * np.abs(home.A).max()

        count = len(received['A'])
        far = PoseStamped(pose=array_to_pose_msg([0.4, 0.0, 0.0, 0.0, 0.0, 0.0]))
        far.header.frame_id = 'world'
        pub.publish(far)
        _spin_executor(ros_node, lambda: False, 2.0)
        assert len(received['A']) == count  # nothing new served
        assert np.array_equal(received['A'][-1], a_new)
    text = log.read_text()
    assert 'outside the workspace' in text and 'px = 0.4 m' in text, text


def test_linearizer_params_file_and_validation(tau, tmp_path):
    """The parameter file sets the operating point; bad parameters are refused with a reason."""
    import rclpy
    from rclpy.parameter import Parameter
    from tau_haptics_ros.resources import config_path
    from tau_haptics_ros.ros.linearizer import LinearizerNode

    params = tmp_path / 'lin.yaml'
    text = config_path('linearizer.yaml').read_text()
    pose = [0.0, 0.01, -0.02, 0.0, 0.05, 0.0]
    params.write_text(text.replace('# operating_point: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]',
                                   f'operating_point: {pose}'))
    context = rclpy.Context()
    rclpy.init(args=['--ros-args', '--params-file', str(params)], context=context)
    try:
        node = LinearizerNode(context=context)
        assert np.abs(node.model.pose - pose).max() < 1e-9
        assert np.abs(node.model.A - linearize(tau, pose).A).max() < 1e-9
        result = node.set_parameters([Parameter('method', value='magic')])[0]
        assert not result.successful and "'magic'" in result.reason
        far = [0.5, 0.0, 0.0, 0.0, 0.0, 0.0]
        result = node.set_parameters([Parameter('operating_point', value=far)])
        assert not result[0].successful and 'operating_point' in result[0].reason
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def test_cli_linearize_json():
    import json
    import subprocess
    import sys
    out = subprocess.run([sys.executable, '-m', 'tau_haptics_ros', 'linearize', '--json',
                          '--pose', '0.01', '0', '0', '0', '0', '0.05'],
                         capture_output=True, text=True, check=True, timeout=120)
    data = json.loads(out.stdout)
    for key in ('A', 'B', 'q0', 'tau0', 'poles', 'controllable_rank', 'fd_vs_analytic_rel_err',
                'seconds_analytic', 'seconds_fd'):
        assert key in data
    assert np.array(data['A']).shape == (12, 12) and np.array(data['B']).shape == (12, 6)
    assert data['controllable_rank'] == 12
    assert data['fd_vs_analytic_rel_err'] < 1e-5
    bad = subprocess.run([sys.executable, '-m', 'tau_haptics_ros', 'linearize', '--pose',
                          '0.5', '0', '0', '0', '0', '0'], capture_output=True, text=True,
                         timeout=120)
    assert bad.returncode == 2 and 'unreachable' in bad.stderr
