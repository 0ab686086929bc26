"""The optimised hot paths compute what the plain formulas compute."""

import numpy as np
import pytest

from tau_haptics_ros import dynamics as D
from tau_haptics_ros import kinematics as K
from tau_haptics_ros import linear as L
from tau_haptics_ros.sim.device import VirtualDevice, WrenchProfile


def _plain_rk4(mech, q, v, tau, wrench, dt):
    """Textbook RK4 on forward_dynamics: the Simulator before it worked in buffers."""
    def f(q, v):
        return v, D.forward_dynamics(mech, q, v, tau, wrench)
    k1q, k1v = f(q, v)
    k2q, k2v = f(q + 0.5 * dt * k1q, v + 0.5 * dt * k1v)
    k3q, k3v = f(q + 0.5 * dt * k2q, v + 0.5 * dt * k2v)
    k4q, k4v = f(q + dt * k3q, v + dt * k3v)
    return (q + dt / 6.0 * (k1q + 2 * k2q + 2 * k3q + k4q),
            v + dt / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v))


def test_device_matches_plain_rk4(tau):
    """The device's trajectory under torques and a push equals textbook RK4 to 1e-12."""
    profile = WrenchProfile([0.01, 0.03], [[1.0, -2.0, 5.0, 0.05, 0.0, -0.1], [0.0] * 6])
    device = VirtualDevice(tau, 1e-3, 4, profile=profile)
    rng = np.random.default_rng(7)
    q, v = tau.q_home.copy(), np.zeros(tau.nv)
    lim = tau.torque_limits
    kept = []
    for k in range(40):
        command = rng.uniform(-3.0, 3.0, 6)  # beyond the 2 N m limits: saturation too
        w = profile(k * 1e-3)
        applied = device.advance(command)
        tau_sat = np.clip(command, -lim, lim)
        assert np.array_equal(applied, tau_sat)
        for _ in range(4):
            q, v = _plain_rk4(tau, q, v, tau_sat, w if np.any(w) else None, 2.5e-4)
        assert np.abs(device.q - q).max() < 1e-12
        assert np.abs(device.v - v).max() < 1e-12 * max(1.0, np.abs(v).max())
        kept.append(device.q)
    # states handed out earlier are not overwritten by later steps
    assert not np.array_equal(kept[0], kept[-1])
    assert np.abs(K.closure_residual(tau, device.q)).max() < 1e-6


def test_simulator_state_setters_copy(tau):
    sim = D.Simulator(tau)
    q_before = sim.q
    sim.q = tau.q_home + 0.01
    assert np.array_equal(q_before, tau.q_home)
    assert np.array_equal(sim.q, tau.q_home + 0.01)


def test_cross_is_numpy_cross():
    """linear._cross gives numpy.cross's results exactly, broadcasting included."""
    rng = np.random.default_rng(3)
    a, b = rng.normal(size=(5, 1, 3)), rng.normal(size=(1, 5, 3))
    assert np.array_equal(L._cross(a, b), np.cross(a, b))
    assert np.array_equal(L._cross(a[:, 0], b[0, 0]), np.cross(a[:, 0], b[0, 0]))


def test_analytic_linearization_with_one_closure_jacobian(tau):
    """S from the one closure Jacobian is the tangent basis; A, B agree with fd as before."""
    q = K.inverse_kinematics(tau, [0.01, -0.02, 0.015, 0.05, -0.1, 0.08])
    jc = K.closure_jacobian(tau, q)
    assert np.array_equal(K.tangent_basis(tau, q, closure_jacobian=jc), K.tangent_basis(tau, q))
    model = L.linearize(tau, q, check=True)
    assert model.info['fd_vs_analytic_rel_err'] < 1e-5


def test_point_closure_residual_is_the_general_one(tau):
    """The fast residual of point closures equals the general closure terms exactly."""
    q = K.inverse_kinematics(tau, [0.01, -0.02, 0.015, 0.05, -0.1, 0.08]) + 1e-3
    assert np.array_equal(K.closure_residual(tau, q), K._closure_terms(tau, q, False)[0])
    assert np.abs(K.closure_residual(tau, q)).max() > 1e-6  # off the manifold: not trivial


def test_pid_follows_a_setpoint_reset_in_place(tau):
    """The PID's cached weighted set-points follow reset(), even with the same array."""
    from tau_haptics_ros.control.config import build_controller, load_params
    from tau_haptics_ros.resources import config_path
    pid = build_controller(load_params(config_path('pid.yaml')), L.linearize(tau))
    target = tau.q_home[tau.actuated_idx].copy()
    pid.reset(target)
    first = pid.step(target, np.zeros(6), 0.0)
    target += 0.01
    pid.reset(target)
    fresh = build_controller(load_params(config_path('pid.yaml')), L.linearize(tau))
    fresh.reset(target.copy())
    assert np.array_equal(pid.step(target - 0.01, np.zeros(6), 0.0),
                          fresh.step(target - 0.01, np.zeros(6), 0.0))
    assert not np.array_equal(first, fresh.step(target - 0.01, np.zeros(6), 0.0))


