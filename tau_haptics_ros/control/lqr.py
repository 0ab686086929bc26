# LQR with integral action on the joint-space linear model (the paper's Section IV.C).
#
# Augmented state z = [q - r; qd; xi], xi = integral of (r - q) dt (3n states). Discrete
# design at the control period T on the zero-order-hold model (Ad, Bd):
#
#     z_{k+1} = [[Ad, 0], [-T [I 0], I]] z_k + [Bd; 0] u_k,     u = -K z,
#     tau = tau0 + u   (tau0: the torque holding the set-point against gravity),
#
# K minimising sum z^T Q z + u^T R u with Q = diag(w_q I, w_v I, w_i I), R = w_r I
# (control.dlqr). The continuous design (control.lqr on the continuous augmented model) is
# available too. Saturated outputs freeze the integrator (conditional integration).
"""LQR with integral action: design on a LinearModel and the discrete control law."""

from dataclasses import asdict, dataclass

import control
import numpy as np

from .base import Controller, ControllerError

__all__ = ['LqrWeights', 'LqrController', 'augmented_model']


@dataclass(frozen=True)
class LqrWeights:
    """Diagonal LQR weights (relative to each other): Q blocks and R.

    Attributes
    ----------
    position, velocity, integral : float
        Weights of q - r (1/rad^2), qd (s^2/rad^2) and the integral of r - q (1/(rad s)^2).
    effort : float
        Weight of the torque deviation u (1/(N m)^2).
    setpoint_weight : float
        b in 0..1: at a set-point change the proportional part acts on q - (b r + (1 - b) q),
        the rest reaching the joint through the integrator (2-DOF, like a PID's b); 1 is the
        plain LQR law.
    discrete : bool
        Design in discrete time at the control period (default) or in continuous time.
    """

    position: float = 1.0e6
    velocity: float = 1.0e2
    integral: float = 1.0e8
    effort: float = 1.0
    setpoint_weight: float = 1.0
    discrete: bool = True

    def __post_init__(self):
        for name in ('position', 'velocity', 'integral', 'effort'):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ControllerError(f'LQR weight {name}: expected a finite number >= 0, got '
                                      f'{value!r}')
        if not self.effort > 0:
            raise ControllerError(f'LQR weight effort: must be > 0, got {self.effort!r}')
        if not 0 <= self.setpoint_weight <= 1:
            raise ControllerError(f'LQR setpoint_weight: expected 0..1, got '
                                  f'{self.setpoint_weight!r}')


