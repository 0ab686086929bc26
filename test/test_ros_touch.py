"""The touch scenario over ROS 2 (issue 14): the nodes in lockstep, recorded, checked from the bag.

tau_sim runs sim/touch.py's hand (``scenario: touch``), the wall controller the plane wall
(``wall_mode: plane``), the linearizer the LQR's model; everything asserted about a ROS run
is computed from its bag alone (ros/touch.py's ``touch_record_from_bag``), and compared with
the offline run of the same scenario.

The offline twin of a ROS run is ``run_touch`` with the LQR's model at the wall: the
linearizer serves the model at the set-point it hears, so over ROS the LQR is designed at the
wall, where ``run_touch`` by default designs it at the start pose 20 mm off it. With the same
model the bag is the offline run state for state: joint positions, torques and the hand's
force bit for bit (lockstep, and float64 on the wire); the TCP pose to 1e-15 (it crosses as a
quaternion). Against the default offline run (the model at the start) the joints agree to
1e-6 rad and every metric to well within its assertion's margin.

The impedance wall (``controller: impedance``, K = 300 N/m) runs as the wall loop around the
law: its bag is that loop's offline run (:func:`_impedance_loop_twin`) bit for bit over the
whole scenario, and ``run_touch``'s (the bare law) bit for bit until the law first fails to
assemble the measured position, deep in the wall (1.53 s, in the slide): from there the bare
law commands zero torque where the loop holds gravity, and the loop's branch watch calls the
wall lost (1.608 s) where the bare law has none.
"""

import pathlib

import numpy as np
import pytest

from tau_haptics_ros.bag import bag_summary
from tau_haptics_ros.linear import linearize
from tau_haptics_ros.sim.touch import SLIDE_M, PRESS_N, run_touch, touch_metrics
from test_touch import FREE_FORCE_N, TABLE_II_M

KINDS = ('lqr', 'pid')


@pytest.fixture(scope='module', params=KINDS)
def ros_touch(request, tau, tmp_path_factory):
    """Run the touch over ROS (ideal sensing); return the run, the bag's record and metrics."""
    from tau_haptics_ros.ros.touch import run_ros_touch, touch_record_from_bag
    kind = request.param
    run = run_ros_touch(kind, tmp_path_factory.mktemp(f'ros_touch_{kind}'), 'ideal', tau)
    record, loop = touch_record_from_bag(run['bag'], tau, kind)
    return run, record, touch_metrics(record, loop, tau)


@pytest.fixture(scope='module')
def offline_twins(tau):
    """Run the offline touch per controller with the ROS run's model (the LQR's at the wall)."""
    out = {}
    for kind in KINDS:
        model = linearize(tau, tau.tcp_home.copy()) if kind == 'lqr' else None
        record, loop, _ = run_touch(tau, kind, model=model)
        out[kind] = record, touch_metrics(record, loop, tau)
    return out


def _distance(record):
    return (np.asarray(record['tcp'])[:, :3] - record['wall_point']) @ record['normal']


@pytest.mark.ros
@pytest.mark.timeout(600)
def test_over_ros_the_touch_engages_once_and_releases_once(ros_touch):
    run, record, metrics = ros_touch
    steps = int(round(run['duration_s'] / 1e-3))
    assert run['missed_steps'] == 0 and run['steps'] == steps
    assert record['counts'] == dict.fromkeys(('joint_states', 'commands', 'tcp_pose'),
                                             steps + 1)
    summary = bag_summary(run['bag'])
    assert summary['/tau_sim/handle_wrench'] == ('geometry_msgs/msg/WrenchStamped', steps)
    # the proxy's counts (the controller's last status) and the contact in the record agree
    assert metrics['engagements'] == 1 and metrics['releases'] == 1
    engaged = record['engaged'].astype(int)
    assert np.count_nonzero(np.diff(engaged) == 1) == 1
    assert np.count_nonzero(np.diff(engaged) == -1) == 1
    assert metrics['stable'] and not metrics['faults']
    assert metrics['period_cost_us'] is None          # a bag does not time the controller


@pytest.mark.ros
@pytest.mark.timeout(600)
def test_over_ros_the_wall_holds_frees_and_slides(ros_touch):
    run, record, metrics = ros_touch
    assert metrics['max_penetration_mm'] < TABLE_II_M * 1e3
    assert metrics['press_force_n'] == pytest.approx(5.0, abs=0.3)
    assert 0.3 < metrics['free_motion_force_n'] <= FREE_FORCE_N
    assert metrics['slide_mm'] == pytest.approx(SLIDE_M * 1e3, abs=1.0)
    assert metrics['slide_force_n'] < 0.5
    distance = _distance(record)
    assert distance.min() < 0.0 < 0.019 < distance[-1]      # 20 mm in, 20 mm out
    assert record['t_touch_s'] is not None
    phase = np.asarray(record['phase'])
    assert {'approach', 'press', 'slide', 'let_go', 'pull', 'held'} == set(phase)


