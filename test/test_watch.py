"""The wall-loss detector: it fires when the wall is lost, and never while it holds.

Unit checks of the timers on the states' stamps (the boundaries exactly), then the loop in
closed loop with the virtual device: the paper's 5 N push never trips it; a 40 N push,
which the 2 N m motors cannot hold, is a fault within 50 ms, answered with gravity
compensation (no stiffness, nothing pushing the hand) that ramps down; a new set-point
re-arms the loop; a measured position on another assembly branch is a fault.
"""

import numpy as np
import pytest

from tau_haptics_ros import dynamics, kinematics
from tau_haptics_ros.control.base import ControllerError
from tau_haptics_ros.control.config import load_params
from tau_haptics_ros.control.watch import FaultRamp, LossDetector, LossLimits
from tau_haptics_ros.resources import config_path
from tau_haptics_ros.sim.closed_loop import run_device
from tau_haptics_ros.sim.scenario import HOME_POSE, PUSH, paper_setup

NAMES = ['j1', 'j2', 'j3']


def test_deviation_counts_only_beyond_its_time():
    det = LossDetector(LossLimits(deviation_rad=1e-3, deviation_time_s=0.05), NAMES)
    ref, calm = np.zeros(3), np.zeros(3, dtype=bool)
    off = np.array([0.0, 2e-3, 0.0])
    assert det.update(2.0, off, ref, calm) is None
    assert det.update(2.05, off, ref, calm) is None        # 0.05 s: not longer than
    why = det.update(2.051, off, ref, calm)
    assert why == ('wall lost: j2 0.002 rad from its reference (limit 0.001 rad) for '
                   '0.051 s (limit 0.05 s)')
    det.reset()
    assert det.update(0.0, off, ref, calm) is None
    det.reset()
    assert det.update(0.06, off, ref, calm) is None         # forgotten
    assert det.update(0.08, np.full(3, 1e-3), ref, calm) is None   # at the limit: not beyond
    assert det.update(0.2, off, ref, calm) is None          # the timer restarted at 0.08


def test_saturation_counts_only_beyond_its_time():
    det = LossDetector(LossLimits(saturation_time_s=0.02), NAMES)
    q = ref = np.zeros(3)
    sat = np.array([True, False, True])
    assert det.update(1.0, q, ref, sat) is None
    assert det.update(1.02, q, ref, sat) is None
    assert det.update(1.021, q, ref, sat) == ("wall lost: torque at its limit on ['j1', 'j3'] "
                                              "for 0.021 s (limit 0.02 s)")
    det.reset()
    assert det.update(0.0, q, ref, sat) is None
    assert det.update(0.001 * 20, q, ref, sat) is None      # a sum of periods on the limit
    assert det.update(1.03, q, ref, np.zeros(3, dtype=bool)) is None
    assert det.update(1.05, q, ref, sat) is None            # a new episode


def test_fault_ramp_holds_then_ramps_down():
    ramp = FaultRamp(LossLimits(hold_s=1.0, ramp_s=2.0), t0=3.0)
    assert [ramp.scale(t) for t in (3.0, 4.0, 5.0, 6.0, 9.0)] == [1.0, 1.0, 0.5, 0.0, 0.0]
    assert FaultRamp(LossLimits(hold_s=0.0, ramp_s=0.0), 0.0).scale(100.0) == 1.0


@pytest.mark.parametrize('field, value', [('deviation_rad', 0.0), ('saturation_time_s', -1.0),
                                          ('hold_s', float('nan')), ('hold_s', -1.0),
                                          ('settle_s', -0.1), ('branch_every', 0),
                                          ('branch_every', 2.5)])
def test_bad_limits_are_named(field, value):
    with pytest.raises(ControllerError, match=field):
        LossLimits(**{field: value})


def test_the_smallest_limits_are_accepted():
    limits = LossLimits(hold_s=0.0, ramp_s=0.0, settle_s=0.0, branch_every=1)
    assert limits.branch_every == 1 and limits.hold_s == 0.0


PUSH_AT = 0.15   # s: the set-point held for loss.settle_time (0.1 s) already


