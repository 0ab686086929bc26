"""Table II's metrics and Table III's tables, on records whose answers are known by hand.

The closed-loop tests check that the designs meet Table II; these check that the numbers
they are judged by are right: every metric of a synthetic record, the edges of each
threshold (Table II's limits are strict: "less than"), and the text of Table III.
"""

import numpy as np
import pytest

from tau_haptics_ros.control.requirements import (TABLE_II, disturbance_metrics, step_checks,
                                                  step_metrics, step_tests)
from tau_haptics_ros.sim import scenario

NAMES = ['chain1_azimuth', 'chain1_elevation', 'chain2_azimuth', 'chain2_elevation',
         'chain3_azimuth', 'chain3_elevation']


def test_rise_counts_from_the_first_samples_at_10_and_90_percent():
    """Samples exactly at 10 % and 90 % count as reached (>=)."""
    t = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    y = np.array([0.0, 0.1, 0.5, 0.9, 1.0])                 # x = y exactly: size 1 from 0
    m = step_metrics(t, y, 0.0, 1.0)
    assert m['rise_s'] == 2.0 and m['overshoot_pct'] == 0.0
    # never reaching 90 %: no rise time
    assert step_metrics(t, 0.5 * y, 0.0, 1.0)['rise_s'] == float('inf')


def test_settling_is_the_first_sample_that_stays_inside_the_band():
    t = np.array([0.5, 1.0, 1.5, 2.0, 2.5])                 # the step starts at t[0] = 0.5
    m = step_metrics(t, [0.0, 0.5, 0.7, 1.0, 1.0], 0.0, 1.0, band=0.25)
    assert m['settling_s'] == 1.5                          # inside from t = 2.0 on: 2.0 - 0.5
    # a sample exactly on the band's edge is inside it
    assert step_metrics(t, [0.0, 0.75, 1.0, 1.0, 1.0], 0.0, 1.0, band=0.25)['settling_s'] == 0.5
    # inside from the first sample on: settled at once; outside at the last: never
    assert step_metrics(t, np.ones(5), 0.0, 1.0)['settling_s'] == 0.0
    assert step_metrics(t, [1.0, 1.0, 1.0, 1.0, 0.5], 0.0, 1.0)['settling_s'] == float('inf')
    # one sample outside, the first: settled at the second
    assert step_metrics(t, [0.0, 1.0, 1.0, 1.0, 1.0], 0.0, 1.0)['settling_s'] == 0.5


def _record():
    """Return a push record with known answers: joints off a set-point, a TCP off origin."""
    setpoint = np.array([0.1, -0.2, 0.3, 0.0, 0.05, -0.05])
    q = np.tile(setpoint, (4, 1))
    q[1, 0] += 2e-4                                         # joint 1: 2e-4 rad, up
    q[2, 5] -= 5e-4                                         # joint 6: 5e-4 rad, down
    tcp = np.tile([0.01, 0.0, 0.005, 0.1, 0.0, 0.0], (4, 1))
    tcp[1, 0] += 3e-5                                       # 0.03 mm along x, then back
    tcp[2, 2] -= 4e-4                                       # 0.4 mm along z
    tcp[3, 0] += 1e-4                                       # 0.1 mm along x
    tcp[1, 3] += 2e-4                                       # 2e-4 rad about x, then 5e-4
    tcp[3, 3] += 5e-4
    tau = np.zeros((4, 6))
    tau[1, 2], tau[3, 4] = -0.7, 1.2
    return {'q': q, 'setpoint': setpoint, 'tcp': tcp, 'tau': tau}


