"""The paper's experiment offline and over ROS 2, rosbag-based.

Over ROS the nodes run as processes in lockstep; everything asserted about the ROS run is
computed from the recorded bag alone.
"""

import json
import pathlib

import numpy as np
import pytest
import yaml

from tau_haptics_ros.bag import bag_summary, pose_to_array, read_messages, record_from_bag
from tau_haptics_ros.control.requirements import TABLE_II
from tau_haptics_ros.sim import scenario
from tau_haptics_ros.sim.device import VirtualDevice, WrenchProfile

GOLDEN = pathlib.Path(__file__).parent / 'golden' / 'pid_push'


def test_wrench_profile():
    p = scenario.paper_profile()
    assert np.array_equal(p(0.0), np.zeros(6))
    assert p(0.05)[2] == 5.0 and p(0.2999)[2] == 5.0 and p(0.30)[2] == 0.0
    with pytest.raises(ValueError, match='need 12 wrench values'):
        WrenchProfile([0.0, 1.0], [0.0] * 6)
    with pytest.raises(ValueError, match='must increase'):
        WrenchProfile([1.0, 0.5], [0.0] * 12)


def test_device_saturates_and_holds_the_command(tau):
    dev = VirtualDevice(tau, 1e-3, 4)
    applied = dev.advance([5.0, -5.0, 0.1, 0.0, 0.0, 0.0])
    assert applied.tolist() == [2.0, -2.0, 0.1, 0.0, 0.0, 0.0]
    assert dev.t == pytest.approx(1e-3)


@pytest.fixture(scope='module')
def offline(tau):
    return {kind: scenario.run_experiment(tau, kind)[0] for kind in ('lqr', 'pid')}


def test_offline_experiment_meets_table_ii(offline):
    for kind, rec in offline.items():
        m = scenario.record_metrics(rec)
        assert all(m['disturbance_checks'].values()), (kind, m)
        assert max(m['max_dev_rad']) < TABLE_II['joint_deviation_rad']
        assert m['stiffness_n_per_mm'] > 100  # a stiff wall: > 100 N/mm
        assert rec['closure_residual'] < 1e-6
        # the push really happened and the device came back
        assert max(m['max_dev_rad']) > 1e-6
        assert np.abs(rec['q'][-1] - rec['setpoint']).max() < 0.05 * max(m['max_dev_rad'])
    table = scenario.table_iii(scenario.record_metrics(offline['lqr']),
                               scenario.record_metrics(offline['pid']))
    assert all(r < 1 for r in table['dev_ratio'])      # MIMO deviates less on every joint
    assert all(r < 1 for r in table['torque_ratio'])   # with less torque, as in the paper


@pytest.fixture(scope='module')
def ros_runs(tmp_path_factory):
    from tau_haptics_ros.ros.experiment import run_ros_experiment
    out = tmp_path_factory.mktemp('ros_experiment')
    return {kind: run_ros_experiment(kind, out) for kind in ('lqr', 'pid')}


@pytest.mark.ros
@pytest.mark.parametrize('kind', ['lqr', 'pid'])
def test_ros_experiment_from_the_bag(tau, offline, ros_runs, kind):
    run = ros_runs[kind]
    assert run['missed_steps'] == 0
    record = record_from_bag(run['bag'], tau)
    assert record['counts'] == {'joint_states': 601, 'commands': 601, 'tcp_pose': 601}
    assert record['status']['done'] and record['status']['steps'] == 600
    m = scenario.record_metrics(record)
    assert all(m['disturbance_checks'].values()), m
    assert max(m['tcp_max_rot_rad']) < TABLE_II['tcp_orientation_rad']
    ref = scenario.record_metrics(offline[kind])
    ros_dev, off_dev = np.array(m['max_dev_rad']), np.array(ref['max_dev_rad'])
    assert np.all(np.abs(ros_dev - off_dev) <= np.maximum(0.01 * off_dev, 1e-7))
    assert np.allclose(record['t'], offline[kind]['t'], atol=1e-9)


