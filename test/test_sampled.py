"""The sampled closed loop (control/sampled.py): margins, and what its spectral radius predicts.

The shipped designs' delay margins (DESIGN.md, "Facts"), the linear discrete loop simulated on
both sides of a margin (with and without the encoder's quantizer), each controller's linear
law against the law it runs, and the realistic parameter files against their targets.
"""

import numpy as np
import pytest

from tau_haptics_ros import kinematics
from tau_haptics_ros.control import ControllerError, sampled
from tau_haptics_ros.control.config import build_controller, load_params
from tau_haptics_ros.control.loop import WallLoop
from tau_haptics_ros.control.requirements import TABLE_II, disturbance_test
from tau_haptics_ros.linear import linearize
from tau_haptics_ros.resources import config_path

DELTA = sampled.ENCODER_RESOLUTION


@pytest.fixture(scope='module')
def model(tau):
    return linearize(tau)


@pytest.fixture(scope='module')
def jacobian(tau, model):
    return kinematics.tcp_jacobian(tau, model.q_full)


def _controller(name, model, **changes):
    return build_controller({**load_params(config_path(name)), **changes}, model)


def test_encoder_resolution_is_one_count_at_the_joint():
    assert sampled.ENCODER_RESOLUTION == pytest.approx(1.917e-5, rel=1e-3)
    assert sampled.ENCODER_RESOLUTION == 2 * np.pi / (4096 * 80)
    assert sampled.DISTURBANCE_LIMITS == {key: TABLE_II[key] for key in (
        'joint_deviation_rad', 'tcp_position_m', 'tcp_orientation_rad')}


def test_the_shipped_designs_margins(model):
    """DESIGN.md's facts: ideal LQR 1 sample (exact velocity), none with the driver's; PIDs 2."""
    lqr = _controller('lqr.yaml', model)
    assert sampled.spectral_radius(model, lqr, 1) < 1 < sampled.spectral_radius(model, lqr, 2)
    assert sampled.delay_margin(model, lqr) == 1
    assert sampled.spectral_radius(model, lqr, 1, 'backward_difference') > 1
    assert sampled.delay_margin(model, lqr, velocity='backward_difference') == 0
    pid = _controller('pid.yaml', model)
    assert sampled.spectral_radius(model, pid, 2) < 1 < sampled.spectral_radius(model, pid, 3)
    assert sampled.delay_margin(model, pid) == 2
    # the PIDs never read the velocity: the backward difference changes nothing
    for d in range(4):
        assert sampled.spectral_radius(model, pid, d, 'backward_difference') == pytest.approx(
            sampled.spectral_radius(model, pid, d), rel=1e-12)


def test_without_delay_the_loop_is_the_designs_closed_loop(model):
    """Delay 0, exact velocity: the ideal LQR's loop has the eigenvalues of A - B K."""
    lqr = _controller('lqr.yaml', model)
    eig = np.linalg.eigvals(lqr._aa - lqr._bb @ lqr.gain)
    assert sampled.spectral_radius(model, lqr, 0) == pytest.approx(np.abs(eig).max(), rel=1e-9)
    loop = sampled.closed_loop(model, lqr, 0)
    assert loop.matrix.shape == (18, 18)              # x (12) and the integral (6)
    assert np.allclose(np.sort_complex(np.linalg.eigvals(loop.matrix)), np.sort_complex(eig),
                       atol=1e-9)


def _growth_rate(loop, steps=2500, window=100):
    """Per-period growth of the loop state's norm, from its peaks early and late in a run.

    The peaks over ``window`` periods after 400 and at the end (peaks, not samples: the
    slowest modes are complex pairs, whose norm beats).
    """
    x = np.random.default_rng(3).normal(0.0, 1e-6, len(loop.F))
    a = loop.matrix
    norms = np.empty(steps)
    for k in range(steps):
        x = a @ x
        norms[k] = np.linalg.norm(x)
    early, late = norms[400:400 + window].max(), norms[-window:].max()
    return (late / early) ** (1.0 / (steps - window - 400)), norms


