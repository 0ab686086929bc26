"""Bad input and faults in the ROS-free wall loop: refused with a reason, never a wild torque.

Each test feeds the loop something it must not trust and checks what a device would feel:
nothing new (the state is ignored and the loop's memory untouched, shown by a twin loop that
never saw the bad input), the safe torque (gravity holding, recomputed independently here),
or a bounded-speed approach; and that every torque is finite and within the limits.
"""

import math
import pathlib

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st
from sensor_msgs.msg import JointState

from loops import wall_loop
from tau_haptics_ros import dynamics, kinematics
from tau_haptics_ros.control.base import ControllerError
from tau_haptics_ros.control.config import load_params
from tau_haptics_ros.control.loop import WallLoop
from tau_haptics_ros.resources import config_path
from tau_haptics_ros.ros.conversions import joint_state_to_arrays
from tau_haptics_ros.sim.device import VirtualDevice, WrenchProfile

KINDS = ['lqr', 'pid']
LIMIT = 2.0  # N m, config/*.yaml


def _run(loop, device, steps, on_step=None):
    """Close the loop for ``steps`` periods; return the commanded torques (k, 6)."""
    out = []
    for k in range(steps):
        q, qd = device.actuated_state()
        tau = loop.command(q, qd, device.t)
        assert tau is not None, loop.rejected
        assert np.all(np.isfinite(tau)) and np.abs(tau).max() <= LIMIT
        out.append(tau)
        if on_step:
            on_step(k, loop)
        device.advance(tau)
    return np.array(out)


@pytest.mark.parametrize('kind', KINDS)
def test_bad_states_are_ignored_without_touching_the_loop(tau, model, kind):
    loop, twin = wall_loop(tau, model, kind), wall_loop(tau, model, kind)
    q0 = tau.q_home[tau.actuated_idx]
    for k in range(5):
        assert np.array_equal(loop.command(q0, np.zeros(6), k * 1e-3),
                              twin.command(q0, np.zeros(6), k * 1e-3))
    nan = q0.copy()
    nan[3] = np.nan
    bad = [((nan, np.zeros(6), 0.005), 'non-finite'),
           ((q0, np.full(6, np.inf), 0.005), 'non-finite'),
           ((q0[:4], np.zeros(6), 0.005), 'expected 6 values'),
           ((q0, np.zeros(6), 0.002), 'backwards'),
           ((q0, np.zeros(6), math.nan), 'stamp')]
    for (q, qd, t), words in bad:
        assert loop.command(q, qd, t) is None
        assert words in loop.rejected, loop.rejected
    assert loop.counts['rejected_states'] == len(bad)
    # the loop's memory is untouched: it answers exactly like the twin that saw none of it
    for k in range(5, 10):
        assert np.array_equal(loop.command(q0, np.zeros(6), k * 1e-3),
                              twin.command(q0, np.zeros(6), k * 1e-3))


def test_rejections_name_the_value(tau, model):
    loop = wall_loop(tau, model, 'pid')
    q0 = tau.q_home[tau.actuated_idx]
    loop.command(q0, np.zeros(6), 0.0)
    q = q0.copy()
    q[1] = np.inf
    loop.command(q, np.zeros(6), 0.001)
    assert 'inf' in loop.rejected and "'q'" not in loop.rejected and 'q:' in loop.rejected
    loop.command(q0, np.zeros(6), -1.0)
    assert '-1.000000000 s' in loop.rejected and '0.000000000 s' in loop.rejected


@pytest.mark.parametrize('kind', KINDS)
def test_watchdog_safe_state_then_bumpless_recovery(tau, model, kind):
    loop = wall_loop(tau, model, kind, state_timeout=0.02)
    device = VirtualDevice(tau, 1e-3, 4, profile=WrenchProfile.step(5.0, 0.0, 10.0))
    _run(loop, device, 100)
    assert loop.watchdog(device.t + 0.015) is None          # not yet
    safe = loop.watchdog(device.t + 0.03)
    assert loop.mode == 'safe' and 'no trusted joint state' in loop.fault
    # the safe torque is gravity holding at the last measured position, nothing more
    q_full = kinematics.solve_closure(tau, loop.last_q, device.q)
    assert np.allclose(safe, dynamics.equilibrium_torque(tau, q_full), atol=1e-9)
    assert np.array_equal(loop.watchdog(device.t + 0.5), safe)  # stays safe, says so once
    assert loop.counts['timeouts'] == 1 and not loop.ready
    # the device drifts under the safe torque and the push for 50 ms
    for _ in range(50):
        device.advance(safe)
    drift = np.abs(device.actuated_state()[0] - loop.setpoint).max()
    taus = _run(loop, device, 600)
    assert np.abs(taus[0] - safe).max() < 0.05                # resumes from the safe torque
    assert loop.mode == 'holding' and loop.fault is None and loop.ready
    back = np.abs(device.actuated_state()[0] - loop.setpoint).max()
    assert back < 1e-4 < drift, (back, drift)


