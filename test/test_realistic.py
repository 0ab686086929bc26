"""The wall on the realistic device: the experiment, the margins, the detector.

The nonlinear virtual prototype under the ``realistic`` preset with the controllers
designed for it (config/*_realistic.yaml): the paper's push along each axis, pushes about
each axis, the torque noise at rest, and the spectral radius of the linear sampled loop
predicting the simulation on both sides of the delay margin (without friction, which the
linear loop does not know). Each run is under 1 s of simulated time.
"""

import numpy as np
import pytest

from tau_haptics_ros.sim import scenario
from tau_haptics_ros.studies.robustness import robustness_case


@pytest.mark.parametrize('axis', [0, 1, 2])
def test_lqr_meets_table_ii_under_realistic_sensing_along_each_axis(tau, axis):
    wrench = np.zeros(6)
    wrench[axis] = 5.0
    push = scenario.push_of('realistic', wrench)
    record, loop = scenario.run_experiment(tau, 'lqr', push=push, sensing='realistic')
    metrics = scenario.record_metrics(record, wrench=wrench)
    realism = scenario.realism_metrics(record, loop)
    assert realism['stable'] and realism['faults'] == []
    assert all(metrics['disturbance_checks'].values()), metrics
    assert realism['rest_torque_rms_nm'] <= 0.25
    if axis == 2:
        assert metrics['stiffness_n_per_mm'] >= 130.0
    # the controller read counts, never the truth: readings differ from it by <= half a count
    diff = np.abs(record['q_meas'] - record['q'])
    assert 0 < diff.max() <= 0.5 * 2 * np.pi / (4096 * 80) * (1 + 1e-9)


@pytest.mark.parametrize('axis', [0, 1, 2])
def test_pids_meet_table_ii_under_realistic_sensing(tau, axis):
    """The PIDs designed for the realistic device hold the TCP within Table II on each axis."""
    wrench = np.zeros(6)
    wrench[axis] = 5.0
    record, loop = scenario.run_experiment(tau, 'pid', sensing='realistic',
                                           push=scenario.push_of('realistic', wrench))
    metrics = scenario.record_metrics(record, wrench=wrench)
    realism = scenario.realism_metrics(record, loop)
    assert realism['stable'] and realism['faults'] == []
    assert all(metrics['disturbance_checks'].values()), metrics
    assert max(metrics['tcp_max_rot_rad']) < 0.9e-3      # 0.82 mrad along z, the worst
    assert realism['rest_torque_rms_nm'] <= 0.15
    if axis == 2:
        assert metrics['stiffness_n_per_mm'] >= 150.0


@pytest.mark.parametrize('axis', [3, 4, 5])
def test_a_moment_about_any_axis_gives_a_rotational_stiffness(tau, axis):
    wrench = np.zeros(6)
    wrench[axis] = 0.25
    record, _ = scenario.run_experiment(tau, 'lqr', push=scenario.push_of('ideal', wrench))
    metrics = scenario.record_metrics(record, wrench=wrench)
    assert metrics['stiffness_n_per_mm'] is None
    rotation = metrics['tcp_max_rot_rad'][axis - 3]
    assert rotation > 0 and metrics['rotational_stiffness_nm_per_rad'] == pytest.approx(
        0.25 / rotation, rel=0.05)       # about the moment's axis: mostly that axis


def test_the_paper_push_metrics_are_unchanged_by_the_wrench_form(tau):
    record, _ = scenario.run_experiment(tau, 'pid')
    by_axis = scenario.record_metrics(record)
    by_wrench = scenario.record_metrics(record, wrench=[0, 0, 5.0, 0, 0, 0])
    assert by_axis == by_wrench


@pytest.mark.parametrize('kind, stable, unstable', [('lqr', 3, 4), ('pid', 2, 3)])
def test_the_spectral_radius_predicts_the_simulation_across_the_delay_margin(
        tau, kind, stable, unstable):
    """Without friction, on both sides of the linear margin: rho < 1 stable, rho > 1 not.

    (With the URDF's friction the PIDs are stable at 3 periods too: stiction stops the
    slow oscillation the linear loop lets grow, see the next test.)
    """
    below = robustness_case(tau, kind, stable, 1, friction=False)
    above = robustness_case(tau, kind, unstable, 1, friction=False)
    assert below['spectral_radius'] < 1 and below['stable'], below
    assert above['spectral_radius'] > 1 and not above['stable'], above
    assert above['faults'] and above['faults'][0]['reason'].startswith('wall lost')


def test_with_friction_the_pids_hold_three_periods_of_delay(tau):
    """The margin ``robustness`` reports: the realistic device, friction and all."""
    assert robustness_case(tau, 'pid', 3, 1)['stable']
    assert not robustness_case(tau, 'pid', 4, 1)['stable']


def test_a_breakthrough_on_the_realistic_device_is_a_fault_within_50_ms(tau):
    push = {'force_n': 40.0, 'axis': 2, 'start_s': 0.3, 'stop_s': 0.6, 'duration_s': 0.6}
    record, loop = scenario.run_experiment(tau, 'lqr', push=push, sensing='realistic')
    assert loop.faults, 'no fault under a push the motors cannot hold'
    assert 0.3 < loop.faults[0]['t_s'] <= 0.35
    assert loop.mode == 'fault' and not loop.ready