@pytest.mark.parametrize('name, velocity, stable, unstable', [
    ('lqr.yaml', 'exact', 1, 2),
    ('lqr.yaml', 'backward_difference', 0, 1),
    ('pid.yaml', 'exact', 2, 3),
    ('lqr_realistic.yaml', 'exact', 3, 4),
    ('pid_realistic.yaml', 'exact', 2, 3),
])
def test_spectral_radius_predicts_the_linear_loop_on_both_sides(
        model, name, velocity, stable, unstable):
    """The simulated loop's state grows or decays at the spectral radius, per period."""
    controller = _controller(name, model)
    for d in (stable, unstable):
        loop = sampled.closed_loop(model, controller, d, velocity)
        rho = loop.spectral_radius()
        rate, norms = _growth_rate(loop)
        assert rate == pytest.approx(rho, rel=3e-3), (d, rate, rho)
        if d == stable:
            assert rho < 1 and norms[-1] < norms[0]
        else:
            assert rho > 1 and norms[-1] > 10 * norms[0]
    assert sampled.delay_margin(model, controller, velocity=velocity) == stable


def test_with_the_quantizer_a_stable_loop_rests_in_a_limit_cycle_an_unstable_one_diverges(
        model):
    """Counts in the loop: bounded noise of a few counts below the margin, growth above it."""
    lqr = _controller('lqr.yaml', model)
    stable = sampled.closed_loop(model, lqr, 1)
    run = sampled.simulate(stable, 2000, quantum=DELTA, offset=0.5)
    q, u = run['q'][500:], run['u'][500:]
    assert 0 < np.abs(q).max() < 5 * DELTA                   # it moves, by a few counts
    assert 0.01 < np.abs(u).max() < 2.0                      # torque noise, bounded
    counts = run['y'] / DELTA - 0.5                          # readings at (n + 1/2) counts
    assert np.allclose(counts, np.round(counts), rtol=0, atol=1e-9)
    assert np.abs(run['u'][1500:]).max() < 1.5 * np.abs(run['u'][500:1500]).max()
    unstable = sampled.closed_loop(model, lqr, 2)
    run = sampled.simulate(unstable, 400, quantum=DELTA, offset=0.5)
    assert np.abs(run['u'][-50:]).max() > 1e3 * np.abs(run['u'][50:100]).max()


def test_quantize_reads_whole_counts_around_an_offset_setpoint():
    e = np.array([0.0, 0.4, 0.6, -0.4, -0.6, 2.1]) * DELTA
    assert np.allclose(sampled.quantize(e, DELTA, 0.0) / DELTA, [0, 0, 1, 0, -1, 2])
    # the set-point a quarter count past a count: readings at -0.25 + n counts
    assert np.allclose(sampled.quantize(e, DELTA, 0.25) / DELTA,
                       [-0.25, 0.75, 0.75, -0.25, -0.25, 1.75])
    assert np.all(np.abs(sampled.quantize(e, DELTA, 0.25) - e) <= DELTA / 2 + 1e-20)


CASES = [
    ('lqr.yaml', {}),
    ('lqr.yaml', {'delay_samples': 2}),
    ('lqr.yaml', {'lqr.estimator': 'kalman'}),
    ('lqr.yaml', {'lqr.estimator': 'kalman', 'lqr.disturbance_noise': 0.01}),
    ('lqr_realistic.yaml', {}),
    ('lqr_realistic.yaml', {'delay_samples': 3}),
    ('pid.yaml', {}),
    ('pid_realistic.yaml', {}),
]


@pytest.mark.parametrize('name, changes', CASES)
def test_linear_law_is_the_law_the_controller_runs(model, name, changes):
    """Off saturation, step() and the (Ac, Bc, Cc, Dc) of linear_law() give the same torques.

    The realistic files' ``integral_in_counts`` zeroes the integral's input within half a
    count of the set-point: a dead zone (within half a count of the identity) outside the
    linear law, as the encoder's quantizer is, so it is off here.
    """
    c = _controller(name, model, **{'integral_in_counts': False, **changes})
    r = model.q0
    c.reset(r, q=r)
    ac, bc, cc, dc = c.linear_law()
    state = np.zeros(len(ac))
    rng = np.random.default_rng(5)
    for k in range(60):
        e, v = rng.normal(0.0, 1e-5, 6), rng.normal(0.0, 1e-3, 6)
        tau = c.step(r + e, v, k * 1e-3)
        m = np.concatenate([e, v])
        assert not c.saturated.any()
        assert np.allclose(tau - c.feedforward, cc @ state + dc @ m, rtol=0, atol=1e-12)
        state = ac @ state + bc @ m


def test_the_linear_push_is_the_nonlinear_one(tau, model, jacobian):
    """The paper's push on the linear loop matches the simulated prototype (no delay)."""
    lqr = _controller('lqr.yaml', model)
    linear = sampled.push_response(sampled.closed_loop(model, lqr, 0), jacobian)
    _, nonlinear = disturbance_test(tau, _controller('lqr.yaml', model))
    assert np.allclose(linear['max_dev_rad'], nonlinear['max_dev_rad'], rtol=0.02, atol=1e-7)
    assert np.allclose(linear['tcp_max_dev_mm'], nonlinear['tcp_max_dev_mm'], rtol=0.02,
                       atol=1e-4)
    assert linear['stiffness_n_per_mm'] == pytest.approx(nonlinear['stiffness_n_per_mm'],
                                                         rel=0.01)


