"""The impedance wall (control/impedance.py) and its comparison (studies/compare.py).

The law against a hand computation on TAU (direction, free side, no pulling, the Jacobian
transpose against a finite difference of the TCP position), its parameters' validation,
the sampled-data bound of Colgate and Schenkel on a one-joint slider (test/urdf/slider.urdf:
1 kg, b = 5 N s/m, T = 1 ms), and a small comparison on TAU.
"""

import json
import os

import numpy as np
import pytest

from tau_haptics_ros import dynamics, kinematics
from tau_haptics_ros.cli import main
from tau_haptics_ros.control.base import ControllerError
from tau_haptics_ros.control.config import (DEFAULTS, DESCRIPTIONS, build_controller,
                                            load_params, validate_params)
from tau_haptics_ros.control.impedance import (ImpedanceController, ImpedanceGains,
                                               wall_of_pose)
from tau_haptics_ros.mechanism import Mechanism
from tau_haptics_ros.resources import config_path, urdf_path
from tau_haptics_ros.studies import compare

HERE = os.path.dirname(__file__)
SLIDER = os.path.join(HERE, 'urdf', 'slider.urdf')
K_WALL, B_WALL = 800.0, 3.0


@pytest.fixture(scope='module')
def tau():
    """TAU, from the installed URDF."""
    return Mechanism.from_urdf(urdf_path())


@pytest.fixture(scope='module')
def slider():
    """Load the one-joint slider: 1 kg along world x, b = 5 N s/m, the TCP's z axis along x."""
    return Mechanism.from_urdf(SLIDER)


def _wall(mech, stiffness=K_WALL, damping=B_WALL):
    params = compare.impedance_params(mech, stiffness, damping)
    return compare.impedance_controller(mech, params, mech.q_home)


def _finite_difference_jacobian(mech, q_full, h=1e-6):
    """Return d p_tcp / d q_a (3 x n) by central differences of the closure-solved TCP."""
    q_a = q_full[mech.actuated_idx]
    columns = []
    for i in range(len(q_a)):
        step = h * np.eye(len(q_a))[i]
        up = kinematics.forward_kinematics(mech, q_a + step, q_full)[0][:3]
        down = kinematics.forward_kinematics(mech, q_a - step, q_full)[0][:3]
        columns.append((up - down) / (2 * h))
    return np.array(columns).T


def test_wall_is_the_setpoint_pose(tau):
    """The wall passes through the set-point's TCP with its z axis as the outward normal."""
    controller = _wall(tau)
    assert np.allclose(controller.wall_point, tau.tcp_home[:3], atol=1e-12)
    assert np.allclose(controller.normal, [0.0, 0.0, 1.0], atol=1e-12)
    point, normal = wall_of_pose([0.01, 0.0, 0.0, np.pi / 2, 0.0, 0.0])
    assert np.allclose(point, [0.01, 0, 0]) and np.allclose(normal, [0.0, -1.0, 0.0])


def test_law_inside_the_wall_against_a_hand_computation(tau):
    """2 mm in, moving in at 10 mm/s: f = K d + B d', tau = g + J^T f n (J by differences)."""
    controller = _wall(tau)
    depth, rate = 0.002, 0.01
    q_full = kinematics.inverse_kinematics(tau, [0.0, 0.0, -depth, 0.0, 0.0, 0.0])
    q_a = q_full[tau.actuated_idx]
    jac = _finite_difference_jacobian(tau, q_full)
    full = kinematics.tcp_jacobian(tau, q_full)
    qd = np.linalg.solve(full, [0.0, 0.0, -rate, 0.0, 0.0, 0.0])   # TCP straight down
    tau_cmd = controller.step(q_a, qd, 0.0)
    assert controller.fault is None
    force = K_WALL * depth + B_WALL * rate
    assert controller.penetration == pytest.approx(depth, abs=1e-10)
    assert controller.penetration_rate == pytest.approx(rate, rel=1e-9)
    assert controller.normal_force == pytest.approx(force, rel=1e-8)
    gravity = dynamics.equilibrium_torque(tau, q_full)
    expected = gravity + jac.T @ np.array([0.0, 0.0, force])
    assert np.allclose(tau_cmd, expected, rtol=0, atol=1e-7 * np.abs(expected).max())
    # the force pushes the TCP out: its power on an outward motion is positive
    assert (tau_cmd - gravity) @ np.linalg.solve(full, [0, 0, 1.0, 0, 0, 0]) > 0


