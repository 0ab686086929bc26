"""Linearisation: analytic vs finite differences, similarity transform, ZOH, responses.

Also a pendulum, whose linearisation is written by hand.
"""

import numpy as np
import pytest
import scipy.linalg

from tau_haptics_ros import kinematics as K
from tau_haptics_ros import linear as L
from tau_haptics_ros.mechanism import Mechanism

OFF_HOME = [0.02, -0.015, 0.01, 0.1, -0.08, 0.05]


@pytest.fixture
def home_model(tau):
    return L.linearize(tau, check=True)


def test_analytic_matches_finite_differences(tau, home_model):
    assert home_model.info['fd_vs_analytic_rel_err'] < 1e-5
    off = L.linearize(tau, OFF_HOME, check=True)
    assert off.info['fd_vs_analytic_rel_err'] < 1e-5
    assert L.relative_difference(off.A, home_model.A) > 1e-3  # the point matters


def test_model_shape_and_operating_point(tau, home_model):
    assert home_model.A.shape == (12, 12) and home_model.B.shape == (12, 6)
    assert np.array_equal(np.asarray(home_model.sys.C), np.eye(12))
    assert np.array_equal(np.asarray(home_model.sys.D), np.zeros((12, 6)))
    assert home_model.joint_names == tau.actuated_joints
    assert np.abs(home_model.pose).max() < 1e-9
    assert home_model.controllable_rank() == 12


def test_similarity_round_trip(home_model):
    rng = np.random.default_rng(7)
    t = rng.normal(size=(12, 12)) + 3 * np.eye(12)
    t_inv = np.linalg.inv(t)
    # a state x_s = T^-1 x, as a linearisation tool might pick it: y = x = T x_s
    a_s, b_s, c_s = t_inv @ home_model.A @ t, t_inv @ home_model.B, t
    a, b, c = L.to_joint_coordinates(a_s, b_s, c_s)
    assert np.abs(a - home_model.A).max() < 1e-9 * np.abs(home_model.A).max()
    assert np.abs(b - home_model.B).max() < 1e-9 * np.abs(home_model.B).max()
    assert np.array_equal(c, np.eye(12))


def test_similarity_rejects_bad_input(home_model):
    with pytest.raises(ValueError, match='C: must be invertible'):
        L.to_joint_coordinates(home_model.A, home_model.B, np.zeros((12, 12)))
    with pytest.raises(ValueError, match=r'A: expected a square matrix.*\(12, 6\)'):
        L.to_joint_coordinates(home_model.B, home_model.B, np.eye(12))


def test_zoh_discretisation(home_model):
    period = 1e-3
    disc = L.discretize(home_model, period)
    n, m = home_model.B.shape
    blk = np.zeros((n + m, n + m))
    blk[:n, :n], blk[:n, n:] = home_model.A, home_model.B
    e = scipy.linalg.expm(blk * period)
    assert np.abs(np.asarray(disc.A) - e[:n, :n]).max() < 1e-12
    assert np.abs(np.asarray(disc.B) - e[:n, n:]).max() < 1e-12
    assert disc.dt == period
    with pytest.raises(ValueError, match='period'):
        L.discretize(home_model, 0.0)


@pytest.mark.parametrize('case', ['perturbation', 'torque_step'])
def test_linear_matches_nonlinear(tau, home_model, case):
    x0, u = np.zeros(12), np.zeros(6)
    if case == 'perturbation':
        x0[:6] = 1e-4 * np.array([1, -1, 1, 1, -1, 1])
    else:
        u[:] = 1e-3 * np.array([1, -1, 0.5, 1, -0.5, 1])
    _, xl = L.simulate_linear(home_model, x0, u, 0.1, 1e-3)
    _, xn = L.simulate_nonlinear(tau, home_model, x0, u, 0.1, 1e-3)
    amp = np.abs(xl[:, :6]).max()
    assert amp > 1e-5
    assert np.abs(xl[:, :6] - xn[:, :6]).max() < 0.01 * amp


def test_unreachable_operating_point(tau):
    with pytest.raises(L.LinearizationError, match='unreachable'):
        L.linearize(tau, [0.3, 0, 0, 0, 0, 0])
    with pytest.raises(L.LinearizationError, match='expected a TCP pose of 6 numbers'):
        L.linearize(tau, [0.0, 0.0])