def _push_run(tau, kind, force, duration=0.4, axis=2, start=PUSH_AT):
    push = {'force_n': force, 'start_s': start, 'stop_s': duration, 'duration_s': duration,
            'axis': axis}
    loop, device = paper_setup(tau, kind, push=push)
    modes, torques = [], []

    def command(q, qd, t):
        tau_cmd = loop.command(q, qd, t)
        modes.append(loop.mode)
        torques.append((t, device.q.copy(), tau_cmd))
        return tau_cmd
    run_device(device, command, duration)
    return loop, modes, torques


@pytest.mark.parametrize('kind', ['lqr', 'pid'])
def test_the_papers_push_never_trips_the_detector(tau, kind):
    loop, modes, _ = _push_run(tau, kind, PUSH['force_n'], PUSH['duration_s'],
                               start=PUSH['start_s'])
    assert loop.faults == [] and set(modes) == {'holding'}
    assert loop.status()['faults'] == 0


@pytest.mark.parametrize('kind', ['lqr', 'pid'])
def test_a_push_the_motors_cannot_hold_is_a_fault_within_50_ms(tau, kind):
    loop, modes, torques = _push_run(tau, kind, 40.0, duration=0.35)
    assert len(loop.faults) == 1, loop.faults
    t_fault = loop.faults[0]['t_s']
    assert PUSH_AT < t_fault <= PUSH_AT + 0.05, loop.faults
    assert loop.faults[0]['reason'].startswith('wall lost')
    assert 'holding' not in modes[modes.index('fault'):]      # never holding again
    assert loop.status()['ready'] is False and loop.status()['faults'] == 1
    # the reaction: the torque holding the device's configuration against gravity alone
    for t, q_full, tau_cmd in torques:
        if t > t_fault + 0.01:
            hold = dynamics.equilibrium_torque(tau, q_full)
            np.testing.assert_allclose(tau_cmd, np.clip(hold, -2, 2), atol=1e-6)
            break
    else:
        pytest.fail('no state after the fault')


def test_loss_times_are_the_walls_own_and_act_when_set(tau, model):
    """0 (the default) is the wall's own limits; a value set at run time acts at once.

    The plane wall is met at speed (the impact holds the motors' limit for tens of ms): its
    own limits are 0.1 s; the point wall keeps the paper's 50 ms / 20 ms; a torque-limit
    push that the point wall calls lost within 50 ms is still lost, later, with 0.1 s.
    """
    from tau_haptics_ros.control.loop import WALL_LOSS_TIMES, loss_limits
    from tau_haptics_ros.sim.scenario import params_for
    for kind in ('lqr', 'pid', 'impedance'):
        params = params_for(tau, kind)
        assert params['loss.deviation_time'] == params['loss.saturation_time'] == 0.0
        wall = 'impedance' if kind == 'impedance' else 'point'
        limits = loss_limits(params)
        assert (limits.deviation_time_s, limits.saturation_time_s) == WALL_LOSS_TIMES[wall]
    plane = loss_limits({**params_for(tau, 'lqr'), 'wall_mode': 'plane'})
    assert (plane.deviation_time_s, plane.saturation_time_s) == (0.1, 0.1)
    assert WALL_LOSS_TIMES['point'] == (0.05, 0.02)
    explicit = loss_limits({**params_for(tau, 'lqr'), 'wall_mode': 'plane',
                            'loss.saturation_time': 0.03})
    assert (explicit.deviation_time_s, explicit.saturation_time_s) == (0.1, 0.03)
    # at run time: the 40 N push's saturation is a loss 20 ms after it starts, or 0.1 s
    times = {}
    for saturation in (0.0, 0.1):
        push = {'force_n': 40.0, 'start_s': PUSH_AT, 'stop_s': 0.35, 'duration_s': 0.35,
                'axis': 2}
        loop, device = paper_setup(tau, 'pid', push=push)
        loop.update_params({'loss.saturation_time': saturation,
                            'loss.deviation_time': 0.5})
        assert loop.loss.limits.saturation_time_s == (saturation or 0.02)
        run_device(device, loop.command, 0.35)
        assert len(loop.faults) == 1, loop.faults
        assert 'torque at its limit' in loop.faults[0]['reason']
        times[saturation] = loop.faults[0]['t_s']
    assert times[0.1] - times[0.0] == pytest.approx(0.08, abs=2e-3)


