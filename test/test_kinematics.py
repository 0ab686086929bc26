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


def _fd_closure_jacobian(mech, q, h=1e-7):
    cols = []
    for i in range(mech.nv):
        dq = h * np.eye(mech.nv)[i]
        cols.append((K.closure_residual(mech, q + dq)
                     - K.closure_residual(mech, q - dq)) / (2 * h))
    return np.array(cols).T


def test_a_weld_closure_moves_the_four_bar_as_a_point_closure(fourbar_path, fourbar6d_path):
    """One four-bar, closed two ways: a 3-D point closure, or a joint plus a 6-D weld.

    The common joints, the TCP and the crank-to-rocker velocity ratio must agree; the weld's
    residual has orientation rows (rad) that vanish too, and its Jacobian is the derivative
    of its residual.
    """
    point, weld = Mechanism.from_urdf(fourbar_path), Mechanism.from_urdf(fourbar6d_path)
    assert weld.closures[0].kind == '6d' and weld.nc == 6 and weld.mobility == 1
    common = [weld.joint_index(n) for n in point.joint_names]
    for crank in (0.6, 1.2, 2.0):
        q_point = K.solve_closure(point, [crank])
        q_weld = K.solve_closure(weld, [crank])
        assert np.abs(q_weld[common] - q_point).max() < 1e-10
        # the weld turns the tip joint by what the point closure leaves to the pivot
        tip = q_weld[weld.joint_index('tip_joint')]
        assert tip == pytest.approx(q_point[2] - q_point[0] - q_point[1], abs=1e-10)
        residual = K.closure_residual(weld, q_weld)
        assert residual.shape == (6,) and np.abs(residual).max() < 1e-12
        assert np.abs(K.tcp_pose(weld, q_weld) - K.tcp_pose(point, q_point)).max() < 1e-12
        s_point, s_weld = K.tangent_basis(point, q_point), K.tangent_basis(weld, q_weld)
        assert np.abs(s_weld[common] - s_point).max() < 1e-9
        for mech, q in ((point, q_point), (weld, q_weld)):
            jac = K.closure_jacobian(mech, q)
            assert np.abs(jac - _fd_closure_jacobian(mech, q)).max() < 1e-6
    # off the manifold the weld's orientation rows measure the twist (rad) about z
    q = K.solve_closure(weld, [1.2])
    q[weld.joint_index('tip_joint')] += 0.01
    residual = K.closure_residual(weld, q)
    assert residual[5] == pytest.approx(0.01, abs=1e-12)
    assert np.abs(residual[3:5]).max() < 1e-15


def test_condition_number_of_known_matrices():
    """The condition number: largest over smallest singular value, angular rows scaled."""
    jac = np.diag([1.0, 2.0, 4.0, 0.5, 1.0, 2.0])          # [v; w]
    assert K.condition_number(jac, 1.0) == pytest.approx(8.0)
    # angular rows x 2 m: singular values 1, 2, 4 and 1, 2, 4
    assert K.condition_number(jac, 2.0) == pytest.approx(4.0)
    assert K.condition_number(np.diag([1.0, 0.0]), 1.0) == float('inf')


def test_workspace_grid_spans_the_box_around_its_centre():
    centre = np.array([0.01, -0.02, 0.0, 0.0, 0.05, 0.0])
    grid = K.workspace_grid(0.025, np.deg2rad(10.0), levels=3, centre=centre)
    assert grid.shape == (729, 6) and len(np.unique(grid, axis=0)) == 729
    rel = grid - centre
    assert np.allclose(rel.min(axis=0), [-0.025] * 3 + [-np.deg2rad(10)] * 3)
    assert np.allclose(rel.max(axis=0), [0.025] * 3 + [np.deg2rad(10)] * 3)
    assert np.allclose(rel.mean(axis=0), 0.0, atol=1e-15)


@pytest.mark.parametrize('pose, message', [
    ([0.03, 0.0, 0.0, 0.0, 0.0, 0.0], 'px = 0.03 m (limit +-0.025)'),
    ([0.0, -0.04, 0.0, 0.0, 0.0, 0.2], 'py = -0.04 m (limit +-0.025), gamma = 0.2 rad (limit '
                                       '+-0.174533)'),
    ([0.0, 0.0, 0.03, 0.2, -0.2, 0.0], 'pz = 0.03 m (limit +-0.025), alpha = 0.2 rad (limit '
                                       '+-0.174533), beta = -0.2 rad (limit +-0.174533)'),
])
def test_check_workspace_names_each_coordinate_outside(pose, message):
    with pytest.raises(ValueError) as err:
        K.check_workspace(pose)
    assert str(err.value) == 'TCP pose outside the workspace: ' + message


