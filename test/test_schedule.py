"""Gains scheduled over the workspace: designed at the nodes of a grid, interpolated between.

At a node the schedule's K is that node's design, exactly; between nodes it is the
multilinear interpolation (checked against SciPy's RegularGridInterpolator, an independent
implementation); a file made for another mechanism or other weights is refused; the wall
loop holds a set-point with a scheduled K at once, without a model.
"""

import numpy as np
import pytest
from scipy.interpolate import RegularGridInterpolator

from tau_haptics_ros.control import sampled
from tau_haptics_ros.control.base import ControllerError
from tau_haptics_ros.control.config import build_controller, load_params
from tau_haptics_ros.control.loop import WallLoop
from tau_haptics_ros.control.schedule import GainSchedule, schedule_key
from tau_haptics_ros.linear import linearize
from tau_haptics_ros.resources import config_path
from tau_haptics_ros.sim import scenario

PARAMS = load_params(config_path('lqr.yaml'))
REALISTIC = load_params(config_path('lqr_realistic.yaml'))
BETWEEN = np.array([0.01, -0.012, 0.007, 0.05, -0.08, 0.1])     # m, rad: not a node


@pytest.fixture(scope='module')
def schedule(tau):
    return GainSchedule.build(tau, PARAMS, levels=2)


def test_a_node_gets_its_own_design(tau, schedule):
    corner = np.array([a[-1] for a in schedule.axes[:3]] + [a[0] for a in schedule.axes[3:]])
    design = build_controller(PARAMS, linearize(tau, corner)).gain
    assert np.array_equal(schedule.gain_at(corner), design)


def test_between_nodes_the_interpolation_is_multilinear(tau, schedule):
    reference = RegularGridInterpolator(schedule.axes, schedule.gains)(BETWEEN)[0]
    assert np.allclose(schedule.gain_at(BETWEEN), reference, rtol=1e-12, atol=1e-9)
    # and near the design at the pose: 1.6 % of the largest gain at worst on 30 poses (README)
    design = build_controller(PARAMS, linearize(tau, BETWEEN)).gain
    error = np.abs(schedule.gain_at(BETWEEN) - design).max() / np.abs(design).max()
    assert 1e-6 < error < 0.02
    with pytest.raises(ValueError, match='outside the scheduled box'):
        schedule.gain_at(BETWEEN + [0.02, 0, 0, 0, 0, 0])


def test_a_schedule_file_is_for_one_mechanism_and_one_set_of_weights(tau, schedule, tmp_path):
    path = schedule.save(tmp_path / 'lqr_schedule.npz')
    loaded = GainSchedule.load(path, schedule.key)
    assert np.array_equal(loaded.gain_at(BETWEEN), schedule.gain_at(BETWEEN))
    other = schedule_key(open(tau.source).read(), {**PARAMS, 'lqr.position_weight': 1e7})
    with pytest.raises(ControllerError, match='made for another mechanism or other '
                                              'parameters'):
        GainSchedule.load(path, other)
    with pytest.raises(ControllerError, match='not readable'):
        GainSchedule.load(tmp_path / 'missing.npz')
    with pytest.raises(ControllerError, match="only the LQR is scheduled, got controller "
                                              "'pid'"):
        GainSchedule.build(tau, load_params(config_path('pid.yaml')), levels=2)


def test_the_loop_holds_a_new_setpoint_with_scheduled_gains_at_once(tau, schedule):
    loop = WallLoop(tau, PARAMS)
    loop.set_schedule(schedule)
    loop.set_target_pose(BETWEEN)
    assert loop.designed and not loop.fallback
    assert np.array_equal(loop.controller.gain, schedule.gain_at(BETWEEN))
    with pytest.raises(ControllerError, match='a gain schedule serves the LQR; this loop runs '
                                              'pid'):
        WallLoop(tau, load_params(config_path('pid.yaml'))).set_schedule(schedule)


def test_the_push_with_scheduled_gains_is_the_redesign_s(tau, schedule):
    scheduled, loop = scenario.run_experiment(tau, 'lqr', pose=BETWEEN, schedule=schedule)
    redesign, _ = scenario.run_experiment(tau, 'lqr', pose=BETWEEN)
    dev_s = np.abs(scheduled['q'] - scheduled['q'][0]).max()
    dev_r = np.abs(redesign['q'] - redesign['q'][0]).max()
    assert not loop.faults and loop.mode == 'holding'
    assert abs(dev_s - dev_r) < 0.05 * dev_r            # within 5 % of the redesign's