def test_the_fault_reaction_ramps_down_and_a_setpoint_rearms(tau):
    params = {**load_params(config_path('pid.yaml')), 'fault.hold_time': 0.2,
              'fault.ramp_time': 0.2}
    loop, device = paper_setup(tau, 'pid', params=params,
                               push={'force_n': 40.0, 'start_s': PUSH_AT, 'stop_s': 0.25,
                                     'duration_s': 0.25, 'axis': 2})
    run_device(device, loop.command, 0.25)
    assert loop.mode == 'fault'
    t0 = loop.faults[0]['t_s']
    q, qd = device.measured_state()
    full = loop.command(q, qd, t0 + 0.1)
    fault = loop.fault
    assert loop.status()['fault_scale'] == 1.0
    half = loop.command(q, qd, t0 + 0.3)
    assert loop.status()['fault_scale'] == pytest.approx(0.5)
    zero = loop.command(q, qd, t0 + 0.45)
    np.testing.assert_allclose(half, 0.5 * full, atol=1e-3)
    np.testing.assert_array_equal(zero, np.zeros(6))
    # one fault, one text all through its reaction: a node logs a fault as it changes
    assert loop.fault == fault and 'held 0.2 s, then ramped to zero over 0.2 s' in fault
    assert loop.set_target_pose(HOME_POSE) is True             # the same pose re-arms
    assert loop.mode == 'safe' and loop.fault.startswith('fault cleared')
    assert loop.status()['fault_scale'] is None
    loop.command(q, qd, t0 + 0.26)
    assert loop.mode in ('approaching', 'holding') and loop.ready


def test_a_position_on_another_assembly_branch_is_a_fault(tau):
    loop, device = paper_setup(tau, 'pid')
    q_act = tau.q_home[tau.actuated_idx]
    for k in range(loop.loss.limits.branch_every):
        assert loop.command(q_act, np.zeros(6), 0.001 * k) is not None
    assert loop.mode == 'holding'
    # the same motor angles, the passive joints in another assembly mode (found by a
    # closure solve from random guesses: the elbows and the ball folded otherwise)
    guess = tau.q_home.copy()
    guess[tau.passive_idx] = [0.065, 0.601, 1.089, -1.811, 0.086, 0.507]
    other = kinematics.solve_closure(tau, q_act, guess)
    assert np.abs(kinematics.closure_residual(tau, other)).max() < 1e-9
    assert np.abs(other - tau.q_home).max() > 0.5
    assert not np.array_equal(kinematics.assembly_branch(tau, other),
                              kinematics.assembly_branch(tau, tau.q_home))
    loop.q_measured = other            # the device was carried there (the loop tracks it)
    # the check starts at the next multiple of branch_every and solves one iteration a
    # period: on the other branch within a few periods more (already solved here: at once)
    for k in range(loop.loss.limits.branch_every + 5):
        loop.command(q_act, np.zeros(6), 0.1 + 0.001 * k)
        if loop.mode == 'fault':
            break
    assert loop.mode == 'fault' and 'another branch' in loop.faults[-1]['reason']
    assert k <= loop.loss.limits.branch_every


def test_the_assembly_check_spreads_its_closure_solve_over_periods(tau):
    """One Gauss-Newton iteration a period, from the position measured when the check began.

    The device moves between two checks; the solve of the check's position takes several
    periods, each one closure Jacobian, and ends at the same configuration as a whole solve
    (to 1e-12 rad); meanwhile every command is the control law's, as without the check.
    """
    from tau_haptics_ros import kinematics as kin
    calls = []
    original = kin.closure_newton_step

    def counting(mech, q, tol=1e-12):
        calls.append(q.copy())
        return original(mech, q, tol)
    loop, device = paper_setup(tau, 'pid')
    q_act = tau.q_home[tau.actuated_idx]
    every = loop.loss.limits.branch_every
    for k in range(every - 1):
        loop.command(q_act, np.zeros(6), 0.001 * k)
    moved = q_act + 2e-3                 # measured at the check's start: far from q_measured
    kin.closure_newton_step = counting
    try:
        for k in range(every - 1, every + 9):
            loop.command(moved, np.zeros(6), 0.001 * k)
    finally:
        kin.closure_newton_step = original
    assert loop.mode in ('holding', 'approaching')
    # one step per period from the check's start until converged (the last: nothing moves)
    assert 3 <= len(calls) <= 8, len(calls)
    whole = kin.solve_closure(tau, moved, tau.q_home)
    np.testing.assert_allclose(loop.q_measured, whole, rtol=0, atol=1e-12)
