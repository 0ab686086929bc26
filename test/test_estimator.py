"""The steady-state Kalman filter on the delay-augmented model (control/estimator.py)."""

import control
import numpy as np
import pytest

from tau_haptics_ros.control import ControllerError, KalmanEstimator, KalmanSettings
from tau_haptics_ros.control.estimator import estimator_model
from tau_haptics_ros.control.sampled import ENCODER_RESOLUTION, discrete_plant, quantize
from tau_haptics_ros.linear import linearize

DELTA = ENCODER_RESOLUTION
T = 1e-3


@pytest.fixture(scope='module')
def plant(tau):
    return discrete_plant(linearize(tau), T)


@pytest.mark.parametrize('kw, message', [
    ({'encoder_resolution': 0.0}, 'Kalman encoder_resolution: expected a positive number, '
                                  'got 0.0'),
    ({'process_noise': -1.0}, 'Kalman process_noise: expected a positive number, got -1.0'),
    ({'process_noise': float('nan')}, 'Kalman process_noise: expected a positive number, got '
                                      'nan'),
    ({'disturbance_noise': -0.1}, 'Kalman disturbance_noise: expected a number >= 0 N m, got '
                                  '-0.1'),
    ({'disturbance_noise': 'x'}, "Kalman disturbance_noise: expected a number >= 0 N m, got "
                                 "'x'"),
])
def test_settings_are_checked(kw, message):
    with pytest.raises(ControllerError) as err:
        KalmanSettings(**kw)
    assert str(err.value) == message
    assert issubclass(ControllerError, ValueError)


def test_settings_defaults():
    s = KalmanSettings()
    assert s.encoder_resolution == DELTA and s.disturbance_noise == 0 and not s.disturbance
    assert KalmanSettings(disturbance_noise=0.01).disturbance


@pytest.mark.parametrize('delay, disturbance', [(0, False), (1, False), (1, True), (3, True)])
def test_estimator_model_is_the_delay_augmented_plant(plant, delay, disturbance):
    ad, bd = plant
    a, b, g, c = estimator_model(ad, bd, delay, disturbance)
    nw = 6 if disturbance else 0
    size = 12 + nw + 6 * delay
    assert a.shape == (size, size) and b.shape == (size, 6) and c.shape == (6, size)
    assert g.shape == (size, 6 + nw)
    rng = np.random.default_rng(0)
    x, w = rng.normal(size=12), rng.normal(size=nw)
    line = rng.normal(size=6 * delay)
    u = rng.normal(size=6)
    nxt = a @ np.concatenate([x, w, line]) + b @ u
    acting = u if delay == 0 else line[:6]
    assert np.allclose(nxt[:12], ad @ x + bd @ (acting + (w if nw else 0)))
    assert np.array_equal(nxt[12:12 + nw], w)
    if delay:
        assert np.array_equal(nxt[12 + nw:], np.concatenate([line[6:], u]))
    assert np.array_equal(c @ np.concatenate([x, w, line]), x[:6])


@pytest.mark.parametrize('settings', [KalmanSettings(process_noise=0.24, disturbance_noise=0.015),
                                      KalmanSettings(process_noise=0.1)])
def test_gains_are_the_steady_state_kalman_filters(plant, settings):
    """Steady state of dlqe on the augmented model: L = A M, stable, no gain on known torques."""
    ad, bd = plant
    est = KalmanEstimator(ad, bd, 2, settings, T)
    a, _, g, c = estimator_model(ad, bd, 2, settings.disturbance)
    full = np.vstack([est.M, est.inflight_gain])
    assert np.allclose(est.L, a @ full, rtol=1e-9, atol=1e-9 * np.abs(est.L).max())
    assert np.abs(est.inflight_gain).max() < 1e-9 * np.abs(est.M).max()
    assert np.abs(est.poles).max() < 1
    # the Riccati equation it solves (a priori covariance), in physical units
    qn = np.diag(np.concatenate([np.full(6, settings.process_noise ** 2),
                                 np.full(est.nw, settings.disturbance_noise ** 2)]))
    rn = np.eye(6) * DELTA ** 2 / 12
    p = est.P
    rhs = (a @ p @ a.T - a @ p @ c.T @ np.linalg.solve(c @ p @ c.T + rn, c @ p @ a.T)
           + g @ qn @ g.T)
    assert np.allclose(p, rhs, rtol=0, atol=1e-8 * np.abs(p).max())


