"""The controller interface shared by every wall controller.

A controller maps a measured joint state to actuator torques at a fixed period::

    controller.reset(setpoint)          # actuated joint positions to hold (rad)
    tau = controller.step(q, qd, t)     # q (rad), qd (rad/s), t (s) -> torques (N m)

The same object runs offline (tests, experiments) and inside the ROS node. Torques are
saturated at each joint's limit. An input that cannot be trusted (wrong size, not finite)
never reaches the control law: ``step`` returns the safe torque (the gravity-holding
feed-forward, saturated) and ``fault`` says why.
"""

import numpy as np

from ..vectors import finite_sum

__all__ = ['Controller', 'ControllerError', 'check_fields']

#: the integral's dead zone around the set-point, in counts (Controller.integral_error)
_HALF_COUNT = 0.5 * (1 + 1e-6)


class ControllerError(ValueError):
    """A controller configuration or design that cannot be used, with the reason."""


def check_fields(obj, what, names, expected, strict=True):
    """Refuse a field of ``obj`` that is not finite and above zero (or >= 0 if not ``strict``).

    Raises
    ------
    ControllerError
        ``'<what> <name>: expected <expected>, got <value>'`` for the first bad field.
    """
    for name in names:
        value = getattr(obj, name)
        if not (np.isfinite(value) and (value > 0 if strict else value >= 0)):
            raise ControllerError(f'{what} {name}: expected {expected}, got {value!r}')


