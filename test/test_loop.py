"""The wall loop's bookkeeping: what it says it does (status, modes, counts) is what it does.

Offline, on the ROS-free WallLoop the node wraps: the status fields, the transitions between
modes, the counters, the edges of the URDF's limits, the approach to a new set-point (the
reference and the gravity feed-forward blended along it) between two poses off home, and
taking over a device at rest off home.
"""

import numpy as np
import pytest

from loops import wall_loop
from tau_haptics_ros import dynamics, kinematics
from tau_haptics_ros.control.base import ControllerError
from tau_haptics_ros.control.config import load_params
from tau_haptics_ros.control.loop import MODES, WallLoop
from tau_haptics_ros.linear import linearize
from tau_haptics_ros.resources import config_path

OFF_HOME = np.array([0.01, -0.005, 0.008, 0.03, 0.0, -0.02])    # m, rad: a set-point off home
OTHER = np.array([-0.004, 0.006, -0.01, 0.0, 0.04, 0.02])
#: a device moving (rad/s) and pushed (the torques it reports applying, N m) when taken over
MOVING_QD = np.array([0.02, -0.01, 0.03, 0.0, -0.02, 0.01])
PUSHED_TAU = np.array([0.3, -0.2, 0.1, 0.05, -0.1, 0.2])


def _at(tau, pose):
    """Actuated positions (rad) and every joint's (rad) of a TCP pose."""
    q = kinematics.inverse_kinematics(tau, pose)
    return q[tau.actuated_idx], q


def test_status_reports_the_loop(tau, model):
    loop = WallLoop(tau, load_params(config_path('pid.yaml')))
    assert loop.status() == {
        'controller': 'pid', 'mode': 'waiting_for_state', 'ready': False, 'fault': None,
        'fault_scale': None,
        'rejected': None, 'rejected_states': 0, 'rejected_setpoints': 0,
        'rejected_models': 0, 'rejected_params': 0, 'timeouts': 0, 'faults': 0,
        'faults_seen': [], 'setpoint': None, 'setpoint_pose': None}
    q0 = tau.q_home[tau.actuated_idx]
    loop.command(q0, np.zeros(6), 0.0)
    status = loop.status()
    assert status['mode'] == 'holding' and status['ready'] is True
    assert status['setpoint'] == q0.tolist()                # holds where it first measured
    assert status['setpoint_pose'] is None                  # ... not a wall set-point
    loop.set_target_pose(tau.tcp_home)
    assert loop.status()['setpoint_pose'] == tau.tcp_home.tolist()
    assert loop.command(q0[:5], np.zeros(6), 0.001) is None
    status = loop.status()
    assert status['rejected_states'] == 1 and status['rejected'].startswith(
        'joint state rejected: q: expected 6 values')
    assert set(status) - {'controller', 'setpoint'} >= {'mode', 'ready'}
    assert status['mode'] in MODES


def test_counters_count_every_rejection(tau, model):
    loop = wall_loop(tau, model, 'lqr', state_timeout=0.1)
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
                           'rejected_models': 0, 'rejected_params': 2, 'timeouts': 3,
                           'faults': 0}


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
    loop = wall_loop(tau, model, 'pid')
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
    loop = wall_loop(tau, model, kind, setpoint_speed=speed)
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
        loop = wall_loop(tau, model, kind)
        loop.set_target_pose(OFF_HOME)
        tau_out = loop.command(q_a, np.zeros(6), 0.0)
        assert loop.mode == 'holding' and np.array_equal(loop.reference, loop.setpoint)
        assert np.allclose(loop.safe_torque, np.clip(dynamics.equilibrium_torque(tau, full_a),
                                                     -2.0, 2.0), atol=1e-9)
        assert tau_out is not None and np.all(np.isfinite(tau_out))
    # a state a little away from the set-point (more than one period's step) is approached
    loop = wall_loop(tau, model, 'pid')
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
        loop = wall_loop(tau, model, 'pid')
        out = loop.command(q0, np.zeros(6), 0.0, effort=effort)
        if continued:
            assert np.allclose(out, np.clip(effort, -2, 2), atol=1e-12), effort
        else:
            fresh = wall_loop(tau, model, 'pid')
            assert np.array_equal(out, fresh.command(q0, np.zeros(6), 0.0)), effort


