"""The bare echo node, and the real-time floor it gives (``soak.run_floor``).

The floor of the real-time loop is tau_sim in free mode against ``echo`` answering each
state on ``joint_commands`` at once with the gravity torque at home: the loop with the
control law taken out. The bench reports it beside the wall controller's figures
(``rt_echo_*``; ``test_cli`` runs it); here, that the echo answers as the wall controller
does, and that the floor's device is the soak's, held where it starts.
"""

import json
import subprocess
import sys

import numpy as np
import pytest
from sensor_msgs.msg import JointState

from rosutil import node_process
from tau_haptics_ros import dynamics
from tau_haptics_ros.ros.experiment import ros_environment, spin_until
from tau_haptics_ros.ros.soak import floor_commands, soak_commands
from tau_haptics_ros.sim.device import VirtualDevice


def test_the_floor_runs_the_soaks_device_without_pushes_held_by_gravity_torque(tau):
    floor = floor_commands(tau, 4.0)
    soak = soak_commands('lqr', 4.0, push_every=1.5)['tau_sim']

    def without_pushes(command):
        return [arg for arg in command if not arg.startswith('disturbance.')]
    assert without_pushes(floor['tau_sim']) == without_pushes(soak)
    assert 'disturbance.wrenches:=[0.0, 0.0, 0.0, 0.0, 0.0, 0.0]' in floor['tau_sim']
    echo = floor['echo']
    assert 'stamped:=true' in echo and 'use_sim_time:=true' in echo
    assert 'realtime_priority:=50' in echo             # the wall controller's scheduling
    names = next(a for a in echo if a.startswith('joint_names:='))
    assert names == f"joint_names:=[{', '.join(tau.actuated_joints)}]"
    effort = next(a for a in echo if a.startswith('effort:='))
    hold = np.array([float(x) for x in effort[len('effort:=['):-1].split(',')])
    assert np.array_equal(hold, dynamics.equilibrium_torque(tau, tau.q_home))
    # the echo's torque holds the device where it starts: 1 s at rest, to 1e-9 rad
    device = VirtualDevice(tau, 1e-3)
    q0 = device.actuated_state()[0].copy()
    for _ in range(1000):
        device.advance(hold)
    q, qd = device.actuated_state()
    assert np.abs(q - q0).max() < 1e-9 and np.abs(qd).max() < 1e-8, (q - q0, qd)
    assert np.abs(hold).max() > 0.1            # not trivially zero: gravity is there


@pytest.mark.ros
def test_the_stamped_echo_answers_each_state_with_its_stamp_and_efforts(ros_node, tmp_path):
    import rclpy.executors
    answers = []
    ros_node.create_subscription(JointState, 'joint_commands', answers.append, 10)
    pub = ros_node.create_publisher(JointState, 'joint_states', 10)
    executor = rclpy.executors.SingleThreadedExecutor(context=ros_node.context)
    executor.add_node(ros_node)
    with node_process('tau_haptics_ros.ros.echo', '-p', 'stamped:=true',
                      '-p', 'joint_names:=[j1, j2]', '-p', 'effort:=[0.5, -0.25]',
                      log_path=tmp_path / 'echo.log'):
        state = JointState(name=['j0', 'j1', 'j2'], position=[0.0] * 3)
        # answered once both ends have matched: publish until the first answer comes
        assert spin_until(executor, lambda: pub.publish(state) or answers, 30.0, step=0.05)
        for k in range(1, 21):      # one state at a time, as a device sends them
            state.header.stamp.sec, state.header.stamp.nanosec = k, 1000 * k
            pub.publish(state)
            assert spin_until(executor, lambda: answers[-1].header.stamp.sec == k, 10.0,
                              step=0.001), k
    stamps = [(a.header.stamp.sec, a.header.stamp.nanosec) for a in answers
              if a.header.stamp.sec]              # (the states sent while matching: 0)
    assert stamps == [(k, 1000 * k) for k in range(1, 21)]     # one answer per state, in order
    assert all(list(a.name) == ['j1', 'j2'] and list(a.effort) == [0.5, -0.25]
               for a in answers)


@pytest.mark.ros
@pytest.mark.parametrize('args, expected', [
    (('joint_names:=[j1, j2]', 'effort:=[0.5]'), "joint_names ['j1', 'j2'] and effort [0.5]"),
    (('joint_names:=[j1]', 'effort:=[.nan]'), 'effort [nan] must be finite'),
])
def test_a_stamped_echo_with_bad_efforts_refuses_to_start(args, expected):
    cmd = [sys.executable, '-m', 'tau_haptics_ros.ros.echo', '--ros-args', '-p', 'stamped:=true']
    for arg in args:
        cmd += ['-p', arg]
    bad = subprocess.run(cmd, env=ros_environment(), capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and expected in bad.stderr, bad.stderr


@pytest.mark.ros
@pytest.mark.timeout(300)
def test_soak_echo_runs_the_floor_and_every_state_is_answered(tmp_path):
    """``soak --controller echo``: tau_sim against the echo, 1 s; answers by stamp, timed.

    The first states can go unanswered while the echo's side of discovery completes (tau_sim
    starts once its own side has matched), so up to 1 % may be missing; later ones not.
    """
    proc = subprocess.run([sys.executable, '-m', 'tau_haptics_ros', 'soak', '--controller',
                           'echo', '--seconds', '1', '--load', '0', '--out', str(tmp_path),
                           '--json'], env=ros_environment(), capture_output=True, text=True,
                          timeout=240)
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout)
    assert report['steps'] == 1000 and report['answered'] >= 990, report
    lat = report['latency_us']
    assert 0 < lat['p50'] <= lat['p99'] <= lat['p999'] <= lat['max'], lat
    assert 0.0 <= report['late_fraction'] <= 1.0
    assert report['scheduling']['realtime_priority'] == 50
