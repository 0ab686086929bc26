# Steady-state Kalman filter of the joint state from quantized positions, with the delay.
#
# Estimator model (discrete, ZOH at T; delay d; optional constant-disturbance state w):
#
#     x_{k+1} = Ad x_k + Bd (u_{k-d} + w_k + v_k),   v ~ N(0, sigma_p^2 I)   (process noise:
#                                                     an input-disturbance torque, N m)
#     w_{k+1} = w_k + eta_k,                         eta ~ N(0, sigma_w^2 I)  (if sigma_w > 0)
#     [u_{k-d+1}; ...; u_k] = shift of [u_{k-d}; ...; u_{k-1}] and the new u_k
#     y_k = [I 0] x_k + n_k,                         n ~ N(0, Delta^2 / 12 I)  (quantization)
#
# i.e. the delay-augmented model s = [x; w; u_{k-d}; ...; u_{k-1}] of the LQR. control.dlqe
# on it gives the a-priori steady-state covariance P and the predictor gain L; the filter
# (current-estimate) gain is M = P C^T (C P C^T + R)^-1 (L = A M). The torques in flight
# carry no noise: their rows of M are zero, and the controller keeps them exactly (its own
# past saturated outputs), so only the [x; w] part of the estimate is propagated:
#
#     update:   s_f = s_p + M (y_k - C s_p)                     (uses y_k in u_k: no extra delay)
#     predict:  x_p' = Ad x_f + Bd (a_k + w_f),  w_p' = w_f      (a_k: the torque acting now)
"""Steady-state Kalman filter (python-control's ``dlqe``) on the delay-augmented model."""

from dataclasses import dataclass
import math

import control
import numpy as np

from .base import ControllerError
from .sampled import ENCODER_RESOLUTION

__all__ = ['KalmanSettings', 'KalmanEstimator', 'estimator_model']


@dataclass(frozen=True)
class KalmanSettings:
    """Noise model of the steady-state Kalman filter.

    Attributes
    ----------
    encoder_resolution : float
        One encoder count at the joint (rad); the measurement noise variance is
        ``encoder_resolution**2 / 12`` per joint (uniform quantization error).
    process_noise : float
        Standard deviation of the white input-disturbance torque per period (N m): the
        tuning knob between trusting the model (small) and the encoder (large).
    disturbance_noise : float
        Standard deviation of the per-period change of a constant-disturbance torque state
        (N m); 0 (default) leaves that state out.
    """

    encoder_resolution: float = ENCODER_RESOLUTION
    process_noise: float = 0.1
    disturbance_noise: float = 0.0

    def __post_init__(self):
        for name in ('encoder_resolution', 'process_noise'):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ControllerError(f'Kalman {name}: expected a positive number, got '
                                      f'{value!r}')
        value = self.disturbance_noise
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
            raise ControllerError(f'Kalman disturbance_noise: expected a number >= 0 N m, got '
                                  f'{value!r}')

    @property
    def disturbance(self):
        """Tell whether the estimator has the constant-disturbance state."""
        return self.disturbance_noise > 0


def _state_scale(bd, delay, nw, settings, period):
    """Units of s = [x; w; U] for a well-conditioned Riccati equation (diagonal scaling).

    Positions in counts (``encoder_resolution``), velocities in counts per period, torques
    (disturbance and in flight) in ``process_noise``.
    """
    nx, n = bd.shape
    res = settings.encoder_resolution
    return np.concatenate([np.full(n, res), np.full(nx - n, res / period),
                           np.full(nw + n * delay, settings.process_noise)])


def estimator_model(ad, bd, delay, disturbance):
    """Return the estimator's delay-augmented model (A, B, G, C) on s = [x; w; U].

    ``G`` takes the noises [v; eta] (input-disturbance torque, disturbance change); ``B``
    the new torque u_k (into the delay line, or into x when ``delay`` is 0).
    """
    ad, bd = np.asarray(ad, float), np.asarray(bd, float)
    nx, n = bd.shape
    nw = n if disturbance else 0
    ne = nx + nw
    size = ne + n * delay
    a = np.zeros((size, size))
    a[:nx, :nx] = ad
    if nw:
        a[:nx, nx:ne] = bd
        a[nx:ne, nx:ne] = np.eye(n)
    b = np.zeros((size, n))
    if delay == 0:
        b[:nx] = bd
    else:
        a[:nx, ne:ne + n] = bd                          # the oldest torque acts now
        a[ne:size - n, ne + n:] = np.eye(n * (delay - 1))
        b[size - n:] = np.eye(n)
    g = np.zeros((size, n + nw))
    g[:nx, :n] = bd
    if nw:
        g[nx:ne, n:] = np.eye(n)
    c = np.zeros((n, size))
    c[:, :n] = np.eye(n)
    return a, b, g, c


