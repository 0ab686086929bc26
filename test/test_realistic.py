"""The wall on the realistic device: the experiment, the margins, the detector.

The nonlinear virtual prototype under the ``realistic`` preset with the controllers
designed for it (config/*_realistic.yaml): the paper's push along each axis, pushes about
each axis, the torque noise at rest, and the spectral radius of the linear sampled loop
predicting the simulation on both sides of the delay margin (without friction, which the
linear loop does not know). Each run is under 1 s of simulated time.
"""

import numpy as np
import pytest

from tau_haptics_ros.control.requirements import TABLE_II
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


def test_pids_are_stable_under_realistic_sensing_and_report_what_they_reach(tau):
    record, loop = scenario.run_experiment(tau, 'pid', sensing='realistic')
    metrics = scenario.record_metrics(record)
    realism = scenario.realism_metrics(record, loop)
    assert realism['stable'] and realism['faults'] == []
    assert max(metrics['max_dev_rad']) < TABLE_II['joint_deviation_rad']
    assert metrics['tcp_max_dev_mm'][2] < 1.0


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


@pytest.mark.parametrize('kind', ['lqr', 'pid'])
def test_the_spectral_radius_predicts_the_simulation_across_the_delay_margin(tau, kind):
    """Without friction: stable at 3 periods of delay (rho < 1), unstable at 4 (rho > 1)."""
    at3 = robustness_case(tau, kind, 3, 1, friction=False)
    at4 = robustness_case(tau, kind, 4, 1, friction=False)
    assert at3['spectral_radius'] < 1 and at3['stable'], at3
    assert at4['spectral_radius'] > 1 and not at4['stable'], at4
    assert at4['faults'] and at4['faults'][0]['reason'].startswith('wall lost')


def test_a_breakthrough_on_the_realistic_device_is_a_fault_within_50_ms(tau):
    push = {'force_n': 40.0, 'axis': 2, 'start_s': 0.3, 'stop_s': 0.6, 'duration_s': 0.6}
    record, loop = scenario.run_experiment(tau, 'lqr', push=push, sensing='realistic')
    assert loop.faults, 'no fault under a push the motors cannot hold'
    assert 0.3 < loop.faults[0]['t_s'] <= 0.35
    assert loop.mode == 'fault' and not loop.ready
