"""The wall moved across the workspace: approached at the bounded speed, held, then pushed.

Offline (sim/move.py) and over ROS 2 (ros/move.py: the three nodes as processes, tau_sim in
lockstep, a bag each), for the LQR re-designed on the linearizer's model, the LQR with a
gain schedule file (no linearizer) and the PIDs. What is asserted about a ROS run is
computed from its bag alone. The far pose: [+20, -15, +10 mm; 5, -5, 8 deg] from the TCP's
home, whose largest joint step is 0.118 rad: 0.59 s at the 0.2 rad/s of config/*.yaml.
"""

import time

import numpy as np
import pytest

from tau_haptics_ros.bag import bag_summary
from tau_haptics_ros.control.requirements import TABLE_II
from tau_haptics_ros.control.schedule import GainSchedule
from tau_haptics_ros.sim import move, scenario

OFFSET = np.array([0.020, -0.015, 0.010, np.deg2rad(5), np.deg2rad(-5), np.deg2rad(8)])
#: the runs: (controller, where the LQR's gains at the new pose come from)
RUNS = (('lqr', 'redesign'), ('lqr', 'schedule'), ('pid', 'redesign'))
#: the fastest joint may exceed setpoint_speed by this fraction (the loop lags the ramp's
#: start and catches up: 0.43 % LQR, 1.4 % PIDs measured)
SPEED_MARGIN = 0.05
#: m and rad: "at the pose": a thousandth of Table II's 1 mm and 1e-3 rad. Integral action
#: holds the inverse kinematics' joint solution (solved to 1e-9), so what remains is
#: round-off: 1e-16..2e-13 m measured offline and over ROS
POSE_TOL = 1e-6


@pytest.fixture(scope='module')
def target(tau):
    pose = tau.tcp_home + OFFSET
    assert np.array_equal(tau.workspace.check(pose), pose)      # inside the workspace box
    return pose


@pytest.fixture(scope='module')
def schedule_file(tau, tmp_path_factory):
    start = time.monotonic()
    schedule = GainSchedule.build(tau, scenario.params_for(tau, 'lqr'), levels=2)
    built = time.monotonic() - start
    assert schedule.nodes == 64
    print(f'gain schedule, 64 designs: {built:.1f} s')
    return str(schedule.save(tmp_path_factory.mktemp('schedule') / 'lqr_schedule.npz'))


def _schedule(tau, params, schedule_file):
    """Return the GainSchedule a wall loop with these parameters loads from the file."""
    from tau_haptics_ros.control.loop import WallLoop
    return WallLoop(tau, {**params, 'gain_schedule': schedule_file}).schedule


def _offline_moves(tau, target, schedule_file, sensing='ideal', start=None):
    """Move each of RUNS offline; return (record, loop, move_metrics) by (controller, gains)."""
    out = {}
    for kind, gains in RUNS:
        params = scenario.params_for(tau, kind, sensing)
        schedule = _schedule(tau, params, schedule_file) if gains == 'schedule' else None
        record, loop = move.run_move(tau, kind, target, params, gains, schedule,
                                     sensing=sensing, start=start)
        out[kind, gains] = record, loop, move.move_metrics(record, record['timeline'])
    return out


@pytest.fixture(scope='module')
def offline(tau, target, schedule_file):
    return _offline_moves(tau, target, schedule_file)


def test_the_move_timeline(tau, target):
    timeline = move.move_timeline(tau, target, 0.2)
    step = np.abs(timeline['joint_step_rad']).max()
    assert 0.1 < step < 0.15                                  # a far pose: 0.118 rad
    assert timeline['planned_arrival_s'] == pytest.approx(move.MOVE_AT + step / 0.2)
    assert timeline['t2_s'] >= timeline['planned_arrival_s'] + move.SETTLE + 0.05
    assert timeline['duration_s'] == pytest.approx(timeline['t2_s'] + 0.55)
    with pytest.raises(ValueError, match='outside the workspace'):
        move.move_timeline(tau, target + [0.01, 0, 0, 0, 0, 0], 0.2)
    with pytest.raises(ValueError, match=r'setpoint_speed: 0\.0 rad/s'):
        move.move_timeline(tau, target, 0.0)


