"""The wall loop's bookkeeping: what it says it does (status, modes, counts) is what it does.

Offline, on the ROS-free WallLoop the node wraps: the status fields, the transitions between
modes, the counters, the edges of the URDF's limits, the approach to a new set-point (the
reference and the gravity feed-forward blended along it) between two poses off home, and
taking over a device at rest off home.
"""

import numpy as np
import pytest

from tau_haptics_ros import dynamics, kinematics
from tau_haptics_ros.control.base import ControllerError
from tau_haptics_ros.control.config import load_params
from tau_haptics_ros.control.loop import MODES, WallLoop
from tau_haptics_ros.linear import linearize
from tau_haptics_ros.resources import config_path

OFF_HOME = np.array([0.01, -0.005, 0.008, 0.03, 0.0, -0.02])    # m, rad: a set-point off home
OTHER = np.array([-0.004, 0.006, -0.01, 0.0, 0.04, 0.02])


@pytest.fixture(scope='module')
def model(tau):
    return linearize(tau)


def _loop(tau, model, kind, **overrides):
    loop = WallLoop(tau, {**load_params(config_path(f'{kind}.yaml')), **overrides})
    if kind == 'lqr':
        assert loop.set_model(model) is True              # the LQR designs on it
    return loop


def _at(tau, pose):
    """Actuated positions (rad) and every joint's (rad) of a TCP pose."""
    q = kinematics.inverse_kinematics(tau, pose)
    return q[tau.actuated_idx], q


def test_status_reports_the_loop(tau, model):
    loop = WallLoop(tau, load_params(config_path('pid.yaml')))
    assert loop.status() == {
        'controller': 'pid', 'mode': 'waiting_for_state', 'ready': False, 'fault': None,
        'rejected': None, 'rejected_states': 0, 'rejected_setpoints': 0,
        'rejected_models': 0, 'rejected_params': 0, 'timeouts': 0, 'setpoint': None}
    q0 = tau.q_home[tau.actuated_idx]
    loop.command(q0, np.zeros(6), 0.0)
    status = loop.status()
    assert status['mode'] == 'holding' and status['ready'] is True
    assert status['setpoint'] == q0.tolist()                # holds where it first measured
    assert loop.command(q0[:5], np.zeros(6), 0.001) is None
    status = loop.status()
    assert status['rejected_states'] == 1 and status['rejected'].startswith(
        'joint state rejected: q: expected 6 values')
    assert set(status) - {'controller', 'setpoint'} >= {'mode', 'ready'}
    assert status['mode'] in MODES


def test_counters_count_every_rejection(tau, model):
    loop = _loop(tau, model, 'lqr', state_timeout=0.1)
    q0 = tau.q_home[tau.actuated_idx]
    for k in range(3):
        loop.command(q0, np.zeros(6), 0.0, now=0.0)
        assert loop.watchdog(1.0 + k) is not None           # a time-out each round
        loop.command(q0, np.zeros(6), 0.0, now=1.0 + k)     # and back
    for bad in ([0.1, 0, 0, 0, 0, 0], [0, 0.1, 0, 0, 0, 0]):
        with pytest.raises(ValueError):
            loop.set_target_pose(bad)
    for _ in range(2):
        with pytest.raises(ControllerError):
            loop.update_params({'torque_limit': -1.0})
    assert loop.counts == {'rejected_states': 0, 'rejected_setpoints': 2,
                           'rejected_models': 0, 'rejected_params': 2, 'timeouts': 3}


def test_modes_through_a_model_a_setpoint_and_a_new_model(tau, model):
    """An LQR: waiting for its model (PIDs hold), then holding; approaching a far set-point."""
    loop = WallLoop(tau, load_params(config_path('lqr.yaml')))
    q0 = tau.q_home[tau.actuated_idx]
    loop.command(q0, np.zeros(6), 0.0)
    assert loop.mode == 'waiting_for_model' and loop.fallback and not loop.ready
    assert loop.set_model(model) is True
    assert loop.mode == 'holding' and loop.fault is None and loop.ready
    assert loop.set_target_pose(OFF_HOME) is True
    assert loop.set_target_pose(OFF_HOME) is False          # the same pose: nothing to do
    loop.command(q0, np.zeros(6), 0.001)
    assert loop.mode == 'approaching'
    # a model while approaching: the mode stays approaching
    loop2 = WallLoop(tau, load_params(config_path('lqr.yaml')))
    loop2.command(q0, np.zeros(6), 0.0)
    loop2.set_target_pose(OFF_HOME)
    loop2.command(q0, np.zeros(6), 0.001)
    assert loop2.mode == 'waiting_for_model'
    assert loop2.set_model(model) is True and loop2.mode == 'approaching'
    # the PIDs take a model (for the record) but design their own: nothing designed
    pid = WallLoop(tau, load_params(config_path('pid.yaml')))
    assert pid.set_model(model) is False and pid.model is model


