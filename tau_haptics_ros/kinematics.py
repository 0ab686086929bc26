# Kinematics of a closed-loop mechanism on its constraint manifold c(q) = 0.
#
#   closure solve      : given q_a (actuated), find q_p with c(q_a, q_p) = 0 by Gauss-Newton,
#                        dq_p = -pinv(dc/dq_p) c; where that fails, from the guess again by
#                        Levenberg-Marquardt, dq_p = -(J'J + lambda I)^-1 J'c with lambda
#                        adapted so |c| falls at every step (a far guess, such as a <home>
#                        that gives only the actuated joints, converges too)
#   velocity map       : dc/dq . qdot = 0  =>  qdot = S qdot_a,
#                        S = [I ; -pinv(dc/dq_p) dc/dq_a]   (rows reordered to joint order)
#   TCP Jacobian       : twist [v; w] (world axes, at the TCP) = J_tcp(q) S qdot_a
#   inverse kinematics : given the TCP pose X, solve [c(q); e_p; e_R] = 0 for every joint,
#                        e_p = p_tcp - p_d,  e_R = log3(R_tcp R_d^T)
#   assembly branch    : per closure group g, sign det(dc_g/dq_p,g) (projected on home's
#                        singular bases when the block is not square)
#
# The pose X = [px, py, pz, alpha, beta, gamma] (m, rad) uses roll-pitch-yaw angles about the
# world x, y, z axes: R = Rz(gamma) Ry(beta) Rx(alpha).
"""Closure solve, TCP forward/inverse kinematics, velocity maps and conditioning."""

import math

import numpy as np
import pinocchio as pin

from . import native
from .errors import KinematicsError
from .vectors import abs_max, finite_sum

__all__ = [
    'KinematicsError', 'closure_residual', 'closure_jacobian', 'solve_closure',
    'closure_newton_step',
    'tcp_pose', 'pose_to_se3', 'se3_to_pose', 'forward_kinematics', 'inverse_kinematics',
    'tangent_basis', 'tcp_jacobian_full', 'tcp_jacobian', 'condition_number',
    'workspace_grid', 'check_workspace', 'Workspace', 'assembly_branch',
    'WORKSPACE_TOL', 'DEFAULT_HALF_SIDE', 'DEFAULT_HALF_ANGLE', 'pose_rate_jacobian',
    'task_axes', 'solve_task_pose', 'workspace_poses', 'POSE_AXES', 'native_closures',
]

#: The pose coordinates, in order: [px, py, pz] (m) and roll-pitch-yaw [alpha, beta, gamma]
POSE_AXES = ('px', 'py', 'pz', 'alpha', 'beta', 'gamma')

#: m, rad: how far a pose may lie past the workspace box's boundary and still be inside (a
#: grid pose computed around a TCP home 1e-13 off the origin lies on the boundary)
WORKSPACE_TOL = 1e-9
#: The box of a URDF without ``<workspace>``: +-25 mm per axis and +-10 deg per
#: roll-pitch-yaw angle around the TCP's home (TAU's, where its conditioning is verified).
DEFAULT_HALF_SIDE = 0.025
DEFAULT_HALF_ANGLE = float(np.deg2rad(10.0))
_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def _update(mech, q, jacobians):
    # the joints' placements (and Jacobians): the closures' ends are joint placements times
    # a fixed placement, so the frames are not updated (every reader of oMf updates its own)
    if jacobians:
        pin.computeJointJacobians(mech.model, mech.data, q)  # also the forward kinematics
    else:
        pin.forwardKinematics(mech.model, mech.data, q)


def _closure_terms(mech, q, with_jacobian):
    # (c(q), dc/dq or None); with the Jacobian, the last result is kept for the same q (a
    # closure solve's last iteration is the configuration's Jacobian: the assembly branch
    # and the tangent basis at the solution reuse it), read-only. Either way mech.data is
    # left updated at q (the joints' placements and Jacobians): callers read it after (the
    # inverse kinematics' TCP pose and Jacobian)
    last = getattr(mech, '_closure_memo', None)
    # (the same q: equal as lists, a fifth of np.array_equal's cost; NaN equals nothing)
    if with_jacobian and last is not None and last[0] == np.asarray(q, float).tolist():
        _update(mech, q, True)
        return last[1], last[2]
    r, jac = _closure_terms_at(mech, q, with_jacobian)
    if with_jacobian:
        r.flags.writeable = jac.flags.writeable = False
        mech._closure_memo = (np.asarray(q, float).tolist(), r, jac)
    return r, jac