def test_law_is_zero_on_the_free_side_and_never_pulls(tau):
    """2 mm out: gravity only; 2 mm in but leaving fast (K d + B d' < 0): gravity only."""
    controller = _wall(tau)
    q_out = kinematics.inverse_kinematics(tau, [0.0, 0.0, 0.002, 0.0, 0.0, 0.0])
    q_a = q_out[tau.actuated_idx]
    assert np.allclose(controller.step(q_a, np.zeros(6), 0.0),
                       dynamics.equilibrium_torque(tau, q_out), atol=1e-12)
    assert controller.normal_force == 0.0 and controller.penetration == 0.0
    q_in = kinematics.inverse_kinematics(tau, [0.0, 0.0, -0.002, 0.0, 0.0, 0.0])
    leaving = np.linalg.solve(kinematics.tcp_jacobian(tau, q_in), [0, 0, 1.0, 0, 0, 0])
    tau_cmd = controller.step(q_in[tau.actuated_idx], leaving, 0.0)    # d' = -1 m/s
    assert K_WALL * 0.002 + B_WALL * -1.0 < 0
    assert controller.normal_force == 0.0
    assert np.allclose(tau_cmd, dynamics.equilibrium_torque(tau, q_in), atol=1e-12)


def test_a_setpoint_that_does_not_assemble_leaves_the_wall_where_it_was(tau):
    """track() is called every period of an approach: it never raises, it keeps the wall."""
    controller = _wall(tau)
    point, normal = controller.wall_point.copy(), controller.normal.copy()
    setpoint = controller.setpoint.copy()
    # 3 rad on every motor: the closures close only with a passive joint past its limit
    # (or not at all: which, an undamped solve from home decides by rounding)
    controller.track(setpoint + 3.0)
    assert 'does not assemble' in controller.fault
    assert np.array_equal(controller.wall_point, point)
    assert np.array_equal(controller.normal, normal)
    assert np.array_equal(controller.setpoint, setpoint)
    # a later set-point that assembles moves the wall, warm-started from far off
    controller.q_full = kinematics.inverse_kinematics(tau, [0.02, 0.02, -0.02, 0.15, 0.0, 0.0])
    moved = kinematics.inverse_kinematics(tau, [0.0, 0.0, 0.01, 0.0, 0.0, 0.0])
    controller.track(moved[tau.actuated_idx])
    assert np.allclose(controller.wall_point, kinematics.tcp_pose(tau, moved)[:3], atol=1e-9)
    tau_cmd = controller.step(moved[tau.actuated_idx], np.zeros(6), 0.0)
    assert controller.fault is None and np.all(np.isfinite(tau_cmd))


def test_law_saturates_and_refuses_bad_states(tau):
    """A deep penetration saturates at the torque limit; a non-finite state gets the safe one."""
    controller = _wall(tau, stiffness=1e6)
    q_in = kinematics.inverse_kinematics(tau, [0.0, 0.0, -0.01, 0.0, 0.0, 0.0])
    tau_cmd = controller.step(q_in[tau.actuated_idx], np.zeros(6), 0.0)
    assert np.abs(tau_cmd).max() == pytest.approx(2.0) and controller.saturated.any()
    safe = controller.step(np.full(6, np.nan), np.zeros(6), 0.0)
    assert controller.fault is not None and np.all(np.isfinite(safe))