def test_disturbance_metrics_of_a_record_known_by_hand():
    m = disturbance_metrics(_record())                      # 5 N along z, 2 N m limit
    assert m['max_dev_rad'] == pytest.approx([2e-4, 0, 0, 0, 0, 5e-4], abs=1e-15)
    assert m['max_torque_nm'] == [0.0, 0.0, 0.7, 0.0, 1.2, 0.0]
    assert m['tcp_max_dev_mm'] == pytest.approx([0.1, 0.0, 0.4], abs=1e-12)
    assert m['tcp_max_rot_rad'] == pytest.approx([5e-4, 0.0, 0.0], abs=1e-12)
    assert m['stiffness_n_per_mm'] == pytest.approx(5.0 / 0.4)
    assert m['samples'] == 4
    assert m['disturbance_checks'] == {'joint_deviation': True, 'tcp_position': True,
                                       'tcp_orientation': True, 'torque_limit': True}
    # along x with 1 N, a 1.1 N m limit: the stiffness and the torque check follow
    m = disturbance_metrics(_record(), force=1.0, axis=0, torque_limit=1.1)
    assert m['stiffness_n_per_mm'] == pytest.approx(1.0 / 0.1)
    assert m['disturbance_checks']['torque_limit'] is False


def test_table_ii_limits_are_strict():
    """Exactly at a limit fails: Table II asks for less than it."""
    record = _record()
    at = {key: value.copy() for key, value in record.items()}
    at['q'][3, 3] = TABLE_II['joint_deviation_rad']           # set-point 0: exactly 1e-3
    at['tau'][0, 0] = 2.0
    at['tcp'][3, 1] = TABLE_II['tcp_position_m']              # from 0: exactly 1 mm
    checks = disturbance_metrics(at)['disturbance_checks']
    assert checks == {'joint_deviation': False, 'tcp_position': False,
                      'tcp_orientation': True, 'torque_limit': False}
    steps = [{'overshoot_pct': 1.0, 'rise_s': 0.01, 'settling_s': 0.02}] * 5
    assert step_checks(steps) == {'overshoot': True, 'rise': True, 'settling': True}
    for key, name in (('overshoot_pct', 'overshoot'), ('rise_s', 'rise'),
                      ('settling_s', 'settling')):
        edge = steps + [{**steps[0], key: TABLE_II[key]}]
        assert step_checks(edge) == {'overshoot': True, 'rise': True, 'settling': True,
                                     name: False}
    # the default torque limit is the motors' 2 N m
    over = {key: value.copy() for key, value in record.items()}
    over['tau'][2, 1] = 2.5
    assert scenario.record_metrics(over)['disturbance_checks']['torque_limit'] is False
    assert scenario.record_metrics(record, torque_limit=1.0)['disturbance_checks'][
        'torque_limit'] is False                             # 1.2 N m in it


def test_step_tests_step_up_each_joint_and_honour_their_arguments(tau):
    """A +0.01 rad step of joint 1, replayed by hand, gives step_tests' first metrics."""
    from tau_haptics_ros.control.config import build_controller, load_params
    from tau_haptics_ros.control.requirements import disturbance_test, evaluate
    from tau_haptics_ros.linear import linearize
    from tau_haptics_ros.resources import config_path
    from tau_haptics_ros.sim.closed_loop import run_closed_loop
    from tau_haptics_ros import dynamics, kinematics

    def pid(**overrides):
        params = {**load_params(config_path('pid.yaml')), **overrides}
        return build_controller(params, linearize(tau))
    q0 = tau.q_home[tau.actuated_idx]
    steps = step_tests(tau, pid(), duration=0.1)
    by_hand = pid()
    target = q0 + 0.01 * np.eye(6)[0]
    by_hand.set_feedforward(dynamics.equilibrium_torque(
        tau, kinematics.solve_closure(tau, target, tau.q_home)))
    by_hand.reset(target, q=q0)
    run = run_closed_loop(tau, by_hand, 0.1)
    assert steps[0]['overshoot_pct'] == step_metrics(run['t'], run['q'][:, 0], q0[0],
                                                     target[0])['overshoot_pct']
    # substeps reach the simulation: four RK4 steps a period are not one (to 1e-15)
    fine, coarse = (disturbance_test(tau, pid(), end=0.06, substeps=s)[0]['q'] for s in (4, 1))
    assert not np.array_equal(fine, coarse) and np.abs(fine - coarse).max() < 1e-12
    # the push is the one asked for, judged against the controller's own torque limit
    run, m = disturbance_test(tau, pid(torque_limit=0.3), force=3.0, start=0.01, stop=0.03,
                              end=0.05, axis=1)
    assert run['wrench'][20].tolist() == [0.0, 3.0, 0.0, 0.0, 0.0, 0.0]
    assert run['wrench'][5].tolist() == [0.0] * 6 and run['wrench'][40].tolist() == [0.0] * 6
    assert m['stiffness_n_per_mm'] == pytest.approx(3.0 / m['tcp_max_dev_mm'][1])
    assert max(m['max_torque_nm']) == 0.3                     # saturated at that limit ...
    assert m['disturbance_checks']['torque_limit'] is False  # ... so not within it
    result = evaluate(tau, pid())
    assert set(result) == {'step', 'disturbance', 'checks', 'meets_table_ii'}
    assert set(result['checks']) == {'overshoot', 'rise', 'settling', 'joint_deviation',
                                     'tcp_position', 'tcp_orientation', 'torque_limit'}