def test_joint_limits_are_closed_intervals(tau, model):
    """A velocity exactly at the URDF limit is trusted; beyond a limit, refused by name.

    (No assembled TAU configuration reaches a position limit, +-3.1 rad: a state there is
    refused by the closure solve anyway.)
    """
    loop = _loop(tau, model, 'pid')
    lower = tau.model.lowerPositionLimit[tau.actuated_idx]
    upper = tau.model.upperPositionLimit[tau.actuated_idx]
    vmax = tau.model.velocityLimit[tau.actuated_idx]
    q0 = tau.q_home[tau.actuated_idx]
    below, above = q0.copy(), q0.copy()
    below[0] = lower[0] - 1e-6
    above[5] = upper[5] + 1e-6
    fast = np.zeros(6)
    fast[1] = -(vmax[1] + 1e-6)
    assert loop.command(below, np.zeros(6), 0.0) is None
    assert loop.rejected == ('joint state rejected: outside the joint limits: chain1_azimuth at '
                             '-3.1 rad (URDF limits -3.1..3.1)')
    assert loop.command(above, fast, 0.0) is None
    assert loop.rejected == ('joint state rejected: outside the joint limits: chain3_elevation '
                             'at 3.1 rad (URDF limits -3.1..3.1), chain1_elevation at -20 rad/s '
                             '(URDF limit 20)')
    edge = np.zeros(6)
    edge[2] = vmax[2]                                       # exactly at the velocity limit
    assert loop.command(q0, edge, 0.0) is not None


def test_unknown_joint_names_are_named(tau):
    params = load_params(config_path('pid.yaml'))
    names = tau.actuated_joints[:5] + ['chain9_azimuth']
    with pytest.raises(ControllerError) as err:
        WallLoop(tau, {**params, 'joint_names': names})
    assert str(err.value) == (f'joint_names {names} must be the actuated joints of '
                              f'{tau.source} in order: {tau.actuated_joints} '
                              f"(unknown: ['chain9_azimuth'])")
    reordered = tau.actuated_joints[::-1]
    with pytest.raises(ControllerError) as err:
        WallLoop(tau, {**params, 'joint_names': reordered})
    assert str(err.value).endswith(f'in order: {tau.actuated_joints}')    # none unknown


@pytest.mark.parametrize('kind', ['lqr', 'pid'])
def test_an_approach_between_two_poses_off_home_blends_the_feedforward(tau, model, kind):
    """From one set-point off home to another, the feed-forward moves with the reference.

    The reference moves at the bounded speed along the straight joint line, and the
    gravity feed-forward with it, in proportion to the way done.
    """
    speed = 0.2
    loop = _loop(tau, model, kind, setpoint_speed=speed)
    q_a, full_a = _at(tau, OFF_HOME)
    q_b, full_b = _at(tau, OTHER)
    loop.set_target_pose(OFF_HOME)
    loop.command(q_a, np.zeros(6), 0.0)                     # taking over there, at rest
    assert loop.mode == 'holding' and np.array_equal(loop.reference, loop.setpoint)
    ff_a = dynamics.equilibrium_torque(tau, full_a)
    ff_b = dynamics.equilibrium_torque(tau, full_b)
    assert np.allclose(loop.controller.feedforward, ff_a, atol=1e-9)
    loop.set_target_pose(OTHER)
    assert np.allclose(loop.setpoint, q_b, atol=1e-9)
    total = np.abs(q_b - q_a).max()
    step = speed * loop.period
    for k in range(1, 6):
        loop.command(q_a, np.zeros(6), k * loop.period)
        assert loop.mode == 'approaching'
        done = k * step
        assert np.allclose(loop.reference, q_a + (q_b - q_a) * done / total, atol=1e-12)
        assert np.allclose(loop.controller.feedforward,
                           ff_a + (done / total) * (ff_b - ff_a), atol=1e-9)
    steps = int(np.ceil(total / step))
    for k in range(6, steps + 2):
        loop.command(q_a, np.zeros(6), k * loop.period)
    assert loop.mode == 'holding' and np.array_equal(loop.reference, loop.setpoint)
    assert np.allclose(loop.controller.feedforward, ff_b, atol=1e-9)


def test_taking_over_at_rest_off_home_holds_there(tau, model):
    """A device resting at the set-point off home: the loop starts holding, no approach."""
    q_a, full_a = _at(tau, OFF_HOME)
    for kind in ('lqr', 'pid'):
        loop = _loop(tau, model, kind)
        loop.set_target_pose(OFF_HOME)
        tau_out = loop.command(q_a, np.zeros(6), 0.0)
        assert loop.mode == 'holding' and np.array_equal(loop.reference, loop.setpoint)
        assert np.allclose(loop.safe_torque, np.clip(dynamics.equilibrium_torque(tau, full_a),
                                                     -2.0, 2.0), atol=1e-9)
        assert tau_out is not None and np.all(np.isfinite(tau_out))
    # a state a little away from the set-point (more than one period's step) is approached
    loop = _loop(tau, model, 'pid')
    loop.set_target_pose(OFF_HOME)
    loop.command(q_a + 0.01, np.zeros(6), 0.0)
    assert loop.mode == 'approaching'


def test_reported_efforts_are_used_only_when_they_can_be(tau, model):
    """A restarted controller continues the efforts a device reports, if they are n finite."""
    q0 = tau.q_home[tau.actuated_idx]
    applied = np.array([0.3, -0.2, 0.1, 0.05, -0.1, 0.2])
    for effort, continued in ((applied, True), (np.full(6, np.nan), False),
                              (applied[:5], False), (np.zeros(6), False), (None, False),
                              (np.ones(6), True)):
        loop = _loop(tau, model, 'pid')
        out = loop.command(q0, np.zeros(6), 0.0, effort=effort)
        if continued:
            assert np.allclose(out, np.clip(effort, -2, 2), atol=1e-12), effort
        else:
            fresh = _loop(tau, model, 'pid')
            assert np.array_equal(out, fresh.command(q0, np.zeros(6), 0.0)), effort