def test_pendulum_by_hand():
    pend = Mechanism.from_urdf(pytest.importorskip('pathlib').Path(__file__).parent
                               / 'urdf' / 'pendulum.urdf')
    m, l, i_c, d, g = 0.5, 0.2, 0.004, 0.01, 9.81
    inertia = i_c + m * l ** 2 + 2e-6 * 10 ** 2
    for q0, stiffness in ((0.0, m * g * l), (0.3, m * g * l * np.cos(0.3))):
        model = L.linearize(pend, np.array([q0]), check=True)
        expected_a = np.array([[0.0, 1.0], [-stiffness / inertia, -d / inertia]])
        assert np.abs(model.A - expected_a).max() < 1e-9
        assert np.abs(model.B - [[0.0], [1.0 / inertia]]).max() < 1e-9
        assert model.tau0[0] == pytest.approx(m * g * l * np.sin(q0), rel=1e-12)
        assert model.info['fd_vs_analytic_rel_err'] < 1e-6
        # the TCP Jacobian of a one-joint tree is 6 x 1 (the bindings give a vector of 6):
        # its translation part is the TCP position's derivative, by central differences
        h = 1e-6
        fd = (K.tcp_pose(pend, np.array([q0 + h]))[:3]
              - K.tcp_pose(pend, np.array([q0 - h]))[:3]) / (2 * h)
        assert model.tcp_jacobian.shape == (6, 1)
        assert np.abs(model.tcp_jacobian[:3, 0] - fd).max() < 1e-8


def test_fourbar_analytic_matches_fd(fourbar_path):
    fb = Mechanism.from_urdf(fourbar_path)
    fb.model.gravity.linear[:] = [0.0, -9.81, 0.0]  # in its plane, so gravity stiffens it
    model = L.linearize(fb, fb.q_home, check=True)
    assert model.info['fd_vs_analytic_rel_err'] < 1e-5
    assert abs(model.A[1, 0]) > 1.0


def test_poles_are_the_eigenvalues_sorted(home_model):
    poles = home_model.poles()
    assert np.allclose(np.sort_complex(poles), np.sort_complex(np.linalg.eigvals(home_model.A)))
    assert np.all(np.diff(poles.real) >= 0)                 # by real part
    assert poles.real.max() > 5.0 and poles.real.min() < -5.0   # it falls without control


def test_controllable_rank_sees_modes_decades_apart():
    """Six modes at 1e4..6e4 1/s: A^k B spans 20 decades, each column is scaled by itself."""
    import control
    a = np.diag(-1e4 * np.arange(1.0, 7.0))
    model = L.LinearModel(control.ss(a, np.ones((6, 1)), np.eye(6), np.zeros((6, 1))),
                          ['j'], np.zeros(1), np.zeros(1), np.zeros(1), np.zeros(6))
    assert model.controllable_rank() == 6
    half = L.LinearModel(control.ss(a, np.r_[np.ones(3), np.zeros(3)][:, None], np.eye(6),
                                    np.zeros((6, 1))), ['j'], np.zeros(1), np.zeros(1),
                         np.zeros(1), np.zeros(6))
    assert half.controllable_rank() == 3                     # three modes the input misses


def test_change_of_state_refuses_mismatched_shapes(home_model):
    a, b = home_model.A, home_model.B
    with pytest.raises(ValueError) as err:
        L.to_joint_coordinates(a, b, np.eye(11))
    assert str(err.value) == 'C: expected a square matrix of shape (12, 12), got shape (11, 11)'
    with pytest.raises(ValueError) as err:
        L.to_joint_coordinates(a, b[:11], np.eye(12))
    assert str(err.value) == 'B: expected shape (12, m), got (11, 6)'
    with pytest.raises(ValueError) as err:
        L.to_joint_coordinates(a, b[:, 0], np.eye(12))
    assert str(err.value) == 'B: expected shape (12, m), got (12,)'
    with pytest.raises(ValueError) as err:
        L.to_joint_coordinates(b, b, np.eye(12))
    assert str(err.value) == 'A: expected a square matrix of shape (n, n), got shape (12, 6)'
    _, _, c = L.to_joint_coordinates(np.eye(3), np.ones((3, 1)), 2 * np.eye(3))
    assert np.array_equal(c, np.eye(3))


def test_linearize_methods_and_what_it_records(tau):
    """The default computes the analytic model only; fd gives the same; check compares."""
    plain = L.linearize(tau)
    assert set(plain.info) == {'method', 'seconds_analytic'} and plain.info['method'] == 'analytic'
    assert 0 < plain.info['seconds_analytic'] < 60
    assert np.array_equal(plain.q0, tau.q_home[tau.actuated_idx])
    assert np.array_equal(plain.q_full, tau.q_home)
    fd = L.linearize(tau, method='fd')
    assert set(fd.info) == {'method', 'seconds_fd'} and 0 < fd.info['seconds_fd'] < 60
    assert L.relative_difference(fd.A, plain.A) < 1e-5
    assert L.relative_difference(fd.B, plain.B) < 1e-5
    checked = L.linearize(tau, method='fd', check=True)
    assert set(checked.info) == {'method', 'seconds_fd', 'seconds_analytic',
                                 'fd_vs_analytic_rel_err'}
    assert np.array_equal(checked.A, fd.A)                  # the method asked for is returned
    with pytest.raises(ValueError) as err:
        L.linearize(tau, method='magic')
    assert str(err.value) == "method: expected 'auto', 'analytic' or 'fd', got 'magic'"
    # the operating point as every joint's position (off home)
    q = tau.q_home.copy()
    q[tau.actuated_idx] += 0.01
    at_q = L.linearize(tau, q)
    assert np.allclose(at_q.q0, tau.q_home[tau.actuated_idx] + 0.01, atol=1e-15)