def test_a_design_unstable_at_its_delay_is_refused_and_the_gains_stay(tau, model):
    with pytest.raises(ControllerError) as err:
        _controller('pid.yaml', model, delay_samples=3)
    assert str(err.value) == (
        'the PID design is not stable at its configured delay_samples = 3: the sampled closed '
        'loop (plant, delay, estimator, controller) has spectral radius 1.01291 (expected < 1)')
    pid = _controller('pid.yaml', model)
    before = pid.kp.copy()
    pid.delay_samples = 3
    with pytest.raises(ControllerError):
        pid.design(model)
    assert np.array_equal(pid.kp, before)                    # the previous gains stay
    lqr = _controller('lqr.yaml', model)
    with pytest.raises(ControllerError) as err:              # as if configured for 2
        sampled.check_sampled_stability(model, lqr, 'LQR', delay_samples=2)
    assert 'LQR design is not stable at its configured delay_samples = 2' in str(err.value)
    assert 'spectral radius 1.11318 (expected < 1)' in str(err.value)
    # in the loop: the parameter change is refused, the running PIDs stay
    loop = WallLoop(tau, load_params(config_path('pid.yaml')))
    q0 = tau.q_home[tau.actuated_idx]
    loop.command(q0, np.zeros(6), 0.0)
    running = loop.controller
    with pytest.raises(ControllerError, match='delay_samples = 3'):
        loop.update_params({'delay_samples': 3})
    assert loop.controller is running and loop.params['delay_samples'] == 0


def test_loop_arguments_are_checked(model):
    lqr = _controller('lqr.yaml', model)
    with pytest.raises(ControllerError) as err:
        sampled.closed_loop(model, lqr, 1, velocity='driver')
    assert str(err.value) == ("velocity: expected one of ('exact', 'backward_difference'), "
                              "got 'driver'")
    for bad in (-1, 1.5, True):
        with pytest.raises(ControllerError, match='delay_samples: expected a whole number'):
            sampled.closed_loop(model, lqr, bad)
    with pytest.raises(ControllerError, match='max_delay'):
        sampled.delay_margin(model, lqr, max_delay=-2)


def test_delay_augmented_plant_shifts_the_torques_in_flight(model):
    ad, bd = sampled.discrete_plant(model, 1e-3)
    a, b = sampled.delay_augmented(ad, bd, 0)
    assert np.array_equal(a, ad) and np.array_equal(b, bd)
    a, b = sampled.delay_augmented(ad, bd, 2)
    assert a.shape == (24, 24) and b.shape == (24, 6)
    x, u1, u2, u = np.ones(12), np.full(6, 2.0), np.full(6, 3.0), np.full(6, 4.0)
    nxt = a @ np.concatenate([x, u1, u2]) + b @ u
    assert np.allclose(nxt[:12], ad @ x + bd @ u1)           # the oldest torque acts
    assert np.array_equal(nxt[12:18], u2) and np.array_equal(nxt[18:], u)


@pytest.mark.parametrize('name', ['lqr_realistic.yaml', 'pid_realistic.yaml'])
def test_realistic_designs_reach_their_margins(model, jacobian, name):
    """On the linear loop at home with one period of delay: issue 12's margins.

    Stable with an encoder 4x coarser (no saturation at rest), rest torque noise <= 0.25
    N m RMS with the quantizer, Table II met for 5 N along x, y and z. The LQR's delay
    margin is 3 samples and it renders >= 130 N/mm along z; the PIDs' is 2 on this
    frictionless loop (3 on the device with the URDF's friction, test_realistic.py), the
    price of meeting Table II.
    """
    c = _controller(name, model)
    assert c.delay_samples == 1
    f = sampled.design_figures(model, c, jacobian, encoder_scales=(1, 4), offsets=8)
    assert f['encoder_margin'] == 4 and f['meets_table_ii']
    assert max(f['rest_torque_rms_nm']) <= 0.25
    if c.kind == 'lqr':
        assert f['delay_margin_samples'] >= 3 and f['stiffness_n_per_mm'][2] >= 130
    else:
        assert f['delay_margin_samples'] == 2 and 100 <= f['stiffness_n_per_mm'][2] < 170