@pytest.mark.ros
@pytest.mark.timeout(600)
def test_the_bag_is_the_offline_run_with_the_same_model(ros_touch, offline_twins):
    run, record, metrics = ros_touch
    kind = run['kind']
    offline, offline_metrics = offline_twins[kind]
    # stamps cross as integer ns: their seconds are the offline k T to a rounding (1e-16 s)
    assert np.abs(record['t'] - offline['t']).max() < 1e-12
    assert np.array_equal(record['q'], offline['q'])
    assert np.array_equal(record['qd'], offline['qd'])
    assert np.array_equal(record['tau'], offline['tau'])
    assert np.array_equal(record['tcp_wrench'], offline['tcp_wrench'])
    assert np.abs(record['tcp'] - offline['tcp']).max() < 1e-15
    assert np.array_equal(record['engaged'], offline['engaged'])
    assert record['phase'] == offline['phase']
    assert np.array_equal(record['q_start'], offline['q_start'])
    for key, value in offline_metrics.items():
        if key == 'period_cost_us':
            continue
        if isinstance(value, float):
            assert metrics[key] == pytest.approx(value, rel=1e-9, abs=1e-12), key
        else:
            assert metrics[key] == value, key


@pytest.mark.ros
@pytest.mark.timeout(600)
def test_the_lqr_bag_against_the_default_offline_run(tau, ros_touch):
    """The offline default designs the LQR at the start pose: near the ROS run, not equal."""
    run, record, metrics = ros_touch
    if run['kind'] != 'lqr':
        pytest.skip('the PIDs are designed at their set-point either way')
    offline, loop, _ = run_touch(tau, 'lqr')
    reference = touch_metrics(offline, loop, tau)
    assert np.abs(record['q'] - offline['q']).max() < 1e-6          # rad
    assert (metrics['engagements'], metrics['releases']) == (1, 1)
    assert metrics['max_penetration_mm'] == pytest.approx(reference['max_penetration_mm'],
                                                          abs=1e-3)
    assert metrics['free_motion_force_n'] == pytest.approx(reference['free_motion_force_n'],
                                                           abs=1e-3)
    assert metrics['slide_mm'] == pytest.approx(reference['slide_mm'], abs=1e-3)


@pytest.mark.ros
@pytest.mark.timeout(600)
def test_on_the_realistic_device_the_bag_is_the_offline_run(tau, tmp_path):
    """Encoders, delay, friction, DAC and the preset's hand through the nodes: the LQR.

    The bag's actuated positions are what the encoders report (the offline ``q_meas``).
    """
    from tau_haptics_ros.ros.touch import run_ros_touch, touch_record_from_bag
    run = run_ros_touch('lqr', tmp_path, 'realistic', tau)
    assert run['missed_steps'] == 0
    record, loop = touch_record_from_bag(run['bag'], tau, 'lqr', 'realistic')
    metrics = touch_metrics(record, loop, tau)
    offline, offline_loop, _ = run_touch(tau, 'lqr', 'realistic',
                                         model=linearize(tau, tau.tcp_home.copy()))
    assert np.array_equal(record['q'], offline['q_meas'])
    assert np.array_equal(record['tau'], offline['tau'])
    assert np.array_equal(record['tcp_wrench'], offline['tcp_wrench'])
    assert np.array_equal(record['engaged'], offline['engaged'])
    assert (metrics['engagements'], metrics['releases']) == (1, 1) and metrics['stable']
    assert metrics['max_penetration_mm'] < TABLE_II_M * 1e3
    assert metrics['free_motion_force_n'] <= FREE_FORCE_N
    reference = touch_metrics(offline, offline_loop)
    for key in ('max_penetration_mm', 'free_motion_force_n', 'slide_mm', 'slide_force_n',
                'apparent_mass_kg', 'apparent_damping_n_s_per_m'):
        assert metrics[key] == pytest.approx(reference[key], rel=1e-9), key


@pytest.mark.ros
@pytest.mark.timeout(600)
def test_the_command_line_reports_the_ros_touch_with_the_offline_keys(tau, tmp_path, capsys):
    import json
    from tau_haptics_ros.cli import main
    from tau_haptics_ros.sim.touch import touch_report
    status = main(['experiment', '--scenario', 'touch', '--ros', '--controller', 'pid',
                   '--json', '--out', str(tmp_path)])
    report = json.loads(capsys.readouterr().out)
    assert status == 0 and report['scenario'] == 'touch'
    offline = touch_report(tau, ('pid',))
    assert set(report) == set(offline) | {'ros', 'figure'}
    assert report['script'] == offline['script']
    entry = report['controllers']['pid']
    assert set(entry) == set(offline['controllers']['pid'])
    assert (entry['engagements'], entry['releases']) == (1, 1) and entry['stable']
    assert pathlib.Path(report['ros']['pid']['bag'], 'metadata.yaml').exists()
    assert report['ros']['pid']['missed_steps'] == 0
    assert (tmp_path / 'touch_ideal_ros.png').stat().st_size > 10000