def _pid_at(tau, q_full, **overrides):
    """Return the PIDs (config/pid.yaml) designed on the model at ``q_full``."""
    from tau_haptics_ros.control.config import build_controller
    params = {**load_params(config_path('pid.yaml')), **overrides}
    return build_controller(params, linearize(tau, q_full))


def test_pids_are_designed_where_they_hold(tau, model):
    """At the set-point off home (or where the device was found), not at home.

    The PID loop, after a set-point and after a parameter change; the LQR's stand-in PIDs
    while it waits for its model, after a set-point or at the take-over.
    """
    q_a, full_a = _at(tau, OFF_HOME)
    home = _pid_at(tau, tau.q_home)
    there = _pid_at(tau, full_a)
    assert np.abs(there.kp - home.kp).max() > 1e-6 * np.abs(home.kp).max()   # it matters

    def same(a, b):
        return np.allclose(a.kp, b.kp, rtol=1e-9, atol=0)
    loop = wall_loop(tau, model, 'pid')
    loop.command(q_a, np.zeros(6), 0.0)                     # found off home: held there
    assert same(loop.controller, there)
    loop = wall_loop(tau, model, 'pid')
    loop.set_target_pose(OFF_HOME)
    assert same(loop.controller, there)
    loop.command(tau.q_home[tau.actuated_idx], np.zeros(6), 0.0)
    assert loop.update_params({'pid.natural_frequency': 80.0}) is True
    assert same(loop.controller, _pid_at(tau, full_a, **{'pid.natural_frequency': 80.0}))
    waiting = WallLoop(tau, load_params(config_path('lqr.yaml')))   # no model
    waiting.command(tau.q_home[tau.actuated_idx], np.zeros(6), 0.0)  # PIDs hold at home ...
    assert waiting.fallback and same(waiting.controller, home)
    waiting.set_target_pose(OFF_HOME)                               # ... then off home
    assert same(waiting.controller, there)
    waiting = WallLoop(tau, load_params(config_path('lqr.yaml')))
    waiting.set_target_pose(OFF_HOME)                               # set, then found there
    waiting.command(q_a, np.zeros(6), 0.0)
    assert waiting.fallback and same(waiting.controller, there)
    waiting = WallLoop(tau, load_params(config_path('lqr.yaml')))
    waiting.command(q_a, np.zeros(6), 0.0)
    assert waiting.fallback and same(waiting.controller, there)
    switched = wall_loop(tau, model, 'pid')
    switched.set_target_pose(OFF_HOME)
    switched.command(q_a, np.zeros(6), 0.0)
    switched.update_params({'controller': 'lqr'})            # no model yet: PIDs hold
    assert switched.fallback and same(switched.controller, there)


def test_parameter_changes_report_what_they_did(tau, model):
    lqr = wall_loop(tau, model, 'lqr')
    lqr.command(tau.q_home[tau.actuated_idx], np.zeros(6), 0.0)
    assert lqr.update_params({'lqr.position_weight': 2e8}) is True
    assert lqr.ready and not lqr.fallback and lqr.designed and lqr.kind == 'lqr'
    fresh = WallLoop(tau, load_params(config_path('pid.yaml')))     # nothing measured yet
    assert fresh.update_params({'pid.natural_frequency': 80.0}) is True
    assert not fresh.designed and not fresh.ready                    # nothing to design on
    assert fresh.command(tau.q_home[tau.actuated_idx], np.zeros(6), 0.0) is not None
    assert fresh.designed and fresh.ready


def test_a_setpoint_step_through_zero_is_approached(tau, model):
    """From a set-point to its mirror across home: the joints move twice the offset."""
    small = np.array([0.0005, 0.0, 0.0005, 0.0, 0.0, 0.0])
    loop = wall_loop(tau, model, 'pid')
    q_a, _ = _at(tau, small)
    loop.set_target_pose(small)
    loop.command(q_a, np.zeros(6), 0.0)
    assert loop.set_target_pose(-small)
    assert np.abs(loop.setpoint + q_a).max() < loop._max_step()     # mirrored joints
    loop.command(q_a, np.zeros(6), 0.001)
    assert loop.mode == 'approaching'                               # not a step