def test_watchdog_fires_after_state_timeout_not_at_it(tau, model):
    """``state_timeout`` s of silence are still trusted; a moment more is not."""
    loop = wall_loop(tau, model, 'pid', state_timeout=0.25)
    q0 = tau.q_home[tau.actuated_idx]
    loop.command(q0, np.zeros(6), 0.0, now=0.5)
    assert loop.watchdog(0.75) is None and loop.mode == 'holding'       # exactly 0.25 s
    assert loop.counts['timeouts'] == 0
    safe = loop.watchdog(np.nextafter(0.75, 1.0))                      # 0.25 s and an ulp
    assert safe is not None and loop.mode == 'safe' and loop.counts['timeouts'] == 1


#: rad, the actuated joints: a configuration inside the URDF's limits (assembled from home)
#: where holding against gravity needs 4.3 N m on chain2_azimuth and 3.3 on chain1_azimuth,
#: more than the motors' 2
HIGH_GRAVITY = np.array([-0.13, -0.16, -0.07, -0.02, -0.28, -0.01])


@pytest.mark.parametrize('kind', KINDS)
def test_safe_torque_saturates_where_gravity_needs_more_than_the_motors(tau, model, kind):
    """The safe state holds what it can: the gravity torque, clipped at the motors' limit."""
    q_full = kinematics.solve_closure(tau, HIGH_GRAVITY, tau.q_home)
    hold = dynamics.equilibrium_torque(tau, q_full)
    assert np.abs(hold).max() > 2 * LIMIT                  # asks more than the motors give
    expected = np.clip(hold, -LIMIT, LIMIT)
    loop = wall_loop(tau, model, kind, state_timeout=0.01)
    assert loop.safe_torque is None                        # nothing measured, nothing to hold
    out = loop.command(HIGH_GRAVITY, np.zeros(6), 0.0, now=0.0)     # taking over there
    assert np.abs(out).max() <= LIMIT
    assert np.allclose(loop.safe_torque, expected, rtol=0, atol=1e-9)
    safe = loop.watchdog(0.5)
    assert loop.mode == 'safe' and np.allclose(safe, expected, rtol=0, atol=1e-9)
    # the joints within the limit get their gravity torque exactly
    within = np.abs(hold) < LIMIT
    assert within.sum() >= 3 and np.allclose(safe[within], hold[within], rtol=0, atol=1e-9)


def test_restarted_device_with_a_new_clock_is_taken_after_the_timeout(tau, model):
    loop = wall_loop(tau, model, 'lqr', state_timeout=0.05)
    q0 = tau.q_home[tau.actuated_idx]
    for k in range(300):
        loop.command(q0, np.zeros(6), 1.0 + k * 1e-3, now=k * 1e-3)
    # the device restarts: its stamps begin at 0 again
    assert loop.command(q0, np.zeros(6), 0.0, now=0.31) is None
    assert 'backwards' in loop.rejected
    assert loop.watchdog(0.36) is not None and loop.mode == 'safe'
    assert loop.command(q0, np.zeros(6), 0.001, now=0.37) is not None
    assert loop.mode == 'holding' and loop.last_stamp == 0.001


@pytest.mark.parametrize('kind', KINDS)
def test_far_setpoint_is_approached_at_bounded_speed(tau, model, kind):
    speed = 0.2
    loop = wall_loop(tau, model, kind, setpoint_speed=speed)
    device = VirtualDevice(tau, 1e-3, 4)
    _run(loop, device, 5)
    target = [0.0, 0.0, -0.02, 0.0, 0.05, 0.0]
    assert loop.set_target_pose(target)
    distance = np.abs(loop.setpoint - loop.reference).max()
    refs = []
    taus = _run(loop, device, int(distance / speed / 1e-3) + 400,
                lambda k, lp: refs.append(lp.reference.copy()))
    refs = np.array(refs)
    ref_speed = np.abs(np.diff(refs, axis=0)).max(axis=1) / 1e-3
    assert ref_speed.max() <= speed * (1 + 1e-9)
    assert distance > 0.1                                      # 20 mm: some 0.13 rad
    # no step: the torque moves by little per period, and stays well inside the limit
    assert np.abs(np.diff(taus, axis=0)).max() < 0.15
    assert np.abs(taus).max() < 0.6 * LIMIT
    assert np.abs(device.tcp_pose() - target).max() < 1e-4
    assert loop.mode == 'holding'
    # the same set-point taken as a step (no speed bound to speak of) saturates the motors
    step = wall_loop(tau, model, kind, setpoint_speed=10.0)
    device = VirtualDevice(tau, 1e-3, 4)
    _run(step, device, 5)
    step.set_target_pose(target)
    assert np.abs(_run(step, device, 50)).max() == LIMIT