def test_step_tests_report_each_joint(tau):
    from tau_haptics_ros.control.config import build_controller, load_params
    from tau_haptics_ros.linear import linearize
    from tau_haptics_ros.resources import config_path
    controller = build_controller(load_params(config_path('pid.yaml')), linearize(tau))
    ff = controller.feedforward.copy()
    steps = step_tests(tau, controller, duration=0.1)
    assert [s['joint'] for s in steps] == NAMES
    for s in steps:
        assert 0.01 < s['max_torque_nm'] <= 2.0
        assert set(s) == {'joint', 'step_rad', 'overshoot_pct', 'rise_s', 'settling_s',
                          'max_torque_nm'}
        assert s['step_rad'] == 0.01
    assert np.array_equal(controller.feedforward, ff)     # left as it found it


def test_steps_go_toward_the_workspace(tau):
    """Up from inside the box; at its corner, down for a joint whose step up leaves it.

    At [-25, +25, -25 mm; +10, -10, -10 deg] chain2_azimuth's +0.01 rad step ends 6.8 deg
    past the box's yaw limit (68 % of the half-angle: a set-point the wall loop refuses), its
    -0.01 rad step 2.1 mm past x's (8 % of the half-side): the step goes down. At a corner
    most steps leave the box either way; each goes where it leaves less (in half-widths).
    """
    from tau_haptics_ros import kinematics
    from tau_haptics_ros.control.config import build_controller, load_params
    from tau_haptics_ros.control.requirements import step_directions
    from tau_haptics_ros.linear import linearize
    from tau_haptics_ros.resources import config_path
    box = tau.workspace
    assert step_directions(tau).tolist() == [1.0] * 6             # home: all up
    corner = kinematics.inverse_kinematics(
        tau, box.check(box.centre + box.limits * np.array([-1, 1, -1, 1, -1, -1])))
    signs = step_directions(tau, corner)
    q0 = corner[tau.actuated_idx]

    def end(j, sign):
        return kinematics.forward_kinematics(tau, q0 + sign * 0.01 * np.eye(6)[j], corner)[0]

    def excess(pose):
        return max(0.0, (np.abs(pose - box.centre) / box.limits - 1.0).max())
    assert signs[2] == -1.0
    assert 0.6 < excess(end(2, 1.0)) < 0.75 and 0.05 < excess(end(2, -1.0)) < 0.1
    assert np.degrees(end(2, 1.0)[5] - box.centre[5]) < -16.5         # 6.8 deg past -10
    for j in range(6):
        up, down = excess(end(j, 1.0)), excess(end(j, -1.0))
        assert signs[j] == (-1.0 if up > 0 and down < up else 1.0), (j, up, down)
    assert 0 < (signs < 0).sum() < 6
    # step_tests steps the way it is told, and says so
    controller = build_controller(load_params(config_path('pid.yaml')), linearize(tau))
    steps = step_tests(tau, controller, duration=0.05, directions=-np.ones(6))
    assert [s['step_rad'] for s in steps] == [-0.01] * 6
    assert all(s['overshoot_pct'] < 50 for s in steps)         # judged against the step down


