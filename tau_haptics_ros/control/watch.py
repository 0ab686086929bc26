# Wall-loss detection: when is the wall no longer held?
#
# Three symptoms, each on the measured state of the actuated joints at the control period:
#
#   deviation   max_i |q_i - r_i| > deviation_rad        for longer than deviation_time_s
#   saturation  some |tau_i| at the torque limit         for longer than saturation_time_s
#   assembly    the measured position no longer assembles on the set-point's branch
#
# r is the set-point being held. Neither symptom counts during a bounded-speed approach
# (the controllers lag the moving reference by a few mrad), a take-over (stopping a
# drifting device saturated the PIDs for 28 ms), nor for settle_s after they end (Table
# II's settling time): the caller updates the timers only then. "Longer
# than" is measured on the states' stamps (to 1 ns, so that a sum of periods that lands on
# the limit is not beyond it): a symptom seen at stamps t_a .. t_b (every state in between
# showing it) has lasted t_b - t_a. The
# defaults: Table II's joint deviation (1e-3 rad) for 50 ms, saturation for 20 ms (the
# paper's 5 N push needs at most 1.05 N m of the 2 available; a push the motors cannot hold
# saturates them at once).
"""Detect a lost wall from the measured joint states: deviation, saturation, assembly."""

from dataclasses import dataclass

from .. import native
from .base import ControllerError, check_fields

__all__ = ['LossLimits', 'LossDetector', 'FaultRamp']

#: the deviation in one C++ call (_laws.cpp), where built; else in Python floats
_native_deviation = native.law('deviation')

_NS = 1e-9   # s: stamps are sums of periods; a sum landing on a limit is not beyond it


@dataclass(frozen=True)
class LossLimits:
    """When the wall counts as lost, and what the loop does then (SI units).

    Attributes
    ----------
    deviation_rad : float
        Largest deviation of an actuated joint from its reference (rad); Table II's 1e-3.
    deviation_time_s : float
        How long the deviation may exceed it before the wall counts as lost (s).
    saturation_time_s : float
        How long a torque may stay at its limit before the wall counts as lost (s).
    settle_s : float
        After an approach, how long the controller may settle before its deviation counts
        (s); Table II's settling time.
    branch_every : int
        Control periods between two checks that the measured position assembles on the
        set-point's branch (a closure solve and a determinant, ~100 us together: every
        50 periods costs 2 us a period and sees a change of branch within 50 ms).
    hold_s, ramp_s : float
        The reaction: gravity compensation of the measured position (the device floats,
        no stiffness, nothing pushes the hand) for ``hold_s``, then the torque ramped down
        to zero over ``ramp_s``; ``ramp_s`` = 0 keeps the gravity compensation.
    """

    deviation_rad: float = 1e-3
    deviation_time_s: float = 0.05
    saturation_time_s: float = 0.02
    settle_s: float = 0.1
    branch_every: int = 50
    hold_s: float = 1.0
    ramp_s: float = 1.0

    def __post_init__(self):
        check_fields(self, 'loss limit', ('deviation_rad', 'deviation_time_s',
                                          'saturation_time_s'), 'a positive number')
        check_fields(self, 'fault reaction', ('hold_s', 'ramp_s', 'settle_s'),
                     'a number >= 0 (s)', strict=False)
        if isinstance(self.branch_every, bool) or int(self.branch_every) != self.branch_every \
                or self.branch_every < 1:
            raise ControllerError(f'loss limit branch_every: expected an integer >= 1 '
                                  f'(periods), got {self.branch_every!r}')


class LossDetector:
    """Timers of the deviation and saturation symptoms, on the states' stamps.

    Parameters
    ----------
    limits : LossLimits
    joint_names : list of str
        Actuated joints, in the order of the values given to :meth:`update`.
    """

    def __init__(self, limits, joint_names):
        self.limits = limits
        self.joint_names = list(joint_names)
        self.reset()

    def reset(self):
        """Forget the symptoms seen so far (a new start, a new set-point)."""
        self._deviating_since = None
        self._saturated_since = None

    def update(self, t, q, reference, saturated):
        """Return why the wall is lost at stamp ``t`` (s), or None.

        Parameters
        ----------
        q, reference : numpy.ndarray
            Measured positions of the actuated joints and the set-point held (rad), finite
            (the loop checks its states before).
        saturated : numpy.ndarray of bool
            Which torques are at their limit.
        """
        lim = self.limits
        top, worst = _deviation(q, reference)
        if top > lim.deviation_rad:
            if self._deviating_since is None:
                self._deviating_since = t
            elif t - self._deviating_since > lim.deviation_time_s + _NS:
                return (f'wall lost: {self.joint_names[worst]} {top:.3g} rad from its '
                        f'reference (limit {lim.deviation_rad:g} rad) for '
                        f'{t - self._deviating_since:.3f} s (limit '
                        f'{lim.deviation_time_s:g} s)')
        else:
            self._deviating_since = None
        if True in saturated.tolist():
            if self._saturated_since is None:
                self._saturated_since = t
            elif t - self._saturated_since > lim.saturation_time_s + _NS:
                names = [n for n, s in zip(self.joint_names, saturated) if s]
                return (f'wall lost: torque at its limit on {names} for '
                        f'{t - self._saturated_since:.3f} s (limit '
                        f'{lim.saturation_time_s:g} s)')
        else:
            self._saturated_since = None
        return None


class FaultRamp:
    """The torque scale of the fault reaction: 1 for ``hold_s``, then down to 0 over ``ramp_s``.

    Parameters
    ----------
    limits : LossLimits
    t0 : float
        Stamp of the fault (s).
    """

    def __init__(self, limits, t0):
        self.hold_s, self.ramp_s, self.t0 = limits.hold_s, limits.ramp_s, float(t0)

    def scale(self, t):
        """Return the factor (0..1) on the gravity-compensation torque at stamp ``t`` (s)."""
        elapsed = t - self.t0 - self.hold_s
        if elapsed <= 0 or self.ramp_s == 0:
            return 1.0
        return max(0.0, 1.0 - elapsed / self.ramp_s)


def _deviation(q, reference):
    # (the largest |q - reference| (rad), its joint): the first of equal deviations, as
    # numpy's argmax; in C++ for float64 vectors, else in Python floats (a third of numpy's
    # cost on six values, vectors.py); the same values either way
    if _native_deviation is not None:
        try:
            return _native_deviation(q, reference)
        except ValueError:       # not arrays it takes as they are
            pass
    dev = [abs(a - b) for a, b in zip(q.tolist(), reference.tolist())]
    top = max(dev)
    return top, dev.index(top)