@pytest.mark.parametrize('run', RUNS, ids=['-'.join(r) for r in RUNS])
def test_offline_the_far_setpoint_is_approached_at_the_bounded_speed_and_held(offline, run):
    record, loop, m = offline[run]
    speed = loop.params['setpoint_speed']
    timeline = record['timeline']
    # the reference moves exactly at setpoint_speed (its fastest joint), never faster
    assert m['peak_reference_speed_rad_s'] == pytest.approx(speed, rel=1e-9)
    assert speed * (1 - SPEED_MARGIN) < m['peak_joint_speed_rad_s'] < speed * (1 + SPEED_MARGIN)
    # it takes the time the largest joint step needs at that speed (plus the loop's lag)
    step = np.abs(timeline['joint_step_rad']).max()
    assert m['reference_arrival_s'] == pytest.approx(move.MOVE_AT + step / speed, abs=2e-3)
    assert step / speed < m['move_s'] < step / speed + 0.06
    modes = [mode for i, mode in enumerate(record['mode'])
             if i == 0 or record['mode'][i - 1] != mode]
    assert modes == ['holding', 'approaching', 'holding'] and not record['faults']
    assert m['tcp_error_before_push_m'] < POSE_TOL and m['tcp_error_before_push_rad'] < POSE_TOL
    assert m['tcp_error_final_m'] < POSE_TOL and m['tcp_error_final_rad'] < POSE_TOL
    push = m['push']
    assert max(push['max_dev_rad']) > 1e-6                    # the push happened there
    checks = push['disturbance_checks']
    assert checks['joint_deviation'] and checks['tcp_position'] and checks['torque_limit']
    rot = max(push['tcp_max_rot_rad'])
    if run[0] == 'lqr':
        assert m['meets_table_ii_push'] and rot < 0.5 * TABLE_II['tcp_orientation_rad']
    else:
        # measured: the PIDs turn the TCP by 1.009 mrad at this pose, over Table II's 1 mrad
        # (the PIDs fail the orientation check at 417 of the 729 grid poses: README)
        assert not checks['tcp_orientation']
        assert rot < 1.1 * TABLE_II['tcp_orientation_rad']


def test_offline_the_schedule_holds_as_the_redesign_and_the_lqr_beats_the_pids(offline):
    redesign = np.array(offline['lqr', 'redesign'][2]['push']['max_dev_rad'])
    scheduled = np.array(offline['lqr', 'schedule'][2]['push']['max_dev_rad'])
    pid = np.array(offline['pid', 'redesign'][2]['push']['max_dev_rad'])
    # the worst joint's deviation within 1 % (0.11 % measured), every joint's within 5 % of
    # the redesign's at that joint (3.6 % measured at chain2_elevation, the least deviated;
    # 3.9 % at worst over the grid: README)
    assert abs(scheduled.max() - redesign.max()) < 0.01 * redesign.max()
    assert np.all(np.abs(scheduled - redesign) < 0.05 * redesign)
    assert not np.array_equal(scheduled, redesign)        # interpolated, not the design
    assert redesign.max() < 0.5 * pid.max()               # MIMO deviates less (Table III)


@pytest.fixture(scope='module')
def ros_moves(tau, target, schedule_file, tmp_path_factory):
    from tau_haptics_ros.ros.move import move_record_from_bag, run_ros_move
    out_dir = tmp_path_factory.mktemp('ros_move')
    runs = {}
    for kind, gains in RUNS:
        start = time.monotonic()
        run = run_ros_move(kind, out_dir, target, gains, schedule_file)
        record = move_record_from_bag(run['bag'], tau, run['timeline'])
        runs[kind, gains] = run, record, move.move_metrics(record, run['timeline'])
        print(f'{kind} {gains}: {time.monotonic() - start:.1f} s')
    return runs


