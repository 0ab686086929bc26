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
#
# Coulomb friction and joint stops (Simulator, when asked) are generalized forces f on a few
# joints, held over one integration step h like the torques. The constrained acceleration is
# affine in the joint forces, qdd = a0 + G f with G = d qdd / d tau (the constrained inverse
# mass, G = S M_r^-1 S^T on the manifold), so f is chosen from the Euler prediction of the
# end-of-step velocity v+ = v + h (a0 + G f), per row i on joint j:
#
#     friction (level F_j):   -F_j <= f_i <= F_j,  v+_j = 0 if |f_i| < F_j  (stick), else
#                             f_i = -F_j sign(v+_j)                          (slip)
#     upper stop (limit u_j): f_i <= 0,  v+_j <= r_j,  f_i (v+_j - r_j) = 0  (inelastic)
#                             r_j = max(0, 2 d_j / h - v_j) before the stop (d_j = u_j - q_j:
#                             the trapezoidal position q + h (v + v+) / 2 reaches u_j at most),
#                             r_j = max(STOP_RECOVERY d_j / h, -STOP_RECOVERY_SPEED) past it
#                             (pulled back); lower: mirrored. Before that an impact: a joint
#                             faster into its stop than v_j <= d_j / h gets the inelastic
#                             impulse p (same complementarity, on v + G p) that makes it so
#
# a box-constrained linear complementarity problem in f (w = A f + c, A = the rows' block of
# G). With a stop in it, it is solved exactly by principal pivoting on its few rows; friction
# alone takes the coupled stick solution f = -G_ff^-1 (v_f / h + a0_f) clipped per joint at
# +-F_j (exact when every joint sticks or every one slips; TAU's G couples its motors by
# <= 5 % of its diagonal, and what a mixed case leaves is taken back at the next step).
"""Constrained forward dynamics, equilibrium torques and simulation of a mechanism."""

import numpy as np
import pinocchio as pin

from . import kinematics, native
from .vectors import abs_max, all_true, any_nonzero

__all__ = ['generalized_forces', 'forward_dynamics', 'equilibrium_torque',
           'reduced_mass_matrix', 'kinetic_energy', 'potential_energy', 'Simulator',
           'box_lcp', 'STOP_RECOVERY', 'STOP_RECOVERY_SPEED', 'STOP_TOLERANCE',
           'INVERSE_MASS_REFRESH', 'MAX_STEP_MOTION', 'MAX_STEP_SPLIT']

#: Fraction of a stop's penetration taken back per integration step (1/step), at most
#: STOP_RECOVERY_SPEED: a joint found past its stop is pulled back gently, not yanked.
STOP_RECOVERY = 0.2
#: rad/s (m/s): the largest speed at which a stop pulls a joint back inside its range.
STOP_RECOVERY_SPEED = 1.0
#: rad (m): a joint this close to its limit, or past it, counts as at its stop.
STOP_TOLERANCE = 1e-6
#: rad (m): with friction or stops, a step in which a joint moves farther than this (at its
#: velocity at the start, or at the end of a step that started slow) is taken in equal
#: pieces short enough, at most MAX_STEP_SPLIT (joints race near a singularity of the closed
#: chain, and at a stop's impact).
MAX_STEP_MOTION = 0.02
MAX_STEP_SPLIT = 64
#: rad (m): the constrained inverse mass G used by friction and stops is computed again when a
#: joint has moved this far from where it was last computed (G varies with q; TAU's is
#: dominated by the constant reflected rotor inertia).
INVERSE_MASS_REFRESH = 0.01
#: rad: stops are looked at only for joints within this distance (plus a step of motion) of a
#: limit; nearer than this, exactly.
_STOP_GUARD = 0.05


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


def reduced_damping_matrix(mech, basis):
    """Viscous damping seen by the actuated joints, S^T D S (N m s/rad), D the joints' own.

    ``basis``: the closure's velocity basis S at the configuration
    (:func:`~tau_haptics_ros.kinematics.tangent_basis`).
    """
    return (basis.T * np.asarray(mech.model.damping, dtype=float)) @ basis


def kinetic_energy(mech, q, v):
    """Kinetic energy (J); Pinocchio includes the rotors (armature) in it."""
    return pin.computeKineticEnergy(mech.model, mech.data, np.asarray(q, float),
                                    np.asarray(v, float))


def potential_energy(mech, q):
    """Gravitational potential energy (J)."""
    return pin.computePotentialEnergy(mech.model, mech.data, np.asarray(q, float))