def test_scaled_solution_is_dlqes_own_where_that_one_is_well_conditioned(plant):
    ad, bd = plant
    settings = KalmanSettings(process_noise=0.1)
    est = KalmanEstimator(ad, bd, 0, settings, T)
    c = np.hstack([np.eye(6), np.zeros((6, 6))])
    gain, _, _ = control.dlqe(ad, bd, c, np.eye(6) * 0.01, np.eye(6) * DELTA ** 2 / 12)
    assert np.allclose(est.L, gain, rtol=1e-6, atol=1e-6 * np.abs(gain).max())


def _simulate(plant, est, steps, x0, w, delay, quantum=DELTA):
    """Run the true plant with a known torque history, the estimator following it."""
    ad, bd = plant
    x = np.array(x0, float)
    line = [np.zeros(6)] * delay
    errors, velocity_errors, bd_velocity_errors, estimates = [], [], [], []
    y_prev = None
    for k in range(steps):
        y = quantize(x[:6], quantum, 0.5)
        s = est.update(y)
        estimates.append(s.copy())
        errors.append(np.abs(s[:6] - x[:6]).max())
        velocity_errors.append(s[6:12] - x[6:12])
        if y_prev is not None:
            bd_velocity_errors.append((y - y_prev) / T - x[6:12])
        y_prev = y
        u = 0.05 * np.sin(2 * np.pi * np.array([3, 5, 7, 11, 13, 17]) * k * T)
        line.append(u)
        acting = line.pop(0)
        est.predict(acting)
        x = ad @ x + bd @ (acting + w)
    return (np.array(errors), np.array(velocity_errors), np.array(bd_velocity_errors),
            np.array(estimates))


@pytest.mark.parametrize('delay', [0, 1, 2])
def test_estimate_converges_on_a_known_trajectory(plant, delay):
    """From a wrong start (2e-4 rad, 0.05 rad/s off), to within a count and a small velocity."""
    est = KalmanEstimator(*plant, delay, KalmanSettings(process_noise=0.24), T)
    est.reset()
    x0 = np.concatenate([np.full(6, 2e-4), np.full(6, 0.05)])
    err, verr, bderr, _ = _simulate(plant, est, 400, x0, np.zeros(6), delay)
    assert err[0] > 2 * DELTA and err[-100:].max() < DELTA
    rms = np.sqrt((verr[-200:] ** 2).mean())
    # better than the driver's backward difference of the same counts
    assert rms < 0.7 * np.sqrt((bderr[-200:] ** 2).mean())
    assert rms < 0.02


def test_disturbance_state_estimates_a_constant_torque(plant):
    est = KalmanEstimator(*plant, 1, KalmanSettings(process_noise=0.24, disturbance_noise=0.015),
                          T)
    est.reset()
    w = np.array([0.3, -0.2, 0.1, 0.0, -0.4, 0.25])       # N m, e.g. a push J^T F
    _, _, _, s = _simulate(plant, est, 600, np.zeros(12), w, 1)
    assert np.allclose(s[-200:, 12:].mean(axis=0), w, rtol=0, atol=0.01)
    assert np.abs(s[-200:, 12:] - w).max() < 0.1             # quantization noise on it


def test_reset_and_shift_move_the_estimate(plant):
    est = KalmanEstimator(*plant, 1, KalmanSettings(disturbance_noise=0.01), T)
    x = np.arange(12) * 1e-5
    est.reset(x, np.full(6, 0.1))
    assert np.array_equal(est.prior[:12], x) and np.array_equal(est.prior[12:], np.full(6, 0.1))
    # the same measurement as the prior: no correction
    assert np.allclose(est.update(x[:6]), est.prior, rtol=0, atol=1e-18)
    est.shift(np.full(6, 1e-5))
    assert np.allclose(est.prior[:6], x[:6] - 1e-5) and np.array_equal(est.prior[6:12], x[6:])
    est.reset()
    assert not est.prior.any()