@pytest.mark.ros
@pytest.mark.timeout(600)
@pytest.mark.parametrize('run', RUNS, ids=['-'.join(r) for r in RUNS])
def test_ros_the_far_setpoint_is_approached_held_and_pushed(tau, ros_moves, offline, run):
    ros, record, m = ros_moves[run]
    steps = int(round(ros['timeline']['duration_s'] / 1e-3))
    assert ros['missed_steps'] == 0 and ros['steps'] == steps
    assert record['counts'] == dict.fromkeys(('joint_states', 'commands', 'tcp_pose'),
                                             steps + 1)
    # the driver published once the device's clock passed t1, and only once
    far = [t for t, p in record['setpoints'] if not np.allclose(p, tau.tcp_home)]
    assert len(far) == 1 and ros['sent_at_s'] >= ros['timeline']['t1_s'] - 1e-9
    assert m['moved_s'] is not None and m['moved_s'] > ros['timeline']['t1_s']
    # approaching, then holding: no fault, no safe state on the way
    modes = [mode for _, mode in record['modes']]
    assert modes[-2:] == ['approaching', 'holding'], modes
    assert not {'fault', 'safe'} & set(modes[modes.index('holding'):]), modes
    assert not record['faults']
    speed = 0.2                                           # config/<kind>.yaml's
    assert m['peak_joint_speed_rad_s'] < speed * (1 + SPEED_MARGIN)
    assert m['arrival_s'] is not None and m['arrival_s'] < ros['timeline']['t2_s'] - 0.05
    assert m['tcp_error_before_push_m'] < POSE_TOL and m['tcp_error_before_push_rad'] < POSE_TOL
    assert m['tcp_error_final_m'] < POSE_TOL and m['tcp_error_final_rad'] < POSE_TOL
    checks = m['push']['disturbance_checks']
    assert checks['joint_deviation'] and checks['tcp_position'] and checks['torque_limit']
    assert checks['tcp_orientation'] is (run[0] == 'lqr')     # PIDs: 1.009 mrad, as offline
    # the ROS run is the offline one: the push's deviation per joint within 1 %, the
    # approach as long (to 5 ms), the same speeds
    off = offline[run][2]
    dev, dev_off = np.array(m['push']['max_dev_rad']), np.array(off['push']['max_dev_rad'])
    assert np.all(np.abs(dev - dev_off) <= np.maximum(0.01 * dev_off, 1e-7)), (dev, dev_off)
    assert abs(m['move_s'] - off['move_s']) <= 5e-3
    assert m['peak_joint_speed_rad_s'] == pytest.approx(off['peak_joint_speed_rad_s'], rel=0.01)


@pytest.mark.ros
@pytest.mark.timeout(600)
def test_ros_where_the_gains_at_the_new_pose_came_from(ros_moves, target):
    from tau_haptics_ros.bag import pose_to_array, read_messages
    bag = ros_moves['lqr', 'redesign'][0]['bag']
    scheduled = bag_summary(ros_moves['lqr', 'schedule'][0]['bag'])
    # the linearizer served home's model (at start-up and for the home set-point), then the
    # far set-point's, which the LQR was re-designed on
    served = [pose_to_array(msg.pose) for _, _, msg in read_messages(bag, ['/linear_model/pose'])]
    assert len(served) >= 2 and np.abs(served[0]).max() < 1e-9
    assert np.allclose(served[-1], target, atol=1e-9)
    # one /linear_model/A per model served; the linearizer serves home twice at start-up
    # (its operating point, then the home set-point), and a recorder whose /pose
    # subscription matched after both (latched, depth 1) holds only the second pose
    assert len(served) <= bag_summary(bag)['/linear_model/A'][1] <= len(served) + 1
    # with the schedule file there is no linearizer, and no model: the schedule alone held
    assert not any(topic.startswith('/linear_model/') for topic in scheduled)
    statuses = ros_moves['lqr', 'schedule'][1]['statuses']
    assert all(s['controller'] == 'lqr' for s in statuses)
    assert not any(s['mode'] == 'waiting_for_model' for s in statuses)


#: the grid's hardest corner for the paper's LQR (1.30 mrad under the push: README)
CORNER = np.array([0.025, 0.025, 0.025, -np.deg2rad(10), np.deg2rad(10), -np.deg2rad(10)])


