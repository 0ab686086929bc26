"""The reference trajectory a wall controller regulates to when its set-point changes.

A set-point step hands the loop an error its motors cannot follow: the law drives them into
their torque limits (every motor, for the MIMO LQR, whose torque direction the clipping then
distorts; the PIDs' integrators wind up). With a trajectory the loop regulates instead to
r_f, which moves to the set-point along the fastest motion whose acceleration stays within
a_i per joint, and the feed-forward M r_f'' carries that acceleration. Each period:

    v' = sign(e) (sqrt(a^2 T^2 / 4 + 2 a |e|) - a T / 2),   e = r - r_f - T r_f' / 2,
    r_f' <- r_f' + clip(v' - r_f', -a T, a T),   r_f <- r_f + T (old + new r_f') / 2,

the speed v' that of the braking curve (the distance left after the period is then
v'^2 / (2 a)), the position integrated exactly for the constant acceleration of the period;
within half a period's acceleration of the set-point, at rest, r_f snaps onto it. With a
speed bound (``max_rate``, rad/s: the wall loop's ``setpoint_speed`` while it approaches a
new set-point) v' is clipped to it, so that r_f, lagging behind a ramp after a re-design
mid-approach, follows on at the ramp's speed instead of catching up faster.

The bound: a_i = h min_j (tau_lim_j - |tau0_j|) / |M_ji| for the MIMO law (joint i
accelerated alone, the others held, no motor's share beyond h of the headroom its gravity
load leaves, :func:`mimo_accelerations`), a_i = h (tau_lim_i - |tau0_i|) / M_ii for a SISO
law (each joint its own inertia only, :func:`siso_accelerations`).
"""

import numpy as np

from .base import ControllerError

__all__ = ['ReferenceTrajectory', 'mimo_accelerations', 'siso_accelerations', 'SNAP_PERIODS']

#: A start at rest this close to the set-point, in a T^2 (a move over in as many periods),
#: starts on it (ReferenceTrajectory.reset).
SNAP_PERIODS = 4.0


def _spare(tau0, torque_limits):
    return np.maximum(np.asarray(torque_limits, float) - np.abs(np.asarray(tau0, float)), 0.0)


def mimo_accelerations(mass, tau0, torque_limits, headroom):
    """Return a_i (rad/s^2) = h min_j (tau_lim_j - |tau0_j|) / |M_ji| per joint.

    ``mass``: the mass matrix in the actuated joints (n x n, kg m^2), ``tau0``: the torques
    holding the set-point (N m), ``torque_limits`` (N m), ``headroom`` h in 0..1.
    """
    mass = np.abs(np.asarray(mass, float))
    with np.errstate(divide='ignore'):
        return headroom * np.min(_spare(tau0, torque_limits)[:, None] / mass, axis=0)


def siso_accelerations(inertia, tau0, torque_limits, headroom):
    """Return a_i (rad/s^2) = h (tau_lim_i - |tau0_i|) / J_i per joint (SISO: its own J_i)."""
    return headroom * _spare(tau0, torque_limits) / np.asarray(inertia, float)


class ReferenceTrajectory:
    """Bounded-acceleration motion of the regulated reference towards the set-point.

    Parameters
    ----------
    mass : array_like
        n x n (kg m^2): the feed-forward is ``mass @ r_f''`` (a diagonal one for SISO laws).
    accel : array_like
        Each joint's acceleration bound a_i (rad/s^2, > 0).
    period : float
        Control period T (s).
    """

    def __init__(self, mass, accel, period):
        accel = np.asarray(accel, dtype=float)
        mass = np.asarray(mass, dtype=float)
        n = len(accel)
        if mass.shape != (n, n) or not np.all(np.isfinite(mass)):
            raise ControllerError(f'reference trajectory: expected a finite {n} x {n} mass '
                                  f'matrix, got shape {mass.shape}')
        if not np.all(np.isfinite(accel) & (accel > 0)):
            raise ControllerError(f'reference trajectory: no torque headroom to move a joint '
                                  f'(accelerations {accel.tolist()} rad/s^2, expected > 0): '
                                  f'gravity takes a motor\'s whole torque at the set-point')
        self.mass, self.accel, self.period = mass, accel, float(period)
        self.position = None                  # r_f (rad)
        self.rate = np.zeros(n)               # r_f' (rad/s)
        self.torque = np.zeros(n)             # M r_f'' over the last period (N m)
        #: speed bound of r_f' per joint (rad/s), or None (the acceleration bound alone)
        self.max_rate = None

    def reset(self, position, rate=None, setpoint=None):
        """Start at ``position`` (rad), moving at ``rate`` (rad/s; default at rest).

        With ``setpoint`` (rad): a start at rest within :data:`SNAP_PERIODS` a T^2 of it on
        every joint (a move over in 4 periods) starts on it instead. Such a gap is the
        encoder's (a device at rest on its set-point reads up to half a count off it), and a
        move planned over it would be a full-bound acceleration and braking within a few
        periods: torque pulses of M a (0.9 N m for the realistic LQR at home) for a
        displacement of a count, which the feedback takes with a few hundredths of a N m.
        """
        self.position = np.array(position, dtype=float)
        self.rate = np.zeros(len(self.accel)) if rate is None else np.array(rate, dtype=float)
        self.torque = np.zeros(len(self.accel))
        self.max_rate = None     # a new start: the wall loop bounds an approach's own again
        if setpoint is not None and not np.count_nonzero(self.rate):
            setpoint = np.asarray(setpoint, dtype=float)
            near = SNAP_PERIODS * self.accel * self.period ** 2
            if np.all(np.abs(setpoint - self.position) <= near):
                self.position = setpoint.copy()

    def advance(self, setpoint):
        """Move one period towards ``setpoint`` (rad); return r_f's move (rad)."""
        a, t = self.accel, self.period
        rate = self.rate
        left = setpoint - self.position
        at = a * t
        ahead = left - 0.5 * t * rate
        brake = np.sign(ahead) * (np.sqrt(0.25 * at * at + 2.0 * a * np.abs(ahead)) - 0.5 * at)
        if self.max_rate is not None:
            brake = np.clip(brake, -self.max_rate, self.max_rate)
        new_rate = rate + np.clip(brake - rate, -at, at)
        delta = 0.5 * (rate + new_rate) * t
        arrived = (np.abs(left - delta) <= 0.5 * at * t) & (np.abs(rate) <= at)
        delta = np.where(arrived, left, delta)
        new_rate = np.where(arrived, 0.0, new_rate)
        self.torque = self.mass @ ((new_rate - rate) / t)
        self.rate = new_rate
        self.position = self.position + delta
        return delta