@pytest.mark.ros
@pytest.mark.parametrize('kind', ['lqr', 'pid'])
def test_bags_open_with_a_standard_reader(ros_runs, kind):
    path = pathlib.Path(ros_runs[kind]['bag'])
    meta = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['storage_identifier'] == 'mcap'
    summary = bag_summary(path)
    counts = {t['topic_metadata']['name']: t['message_count']
              for t in meta['topics_with_message_count']}
    assert counts == {t: c for t, (_, c) in summary.items()}
    assert summary['/joint_states'] == ('sensor_msgs/msg/JointState', 601)
    assert summary['/clock'][0] == 'rosgraph_msgs/msg/Clock'
    if kind == 'lqr':
        assert summary['/linear_model/A'][0] == 'std_msgs/msg/Float64MultiArray'
    statuses = [json.loads(msg.data) for _, _, msg in read_messages(path, ['/tau_sim/status'])]
    assert statuses[-1]['done']
    # one answer per state, stamped with it, the same torques as the ros2_control topic
    states, stamped, plain = [], [], []
    for topic, _, msg in read_messages(path, ['/joint_states', '/joint_commands',
                                              '/effort_controller/commands']):
        if topic == '/effort_controller/commands':
            plain.append(tuple(msg.data))
            continue
        key = (msg.header.stamp.sec, msg.header.stamp.nanosec)
        (states if topic == '/joint_states' else stamped).append(
            key if topic == '/joint_states' else (key, tuple(msg.effort)))
    assert [key for key, _ in stamped] == states
    assert [effort for _, effort in stamped] == plain


@pytest.mark.ros
def test_golden_bag_replayed_into_wall_controller(tau, ros_node, tmp_path):
    """The recorded PID answers must come back: tolerance 1e-9 N m per joint.

    Regenerate with ``python -m tau_haptics_ros golden`` after an intended change of the
    control law or of config/pid.yaml.
    """
    from geometry_msgs.msg import PoseStamped

    from rosutil import LOCKSTEP, node_process, Probe
    from tau_haptics_ros.resources import config_path
    from tau_haptics_ros.ros.conversions import array_to_pose_msg

    states, efforts, setpoints = [], [], []
    for topic, _, msg in read_messages(GOLDEN):
        if topic == '/joint_states':
            states.append(msg)
        elif topic == '/effort_controller/commands':
            efforts.append(np.array(msg.data))
        elif topic == '/wall_setpoint':
            setpoints.append(pose_to_array(msg.pose))
    assert len(states) == len(efforts) >= 100 and setpoints

    log = tmp_path / 'wall_controller.log'
    with node_process('tau_haptics_ros.ros.wall_controller', '--params-file',
                      str(config_path('pid.yaml')), *LOCKSTEP, log_path=log):
        probe = Probe(ros_node, tau)
        assert probe.wait_for_node(30.0), log.read_text()
        msg = PoseStamped(pose=array_to_pose_msg(setpoints[-1]))
        msg.header.frame_id = 'world'
        probe.setpoint_pub.publish(msg)
        assert probe.spin_until(lambda: 'holding the TCP' in log.read_text(), 10.0)
        answers = []
        for state in states:
            header_t = state.header.stamp.sec + 1e-9 * state.header.stamp.nanosec
            answers.append(probe.exchange(np.array(state.position), np.array(state.velocity),
                                          header_t, names=list(state.name)))
    diff = np.abs(np.array(answers) - np.array(efforts))
    assert diff.max() <= 1e-9, diff.max()
    assert np.abs(np.array(efforts)).max() > 0.1  # a real control signal, not zeros


@pytest.mark.ros
def test_the_realistic_device_over_ros_is_the_offline_one(tau, tmp_path):
    """The PIDs on the realistic device: the bag holds what the offline run measured.

    tau_sim publishes the motors as their encoders and drivers report them, so the bag's
    actuated positions are the offline run's ``q_meas`` (whole counts) and its commands the
    offline torques, state for state, through the delay, the friction and the hand.
    """
    from tau_haptics_ros.resources import config_path
    from tau_haptics_ros.ros.experiment import run_ros_experiment, sim_push_args
    push = scenario.push_of('realistic')
    run = run_ros_experiment('pid', tmp_path, config_path('pid_realistic.yaml'),
                             sim_args=sim_push_args(push, 'realistic'))
    assert run['missed_steps'] == 0
    record = record_from_bag(run['bag'], tau)
    offline, _ = scenario.run_experiment(tau, 'pid', sensing='realistic')
    steps = int(round(push['duration_s'] / 1e-3)) + 1
    assert record['counts'] == {'joint_states': steps, 'commands': steps, 'tcp_pose': steps}
    assert np.allclose(record['q'], offline['q_meas'], atol=1e-12, rtol=0)
    assert np.allclose(record['tau'], offline['tau'], atol=1e-9, rtol=0)
    assert np.allclose(record['tcp'], offline['tcp'], atol=1e-12, rtol=0)