@pytest.mark.ros
@pytest.mark.timeout(600)
def test_ros_the_workspace_lqr_holds_the_hardest_corner(tau, tmp_path):
    """The far corner of the box with config/lqr_workspace.yaml, offline and over ROS.

    The paper's LQR moved there turns the TCP by 1.30 mrad under the push (Table II: 1);
    the workspace parameters (stiffer weights, the reference trajectory) hold it within.
    """
    from tau_haptics_ros.resources import config_path
    from tau_haptics_ros.ros.move import move_record_from_bag, run_ros_move
    corner = tau.workspace.check(tau.tcp_home + CORNER)
    path = config_path('lqr_workspace.yaml')
    metrics = {}
    for name, params in (('paper', scenario.params_for(tau, 'lqr')),
                         ('workspace', scenario.params_for(tau, 'lqr', path=path))):
        record, _ = move.run_move(tau, 'lqr', corner, params)
        metrics[name] = move.move_metrics(record, record['timeline'])
    assert not metrics['paper']['push']['disturbance_checks']['tcp_orientation']
    off = metrics['workspace']
    assert off['meets_table_ii_push'] and off['tcp_error_before_push_rad'] < POSE_TOL
    run = run_ros_move('lqr', tmp_path, corner, controller_params=path, name='move_corner')
    record = move_record_from_bag(run['bag'], tau, run['timeline'])
    m = move.move_metrics(record, run['timeline'])
    assert run['missed_steps'] == 0 and not record['faults']
    # over ROS the linearizer's model at the corner reaches the LQR 1-4 periods into the
    # approach; the re-designed loop takes over from the measured state, behind the ramp,
    # and its trajectory follows on at setpoint_speed (before the bound: 0.2081-0.2103 rad/s)
    assert m['peak_joint_speed_rad_s'] < 0.2 * (1 + SPEED_MARGIN)
    assert m['tcp_error_before_push_m'] < POSE_TOL and m['tcp_error_before_push_rad'] < POSE_TOL
    assert m['meets_table_ii_push']
    dev, dev_off = np.array(m['push']['max_dev_rad']), np.array(off['push']['max_dev_rad'])
    assert np.all(np.abs(dev - dev_off) <= np.maximum(0.01 * dev_off, 1e-7)), (dev, dev_off)


@pytest.mark.parametrize('delay', [0.001, 0.004, 0.05])
def test_a_model_that_comes_mid_approach_keeps_the_approach_at_its_speed(tau, delay):
    """The corner's model 1 or 4 periods (as over ROS) or 50 ms after its set-point.

    The LQR re-designed mid-approach restarts its trajectory from the measured state, behind
    the ramp; bounded at setpoint_speed until it arrives, it follows on instead of catching
    up: 0.2075-0.2092 rad/s without the bound (offline here, 0.2081-0.2103 over ROS).
    """
    from tau_haptics_ros.resources import config_path
    corner = tau.workspace.check(tau.tcp_home + CORNER)
    params = scenario.params_for(tau, 'lqr', path=config_path('lqr_workspace.yaml'))
    record, loop = move.run_move(tau, 'lqr', corner, params, model_delay=delay)
    m = move.move_metrics(record, record['timeline'])
    assert m['peak_joint_speed_rad_s'] < params['setpoint_speed'] * 1.01
    assert m['meets_table_ii_push'] and m['tcp_error_before_push_rad'] < POSE_TOL
    assert loop.controller.trajectory.max_rate is None          # arrived: steps unbounded


#: the realistic device's runs start here, at rest, away from home (m, rad)
START = np.array([-0.020, 0.010, -0.015, -0.10, 0.05, -0.08])


@pytest.fixture(scope='module')
def realistic_schedule_file(tau, tmp_path_factory):
    schedule = GainSchedule.build(tau, scenario.params_for(tau, 'lqr', 'realistic'), levels=2)
    assert sorted(schedule.terms) == ['ad', 'bd', 'kalman_gain']
    return str(schedule.save(tmp_path_factory.mktemp('schedule') / 'lqr_realistic.npz'))


@pytest.fixture(scope='module')
def realistic(tau, target, realistic_schedule_file):
    return _offline_moves(tau, target, realistic_schedule_file, 'realistic',
                          tau.workspace.check(tau.tcp_home + START))


