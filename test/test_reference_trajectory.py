"""The reference trajectory: a set-point change the motors can follow (control/trajectory.py).

With ``lqr.reference_headroom`` (``pid.reference_headroom``) h > 0 the LQR (each PID)
regulates to r_f, which moves to the set-point along the fastest motion whose acceleration
stays within h of the motors' torque headroom (each joint's own, for the PIDs), with the
feed-forward M r_f'' (J_i r_f''). The trajectory keeps its bounds and ends exactly at the
set-point; its mass matrix (from the linear model) is Pinocchio's; at rest on the
set-point it changes nothing (the paper's push is bit-identical); and at the poses where
the paper's laws fail Table II, the workspace parameters (config/lqr_workspace.yaml,
config/pid_workspace.yaml: stiffer designs with the trajectory) meet every limit.
"""

import numpy as np
import pytest

from tau_haptics_ros import dynamics, kinematics
from tau_haptics_ros.control.base import ControllerError
from tau_haptics_ros.control.config import build_controller, load_params, validate_params
from tau_haptics_ros.control.loop import WallLoop
from tau_haptics_ros.control.pid import siso_plants
from tau_haptics_ros.control.schedule import GainSchedule
from tau_haptics_ros.control.trajectory import SNAP_PERIODS, ReferenceTrajectory
from tau_haptics_ros.linear import linearize
from tau_haptics_ros.resources import config_path
from tau_haptics_ros.sim import scenario
from tau_haptics_ros.studies.grid import pose_case

PAPER = load_params(config_path('lqr.yaml'))
PAPER_PID = load_params(config_path('pid.yaml'))
WORKSPACE = config_path('lqr_workspace.yaml')
#: the grid pose where the paper's LQR turns most (its slowest settling, 0.111 s, was a step
#: out of the box: the steps go toward it now)
HARDEST = [0.025, 0.025, 0.025, -np.radians(10), np.radians(10), -np.radians(10)]


def _designed(mech, pose, params):
    q_full = kinematics.inverse_kinematics(mech, np.asarray(pose, float))
    return build_controller(params, linearize(mech, q_full)), q_full


def test_the_trajectory_keeps_its_bounds_and_ends_on_the_set_point(tau):
    params = {**PAPER, 'lqr.reference_headroom': 0.5}
    ctrl, q_full = _designed(tau, HARDEST, params)
    q0 = q_full[tau.actuated_idx]
    step = np.array([0.01, -0.004, 0.0, 0.002, 0.0, -0.01])
    ctrl.reset(q0 + step, q=q0)
    refs, rates = [ctrl.trajectory.position.copy()], [ctrl.trajectory.rate.copy()]
    for k in range(300):
        ctrl.law(q0, np.zeros(6), k * ctrl.period)     # the device held still: r_f alone
        refs.append(ctrl.trajectory.position.copy())
        rates.append(ctrl.trajectory.rate.copy())
    refs, rates = np.array(refs), np.array(rates)
    a, t = ctrl.trajectory.accel, ctrl.period
    assert np.all(np.abs(np.diff(rates, axis=0)) <= a * t * (1 + 1e-9))
    assert np.array_equal(refs[-1], q0 + step) and not rates[-1].any()
    # monotonic, no overshoot of the set-point; the fastest such motion takes 2 sqrt(d / a)
    moving = step != 0
    progress = (refs[:, moving] - q0[moving]) / step[moving]
    assert np.all(np.diff(progress, axis=0) >= -1e-12) and progress.max() <= 1 + 1e-12
    arrival = np.argmax(np.all(np.isclose(refs, q0 + step, rtol=0, atol=0), axis=1)) * t
    fastest = 2 * np.sqrt(np.abs(step[moving]) / a[moving]).max()
    assert fastest <= arrival <= fastest + 4 * t


