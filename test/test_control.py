"""Wall controllers on the nonlinear closed loop.

Table II, integral action, anti-windup, bumpless transfer, bad input answered safely.
"""

import numpy as np
import pytest

from tau_haptics_ros import dynamics
from tau_haptics_ros.control import ControllerError, LqrController, PidController
from tau_haptics_ros.control.config import build_controller, load_params
from tau_haptics_ros.control.loop import WallLoop
from tau_haptics_ros.control.pid import siso_plants
from tau_haptics_ros.control.requirements import TABLE_II, evaluate, step_metrics
from tau_haptics_ros.resources import config_path
from tau_haptics_ros.sim.closed_loop import run_closed_loop
from tau_haptics_ros.sim.device import WrenchProfile


def _controller(kind, model, **kw):
    return build_controller(load_params(config_path(f'{kind}.yaml')), model, **kw)


@pytest.mark.parametrize('kind', ['lqr', 'pid'])
def test_design_meets_table_ii_on_the_nonlinear_model(tau, model, kind):
    result = evaluate(tau, _controller(kind, model))
    for s in result['step']:
        assert s['overshoot_pct'] < TABLE_II['overshoot_pct'], s
        assert s['rise_s'] < TABLE_II['rise_s'], s
        assert s['settling_s'] < TABLE_II['settling_s'], s
    d = result['disturbance']
    assert max(d['max_dev_rad']) < TABLE_II['joint_deviation_rad']
    assert max(d['tcp_max_dev_mm']) < 1.0
    assert max(d['tcp_max_rot_rad']) < TABLE_II['tcp_orientation_rad']
    assert d['closure_residual'] < 1e-6
    assert result['meets_table_ii']


def test_mimo_beats_siso_like_the_paper(tau, model):
    """The paper's conclusion: the LQR deviates less, with less torque, than the PIDs."""
    lqr = evaluate(tau, _controller('lqr', model))['disturbance']
    pid = evaluate(tau, _controller('pid', model))['disturbance']
    assert max(lqr['max_dev_rad']) < max(pid['max_dev_rad'])
    assert max(lqr['max_torque_nm']) < max(pid['max_torque_nm'])


def test_lqr_closed_loop_is_stable(model):
    lqr = _controller('lqr', model)
    assert lqr.gain.shape == (6, 18)
    poles = lqr.closed_loop_poles()
    assert poles.real.max() < 0
    assert np.abs(np.linalg.eigvals(lqr._aa - lqr._bb @ lqr.gain)).max() < 1


@pytest.mark.parametrize('kind', ['lqr', 'pid'])
def test_integral_action_removes_constant_disturbance(tau, model, kind):
    c = _controller(kind, model)
    q0 = tau.q_home[tau.actuated_idx]
    c.reset(q0)
    run = run_closed_loop(tau, c, 0.8, wrench=WrenchProfile.step(5.0, 0.0, 10.0))
    err = np.abs(run['q'] - q0)
    assert err.max() > 1e-6                  # the push did move it
    assert err[-1].max() < 0.01 * err.max()  # and the integrator took it back


def test_pid_gains_place_the_poles(model):
    pid = _controller('pid', model)
    inertia, damping = siso_plants(model)
    for p, j, d in zip(pid.pids, inertia, damping):
        # ideal PID on j s^2 + d s: j s^3 + (d + kd) s^2 + kp s + ki
        poles = np.sort_complex(np.roots([j, d + p.kd, p.kp, p.ki]))
        assert np.allclose(poles, np.sort_complex(pid.closed_loop_poles()[:3]), rtol=1e-9)


def _push_and_release(tau, controller, force=24.0, push=0.1, duration=0.6):
    """Push along z hard enough to saturate the motors, release, and watch the recovery.

    Returns, for the joint saturated longest: the number of saturated samples, its
    overshoot past the set-point after the release (rad) and its final deviation (rad).
    """
    q0 = tau.q_home[tau.actuated_idx]
    controller.reset(q0)
    run = run_closed_loop(tau, controller, duration, wrench=WrenchProfile.step(force, 0.0, push))
    saturated = (np.abs(run['tau']) >= controller.torque_limits - 1e-12).sum(axis=0)
    j = int(np.argmax(saturated))
    dev = run['q'][:, j] - q0[j]
    pushed_to = np.sign(dev[run['t'] < push][-1])
    overshoot = max(0.0, float((-pushed_to * dev[run['t'] >= push]).max()))
    return saturated[j], overshoot, abs(dev[-1])