def native_closures(mech):
    """Return the plant that computes ``mech``'s closures in C++, built once, or None.

    A ``_physics.Plant`` of the mechanism's model on data of its own, built and checked by
    :func:`native.plant`, for the closure residual and Jacobian (the Python path's calls,
    bit for bit: test_native). None: not built, a 6-D closure (its orientation rows are
    matrix products, whose rounding may differ from numpy's), or no closure; the Python
    path then runs. The mechanism builds it when it is loaded.
    """
    plant = getattr(mech, '_closure_plant', False)
    if plant is False:
        if not hasattr(mech, 'proximal_settings') or not hasattr(mech, 'q_home'):
            return None               # the mechanism being built (its home being solved)
        plant = None
        if mech.nc and _point_ends(mech) is not None and native.available()[0]:
            data = mech.model.createData()
            cdatas = pin.StdVec_RigidConstraintData()
            for cmodel in mech.constraint_models:
                cdatas.append(cmodel.createData())
            pin.initConstraintDynamics(mech.model, data, mech.constraint_models, cdatas)
            plant, _ = native.plant(mech.model, data, mech.constraint_models, cdatas,
                                    mech.proximal_settings, mech.tcp_frame, mech.q_home)
        mech._closure_plant = plant
    return plant


def _closure_terms_at(mech, q, with_jacobian):
    # one C++ call where the native closures are (the Python path's calls, a sixth of the
    # cost; test_native holds the two to the bit); mech.data updated at q either way
    plant = native_closures(mech)
    if plant is None:
        return _closure_terms_python(mech, q, with_jacobian)
    _update(mech, q, with_jacobian)
    if with_jacobian:
        return plant.closure_terms(q)
    return plant.closure_residual(q), None


def _closure_terms_python(mech, q, with_jacobian):
    # each closure end is a point (and frame) fixed to a joint: its placement oMi * placement,
    # its Jacobian Pinocchio's of that offset frame (LOCAL_WORLD_ALIGNED: the point's linear
    # velocity and the joint's angular velocity, world axes), one C++ call per end
    _update(mech, q, with_jacobian)
    model, data = mech.model, mech.data
    o_mi = data.oMi
    res, jac = [], []
    for spec, ((j1, p1), (j2, p2)) in zip(mech.closures, mech._closure_frames):
        f1, f2 = o_mi[j1] * p1, o_mi[j2] * p2
        res.append(f1.translation - f2.translation)
        if with_jacobian:
            diff = (pin.getFrameJacobian(model, data, j1, p1, _LWA)
                    - pin.getFrameJacobian(model, data, j2, p2, _LWA))
            jac.append(diff[:3])
        if spec.size == 6:
            r1 = f1.rotation
            rel = f2.rotation.T @ r1
            res.append(pin.log3(rel))
            if with_jacobian:
                jac.append(pin.Jlog3(rel) @ r1.T @ diff[3:])
    r = np.concatenate(res) if res else np.zeros(0)
    if not with_jacobian:
        return r, None
    return r, (np.concatenate(jac) if jac else np.zeros((0, mech.nv)))


def _point_ends(mech):
    # per closure: (joint1, point in joint1, joint2, point in joint2), built once; None
    # when a closure is not a point closure (6-D: orientations too)
    ends = getattr(mech, '_closure_points', False)
    if ends is False:
        ends = None if any(spec.size != 3 for spec in mech.closures) else [
            (j1, p1.translation.copy(), j2, p2.translation.copy())
            for (j1, p1), (j2, p2) in mech._closure_frames]
        mech._closure_points = ends
    return ends


def closure_residual(mech, q):
    """Closure error c(q) (m for positions, rad for orientations), stacked per closure."""
    q = np.asarray(q, float)
    ends = _point_ends(mech)
    if ends is None:
        return _closure_terms(mech, q, False)[0]
    pin.forwardKinematics(mech.model, mech.data, q)      # mech.data at q, either way
    plant = native_closures(mech)
    if plant is not None:                # the same in C++
        return plant.closure_residual(q)
    # point closures only (every step of a simulation checks this): the two ends' world
    # positions from the joint placements, R p + t as in (oMi * placement).translation
    omi = mech.data.oMi
    out = np.empty(mech.nc)
    for i, (j1, p1, j2, p2) in enumerate(ends):
        out[3 * i:3 * i + 3] = omi[j1].act(p1) - omi[j2].act(p2)
    return out


def closure_jacobian(mech, q):
    """Closure Jacobian dc/dq (nc x nv) at ``q``, world axes."""
    return _closure_terms(mech, np.asarray(q, float), True)[1]


