"""Constrained dynamics: equilibrium torques, energy conservation, closure drift."""

import numpy as np
import pytest
import pinocchio as pin

from tau_haptics_ros import dynamics as D
from tau_haptics_ros import kinematics as K
from tau_haptics_ros.mechanism import Mechanism
from tau_haptics_ros.resources import urdf_path


def test_equilibrium_torque_is_virtual_work(tau):
    """tau_a = dV/dq_a - J^T w, checked by finite differences of the potential and the pose."""
    q0 = K.inverse_kinematics(tau, [0.01, -0.02, 0.015, 0.05, -0.1, 0.08])
    wrench = np.array([1.0, -2.0, 5.0, 0.05, 0.02, -0.1])
    tau_eq = D.equilibrium_torque(tau, q0, wrench)
    qa0 = q0[tau.actuated_idx]
    h = 1e-6
    fd = np.zeros(6)
    for i in range(6):
        q_p = K.solve_closure(tau, qa0 + h * np.eye(6)[i], q0)
        q_m = K.solve_closure(tau, qa0 - h * np.eye(6)[i], q0)
        dv = (D.potential_energy(tau, q_p) - D.potential_energy(tau, q_m)) / (2 * h)
        pin.forwardKinematics(tau.model, tau.data, q_p)
        m_p = pin.updateFramePlacement(tau.model, tau.data, tau.tcp_frame).copy()
        pin.forwardKinematics(tau.model, tau.data, q_m)
        m_m = pin.updateFramePlacement(tau.model, tau.data, tau.tcp_frame).copy()
        dx = np.concatenate([m_p.translation - m_m.translation,
                             pin.log3(m_p.rotation @ m_m.rotation.T)]) / (2 * h)
        fd[i] = dv - wrench @ dx
    assert np.abs(tau_eq - fd).max() < 1e-7 * max(1.0, np.abs(fd).max())
    # and the mechanism really stays at rest under it
    acc = D.forward_dynamics(tau, q0, np.zeros(tau.nv), tau_eq, wrench)
    assert np.abs(acc).max() < 1e-7


def _tcp_placement(mech, q):
    pin.forwardKinematics(mech.model, mech.data, q)
    return pin.updateFramePlacement(mech.model, mech.data, mech.tcp_frame).copy()


