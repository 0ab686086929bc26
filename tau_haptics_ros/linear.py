# Linearisation of the closed-loop dynamics at a rest point, in actuated-joint coordinates.
#
# On the constraint manifold the state is x = [q_a; qd_a] (q_a: actuated joints) because the
# passive joints follow from the closures: q = q(q_a), qd = S(q) qd_a. The reduced dynamics are
#
#     qdd_a = f(q_a, qd_a, tau_a) = [constraintDynamics(q(q_a), S qd_a, tau(tau_a, qd))]_a
#
# with tau the tree's joint forces (actuator torques on the actuated joints, -d qd damping
# everywhere). At a rest point (qd = 0, tau_a = tau0 holding gravity) with dq/dq_a = S:
#
#     A = [[0, I], [(da/dq S)_a, (da/dv S - da/dtau D S)_a]],   B = [[0], [(da/dtau)_aa]]
#
# from Pinocchio's computeConstraintDynamicsDerivatives (analytic), and the same A, B again by
# central finite differences of f itself (closure solve + constrained dynamics), as a check.
"""Linear state-space model of a mechanism at an operating point, and model utilities."""

from dataclasses import dataclass, field
import time

import control
import numpy as np
import pinocchio as pin

from . import dynamics, kinematics

__all__ = ['LinearModel', 'LinearizationError', 'linearize', 'analytic_supported', 'analytic_ab',
           'finite_difference_ab',
           'reduced_acceleration', 'to_joint_coordinates', 'discretize', 'simulate_linear',
           'simulate_nonlinear', 'relative_difference']


class LinearizationError(ValueError):
    """An operating point or model that cannot be linearised, with the reason."""


@dataclass
class LinearModel:
    """A linear model x' = A x + B u, y = C x + D u of a mechanism at a rest point.

    Attributes
    ----------
    sys : control.StateSpace
        x = [q_a - q0; qd_a] (rad, rad/s; 2n states), u = tau_a - tau0 (N m; n inputs),
        y = x (C = I, D = 0).
    joint_names : list of str
        Actuated joints, in the order of q_a and u.
    q0 : numpy.ndarray
        Actuated joint positions at the operating point (rad).
    tau0 : numpy.ndarray
        Actuator torques holding the operating point at rest against gravity (N m).
    q_full : numpy.ndarray
        Every joint's position at the operating point (rad).
    pose : numpy.ndarray
        TCP pose at the operating point [px, py, pz, alpha, beta, gamma] (m, rad).
    tcp_jacobian : numpy.ndarray or None
        6 x n: the actuated joints' velocities (rad/s) to the TCP's twist [v; w] (m/s,
        rad/s, world axes) at the operating point; None when not known (a model rebuilt
        from ROS messages: the wall loop computes it from its mechanism).
    """

    sys: control.StateSpace
    joint_names: list
    q0: np.ndarray
    tau0: np.ndarray
    q_full: np.ndarray
    pose: np.ndarray
    info: dict = field(default_factory=dict)
    tcp_jacobian: np.ndarray = None

    @property
    def A(self):  # noqa: N802 (the control literature's name)
        """State matrix (2n x 2n)."""
        return np.asarray(self.sys.A)

    @property
    def B(self):  # noqa: N802
        """Input matrix (2n x n)."""
        return np.asarray(self.sys.B)

    def poles(self):
        """Return the open-loop poles, in 1/s, sorted by real part."""
        p = np.linalg.eigvals(self.A)
        return p[np.lexsort((p.imag, p.real))]

    def controllable_rank(self):
        """Rank of the controllability matrix [B, AB, ..., A^(2n-1) B].

        Each column is scaled to unit norm first: the powers of A span many decades.
        """
        ctrb = control.ctrb(self.A, self.B)
        ctrb = ctrb / np.maximum(np.linalg.norm(ctrb, axis=0), 1e-300)
        return int(np.linalg.matrix_rank(ctrb))


def _check_square(name, m, n=None):
    m = np.asarray(m, dtype=float)
    if m.ndim != 2 or m.shape[0] != m.shape[1] or (n is not None and m.shape[0] != n):
        want = f'({n}, {n})' if n is not None else '(n, n)'
        raise ValueError(f'{name}: expected a square matrix of shape {want}, got shape '
                         f'{m.shape}')
    return m