def test_a_speed_bound_caps_the_rate_and_still_ends_on_the_set_point():
    a, t, vmax = np.array([40.0, 10.0]), 1e-3, 0.05
    free, bounded = (ReferenceTrajectory(np.eye(2), a, t) for _ in range(2))
    step = np.array([0.01, -0.006])
    for traj in (free, bounded):
        traj.reset(np.zeros(2))
        traj.max_rate = vmax if traj is bounded else None    # (a reset clears the bound)
        rates = [traj.rate.copy()]
        for _ in range(400):
            traj.advance(step)
            rates.append(traj.rate.copy())
        traj.peak = np.abs(rates).max(axis=0)
        assert np.array_equal(traj.position, step) and not traj.rate.any()
    assert free.peak.max() > 10 * vmax                       # sqrt(a d): 0.63 rad/s
    assert np.all(bounded.peak <= vmax * (1 + 1e-12))


def test_the_trajectory_mass_matrix_is_pinocchios(tau):
    # inv(B's lower block) of the linearisation and S^T M S from the CRBA: two computations
    ctrl, q_full = _designed(tau, HARDEST, {**PAPER, 'lqr.reference_headroom': 0.5})
    crba = dynamics.reduced_mass_matrix(tau, q_full)
    assert np.abs(ctrl.trajectory.mass - crba).max() < 1e-8 * np.abs(crba).max()
    spare = 2.0 - np.abs(dynamics.equilibrium_torque(tau, q_full))
    # joint i alone at a_i: no motor beyond half its headroom, one at exactly half
    shares = np.abs(crba * ctrl.trajectory.accel[None, :]) / spare[:, None]
    assert np.allclose(shares.max(axis=0), 0.5, rtol=1e-12)


def test_a_headroom_outside_0_to_1_is_refused_by_name():
    for bad in (-0.1, 1.5, float('nan')):
        with pytest.raises(ControllerError, match='reference_headroom'):
            validate_params({**PAPER, 'lqr.reference_headroom': bad})
        with pytest.raises(ControllerError, match='reference_headroom'):
            validate_params({**PAPER_PID, 'pid.reference_headroom': bad})
    assert load_params(WORKSPACE)['lqr.reference_headroom'] > 0


def test_a_scheduled_set_point_gets_the_trajectory_of_a_design_at_the_pose(tau):
    # the schedule holds K only: the loop takes the trajectory's M and tau0 from Pinocchio
    params = load_params(WORKSPACE)
    schedule = GainSchedule.build(tau, params, levels=2)
    loop = WallLoop(tau, params)
    loop.set_schedule(schedule)
    loop.set_target_pose(HARDEST)
    designed, _ = _designed(tau, HARDEST, params)
    scheduled = loop.controller
    assert np.allclose(scheduled.trajectory.accel, designed.trajectory.accel, rtol=1e-8)
    assert np.array_equal(scheduled.gain, schedule.gain_at(np.asarray(HARDEST)))


#: a grid pose where the paper's PIDs turn the TCP by 1.94 mrad under the push (Table II: 1)
PID_HARD = [0.025, 0.025, 0.0, 0.0, -np.radians(10), 0.0]


def test_each_pid_accelerates_its_joint_within_its_own_motor(tau):
    params = {**PAPER_PID, 'pid.reference_headroom': 0.5}
    ctrl, q_full = _designed(tau, PID_HARD, params)
    inertia, _ = siso_plants(linearize(tau, q_full))
    spare = 2.0 - np.abs(dynamics.equilibrium_torque(tau, q_full))
    # SISO: joint i's own inertia and motor only, a diagonal feed-forward
    assert np.array_equal(ctrl.trajectory.mass, np.diag(inertia))
    assert np.allclose(ctrl.trajectory.accel * inertia, 0.5 * spare, rtol=1e-12)
    q0 = q_full[tau.actuated_idx]
    ctrl.reset(q0 + 0.01, q=q0)
    first = ctrl.law(q0, np.zeros(6), 0.0)      # on r_f at rest: the feed-forwards alone
    assert np.allclose(first, ctrl.feedforward + ctrl.trajectory.torque, rtol=0, atol=1e-12)
    assert np.allclose(ctrl.trajectory.torque, inertia * ctrl.trajectory.accel, rtol=1e-12)
    for k in range(1, 200):
        ctrl.law(q0, np.zeros(6), k * ctrl.period)
    assert np.array_equal(ctrl.trajectory.position, q0 + 0.01)