@pytest.mark.parametrize('axis', range(6))
def test_a_push_moves_the_tcp_the_way_it_pushes(tau, axis):
    """Held against gravity and pushed from rest, the handle moves along the push.

    For a short time the displacement is C w t^2 / 2 with C = J M_r^-1 J^T positive
    definite (the operational-space compliance): the push does positive work and the pushed
    coordinate grows; and since |C_ij| <= sqrt(C_ii C_jj), no coordinate of the same kind
    moves more than sqrt(C_jj / C_ii) times as much (about 2 here: TAU's inertia at the TCP
    spans 3.1-12.2 kg), so the pushed one is at least a fifth of the largest. The motion is
    read from the TCP's placement (forward kinematics), the push enters through the TCP
    Jacobian: a Jacobian with a wrong sign or a swapped row shows here.
    """
    hold = D.equilibrium_torque(tau, tau.q_home)
    wrench = np.zeros(6)
    wrench[axis] = 5.0 if axis < 3 else 0.25            # N, or N m
    sim = D.Simulator(tau, dt=1e-3)
    sim.advance(hold, wrench, steps=20)                 # 20 ms
    start, end = _tcp_placement(tau, tau.q_home), _tcp_placement(tau, sim.q)
    dx = np.concatenate([end.translation - start.translation,
                         pin.log3(end.rotation @ start.rotation.T)])
    assert wrench @ dx > 0 and dx[axis] > 0, dx
    assert abs(dx[axis]) > 0.2 * np.abs(dx[(axis // 3) * 3:(axis // 3) * 3 + 3]).max()


def _energy_run(mech, q0, v0, duration=0.5, dt=2.5e-4):
    sim = D.Simulator(mech, dt=dt, q0=q0, v0=v0, torque_limits=False)
    e0 = D.kinetic_energy(mech, q0, v0)
    drift, residual = 0.0, 0.0
    zero = np.zeros(len(mech.actuated_idx))
    for _ in range(int(round(duration / dt))):
        q, v = sim.step(zero)
        assert np.all(np.isfinite(q)) and np.all(np.isfinite(v))
        drift = max(drift, abs(D.kinetic_energy(mech, q, v) - e0) / e0)
        residual = max(residual, np.abs(K.closure_residual(mech, q)).max())
    return drift, residual, sim


def test_energy_is_conserved_without_gravity_and_damping():
    """RK4, dt = 0.25 ms, 0.5 s: kinetic energy constant to 1e-5, closures kept to 1e-6."""
    mech = Mechanism.from_urdf(urdf_path(), gravity=False)
    mech.model.damping[:] = 0.0
    s = K.tangent_basis(mech, mech.q_home)
    v0 = s @ np.array([0.8, -0.5, 0.6, 0.4, -0.7, 0.5])  # rad/s, on the manifold
    drift, residual, sim = _energy_run(mech, mech.q_home, v0)
    assert drift < 1e-5, drift
    assert residual < 1e-6, residual
    assert np.abs(sim.q - mech.q_home).max() > 0.05  # it really moved


def test_damping_dissipates(tau):
    mech = Mechanism.from_urdf(urdf_path(), gravity=False)
    s = K.tangent_basis(mech, mech.q_home)
    v0 = s @ np.full(6, 0.5)
    sim = D.Simulator(mech, q0=mech.q_home, v0=v0)
    e0 = D.kinetic_energy(mech, mech.q_home, v0)
    sim.run(0.1, np.zeros(6))
    assert D.kinetic_energy(mech, sim.q, sim.v) < e0


def test_fourbar_simulates_through_the_same_code(fourbar_path):
    fb = Mechanism.from_urdf(fourbar_path, gravity=False)
    fb.model.damping[:] = 0.0
    v0 = K.tangent_basis(fb, fb.q_home) @ np.array([3.0])
    drift, residual, sim = _energy_run(fb, fb.q_home, v0)
    assert drift < 1e-5 and residual < 1e-6
    assert abs(sim.q[fb.actuated_idx][0] - fb.q_home[fb.actuated_idx][0]) > 0.5


def test_reduced_mass_matrix_is_symmetric_positive(tau):
    m = D.reduced_mass_matrix(tau, tau.q_home)
    assert np.allclose(m, m.T)
    assert np.linalg.eigvalsh(m).min() > 0


@pytest.mark.parametrize('kind', ['lqr', 'pid'])
def test_shipped_integration_rate_matches_the_finer_one(tau, kind):
    """One RK4 step per control period (shipped) gives the paper's experiment of four."""
    from tau_haptics_ros.sim import scenario
    from tau_haptics_ros.sim.device import REFERENCE_SUBSTEPS, SUBSTEPS
    shipped, _ = scenario.run_experiment(tau, kind, substeps=SUBSTEPS)
    finer, _ = scenario.run_experiment(tau, kind, substeps=REFERENCE_SUBSTEPS)
    deviation = np.abs(finer['q'] - finer['q'][0]).max()
    assert deviation > 1e-5                          # the push moved the joints ...
    assert np.abs(shipped['q'] - finer['q']).max() < 1e-12   # ... the same way
    assert np.abs(shipped['tau'] - finer['tau']).max() < 1e-9
    assert shipped['closure_residual'] < 1e-9


def test_reduced_mass_matrix_is_the_kinetic_energy(tau):
    """0.5 qd_a^T (S^T M S) qd_a is the kinetic energy of the motion qd = S qd_a."""
    rng = np.random.default_rng(7)
    q = K.inverse_kinematics(tau, [0.01, 0.0, -0.01, 0.05, 0.0, -0.05])
    s = K.tangent_basis(tau, q)
    m_r = D.reduced_mass_matrix(tau, q)
    assert np.array_equal(m_r, D.reduced_mass_matrix(tau, q, basis=s))
    for _ in range(3):
        qd_a = rng.normal(size=6)
        energy = D.kinetic_energy(tau, q, s @ qd_a)
        assert 0.5 * qd_a @ m_r @ qd_a == pytest.approx(energy, rel=1e-12)


def test_simulator_clock_steps_and_inputs(tau):
    """The clock counts the steps; step, advance and run apply the same inputs alike."""
    hold = D.equilibrium_torque(tau, tau.q_home)
    push = [0, 0, 5, 0, 0, 0]                               # integers, as a user writes them
    one, many, timed = (D.Simulator(tau, dt=1e-3) for _ in range(3))
    for _ in range(4):
        one.step(hold, push)
    many.advance(hold, push, steps=4)
    assert timed.run(0.004, hold, push) == 4
    for sim in (one, many, timed):
        assert sim.t == pytest.approx(0.004, abs=1e-15)
    assert np.array_equal(one.q, many.q) and np.array_equal(many.q, timed.q)
    assert np.abs(many.q - tau.q_home).max() > 1e-6        # the push moved it
    single = D.Simulator(tau, dt=1e-3)
    single.advance(hold, push)                              # one step by default
    assert single.t == pytest.approx(1e-3, abs=1e-15)
    # a zero wrench is no wrench
    still, none = D.Simulator(tau, dt=1e-3), D.Simulator(tau, dt=1e-3)
    still.advance(hold, [0] * 6, steps=3)
    none.advance(hold, None, steps=3)
    assert np.array_equal(still.q, none.q) and np.array_equal(still.v, none.v)
    for dt in (0.0, -1e-3):
        with pytest.raises(ValueError, match=rf'^dt: expected a positive step in s, got {dt}$'):
            D.Simulator(tau, dt=dt)


def test_dynamics_take_plain_integer_lists(tau, fourbar_path):
    """array_like inputs as integer lists give what their float values give."""
    fb = Mechanism.from_urdf(fourbar_path)
    q = K.solve_closure(fb, [1])
    v = np.zeros(fb.nv)
    assert np.array_equal(D.generalized_forces(fb, q, [0] * 3, [1], [0, 0, 1, 0, 0, 0]),
                          D.generalized_forces(fb, q, v, [1.0], [0.0, 0.0, 1.0, 0.0, 0.0, 0.0]))
    assert np.array_equal(D.forward_dynamics(fb, q, [0, 0, 0], [1]),
                          D.forward_dynamics(fb, q, v, [1.0]))
    zero = [0] * tau.nv
    assert np.array_equal(D.equilibrium_torque(tau, tau.q_home, [0, 0, 5, 0, 0, 0]),
                          D.equilibrium_torque(tau, tau.q_home, [0.0, 0.0, 5.0, 0, 0, 0]))
    assert D.kinetic_energy(tau, tau.q_home, zero) == 0.0
    assert D.potential_energy(tau, [0] * tau.nv) == D.potential_energy(tau, np.zeros(tau.nv))
    assert np.array_equal(D.reduced_mass_matrix(fb, [1, 0, 1]),
                          D.reduced_mass_matrix(fb, [1.0, 0.0, 1.0]))
    sim = D.Simulator(fb, dt=1e-3, q0=[1, 0, 1], v0=[0, 0, 0])
    assert sim.q.dtype == float and sim.v.dtype == float
    assert np.array_equal(sim.applied_torque([3]), [1.0])  # the crank's 1 N m limit
