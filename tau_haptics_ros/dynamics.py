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

    The hot path (:meth:`advance`, four ``constraintDynamics`` calls per step) works in
    buffers allocated once, on the stacked state x = [q; v], in the same floating-point
    order as the plain formula ``x + dt / 6 (k1 + 2 k2 + 2 k3 + k4)``.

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
        nv = mech.nv
        self._x = np.zeros(2 * nv)
        self._x[:nv] = mech.q_home if q0 is None else np.asarray(q0, dtype=float)
        if v0 is not None:
            self._x[nv:] = np.asarray(v0, dtype=float)
        self.t = 0.0
        self.saturate = torque_limits
        self._neg_damping = -np.asarray(mech.model.damping, dtype=float)
        self._tau_tree = np.zeros(nv)    # actuator torques scattered into the tree's joints
        self._forces = np.zeros(nv)      # generalized forces of one stage
        self._wrench_force = np.zeros(nv)
        self._stage_buf = np.zeros(3 * nv)       # [q_s; v_s; a_s]
        self._xs = self._stage_buf[:2 * nv]      # stage state [q_s; v_s]
        self._k = self._stage_buf[nv:]           # stage derivative [v_s; a_s]
        self._qs, self._vs = self._stage_buf[:nv], self._stage_buf[nv:2 * nv]
        self._a_start = 2 * nv
        self._model, self._data = mech.model, mech.data
        self._cmodels, self._cdatas = mech.constraint_models, mech.constraint_datas
        self._prox, self._tcp_frame = mech.proximal_settings, mech.tcp_frame
        self._acc = np.zeros(2 * nv)     # k1 + 2 k2 + 2 k3 + k4
        self._tmp = np.zeros(2 * nv)

    @property
    def q(self):
        """Every joint's position (rad); a view of the state, replaced at each step."""
        return self._x[:self.mech.nv]

    @q.setter
    def q(self, value):
        self._x = self._x.copy()
        self._x[:self.mech.nv] = value

    @property
    def v(self):
        """Every joint's velocity (rad/s); a view of the state, replaced at each step."""
        return self._x[self.mech.nv:]

    @v.setter
    def v(self, value):
        self._x = self._x.copy()
        self._x[self.mech.nv:] = value

    def applied_torque(self, tau_act):
        """Return the actuator torque the device applies for a command (saturated, N m)."""
        tau = np.asarray(tau_act, float)
        if self.saturate:
            lim = self.mech.torque_limits
            tau = np.minimum(np.maximum(tau, -lim), lim)  # np.clip without its wrapper
        return tau

    def _stage(self, wrench):
        # self._stage_buf = [q_s; v_s; a_s]: fill a_s = a(q_s, v_s, tau), tau = -d v_s +
        # tau_act (+ J_tcp(q_s)^T w); then k_s = [v_s; a_s] is the buffer's last 2 nv entries
        buf, forces, q, v = self._stage_buf, self._forces, self._qs, self._vs
        np.multiply(self._neg_damping, v, out=forces)
        np.add(forces, self._tau_tree, out=forces)
        if wrench is not None:
            jac = pin.computeFrameJacobian(self._model, self._data, q, self._tcp_frame,
                                           pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
            np.dot(jac.T, wrench, out=self._wrench_force)
            np.add(forces, self._wrench_force, out=forces)
        buf[self._a_start:] = pin.constraintDynamics(
            self._model, self._data, q, v, forces, self._cmodels, self._cdatas, self._prox)

    def _rk4(self, wrench):
        dt, x, acc, tmp = self.dt, self._x, self._acc, self._tmp
        xs, k = self._xs, self._k
        half = 0.5 * dt
        np.copyto(xs, x)
        self._stage(wrench)                                  # k1
        np.copyto(acc, k)
        np.multiply(k, half, out=tmp)
        np.add(x, tmp, out=xs)
        for weight in (half, dt):                            # k2, k3
            self._stage(wrench)
            np.multiply(k, 2.0, out=tmp)
            np.add(acc, tmp, out=acc)
            np.multiply(k, weight, out=tmp)
            np.add(x, tmp, out=xs)
        self._stage(wrench)                                  # k4
        np.add(acc, k, out=acc)
        np.multiply(acc, dt / 6.0, out=tmp)
        self._x = np.add(x, tmp)  # a new array: q and v handed out earlier stay as they were
        self.t += dt

    def _set_inputs(self, tau_act, wrench):
        tau = self.applied_torque(tau_act)
        self._tau_tree[self.mech.actuated_idx] = tau
        if wrench is not None:
            wrench = np.asarray(wrench, dtype=float)
            if not wrench.any():
                wrench = None
        return tau, wrench

    def step(self, tau_act, wrench=None):
        """Advance one step with constant actuator torque and TCP wrench; return (q, v)."""
        _, wrench = self._set_inputs(tau_act, wrench)
        self._rk4(wrench)
        return self.q, self.v

    def advance(self, tau_act, wrench=None, steps=1):
        """Advance ``steps`` steps with constant inputs; return the applied (saturated) torque."""
        tau, wrench = self._set_inputs(tau_act, wrench)
        for _ in range(int(steps)):
            self._rk4(wrench)
        return tau

    def run(self, duration, tau_act, wrench=None):
        """Advance ``duration`` seconds with constant inputs; return the number of steps."""
        steps = int(round(duration / self.dt))
        self.advance(tau_act, wrench, steps)
        return steps