@pytest.mark.parametrize('kind', ['lqr', 'pid'])
def test_at_rest_on_the_set_point_the_trajectory_changes_nothing(tau, kind):
    paper_params = PAPER if kind == 'lqr' else PAPER_PID
    paper, _ = scenario.run_experiment(tau, kind, params=paper_params)
    shaped, _ = scenario.run_experiment(
        tau, kind, params={**paper_params, f'{kind}.reference_headroom': 0.5})
    assert np.array_equal(paper['q'], shaped['q']) and np.array_equal(paper['tau'],
                                                                      shaped['tau'])


#: (controller, pose, parameter file, Table II met, the checks the paper's design fails)
CASES = [('lqr', HARDEST, 'lqr.yaml', False, ('tcp_orientation',)),
         ('lqr', HARDEST, 'lqr_workspace.yaml', True, ()),
         ('pid', PID_HARD, 'pid.yaml', False, ('tcp_orientation',)),
         ('pid', PID_HARD, 'pid_workspace.yaml', True, ())]


@pytest.mark.parametrize('kind, pose, params, meets, failing', CASES,
                         ids=[c[2] for c in CASES])
def test_the_workspace_designs_meet_table_ii_where_the_papers_do_not(tau, kind, pose, params,
                                                                     meets, failing):
    case = pose_case(str(tau.source), kind, pose, params=str(config_path(params)))
    assert case['error'] is None
    assert case['meets_table_ii'] is meets, case['checks']
    assert [k for k, ok in case['checks'].items() if not ok] == list(failing)
    if meets:
        assert case['settling_s'] < 0.1 and case['tcp_rot_rad'] < 1e-3
        assert case['overshoot_pct'] < 2.0 and case['rise_s'] < 0.05


def test_a_start_within_a_few_periods_move_of_the_setpoint_starts_on_it():
    """An encoder's gap (half a count) is not planned as a move: no torque pulse."""
    accel, period = np.array([9.55, 9.55]), 1e-3
    near = SNAP_PERIODS * accel * period ** 2           # 3.8e-5 rad: two counts
    for gap, snapped in ((0.5 * 1.917e-5, True), (0.99 * near[0], True), (1.01 * near[0], False)):
        traj = ReferenceTrajectory(0.1 * np.eye(2), accel, period)
        traj.reset([gap, 0.0], setpoint=[0.0, 0.0])
        assert np.array_equal(traj.position, [0.0, 0.0]) is snapped
        traj.advance(np.zeros(2))
        assert bool(np.abs(traj.torque).max() == 0.0) is snapped
    moving = ReferenceTrajectory(0.1 * np.eye(2), accel, period)
    moving.reset([1e-6, 0.0], rate=[0.01, 0.0], setpoint=[0.0, 0.0])    # moving: continued
    assert moving.position[0] == 1e-6


def test_the_realistic_lqr_with_a_trajectory_takes_over_at_rest_without_a_kick(tau):
    """At rest on the realistic device the counts read half a count off the set-point."""
    params = scenario.params_for(tau, 'lqr', 'realistic',
                                 config_path('lqr_realistic_workspace.yaml'))
    loop, device = scenario.paper_setup(tau, 'lqr', params, sensing='realistic')
    q, qd = device.measured_state()
    assert 0 < np.abs(q - loop.setpoint).max() <= 0.5 * 1.92e-5
    tau_first = loop.command(q, qd, 0.0)
    # within 0.05 N m of the torque that holds the set-point (it was 1.3 N m off before)
    assert np.abs(tau_first - loop.controller.feedforward).max() < 0.05