class KalmanEstimator:
    """Steady-state Kalman filter of [x; w] for a plant with a d-period torque delay.

    Parameters
    ----------
    ad, bd : array_like
        ZOH plant (2n x 2n, 2n x n), x = [q - r; qd].
    delay : int
        Measurement-to-torque delay (periods).
    settings : KalmanSettings
    period : float
        Control period (s), for the units the Riccati equation is solved in.

    Attributes
    ----------
    M : numpy.ndarray
        Filter gain (2n + nw) x n on the innovation y - C s_p.
    L : numpy.ndarray
        dlqe's predictor gain on the whole augmented model.
    P : numpy.ndarray
        dlqe's a-priori steady-state error covariance.
    poles : numpy.ndarray
        Estimator error eigenvalues, eig(A - L C) (discrete).
    gain : array_like, optional
        A filter gain M designed elsewhere (a gain schedule's, interpolated between the
        designs at its nodes): no Riccati equation is solved, and ``L``, ``P`` and
        ``poles`` are None.
    """

    def __init__(self, ad, bd, delay, settings, period, gain=None):
        self.settings = settings
        self.period = float(period)
        self.delay = int(delay)
        self.ad, self.bd = np.asarray(ad, float), np.asarray(bd, float)
        nx, n = self.bd.shape
        self.n, self.nx = n, nx
        self.nw = n if settings.disturbance else 0
        self.ne = nx + self.nw
        if gain is None:
            self._solve()
        else:
            gain = np.asarray(gain, dtype=float)
            if gain.shape != (self.ne, n) or not np.all(np.isfinite(gain)):
                raise ControllerError(f'Kalman gain: expected {self.ne} x {n} finite values, '
                                      f'got shape {gain.shape}')
            self.M = gain.copy()
            self.L = self.P = self.poles = self.inflight_gain = None
        # predict: s_p' = Phi s_f + Gamma a,  Phi = [[Ad, Bd], [0, I]], Gamma = [Bd; 0]
        self.phi = np.eye(self.ne)
        self.phi[:nx, :nx] = self.ad
        if self.nw:
            self.phi[:nx, nx:] = self.bd
        self.gamma = np.zeros((self.ne, n))
        self.gamma[:nx] = self.bd
        self.prior = np.zeros(self.ne)
        self.current = np.zeros(self.ne)

    def _solve(self):
        """Solve dlqe for P and L; the filter gain M from them."""
        settings, n = self.settings, self.n
        period = self.period
        a, _, g, c = estimator_model(self.ad, self.bd, self.delay, settings.disturbance)
        qn = np.diag(np.concatenate([np.full(n, settings.process_noise ** 2),
                                     np.full(self.nw, settings.disturbance_noise ** 2)]))
        rn = np.eye(n) * settings.encoder_resolution ** 2 / 12.0
        # the same problem in scaled units (positions in counts, velocities in counts per
        # period, torques in process-noise units): rad and N m differ by ten decades here,
        # which the Riccati solver's Schur reordering does not survive
        scale = _state_scale(self.bd, self.delay, self.nw, settings, period)
        noise = np.sqrt(np.diag(qn))
        try:
            gain, cov, poles = control.dlqe(
                a / scale[:, None] * scale[None, :], g / scale[:, None] * noise[None, :],
                c * scale[None, :] / settings.encoder_resolution, np.eye(len(noise)),
                rn / settings.encoder_resolution ** 2)
        except (ValueError, np.linalg.LinAlgError) as err:
            raise ControllerError(f'Kalman design failed (process_noise '
                                  f'{settings.process_noise!r} N m, disturbance_noise '
                                  f'{settings.disturbance_noise!r} N m): {err}') from err
        self.P = np.asarray(cov) * scale[:, None] * scale[None, :]
        self.L = np.asarray(gain) * scale[:, None] / settings.encoder_resolution
        self.poles = np.asarray(poles)
        full = self.P @ c.T @ np.linalg.inv(c @ self.P @ c.T + rn)
        self.M = full[:self.ne].copy()      # the torques in flight are known: rows of ~0
        self.inflight_gain = full[self.ne:].copy()

    def reset(self, x=None, w=None):
        """Set the a-priori estimate: x = [q - r; qd] (rad, rad/s), w (N m); default 0."""
        self.prior = np.zeros(self.ne)
        if x is not None:
            self.prior[:self.nx] = x
        if w is not None and self.nw:
            self.prior[self.nx:] = w
        self.current = self.prior.copy()

    def update(self, y):
        """Correct the prior with the measured position deviations ``y`` (rad); return s_f."""
        innovation = y - self.prior[:self.n]
        self.current = self.prior + self.M @ innovation
        return self.current

    def predict(self, applied):
        """Propagate the current estimate over one period under the torque ``applied`` (N m)."""
        self.prior = self.phi @ self.current + self.gamma @ applied
        return self.prior

    def shift(self, delta):
        """Move the reference by ``delta`` (rad): the position deviations move by -delta."""
        self.prior[:self.n] -= delta
        self.current[:self.n] -= delta
