"""The control laws' C++ arithmetic (``_laws.cpp``) against the Python law it stands in for.

The six PIDs' law runs in one C++ call where the module is built (``control/pid.py``,
``PidController.native``); the Python law stays the reference. The two compute the same
elementwise equations in the same order, so they must agree to the last bit, step by step
and over whole closed-loop runs (the realistic device turns any rounding difference into a
different encoder count, and the run goes its own way from there).

`make test` builds the module first and these tests then require it; with `make NATIVE=0
test` (TAU_HAPTICS_NATIVE=0: no compiler) they skip, saying why.
"""

import os

import numpy as np
import pytest

from tau_haptics_ros.control import pid
from tau_haptics_ros.control.config import build_controller
from tau_haptics_ros.linear import linearize
from tau_haptics_ros.sim.closed_loop import run_device
from tau_haptics_ros.sim.scenario import PUSH, PUSH_REALISTIC, paper_setup, params_for

EXPECTED = os.environ.get('TAU_HAPTICS_NATIVE', '1') != '0'
pytestmark = pytest.mark.skipif(not EXPECTED and pid._native_law is None,
                                reason='built without the native modules (make NATIVE=0)')
STATE = ('deriv', 'prev_dy', 'integral', 'saturated')


def test_the_module_is_built():
    """`make native` built it, and a PID controller uses it by default."""
    assert pid._native_law is not None, 'tau_haptics_ros._laws is not built'


def _pair(tau, sensing, **changes):
    params = {**params_for(tau, 'pid', sensing), **changes}
    model = linearize(tau)
    native, python = (build_controller(params, model) for _ in range(2))
    python.native = False
    assert native.native and not python.native
    return native, python, tau.q_home[tau.actuated_idx]


@pytest.mark.parametrize('sensing, anti_windup', [('ideal', True), ('ideal', False),
                                                  ('realistic', True)])
def test_each_step_is_the_python_laws_to_the_bit(tau, sensing, anti_windup):
    """Random states near and far (saturating) from the set-point, counts and all."""
    native, python, q0 = _pair(tau, sensing)
    for c in (native, python):
        c.anti_windup = anti_windup
        c.reset(q0 + 0.002, q=q0)          # a weighted step from the measured position
    if sensing == 'realistic':
        assert native.integral_quantum is not None     # integral_in_counts: the dead zone
    rng = np.random.default_rng(7)
    saturated = 0
    for k in range(3000):
        scale = 0.02 if k % 97 == 0 else 1e-5       # around the set-point, or far off
        q = q0 + 0.002 + rng.normal(0.0, scale, q0.size)
        if sensing == 'realistic':                     # on counts, some next to the set-point
            step = native.integral_quantum
            q = q0 + 0.002 + step * np.round(rng.normal(0.0, 3.0, q0.size))
        qd = rng.normal(0.0, 0.1, q0.size)
        u_native = native.step(q, qd, 1e-3 * k)
        u_python = python.step(q, qd, 1e-3 * k)
        assert np.array_equal(u_native, u_python), (k, u_native - u_python)
        for name in STATE:
            assert np.array_equal(getattr(native, name), getattr(python, name)), (k, name)
        saturated += int(native.saturated.sum())
    assert 0.01 < saturated / (3000 * q0.size) < 0.99    # both clipped and linear


@pytest.mark.parametrize('sensing', ['ideal', 'realistic'])
def test_a_closed_loop_run_is_the_same_to_the_bit(tau, sensing, monkeypatch):
    """The paper's push on the device: every joint position and torque, native or not."""
    duration = (PUSH if sensing == 'ideal' else PUSH_REALISTIC)['duration_s']
    loop, device = paper_setup(tau, 'pid', sensing=sensing)
    assert loop.controller.native
    native = run_device(device, loop.command, duration)
    monkeypatch.setattr(pid, '_native_law', None)        # controllers built now: Python
    loop, device = paper_setup(tau, 'pid', sensing=sensing)
    assert not loop.controller.native
    python = run_device(device, loop.command, duration)
    for key in ('q', 'qd', 'tau', 'q_meas', 'applied', 'tcp'):
        assert np.array_equal(native[key], python[key]), key
    assert np.abs(native['q'] - native['q'][0]).max() > 1e-5       # the push moved it


def test_the_native_law_is_what_runs_and_a_trajectory_is_left_to_python(tau, monkeypatch):
    calls = []
    law = pid._native_law

    def counted(*args):
        calls.append(1)
        return law(*args)
    monkeypatch.setattr(pid, '_native_law', counted)
    native, _, q0 = _pair(tau, 'ideal')
    native.reset(q0, q=q0)
    for k in range(10):
        native.step(q0, np.zeros(q0.size), 1e-3 * k)
    assert len(calls) == 10
    # with a reference trajectory (reference_headroom > 0) the Python law runs
    moving, python, _ = _pair(tau, 'ideal', **{'pid.reference_headroom': 0.5})
    assert moving.trajectory is not None
    for c in (moving, python):
        c.reset(q0 + 0.01, q=q0, qd=np.zeros(q0.size))
    for k in range(200):
        assert np.array_equal(moving.step(q0, np.zeros(q0.size), 1e-3 * k),
                              python.step(q0, np.zeros(q0.size), 1e-3 * k))
    assert len(calls) == 10


