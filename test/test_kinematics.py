"""Closure solve, TCP FK/IK, velocity maps and workspace conditioning of TAU and a four-bar."""

import numpy as np
import pinocchio as pin
import pytest

from tau_haptics_ros import kinematics as K
from tau_haptics_ros import tau_design
from tau_haptics_ros.mechanism import Mechanism
from tau_haptics_ros.workspace import model_summary, visual_bounding_box


def _random_poses(n, seed=0):
    rng = np.random.default_rng(seed)
    return np.hstack([rng.uniform(-0.025, 0.025, (n, 3)),
                      rng.uniform(-np.deg2rad(10), np.deg2rad(10), (n, 3))])


def test_closure_solve_residual(tau):
    rng = np.random.default_rng(1)
    for _ in range(10):
        qa = tau.q_home[tau.actuated_idx] + rng.uniform(-0.05, 0.05, 6)
        q = K.solve_closure(tau, qa)
        assert np.abs(K.closure_residual(tau, q)).max() < 1e-10
        assert np.array_equal(q[tau.actuated_idx], qa)


def test_fk_of_ik_is_identity(tau):
    for pose in _random_poses(20):
        q = K.inverse_kinematics(tau, pose)
        x, q_fk = K.forward_kinematics(tau, q[tau.actuated_idx], q_guess=tau.q_home)
        assert np.abs(x - pose).max() < 1e-9
        assert np.abs(q_fk - q).max() < 1e-8  # same assembly branch


def test_unreachable_pose_raises(tau):
    with pytest.raises(K.KinematicsError, match='not reached'):
        K.inverse_kinematics(tau, [0.5, 0, 0, 0, 0, 0])


def test_closure_jacobian_matches_finite_differences(tau):
    q = K.inverse_kinematics(tau, _random_poses(1, seed=3)[0])
    jac = K.closure_jacobian(tau, q)
    h = 1e-6
    fd = np.column_stack([(K.closure_residual(tau, q + h * e) - K.closure_residual(tau, q - h * e))
                          / (2 * h) for e in np.eye(tau.nv)])
    assert np.abs(jac - fd).max() < 1e-8


def test_tangent_basis_spans_closure_nullspace(tau):
    q = K.inverse_kinematics(tau, _random_poses(1, seed=4)[0])
    s = K.tangent_basis(tau, q)
    assert np.abs(K.closure_jacobian(tau, q) @ s).max() < 1e-12
    # Pinocchio's own constraint Jacobian (LOCAL frames) is an independent computation
    pin.computeJointJacobians(tau.model, tau.data, q)
    for cmodel, cdata in zip(tau.constraint_models, tau.constraint_datas):
        cmodel.calc(tau.model, tau.data, cdata)
    jc_pin = pin.getConstraintsJacobian(tau.model, tau.data, tau.constraint_models,
                                        tau.constraint_datas)
    assert np.abs(jc_pin @ s).max() < 1e-12
    assert np.linalg.matrix_rank(s) == 6


def test_tcp_jacobian_matches_finite_differences_of_fk(tau):
    q = K.inverse_kinematics(tau, _random_poses(1, seed=5)[0])
    jac = K.tcp_jacobian(tau, q)
    qa = q[tau.actuated_idx]
    h = 1e-6
    for i in range(6):
        dq = np.eye(6)[i] * h
        qp = K.solve_closure(tau, qa + dq, q)
        qm = K.solve_closure(tau, qa - dq, q)
        pin.forwardKinematics(tau.model, tau.data, qp)
        mp = pin.updateFramePlacement(tau.model, tau.data, tau.tcp_frame).copy()
        pin.forwardKinematics(tau.model, tau.data, qm)
        mm = pin.updateFramePlacement(tau.model, tau.data, tau.tcp_frame).copy()
        v = (mp.translation - mm.translation) / (2 * h)
        w = pin.log3(mp.rotation @ mm.rotation.T) / (2 * h)
        assert np.abs(jac[:3, i] - v).max() < 1e-7
        assert np.abs(jac[3:, i] - w).max() < 1e-6


def test_workspace_meets_the_paper(tau):
    """The paper's workspace: the 50 mm cube x +-10 deg, reachable and singularity-free."""
    s = model_summary(tau)
    assert s['workspace_poses'] == 729
    assert s['ik_success'] == 1.0
    assert s['dof'] == 6 and s['closures'] == 2
    assert s['closure_residual'] < 1e-10
    assert np.abs(s['tcp_home']).max() < 1e-9
    assert s['cond_worst'] <= 50.0
    assert s['cond_home'] <= s['cond_worst']
    box = s['bbox_mm']
    assert box[0] <= 250 and box[1] <= 250 and box[2] <= 300


def test_bounding_box_two_ways(tau):
    """The generator's estimate and the URDF visuals at home give the same box."""
    design = tau_design.bounding_box(tau_design.TAU_GEOMETRY)
    assert np.abs(visual_bounding_box(tau) - design).max() < 0.002


def test_fourbar_kinematics(fourbar_path):
    fb = Mechanism.from_urdf(fourbar_path)
    x0 = K.tcp_pose(fb, fb.q_home)
    for crank in np.linspace(1.0, 1.4, 5):
        x, q = K.forward_kinematics(fb, [crank])
        assert np.abs(K.closure_residual(fb, q)).max() < 1e-10
        s = K.tangent_basis(fb, q)
        assert np.abs(K.closure_jacobian(fb, q) @ s).max() < 1e-12
    assert x[2] == pytest.approx(x0[2], abs=1e-12)  # stays in its plane
    # IK of a pose the coupler point can reach returns to the same crank angle
    x, q = K.forward_kinematics(fb, [1.3])
    q_ik = K.inverse_kinematics(fb, x)
    assert q_ik[fb.actuated_idx][0] == pytest.approx(1.3, abs=1e-9)


def test_reconstructed_geometry_clearances():
    """At home the link tubes clear each other and the column (the search's constraints)."""
    geo = tau_design.TAU_GEOMETRY
    assert tau_design.link_clearance(geo) > 0.0145      # m, surface to surface
    assert tau_design.column_clearance(geo) > 0.0        # no link through the column
    box = tau_design.bounding_box(geo)
    assert box[0] <= 0.250 and box[1] <= 0.250 and box[2] <= 0.300


def test_search_cost_of_the_shipped_geometry(tau):
    """The search's cost is the log of the worst condition number (plus small penalties)."""
    from tau_haptics_ros.workspace import model_summary
    cost = tau_design.search_cost(tau_design.TAU_GEOMETRY, K.workspace_grid())
    worst = model_summary(tau)['cond_worst']
    assert np.log(worst) <= cost < np.log(worst) + 0.1  # 14.9 mm gap vs the 15 mm asked
    found = tau_design.search(samples=2, refine=1, max_evals=3, elbows=(1, 1, -1),
                              report=lambda entry: None)
    assert len(found) == 1 and np.isfinite(found[0]['cost_full'])
