# The user's hand on the handle: a point mass m coupled to the TCP by a spring k and a damper
# b (translational, 3-D, world axes), pushed by the user's force F_u(t):
#
#     m xdd_h = F_u - F_c,      F_c = k (x_h - p) + b (xd_h - pd)
#
# where p, pd are the TCP's position and velocity and F_c is the force the hand exerts on the
# handle (the device gets +F_c at the TCP, the hand -F_c). Per physics step h the handle is
# taken to move on at its velocity of the start of the step, p(t) = p0 + pd0 (t - t0), and
# the hand is integrated by the implicit midpoint rule (per axis, c = h^2 k / 4 + h b / 2):
#
#     xd_h+ = ((m - c) xd_h + h (F_u - k (x_h - p0 - h pd0 / 2) + b pd0)) / (m + c)
#     x_h+  = x_h + h (xd_h + xd_h+) / 2
#     F_c   = F_u - m (xd_h+ - xd_h) / h        (the coupling force at the step's midpoint)
#
# The same F_c then acts on the handle over the step: action and reaction are equal step by
# step (the momentum given to the device is the momentum the hand lost), the hand alone is
# stable at any step (the rule is A-stable and keeps a lone spring's energy), and a hand
# pushing a handle held still settles at F_c = F_u.
"""The user's hand: a mass-spring-damper between the user's push and the handle.

Values of the ``realistic`` preset, 0.3 kg, 500 N/m and 5 N s/m, are of the order that
system identification of a human hand and arm grasping a haptic handle reports, where the
figures vary several-fold with grip force, posture and subject:

- Hajian, A. Z. and Howe, R. D. (1997), "Identification of the mechanical impedance at the
  human finger tip", ASME J. Biomech. Eng. 119(1), 109-114: a second-order mass-spring-damper
  model of the finger tip, with stiffness and damping rising with the force it exerts (the
  model structure used here; a single finger's mass is far smaller than a grasping hand's);
- Kuchenbecker, K. J., Park, J. G. and Niemeyer, G. (2003), "Characterizing the human wrist
  for improved haptic interaction", Proc. ASME IMECE: the hand and wrist on a handle as a
  grip-dependent mass-spring-damper;
- van Beek, F. E. et al. (2015), "Haptic perception of force magnitude and its relation to
  postural arm dynamics in 3D", Sci. Rep. 5, 18004: one trial of the arm at a handle fitted
  with M = 0.554 kg, B = 6.45 N s/m, K = 135 N/m (the source of the mass's and the damper's
  order of magnitude; 500 N/m is a firmer grip's stiffness).

The preset's three numbers are the ones issue 12 asks for; they were not fitted here.
"""

from dataclasses import dataclass
import math

import numpy as np

__all__ = ['HandModel', 'Hand', 'held_handle_force']


def _positive(name, value):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or \
            not math.isfinite(value) or value <= 0:
        raise ValueError(f'hand {name}: expected a positive finite number, got {value!r}')
    return float(value)


@dataclass(frozen=True)
class HandModel:
    """Parameters of the user's hand (see the module's header for the equations).

    Attributes
    ----------
    mass : float
        Hand mass m (kg) moving with the user's push. Default 0.3.
    stiffness : float
        Spring k between hand and handle (N/m). Default 500.
    damping : float
        Damper b between hand and handle (N s/m); >= 0. Default 5.
    """

    mass: float = 0.3
    stiffness: float = 500.0
    damping: float = 5.0

    def __post_init__(self):
        _positive('mass', self.mass)
        _positive('stiffness', self.stiffness)
        if isinstance(self.damping, bool) or not isinstance(self.damping, (int, float)) or \
                not math.isfinite(self.damping) or self.damping < 0:
            raise ValueError(f'hand damping: expected a finite number >= 0 (N s/m), got '
                             f'{self.damping!r}')


class Hand:
    """State of the hand (position and velocity, m and m/s, world axes) and its step.

    Parameters
    ----------
    model : HandModel
    position : array_like
        Initial hand position (m): the TCP's, so that the spring starts relaxed.
    """

    def __init__(self, model, position):
        self.model = model
        self._x = [float(c) for c in np.asarray(position, dtype=float).reshape(3)]
        self._v = [0.0, 0.0, 0.0]
        self._force = [0.0, 0.0, 0.0]
        self._h = None               # the step the coefficients below are for
        #: the user's force (N, 3 floats) that :meth:`coupling` pushes with
        self.push = [0.0, 0.0, 0.0]
        #: the sum of the forces :meth:`coupling` returned (N), for a mean over a period
        self.total = [0.0, 0.0, 0.0]

    @property
    def x(self):
        """Hand position (m, world axes)."""
        return np.array(self._x)

    @property
    def v(self):
        """Hand velocity (m/s, world axes)."""
        return np.array(self._v)

    @property
    def force(self):
        """Force (N) the hand put on the handle over the last step."""
        return np.array(self._force)

    def step(self, h, push, p, pd):
        """Advance the hand by ``h`` s; return the force F_c (N, list of 3) on the handle.

        Parameters
        ----------
        h : float
            Step (s).
        push : array_like
            The user's force F_u on the hand (N, world axes, 3 values).
        p, pd : array_like
            TCP position (m) and velocity (m/s) at the start of the step; the handle is
            taken to move on at pd over the step.
        """
        if self._h != h:
            m, k, b = self.model.mass, self.model.stiffness, self.model.damping
            c = h * h * k / 4.0 + h * b / 2.0
            self._h, self._coef = h, ((m - c) / (m + c), h / (m + c), m / h)
        k, b = self.model.stiffness, self.model.damping
        keep, gain, inertia = self._coef
        x, v, force = self._x, self._v, self._force
        half = 0.5 * h
        for i, (fu, pi, vi) in enumerate(zip(push, p, pd)):   # floats: 3 values, no numpy
            v_new = keep * v[i] + gain * (fu - k * (x[i] - pi - half * vi) + b * vi)
            x[i] += half * (v[i] + v_new)
            force[i] = fu - inertia * (v_new - v[i])
            v[i] = v_new
        return list(force)

    def coupling(self, p, pd, h):
        """Step with the push :attr:`push`; add the force to :attr:`total`; return it.

        The simulator's per-step callback (``Simulator.advance(tcp_force=...)``).
        """
        force = self.step(h, self.push, p, pd)
        total = self.total
        total[0] += force[0]
        total[1] += force[1]
        total[2] += force[2]
        return force


def held_handle_force(model, push, steps, period, substeps):
    """Return the force (N, (steps + 1, 3), world axes) a hand puts on a handle held still.

    The hand of ``model`` starts relaxed at the handle; ``push(t)`` is the user's force on it
    (N, 3 values) over the period from t = k ``period``, k = 0..steps, integrated in
    ``substeps`` physics steps per period as the device does it. Row k is the mean coupling
    force over period k: what the device's wrench record holds. Against a handle held still
    an underdamped hand overshoots the user's force step (the preset's damping ratio,
    b / (2 sqrt(k m)) = 0.20, gives a peak 1.5 times the push).
    """
    hand = Hand(model, np.zeros(3))
    still = [0.0, 0.0, 0.0]
    h = period / substeps
    out = np.zeros((steps + 1, 3))
    for k in range(steps + 1):
        hand.push = [float(f) for f in np.asarray(push(k * period), dtype=float)[:3]]
        hand.total = [0.0, 0.0, 0.0]
        for _ in range(substeps):
            hand.coupling(still, still, h)
        out[k] = hand.total
    return out / substeps