def test_relinearising_at_a_new_pose_gives_the_design_from_scratch_there(tau):
    """A loop moved to a new pose and given the model there has the gains a new design has."""
    loop = WallLoop(tau, PARAMS)
    loop.set_model(linearize(tau))
    loop.set_target_pose(tau.tcp_home)
    loop.command(tau.q_home[tau.actuated_idx], np.zeros(6), 0.0)
    loop.set_target_pose(BETWEEN)
    model = linearize(tau, BETWEEN)
    assert loop.set_model(model)
    fresh = build_controller(PARAMS, linearize(tau, BETWEEN))
    assert np.array_equal(loop.controller.gain, fresh.gain)
    assert not np.allclose(fresh.gain, build_controller(PARAMS, linearize(tau)).gain,
                           rtol=1e-3)                    # the pose matters


def test_the_key_is_the_urdf_and_the_design_not_the_run(tau, tmp_path):
    """Only what changes K enters the key: the URDF's text, the lqr.* weights, the period..."""
    text = open(tau.source).read()
    key = schedule_key(text, PARAMS)
    for name, value in (('setpoint_speed', 0.5), ('state_timeout', 5.0), ('world_frame', 'map'),
                        ('gain_schedule', '/some/file.npz'), ('urdf', '/other/path.urdf'),
                        ('workspace.half_side', 0.01), ('loss.deviation', 2e-3),
                        ('pid.natural_frequency', 50.0), ('lqr.position_weight', int(1e8))):
        assert schedule_key(text, {**PARAMS, name: value}) == key, name
    for name, value in (('lqr.position_weight', 1e7), ('lqr.integral_weight', 2e12),
                        ('period', 0.002), ('torque_limit', 1.5), ('controller', 'pid'),
                        ('joint_names', PARAMS['joint_names'][::-1])):
        assert schedule_key(text, {**PARAMS, name: value}) != key, name
    assert schedule_key(text + '<!-- another mechanism -->', PARAMS) != key


def test_the_loop_loads_a_schedule_file_made_for_it_and_refuses_others(tau, schedule, tmp_path):
    path = str(schedule.save(tmp_path / 'lqr_schedule.npz'))
    # the run's own settings (speed, watchdog) leave the key, and the file, valid
    loop = WallLoop(tau, {**PARAMS, 'gain_schedule': path, 'setpoint_speed': 0.5,
                          'state_timeout': 5.0})
    assert loop.schedule is not None and loop.schedule.key == schedule.key
    loop.set_target_pose(BETWEEN)
    assert loop.designed and not loop.fallback
    assert np.array_equal(loop.controller.gain, schedule.gain_at(BETWEEN))
    with pytest.raises(ControllerError, match=r'lqr\.position_weight: 100000000\.0 in the '
                                              r'file, 10000000\.0 here'):
        WallLoop(tau, {**PARAMS, 'gain_schedule': path, 'lqr.position_weight': 1e7})
    with pytest.raises(ControllerError, match='a gain schedule serves the LQR'):
        WallLoop(tau, {**load_params(config_path('pid.yaml')), 'gain_schedule': path})
    with pytest.raises(ControllerError, match='not readable'):
        WallLoop(tau, {**PARAMS, 'gain_schedule': str(tmp_path / 'missing.npz')})
    with pytest.raises(ControllerError, match='gain_schedule: 3 is not a path'):
        WallLoop(tau, {**PARAMS, 'gain_schedule': 3})
    # another URDF (its text differs): refused, saying so
    from tau_haptics_ros.mechanism import Mechanism
    other_urdf = tmp_path / 'tau_copy.urdf'
    other_urdf.write_text(open(tau.source).read() + '<!-- edited -->\n')
    with pytest.raises(ControllerError, match='the URDF differs'):
        WallLoop(Mechanism.from_urdf(other_urdf), {**PARAMS, 'gain_schedule': path})
    # an in-memory schedule is checked as well
    stale = GainSchedule(schedule.axes, schedule.gains, '0' * 64)
    with pytest.raises(ControllerError, match='made for another mechanism'):
        WallLoop(tau, PARAMS).set_schedule(stale)