def solve_closure(mech, q_act, q_guess=None, tol=1e-12, max_iter=50, globalise=False,
                  within_limits=False):
    """Solve the passive joints for given actuated joint positions.

    Parameters
    ----------
    mech : Mechanism
    q_act : array_like
        Actuated joint positions (rad or m), in ``mech.actuated_joints`` order.
    q_guess : array_like, optional
        Initial guess of every joint (default: home, or zeros while home is being built).
    tol : float
        Largest closure error accepted (m / rad).
    globalise : bool
        Where Gauss-Newton does not converge, solve again from the guess by
        Levenberg-Marquardt (``4 max_iter`` iterations): for a guess far from the solution
        (the home configuration from a ``<home>`` that lists only the actuated joints). Off
        by default: the control loop's solves start at the last solution, and a state that
        does not assemble must be refused at once.
    within_limits : bool
        Accept only a solution whose joints lie within their URDF limits once the passive
        revolute joints are brought back by whole turns (the solution returned so): closure
        equations have solutions the device cannot take (passive joints past their limits),
        and which of them an undamped iteration from a far guess reaches depends on rounding.

    Returns
    -------
    numpy.ndarray
        Every joint position with the closures satisfied.

    Raises
    ------
    KinematicsError
        Newton's method did not reach ``tol`` (the actuated position is not assemblable);
        with ``within_limits``, the solution lies outside the joint limits.
    """
    q_act = np.asarray(q_act, float)
    if q_act.shape != (len(mech.actuated_idx),):
        raise ValueError(f'q_act: expected shape ({len(mech.actuated_idx)},), got {q_act.shape}')
    if q_guess is None:
        q_guess = getattr(mech, 'q_home', np.zeros(mech.nv))
    q = np.array(q_guess, dtype=float)
    q[mech.actuated_idx] = q_act
    if mech.nc == 0:
        return q
    if within_limits:
        q = solve_closure(mech, q_act, q, tol, max_iter, globalise)
        wrapped = _wrapped(mech, q)
        names = _outside_limits(mech, wrapped)
        if names:
            raise KinematicsError(
                f'closure solve for actuated joints '
                f'{dict(zip(mech.actuated_joints, q_act.tolist()))}: the closures close only '
                f'with {names} outside their URDF limits')
        return wrapped
    start = q.copy() if globalise else None
    q, r = _gauss_newton(mech, q, tol, max_iter)
    if np.abs(r).max() < tol and (not globalise or _within_limits(mech, q)):
        return q
    how = f'{max_iter} iterations'
    if globalise:
        # undamped Gauss-Newton diverged, or wandered off by turns (a far guess): again from
        # the guess, damped, and the passive revolute joints brought back by whole turns
        q, r = _levenberg_marquardt(mech, start, tol, 4 * max_iter)
        if np.abs(r).max() < tol:
            return _wrapped(mech, q)
        how += f' of Gauss-Newton and {4 * max_iter} of Levenberg-Marquardt'
    raise KinematicsError(
        f'closure solve did not converge for actuated joints '
        f'{dict(zip(mech.actuated_joints, q_act.tolist()))}: residual '
        f'{np.abs(r).max():.3g} > {tol:g} after {how}')


def _outside_limits(mech, q):
    # the joints whose coordinates of q lie outside their URDF limits (1e-9 of tolerance)
    model = mech.model
    outside = ~((q >= model.lowerPositionLimit - 1e-9) & (q <= model.upperPositionLimit + 1e-9))
    if not outside.any():
        return []
    return [model.names[j] for j in range(1, model.njoints)
            if outside[model.joints[j].idx_q:model.joints[j].idx_q + model.joints[j].nq].any()]


def _within_limits(mech, q):
    return not _outside_limits(mech, q)


def _wrapped(mech, q):
    # each passive revolute joint by whole turns into (-pi, pi], then into its URDF limits
    # where that takes a turn more (a closure does not see whole turns of a revolute joint)
    q = q.copy()
    lower, upper = mech.model.lowerPositionLimit, mech.model.upperPositionLimit
    passive = set(mech.passive_idx.tolist())
    for joint in mech.model.joints[1:]:
        i = joint.idx_q
        if i not in passive or not joint.shortname().startswith('JointModelR'):
            continue
        value = math.remainder(q[i], 2.0 * math.pi)
        for candidate in (value, value + 2.0 * math.pi, value - 2.0 * math.pi):
            if lower[i] - 1e-9 <= candidate <= upper[i] + 1e-9:
                value = candidate
                break
        q[i] = value
    return q


def _passive_step(mech, jac, r):
    # the Gauss-Newton step of the passive joints: the least-squares solution of
    # J_p dq_p = -r; an LU solve where J_p is square and regular (TAU: 6 x 6; half the cost)
    jp = jac[:, mech.passive_idx]
    if jp.shape[0] == jp.shape[1]:
        try:
            return np.linalg.solve(jp, -r)
        except np.linalg.LinAlgError:
            pass                    # singular: the least-squares step, as for a non-square J_p
    return np.linalg.lstsq(jp, -r, rcond=None)[0]


