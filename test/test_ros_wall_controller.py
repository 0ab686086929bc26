"""The wall_controller node over real DDS, answering JointStates like a device would see it.

The test publishes one JointState at a time and waits for the command (lockstep), so the
node's answers can be compared with the ROS-free WallLoop fed the same states.
"""

import numpy as np
from geometry_msgs.msg import PoseStamped

from rosutil import LOCKSTEP, node_process, Probe
from tau_haptics_ros import kinematics
from tau_haptics_ros.control.config import load_params
from tau_haptics_ros.control.loop import WallLoop
from tau_haptics_ros.linear import linearize
from tau_haptics_ros.resources import config_path
from tau_haptics_ros.ros.conversions import array_to_pose_msg

SETPOINT = [0.0, 0.0, -0.01, 0.0, 0.0, 0.0]


def _states(mech, n=20):
    rng = np.random.default_rng(3)
    s = kinematics.tangent_basis(mech, mech.q_home)
    for k in range(n):
        qa = mech.q_home[mech.actuated_idx] + 1e-4 * rng.normal(size=6)
        q = kinematics.solve_closure(mech, qa, mech.q_home)
        yield q, s @ (1e-3 * rng.normal(size=6)), 1e-3 * k


def _lockstep(probe, loop, mech, states):
    act = mech.actuated_idx
    for q, v, t in states:
        ros = probe.exchange(q, v, t)
        offline = loop.command(q[act], v[act], t)
        assert ros.shape == (6,)
        assert np.abs(ros - offline).max() <= 1e-9, (ros, offline)
    return ros


def test_pid_node_one_command_per_state_matching_offline(tau, ros_node, tmp_path):
    log = tmp_path / 'pid.log'
    with node_process('tau_haptics_ros.ros.wall_controller', '--params-file',
                      str(config_path('pid.yaml')), *LOCKSTEP, log_path=log):
        probe = Probe(ros_node, tau)
        assert probe.wait_for_node(30.0), log.read_text()
        loop = WallLoop(tau, load_params(config_path('pid.yaml')))
        states = list(_states(tau))
        _lockstep(probe, loop, tau, states[:10])
        assert len(probe.commands) == 10  # one per state, nothing more
        before = probe.commands[-1]

        msg = PoseStamped(pose=array_to_pose_msg(SETPOINT))
        msg.header.frame_id = 'world'
        probe.setpoint_pub.publish(msg)
        probe.spin_until(lambda: 'holding the TCP' in log.read_text(), 10.0)
        loop.set_target_pose(SETPOINT)
        last = _lockstep(probe, loop, tau, states[10:])
        assert np.abs(last - before).max() > 1e-3  # the new set-point moved the command

        bad = probe.state(*states[0][:2], 0.5)
        bad.name = bad.name[1:]
        bad.position = bad.position[1:]
        bad.velocity = bad.velocity[1:]
        count = len(probe.commands)
        probe.pub.publish(bad)
        # ignored: no answer (the device keeps the last command), a warning naming the joint
        assert probe.spin_until(lambda: 'rejected' in log.read_text(), 5.0)
        assert len(probe.commands) == count
    text = log.read_text()
    assert 'lacks joints' in text and 'chain1_azimuth' in text


def test_lqr_node_designs_on_the_linearizer_model(tau, ros_node, tmp_path):
    with node_process('tau_haptics_ros.ros.linearizer', log_path=tmp_path / 'lin.log'), \
            node_process('tau_haptics_ros.ros.wall_controller', '--params-file',
                         str(config_path('lqr.yaml')), *LOCKSTEP, log_path=tmp_path / 'lqr.log'):
        probe = Probe(ros_node, tau)
        log = tmp_path / 'lqr.log'
        assert probe.wait_for_node(30.0), log.read_text()
        assert probe.spin_until(lambda: 'LQR designed' in log.read_text(), 40.0), \
            log.read_text()
        loop = WallLoop(tau, load_params(config_path('lqr.yaml')))
        loop.set_model(linearize(tau))
        states = list(_states(tau, 10))
        _lockstep(probe, loop, tau, states)
        assert len(probe.commands) == 10


def test_impedance_node_from_its_parameter_file_renders_the_wall(tau, ros_node, tmp_path):
    """``--params-file config/impedance.yaml``: the offline loop's commands, pushing out."""
    log = tmp_path / 'impedance.log'
    wall = [0.0, 0.0, 0.005, 0.0, 0.0, 0.0]       # 5 mm above home: the states 5 mm deep
    with node_process('tau_haptics_ros.ros.wall_controller', '--params-file',
                      str(config_path('impedance.yaml')), *LOCKSTEP, log_path=log):
        probe = Probe(ros_node, tau)
        assert probe.wait_for_node(30.0), log.read_text()
        msg = PoseStamped(pose=array_to_pose_msg(wall))
        msg.header.frame_id = 'world'
        probe.setpoint_pub.publish(msg)
        assert probe.spin_until(lambda: (probe.status or {}).get('setpoint_pose') is not None,
                                10.0), log.read_text()
        loop = WallLoop(tau, load_params(config_path('impedance.yaml')))
        loop.set_target_pose(wall)
        states = list(_states(tau, 10))
        _lockstep(probe, loop, tau, states)
        assert probe.spin_until(lambda: probe.status.get('mode') == 'holding', 5.0)
    status = probe.status
    assert status['controller'] == 'impedance' and status['designed'] and status['ready']
    assert status['fault'] is None and status['faults'] == 0
    commands = np.array(probe.commands)
    assert commands.shape == (10, 6) and np.all(np.isfinite(commands))
    assert 4e-3 < loop.controller.penetration < 6e-3 and loop.controller.normal_force > 1.0


def test_a_gain_schedule_made_for_other_weights_stops_the_node_at_start_up(tau, tmp_path):
    """The node exits with the reason, naming the weight that differs; no command is sent."""
    import subprocess
    import sys

    from tau_haptics_ros.control.schedule import GainSchedule, design_params, schedule_key
    from tau_haptics_ros.ros.experiment import ros_environment
    params = {**load_params(config_path('lqr.yaml')), 'lqr.position_weight': 1e7}
    axes = [np.array([-1.0, 1.0])] * 6
    stale = GainSchedule(axes, np.zeros((2,) * 6 + (6, 18)),
                         schedule_key(open(tau.source).read(), params), design_params(params))
    path = stale.save(tmp_path / 'other_weights.npz')
    proc = subprocess.run([sys.executable, '-m', 'tau_haptics_ros.ros.wall_controller',
                           '--ros-args', '--params-file', str(config_path('lqr.yaml')),
                           '-p', f'gain_schedule:={path}'], env=ros_environment(),
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert 'refused to start' in proc.stderr and str(path) in proc.stderr
    assert 'lqr.position_weight: 10000000.0 in the file, 100000000.0 here' in proc.stderr