def test_relative_difference_of_known_matrices():
    assert L.relative_difference([[1.0, 2.0]], [[1.0, 4.0]]) == 0.5
    assert L.relative_difference([[4.0, 2.0]], [[1.0, 2.0]]) == 0.75
    assert L.relative_difference(np.zeros((2, 2)), np.zeros((2, 2))) == 0.0
    assert np.isnan(L.relative_difference([[np.nan]], [[1.0]]))


def test_a_weld_closure_needs_finite_differences(fourbar_path, fourbar6d_path):
    """The analytic linearisation handles point closures; a 6-D one is refused, by name.

    The default method, ``auto``, takes finite differences for it, and says so.
    """
    weld = Mechanism.from_urdf(fourbar6d_path)
    with pytest.raises(L.LinearizationError) as err:
        L.linearize(weld, method='analytic')
    assert str(err.value) == ("analytic linearization supports 3-D (point) closures only; this "
                              "mechanism has ['coupler_rocker'] as 6-D: use method=\"fd\"")
    # by finite differences it is the point-closed four-bar's model
    fd = L.linearize(weld, method='fd')
    point = L.linearize(Mechanism.from_urdf(fourbar_path))
    assert point.info['method'] == 'analytic'
    assert L.relative_difference(fd.A, point.A) < 1e-3
    assert L.relative_difference(fd.B, point.B) < 1e-3
    auto = L.linearize(weld, check=True)
    assert auto.info['method'] == 'fd' and auto.info['fd_vs_analytic_rel_err'] is None
    assert np.array_equal(auto.A, fd.A) and np.array_equal(auto.B, fd.B)


def test_responses_report_time_and_velocity_off_home(tau):
    """Linear and nonlinear responses at an operating point off home, velocities too."""
    model = L.linearize(tau, OFF_HOME)
    x0 = np.zeros(12)
    x0[:6] = 1e-4 * np.array([1, -1, 1, 1, -1, 1])
    x0[6:] = 2e-3 * np.array([1, 1, -1, 0, 1, -1])          # moving at the start
    u = np.zeros(6)
    t_lin, xl = L.simulate_linear(model, x0, u, 0.02, 2e-3)
    t_non, xn = L.simulate_nonlinear(tau, model, x0, u, 0.02, 2e-3)
    assert np.allclose(t_lin, np.arange(11) * 2e-3) and np.allclose(t_non, t_lin)
    assert np.array_equal(xn[0], x0) and np.array_equal(xl[0], x0)
    amp = np.abs(xl).max(axis=0)
    assert np.all(np.abs(xl - xn).max(axis=0)[:6] < 0.01 * amp[:6].max())
    assert np.all(np.abs(xl - xn).max(axis=0)[6:] < 0.01 * amp[6:].max())
    # beyond the motors' limit: the model check does not saturate (it checks the model)
    big = np.array([2.5, 0.0, 0.0, 0.0, 0.0, 0.0])
    _, xl = L.simulate_linear(model, np.zeros(12), big, 0.005, 1e-3)
    _, xn = L.simulate_nonlinear(tau, model, np.zeros(12), big, 0.005, 1e-3)
    assert np.abs(xl[:, :6] - xn[:, :6]).max() < 0.01 * np.abs(xl[:, :6]).max()


def test_analytic_ab_computes_its_own_basis(tau, home_model):
    a, b = L.analytic_ab(tau, tau.q_home, home_model.tau0)
    assert np.array_equal(a, home_model.A) and np.array_equal(b, home_model.B)
    assert np.abs(home_model.pose - K.tcp_pose(tau, tau.q_home)).max() == 0.0


def test_relative_difference_of_small_matrices():
    """Relative to the larger entry, however small (no floor at 1)."""
    assert L.relative_difference([[1e-3]], [[2e-3]]) == 0.5


def test_controllable_rank_scales_tiny_columns_up():
    """B of 1e-20: every column, small or huge, is scaled to unit norm before the rank."""
    import control
    a = np.diag(-1e4 * np.arange(1.0, 7.0))
    model = L.LinearModel(control.ss(a, 1e-20 * np.ones((6, 1)), np.eye(6), np.zeros((6, 1))),
                          ['j'], np.zeros(1), np.zeros(1), np.zeros(1), np.zeros(6))
    assert model.controllable_rank() == 6