def to_joint_coordinates(a, b, c):
    """Apply the paper's change of state (Section IV.B): (A, B, C) -> (C A C^-1, C B, I).

    With y = C x and C invertible, the new state is y itself: y' = C A C^-1 y + C B u.
    """
    a = _check_square('A', a)
    c = _check_square('C', c, a.shape[0])
    b = np.asarray(b, dtype=float)
    if b.ndim != 2 or b.shape[0] != a.shape[0]:
        raise ValueError(f'B: expected shape ({a.shape[0]}, m), got {b.shape}')
    if np.linalg.cond(c) > 1e12:
        raise ValueError(f'C: must be invertible, its condition number is {np.linalg.cond(c):.3g}')
    return c @ a @ np.linalg.inv(c), c @ b, np.eye(a.shape[0])


def discretize(model, period):
    """Zero-order-hold discretisation of a LinearModel at ``period`` (s): control.StateSpace."""
    if not period > 0:
        raise ValueError(f'period: expected a positive sampling period in s, got {period!r}')
    return control.sample_system(model.sys, period, method='zoh')


def _operating_point(mech, operating_point):
    if operating_point is None:
        return mech.q_home.copy()
    op = np.asarray(operating_point, dtype=float)
    if op.shape == (mech.nv,):
        q = kinematics.solve_closure(mech, op[mech.actuated_idx], op)
        return q
    if op.shape == (6,):
        try:
            return kinematics.inverse_kinematics(mech, op)
        except kinematics.KinematicsError as err:
            raise LinearizationError(f'operating point {op.tolist()} is unreachable: {err}') \
                from err
    raise LinearizationError(
        f'operating point: expected a TCP pose of 6 numbers [px, py, pz, alpha, beta, gamma] '
        f'(m, rad) or a configuration of {mech.nv} joint positions, got shape {op.shape}')


def reduced_acceleration(mech, q_act, v_act, tau_act, q_guess):
    """Actuated-joint accelerations (rad/s^2) of the closed-loop mechanism, f(q_a, qd_a, tau_a).

    Solves the closures for ``q_act`` (from ``q_guess``), puts the passive velocities on the
    manifold and calls the constrained forward dynamics.
    """
    q = kinematics.solve_closure(mech, q_act, q_guess, tol=1e-13)
    v = kinematics.tangent_basis(mech, q) @ np.asarray(v_act, float)
    return dynamics.forward_dynamics(mech, q, v, tau_act)[mech.actuated_idx]


def _cross(a, b):
    """Cross product over the last axis (length 3) with broadcasting: np.cross's arithmetic.

    ``numpy.cross`` spends most of its time moving axes for arrays this small; this is the
    same products and differences, in the same order, so the results are identical.
    """
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    np.subtract(a1 * b2, a2 * b1, out=out[..., 0])
    np.subtract(a2 * b0, a0 * b2, out=out[..., 1])
    np.subtract(a0 * b1, a1 * b0, out=out[..., 2])
    return out


def _support(mech, joint):
    # velocity indices of the joints supporting ``joint`` and the mask [m, k]: m before k,
    # built once per mechanism and joint
    cache = mech.__dict__.setdefault('_support_cache', {})
    if joint not in cache:
        support = [mech.model.joints[j].idx_v for j in mech.model.supports[joint][1:]]
        cache[joint] = (support, np.triu(np.ones((len(support), len(support))), 1)[:, :, None])
    return cache[joint]


def _fixed_force_stiffness(mech, joint, point, force, twists):
    """d/dq of J_p(q)^T f for a world-fixed force f (N) at a point p (m) of a joint's body.

    With xi_k = [v_k; w_k] the world-frame twist column of joint k, the generalized force is
    Q_k = (v_k + w_k x p) . f over the joints k supporting the body, and on that support
    d xi_k / d q_m = [xi_m, xi_k] = [w_m x v_k + v_m x w_k; w_m x w_k] (m before k, else 0)
    and d p / d q_m = v_m + w_m x p. ``twists`` (6 x nv) are the world-frame joint twists
    of ``computeJointJacobians`` at the configuration. Returns the (nv x nv) matrix dQ/dq.
    """
    support, before = _support(mech, joint)
    xi = twists[:, support]
    v, w = xi[:3].T, xi[3:].T     # (s, 3) each; row i is joint support[i]
    # w_m x v_k, v_m x w_k and w_m x w_k in one product of stacked operands
    pairs = _cross(np.stack([w, v, w])[:, :, None], np.stack([v, w, w])[:, None])
    dv = (pairs[0] + pairs[1]) * before
    dw = pairs[2] * before
    dp = v + _cross(w, point)                                     # [m]
    dq_dm = dv + _cross(dw, point) + _cross(w[None], dp[:, None])    # [m, k]
    out = np.zeros((mech.nv, mech.nv))
    out[np.ix_(support, support)] = (dq_dm @ force).T                # [k, m]
    return out