def _metrics(dev, torque):
    return {'max_dev_rad': dev, 'max_torque_nm': torque}


def test_table_iii_and_its_text():
    mimo = _metrics([1e-5, 2e-5, 3e-5, 4e-5, 5e-5, 6e-5], [0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
    siso = _metrics([2e-5, 4e-5, 6e-5, 8e-5, 1e-4, 1.2e-4], [0.2, 0.4, 0.6, 0.8, 1.0, 1.2])
    table = scenario.table_iii(mimo, siso)
    assert table['mimo_dev_1e5_rad'] == pytest.approx([1, 2, 3, 4, 5, 6])
    assert table['siso_dev_1e5_rad'] == pytest.approx([2, 4, 6, 8, 10, 12])
    assert table['dev_ratio'] == pytest.approx([0.5] * 6)
    assert table['mimo_torque_nm'] == [0.1, 0.2, 0.3, 0.4, 0.5, 0.6]
    assert table['siso_torque_nm'] == [0.2, 0.4, 0.6, 0.8, 1.0, 1.2]
    assert table['torque_ratio'] == pytest.approx([0.5] * 6)
    lines = scenario.format_table_iii(table).split('\n')
    assert lines[0] == ('Table III: largest deviation (1e-5 rad) and largest torque (N m) per '
                        'joint under the 5 N push; ratio = MIMO / SISO')
    assert lines[1] == ' ' * 8 + f"{'paper':^40}| {'ours':^40}"
    assert lines[2] == ('joint      MIMO   SISO ratio   MIMO   SISO ratio |   MIMO   SISO '
                        'ratio   MIMO   SISO ratio')
    assert lines[3] == ('1         26.93  34.63  0.78   0.77   0.81  0.95 |   1.00   2.00  '
                        '0.50  0.100  0.200  0.50')
    assert lines[8] == ('6         11.33   9.86  1.15   1.05   1.23  0.85 |   6.00  12.00  '
                        '0.50  0.600  1.200  0.50')
    assert len(lines) == 9


def test_the_experiment_takes_its_parameters(tau):
    """paper_setup and run_experiment use the params, model and push they are given."""
    from tau_haptics_ros.control.config import load_params
    from tau_haptics_ros.linear import linearize
    from tau_haptics_ros.resources import config_path
    push = {'force_n': 3.0, 'start_s': 0.01, 'stop_s': 0.02, 'duration_s': 0.03, 'axis': 1}
    profile = scenario.paper_profile(push)
    assert profile(0.015).tolist() == [0.0, 3.0, 0.0, 0.0, 0.0, 0.0]
    assert profile(0.025).tolist() == [0.0] * 6
    assert scenario.paper_profile()(0.1).tolist() == [0.0, 0.0, 5.0, 0.0, 0.0, 0.0]
    params = {**load_params(config_path('pid.yaml')), 'torque_limit': 1.5}
    loop, device = scenario.paper_setup(tau, 'pid', params=params, push=push, substeps=2)
    assert loop.params['torque_limit'] == 1.5 and device.substeps == 2
    assert device.profile(0.015).tolist() == profile(0.015).tolist()
    model = linearize(tau)
    loop, _ = scenario.paper_setup(tau, 'lqr', model=model)
    assert loop.model is model
    record, loop = scenario.run_experiment(tau, 'pid', params=params, push=push)
    assert len(record['t']) == 31 and record['joint_names'] == NAMES
    assert record['wrench'][15].tolist() == [0.0, 3.0, 0.0, 0.0, 0.0, 0.0]
    m = scenario.record_metrics(record)                    # 5 N along z, 2 N m limit
    assert m['disturbance_checks']['torque_limit'] is True
    steps, checks = scenario.step_compliance(tau, loop)
    assert [s['joint'] for s in steps] == NAMES and checks == step_checks(steps)