def closure_newton_step(mech, q, tol=1e-12):
    """Take one Gauss-Newton step of the closure solve on ``q`` in place; tell if it had converged.

    ``q`` (every joint, rad or m) keeps its actuated joints; its passive ones move by one
    step unless the closure error is already below ``tol`` (m / rad), in which case nothing
    moves and True is returned, with the closure Jacobian at ``q`` computed (so
    :func:`assembly_branch` at ``q`` costs one determinant). The closure solve in pieces:
    a control loop spreads it over its periods (one iteration each) instead of stalling
    one period with the whole solve.
    """
    if mech.nc == 0:
        return True           # no closure (a serial mechanism): every q assembles
    r, jac = _closure_terms(mech, q, True)
    if abs_max(r) < tol:
        return True
    q[mech.passive_idx] += _passive_step(mech, jac, r)
    return False


def _gauss_newton(mech, q, tol, max_iter):
    # the closure solve's undamped iterations, in place; returns (q, c(q))
    for _ in range(max_iter):
        r, jac = _closure_terms(mech, q, True)
        if abs_max(r) < tol:
            return q, r
        q[mech.passive_idx] += _passive_step(mech, jac, r)
    return q, closure_residual(mech, q)


def _levenberg_marquardt(mech, q, tol, max_iter):
    # damped least squares on |c(q)|^2 over the passive joints: a step is taken only where it
    # lowers |c|; lambda shrinks after a success and grows after a failure (Nielsen's rule)
    passive = mech.passive_idx
    r, jac = _closure_terms(mech, q, True)
    cost = float(r @ r)
    lam, grow = None, 2.0
    for _ in range(max_iter):
        if np.abs(r).max() < tol:
            break
        jp = jac[:, passive]
        jtj, g = jp.T @ jp, jp.T @ r
        if lam is None:
            lam = 1e-3 * max(float(np.diag(jtj).max()), 1e-12)
        step = np.linalg.solve(jtj + lam * np.eye(len(passive)), -g)
        trial = q.copy()
        trial[passive] += step
        r_new, jac_new = _closure_terms(mech, trial, True)
        cost_new = float(r_new @ r_new)
        if cost_new < cost:
            q, r, jac, cost = trial, r_new, jac_new, cost_new
            lam, grow = lam / 3.0, 2.0
        else:
            lam, grow = lam * grow, grow * 2.0
            if not np.isfinite(lam) or lam > 1e30:
                break
    return q, r


def se3_to_pose(placement):
    """SE3 -> [px, py, pz, alpha, beta, gamma] (m, rad; roll-pitch-yaw about world axes)."""
    return np.concatenate([placement.translation, pin.rpy.matrixToRpy(placement.rotation)])


def pose_to_se3(pose):
    """[px, py, pz, alpha, beta, gamma] (m, rad) -> pinocchio.SE3."""
    pose = np.asarray(pose, float)
    if pose.shape != (6,) or not np.all(np.isfinite(pose)):
        raise ValueError(f'pose: expected 6 finite numbers [px, py, pz, alpha, beta, gamma] '
                         f'(m, rad), got {pose!r}')
    return pin.SE3(pin.rpy.rpyToMatrix(pose[3:]), pose[:3])


def tcp_pose(mech, q):
    """TCP pose X = [px, py, pz, alpha, beta, gamma] (m, rad) of a configuration ``q``."""
    pin.forwardKinematics(mech.model, mech.data, np.asarray(q, float))
    return se3_to_pose(pin.updateFramePlacement(mech.model, mech.data, mech.tcp_frame))


def forward_kinematics(mech, q_act, q_guess=None):
    """Actuated joint positions -> (TCP pose X, every joint position q)."""
    q = solve_closure(mech, q_act, q_guess)
    return tcp_pose(mech, q), q