def box_lcp(a, c, lo, hi, max_iter=None):
    """Solve the box-constrained linear complementarity problem of ``w = a f + c``.

    Find ``lo <= f <= hi`` with, per row, ``w_i = 0`` where ``lo_i < f_i < hi_i``,
    ``w_i >= 0`` where ``f_i = lo_i`` and ``w_i <= 0`` where ``f_i = hi_i`` (the optimality
    conditions of ``min f^T a f / 2 + c^T f`` on the box), by principal pivoting: solve the
    free rows with the others at their bounds, clamp the free rows that leave the box, free
    the clamped rows whose ``w`` has the wrong sign, until nothing changes.

    Parameters
    ----------
    a : numpy.ndarray
        (m, m) symmetric positive semi-definite; a relative 1e-9 of its largest diagonal
        entry is added to the diagonal so that singular blocks (more rows than degrees of
        freedom) still solve.
    c : numpy.ndarray
        (m,)
    lo, hi : numpy.ndarray
        (m,) bounds, ``-inf`` / ``inf`` allowed, ``lo <= hi``.
    max_iter : int, optional
        Pivoting rounds (default ``3 m + 5``); the last iterate, clipped to the box, is
        returned if they run out.

    Returns
    -------
    numpy.ndarray
        f, (m,)
    """
    m = len(c)
    reg = a + np.eye(m) * (1e-9 * max(float(np.max(np.diag(a))), 1e-300))
    free = np.ones(m, dtype=bool)
    f = np.zeros(m)
    for _ in range(3 * m + 5 if max_iter is None else int(max_iter)):
        fixed = ~free
        if free.any():
            rhs = -(c[free] + reg[np.ix_(free, fixed)] @ f[fixed])
            f[free] = np.linalg.solve(reg[np.ix_(free, free)], rhs)
        over, under = free & (f > hi), free & (f < lo)
        w = reg @ f + c
        release = fixed & (((f <= lo) & (w < 0)) | ((f >= hi) & (w > 0)))
        if not (over.any() or under.any() or release.any()):
            break
        f[over], f[under] = hi[over], lo[under]
        free[over | under] = False
        free[release] = True
    return np.minimum(np.maximum(f, lo), hi)