def augmented_model(a, b, period=None):
    """Augmented (A, B) with the integral of r - q: continuous, or discrete (ZOH) at period."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    n2, m = b.shape
    n = n2 // 2
    sel = np.hstack([np.eye(n), np.zeros((n, n))])
    if period is None:
        aa = np.block([[a, np.zeros((n2, n))], [-sel, np.zeros((n, n))]])
        return aa, np.vstack([b, np.zeros((n, m))])
    disc = control.sample_system(control.ss(a, b, np.eye(n2), np.zeros((n2, m))), period,
                                 method='zoh')
    ad, bd = np.asarray(disc.A), np.asarray(disc.B)
    aa = np.block([[ad, np.zeros((n2, n))], [-period * sel, np.eye(n)]])
    return aa, np.vstack([bd, np.zeros((n, m))])


class LqrController(Controller):
    """Centralised (MIMO) wall controller: LQR state feedback with integral action.

    Parameters
    ----------
    joint_names, period, torque_limits
        See :class:`~tau_haptics_ros.control.base.Controller`.
    weights : LqrWeights
    model : LinearModel, optional
        Design immediately on this model (see :meth:`design`).
    anti_windup : bool
        Freeze the integrator while an output saturates (default). ``False`` gives the naive
        integrator, for comparison.
    """

    kind = 'lqr'

    def __init__(self, joint_names, period, torque_limits, weights=None, model=None,
                 anti_windup=True):
        super().__init__(joint_names, period, torque_limits)
        self.weights = LqrWeights() if weights is None else weights
        self.anti_windup = anti_windup
        self.gain = None
        self.xi = np.zeros(self.n)
        self._z = np.zeros(3 * self.n)
        if model is not None:
            self.design(model)

    def design(self, model):
        """Compute the gain K (n x 3n) on a LinearModel; set the feed-forward to its tau0."""
        self.check_model(model)
        w = self.weights
        n = self.n
        q = np.diag(np.concatenate([np.full(n, w.position), np.full(n, w.velocity),
                                    np.full(n, w.integral)]))
        r = w.effort * np.eye(n)
        if w.discrete:
            aa, bb = augmented_model(model.A, model.B, self.period)
            gain, _, _ = control.dlqr(aa, bb, q, r)
        else:
            aa, bb = augmented_model(model.A, model.B)
            gain, _, _ = control.lqr(aa, bb, q, r)
        self.gain = np.asarray(gain)
        self._aa, self._bb = aa, bb
        self.set_feedforward(model.tau0)
        return self.gain

    def closed_loop_poles(self):
        """Closed-loop poles: continuous-equivalent (1/s) of the eigenvalues of A - B K."""
        eig = np.linalg.eigvals(self._aa - self._bb @ self.gain)
        if self.weights.discrete:
            eig = np.log(eig.astype(complex)) / self.period
        return eig[np.lexsort((eig.imag, eig.real))]

    def gains(self):
        """JSON-ready description of the design: weights and K split by block."""
        n = self.n
        return {'weights': asdict(self.weights), 'K': self.gain.tolist(),
                'K_position': self.gain[:, :n].tolist(),
                'K_velocity': self.gain[:, n:2 * n].tolist(),
                'K_integral': self.gain[:, 2 * n:].tolist()}

    def reset(self, setpoint, q=None, qd=None, tau=None):
        """Hold ``setpoint`` (rad).

        With the torque ``tau`` being applied (and ``q``, ``qd``): bumpless, the integral
        state is set so that the next output continues ``tau``. With ``q`` only: the
        set-point weight b applies, the integral state taking (1 - b) of the proportional
        step. With neither: zero integral state.
        """
        if self.gain is None:
            raise ControllerError('LQR has no gain yet: design(model) first')
        self.setpoint = self.check('setpoint', setpoint)
        self.xi = np.zeros(self.n)
        if q is None:
            return
        e = self.check('q', q) - self.setpoint
        kq, kv, ki = np.split(self.gain, 3, axis=1)
        if tau is not None:
            qd = np.zeros(self.n) if qd is None else self.check('qd', qd)
            rhs = -kq @ e - kv @ qd + self.feedforward - self.check('tau', tau)
        else:
            rhs = -(1.0 - self.weights.setpoint_weight) * (kq @ e)
        self.xi = np.linalg.lstsq(ki, rhs, rcond=None)[0]

    def track(self, setpoint):
        """Move the set-point (rad) a little, through the set-point weight b.

        A reference step of d changes the proportional part by only b K_q d; the rest,
        (1 - b) K_q d, is moved into the integral state (as :meth:`reset` does at a
        set-point step), so a reference ramp reaches the joints through the integrator,
        smoothly, instead of as a kick of K_q d per period.
        """
        new = self.check('setpoint', setpoint)
        if self.setpoint is not None and self.gain is not None:
            kq, _, ki = np.split(self.gain, 3, axis=1)
            shift = (1.0 - self.weights.setpoint_weight) * (kq @ (new - self.setpoint))
            self.xi = self.xi + np.linalg.lstsq(ki, shift, rcond=None)[0]
        self.setpoint = new

    def _law(self, q, qd, t):
        e = q - self.setpoint
        n, z = self.n, self._z
        z[:n], z[n:2 * n], z[2 * n:] = e, qd, self.xi   # z = [q - r; qd; xi], reused
        u = self.gain @ z
        np.negative(u, out=u)                           # u = -K z, exactly as (-K) z
        tau = self.saturate(self.feedforward + u)
        if not (self.anti_windup and self.saturated.any()):
            self.xi = self.xi - self.period * e
        return tau