def inverse_kinematics(mech, pose, q_guess=None, tol=1e-10, max_iter=60):
    """TCP pose -> every joint position (closures satisfied), by Gauss-Newton.

    Parameters
    ----------
    mech : Mechanism
    pose : array_like or pinocchio.SE3
        Target [px, py, pz, alpha, beta, gamma] (m, rad), or an SE3.
    q_guess : array_like, optional
        Initial guess (default: home); the solution stays on the guess's assembly branch.
    tol : float
        Largest error accepted on closures (m, rad) and on the TCP pose (m, rad).

    A mechanism of mobility below six reaches its :attr:`task_axes` of the pose
    (:func:`solve_task_pose`); its other coordinates are where the mechanism takes them.

    Raises
    ------
    KinematicsError
        The pose is not reached to ``tol`` (outside the workspace or at a singularity).
    """
    axes = getattr(mech, 'task_axes', None)
    if axes is not None and len(axes) < 6:      # lower mobility: the coordinates it sets
        pose = se3_to_pose(pose) if isinstance(pose, pin.SE3) else pose
        return solve_task_pose(mech, pose, axes, q_guess, tol, max_iter)
    target = pose if isinstance(pose, pin.SE3) else pose_to_se3(pose)
    q = np.array(mech.q_home if q_guess is None else q_guess, dtype=float)
    err = np.inf
    for _ in range(max_iter):
        r, jc = _closure_terms(mech, q, True)
        oMt = pin.updateFramePlacement(mech.model, mech.data, mech.tcp_frame)
        jt = pin.getFrameJacobian(mech.model, mech.data, mech.tcp_frame,
                                  pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        rel = oMt.rotation @ target.rotation.T
        e_rot = pin.log3(rel)
        res = np.concatenate([r, oMt.translation - target.translation, e_rot])
        jac = np.vstack([jc, jt[:3], pin.Jlog3(rel) @ rel.T @ jt[3:]])
        err = np.abs(res).max()
        if err < tol:
            return q
        step = np.linalg.lstsq(jac, -res, rcond=None)[0]
        scale = min(1.0, 0.5 / max(np.abs(step).max(), 1e-300))  # at most 0.5 rad a step
        q += scale * step
    raise KinematicsError(
        f'inverse kinematics: TCP pose {np.round(se3_to_pose(target), 6).tolist()} '
        f'(m, rad) not reached (error {err:.3g} > {tol:g} after {max_iter} iterations); '
        f'outside the workspace or at a singularity')


def tangent_basis(mech, q, closure_jacobian=None):
    """Basis S (nv x n_act) of the velocities compatible with the closures at ``q``.

    ``qdot = S @ qdot_act``; ``closure_jacobian(q) @ S == 0``; ``S[actuated_idx] == I``.
    A ``closure_jacobian`` already computed at ``q`` is used instead of computing it again.
    """
    jc = _closure_terms(mech, np.asarray(q, float), True)[1] if closure_jacobian is None \
        else closure_jacobian
    n_act = len(mech.actuated_idx)
    s = np.zeros((mech.nv, n_act))
    s[mech.actuated_idx] = np.eye(n_act)
    if mech.nc:
        s[mech.passive_idx] = -np.linalg.lstsq(jc[:, mech.passive_idx],
                                               jc[:, mech.actuated_idx], rcond=None)[0]
    return s


def tcp_jacobian_full(mech, q):
    """TCP Jacobian of the tree (6 x nv): twist [v; w] in world axes at the TCP."""
    jac = pin.computeFrameJacobian(mech.model, mech.data, np.asarray(q, float),
                                   mech.tcp_frame, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    # the bindings hand a 6 x 1 Jacobian (a one-joint tree) back as a vector of 6
    return np.reshape(jac, (6, mech.model.nv))


def tcp_jacobian(mech, q, basis=None):
    """Jacobian (6 x n_act) from actuated joint velocities to the TCP twist [v; w].

    ``v`` (m/s) and ``w`` (rad/s) in world axes at the TCP, on the constraint manifold.
    """
    s = tangent_basis(mech, q) if basis is None else basis
    return tcp_jacobian_full(mech, q) @ s


def pose_rate_jacobian(mech, q):
    """Jacobian (6 x n_act) from actuated joint velocities to the pose's rates.

    The pose [px, py, pz, alpha, beta, gamma]: its rates in m/s and in roll-pitch-yaw
    rad/s (the TCP twist's angular part mapped through pinocchio's inverse RPY Jacobian).
    """
    jac = tcp_jacobian(mech, q)
    rpy = tcp_pose(mech, q)[3:]
    out = jac.copy()
    out[3:] = pin.rpy.computeRpyJacobianInverse(rpy, pin.ReferenceFrame.WORLD) @ jac[3:]
    return out


def task_axes(mech, q=None, rtol=1e-9):
    """Return the pose coordinates a mechanism of mobility m sets (indices into POSE_AXES).

    A mechanism with fewer than six motors moves its TCP on an m-dimensional set: m of its
    pose coordinates are free to choose and the others follow. They are chosen at ``q``
    (default home) from :func:`pose_rate_jacobian`'s rows, translations first (a wall is
    a place), each row by its norm, a row taken if it raises the rank of those taken
    before (singular values above ``rtol`` of the largest). Six motors: all six.
    """
    m = len(mech.actuated_idx)
    if m >= 6:
        return tuple(range(6))
    jac = pose_rate_jacobian(mech, mech.q_home if q is None else q)
    scale = np.abs(jac).max()
    chosen = []
    for rows in ((0, 1, 2), (3, 4, 5)):
        for i in sorted(rows, key=lambda r: -np.linalg.norm(jac[r])):
            if len(chosen) == m:
                break
            sv = np.linalg.svd(jac[chosen + [i]], compute_uv=False)
            if sv[-1] > rtol * scale:
                chosen.append(i)
    return tuple(sorted(chosen))


def solve_task_pose(mech, target, axes, q_guess=None, tol=1e-10, max_iter=60):
    """Every joint position at which the TCP's pose coordinates ``axes`` are ``target``'s.

    Newton's method on the actuated joints (the passive ones from the closures at every
    step), for a mechanism whose mobility equals ``len(axes)`` (see :func:`task_axes`); the
    other coordinates are where the mechanism takes them. ``target``: a full pose (m, rad),
    of which ``axes`` are read.

    Raises
    ------
    KinematicsError
        Not reached to ``tol`` (m, rad) in ``max_iter`` steps.
    """
    axes = list(axes)
    target = np.asarray(target, dtype=float)
    q = np.array(mech.q_home if q_guess is None else q_guess, dtype=float)
    act = mech.actuated_idx
    err = np.inf
    for _ in range(max_iter):
        res = tcp_pose(mech, q)[axes] - target[axes]
        err = np.abs(res).max()
        if err < tol:
            return q
        step = np.linalg.lstsq(pose_rate_jacobian(mech, q)[axes], -res, rcond=None)[0]
        scale = min(1.0, 0.5 / max(np.abs(step).max(), 1e-300))  # at most 0.5 rad a step
        q = solve_closure(mech, q[act] + scale * step, q)
    raise KinematicsError(
        f'inverse kinematics of {[POSE_AXES[i] for i in axes]} = '
        f'{np.round(target[axes], 6).tolist()} (m, rad): not reached (error {err:.3g} > '
        f'{tol:g} after {max_iter} iterations); outside the workspace or at a singularity')


def workspace_poses(mech, levels=3):
    """Return the TCP poses of the mechanism's workspace grid that it reaches (n x 6).

    Poses in m and rad. Six motors: the box's grid (``mech.workspace.grid(levels)``, every
    pose). Fewer: a grid of ``levels`` values per :func:`task_axes` coordinate across the
    box, each solved (:func:`solve_task_pose`, from home) and recorded as the pose reached,
    kept if it lies in the box; so that every pose returned is one the mechanism can hold
    as a wall.
    """
    axes = mech.task_axes
    if len(axes) == 6:
        return mech.workspace.grid(levels)
    limits = mech.workspace.limits
    values = [np.linspace(-limits[i], limits[i], levels) + mech.workspace.centre[i]
              for i in axes]
    out = []
    for point in np.stack([g.ravel() for g in np.meshgrid(*values, indexing='ij')], axis=1):
        target = mech.workspace.centre.copy()
        target[list(axes)] = point
        try:
            reached = tcp_pose(mech, solve_task_pose(mech, target, axes))
        except KinematicsError:
            continue
        if mech.workspace.contains(reached):
            out.append(reached)
    return np.array(out).reshape(-1, 6)


def condition_number(jacobian, length_scale):
    """2-norm condition number of a TCP Jacobian with the angular rows scaled by a length.

    The rows of ``w`` are multiplied by ``length_scale`` (m), so that both parts are in m.
    """
    j = np.array(jacobian, dtype=float)
    j[3:] *= length_scale
    sv = np.linalg.svd(j, compute_uv=False)
    return float(sv[0] / sv[-1]) if sv[-1] > 0 else float('inf')


def _box_limits(half_side, half_angle):
    """Return the six half-widths [3 x m, 3 x rad] of scalars or 3-vectors, checked."""
    limits = np.concatenate([np.broadcast_to(np.asarray(half_side, float), 3),
                             np.broadcast_to(np.asarray(half_angle, float), 3)])
    if not (np.all(np.isfinite(limits)) and np.all(limits > 0)):
        raise ValueError(f'workspace box: half-sides (m) and half-angles (rad) must be '
                         f'positive and finite, got {limits.tolist()}')
    return limits


def workspace_grid(half_side=DEFAULT_HALF_SIDE, half_angle=DEFAULT_HALF_ANGLE, levels=3,
                   centre=None):
    """Grid of TCP poses: ``levels`` positions per axis x ``levels`` angles per axis.

    Returns a (levels**6, 6) array of [px, py, pz, alpha, beta, gamma] (m, rad) around
    ``centre`` (default the origin): with the defaults, -25/0/+25 mm times -10/0/+10 deg.
    ``half_side`` (m) and ``half_angle`` (rad) are one number or one per axis.
    """
    limits = _box_limits(half_side, half_angle)
    axes = [np.linspace(-h, h, levels) for h in limits]
    grids = np.meshgrid(*axes, indexing='ij')
    poses = np.stack([g.ravel() for g in grids], axis=1)
    if centre is not None:
        poses = poses + np.asarray(centre, float)
    return poses


def check_workspace(pose, half_side=DEFAULT_HALF_SIDE, half_angle=DEFAULT_HALF_ANGLE,
                    centre=None, tol=WORKSPACE_TOL, axes=None):
    """Return ``pose`` as 6 floats if it lies in the box :func:`workspace_grid` spans.

    The box is ``|p - p_c| <= half_side`` (m) per axis and ``|angle - angle_c| <=
    half_angle`` (rad) per roll-pitch-yaw angle, around ``centre`` (default the origin),
    up to ``tol`` (m, rad) past its boundary: the region where inverse kinematics and the
    conditioning are verified. ``half_side`` and ``half_angle`` are one number or one per
    axis. ``axes`` (indices into :data:`POSE_AXES`, default all six): the coordinates the
    box bounds; the others may take any finite value.

    Raises
    ------
    ValueError
        The pose is not 6 finite numbers, or a coordinate is outside the box (the message
        names the coordinate, its value and the limit).
    """
    pose = np.asarray(pose, dtype=float)
    if pose.shape != (6,) or not np.all(np.isfinite(pose)):
        raise ValueError(f'TCP pose: expected 6 finite numbers [px, py, pz, alpha, beta, '
                         f'gamma] (m, rad), got {pose.tolist()}')
    centre = np.zeros(6) if centre is None else np.asarray(centre, float)
    rel = pose - centre
    limits = _box_limits(half_side, half_angle)
    beyond = np.abs(rel) > limits + tol
    if axes is not None:
        beyond &= np.isin(np.arange(6), list(axes))
    outside = np.flatnonzero(beyond)
    if outside.size:
        around = ['' if abs(c) <= tol else f'{c:.6g} ' for c in centre]
        parts = [f'{POSE_AXES[i]} = {pose[i]:.6g} {"m" if i < 3 else "rad"} '
                 f'(limit {around[i]}+-{limits[i]:.6g})' for i in outside]
        raise ValueError('TCP pose outside the workspace: ' + ', '.join(parts))
    return pose


class Workspace:
    """The box of TCP poses a mechanism accepts as set-points, around its TCP's home.

    Parameters
    ----------
    centre : array_like
        The TCP's home pose [px, py, pz, alpha, beta, gamma] (m, rad).
    half_sides : float or array_like
        Half-side of the box per world axis (m): one number or three.
    half_angles : float or array_like
        Half-width per roll-pitch-yaw angle (rad): one number or three.
    axes : sequence of int, optional
        The pose coordinates the box bounds (:func:`task_axes`; default all six): a
        mechanism of lower mobility sets only these, and the others follow.

    Raises
    ------
    ValueError
        A half-width not positive and finite, or a centre that is not 6 finite numbers.
    """

    def __init__(self, centre, half_sides=DEFAULT_HALF_SIDE, half_angles=DEFAULT_HALF_ANGLE,
                 axes=None):
        limits = _box_limits(half_sides, half_angles)
        centre = np.array(centre, dtype=float)
        if centre.shape != (6,) or not np.all(np.isfinite(centre)):
            raise ValueError(f'workspace centre: expected 6 finite numbers (m, rad), got '
                             f'{centre.tolist()}')
        self.centre = centre
        self.half_sides, self.half_angles = limits[:3], limits[3:]
        self.axes = tuple(range(6)) if axes is None else tuple(int(i) for i in axes)

    @property
    def limits(self):
        """Return the six half-widths [3 x m, 3 x rad]."""
        return np.concatenate([self.half_sides, self.half_angles])

    def check(self, pose):
        """Return ``pose`` as 6 floats if inside the box (see :func:`check_workspace`).

        Only :attr:`axes` are bounded: the coordinates a lower-mobility mechanism does not
        set are whatever the set-point says (and the mechanism makes of them).
        """
        return check_workspace(pose, self.half_sides, self.half_angles, self.centre,
                               axes=self.axes)

    def contains(self, pose):
        """Tell whether ``pose`` lies in the box (up to ``WORKSPACE_TOL``)."""
        try:
            self.check(pose)
        except ValueError:
            return False
        return True

    def grid(self, levels=3):
        """Return the (levels**6, 6) grid of poses spanning the box (:func:`workspace_grid`)."""
        return workspace_grid(self.half_sides, self.half_angles, levels, self.centre)

    def narrowed(self, half_side=0.0, half_angle=0.0):
        """Return this box narrowed to ``half_side`` (m) and ``half_angle`` (rad) per axis.

        0 keeps this box's value. A value wider than this box is refused: the box belongs
        to the mechanism (its URDF's ``<workspace>``), a parameter may only narrow it.

        Raises
        ------
        ValueError
            A negative or non-finite value, or one wider than this box on some axis.
        """
        out = []
        for name, value, own, unit in (('half_side', half_side, self.half_sides, 'm'),
                                       ('half_angle', half_angle, self.half_angles, 'rad')):
            value = float(value)
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f'workspace.{name}: {value!r} {unit}, expected >= 0 (0: the '
                                 f"URDF's <workspace>)")
            if value == 0.0:
                out.append(own)
                continue
            if np.any(value > own + WORKSPACE_TOL):
                raise ValueError(f"workspace.{name}: {value:g} {unit} is wider than the "
                                 f"mechanism's <workspace> ({own.tolist()} {unit}); a "
                                 f'parameter may only narrow it (0: the URDF\'s)')
            out.append(np.full(3, value))
        return Workspace(self.centre, *out, axes=self.axes)

    def describe(self):
        """JSON-ready: centre, half_sides_m, half_angles_rad, axes (the coordinates bounded)."""
        return {'centre': self.centre.tolist(), 'half_sides_m': self.half_sides.tolist(),
                'half_angles_rad': self.half_angles.tolist(),
                'axes': [POSE_AXES[i] for i in self.axes]}


def _branch_groups(mech):
    # Closure groups, built once per mechanism: closures linked by a passive joint that moves
    # one end of each (structurally: the joint supports exactly one of the two ends). Per
    # group: the index of its block (its rows of c, its passive columns), and for a
    # non-square block the bases (U0, V0) of its singular value decomposition at home.
    groups = getattr(mech, '_branch_groups', None)
    if groups is not None:
        return groups
    passive = {int(j): col for col, j in enumerate(mech.passive_idx)}
    rows, cols, start = [], [], 0
    for spec, ends in zip(mech.closures, mech._closure_frames):
        support = [set(mech.model.supports[j]) for j, _ in ends]
        moving = support[0] ^ support[1]
        cols.append({passive[mech.model.joints[j].idx_v] for j in moving
                     if j > 0 and mech.model.joints[j].idx_v in passive})
        rows.append(list(range(start, start + spec.size)))
        start += spec.size
    parent = list(range(len(rows)))

    def root(i):
        while parent[i] != i:
            i = parent[i]
        return i
    for a in range(len(rows)):
        for b in range(a):
            if cols[a] & cols[b]:
                parent[root(a)] = root(b)
    members = {}
    for k in range(len(rows)):
        members.setdefault(root(k), []).append(k)
    home = None
    groups = []
    for ks in members.values():
        g_rows = np.array(sorted(r for k in ks for r in rows[k]), dtype=int)
        g_cols = np.array(sorted(set().union(*(cols[k] for k in ks))), dtype=int)
        bases = None
        if g_rows.size != g_cols.size:
            if home is None:
                home = closure_jacobian(mech, mech.q_home)[:, mech.passive_idx]
            u, _, vt = np.linalg.svd(home[np.ix_(g_rows, g_cols)], full_matrices=False)
            bases = (u.T.copy(), vt.T.copy())
        # the block's index into the passive columns of the closure Jacobian, made once
        groups.append((np.ix_(g_rows, g_cols), bases))
    mech._branch_groups = groups
    return groups


def assembly_branch(mech, q):
    """Signature of the assembly branch of configuration ``q``: one sign per closure group.

    Parameters
    ----------
    mech : Mechanism
    q : array_like
        Every joint's position (rad, m), closures (nearly) satisfied.

    Returns
    -------
    numpy.ndarray of int
        Per closure group (closures linked through passive joints; TAU has one), the sign
        (+1 or -1; 0 exactly at a singularity, or for a non-finite ``q``) of
        ``det(dc_g/dq_p)``, the block of the
        closure Jacobian of the group's closures with respect to the passive joints that move
        them. A non-square block (redundant closure rows, e.g. a 3-D closure of a planar
        loop) is first projected on the singular bases (U0, V0) of the same block at home:
        ``sign det(U0^T J V0)``, +1 at home.

    Notes
    -----
    Why the sign: by the implicit function theorem the passive joints are a smooth function
    of the actuated ones, q_p = phi(q_a), wherever ``dc/dq_p`` is invertible. The several
    solutions of ``c(q_a, q_p) = 0`` for the same motor angles (the assembly modes) are
    separated by configurations where this determinant vanishes (direct-kinematic, or
    type-2, singularities): a continuous motion that leaves its branch crosses
    ``det = 0`` and, generically, changes its sign. So a change of signature proves a change
    of branch; an equal signature does not prove the same branch (two modes can share a
    sign, and a cuspidal mechanism can change mode without a singularity), and a crossing
    there and back between two checks is not seen. Cost: one closure Jacobian and one small
    determinant per group (of the order of one Gauss-Newton iteration of the closure solve).
    """
    q = np.asarray(q, float)
    if mech.nc == 0 or len(mech.passive_idx) == 0:
        return np.zeros(0, dtype=int)
    groups = _branch_groups(mech)
    jp = _closure_terms(mech, q, True)[1][:, mech.passive_idx]
    out = np.zeros(len(groups), dtype=int)
    for i, (index, bases) in enumerate(groups):
        block = jp[index]
        if bases is not None:
            block = bases[0] @ block @ bases[1]
        finite = finite_sum(block.ravel()) or np.all(np.isfinite(block))  # (sum overflows)
        det = np.linalg.det(block) if block.size and finite else 0.0
        out[i] = int(np.sign(det))
    return out