def _wrench_or_none(wrench):
    # a TCP wrench as floats, or None for none or an all-zero one (no J^T w to compute)
    if wrench is None:
        return None
    wrench = np.asarray(wrench, dtype=float)
    return wrench if any_nonzero(wrench) else None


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
    friction : array_like, optional
        Coulomb friction level per joint (nv, N m or N), e.g. ``mech.model.friction`` (the
        URDF's ``<dynamics friction=...>``); default none. Viscous damping
        (``model.damping``) is always simulated.
    joint_stops : bool
        Stop the joints at their URDF position limits (``model.lowerPositionLimit`` /
        ``upperPositionLimit``, where finite) instead of letting them pass.
    armature : array_like, optional
        Inertia (nv; kg m^2 or kg) added to each joint's armature, in a copy of the model
        that this simulator alone uses (the mechanism's model is left as it is).
    engine : {'auto', 'native', 'python'}
        Who integrates the common steps (RK4 without contacts, and the friction step with its
        cache built): ``'native'`` the compiled ``_physics`` (native.py: Pinocchio's C++, the
        model rebuilt and checked against the bindings), ``'python'`` this class's Python
        path; ``'auto'`` (default) native where it is built and takes the model. Every other
        case (stops near, steps in pieces, building the friction cache) is Python's in both.
        The two agree to rounding (test_native). :attr:`engine` tells which runs,
        :attr:`engine_note` why not native.

    Notes
    -----
    Without friction, stops or a ``tcp_force``, a step is the plain RK4 above, bit for bit.
    With them (the device's realistic configurations) each step:

    - computes the joint forces of the header's LCP from a0, the acceleration without them
      at the start of the step (G from ``constraintDynamics`` with unit forces, computed
      again after a joint moved ``INVERSE_MASS_REFRESH``); with friction only, a0 comes from
      RK4's first stage evaluated with the last step's friction forces (see
      ``_contact_step``), so no stage is spent on it;
    - holds them, and the TCP wrench as the generalized force ``J_tcp(q)^T w`` of the start
      of the step, over the step (one TCP Jacobian per step);
    - is taken in pieces when a joint would move more than ``MAX_STEP_MOTION`` in it, and
      again from its start when it ends that fast; a non-finite result is retaken with
      Pinocchio's regularised (proximal) solve and, if still not finite, raises
      FloatingPointError.

    Sticking is exact for the Euler prediction of the end-of-step velocity; what remains is
    a creep of the order of h^2 times the change of the acceleration over a step (TAU held
    at 0.8 of its friction level: ~1e-19 rad in 1 s).
    """

    def __init__(self, mech, dt=2.5e-4, q0=None, v0=None, torque_limits=True,
                 friction=None, joint_stops=False, armature=None, engine='auto'):
        if not dt > 0:
            raise ValueError(f'dt: expected a positive step in s, got {dt!r}')
        if engine not in native.ENGINES:
            raise ValueError(f'engine: expected one of {", ".join(map(repr, native.ENGINES))}, '
                             f'got {engine!r}')
        self.mech = mech
        self.dt = float(dt)
        nv = mech.nv
        self._x = np.zeros(2 * nv)
        self._x[:nv] = mech.q_home if q0 is None else np.asarray(q0, dtype=float)
        if v0 is not None:
            self._x[nv:] = np.asarray(v0, dtype=float)
        self.t = 0.0
        self.saturate = torque_limits
        self._tau_low = -mech.torque_limits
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
        if armature is not None:
            extra = np.asarray(armature, dtype=float)
            if extra.shape != (nv,) or not np.all(np.isfinite(extra)) or np.any(extra < 0):
                raise ValueError(f'armature: expected {nv} finite inertias >= 0 (kg m^2, one '
                                 f'per joint), got {np.asarray(armature).tolist()!r}')
            self._model = mech.model.copy()
            self._model.armature[:] += extra
            self._data = self._model.createData()
            self._cdatas = pin.StdVec_RigidConstraintData()
            for cmodel in self._cmodels:
                self._cdatas.append(cmodel.createData())
            pin.initConstraintDynamics(self._model, self._data, self._cmodels, self._cdatas)
        self._prox, self._tcp_frame = mech.proximal_settings, mech.tcp_frame
        self._acc = np.zeros(2 * nv)     # k1 + 2 k2 + 2 k3 + k4
        self._tmp = np.zeros(2 * nv)
        self._setup_contacts(friction, joint_stops)
        self._plant, self.engine_note = None, 'engine python asked for'
        if engine != 'python':
            self._plant, self.engine_note = native.plant(
                self._model, self._data, self._cmodels, self._cdatas, self._prox,
                self._tcp_frame, self._x[:nv])
            if self._plant is None and engine == 'native':
                raise RuntimeError(f'engine native: not available: {self.engine_note}')
        # the common period in one call (advance without contacts): the plant saturates
        self._native_period = self._plant is not None and self.saturate
        if self._native_period:
            self._plant.set_actuation(mech.actuated_idx.tolist(), self._tau_low,
                                      mech.torque_limits)
        self._pose_of = self._pose = None       # the TCP pose the plant gave for a state
        #: who integrates the common steps: 'native' or 'python'
        self.engine = 'python' if self._plant is None else 'native'
        self._no_wrench = np.zeros(0)
        self._plant_cache = None         # the friction cache handed to the plant

    # -- friction and joint stops ----------------------------------------------------------
    def _setup_contacts(self, friction, joint_stops):
        nv = self.mech.nv
        level = np.zeros(nv) if friction is None else np.asarray(friction, dtype=float)
        if level.shape != (nv,) or not np.all(np.isfinite(level)) or np.any(level < 0):
            raise ValueError(f'friction: expected {nv} finite levels >= 0 (N m, one per '
                             f'joint), got {np.asarray(friction).tolist()!r}')
        self.friction = level
        self._fric_idx = np.flatnonzero(level > 0)
        self._fric_level = level[self._fric_idx]
        self._fric_low = -self._fric_level
        self.joint_stops = bool(joint_stops)
        lower = np.asarray(self.mech.model.lowerPositionLimit, dtype=float)
        upper = np.asarray(self.mech.model.upperPositionLimit, dtype=float)
        limited = (np.abs(lower) < 1e10) & (np.abs(upper) < 1e10) & (lower < upper)
        self._stop_idx = np.flatnonzero(limited) if self.joint_stops else np.zeros(0, int)
        self._lower, self._upper = lower, upper
        # the coarse test on x = [q; v], |x - [mid; 0]| > [half range - guard; guard / dt]:
        # no joint is within _STOP_GUARD of a stop nor moves that far in a step
        self._mid = np.concatenate([np.where(limited, 0.5 * (lower + upper), 0.0),
                                    np.zeros(nv)])
        self._guard = np.concatenate([
            np.where(limited & self.joint_stops, 0.5 * (upper - lower) - _STOP_GUARD, np.inf),
            np.where(limited & self.joint_stops, _STOP_GUARD / self.dt, np.inf)])
        self._contacts = self._fric_idx.size > 0 or self._stop_idx.size > 0
        # the scan of each step's start state: any joint near a stop, or faster than
        # MAX_STEP_MOTION per step (or a non-finite state)? (NaN fails the <= test)
        self._scan_pos = self._guard[:nv].copy()
        self._mid_any = bool(self._mid.any())
        self._scan_of, self._scan_hot, self._scan_dt, self._scan_guard = None, True, None, None
        #: bool per joint: a stop pushed the joint back in the last step
        self.stop_active = np.zeros(nv, dtype=bool)
        self._stopped = False
        self._near = True            # (unknown before the first step: look)
        self._last_rows = np.zeros(0, dtype=int)
        self._last_f = np.zeros(0)
        self._g_cols = {}            # joint -> column of G (nv), at self._g_q
        self._g_q = None
        self._g_age = 0
        self._g_fric = None          # (G's friction block, the map [v; a0] -> stick forces)
        self._tau_step = np.zeros(nv)   # a step's generalized forces (_contact_step)
        self._f_guess = None            # the last step's friction forces

    @property
    def contact_forces(self):
        """Generalized friction and stop forces (nv; N m or N) of the last step."""
        out = np.zeros(self.mech.nv)
        np.add.at(out, self._last_rows, self._last_f)
        return out

    def _g_column(self, j, forces, a0):
        col = self._g_cols.get(j)
        if col is None:
            forces = forces.copy()
            forces[j] += 1.0
            col = pin.constraintDynamics(self._model, self._data, self._qs, self._vs, forces,
                                         self._cmodels, self._cdatas, self._prox) - a0
            self._g_cols[j] = col
        return col

    def _g_valid(self, tight=False):
        """Drop the cached G when a joint moved INVERSE_MASS_REFRESH since it was computed.

        Checked every 8th step (the motion over 8 steps is far below the refresh distance
        at the speeds of a haptic device; the first step always computes G). ``tight``
        (a stop near: impulses must keep the closures): checked now, against 1e-4 rad.
        """
        self._g_age += 1
        if self._g_q is not None and self._g_age < 8 and not tight:
            return
        self._g_age = 0
        q = self._x[:self.mech.nv]
        limit = 1e-4 if tight else INVERSE_MASS_REFRESH
        if self._g_q is None or abs_max(q - self._g_q) > limit:
            self._g_cols, self._g_q, self._g_fric = {}, q.copy(), None

    def _g_block(self, rows, forces, a0):
        """G's block (rows x rows) at the current state, from the cache while it holds."""
        cols = [self._g_column(int(j), forces, a0) for j in rows]
        return np.array([col[rows] for col in cols]).T

    def _contact_forces(self, wrench, near):
        """Return (rows, forces, columns of G) of friction and stops for this step, or None.

        Called with the stage buffer holding [q; v; a0] at the start of the step (a0 without
        friction and stops); the box LCP of the header. ``near``: a joint may be near a
        stop (the coarse test of the step).
        """
        nv, h = self.mech.nv, self.dt
        x = self._x
        fric = self._fric_idx
        if not fric.size and not near:
            return None
        if near:
            self._g_valid(tight=True)
            q, v = x[:nv], x[nv:]
            a0 = self._stage_buf[self._a_start:].copy()
            margin = h * (np.abs(v) + h * np.abs(a0)) + STOP_TOLERANCE
            close = ((self._upper - q < margin) | (q - self._lower < margin))[self._stop_idx]
            stops = self._stop_idx[close]
            if stops.size:
                return self._stop_forces(stops, q, v, a0, wrench)
            if not fric.size:
                return None
        if self._g_fric is None or self._g_fric[2] != h:
            a0 = self._stage_buf[self._a_start:].copy()
            block = self._g_block(fric, self._forces, a0)
            inverse = np.linalg.pinv(block)     # the inverse; singular: a motor is locked
            # f = -G_ff^-1 (v_f / h + a0_f), as one product with the buffer [v; a0]
            gain = np.zeros((fric.size, 2 * nv))
            gain[:, fric] = -inverse / h
            gain[:, nv + fric] = -inverse
            cols = np.array([self._g_cols[int(j)] for j in fric]).T
            # and the part of gain @ [v; a0] due to friction forces f' in the stage:
            # gain_a @ G_f f'
            self._g_fric = (block, gain, h, cols, gain[:, nv:] @ cols)
        # the coupled stick forces, each clipped at its level: exact while every joint sticks
        # (or slips); for a joint that slips beside joints that stick, the others' stick
        # forces are not solved again (TAU: the coupling in G is <= 5 % of its diagonal), so
        # they leave a velocity of the order of h (coupling x friction / inertia), which the
        # next step, aiming at zero velocity from where it is, takes back
        f = self._g_fric[1] @ self._stage_buf[nv:]
        np.minimum(np.maximum(f, self._fric_low, out=f), self._fric_level, out=f)
        return fric, f, self._g_fric[3]

    def _stop_forces(self, stops, q, v, a0, wrench):
        """Friction and stop rows together (the stops near their limits this step).

        First the impact: the joints moving into a stop faster than they can without passing
        it in this step get an inelastic impulse (a velocity jump of every joint, through G,
        at the start of the step: independent of how far the configuration moves within
        it); then the forces of the step, as in the header, from the new velocity.
        """
        h, fric, nv = self.dt, self._fric_idx, self.mech.nv
        up = self._upper[stops] - q[stops] < q[stops] - self._lower[stops]  # the nearer
        sign = np.where(up, 1.0, -1.0)
        dist = np.where(up, self._upper[stops] - q[stops], q[stops] - self._lower[stops])
        back = np.maximum(STOP_RECOVERY * dist / h, -STOP_RECOVERY_SPEED)
        reach = np.where(dist >= 0, dist / h, back)
        if np.any(sign * v[stops] > reach):
            block = self._g_block(stops, self._forces, a0) * np.outer(sign, sign)
            impulse = box_lcp(block, sign * v[stops] - reach, np.full(stops.size, -np.inf),
                              np.zeros(stops.size)) * sign
            cols = np.array([self._g_cols[int(j)] for j in stops]).T
            self._x = self._x.copy()            # q and v handed out earlier stay as they were
            self._x[nv:] += cols @ impulse
            self.stop_active[stops[impulse != 0.0]] = True
            v = self._x[nv:]
            np.copyto(self._xs, self._x)
            self._stage(wrench)                 # a0 at the velocity after the impact
            a0 = self._stage_buf[self._a_start:].copy()
        v_in = sign * v[stops]
        target = np.where(dist >= 0, np.maximum(0.0, 2.0 * dist / h - v_in), back)
        rows = np.concatenate([fric, stops])
        signs = np.concatenate([np.ones(fric.size), sign])
        block = self._g_block(rows, self._forces, a0) * np.outer(signs, signs)
        c = signs * (v[rows] / h + a0[rows])
        c[fric.size:] -= target / h
        lo = np.concatenate([-self._fric_level, np.full(stops.size, -np.inf)])
        hi = np.concatenate([self._fric_level, np.zeros(stops.size)])
        f = box_lcp(block, c, lo, hi) * signs
        self.stop_active[stops[f[fric.size:] != 0.0]] = True
        self._stopped = bool(self.stop_active.any())
        return rows, f, np.array([self._g_cols[int(j)] for j in rows]).T

    def at_stops(self, tol=STOP_TOLERANCE):
        """Return the indices of the joints at a stop now (only with ``joint_stops``).

        A joint is at its stop when a stop pushed it back in the last step, or when it is
        within ``tol`` (rad, m) of a limit or past it.
        """
        if not self._stop_idx.size or not (self._near or self._stopped):
            return self._stop_idx[:0]
        q = self._x[:self.mech.nv][self._stop_idx]
        at = (self._upper[self._stop_idx] - q <= tol) | (q - self._lower[self._stop_idx] <= tol)
        return self._stop_idx[at | self.stop_active[self._stop_idx]]

    @property
    def state(self):
        """Return the state [q; v] (2 nv), replaced at each step: do not modify it."""
        return self._x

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

    def tcp_pose(self):
        """Return the TCP pose [px, py, pz, alpha, beta, gamma] (m, rad) at :attr:`q`.

        :func:`kinematics.tcp_pose`'s, in the native plant where it runs (one C++ call, a
        fifth of the Python path's cost; the two agree to rounding, test_native), or the one
        the plant computed at the end of the step that made this state (no call at all).
        """
        if self._pose_of is self._x:            # the plant's, with the state it made
            return self._pose.copy()
        if self._plant is not None:
            return self._plant.tcp_pose(self._x[:self.mech.nv])
        return kinematics.tcp_pose(self.mech, self._x[:self.mech.nv])

    def applied_torque(self, tau_act):
        """Return the actuator torque the device applies for a command (saturated, N m)."""
        tau = np.asarray(tau_act, float)
        if self.saturate:
            # np.clip without its wrapper, the limits' negation made once
            tau = np.minimum(np.maximum(tau, self._tau_low), self.mech.torque_limits)
        return tau

    def _tcp_jacobian(self, q):
        # the TCP's frame Jacobian (6 x nv, LOCAL_WORLD_ALIGNED) at q, data's oMf[tcp] with
        # it; the bindings hand a one-joint tree's 6 x 1 back as a vector of 6
        jac = pin.computeFrameJacobian(self._model, self._data, q, self._tcp_frame,
                                       pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        return jac.reshape(6, self.mech.nv)

    def _stage(self, wrench):
        # self._stage_buf = [q_s; v_s; a_s]: fill a_s = a(q_s, v_s, tau), tau = -d v_s +
        # tau_act (+ J_tcp(q_s)^T w); then k_s = [v_s; a_s] is the buffer's last 2 nv entries
        buf, forces, q, v = self._stage_buf, self._forces, self._qs, self._vs
        np.multiply(self._neg_damping, v, out=forces)
        np.add(forces, self._tau_tree, out=forces)
        if wrench is not None:
            jac = self._tcp_jacobian(q)
            np.dot(jac.T, wrench, out=self._wrench_force)
            np.add(forces, self._wrench_force, out=forces)
        buf[self._a_start:] = pin.constraintDynamics(
            self._model, self._data, q, v, forces, self._cmodels, self._cdatas, self._prox)

    def _rk4(self, wrench, first_in_buffer=False):
        # first_in_buffer: the caller left k1's acceleration in the stage buffer (see
        # _contact_step)
        if self._plant is not None and not first_in_buffer:
            self._x = self._plant.rk4(self._x, self._tau_tree, self.dt,
                                      self._no_wrench if wrench is None else wrench)
            self.t += self.dt
            return
        dt, x, acc, tmp = self.dt, self._x, self._acc, self._tmp
        xs, k = self._xs, self._k
        half = 0.5 * dt
        np.copyto(xs, x)
        if not first_in_buffer:
            self._stage(wrench)                              # k1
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

    def _set_inputs(self, tau_act, wrench, saturated=False):
        tau = tau_act if saturated else self.applied_torque(tau_act)
        self._tau_tree[self.mech.actuated_idx] = tau
        return tau, _wrench_or_none(wrench)

    def step(self, tau_act, wrench=None):
        """Advance one step with constant actuator torque and TCP wrench; return (q, v)."""
        _, wrench = self._set_inputs(tau_act, wrench)
        self._rk4(wrench)
        return self.q, self.v

    def advance(self, tau_act, wrench=None, steps=1, joint_torque=None, saturated=False,
                tcp_force=None):
        """Advance ``steps`` steps with constant inputs; return the applied (saturated) torque.

        Parameters
        ----------
        tau_act : array_like
            Actuator torques (N m, actuated order), saturated at ``mech.torque_limits``.
        wrench : array_like, optional
            [fx, fy, fz, mx, my, mz] (N, N m) at the TCP, world axes.
        steps : int
        joint_torque : array_like, optional
            A disturbance (N m, actuated order) added at the actuated joints after the
            saturation (it is not the motors': no limit applies to it).
        saturated : bool
            ``tau_act`` is already a float array within the limits (the device's DAC made it
            so): it is applied as it is.
        tcp_force : callable, optional
            ``tcp_force(p, pd, h) -> [fx, fy, fz]`` (N), evaluated once per step with the
            TCP's position p (m) and velocity pd (m/s) at its start (lists of 3 floats) and
            the step h (s); the force is added to ``wrench`` and held over the step (the
            user's hand, see sim/hand.py).
        """
        if self._native_period and not self._contacts and tcp_force is None and \
                joint_torque is None and not saturated:
            tau = np.asarray(tau_act, dtype=float)
            if tau.shape == self._tau_low.shape:
                return self._advance_native(tau, wrench, steps)
        tau, wrench = self._set_inputs(tau_act, wrench, saturated)
        if joint_torque is not None:
            self._tau_tree[self.mech.actuated_idx] += np.asarray(joint_torque, dtype=float)
        if not self._contacts and tcp_force is None:
            for _ in range(int(steps)):
                self._rk4(wrench)
            return tau
        native = self._plant is not None and tcp_force is not None and wrench is None and \
            self._fric_idx.size > 0
        for _ in range(int(steps)):
            if not (native and self._native_step(tcp_force)):
                self._guarded_step(wrench, tcp_force)
        return tau

    def _advance_native(self, tau, wrench, steps):
        """Take ``advance``'s common case in one plant call: saturation, RK4 steps, the pose.

        The same arithmetic as :meth:`_set_inputs` and :meth:`_rk4` on the plant
        (test_native holds the two to the bit); the TCP pose at the new state is kept for
        :meth:`tcp_pose`.
        """
        wrench = _wrench_or_none(wrench)
        steps = int(steps)
        self._x, tau, self._pose = self._plant.advance(
            self._x, tau, self.dt, steps, self._no_wrench if wrench is None else wrench)
        self._pose_of = self._x
        # (self._tau_tree is not written: it is read within a step only, and every advance
        # sets it first)
        if steps == 1:
            self.t += self.dt
        else:
            for _ in range(steps):
                self.t += self.dt
        return tau

    def _native_step(self, tcp_force):
        """Take the common step with friction and the hand in the plant; False if not common.

        Common: no joint near a stop nor fast (the scan), none stopped in the last step, the
        friction cache built; the step is then ``_guarded_step``'s, in two native calls
        (the TCP's state, then the friction step with the hand's force held), and a step that
        ends fast is taken again from its start as there. Not common: nothing was done.
        """
        if self._scan() or self._stopped:
            return False
        cache = self._g_fric
        if cache is None or cache[2] != self.dt or self._f_guess is None or \
                self._g_age + 1 >= 8:          # (_g_valid would look at G this step)
            return False
        self._g_age += 1
        start, t = self._x, self.t
        position, velocity = self._plant.tcp_start(start)
        force = tcp_force(position, velocity, self.dt)
        self._near = False
        self._native_friction(cache, start, self._tau_tree, force)
        if self._scan():        # as _guarded_step, the hand's force of the start held
            held = np.dot(force, self._plant.tcp(start)[2][:3])
            self._end_of_step(start, t, 1, None, None, None, held)
        return True

    def _native_friction(self, cache, x, tau, force=()):
        """Take the friction step from ``x`` in the plant (``cache``: the friction cache).

        ``tau``: the step's generalized forces (nv); ``force``: the hand's (3 values, N) held
        at the TCP as J_v^T F (the plant's ``tcp_start`` at ``x`` first), or none.
        """
        if self._plant_cache is not cache:
            _, gain, _, cols, guess_gain = cache
            self._plant.set_friction(self._fric_idx.tolist(), gain, guess_gain, cols,
                                     self._fric_level)
            self._plant_cache = cache
        self._x, f, self._pose = self._plant.friction_rk4(x, tau, self.dt, self._f_guess, force)
        self._pose_of = self._x              # (tcp_pose's, at the step's end)
        self.t += self.dt
        self._last_rows, self._last_f = self._fric_idx, f
        self._f_guess = f

    def _motion(self, x=None):
        """Return the largest joint motion at the velocities of ``x`` over a step (rad, m)."""
        x = self._x if x is None else x
        return abs_max(x[self.mech.nv:]) * self.dt

    def _scan(self):
        """Tell whether the state needs a closer look (cached per state).

        True for a joint near a stop, faster than MAX_STEP_MOTION per step, or a non-finite
        state.
        """
        x = self._x
        if self._scan_of is x:
            return self._scan_hot
        if self._scan_dt != self.dt:
            self._scan_dt = self.dt
            self._scan_guard = np.concatenate(
                [self._scan_pos, np.full(self.mech.nv, MAX_STEP_MOTION / self.dt)])
        hot = not all_true(np.abs(x - self._mid if self._mid_any else x) <= self._scan_guard)
        self._scan_of, self._scan_hot = x, hot
        return hot

    def _guarded_step(self, wrench, tcp_force=None):
        # One step, in equal pieces when a joint moves more than MAX_STEP_MOTION in it (near
        # a singularity of the closed chain, or at a stop's impact): split ahead from the
        # velocity at the start; and a step that ends that fast from a slow start is taken
        # again from its start, in pieces for the speed it reached. The TCP force of
        # ``tcp_force`` is evaluated once, at the start, and held over the step's pieces.
        start, t = self._x, self.t
        jac, held = None, None
        if tcp_force is not None:
            nv = self.mech.nv
            if self._plant is not None:
                position, velocity, jac = self._plant.tcp(start)
                force = tcp_force(position.tolist(), velocity.tolist(), self.dt)
            else:
                jac = self._tcp_jacobian(start[:nv])
                position = self._data.oMf[self._tcp_frame].translation.tolist()
                force = tcp_force(position, (jac[:3] @ start[nv:]).tolist(), self.dt)
            held = np.dot(force, jac[:3])       # J_v^T F, held over the step's pieces
        hot = self._scan()
        before = self._motion() if hot else 0.0
        pieces = 1 if before <= MAX_STEP_MOTION else \
            min(int(np.ceil(before / MAX_STEP_MOTION)), MAX_STEP_SPLIT)
        try:
            self._pieces(pieces, wrench, jac, None if hot else False, held)
        except np.linalg.LinAlgError:       # a friction or stop solve on a non-finite state
            self._retry_proximal(start, t, wrench, jac, held)
            return
        self._end_of_step(start, t, pieces, before if hot else None, wrench, jac, held)

    def _end_of_step(self, start, t, pieces, before, wrench, jac, held):
        """Check a step just taken from ``start`` (at ``t``) in ``pieces``; retake it if need be.

        A step that ends faster than MAX_STEP_MOTION, and more than twice as fast as it
        started (``before``: the motion at its start, None: from ``start``), is taken again
        from its start in pieces for the speed it reached; a non-finite one, regularised
        (:meth:`_retry_proximal`). ``wrench``, ``jac``, ``held`` as for :meth:`_pieces`.
        """
        try:
            after = self._motion() if self._scan() else 0.0
            if after > MAX_STEP_MOTION and pieces < MAX_STEP_SPLIT and \
                    after > 2.0 * (self._motion(start) if before is None else before):
                self._x, self.t = start, t
                self._pieces(min(int(np.ceil(after / MAX_STEP_MOTION)), MAX_STEP_SPLIT),
                             wrench, jac, None, held)
                after = self._motion()
        except np.linalg.LinAlgError:       # a friction or stop solve on a non-finite state
            after = np.nan
        if not after < np.inf:
            self._retry_proximal(start, t, wrench, jac, held)

    def _retry_proximal(self, start, t, wrench, jac, held):
        """Take a step that ended non-finite again from ``start``, regularised; or raise.

        NaN or inf: the closures' KKT system was singular on the way (the closure Jacobian
        lost rank at a singular configuration): again from the start, in the finest pieces,
        with Pinocchio's proximal (regularised) solve, in Python (the native plant's solve is
        the plain one).
        """
        self._x, self.t = start, t
        prox, plant = self._prox, self._plant
        self._prox = pin.ProximalSettings(1e-12, 1e-12, 1e-8, 50)
        self._plant = None
        self._g_cols, self._g_q, self._g_fric = {}, None, None
        try:
            self._pieces(MAX_STEP_SPLIT, wrench, jac, None, held)
            after = self._motion()
        except np.linalg.LinAlgError:
            after = np.nan
        finally:
            self._prox, self._plant = prox, plant
            self._g_cols, self._g_q, self._g_fric = {}, None, None
        if not after < np.inf:
            raise FloatingPointError(
                f'simulation diverged at t = {t:.6f} s (a non-finite state from q = '
                f'{np.round(start[:self.mech.nv], 4).tolist()} rad): the closed chain '
                f'passed a singular configuration (TAU: the gimbal lock of a ball joint '
                f'modelled as three revolute joints with massless links between them)')

    def _pieces(self, pieces, wrench, jac, near, held):
        # jac: the TCP Jacobian at the start of the first piece, if computed already; near:
        # False if the scan found no joint near a stop (for a single piece); held: a
        # generalized force (nv) held over every piece, or None
        if pieces == 1:
            self._contact_step(wrench, jac, near, held)
            return
        dt, t = self.dt, self.t
        self.dt = dt / pieces
        try:
            for i in range(pieces):
                self._contact_step(wrench, jac if i == 0 else None, None, held)
        finally:
            self.dt, self.t = dt, t + dt

    def _contact_step(self, wrench, jac=None, near=None, held=None):
        # One RK4 step with friction and stops held over it; the wrench enters as the
        # generalized force J_tcp(q)^T w at the start of the step, held over it like the
        # torques (one TCP Jacobian per step instead of one per stage). The step's forces go
        # to a second buffer, swapped in for the step.
        #
        # Friction only (no stop near): the first RK4 stage is computed with the last step's
        # friction forces f' as a guess, k1' = a(x, tau + f'); a0 = k1' - G f' (the dynamics
        # is affine in the forces), f from a0 as in the header, and k1 = k1' + G (f - f'):
        # exact while f = f' (a slipping joint), and within the error of the cached G times
        # the change of f otherwise; no stage is spent on a0 alone. With a stop near, a0 and
        # k1 are computed exactly (one more stage).
        base, tau = self._tau_tree, self._tau_step
        x = self._x
        if wrench is not None:
            if jac is None:
                jac = self._tcp_jacobian(x[:self.mech.nv])
            np.dot(jac.T, wrench, out=self._wrench_force)
            np.add(base, self._wrench_force, out=tau)
            if held is not None:
                tau += held
        elif held is not None:
            np.add(base, held, out=tau)
        else:
            np.copyto(tau, base)
        if near is None:
            near = self._stop_idx.size and any_nonzero(np.abs(x - self._mid) > self._guard)
        self._near = near
        if self._stopped:
            self.stop_active[:] = False
            self._stopped = False
        fric = self._fric_idx
        self._tau_tree = tau
        try:
            if near:
                self._f_guess = None
                np.copyto(self._xs, x)
                self._stage(None)               # [q; v; a0]: the step without contacts
                contact = self._contact_forces(None, True)
                self._add_contacts(tau, contact)
                self._rk4(None)
                return
            if not fric.size:
                self._add_contacts(tau, None)
                self._rk4(None)
                return
            self._g_valid()
            cache = self._g_fric
            np.copyto(self._xs, x)
            if cache is None or cache[2] != self.dt or self._f_guess is None:
                self._stage(None)               # a0 (the cache is built from it)
                _, f, cols = self._contact_forces(None, False)
                tau[fric] += f
                self._stage_buf[self._a_start:] += cols @ f     # k1 = a0 + G f
            elif self._plant is not None:
                self._native_friction(cache, x, tau)
                return
            else:
                _, gain, _, cols, guess_gain = cache
                guess = self._f_guess
                tau[fric] += guess
                self._stage(None)               # k1' = a0 + G f'
                f = gain @ self._stage_buf[self.mech.nv:]
                f -= guess_gain @ guess         # the stick forces from a0 = k1' - G f'
                np.minimum(np.maximum(f, self._fric_low, out=f), self._fric_level, out=f)
                if not (f == guess).all():      # (equal: slipping on, k1 = k1')
                    change = f - guess
                    tau[fric] += change
                    self._stage_buf[self._a_start:] += cols @ change
            self._last_rows, self._last_f = fric, f
            self._f_guess = f
            self._rk4(None, True)
        finally:
            self._tau_tree = base

    def _add_contacts(self, tau, contact):
        """Record the step's contact rows and forces; add them to ``tau`` (unless None)."""
        if contact is None:
            self._last_rows, self._last_f = self._last_rows[:0], self._last_f[:0]
            return
        rows, f, _ = contact
        self._last_rows, self._last_f = rows, f
        if tau is not None:
            np.add.at(tau, rows, f)             # a joint with friction and a stop: two rows

    def run(self, duration, tau_act, wrench=None):
        """Advance ``duration`` seconds with constant inputs; return the number of steps."""
        steps = int(round(duration / self.dt))
        self.advance(tau_act, wrench, steps)
        return steps