def analytic_ab(mech, q, tau0, basis=None):
    """Compute A and B at a rest point analytically (``basis``: S at ``q``, if known).

    B and the damping block come from Pinocchio's ``computeConstraintDynamicsDerivatives``
    projected with S. The stiffness block uses the reduced Hessian of the constrained
    statics, ``K = S^T (dg/dq - d(J_c^T lambda0)/dq) S`` with the closure forces lambda0 of
    the rest point (Pinocchio's gravity derivatives plus the closed-form stiffness of fixed
    forces), and ``A_qq = -(da/dtau)_aa K``: Pinocchio 4.1.0's ``ddq_dq`` is wrong in the column
    of the tree's first joint for loop closures (measured: 0.97 relative error on TAU, the
    other columns agree to 1e-8), so it is not used.
    """
    if any(spec.kind != '3d' for spec in mech.closures):
        raise LinearizationError(
            'analytic linearization supports 3-D (point) closures only; this mechanism has '
            f'{[s.name for s in mech.closures if s.kind != "3d"]} as 6-D: use method="fd"')
    n = len(mech.actuated_idx)
    # one closure Jacobian serves S and the closure forces; it leaves the joint twists and
    # placements at q in mech.data, kept before the dynamics calls below overwrite them
    jc = kinematics.closure_jacobian(mech, q)
    s = kinematics.tangent_basis(mech, q, closure_jacobian=jc) if basis is None else basis
    twists = mech.data.J.copy()
    ends = [[(joint, (mech.data.oMi[joint] * placement).translation, sign)
             for (joint, placement), sign in zip(pair, (1.0, -1.0))]
            for pair in mech._closure_frames]
    v = np.zeros(mech.nv)
    tau = dynamics.generalized_forces(mech, q, v, tau0)
    pin.constraintDynamics(mech.model, mech.data, q, v, tau, mech.constraint_models,
                           mech.constraint_datas, mech.proximal_settings)
    _, da_dv, da_dtau, *_ = pin.computeConstraintDynamicsDerivatives(
        mech.model, mech.data, mech.constraint_models, mech.constraint_datas,
        mech.proximal_settings)
    act = mech.actuated_idx
    damping = np.diag(mech.model.damping)

    # statics g(q) = tau + J_c^T lambda0: the passive rows give the closure forces (world, N)
    g = pin.computeGeneralizedGravity(mech.model, mech.data, q)
    dg = pin.computeGeneralizedGravityDerivatives(mech.model, mech.data, q)
    lam = np.linalg.lstsq(jc[:, mech.passive_idx].T, (g - tau)[mech.passive_idx], rcond=None)[0]
    stiff = dg.copy()
    for i, pair in enumerate(ends):
        force = lam[3 * i:3 * i + 3]
        for joint, point, sign in pair:
            stiff -= _fixed_force_stiffness(mech, joint, point, sign * force, twists)
    k_red = s.T @ stiff @ s

    a = np.zeros((2 * n, 2 * n))
    a[:n, n:] = np.eye(n)
    b_aa = da_dtau[np.ix_(act, act)]
    a[n:, :n] = -b_aa @ k_red
    a[n:, n:] = ((da_dv - da_dtau @ damping) @ s)[act]
    b = np.zeros((2 * n, n))
    b[n:] = b_aa
    return a, b


def finite_difference_ab(mech, q, tau0, step=1e-6):
    """Compute A and B at a rest point by central differences of the reduced dynamics."""
    n = len(mech.actuated_idx)
    qa0 = q[mech.actuated_idx]
    zero = np.zeros(n)
    a = np.zeros((2 * n, 2 * n))
    a[:n, n:] = np.eye(n)
    b = np.zeros((2 * n, n))
    for i, e in enumerate(np.eye(n) * step):
        a[n:, i] = (reduced_acceleration(mech, qa0 + e, zero, tau0, q)
                    - reduced_acceleration(mech, qa0 - e, zero, tau0, q)) / (2 * step)
        a[n:, n + i] = (reduced_acceleration(mech, qa0, e, tau0, q)
                        - reduced_acceleration(mech, qa0, -e, tau0, q)) / (2 * step)
        b[n:, i] = (reduced_acceleration(mech, qa0, zero, tau0 + e, q)
                    - reduced_acceleration(mech, qa0, zero, tau0 - e, q)) / (2 * step)
    return a, b