def test_arrays_it_cannot_take_as_they_are_are_refused_and_python_computes(tau):
    ones = np.ones(6)
    args = [ones.copy() for _ in range(14)] + [np.zeros(6, dtype=bool)]
    args[6] = np.ones(5)            # bd
    with pytest.raises(ValueError, match='pid_law: bd: expected a C-ordered float64 array '
                                         'of 6 values'):
        pid._native_law(*args, True, -1.0)
    args[6] = ones.copy()
    args[13] = np.ones(12)[::2]     # integral: a strided view
    with pytest.raises(ValueError, match='integral: expected a C-ordered float64 writable'):
        pid._native_law(*args, True, -1.0)
    args[13] = ones.copy()
    args[14] = np.zeros(6)          # saturated: not bool
    with pytest.raises(ValueError, match='saturated: expected a C-ordered bool writable'):
        pid._native_law(*args, True, -1.0)
    # a set-point handed over as a strided view: this period runs the Python law, the same
    native, python, q0 = _pair(tau, 'ideal')
    view = np.repeat(q0 + 1e-3, 2)[::2]
    for c in (native, python):
        c.reset(q0 + 1e-3, q=q0)
        c.track(view)
    assert not native.setpoint.flags['C_CONTIGUOUS']
    for k in range(5):
        q = q0 + 1e-5 * k
        assert np.array_equal(native.step(q, np.zeros(6), 1e-3 * k),
                              python.step(q, np.zeros(6), 1e-3 * k))


def test_the_state_test_accepts_what_the_python_checks_accept(tau, monkeypatch):
    """WallLoop.command with the C++ state test and without: the same torques, the same refusals.

    Good states, states beyond a position or speed limit, NaN, infinity, wrong lengths and
    types, a strided view: the native test accepts only what the checks accept, and
    whatever it does not take goes to the checks, which say what is wrong.
    """
    from tau_haptics_ros.control import loop as loop_module
    native_test = loop_module._state_within
    assert native_test is not None, 'tau_haptics_ros._laws is not built'
    trusted = []

    def counted(*args):
        trusted.append(native_test(*args))
        return trusted[-1]
    loops = [paper_setup(tau, 'pid')[0] for _ in range(2)]
    q0 = tau.q_home[tau.actuated_idx]
    low, high, vmax = loops[0]._bound_arrays
    rng = np.random.default_rng(11)
    states = []
    for k in range(400):
        q, qd = q0 + rng.normal(0.0, 1e-4, 6), rng.normal(0.0, 0.1, 6)
        j = k % 6
        if k % 5 == 1:
            q[j] = (high if k % 2 else low)[j] + (1e-9 if k % 2 else -1e-9)
        elif k % 5 == 2:
            qd[j] = 1.000001 * vmax[j] * (-1) ** k if np.isfinite(vmax[j]) else np.inf
        elif k % 5 == 3:
            (q if k % 2 else qd)[j] = (np.nan, np.inf, -np.inf)[k % 3]
        states.append((q, qd))
    states += [(q0[:5], np.zeros(5)), (list(q0), [0.0] * 6), (q0.astype(np.float32), qd),
               (np.repeat(q0, 2)[::2], np.zeros(6)), (q0.astype(int), np.zeros(6, int)),
               (q0, np.zeros((1, 6))), (q0, 'fast')]
    accepted = 0
    for k, (q, qd) in enumerate(states):
        out = []
        for which, loop in zip(('native', 'python'), loops):
            monkeypatch.setattr(loop_module, '_state_within',
                                counted if which == 'native' else None)
            tau_out = loop.command(q, qd, 1e-3 * k)
            out.append((None if tau_out is None else tau_out.tolist(), loop.rejected))
        assert out[0] == out[1], (k, q, qd)
        accepted += out[0][0] is not None
    assert 100 < accepted < len(states) - 100
    # every accepted state was the C++ test's, but for the list, the float32 and int arrays
    # and the strided view, which the checks convert and accept
    assert sum(trusted) == accepted - 4


def test_the_encoders_and_the_dac_are_numpys_to_the_bit(tau):
    """sensing.py's Encoder.read and TorqueDac in C++ equal their numpy arithmetic.

    Positions on and next to count edges, far out, NaN and infinity; torques within, at and
    beyond the limits, half-way between two codes (rint rounds to even): equal bit for bit.
    Arrays the module does not take as they are (a strided view, a list) go to numpy.
    """
    from tau_haptics_ros.sim import sensing
    assert sensing._native_encode is not None and sensing._native_dac is not None
    act = tau.actuated_idx
    resolution = 2.0 * np.pi / (4096 * tau.reductions)
    encoder = sensing.Encoder(resolution, tau.q_home[act], 0.5)
    dac = sensing.TorqueDac(tau.torque_limits, 12)
    rng = np.random.default_rng(13)
    for k in range(2000):
        q = tau.q_home[act] + rng.integers(-3000, 3000, 6) * resolution
        if k % 3 == 0:                   # a count edge, give or take the last bit
            q = q + 0.5 * resolution * (1 + rng.integers(-2, 3, 6) * 1e-16)
        elif k % 3 == 1:
            q = q + rng.normal(0.0, 1e3 if k % 7 == 0 else 1e-3, 6)
        if k % 50 == 0:
            q[k % 6] = (np.nan, np.inf, -np.inf)[k % 3]
        counts, reading = encoder.read(q)
        assert np.array_equal(counts, encoder.counts(q), equal_nan=True)
        assert np.array_equal(reading, encoder.reading(encoder.counts(q)), equal_nan=True)
        command = rng.uniform(-3.0, 3.0, 6)
        if k % 4 == 0:                   # half-way between two codes
            command = (rng.integers(-2048, 2048, 6) + 0.5) * dac.step
        expected = np.minimum(np.maximum(np.rint(command * dac._inv_step), dac._lo),
                              dac._hi) * dac.step
        assert np.array_equal(dac(command), expected)
    strided = np.repeat(tau.q_home[act], 2)[::2]
    assert np.array_equal(encoder.read(strided)[1], encoder.reading(encoder.counts(strided)))
    assert np.array_equal(dac([0.3] * 6), dac(np.full(6, 0.3)))