@pytest.mark.parametrize('kind', ['lqr', 'pid'])
def test_anti_windup_avoids_the_naive_overshoot(tau, model, kind):
    """Saturate a motor with a push and release: anti-windup recovers, the naive one not.

    Measured with 24 N for 0.1 s: anti-windup overshoots ~2.5 mrad and settles in ~0.19 s;
    the naive integrator overshoots ~340 mrad and does not recover.
    """
    saturated, overshoot, final = _push_and_release(tau, _controller(kind, model))
    assert saturated >= 50                  # the limit really was hit, for 50 ms or more
    assert overshoot < 5e-3 and final < 1e-5
    _, naive_overshoot, naive_final = _push_and_release(
        tau, _controller(kind, model, anti_windup=False))
    assert naive_overshoot > 20 * overshoot
    assert naive_final > 1e-2


@pytest.mark.parametrize('y0, y1', [(0.0, 1.0), (0.5, 0.6), (0.3, -0.2)])
def test_step_metrics_of_a_known_second_order_response(y0, y1):
    """Overshoot is relative to the step's size, from wherever the step starts."""
    t = np.linspace(0, 1, 10001)
    wn, z = 50.0, 0.5
    wd = wn * np.sqrt(1 - z * z)
    unit = 1 - np.exp(-z * wn * t) * (np.cos(wd * t) + z / np.sqrt(1 - z * z) * np.sin(wd * t))
    m = step_metrics(t, y0 + (y1 - y0) * unit, y0, y1)
    assert m['overshoot_pct'] == pytest.approx(100 * np.exp(-np.pi * z / np.sqrt(1 - z * z)),
                                               rel=1e-3)
    assert m['settling_s'] == pytest.approx(0.16, abs=0.02)  # ~ 4 / (z wn)


@pytest.mark.parametrize('y0, y1', [(0.0, 1.0), (0.3, -0.2)])
def test_step_metrics_of_a_first_order_response(y0, y1):
    """y0 + (y1 - y0)(1 - exp(-t / T)): rise 10-90 % in T ln 9, inside 2 % after T ln 50."""
    time_constant = 0.02
    t = np.linspace(0, 1, 100001)                           # 10 us samples
    y = y0 + (y1 - y0) * (1 - np.exp(-t / time_constant))
    m = step_metrics(t, y, y0, y1)
    assert m['overshoot_pct'] == 0.0
    assert m['rise_s'] == pytest.approx(time_constant * np.log(9), abs=2e-5)
    assert m['settling_s'] == pytest.approx(time_constant * np.log(50), abs=2e-5)
    # never reaching 90 %, or still outside the band at the end: no rise, no settling
    short = t < 0.04                                        # two time constants
    m = step_metrics(t[short], y[short], y0, y1)
    assert m['rise_s'] == float('inf') and m['settling_s'] == float('inf')


def test_derivative_filter_of_a_measured_ramp(model):
    """The D term of a ramp: D_k = -Kd s (1 - a^k), a = Td / (Td + N T), not -Kd s at once.

    The filtered derivative (Astrom & Wittenmark 8.3) of a measurement moving at s rad/s
    from the set-point reaches the ideal -Kd s geometrically; without the filter it would
    jump there on the first period.
    """
    pid = _controller('pid', model)
    q0, period = model.q0, pid.period
    pid.reset(q0, q=q0)
    slope = np.linspace(0.01, 0.06, 6)                      # rad/s, one per joint
    td = pid.kd / pid.kp
    a = td / (td + pid.nf * period)
    assert np.all((a > 0.05) & (a < 0.95))                  # a real filter at this N and T
    for k in range(1, 30):
        pid.step(q0 + slope * k * period, slope, k * period)
        assert np.allclose(pid.deriv, -pid.kd * slope * (1 - a ** k), rtol=1e-9, atol=0)