@pytest.mark.parametrize('run', RUNS, ids=['-'.join(r) for r in RUNS])
def test_on_the_realistic_device_from_a_start_away_from_home(realistic, run):
    """The move on the realistic device (encoders, delay, friction, the hand), from rest away.

    The wall at START, the device resting there with the encoder's limit cycle; at t1 the
    far set-point: approached at the bounded speed, held, pushed through the hand. What the
    encoders allow at the pose: the TCP within a tenth of Table II's limits (one count is up
    to 0.33 mrad of TCP rotation at the box's corners), the push within Table II.
    """
    record, loop, m = realistic[run]
    speed = loop.params['setpoint_speed']
    timeline = record['timeline']
    assert np.allclose(timeline['start'], record['tcp'][0], atol=1e-9)
    assert m['peak_reference_speed_rad_s'] == pytest.approx(speed, rel=1e-9)
    assert speed * (1 - SPEED_MARGIN) < m['peak_joint_speed_rad_s'] < speed * (1 + SPEED_MARGIN)
    step = np.abs(timeline['joint_step_rad']).max()
    assert step > 0.25                                      # farther than from home
    assert m['moved_s'] > move.MOVE_AT and step / speed < m['move_s'] < step / speed + 0.06
    modes = [mode for i, mode in enumerate(record['mode'])
             if i == 0 or record['mode'][i - 1] != mode]
    assert modes == ['holding', 'approaching', 'holding'] and not record['faults']
    for when in ('before_push', 'final'):
        assert m[f'tcp_error_{when}_m'] < 0.1 * TABLE_II['tcp_position_m']
        assert m[f'tcp_error_{when}_rad'] < 0.2 * TABLE_II['tcp_orientation_rad']
    assert max(m['push']['max_dev_rad']) > 1e-5 and m['meets_table_ii_push']


def test_on_the_realistic_device_the_scheduled_kalman_lqr_holds_as_the_redesign(realistic):
    redesign = np.array(realistic['lqr', 'redesign'][2]['push']['max_dev_rad'])
    scheduled = np.array(realistic['lqr', 'schedule'][2]['push']['max_dev_rad'])
    # the worst joint within 5 % or an encoder count (the integral counts whole counts),
    # every joint within two counts or 10 %
    count = 2 * np.pi / (4096 * 80)
    assert abs(scheduled.max() - redesign.max()) < max(0.05 * redesign.max(), count)
    assert np.all(np.abs(scheduled - redesign) < np.maximum(0.1 * redesign, 2 * count))
    assert realistic['lqr', 'schedule'][1].controller.estimator.L is None   # not designed


@pytest.mark.ros
@pytest.mark.timeout(600)
@pytest.mark.parametrize('run', [('lqr', 'schedule'), ('pid', 'redesign')],
                         ids=['lqr-schedule', 'pid'])
def test_ros_on_the_realistic_device_from_a_start_away_from_home(
        tau, target, realistic_schedule_file, tmp_path, run):
    """Over ROS the realistic move is the offline run with the set-point when it was heard.

    The bag's joints are the offline run's encoder readings, count for count, and its
    commands the offline torques: tau_sim in lockstep, the set-point reaching the wall
    controller some periods after the driver sent it. The LQR's terms come
    from the realistic schedule file (no linearizer), the PIDs are designed at their
    set-point.
    """
    from tau_haptics_ros.resources import config_path
    from tau_haptics_ros.ros.move import move_record_from_bag, run_ros_move
    kind, gains = run
    start = tau.workspace.check(tau.tcp_home + START)
    ros = run_ros_move(kind, tmp_path, target, gains, realistic_schedule_file,
                       controller_params=config_path(f'{kind}_realistic.yaml'),
                       sensing='realistic', start=start)
    record = move_record_from_bag(ros['bag'], tau, ros['timeline'])
    assert ros['missed_steps'] == 0 and not record['faults']
    m = move.move_metrics(record, ros['timeline'])
    assert m['arrival_s'] is not None and m['meets_table_ii_push']
    params = scenario.params_for(tau, kind, 'realistic')
    schedule = _schedule(tau, params, realistic_schedule_file) if gains == 'schedule' else None
    # the set-point reaches the wall controller a period or two after the driver published
    # it (DDS on a loaded machine); the offline run with it at that period is the bag's
    period = float(params['period'])
    for lag in range(6):
        heard = round(ros['sent_at_s'] + lag * period, 9)
        offline, _ = move.run_move(tau, kind, target, params, gains, schedule,
                                   sensing='realistic', start=start, t1=heard)
        if np.array_equal(record['q'], offline['q_meas']):
            break
    else:
        raise AssertionError(f"no offline run with the set-point 0..5 periods after it was "
                             f"sent ({ros['sent_at_s']} s) is the bag's")
    assert np.allclose(record['tau'], offline['tau'], atol=1e-9, rtol=0)