def test_parameters_and_their_validation(tau):
    """The impedance group: defaults, descriptions, the file, and errors naming the value."""
    assert {'impedance.stiffness', 'impedance.damping'} <= set(DEFAULTS) == set(DESCRIPTIONS)
    params = load_params(config_path('impedance.yaml'))
    controller = build_controller(params, mech=tau)
    assert isinstance(controller, ImpedanceController) and controller.kind == 'impedance'
    assert controller.wall_gains == ImpedanceGains(params['impedance.stiffness'],
                                                   params['impedance.damping'])
    with pytest.raises(ControllerError, match=r"impedance\.stiffness: -5\.0 is outside the "
                                              r"accepted range 1\.\.1e\+07 N/m"):
        validate_params({**params, 'impedance.stiffness': -5.0})
    with pytest.raises(ControllerError, match=r"impedance\.damping: 'soft' is not a number, "
                                              r"expected 0\.\.10000 N s/m"):
        validate_params({**params, 'impedance.damping': 'soft'})
    with pytest.raises(ControllerError, match=r"controller: 'force', expected 'lqr', 'pid', "
                                              r"'impedance'"):
        validate_params({**params, 'controller': 'force'})
    with pytest.raises(ControllerError, match=r"wall_mode: 'plane' with controller "
                                              r"'impedance', expected 'point'"):
        validate_params({**params, 'wall_mode': 'plane'})
    with pytest.raises(ControllerError, match=r'impedance stiffness: expected a positive '
                                              r'stiffness in N/m, got 0'):
        ImpedanceGains(stiffness=0)
    with pytest.raises(ControllerError, match=r'impedance damping: expected a damping >= 0 '
                                              r'in N s/m, got -1'):
        ImpedanceGains(damping=-1)
    unbound = build_controller(params)
    with pytest.raises(ControllerError, match='bind'):
        unbound.reset(tau.q_home[tau.actuated_idx])
    with pytest.raises(ControllerError, match='actuates'):
        ImpedanceController(['a'], 1e-3, 1.0, mech=tau)


# -- Colgate and Schenkel's bound on the one-joint slider ------------------------------------

def _slider_stable(slider, stiffness, damping=0.0):
    record, controller = compare.impedance_run(slider, stiffness, damping, force=1.0)
    return compare.stability(record, stiffness, 1.0, torque_limit=50.0)['stable']


def test_slider_is_a_damped_mass_along_the_normal(slider):
    """The slider's contact mode is its joint: 1 kg and the URDF's 5 N s/m (simulated)."""
    b, m = compare.normal_damping(slider, slider.q_home, [1.0, 0.0, 0.0])
    assert b == pytest.approx(5.0) and m == pytest.approx(1.0)
    # the Simulator applies the damping: a push of 1 N settles at 1 / b = 0.2 m/s
    sim = dynamics.Simulator(slider, dt=1e-3)
    sim.run(2.0, np.array([1.0]))
    assert sim.v[0] == pytest.approx(0.2, rel=1e-3)


def test_stability_sweep_reproduces_the_bound_at_zero_damping(slider):
    """B = 0: the largest stable K of the sampled spring is 2 b / T, within the resolution.

    Colgate and Schenkel's passivity bound b > K T / 2 + |B| is, at B = 0, also the
    stability boundary of a mass against the wall in the large-mass limit (the ZOH's half
    period of delay is a negative damping K T / 2 at low frequency): for 1 kg at
    sqrt(K / m) T = 0.1 the exact sampled boundary is 1.0008 x 2 b / T.
    """
    bound = 2 * 5.0 / 1e-3
    assert _slider_stable(slider, 0.8 * bound)
    assert not _slider_stable(slider, 1.2 * bound)
    found = compare.max_stable_stiffness(slider, 0.0, force=1.0, resolution=0.02)
    lo, hi = found['stable_n_per_m'], found['unstable_n_per_m']
    assert hi / lo <= 1.02 + 1e-12
    assert lo <= 1.001 * bound and hi >= bound


def test_passivity_sweep_reproduces_the_bound_with_damping(slider):
    """B = 1 N s/m: the port is passive up to K = 2 (b - |B|) / T, within the resolution.

    With B the two boundaries part: the sampled damper on the backward-difference velocity
    is a negative damper near Nyquist (the passivity bound falls to 2 (b - B) / T), while a
    mass against the wall sees it as damping at its low frequency (stable up to 2 (b + B) /
    T). So passivity is measured directly: the energy the user puts in through the port
    along motions through sampled sinusoids up to 0.99 Nyquist (studies/compare.py).
    """
    b, damping, period = 5.0, 1.0, 1e-3
    bound = 2 * (b - abs(damping)) / period
    assert compare.passive_margin(slider, 0.8 * bound, damping) > 0
    assert compare.passive_margin(slider, 1.2 * bound, damping) < 0
    found = compare.max_passive_stiffness(slider, damping, resolution=0.02)
    lo, hi = found['stable_n_per_m'], found['unstable_n_per_m']
    assert hi / lo <= 1.02 + 1e-12 and lo <= bound * 1.001 <= hi * 1.001
    # the same B at zero: passive up to 2 b / T
    assert compare.passive_margin(slider, 0.99 * 2 * b / period, 0.0) > 0
    assert compare.passive_margin(slider, 1.01 * 2 * b / period, 0.0) < 0
    # stable (not passive) beyond the passivity bound: the mass's boundary is 2 (b + B) / T
    assert _slider_stable(slider, 1.2 * bound, damping)
    assert not _slider_stable(slider, 1.1 * 2 * (b + damping) / period, damping)