def relative_difference(x, y):
    """Largest entry-wise difference of two matrices relative to the larger's largest entry."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    return float(np.abs(x - y).max() / max(np.abs(x).max(), np.abs(y).max(), 1e-300))


def analytic_supported(mech):
    """Tell whether :func:`analytic_ab` handles the mechanism's closures (3-D ones only)."""
    return all(spec.kind == '3d' for spec in mech.closures)


def linearize(mech, operating_point=None, method='auto', check=False):
    """Linearise a mechanism at a rest point, in actuated-joint coordinates.

    Parameters
    ----------
    mech : Mechanism
    operating_point : array_like, optional
        TCP pose [px, py, pz, alpha, beta, gamma] (m, rad) or every joint's position (rad);
        default home.
    method : {'auto', 'analytic', 'fd'}
        Pinocchio's analytic derivatives, or central finite differences; ``auto`` (the
        default): analytic where every closure is a 3-D (point) closure, else finite
        differences (6-D closures). ``info['method']`` says which ran.
    check : bool
        Also compute the other method and store the largest relative difference and both
        timings in ``info`` (``fd_vs_analytic_rel_err``, ``seconds_analytic``, ``seconds_fd``);
        with 6-D closures there is no analytic one to compare: the difference is None.

    Returns
    -------
    LinearModel

    Raises
    ------
    LinearizationError
        The operating point is malformed or unreachable.
    """
    if method not in ('auto', 'analytic', 'fd'):
        raise ValueError(f"method: expected 'auto', 'analytic' or 'fd', got {method!r}")
    if method == 'auto':
        method = 'analytic' if analytic_supported(mech) else 'fd'
    q = _operating_point(mech, operating_point)
    basis = kinematics.tangent_basis(mech, q)
    tau0 = dynamics.equilibrium_torque(mech, q, basis=basis)
    results, info = {}, {'method': method}
    methods = (method,)
    if check:
        other = 'fd' if method == 'analytic' else 'analytic'
        methods = (method, other) if other == 'fd' or analytic_supported(mech) else (method,)
        info['fd_vs_analytic_rel_err'] = None
    for name in methods:
        start = time.perf_counter()
        if name == 'analytic':
            results[name] = analytic_ab(mech, q, tau0, basis)
        else:
            results[name] = finite_difference_ab(mech, q, tau0)
        info[f'seconds_{name}'] = time.perf_counter() - start
    if len(results) == 2:
        # np.max, not max(): a NaN in either must show, not lose the comparison
        info['fd_vs_analytic_rel_err'] = float(np.max([
            relative_difference(results['analytic'][0], results['fd'][0]),
            relative_difference(results['analytic'][1], results['fd'][1])]))
    a, b = results[method]
    n2 = a.shape[0]
    sys = control.ss(a, b, np.eye(n2), np.zeros((n2, b.shape[1])))
    return LinearModel(sys, list(mech.actuated_joints), q[mech.actuated_idx].copy(), tau0,
                       q.copy(), kinematics.tcp_pose(mech, q), info,
                       kinematics.tcp_jacobian(mech, q, basis))


def simulate_linear(model, x0, u, duration, dt):
    """Exact (matrix exponential, zero-order hold) response of the model to a constant input.

    Returns times (s) and states (steps+1, 2n): x = [q_a - q0; qd_a].
    """
    disc = control.sample_system(model.sys, dt, method='zoh')
    ad, bd = np.asarray(disc.A), np.asarray(disc.B)
    steps = int(round(duration / dt))
    xs = np.zeros((steps + 1, len(x0)))
    xs[0] = x0
    for k in range(steps):
        xs[k + 1] = ad @ xs[k] + bd @ u
    return np.arange(steps + 1) * dt, xs


def simulate_nonlinear(mech, model, x0, u, duration, dt, substeps=4):
    """Nonlinear constrained simulation from x0 (deviation from the operating point).

    The torque is tau0 + u; the passive joints start on the manifold. Returns times (s) and
    states (steps+1, 2n) in the model's coordinates.
    """
    n = len(mech.actuated_idx)
    q = kinematics.solve_closure(mech, model.q0 + x0[:n], model.q_full)
    v = kinematics.tangent_basis(mech, q) @ x0[n:]
    sim = dynamics.Simulator(mech, dt=dt / substeps, q0=q, v0=v, torque_limits=False)
    steps = int(round(duration / dt))
    xs = np.zeros((steps + 1, 2 * n))
    xs[0] = x0
    for k in range(steps):
        for _ in range(substeps):
            sim.step(model.tau0 + u)
        xs[k + 1, :n] = sim.q[mech.actuated_idx] - model.q0
        xs[k + 1, n:] = sim.v[mech.actuated_idx]
    return np.arange(steps + 1) * dt, xs