# --- the impedance wall over ROS ---------------------------------------------------------


def _impedance_loop_twin(tau):
    """Run the touch offline with the wall loop around the impedance law, as the node runs."""
    from tau_haptics_ros.control.loop import WallLoop
    from tau_haptics_ros.sim.closed_loop import run_device
    from tau_haptics_ros.sim.device import SUBSTEPS, VirtualDevice
    from tau_haptics_ros.sim.touch import touch_device_config, touch_params, touch_start
    wall = tau.tcp_home.copy()
    loop = WallLoop(tau, touch_params(tau, 'impedance'))
    loop.set_target_pose(wall)
    script, _, q_start = touch_start(tau, wall)
    device = VirtualDevice(tau, loop.period, SUBSTEPS, q0=q_start, profile=script,
                           config=touch_device_config('ideal'))
    script.hand = device.hand
    return run_device(device, lambda q, qd, t: loop.command(q, qd, t), script.duration), loop


@pytest.fixture(scope='module')
def ros_impedance_touch(tau, tmp_path_factory):
    """Run the impedance wall's touch over ROS (ideal sensing): the run, record, metrics."""
    from tau_haptics_ros.ros.touch import run_ros_touch, touch_record_from_bag
    run = run_ros_touch('impedance', tmp_path_factory.mktemp('ros_touch_impedance'), 'ideal',
                        tau)
    record, loop = touch_record_from_bag(run['bag'], tau, 'impedance')
    return run, record, touch_metrics(record, loop, tau)


@pytest.mark.ros
@pytest.mark.timeout(600)
def test_the_impedance_bag_is_the_offline_run(tau, ros_impedance_touch):
    run, record, metrics = ros_impedance_touch
    steps = int(round(run['duration_s'] / 1e-3))
    assert run['missed_steps'] == 0 and run['steps'] == steps
    # the wall loop around the law, offline: the bag state for state, the whole run
    twin, loop = _impedance_loop_twin(tau)
    assert np.abs(record['t'] - twin['t']).max() < 1e-12
    for key in ('q', 'qd', 'tau', 'tcp_wrench'):
        assert np.array_equal(record[key], twin[key]), key
    assert np.abs(record['tcp'] - twin['tcp']).max() < 1e-14
    assert [f['t_s'] for f in metrics['faults']] == [f['t_s'] for f in loop.faults]
    # the offline scenario (the bare law): the same until the law first fails to assemble
    # the measured position (it then commands its zero feed-forward, the loop gravity)
    offline, law, _ = run_touch(tau, 'impedance')
    failed = np.flatnonzero(np.all(np.asarray(offline['tau']) == 0.0, axis=1))
    cut = int(failed[0]) if len(failed) else len(offline['t'])
    assert 1.4 < offline['t'][cut - 1] and record['phase'][cut - 1] == 'slide'
    for key in ('q', 'qd', 'tau', 'tcp_wrench', 'engaged'):
        assert np.array_equal(record[key][:cut], np.asarray(offline[key])[:cut]), key
    assert record['phase'] == offline['phase']


@pytest.mark.ros
@pytest.mark.timeout(600)
def test_over_ros_the_impedance_wall_is_soft(tau, ros_impedance_touch):
    """K = 300 N/m: 5 N alone rests 16.7 mm deep; the impact and the press sink far more."""
    run, record, metrics = ros_impedance_touch
    stiffness = 300.0
    distance = _distance(record)
    phase = np.asarray(record['phase'])
    assert metrics['engagements'] == 1
    assert -distance[phase == 'press'].min() > PRESS_N / stiffness > 1e-3
    assert metrics['max_penetration_mm'] > 80.0 > TABLE_II_M * 1e3
    assert metrics['press_force_n'] == pytest.approx(PRESS_N, abs=0.3)
    # the offline run's own numbers (the bare law): as deep before the law's failure
    offline, law, _ = run_touch(tau, 'impedance')
    reference = touch_metrics(offline, law, tau)
    assert reference['max_penetration_mm'] > 80.0 and not reference['stable']
    assert metrics['press_force_n'] == pytest.approx(reference['press_force_n'], rel=1e-9)
    assert not metrics['stable']


@pytest.mark.ros
@pytest.mark.timeout(600)
def test_the_command_line_runs_the_impedance_touch_over_ros(tmp_path, capsys):
    import json
    from tau_haptics_ros.cli import main
    status = main(['experiment', '--scenario', 'touch', '--ros', '--controller', 'impedance',
                   '--json', '--out', str(tmp_path)])
    report = json.loads(capsys.readouterr().out)
    # the impedance baseline reports what it does: no pass or fail of its own
    assert status == 0 and list(report['controllers']) == ['impedance']
    entry = report['controllers']['impedance']
    assert entry['engagements'] == 1 and entry['max_penetration_mm'] > 80.0
    assert entry['proxy_mass_kg'] is None and entry['period_cost_us'] is None
    assert report['ros']['impedance']['missed_steps'] == 0
