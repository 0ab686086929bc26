"""The command line, as a user runs it: ``python -m tau_haptics_ros <verb> --json``."""

import json
import subprocess
import sys

import numpy as np
import pytest


def _run(*args, check=True):
    proc = subprocess.run([sys.executable, '-m', 'tau_haptics_ros', *args], capture_output=True,
                          text=True, timeout=300)
    if check:
        assert proc.returncode == 0, proc.stderr
    return proc


def test_model_json():
    data = json.loads(_run('model', '--json').stdout)
    for key in ('dof', 'actuated_joints', 'closures', 'closure_residual', 'cond_home',
                'cond_worst', 'workspace_poses', 'ik_success', 'bbox_mm', 'urdf'):
        assert key in data
    assert data['dof'] == 6 and data['workspace_poses'] == 729 and data['ik_success'] == 1.0
    assert data['cond_worst'] <= 50


def test_model_of_another_mechanism_and_a_bad_path(fourbar_path):
    data = json.loads(_run('model', '--urdf', str(fourbar_path), '--json').stdout)
    assert data['dof'] == 1 and data['actuated_joints'] == ['crank_joint']
    bad = _run('model', '--urdf', '/no/such.urdf', check=False)
    assert bad.returncode == 2 and '/no/such.urdf' in bad.stderr


@pytest.mark.parametrize('kind', ['lqr', 'pid'])
def test_design_json(kind):
    data = json.loads(_run('design', '--controller', kind, '--json').stdout)
    assert data['controller'] == kind
    assert len(data['step']) == 6
    for s in data['step']:
        assert {'joint', 'overshoot_pct', 'rise_s', 'settling_s'} <= set(s)
    poles = np.array(data['closed_loop_poles'])
    assert poles[:, 0].max() < 0
    assert data['meets_table_ii'] is all(data['checks'].values()) is True
    if kind == 'lqr':
        assert np.array(data['gains']['K']).shape == (6, 18)
    else:
        assert set(data['gains']['joints']) == set(data['joint_names'])


def test_design_refuses_a_mismatched_parameter_file(tmp_path):
    from tau_haptics_ros.resources import config_path
    bad = _run('design', '--controller', 'lqr', '--params', str(config_path('pid.yaml')),
               check=False)
    assert bad.returncode == 2 and "'pid'" in bad.stderr


def test_experiment_json_offline(tmp_path):
    data = json.loads(_run('experiment', '--json', '--out', str(tmp_path)).stdout)
    assert data['mode'] == 'offline'
    for kind in ('lqr', 'pid'):
        c = data['controllers'][kind]
        assert len(c['max_dev_rad']) == 6 and len(c['max_torque_nm']) == 6
        assert len(c['tcp_max_dev_mm']) == 3 and len(c['tcp_max_rot_rad']) == 3
        assert c['stiffness_n_per_mm'] > 0 and c['meets_table_ii'] is True
    assert len(data['table_iii']['dev_ratio']) == 6
    assert (tmp_path / 'figure3.png').stat().st_size > 10_000