def test_check_workspace_box_is_around_its_centre_and_closed():
    centre = [0.02, 0.0, 0.0, 0.0, 0.0, 0.1]
    inside = [0.04, 0.0, -0.025, 0.0, 0.0, 0.2]             # 0.02 m and 0.1 rad off centre
    assert np.array_equal(K.check_workspace(inside, centre=centre), inside)
    with pytest.raises(ValueError, match='px = 0.04 m'):
        K.check_workspace(inside)                           # around the origin: outside
    with pytest.raises(ValueError, match=r'px = -0.01 m \(limit 0.02 \+-0.025\)'):
        K.check_workspace([-0.01, 0.0, 0.0, 0.0, 0.0, 0.1], centre=centre)
    # the box is closed: its faces are inside
    face = [0.025, -0.025, 0.025, 0.5, -0.5, 0.5]
    assert np.array_equal(K.check_workspace(face, half_angle=0.5), face)
    with pytest.raises(ValueError, match=r'TCP pose: expected 6 finite numbers \[px, py, pz, '
                                         r'alpha, beta, gamma\] \(m, rad\), got \[0.0, nan'):
        K.check_workspace([0.0, np.nan, 0.0, 0.0, 0.0, 0.0])


def test_ik_takes_an_se3_and_stays_on_the_guess_branch(fourbar_path):
    """The four-bar assembles two ways for one crank angle; IK stays on the guess's way."""
    fb = Mechanism.from_urdf(fourbar_path)
    pose, q_up = K.forward_kinematics(fb, [1.2])
    q = K.inverse_kinematics(fb, K.pose_to_se3(pose))             # an SE3 target
    assert np.abs(q - q_up).max() < 1e-9
    # the other assembly: the coupler-rocker pin mirrored about the line from the crank's
    # pin to the rocker's pivot (coupler -2.4686 rad, rocker -2.2548 rad, computed by hand
    # as the other intersection of the two circles). From a guess near it, the closure
    # solve and IK keep to it
    q_down = K.solve_closure(fb, [1.2], q_guess=[1.2, -2.4, -2.2])
    assert np.abs(q_down - [1.2, -2.4685743, -2.2547807]).max() < 1e-6
    assert np.abs(K.closure_residual(fb, q_down)).max() < 1e-12
    assert abs(q_down[2] - q_up[2]) > 0.5                        # really the other branch
    pose_down = K.tcp_pose(fb, q_down)
    q_ik = K.inverse_kinematics(fb, pose_down, q_guess=q_down + 0.01)
    assert np.abs(q_ik - q_down).max() < 1e-9


def test_kinematic_failures_say_what_and_where(tau):
    q0 = tau.q_home[tau.actuated_idx]
    with pytest.raises(ValueError, match=r'^q_act: expected shape \(6,\), got \(5,\)$'):
        K.solve_closure(tau, q0[:5])
    far = q0 + np.array([1.5, 0.0, 0.0, 0.0, 0.0, 0.0])
    with pytest.raises(K.KinematicsError) as err:
        K.solve_closure(tau, far)
    assert str(err.value).startswith("closure solve did not converge for actuated joints "
                                     "{'chain1_azimuth': 1.5")
    assert '> 1e-12 after 50 iterations' in str(err.value)
    with pytest.raises(K.KinematicsError) as err:
        K.inverse_kinematics(tau, [0.0, 0.0, 0.3123456789, 0.0, 0.0, 0.0])
    assert str(err.value).startswith('inverse kinematics: TCP pose [0.0, 0.0, 0.312346, ')
    assert '(m, rad) not reached (error ' in str(err.value)
    assert str(err.value).endswith('> 1e-10 after 60 iterations); outside the workspace or at '
                                   'a singularity')
    with pytest.raises(ValueError, match=r'^pose: expected 6 finite numbers \[px, py, pz, '
                                         r'alpha, beta, gamma\] \(m, rad\), got array'):
        K.pose_to_se3([0.0, 0.0, np.inf, 0.0, 0.0, 0.0])