def test_with_a_schedule_the_design_parameters_are_fixed(tau, schedule, tmp_path):
    path = str(schedule.save(tmp_path / 'lqr_schedule.npz'))
    loop = WallLoop(tau, {**PARAMS, 'gain_schedule': path})
    loop.set_target_pose(BETWEEN)
    gain = loop.controller.gain.copy()
    with pytest.raises(ControllerError, match='lqr.position_weight: the gain schedule was '
                                              'built for the present values'):
        loop.update_params({'lqr.position_weight': 1e7})
    with pytest.raises(ControllerError, match='gain_schedule: fixed at start-up'):
        loop.update_params({'gain_schedule': ''})
    assert np.array_equal(loop.controller.gain, gain)       # the old gains stay
    assert loop.update_params({'setpoint_speed': 0.3})       # not a design parameter
    assert loop.params['setpoint_speed'] == 0.3
    # still the scheduled LQR at the set-point, not stand-in PIDs waiting for a model
    assert loop.kind == 'lqr' and loop.designed and not loop.fallback
    assert np.array_equal(loop.controller.gain, gain)


@pytest.fixture(scope='module')
def realistic_schedule(tau):
    return GainSchedule.build(tau, REALISTIC, levels=2)


def test_the_realistic_lqr_schedules_its_kalman_filter_with_its_gains(
        tau, realistic_schedule, tmp_path):
    """The delay-augmented LQR: K, the Kalman gain M and the plant (Ad, Bd) it predicts with.

    At a node every term is that node's design exactly; between nodes each is interpolated
    (within 2.5 % of the design at the pose: the README's figures); the interpolated law is
    stable on the model at the pose with one period of delay, its spectral radius within
    0.002 of the design's; a file keeps all the terms.
    """
    schedule = realistic_schedule
    assert sorted(schedule.terms) == ['ad', 'bd', 'kalman_gain']
    corner = np.array([a[-1] for a in schedule.axes[:3]] + [a[0] for a in schedule.axes[3:]])
    design = build_controller(REALISTIC, linearize(tau, corner))
    terms = schedule.terms_at(corner)
    assert np.array_equal(terms['gain'], design.gain)
    assert np.array_equal(terms['kalman_gain'], design.estimator.M)
    model = linearize(tau, BETWEEN)
    design = build_controller(REALISTIC, model)
    terms = schedule.terms_at(BETWEEN)
    for name, value in (('gain', design.gain), ('kalman_gain', design.estimator.M),
                        ('ad', design.estimator.ad), ('bd', design.estimator.bd)):
        error = np.abs(terms[name] - value).max() / np.abs(value).max()
        assert 1e-6 < error < 0.025, name
    scheduled = build_controller(REALISTIC)
    scheduled.set_schedule_terms(terms)
    scheduled.set_feedforward(design.feedforward)
    rho = sampled.spectral_radius(model, scheduled, 1)
    assert rho < 1 and abs(rho - sampled.spectral_radius(model, design, 1)) < 0.002
    loaded = GainSchedule.load(schedule.save(tmp_path / 's.npz'), schedule.key)
    assert all(np.array_equal(loaded.terms_at(BETWEEN)[k], terms[k]) for k in terms)
    with pytest.raises(ControllerError, match='the schedule gives no kalman_gain, ad, bd'):
        build_controller(REALISTIC).set_schedule_terms({'gain': terms['gain']})


def test_the_push_on_the_realistic_device_with_scheduled_gains_is_the_redesign_s(
        tau, realistic_schedule):
    """The paper's push on the realistic device, the LQR's terms from the schedule."""
    scheduled, loop = scenario.run_experiment(tau, 'lqr', params=REALISTIC,
                                              sensing='realistic', pose=BETWEEN,
                                              schedule=realistic_schedule)
    redesign, _ = scenario.run_experiment(tau, 'lqr', params=REALISTIC, sensing='realistic',
                                          pose=BETWEEN)
    assert not loop.faults and loop.mode == 'holding' and loop.controller.estimator is not None
    # within 5 % of the redesign's, or (the integral counts whole encoder counts) a count
    # at the joints and 5 % of Table II's limit on the TCP's rotation
    count = 2 * np.pi / (4096 * 80)
    for key, resolution in (('max_dev_rad', count), ('tcp_max_rot_rad', 5e-5)):
        s = max(scenario.record_metrics(scheduled)[key])
        r = max(scenario.record_metrics(redesign)[key])
        assert abs(s - r) < max(0.05 * r, resolution), key