@pytest.mark.parametrize('pose, words', [
    ([0.0, 0.0, 0.05, 0.0, 0.0, 0.0], 'pz = 0.05 m'),
    ([0.0, 0.0, 0.0, 0.3, 0.0, 0.0], 'alpha = 0.3 rad'),
    ([np.nan, 0.0, 0.0, 0.0, 0.0, 0.0], 'finite'),
    ([0.0, 0.0, 0.0], '6 finite numbers'),
])
def test_setpoints_outside_the_workspace_are_refused(tau, model, pose, words):
    loop = wall_loop(tau, model, 'pid')
    loop.set_target_pose([0.0, 0.0, -0.01, 0.0, 0.0, 0.0])
    before = loop.setpoint.copy()
    with pytest.raises(ValueError, match=words):
        loop.set_target_pose(pose)
    assert np.array_equal(loop.setpoint, before)
    assert loop.counts['rejected_setpoints'] == 1 and 'set-point stays' in loop.rejected


def test_unreachable_setpoint_is_refused(tmp_path, model):
    """A pose inside the URDF's box that the mechanism cannot reach is refused, named."""
    from tau_haptics_ros.mechanism import Mechanism
    from tau_haptics_ros.resources import urdf_path
    text = pathlib.Path(urdf_path()).read_text()
    wide = tmp_path / 'tau_wide.urdf'
    wide.write_text(text.replace('<workspace half_side="0.025"', '<workspace half_side="0.2"'))
    tau = Mechanism.from_urdf(wide)
    assert tau.workspace.half_sides.tolist() == [0.2] * 3
    loop = wall_loop(tau, model, 'pid')
    loop.set_target_pose([0.0, 0.0, -0.01, 0.0, 0.0, 0.0])
    before = loop.setpoint.copy()
    with pytest.raises(kinematics.KinematicsError, match='not reached'):
        loop.set_target_pose([0.0, 0.0, 0.19, 0.0, 0.0, 0.0])
    assert np.array_equal(loop.setpoint, before)


def _broken(model, a=None, b=None, names=None):
    import control
    from tau_haptics_ros.linear import LinearModel
    a = model.A if a is None else a
    b = model.B if b is None else b
    sys_ = control.ss(a, b, np.eye(a.shape[0]), np.zeros((a.shape[0], b.shape[1])))
    return LinearModel(sys_, names or model.joint_names, model.q0, model.tau0, None, None)


def test_bad_models_are_refused_and_the_gains_stay(tau, model):
    loop = wall_loop(tau, model, 'lqr')
    gain = loop.controller.gain.copy()
    nan_a = model.A.copy()
    nan_a[3, 4] = np.nan
    lame_b = model.B.copy()
    lame_b[:, 2] = 0.0                      # motor 3 does nothing: 5 motors for 6 joints
    cases = [(_broken(model, a=model.A[:10, :10], b=model.B[:10]), 'expected A 12x12'),
             (_broken(model, a=nan_a), 'non-finite'),
             (_broken(model, b=0.0 * model.B), 'not controllable'),
             (_broken(model, b=lame_b), 'not stable'),   # the integrators cannot all settle
             (_broken(model, names=list(reversed(model.joint_names))), 'differ')]
    for bad, words in cases:
        with pytest.raises(ControllerError, match=words):
            loop.set_model(bad)
        assert np.array_equal(loop.controller.gain, gain)
    assert loop.counts['rejected_models'] == len(cases)


@pytest.mark.parametrize('change, words', [
    ({'torque_limit': 0.0}, 'torque_limit'),
    ({'torque_limit': -1.0}, 'torque_limit'),
    ({'lqr.effort_weight': 0.0}, 'positive definite'),
    ({'lqr.position_weight': -1.0}, 'lqr.position_weight'),
    ({'pid.damping': 5.0}, 'pid.damping'),
    ({'pid.natural_frequency': 0.0}, 'pid.natural_frequency'),
    ({'controller': 'mpc'}, "'mpc'"),
    ({'joint_names': ['a', 'b', 'c', 'd', 'e', 'f']}, 'actuated joints'),
    ({'state_timeout': 0.0}, 'state_timeout'),
])
def test_bad_parameters_are_refused_and_the_old_values_stay(tau, model, change, words):
    loop = wall_loop(tau, model, 'lqr')
    controller, params = loop.controller, dict(loop.params)
    with pytest.raises(ControllerError, match=words):
        loop.update_params(change)
    assert loop.controller is controller and loop.params == params
    with pytest.raises(ControllerError, match=words):
        WallLoop(tau, {**params, **change})      # and at start-up