def test_kinematics_take_plain_integer_lists(tau, fourbar_path):
    """array_like means it: integer lists work as their float values (no dtype surprise)."""
    fb = Mechanism.from_urdf(fourbar_path)
    q = K.solve_closure(fb, [1])                                  # crank at 1 rad
    assert np.array_equal(q, K.solve_closure(fb, [1.0]))
    assert np.array_equal(K.tcp_pose(tau, [0] * tau.nv), K.tcp_pose(tau, np.zeros(tau.nv)))
    assert np.array_equal(K.closure_residual(fb, [1, 0, 1]),
                          K.closure_residual(fb, [1.0, 0.0, 1.0]))
    assert np.array_equal(K.closure_jacobian(fb, [1, 0, 1]),
                          K.closure_jacobian(fb, [1.0, 0.0, 1.0]))
    assert np.array_equal(K.tcp_jacobian_full(tau, [0] * tau.nv),
                          K.tcp_jacobian_full(tau, np.zeros(tau.nv)))
    assert np.array_equal(K.tangent_basis(fb, [1, 0, 1]), K.tangent_basis(fb, [1.0, 0.0, 1.0]))
    assert np.array_equal(K.check_workspace([0, 0, 0, 0, 0, 0]), np.zeros(6))
    assert K.check_workspace([0, 0, 0, 0, 0, 0]).dtype == float
    grid = K.workspace_grid(1, 1, levels=2, centre=[0, 0, 0, 0, 0, 1])
    assert grid.dtype == float and grid[:, 5].max() == 2.0
    assert K.condition_number([[1, 0], [0, 2]], 1) == 2.0
    ik = K.inverse_kinematics(fb, K.tcp_pose(fb, fb.q_home), q_guess=[1, -1, 1])
    assert np.abs(ik - fb.q_home).max() < 1e-9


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


def test_closure_terms_off_the_manifold_and_without_closures(fourbar6d_path):
    """The weld's Jacobian is the residual's derivative off the manifold too.

    And an open chain (the pendulum) has empty closure terms.
    """
    import pathlib
    weld = Mechanism.from_urdf(fourbar6d_path)
    q = K.solve_closure(weld, [1.2])
    q[weld.joint_index('tip_joint')] += 0.05                 # twisted: rel is not I
    q[weld.joint_index('rocker_joint')] -= 0.02
    assert np.abs(K.closure_jacobian(weld, q) - _fd_closure_jacobian(weld, q)).max() < 1e-6
    pendulum = Mechanism.from_urdf(pathlib.Path(__file__).parent / 'urdf' / 'pendulum.urdf')
    assert K.closure_residual(pendulum, [0.3]).shape == (0,)
    assert K.closure_jacobian(pendulum, [0.3]).shape == (0, 1)
    assert K.tangent_basis(pendulum, [0.3]).tolist() == [[1.0]]


def test_forward_kinematics_keeps_the_guess_branch(fourbar_path):
    fb = Mechanism.from_urdf(fourbar_path)
    _, q_home_branch = K.forward_kinematics(fb, [1.2])
    _, q_other = K.forward_kinematics(fb, [1.2], q_guess=[1.2, -2.4, -2.2])
    assert abs(q_other[2] - q_home_branch[2]) > 0.5


def test_a_kept_closure_jacobian_leaves_the_model_data_at_q(tau):
    """The closure Jacobian kept for a configuration: callers after it still see q's data.

    The inverse kinematics reads the TCP's pose and Jacobian from the model's data right
    after the closure terms; a kept Jacobian at its starting configuration (the home) must
    not leave that data at another configuration: the result is the same to the bit.
    """
    pose = np.array([0.01, -0.005, 0.008, 0.02, -0.03, 0.01])
    first = K.inverse_kinematics(tau, pose)
    K.closure_jacobian(tau, tau.q_home)          # kept for the IK's start
    K.tcp_pose(tau, first)                       # and the data moved elsewhere
    assert np.array_equal(K.inverse_kinematics(tau, pose), first)
    q = K.solve_closure(tau, tau.q_home[tau.actuated_idx] + 0.01)
    jac = K.closure_jacobian(tau, q)             # the solve's last: kept
    assert not jac.flags.writeable
    assert np.array_equal(jac, K._closure_terms_at(tau, q, True)[1])
