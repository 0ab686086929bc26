# Dynamics of a closed-loop mechanism.
#
# Tree dynamics with closure forces (Pinocchio's constraintDynamics):
#
#     M(q) qdd + h(q, qd) = tau + J_tcp^T w + J_c^T lambda
#     J_c qdd + Jdot_c qd = -Kp c(q) - Kd J_c qd           (Baumgarte-stabilised closures)
#
# tau holds the actuator torques on the actuated joints and -d_i qd_i viscous damping on every
# joint; w = [f; m] is a wrench at the TCP in world axes. On the manifold qd = S qd_a, and
# projecting with S^T (J_c S = 0) removes lambda: at rest the torque balancing gravity and w is
#
#     tau_a = S^T g(q) - (J_tcp S)^T w.
"""Constrained forward dynamics, equilibrium torques and simulation of a mechanism."""

import numpy as np
import pinocchio as pin

from . import kinematics

__all__ = ['generalized_forces', 'forward_dynamics', 'equilibrium_torque',
           'reduced_mass_matrix', 'kinetic_energy', 'potential_energy', 'Simulator']


def generalized_forces(mech, q, v, tau_act, wrench=None):
    """Joint-space forces of the tree (nv): actuator torques, damping and the TCP wrench.

    Parameters
    ----------
    tau_act : array_like
        Actuator torques (N m), ``mech.actuated_joints`` order.
    wrench : array_like, optional
        [fx, fy, fz, mx, my, mz] (N, N m) applied at the TCP, world axes.
    """
    tau = -mech.model.damping * np.asarray(v, float)
    tau[mech.actuated_idx] += tau_act
    if wrench is not None and np.any(wrench):
        tau += kinematics.tcp_jacobian_full(mech, q).T @ np.asarray(wrench, float)
    return tau


def forward_dynamics(mech, q, v, tau_act, wrench=None):
    """Joint accelerations (nv, rad/s^2) of the closed-loop mechanism.

    Closure forces come from Pinocchio's ``constraintDynamics`` with the Baumgarte gains set
    on ``mech.constraint_models``; the closure forces are left in ``mech.constraint_datas``.
    """
    tau = generalized_forces(mech, q, v, tau_act, wrench)
    return pin.constraintDynamics(mech.model, mech.data, np.asarray(q, float),
                                  np.asarray(v, float), tau, mech.constraint_models,
                                  mech.constraint_datas, mech.proximal_settings)


def equilibrium_torque(mech, q, wrench=None, basis=None):
    """Actuator torques (N m) that hold configuration ``q`` at rest against gravity and a wrench.

    ``tau_a = S^T g(q) - (J_tcp S)^T w``, with ``w`` at the TCP in world axes (N, N m).
    """
    s = kinematics.tangent_basis(mech, q) if basis is None else basis
    g = pin.computeGeneralizedGravity(mech.model, mech.data, np.asarray(q, float))
    tau = s.T @ g
    if wrench is not None:
        tau -= (kinematics.tcp_jacobian_full(mech, q) @ s).T @ np.asarray(wrench, float)
    return tau


def reduced_mass_matrix(mech, q, basis=None):
    """Mass matrix seen by the actuated joints, S^T M(q) S (kg m^2), armature included."""
    s = kinematics.tangent_basis(mech, q) if basis is None else basis
    m = pin.crba(mech.model, mech.data, np.asarray(q, float))
    m = np.triu(m) + np.triu(m, 1).T
    return s.T @ m @ s


def kinetic_energy(mech, q, v):
    """Kinetic energy (J); Pinocchio includes the rotors (armature) in it."""
    return pin.computeKineticEnergy(mech.model, mech.data, np.asarray(q, float),
                                    np.asarray(v, float))


def potential_energy(mech, q):
    """Gravitational potential energy (J)."""
    return pin.computePotentialEnergy(mech.model, mech.data, np.asarray(q, float))


class Simulator:
    """Fixed-step simulation of the closed-loop dynamics (all joints, closures stabilised).

    The state is (q, v) of every joint; each step integrates with the classical 4th-order
    Runge-Kutta method, the closures kept by Baumgarte stabilisation inside
    ``constraintDynamics``. Torque inputs are held constant over a step (zero-order hold).

    Parameters
    ----------
    mech : Mechanism
    dt : float
        Integration step (s).
    q0, v0 : array_like, optional
        Initial state (default: home, at rest).
    torque_limits : bool
        Saturate actuator torques at ``mech.torque_limits``.
    """

    def __init__(self, mech, dt=2.5e-4, q0=None, v0=None, torque_limits=True):
        if not dt > 0:
            raise ValueError(f'dt: expected a positive step in s, got {dt!r}')
        self.mech = mech
        self.dt = float(dt)
        self.q = np.array(mech.q_home if q0 is None else q0, dtype=float)
        self.v = np.zeros(mech.nv) if v0 is None else np.array(v0, dtype=float)
        self.t = 0.0
        self.saturate = torque_limits

    def applied_torque(self, tau_act):
        """Return the actuator torque the device applies for a command (saturated, N m)."""
        tau = np.asarray(tau_act, float)
        if self.saturate:
            lim = self.mech.torque_limits
            tau = np.clip(tau, -lim, lim)
        return tau

    def _f(self, q, v, tau, wrench):
        return v, forward_dynamics(self.mech, q, v, tau, wrench)

    def step(self, tau_act, wrench=None):
        """Advance one step with constant actuator torque and TCP wrench; return (q, v)."""
        tau = self.applied_torque(tau_act)
        dt, q, v = self.dt, self.q, self.v
        k1q, k1v = self._f(q, v, tau, wrench)
        k2q, k2v = self._f(q + 0.5 * dt * k1q, v + 0.5 * dt * k1v, tau, wrench)
        k3q, k3v = self._f(q + 0.5 * dt * k2q, v + 0.5 * dt * k2v, tau, wrench)
        k4q, k4v = self._f(q + dt * k3q, v + dt * k3v, tau, wrench)
        self.q = q + dt / 6.0 * (k1q + 2 * k2q + 2 * k3q + k4q)
        self.v = v + dt / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v)
        self.t += dt
        return self.q, self.v

    def run(self, duration, tau_act, wrench=None):
        """Advance ``duration`` seconds with constant inputs; return the number of steps."""
        steps = int(round(duration / self.dt))
        for _ in range(steps):
            self.step(tau_act, wrench)
        return steps