@pytest.mark.ros
def test_bench_json_reports_every_figure():
    """``bench --quick --json`` runs (nodes included) and its figures hang together.

    Timings are noisy, so no time is asserted; what is asserted holds in any one run: the
    derived figures are what they are derived from (ratios, times in bare dynamics calls),
    and the physics of the parts, where it leaves a wide margin (a bare call is cheaper than
    the period that makes four of them, finite differences cost more than the analytic
    derivatives, four RK4 steps a period more than one and to the same trajectory, the
    controller's memory more than the bare echo node's).
    """
    data = json.loads(_run('bench', '--quick', '--json').stdout)
    for key in ('sim_rtf', 'sim_floor_rtf', 'sim_floor_over_rtf', 'linearize_analytic_ms',
                'linearize_fd_ms', 'fd_over_analytic', 'lqr_step_us', 'pid_step_us',
                'lqr_step_over_period', 'pid_step_over_period', 'ros_rtt_p50_us',
                'ros_rtt_p99_us', 'echo_rtt_p50_us', 'echo_rtt_p99_us', 'rtt_ratio_p50',
                'rtt_ratio_p99', 'linearize_analytic_in_calls',
                'lqr_step_in_calls', 'pid_step_in_calls', 'constraint_dynamics_us',
                'sim_rtf_reference', 'sim_period_us'):
        assert isinstance(data[key], float) and np.isfinite(data[key]) and data[key] > 0, key
    approx = pytest.approx
    call_us, period_us = data['constraint_dynamics_us'], 1e3       # 1 kHz control
    # derived figures are what they say
    assert data['sim_floor_over_rtf'] == approx(data['sim_floor_rtf'] / data['sim_rtf'])
    assert data['sim_floor_rtf'] == approx(period_us / (4 * data['sim_substeps'] * call_us))
    assert data['sim_period_us'] == approx(period_us / data['sim_rtf'])
    assert data['fd_over_analytic'] == approx(data['linearize_fd_ms']
                                              / data['linearize_analytic_ms'])
    assert data['linearize_analytic_in_calls'] == approx(1e3 * data['linearize_analytic_ms']
                                                         / call_us)
    for kind in ('lqr', 'pid'):
        assert data[f'{kind}_step_over_period'] == approx(data[f'{kind}_step_us'] / period_us)
        assert data[f'{kind}_step_in_calls'] == approx(data[f'{kind}_step_us'] / call_us)
    for q in ('p50', 'p99'):
        assert data[f'rtt_ratio_{q}'] == approx(data[f'ros_rtt_{q}_us']
                                                / data[f'echo_rtt_{q}_us'])
    parts = data['sim_breakdown_us']
    assert {'read_state', 'controller', 'record', 'device_step', 'dynamics_calls',
            'integrator_rest'} <= set(parts)
    assert all(parts[k] > 0 for k in ('read_state', 'controller', 'record', 'device_step'))
    assert parts['dynamics_calls'] == approx(4 * data['sim_substeps'] * call_us)
    assert parts['integrator_rest'] == approx(parts['device_step'] - parts['dynamics_calls'])
    # the physics of the parts: only relations with a margin of 3 x or more between two
    # figures timed apart (a 2-core machine under load moves one timing by 1.5 x: the
    # device's step against its bare dynamics calls, 1.4-1.7 x apart, once came out 0.95 x)
    assert data['sim_floor_rtf'] > data['sim_rtf']           # the calls are part of a period
    assert data['linearize_fd_ms'] > data['linearize_analytic_ms']
    assert data['sim_rtf_reference'] < data['sim_rtf']       # 4 RK4 steps a period, not 1 ...
    assert data['reference_max_dq_rad'] < 1e-9 < data['max_deviation_rad']   # ... same path
    assert data['ros_rtt_p99_us'] >= data['ros_rtt_p50_us']
    assert data['echo_rtt_p99_us'] >= data['echo_rtt_p50_us']
    assert isinstance(data['lockstep_missed_steps'], int) and data['lockstep_missed_steps'] >= 0
    # None when discovery hid every status but the last (a loaded machine)
    assert data['lockstep_rtf'] is None or data['lockstep_rtf'] > 0
    assert data['lockstep_steps'] == 1000
    rss = data['peak_rss_mb']
    assert set(rss) == {'bench', 'wall_controller', 'echo', 'tau_sim'}
    assert all(mb > 0 for mb in rss.values())
    # the controller and the device load Pinocchio and the model; the echo node does not
    assert min(rss['wall_controller'], rss['tau_sim']) > rss['echo']
    assert data['machine']['nproc'] >= 1 and data['machine']['python']
    # the real-time loop in free mode, and its floor with the bare echo in the controller's
    # place: percentiles in order, fractions of the states
    for key in ('rt', 'rt_loaded', 'rt_echo', 'rt_echo_loaded'):
        lat = data[f'{key}_latency_us']
        assert 0 < lat['p50'] <= lat['p99'] <= lat['p999'] <= lat['max'], (key, lat)
        assert 0.0 <= data[f'{key}_late_fraction'] <= 1.0
        # a state answered later than one period at the median makes more than half late
        assert (lat['p50'] > 1e3) <= (data[f'{key}_late_fraction'] >= 0.5)
    assert data['rt_seconds'] == 2.0


def test_schedule_builds_a_file_the_wall_loop_accepts(tau, tmp_path):
    from tau_haptics_ros.control.config import load_params
    from tau_haptics_ros.control.loop import WallLoop
    from tau_haptics_ros.resources import config_path
    out = tmp_path / 'lqr_schedule.npz'
    data = json.loads(_run('schedule', '--out', str(out), '--json').stdout)
    assert data['levels'] == [2] * 6 and data['nodes'] == 64 and data['build_s'] > 0
    # the node's own run settings (a lockstep state_timeout) leave the key valid
    params = {**load_params(config_path('lqr.yaml')), 'state_timeout': 5.0,
              'gain_schedule': str(out)}
    loop = WallLoop(tau, params)
    assert data['key'] == loop.schedule_key() == loop.schedule.key
    bad = _run('schedule', '--out', str(out), '--levels', '1', check=False)
    assert bad.returncode == 2 and '--levels: 1, expected' in bad.stderr
    pid = _run('schedule', '--out', str(out), '--params', str(config_path('pid.yaml')),
               check=False)
    assert pid.returncode == 2 and "controller 'pid'" in pid.stderr
    # the realistic LQR: its Kalman filter's terms beside K
    realistic = tmp_path / 'lqr_realistic_schedule.npz'
    data = json.loads(_run('schedule', '--out', str(realistic), '--params',
                           str(config_path('lqr_realistic.yaml')), '--json').stdout)
    loop = WallLoop(tau, {**load_params(config_path('lqr_realistic.yaml')),
                          'gain_schedule': str(realistic)})
    assert data['key'] == loop.schedule.key and sorted(loop.schedule.terms) == [
        'ad', 'bd', 'kalman_gain']


def test_experiment_move_offline(tmp_path):
    proc = _run('experiment', '--move', '0.02', '-0.015', '0.01', '0.0873', '-0.0873', '0.1396',
                '--controller', 'lqr', '--json', '--out', str(tmp_path))
    data = json.loads(proc.stdout)
    entry = data['controllers']['lqr']
    assert data['mode'] == 'offline' and entry['arrived'] and entry['meets_table_ii_push']
    assert entry['offline']['peak_reference_speed_rad_s'] == pytest.approx(0.2)
    assert entry['offline']['modes'] == ['holding', 'approaching', 'holding']
    bad = _run('experiment', '--move', '0.1', '0', '0', '0', '0', '0', check=False)
    assert bad.returncode == 2 and 'outside the workspace' in bad.stderr
    both = _run('experiment', '--move', '0', '0', '0', '0', '0', '0', '--wrench', '1', '0', '0',
                '0', '0', '0', check=False)
    assert both.returncode == 2 and 'drop --wrench' in both.stderr