@pytest.mark.parametrize('kind', KINDS)
def test_valid_parameter_change_takes_over_bumplessly(tau, model, kind):
    loop = wall_loop(tau, model, kind)
    device = VirtualDevice(tau, 1e-3, 4, profile=WrenchProfile.step(5.0, 0.0, 10.0))
    before = _run(loop, device, 100)
    change = ({'lqr.position_weight': 2e8} if kind == 'lqr'
              else {'pid.natural_frequency': 80.0})
    old = loop.controller
    loop.update_params({**change, 'torque_limit': 1.5})
    assert loop.controller is not old and loop.controller.torque_limits.max() == 1.5
    after = _run(loop, device, 300)
    assert np.abs(after[0] - before[-1]).max() < 0.05
    assert np.abs(after).max() <= 1.5
    assert np.abs(device.actuated_state()[0] - loop.setpoint).max() < 1e-4


def test_switching_to_lqr_waits_for_a_model(tau, model):
    loop = wall_loop(tau, model, 'pid')
    q0 = tau.q_home[tau.actuated_idx]
    loop.command(q0, np.zeros(6), 0.0)
    loop.update_params({'controller': 'lqr'})
    assert loop.kind == 'lqr' and loop.fallback and not loop.ready   # PIDs hold meanwhile
    assert loop.command(q0, np.zeros(6), 0.001) is not None
    assert loop.mode == 'waiting_for_model'
    loop.set_model(model)
    assert loop.ready and loop.command(q0, np.zeros(6), 0.002) is not None


# -- property-based: whatever arrives, the output is finite and within the limits ---------

_floats = st.floats(allow_nan=True, allow_infinity=True, width=64)
_vectors = st.one_of(st.lists(_floats, min_size=0, max_size=8),
                     st.lists(st.floats(-4.0, 4.0), min_size=6, max_size=6))
_LOOPS = {}


def _shared_loop(tau, model, kind):
    if kind not in _LOOPS:
        _LOOPS[kind] = wall_loop(tau, model, kind, state_timeout=0.01)
    return _LOOPS[kind]


