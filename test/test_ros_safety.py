"""Bad input to the wall_controller node over real DDS: refused, reported, never a wild torque.

The offline logic is tested in test_safety.py; here the same cases go through the node's
topics, its parameter services (the on-set callback) and its start-up.
"""

import subprocess
import sys

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient

from rosutil import node_process, Probe
from tau_haptics_ros import dynamics, kinematics
from tau_haptics_ros.resources import config_path
from tau_haptics_ros.ros.conversions import array_to_pose_msg
from tau_haptics_ros.ros.experiment import ros_environment
from tau_haptics_ros.ros.qos import LATCHED


@pytest.mark.parametrize('override, words', [
    ('torque_limit:=-1.0', 'torque_limit'),
    ('controller:=mpc', "'mpc'"),
    ('pid.damping:=5.0', 'pid.damping'),
    ('joint_names:=[a,b,c,d,e,f]', 'actuated joints'),
])
def test_bad_parameters_refuse_start_up_with_the_reason(override, words):
    cmd = [sys.executable, '-m', 'tau_haptics_ros.ros.wall_controller', '--ros-args',
           '--params-file', str(config_path('pid.yaml')), '-p', override]
    done = subprocess.run(cmd, env=ros_environment(), capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 2, done.stderr
    assert 'refused to start' in done.stderr and words in done.stderr, done.stderr


def _states(tau, n, t0=0.0):
    s = kinematics.tangent_basis(tau, tau.q_home)
    rng = np.random.default_rng(5)
    for k in range(n):
        yield tau.q_home, s @ (1e-4 * rng.normal(size=6)), t0 + 1e-3 * k


def test_node_ignores_bad_states_refuses_bad_setpoints_and_parameters(tau, ros_node, tmp_path):
    log = tmp_path / 'pid.log'
    with node_process('tau_haptics_ros.ros.wall_controller', '--params-file',
                      str(config_path('pid.yaml')), '-p', 'state_timeout:=5.0',
                      log_path=log):
        probe = Probe(ros_node, tau)
        assert probe.wait_for_node(30.0), log.read_text()
        for q, v, t in _states(tau, 5):
            probe.exchange(q, v, t)
        count = len(probe.commands)

        # bad JointStates: no answer at all, a warning naming the problem
        nan = probe.state(tau.q_home, np.zeros(tau.nv), 0.01)
        nan.position[0] = float('nan')
        unknown = probe.state(tau.q_home, np.zeros(tau.nv), 0.01)
        unknown.name[0] = 'not_a_joint'
        back = probe.state(tau.q_home, np.zeros(tau.nv), 0.001)
        short = probe.state(tau.q_home, np.zeros(tau.nv), 0.01)
        short.position = short.position[:-1]
        for msg in (nan, unknown, back, short):
            probe.pub.publish(msg)
        assert probe.spin_until(lambda: probe.status and
                                probe.status['rejected_states'] == 4, 10.0), probe.status
        probe.spin_until(lambda: False, 0.3)
        assert len(probe.commands) == count
        text = log.read_text()
        assert 'non-finite' in text and 'not_a_joint' in text

        # bad set-points: refused, the set-point stays
        before = probe.status['setpoint']
        for pose, quat in (([0.0, 0.0, 0.05, 0.0, 0.0, 0.0], None),
                           ([0.0, 0.0, -0.01, 0.0, 0.0, 0.0], (0.0, 0.0, 0.5, 0.5))):
            msg = PoseStamped(pose=array_to_pose_msg(pose))
            msg.header.frame_id = 'world'
            if quat:
                o = msg.pose.orientation
                o.x, o.y, o.z, o.w = quat
            probe.setpoint_pub.publish(msg)
            probe.spin_until(lambda: False, 0.3)
        assert probe.spin_until(lambda: probe.status['rejected_setpoints'] >= 2, 10.0), \
            probe.status
        assert probe.status['setpoint'] == before
        text = log.read_text()
        assert 'outside the workspace' in text and 'unit quaternion' in text

        # parameters at run time: the on-set callback refuses with the reason ...
        client = AsyncParameterClient(ros_node, 'wall_controller')
        assert client.wait_for_services(10.0)

        def set_(name, value):
            future = client.set_parameters([Parameter(name, value=value)])
            probe.executor.spin_until_future_complete(future, timeout_sec=10.0)
            return future.result().results[0]
        for name, value, words in (('torque_limit', -1.0, 'torque_limit'),
                                   ('lqr.effort_weight', 0.0, 'lqr.effort_weight'),
                                   ('pid.natural_frequency', 0.0, 'natural_frequency'),
                                   ('controller', 'mpc', 'mpc'),
                                   ('joint_names', ['a', 'b', 'c', 'd', 'e', 'f'],
                                    'actuated joints'),
                                   ('urdf', '/tmp/other.urdf', 'read-only')):
            result = set_(name, value)
            assert not result.successful and words in result.reason, result.reason
        # ... and takes a valid change, the node running on
        result = set_('torque_limit', 0.1)
        assert result.successful, result.reason
        answers = [probe.exchange(q, v, t) for q, v, t in _states(tau, 5, 0.1)]
        assert max(np.abs(a).max() for a in answers) <= 0.1 + 1e-12
        assert probe.status['mode'] == 'holding'


def test_node_watchdog_commands_the_safe_torque_then_resumes(tau, ros_node, tmp_path):
    log = tmp_path / 'lqr.log'
    with node_process('tau_haptics_ros.ros.linearizer', log_path=tmp_path / 'lin.log'), \
            node_process('tau_haptics_ros.ros.wall_controller', '--params-file',
                         str(config_path('lqr.yaml')), '-p', 'state_timeout:=0.2',
                         log_path=log):
        probe = Probe(ros_node, tau)
        assert probe.wait_for_node(30.0), log.read_text()
        assert probe.spin_until(lambda: 'LQR designed' in log.read_text(), 40.0)
        # a model of the wrong size on the linearizer's topics: refused, the gains stay
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray
        from tau_haptics_ros.ros.conversions import matrix_to_msg
        pubs = {part: ros_node.create_publisher(kind, f'linear_model/{part}', LATCHED)
                for part, kind in (('A', Float64MultiArray), ('B', Float64MultiArray),
                                   ('operating_point', JointState))}
        assert probe.spin_until(lambda: all(p.get_subscription_count() for p in
                                            pubs.values()), 10.0)
        pubs['A'].publish(matrix_to_msg(np.eye(10)))
        pubs['B'].publish(matrix_to_msg(np.ones((10, 6))))
        pubs['operating_point'].publish(JointState(name=tau.actuated_joints,
                                                   position=[0.0] * 6, effort=[0.0] * 6))
        assert probe.spin_until(lambda: 'linear model refused' in log.read_text(), 10.0)
        assert probe.spin_until(lambda: probe.status['rejected_models'] == 1, 5.0)
        for q, v, t in _states(tau, 3):
            probe.exchange(q, v, t)
        count = len(probe.commands)
        # silence: the node sends the safe torque on its own
        assert probe.spin_until(lambda: len(probe.commands) > count, 5.0)
        assert probe.spin_until(lambda: probe.status and probe.status['mode'] == 'safe', 5.0)
        safe = probe.commands[-1]
        assert np.allclose(safe, dynamics.equilibrium_torque(tau, tau.q_home), atol=1e-6)
        assert 'no trusted joint state' in log.read_text()
        # states again: answered, control resumes from the safe torque
        answer = probe.exchange(tau.q_home, np.zeros(tau.nv), 1.0)
        assert np.abs(answer - safe).max() < 1e-6
        assert probe.spin_until(lambda: probe.status['mode'] == 'holding', 5.0)
        assert 'control resumed' in log.read_text()


def test_a_lost_wall_is_logged_once_and_its_ramp_is_on_the_status(tau, ros_node, tmp_path):
    """A joint held 5 mrad off its set-point: one FAULT line, however long the reaction.

    The fault's text carried the reaction's torque scale once, and the node logged a
    warning at every change of it (80 in a second of a soak's ramp). The scale is now
    ``fault_scale`` on the status, published every tenth of the ramp.
    """
    log = tmp_path / 'pid.log'
    with node_process('tau_haptics_ros.ros.wall_controller', '--params-file',
                      str(config_path('pid.yaml')), '-p', 'state_timeout:=5.0',
                      '-p', 'fault.hold_time:=0.2', '-p', 'fault.ramp_time:=0.2',
                      log_path=log):
        probe = Probe(ros_node, tau)
        assert probe.wait_for_node(30.0), log.read_text()
        still = np.zeros(tau.nv)
        for k in range(150):                 # held past loss.settle_time (0.1 s) at home
            probe.exchange(tau.q_home, still, 1e-3 * k)
        off = tau.q_home.copy()
        off[tau.actuated_idx[0]] += 5e-3     # beyond loss.deviation (1 mrad) from here on
        scales = set()
        for k in range(60):                  # 10 ms apart: the 50 ms, then hold and ramp
            probe.exchange(off, still, 0.15 + 0.01 * k)
            probe.spin_until(lambda: False, 0.002)
            status = probe.status or {}
            if status.get('mode') == 'fault':
                scales.add(status['fault_scale'])
        assert probe.spin_until(lambda: (probe.status or {}).get('fault_scale') == 0.0, 5.0), \
            probe.status
    text = log.read_text()
    assert text.count('FAULT') == 1, text
    assert 'held 0.2 s, then ramped to zero over 0.2 s' in text
    assert probe.status['mode'] == 'fault' and probe.status['faults'] == 1
    assert 1.0 in scales and len(scales) >= 3, scales     # seen ramping down, in steps