def test_workspace_parameters_bound_the_setpoints(tau, model):
    loop = wall_loop(tau, model, 'pid',
                     **{'workspace.half_angle': 0.05, 'workspace.half_side': 0.005})
    with pytest.raises(ValueError, match=r'alpha = 0.08 rad \(limit \+-0.05\)'):
        loop.set_target_pose([0.0, 0.0, 0.0, 0.08, 0.0, 0.0])
    with pytest.raises(ValueError, match=r'px = 0.008 m \(limit \+-0.005\)'):
        loop.set_target_pose([0.008, 0.0, 0.0, 0.0, 0.0, 0.0])
    assert loop.set_target_pose([0.004, 0.0, 0.0, 0.04, 0.0, 0.0])


def test_a_restarted_controller_continues_a_moving_device(tau, model):
    """Bumpless with the device moving: the first torque is the reported one, for both."""
    q0, qd, applied = tau.q_home[tau.actuated_idx], MOVING_QD, PUSHED_TAU
    for kind in ('lqr', 'pid'):
        loop = wall_loop(tau, model, kind)
        loop.set_target_pose(np.zeros(6))
        assert np.allclose(loop.command(q0, qd, 0.0, effort=applied), applied, atol=1e-9)
    # and a set-point change while moving continues the torque being applied: beside a twin
    # that keeps its set-point, the same states get the same torques but for one period's
    # share of the feed-forward's blend (a reset that forgot the velocity: 1.4 N m off)
    changed, kept = wall_loop(tau, model, 'lqr'), wall_loop(tau, model, 'lqr')
    for k in range(5):
        state = (q0 + 1e-6 * k, 0.1 * qd, k * 1e-3)
        assert np.array_equal(changed.command(*state), kept.command(*state))
    changed.set_target_pose([0.0, 0.0, -0.005, 0.0, 0.0, 0.0])
    state = (q0 + 5e-6, 0.1 * qd, 5e-3)
    assert np.abs(changed.command(*state) - kept.command(*state)).max() < 0.01


def test_what_the_loop_says_when_it_refuses_and_recovers(tau, model):
    loop = WallLoop(tau, load_params(config_path('lqr.yaml')))      # no model
    q0 = tau.q_home[tau.actuated_idx]
    assert loop.watchdog(10.0) is None                             # nothing measured yet
    loop.command(q0, np.zeros(6), 0.0)
    assert loop.fault == ('waiting for a linear model (linear_model/*) to design the LQR; PIDs '
                          'hold the set-point meanwhile')
    assert loop.command(q0, np.zeros(5), 0.001) is None
    assert loop.rejected == (f"joint state rejected: qd: expected 6 values "
                             f"({tau.actuated_joints}), got shape (5,)")
    assert loop.command(q0, np.zeros(6), 0.002) is not None and loop.rejected is None


def test_joint_limit_messages_list_only_the_joints_beyond(tau, model):
    loop = wall_loop(tau, model, 'pid')
    q0 = tau.q_home[tau.actuated_idx]
    lower = tau.model.lowerPositionLimit[tau.actuated_idx]
    upper = tau.model.upperPositionLimit[tau.actuated_idx]
    vmax = tau.model.velocityLimit[tau.actuated_idx]
    q = q0.copy()
    q[0], q[1], q[2] = lower[0], upper[1], lower[2] - 0.1       # two at the limits, one beyond
    qd = np.zeros(6)
    qd[3], qd[4] = vmax[3], -vmax[4] - 1.0                      # one at the limit, one beyond
    assert loop.command(q, qd, 0.0) is None
    assert loop.rejected == ('joint state rejected: outside the joint limits: chain2_azimuth at '
                             '-3.2 rad (URDF limits -3.1..3.1), chain3_azimuth at -21 rad/s '
                             '(URDF limit 20)')