@pytest.mark.parametrize('kind', KINDS)
@settings(max_examples=150, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(q=_vectors, qd=_vectors, t=_floats, now=st.floats(0.0, 1e3))
def test_property_any_state_gives_a_bounded_torque(tau, model, kind, q, qd, t, now):
    loop = _shared_loop(tau, model, kind)
    tau_out = loop.command(q, qd, t, now=now)
    if tau_out is None:
        assert loop.rejected
    else:
        assert tau_out.shape == (6,) and np.all(np.isfinite(tau_out))
        assert np.abs(tau_out).max() <= LIMIT
    safe = loop.watchdog(now + 1.0)
    assert safe is None or (np.all(np.isfinite(safe)) and np.abs(safe).max() <= LIMIT)


_names = st.sampled_from(['chain1_azimuth', 'chain1_elevation', 'chain2_azimuth',
                          'chain2_elevation', 'chain3_azimuth', 'chain3_elevation',
                          'chain1_elbow', 'bogus', ''])


@settings(max_examples=150, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(names=st.lists(_names, max_size=14), position=st.lists(_floats, max_size=14),
       velocity=st.lists(_floats, max_size=14), sec=st.integers(0, 2 ** 31 - 1))
def test_property_malformed_joint_states_never_reach_the_law(tau, model, names, position,
                                                             velocity, sec):
    loop = _shared_loop(tau, model, 'lqr')
    msg = JointState(name=names, position=position, velocity=velocity)
    msg.header.stamp.sec = sec
    try:
        q, qd = joint_state_to_arrays(msg, loop.controller.joint_names,
                                      frozenset(tau.joint_names))
    except ValueError as err:
        assert str(err)                     # a reason, and nothing commanded
        return
    assert np.all(np.isfinite(q)) and np.all(np.isfinite(qd))
    # each value is the one the message gives for the joint of that name
    for i, joint in enumerate(loop.controller.joint_names):
        j = names.index(joint)
        assert q[i] == position[j]
        assert qd[i] == (velocity[j] if velocity else 0.0)
    tau_out = loop.command(q, qd, float(sec), now=float(sec))
    assert tau_out is None or (np.all(np.isfinite(tau_out))
                               and np.abs(tau_out).max() <= LIMIT)


def test_restarted_lqr_without_a_model_continues_the_device_torque(tau, model):
    """A controller taking over a pushed device continues its torque; PIDs hold till the model."""
    pushed = WrenchProfile.step(5.0, 0.0, 10.0)
    holder = wall_loop(tau, model, 'lqr')
    device = VirtualDevice(tau, 1e-3, 4, profile=pushed)
    _run(holder, device, 300)                          # the wall held under the push
    applied = device.applied.copy()
    fresh = WallLoop(tau, load_params(config_path('lqr.yaml')))   # no model yet
    q, qd = device.actuated_state()
    tau_out = fresh.command(q, qd, device.t, effort=applied)
    assert fresh.mode == 'waiting_for_model' and fresh.fallback and not fresh.ready
    assert np.allclose(tau_out, applied, atol=1e-12)   # not the gravity torque alone
    gravity = dynamics.equilibrium_torque(tau, device.q)
    assert np.abs(applied - gravity).max() > 0.05      # (which would let go of the push)
    start = device.actuated_state()[0]
    for _ in range(50):
        device.advance(tau_out)
        q, qd = device.actuated_state()
        tau_out = fresh.command(q, qd, device.t)
    assert np.abs(device.actuated_state()[0] - start).max() < 1e-5
    fresh.set_model(model)
    fresh.set_target_pose(np.zeros(6))
    _run(fresh, device, 300)
    assert np.abs(device.actuated_state()[0] - fresh.setpoint).max() < 1e-4


def test_lqr_without_a_model_holds_with_pids_then_takes_over(tau, model):
    loop = WallLoop(tau, load_params(config_path('lqr.yaml')))       # no model
    loop.set_target_pose([0.0, 0.0, -0.005, 0.0, 0.0, 0.0])
    device = VirtualDevice(tau, 1e-3, profile=WrenchProfile.step(5.0, 0.05, 10.0))
    before = _run(loop, device, 600)
    assert loop.mode == 'waiting_for_model' and not loop.ready and loop.fallback
    assert 'PIDs hold' in loop.fault
    assert np.abs(device.actuated_state()[0] - loop.setpoint).max() < 5e-4   # held, pushed
    loop.set_model(model)
    assert loop.ready and loop.kind == 'lqr' and not loop.fallback
    after = _run(loop, device, 300)
    assert np.abs(after[0] - before[-1]).max() < 0.05                      # bumpless
    assert loop.mode == 'holding' and loop.fault is None
    assert np.abs(device.actuated_state()[0] - loop.setpoint).max() < 1e-4


@pytest.mark.parametrize('kind', KINDS)
def test_states_outside_the_urdf_limits_never_reach_the_law(tau, model, kind):
    """A finite but absurd state (1e300 rad, 50 rad/s) is rejected, the law untouched."""
    loop, twin = wall_loop(tau, model, kind), wall_loop(tau, model, kind)
    q0 = tau.q_home[tau.actuated_idx]
    for k in range(5):
        assert np.array_equal(loop.command(q0, np.zeros(6), k * 1e-3),
                              twin.command(q0, np.zeros(6), k * 1e-3))
    far = q0.copy()
    far[2] = 1e300                                   # limits are -3.1..3.1 rad
    fast = np.zeros(6)
    fast[4] = 50.0                                   # limit 20 rad/s
    assert loop.command(far, np.zeros(6), 0.005) is None
    assert 'chain2_azimuth at 1e+300 rad' in loop.rejected and '-3.1..3.1' in loop.rejected
    assert loop.command(q0, fast, 0.005) is None
    assert 'chain3_azimuth at 50 rad/s' in loop.rejected
    for k in range(5, 10):                           # the law never saw them
        assert np.array_equal(loop.command(q0, np.zeros(6), k * 1e-3),
                              twin.command(q0, np.zeros(6), k * 1e-3))


def test_integral_action_needs_every_joint_moved(model):
    """[[A, B], [C, 0]] full rank at home; a motor that moves nothing is refused at once.

    Without the rank check the design was refused or accepted by rounding (the augmented
    loop's uncontrollable integrator sits at exactly z = 1): refused on one CPU, accepted
    on another (a clean clone on AMD EPYC, 2026-12-17).
    """
    from tau_haptics_ros.control.lqr import check_integral_action
    check_integral_action(model.A, model.B)
    lame_b = model.B.copy()
    lame_b[:, 2] = 0.0
    with pytest.raises(ControllerError, match=r'integral action is not stable .* relative '
                                              r'singular value \d'):
        check_integral_action(model.A, lame_b)