# -- the comparison on TAU ---------------------------------------------------------------

def test_compare_on_tau_ideal(capsys):
    """``compare --quick``: the position controllers render far stiffer than the impedance wall.

    The keys the issue lists, per method; the impedance wall's largest stable stiffness
    under TAU's sampled-data bound's order (its damping along z: b_n = 0.17 N s/m).
    """
    assert main(['compare', '--quick', '--sensing', 'ideal', '--json']) == 0
    report = json.loads(capsys.readouterr().out)
    rows = {r['method']: r for r in report['rows']}
    assert set(rows) == {'lqr', 'pid', 'impedance'}
    for r in rows.values():
        assert r['sensing'] == 'ideal'
        assert {'max_stable_stiffness_n_per_mm', 'penetration_mm', 'stiffness_n_per_mm',
                'stable'} <= set(r)
    row, lqr, pid = rows['impedance'], rows['lqr'], rows['pid']
    k = row['max_stable_stiffness_n_per_mm']
    assert row['stable'] and 0.05 < k < 5.0 and row['sweep_resolution'] == 0.1
    assert row['unstable_above_n_per_mm'] <= k * 1.1 + 1e-12
    for r in (lqr, pid):
        assert r['stable'] and r['max_stable_stiffness_n_per_mm'] is None
        assert r['stiffness_n_per_mm'] > 100 * k
        assert r['penetration_mm'] == pytest.approx(5.0 / r['stiffness_n_per_mm'])
    # the 5 N press goes in deeper than 5 N / K (the swing overshoots its rest depth)
    assert row['penetration_mm'] > 5.0 / k
    assert row['stiffness_n_per_mm'] == pytest.approx(5.0 / row['penetration_mm'])
    # the passivity bound 2 b_n / T and the linearised sampled loop's boundary (with the
    # gravity compensation's hold) agree; the sweep's short runs find the same order, above
    assert row['passivity_bound_n_per_mm'] == pytest.approx(
        2 * row['normal_damping_n_s_per_m'] / 1e-3 / 1000.0)
    assert row['linear_bound_n_per_mm'] == pytest.approx(row['passivity_bound_n_per_mm'],
                                                         rel=0.1)
    assert 0.8 < k / row['linear_bound_n_per_mm'] < 2.0


def test_held_press_rests_at_force_over_stiffness(tau):
    """Held, a 1 N press rests on the wall at 1 N / K on average over its swing."""
    k = 300.0
    record, _ = compare.impedance_run(tau, k, 0.0, force=1.0, duration=2.0)
    t, d = np.asarray(record['t']), np.asarray(record['penetration'])
    assert np.mean(d[t > 0.8]) == pytest.approx(1.0 / k, rel=0.1)


@pytest.mark.parametrize('engine', ['python', 'auto'])
def test_a_push_on_the_one_joint_slider_is_newtons_on_either_engine(slider, engine):
    """1 kg, b = 5 N s/m, 2 N along x for 0.2 s: v = F / b (1 - exp(-b t / m)), RK4-exact.

    The bindings hand a one-joint tree's 6 x 1 TCP Jacobian back as a vector of 6; the
    Python engine's push (J^T w) reshapes it (it raised in numpy's dot before).
    """
    sim = dynamics.Simulator(slider, dt=1e-3, engine=engine)
    assert engine == 'auto' or sim.engine == 'python'
    force, b = 2.0, 5.0
    for _ in range(200):
        sim.advance(np.zeros(1), [force, 0.0, 0.0, 0.0, 0.0, 0.0])
    assert abs(sim.t - 0.2) < 1e-12
    expected = force / b * (1.0 - np.exp(-b * 0.2 / 1.0))
    assert abs(float(sim.v[0]) - expected) < 1e-9 * expected