def test_velocity_limits_of_zero_mean_none(tmp_path, fourbar_path):
    """A URDF velocity limit of 0 means no limit; any other limit is one (0.5 rad/s too)."""
    import pathlib
    from tau_haptics_ros.mechanism import Mechanism
    text = pathlib.Path(fourbar_path).read_text()
    params = {**load_params(config_path('pid.yaml')), 'joint_names': ['crank_joint'],
              'torque_limit': 1.0}
    for limit, accepted, refused in (('0', 1000.0, None), ('0.5', 0.4, 0.6)):
        path = tmp_path / f'v{limit}.urdf'
        path.write_text(text.replace('effort="1.0" velocity="50"',
                                     f'effort="1.0" velocity="{limit}"', 1))
        fb = Mechanism.from_urdf(path)
        loop = WallLoop(fb, params)
        crank = fb.q_home[fb.actuated_idx]
        assert loop.command(crank, [accepted], 0.0) is not None, limit
        if refused is not None:
            assert loop.command(crank, [refused], 0.001) is None
            assert 'crank_joint at 0.6 rad/s (URDF limit 0.5)' in loop.rejected


def test_the_safe_state_holds_what_it_can_when_the_position_does_not_assemble(tau, model):
    """A trusted state off the closures: at the time-out, the feed-forward holds.

    A sensor glitch the loop cannot see: the gravity torque cannot be computed there.
    """
    loop = wall_loop(tau, model, 'pid', state_timeout=0.01)
    q0 = tau.q_home[tau.actuated_idx]
    loop.command(q0, np.zeros(6), 0.0, now=0.0)
    far = q0 + np.array([1.5, 0.0, 0.0, 0.0, 0.0, 0.0])           # inside the URDF limits
    assert loop.command(far, np.zeros(6), 0.001, now=0.001) is not None
    safe = loop.watchdog(1.0)
    assert np.array_equal(safe, np.clip(loop.controller.feedforward, -2.0, 2.0))


def test_a_law_that_fails_brings_the_safe_state(tau, model):
    """Defences the checks make unreachable, forced: no design, non-finite torques."""
    loop = wall_loop(tau, model, 'pid', state_timeout=0.05)
    q0 = tau.q_home[tau.actuated_idx]
    loop.command(q0, np.zeros(6), 0.0, now=0.0)
    safe = loop.safe_torque.copy()
    law = loop.controller.law
    loop.controller.law = lambda q, qd, t: np.full(6, np.inf)
    out = loop.command(q0, np.zeros(6), 0.001, now=0.001)
    assert np.array_equal(out, safe) and loop.mode == 'safe'
    assert loop.fault == f'the control law gave non-finite torques {[np.inf] * 6}'
    assert np.array_equal(loop.watchdog(0.002), safe)           # re-sent while safe
    loop.controller.law = law
    assert np.all(np.isfinite(loop.command(q0, np.zeros(6), 0.003, now=0.003)))
    assert loop.mode == 'holding'
    loop.designed = False
    assert np.array_equal(loop.command(q0, np.zeros(6), 0.004), loop.safe_torque)
    assert loop.fault == 'no controller designed'


def test_taking_over_a_moving_device_without_a_setpoint_continues_it(tau, model):
    """No set-point yet (none latched), the device moving and pushed: its torque goes on."""
    q0, qd, applied = tau.q_home[tau.actuated_idx], MOVING_QD, PUSHED_TAU
    for kind in ('lqr', 'pid'):
        loop = wall_loop(tau, model, kind)
        assert np.allclose(loop.command(q0, qd, 0.0, effort=applied), applied, atol=1e-9)


def test_the_lqr_takes_over_a_device_at_rest_near_the_setpoint_without_a_kick(tau, model):
    """Within one period's step of the set-point, the first torque is the feed-forward.

    The reference snaps to the set-point and the integrator takes the small error.
    """
    loop = wall_loop(tau, model, 'lqr')
    loop.set_target_pose(np.zeros(6))
    q = tau.q_home[tau.actuated_idx] + np.array([1e-4, -1e-4, 5e-5, 0.0, 1e-4, -5e-5])
    out = loop.command(q, np.zeros(6), 0.0)
    assert np.array_equal(loop.reference, loop.setpoint)
    assert np.allclose(out, loop.controller.feedforward, rtol=0, atol=1e-9)


def test_a_pid_parameter_change_keeps_the_pids_ready(tau, model):
    loop = wall_loop(tau, model, 'pid')
    loop.command(tau.q_home[tau.actuated_idx], np.zeros(6), 0.0)
    assert loop.update_params({'pid.natural_frequency': 80.0})
    assert loop.ready and not loop.fallback and loop.kind == 'pid'
