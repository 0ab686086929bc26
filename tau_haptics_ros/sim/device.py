"""The virtual prototype: the device as a controller sees it, one control period at a time.

Actuator torques are saturated at the joints' limits and held over the period (zero-order
hold) while the nonlinear constrained dynamics (every joint, closures Baumgarte-stabilised)
integrate ``substeps`` RK4 steps; the TCP wrench is the disturbance profile's value at the
start of the period plus any external wrench. This object is the whole of ``tau_sim``'s
physics, and what the offline experiments run.
"""

import bisect

import numpy as np

from .. import kinematics
from ..dynamics import Simulator

__all__ = ['WrenchProfile', 'VirtualDevice', 'SUBSTEPS', 'REFERENCE_SUBSTEPS']

#: RK4 steps per control period that we ship (tau_sim, the offline experiments): one, at the
#: 1 kHz control rate. The plant's fastest own dynamics (Baumgarte closure poles at -20 1/s,
#: open-loop poles within 6 1/s; the torque is held over the period) are slow against 1 kHz:
#: over the paper's experiment one step per period gives the same joint positions as four to
#: ~1e-15 rad (test_dynamics checks 1e-12), so the three extra steps bought nothing.
SUBSTEPS = 1
#: The finer rate the shipped one is checked against.
REFERENCE_SUBSTEPS = 4


class WrenchProfile:
    """Piecewise-constant TCP wrench: ``wrenches[i]`` from ``start_times[i]`` on (s, N, N m).

    Before the first start time the wrench is zero. The paper's push is
    ``WrenchProfile([0.05, 0.30], [[0, 0, 5, 0, 0, 0], [0] * 6])``.
    """

    def __init__(self, start_times=(), wrenches=()):
        times = np.asarray(start_times, dtype=float).reshape(-1)
        w = np.asarray(wrenches, dtype=float).reshape(-1)
        if w.size != 6 * times.size:
            raise ValueError(f'wrench profile: {times.size} start times need {6 * times.size} '
                             f'wrench values (6 each: fx fy fz mx my mz), got {w.size}')
        if np.any(np.diff(times) <= 0) or not np.all(np.isfinite(times)):
            raise ValueError(f'wrench profile: start times must increase, got {times.tolist()}')
        if not np.all(np.isfinite(w)):
            raise ValueError('wrench profile: non-finite wrench value')
        self.start_times = times
        self._starts = times.tolist()
        self.wrenches = w.reshape(-1, 6)
        self._active = [row if row.any() else None for row in self.wrenches]

    @classmethod
    def step(cls, force, start, stop, axis=2):
        """Build a force (N) along world ``axis`` from ``start`` to ``stop`` (s)."""
        on = np.zeros(6)
        on[axis] = force
        return cls([start, stop], [on, np.zeros(6)])

    def __call__(self, t):
        """Wrench [fx, fy, fz, mx, my, mz] (N, N m) at time ``t`` (s)."""
        i = bisect.bisect_right(self._starts, t + 1e-12) - 1  # np.searchsorted, side='right'
        return self.wrenches[i].copy() if i >= 0 else np.zeros(6)

    def active(self, t):
        """Return the wrench at ``t`` if it is not zero, else None (read-only: do not modify)."""
        i = bisect.bisect_right(self._starts, t + 1e-12) - 1
        return self._active[i] if i >= 0 else None


class VirtualDevice:
    """Simulated TAU: sample, command, advance one control period.

    Parameters
    ----------
    mech : Mechanism
    period : float
        Control period (s); the device advances by it per command.
    substeps : int
        RK4 steps per period.
    q0 : array_like, optional
        Initial configuration of every joint (default home); starts at rest.
    profile : WrenchProfile, optional
        Scripted TCP disturbance.
    """

    def __init__(self, mech, period=1e-3, substeps=SUBSTEPS, q0=None, profile=None):
        if int(substeps) < 1:
            raise ValueError(f'substeps: expected an integer >= 1, got {substeps!r}')
        self.mech = mech
        self.period = float(period)
        self.substeps = int(substeps)
        self.sim = Simulator(mech, dt=self.period / self.substeps, q0=q0)
        self.profile = WrenchProfile() if profile is None else profile
        self.steps = 0
        self.applied = np.zeros(len(mech.actuated_idx))

    @property
    def t(self):
        """Return the simulated time (s): steps x period."""
        return self.steps * self.period

    @property
    def q(self):
        """Every joint's position (rad)."""
        return self.sim.q

    @property
    def v(self):
        """Every joint's velocity (rad/s)."""
        return self.sim.v

    def actuated_state(self):
        """(q, qd) of the actuated joints, in command order."""
        act = self.mech.actuated_idx
        return self.sim.q[act], self.sim.v[act]  # fancy indexing: copies

    def tcp_pose(self):
        """TCP pose [px, py, pz, alpha, beta, gamma] (m, rad)."""
        return kinematics.tcp_pose(self.mech, self.sim.q)

    def advance(self, command, extra_wrench=None):
        """Hold ``command`` (N m, saturated) for one period; return the applied torque."""
        active = getattr(self.profile, 'active', None)   # a WrenchProfile: None when zero
        wrench = active(self.t) if active is not None else self.profile(self.t)
        if extra_wrench is not None:
            extra = np.asarray(extra_wrench, dtype=float)
            wrench = extra if wrench is None else wrench + extra
        tau = self.sim.advance(command, wrench, self.substeps)
        self.applied = tau
        self.steps += 1
        return tau