_AWKWARD = [[], [0.0], [-0.0, 0.0], [1.0, -3.0, 2.0], [-3.0, 3.0, 1.0],
            [np.nan, 1.0], [1.0, np.nan], [np.inf, -1.0], [-np.inf, 2.0],
            [np.nan, np.inf], [1e308, 1e308, -1.0], [-1e308, -1e308], [5e-324, -5e-324]]


def test_short_vector_reductions_answer_as_numpy():
    """vectors.py's Python-float answers equal numpy's, NaN, infinity and overflow included."""
    from tau_haptics_ros import vectors as V
    rng = np.random.default_rng(3)
    cases = [np.array(c, dtype=float) for c in _AWKWARD] + \
        [rng.normal(size=n) * 10.0 ** rng.integers(-300, 300) for n in (1, 6, 12) * 20]
    for x in cases:
        expected_max = np.abs(x).max(initial=0.0)
        got = V.abs_max(x)
        assert type(got) is float
        assert got == expected_max or (np.isnan(got) and np.isnan(expected_max)), x
        with np.errstate(over='ignore'):      # (the overflowing sums are the point)
            assert V.finite_sum(x) == bool(np.isfinite(np.sum(x))), x
        assert V.any_nonzero(x) == bool(x.any()), x
        for mask in (x > 0.0, x <= 1.0, x == x):
            assert V.all_true(mask) == bool(mask.all()), x
            assert V.any_nonzero(mask) == bool(mask.any()), x


@pytest.mark.parametrize('native', [True, False])
def test_the_loss_detector_names_the_first_of_equal_deviations(native, monkeypatch):
    """Of two joints equally far from their set-points, the first is named, as argmax does.

    The deviation in C++ (_laws.deviation) and in Python floats: numpy's largest deviation and
    its joint, on random vectors too.
    """
    from tau_haptics_ros.control import watch
    if not native:
        monkeypatch.setattr(watch, '_native_deviation', None)
    elif watch._native_deviation is None:
        pytest.skip('tau_haptics_ros._laws is not built')
    names = [f'j{i}' for i in range(6)]
    detector = watch.LossDetector(watch.LossLimits(), names)
    limit = detector.limits
    q = np.zeros(6)
    q[[2, 4]] = 2.0 * limit.deviation_rad
    reasons = [detector.update(0.001 * k, q, np.zeros(6), np.zeros(6, dtype=bool))
               for k in range(int(limit.deviation_time_s / 0.001) + 3)]
    lost = [r for r in reasons if r is not None]
    assert lost and lost[0].startswith('wall lost: j2 0.002 rad')
    rng = np.random.default_rng(1)
    for k in range(500):
        a, b = rng.normal(size=6), rng.normal(size=6)
        if k % 2:                            # ties (whole numbers: exact differences)
            a, b = rng.integers(-3, 4, 6).astype(float), rng.integers(-1, 2, 6).astype(float)
        top, worst = watch._deviation(a, b)
        assert top == np.abs(a - b).max() and worst == int(np.abs(a - b).argmax())


@pytest.mark.subprocess
def test_tau_haptics_native_0_runs_every_python_path():
    """TAU_HAPTICS_NATIVE=0: no compiled function is handed out and the simulator is Python's.

    What `make test`'s second pass of the offline tests relies on to test the Python paths
    with the modules built.
    """
    import json
    import os
    import subprocess
    import sys
    probe = ('import json\n'
             'from tau_haptics_ros import native\n'
             'from tau_haptics_ros.control import loop, pid, watch\n'
             'from tau_haptics_ros.sim import sensing\n'
             'from tau_haptics_ros.dynamics import Simulator\n'
             'from tau_haptics_ros.mechanism import Mechanism\n'
             'from tau_haptics_ros.resources import urdf_path\n'
             'from tau_haptics_ros import kinematics\n'
             'mech = Mechanism.from_urdf(urdf_path())\n'
             'handles = [pid._native_law, loop._state_within, watch._native_deviation,\n'
             '           sensing._native_dac, sensing._native_encode,\n'
             '           kinematics.native_closures(mech)]\n'
             'print(json.dumps({"handles": [h is not None for h in handles],\n'
             '                  "available": native.available()[0],\n'
             '                  "engine": Simulator(mech).engine}))\n')
    out = {}
    for value in ('0', '1'):
        env = {**os.environ, 'TAU_HAPTICS_NATIVE': value}
        done = subprocess.run([sys.executable, '-c', probe], env=env, capture_output=True,
                              text=True, timeout=120, check=True)
        out[value] = json.loads(done.stdout)
    assert out['0'] == {'handles': [False] * 6, 'available': False, 'engine': 'python'}
    from tau_haptics_ros import native
    if native.available()[0]:            # built: the same probe without the switch uses it
        assert out['1'] == {'handles': [True] * 6, 'available': True, 'engine': 'native'}