@pytest.mark.parametrize('kind', ['lqr', 'pid'])
def test_bad_input_gets_the_safe_torque(model, kind):
    c = _controller(kind, model)
    c.reset(model.q0)
    good = c.step(model.q0, np.zeros(6), 0.0)
    assert c.fault is None and np.all(np.isfinite(good))
    q = model.q0.copy()
    q[2] = np.nan
    tau = c.step(q, np.zeros(6), 0.001)
    assert np.array_equal(tau, c.safe_torque())
    assert 'non-finite' in c.fault and 'q' in c.fault
    tau = c.step(model.q0[:5], np.zeros(6), 0.002)
    assert 'expected 6 values' in c.fault and np.array_equal(tau, c.safe_torque())


@pytest.mark.parametrize('kind', ['lqr', 'pid'])
def test_setpoint_change_is_bumpless(tau, model, kind):
    loop = WallLoop(tau, load_params(config_path(f'{kind}.yaml')))
    if kind == 'lqr':
        loop.set_model(model)
    q0 = tau.q_home[tau.actuated_idx]
    for k in range(5):
        tau_prev = loop.command(q0, np.zeros(6), k * 1e-3)
    loop.set_target_pose([0.0, 0.0, -0.01, 0.0, 0.0, 0.0])
    tau_next = loop.command(q0, np.zeros(6), 5e-3)
    # the controller continues the torque; only the gravity feed-forward's blend towards
    # the new set-point moves, by one period's share of the approach
    assert np.abs(tau_next - tau_prev).max() < 1e-4
    assert not np.allclose(loop.setpoint, q0)


def test_loop_holds_first_position_then_needs_a_model_for_lqr(tau, model):
    loop = WallLoop(tau, load_params(config_path('lqr.yaml')))
    q0 = tau.q_home[tau.actuated_idx]
    tau_wait = loop.command(q0, np.zeros(6), 0.0)
    assert 'waiting for a linear model' in loop.fault
    assert np.allclose(tau_wait, dynamics.equilibrium_torque(tau, tau.q_home))
    loop.set_model(model)
    assert np.allclose(loop.setpoint, q0)
    loop.command(q0, np.zeros(6), 0.001)
    assert loop.fault is None


def test_config_errors_name_the_problem(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('wall_controller:\n  ros__parameters:\n    lqr:\n      positon_weight: 1.0\n')
    with pytest.raises(ControllerError, match='positon_weight'):
        load_params(bad)
    params = load_params(config_path('lqr.yaml'))
    with pytest.raises(ControllerError, match="'mpc'"):
        build_controller({**params, 'controller': 'mpc'})
    with pytest.raises(ControllerError, match='effort'):
        build_controller({**params, 'lqr.effort_weight': 0.0})
    with pytest.raises(ControllerError, match='period'):
        LqrController(['a'], -1.0, 2.0)
    with pytest.raises(ControllerError, match='damping'):
        build_controller({**load_params(config_path('pid.yaml')), 'pid.damping': -1.0})
    assert isinstance(build_controller(load_params(config_path('pid.yaml'))), PidController)


def test_continuous_lqr_design_is_available(tau, model):
    from tau_haptics_ros.control.config import lqr_weights
    params = load_params(config_path('lqr.yaml'))
    weights = lqr_weights({**params, 'lqr.discrete': False})
    lqr = LqrController(tau.actuated_joints, 1e-3, 2.0, weights, model)
    assert lqr.gain.shape == (6, 18)
    poles = lqr.closed_loop_poles()  # eigenvalues of the continuous A - B K
    assert poles.real.max() < 0
    # with Q, R diagonal the integral gain tends to sqrt(w_i / w_r) in continuous time
    assert np.allclose(np.diag(lqr.gain[:, 12:]), -np.sqrt(weights.integral), rtol=1e-3)