class Controller:
    """Base class: joint names, period, torque limits, feed-forward and input checking.

    Parameters
    ----------
    joint_names : list of str
        Actuated joints, in command order.
    period : float
        Control period (s).
    torque_limits : array_like
        Largest torque magnitude per joint (N m).
    """

    def __init__(self, joint_names, period, torque_limits):
        self.joint_names = list(joint_names)
        n = len(self.joint_names)
        if not (np.isfinite(period) and period > 0):
            raise ControllerError(f'period: expected a positive control period in s, got '
                                  f'{period!r}')
        limits = np.broadcast_to(np.asarray(torque_limits, dtype=float), (n,)).copy()
        if not np.all(limits > 0):
            raise ControllerError(f'torque_limits: expected positive limits in N m, got '
                                  f'{limits.tolist()}')
        self.n = n
        self._shape = (n,)
        self.period = float(period)
        limits.flags.writeable = False      # replaced, never changed in place (saturate)
        self.torque_limits = limits
        self._low = self._low_of = None     # -torque_limits, and the limits it is of
        self.setpoint = None
        self.feedforward = np.zeros(n)
        self.fault = None
        self.saturated = np.zeros(n, dtype=bool)
        #: one encoder count (rad) when the integral rests within half a count (see
        #: :meth:`integral_error`); None: the error as measured (the paper's law)
        self.integral_quantum = None

    def integral_error(self, e):
        """Return the position error (rad) the integral action integrates.

        With :attr:`integral_quantum` (one encoder count, the ``integral_in_counts``
        parameter), zero where the measured position is on a count next to the set-point
        (within half a count of it), else ``e``: measured positions lie on the encoder's
        counts, so a set-point between two of them leaves an error the integral would wind
        up forever, until the joint steps to the next count and back (the encoder limit
        cycle at rest). The integral then rests on either neighbour of the set-point, and
        acts on the whole measured error beyond them. Without it, ``e`` as it is.
        """
        zone = self.integral_dead_zone()
        if zone is None:
            return e
        # np.where(np.abs(e) <= zone, 0.0, e), in Python floats (a third of its cost on six)
        return np.array([0.0 if abs(x) <= zone else x for x in e.tolist()])

    def integral_dead_zone(self):
        """Return the largest error (rad) :meth:`integral_error` zeroes, or None for none."""
        quantum = self.integral_quantum
        # readings are offset + n counts in floating point: half a count, give or take 1e-6
        return None if quantum is None else _HALF_COUNT * quantum

    def check(self, name, value):
        """Return ``value`` as n finite floats, else raise ValueError naming it."""
        value = np.asarray(value, dtype=float)
        if value.shape == self._shape and finite_sum(value):
            # the per-step path: a sum is finite only if every term is (no wrappers)
            return value
        if value.shape != (self.n,):
            raise ValueError(f'{name}: expected {self.n} values ({self.joint_names}), got shape '
                             f'{value.shape}')
        if not np.all(np.isfinite(value)):
            raise ValueError(f'{name}: non-finite value in {value.tolist()}')
        raise ValueError(f'{name}: values too large to be joint quantities (their sum '
                         f'overflows): {value.tolist()}')

    def check_model(self, model):
        """Refuse a model that cannot be designed on, saying why.

        The model's joints must be the controller's, in order; A must be 2n x 2n and B
        2n x n, finite; (A, B) must be controllable (Popov-Belevitch-Hautus test: rank
        [A - lambda I, B] = 2n at every eigenvalue lambda of A).
        """
        if list(model.joint_names) != self.joint_names:
            raise ControllerError(f'model joints {model.joint_names} differ from the '
                                  f'controller joints {self.joint_names}')
        a, b = np.asarray(model.A, dtype=float), np.asarray(model.B, dtype=float)
        n2 = 2 * self.n
        if a.shape != (n2, n2) or b.shape != (n2, self.n):
            raise ControllerError(f'linear model: expected A {n2}x{n2} and B {n2}x{self.n} '
                                  f'for {self.n} joints, got A {a.shape} and B {b.shape}')
        if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
            raise ControllerError('linear model: A or B has non-finite entries')
        scale = max(np.abs(a).max(), np.abs(b).max(), 1.0)
        for lam in np.linalg.eigvals(a):
            sv = np.linalg.svd(np.hstack([a - lam * np.eye(n2), b]), compute_uv=False)
            if sv[-1] <= 1e-9 * scale:
                raise ControllerError(f'linear model: (A, B) is not controllable (the mode '
                                      f'at eigenvalue {lam:.6g} 1/s cannot be moved by the '
                                      f'torques)')

    def saturate(self, tau):
        """Clip torques at the limits; remember which joints saturated."""
        # np.clip's result, without its Python wrapper (a third of a control step); the
        # limits' negation made once for the limits of the moment
        limits = self.torque_limits
        if self._low_of is not limits:
            self._low, self._low_of = -limits, limits
        out = np.minimum(np.maximum(tau, self._low), limits)
        self.saturated = out != tau
        return out

    def safe_torque(self):
        """Torque commanded when the input cannot be trusted: the feed-forward, saturated."""
        return np.clip(self.feedforward, -self.torque_limits, self.torque_limits)

    def set_feedforward(self, tau0):
        """Set the feed-forward torque (N m) that holds the set-point against gravity."""
        self.feedforward = self.check('feedforward', tau0)

    def track(self, setpoint):
        """Move the set-point (rad) without touching the controller's memory.

        For a reference that moves a little every period (a bounded-speed approach): unlike
        :meth:`reset`, the integral and filter states carry on.
        """
        self.setpoint = self.check('setpoint', setpoint)

    def reset(self, setpoint, q=None, qd=None, tau=None):
        """Hold ``setpoint`` (rad).

        With ``q``, ``qd`` and the torque ``tau`` being applied (bumpless transfer), the
        controller's memory is set so that its next output continues ``tau``; without them
        it starts from rest (zero integral state).
        """
        raise NotImplementedError

    def step(self, q, qd, t):
        """Return the saturated torques (N m) for the measured state; never raises on input."""
        try:
            q = self.check('q', q)
            qd = self.check('qd', qd)
        except ValueError as err:
            self.fault = str(err)
            return self.safe_torque()
        if self.setpoint is None:
            self.fault = 'no set-point: reset(setpoint) first'
            return self.safe_torque()
        self.fault = None
        return self._law(q, qd, float(t))

    def law(self, q, qd, t):
        """Return the saturated torques (N m) for a state already checked (see :meth:`check`).

        The per-period path of a caller that validates its input itself (the wall loop):
        :meth:`step` without the second check.
        """
        if self.setpoint is None:
            self.fault = 'no set-point: reset(setpoint) first'
            return self.safe_torque()
        self.fault = None
        return self._law(q, qd, t)

    def _law(self, q, qd, t):
        raise NotImplementedError
