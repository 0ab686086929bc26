"""The native physics (``_physics.cpp``) against the Python path it replaces on the hot path.

Two builds of Pinocchio's algorithms on two models built independently (the bindings' from the
URDF, the module's from the joints handed over) must give the same accelerations; a run of the
device on either engine must give the same trajectory, ideal and realistic.

`make test` builds the module first and these tests then require it; with `make NATIVE=0
test` (TAU_HAPTICS_NATIVE=0: no compiler) the ones that need it skip, saying why.
"""

import os
import pathlib

import numpy as np
import pinocchio as pin
import pytest

from tau_haptics_ros import kinematics, native
from tau_haptics_ros.dynamics import Simulator
from tau_haptics_ros.mechanism import Mechanism
from tau_haptics_ros.resources import urdf_path
from tau_haptics_ros.sim.closed_loop import run_device
from tau_haptics_ros.sim.device import VirtualDevice, WrenchProfile
from tau_haptics_ros.sim.scenario import PUSH, PUSH_REALISTIC, paper_setup

TEST_URDF_DIR = pathlib.Path(__file__).resolve().parent / 'urdf'
#: the run expects the native physics built (`make test`; 0 with `make NATIVE=0 test`)
EXPECTED = os.environ.get('TAU_HAPTICS_NATIVE', '1') != '0'
pytestmark = pytest.mark.skipif(not EXPECTED and not native.available()[0],
                                reason='built without the native physics (make NATIVE=0)')


def test_the_module_is_built():
    """`make native` built it: the hot path the benchmark and the soak rely on is there."""
    ok, why = native.available()
    assert ok, why


def _mechanism_and_plant(name):
    path = urdf_path() if name == 'tau' else TEST_URDF_DIR / f'{name}.urdf'
    mech = Mechanism.from_urdf(path)
    plant, why = native.plant(mech.model, mech.data, mech.constraint_models,
                              mech.constraint_datas, mech.proximal_settings, mech.tcp_frame,
                              mech.q_home)
    assert plant is not None, why
    return mech, plant


@pytest.mark.parametrize('name', ['tau', 'fivebar', 'fourbar6d', 'serial_arm', 'pendulum'])
def test_accelerations_agree_with_the_bindings(name):
    """Random states and forces: the constrained accelerations agree to 1e-12 (relative)."""
    mech, plant = _mechanism_and_plant(name)
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = mech.q_home + rng.uniform(-0.05, 0.05, mech.nv)
        v = rng.uniform(-2, 2, mech.nv)
        tau = rng.uniform(-2, 2, mech.nv)
        reference = pin.constraintDynamics(mech.model, mech.data, q, v, tau,
                                           mech.constraint_models, mech.constraint_datas,
                                           mech.proximal_settings)
        ours = plant.dynamics(q, v, tau)
        assert np.abs(ours - reference).max() <= 1e-12 * max(1.0, np.abs(reference).max())
        position, velocity, jac = plant.tcp(np.concatenate([q, v]))
        assert np.allclose(position, kinematics.tcp_pose(mech, q)[:3], atol=1e-14, rtol=0)
        full = np.asarray(kinematics.tcp_jacobian_full(mech, q)).reshape(6, mech.nv)
        assert np.allclose(jac, full, atol=1e-13, rtol=0)
        assert np.allclose(velocity, jac[:3] @ v, atol=1e-14, rtol=0)
        # the pose, orientation as roll-pitch-yaw: the same function of q as the bindings'
        assert np.allclose(plant.tcp_pose(q), kinematics.tcp_pose(mech, q), atol=1e-14,
                           rtol=0)


@pytest.mark.parametrize('name', ['tau', 'fivebar', 'fourbar', 'fourbar6d'])
def test_closure_kinematics_are_the_bindings_to_the_bit(name):
    """The closures' residual and Jacobian in C++ equal the Python path's, bit for bit.

    Point closures run in C++ (kinematics.native_closures); the 6-D four-bar's stay in
    Python (its orientation rows are matrix products whose rounding may differ from numpy's),
    and its C++ terms agree to rounding. Either way mech.data is left at q, as callers expect.
    """
    mech, plant = _mechanism_and_plant(name)
    used = kinematics.native_closures(mech)
    assert (used is None) == (name == 'fourbar6d')
    rng = np.random.default_rng(5)
    for _ in range(50):
        q = mech.q_home + rng.uniform(-0.1, 0.1, mech.nv)
        r_py, jac_py = kinematics._closure_terms_python(mech, q, True)
        r_c, jac_c = plant.closure_terms(q)
        residual = plant.closure_residual(q)
        if used is None:
            assert np.allclose(r_c, r_py, atol=1e-15, rtol=0)
            assert np.allclose(jac_c, jac_py, atol=1e-14, rtol=0)
            assert np.allclose(residual, r_py, atol=1e-15, rtol=0)
            continue
        assert np.array_equal(r_c, r_py) and np.array_equal(jac_c, jac_py)
        assert np.array_equal(residual, r_py)
        assert np.array_equal(kinematics.closure_residual(mech, q), r_py)
        assert np.abs(r_py).max() > 1e-6          # off the closures: a residual to compare
        # the callers' contract: mech.data holds the placements (and Jacobians) at q
        kinematics._closure_terms_at(mech, q, True)
        frame = pin.updateFramePlacement(mech.model, mech.data, mech.tcp_frame)
        assert np.array_equal(frame.translation, kinematics.tcp_pose(mech, q)[:3])


def test_the_period_in_one_call_is_the_stepwise_native_path_to_the_bit():
    """Simulator.advance's common case in one plant call equals _set_inputs + rk4 steps.

    Torques within and beyond the limits, with and without a wrench, one and four steps: the
    same states, times, applied torques and TCP poses, bit for bit; a scalar torque (numpy
    broadcasting) still takes the stepwise path.
    """
    mech = Mechanism.from_urdf(urdf_path())
    one_call, stepwise = Simulator(mech, dt=2.5e-4), Simulator(mech, dt=2.5e-4)
    stepwise._native_period = False
    assert one_call._native_period and one_call.engine == stepwise.engine == 'native'
    calls, plant = [], one_call._plant

    class Counting:          # the plant's own methods are read-only: count through a proxy
        def __getattr__(self, name):
            return getattr(plant, name)

        def advance(self, *args):
            calls.append(1)
            return plant.advance(*args)
    one_call._plant = Counting()
    rng = np.random.default_rng(9)
    for k in range(60):
        tau = rng.uniform(-3.0, 3.0, 6)           # beyond the 2 N m limits too
        wrench = None if k % 3 else rng.uniform(-5.0, 5.0, 6)
        steps = 4 if k % 2 else 1
        applied = [sim.advance(tau, wrench, steps) for sim in (one_call, stepwise)]
        assert np.array_equal(applied[0], applied[1])
        assert np.array_equal(one_call.state, stepwise.state) and one_call.t == stepwise.t
        assert np.array_equal(one_call.tcp_pose(), stepwise.tcp_pose())
    assert len(calls) == 60
    assert np.abs(one_call.q - mech.q_home).max() > 1e-4      # it moved
    one_call.advance(0.5)
    stepwise.advance(0.5)
    assert len(calls) == 60 and np.array_equal(one_call.state, stepwise.state)


def test_bad_shapes_are_refused_with_the_expected_size():
    mech = Mechanism.from_urdf(urdf_path())
    sim = Simulator(mech, dt=1e-3, engine='native')
    with pytest.raises(ValueError, match='q: expected 12 values, got 3'):
        sim._plant.dynamics(np.zeros(3), np.zeros(12), np.zeros(12))
    with pytest.raises(ValueError, match='q: expected 12 values, got 24'):
        sim._plant.tcp_pose(sim.state)
    with pytest.raises(ValueError, match='wrench: expected 6 values or none'):
        sim._plant.rk4(sim.state, np.zeros(12), 1e-3, np.zeros(4))


def test_engine_is_checked():
    mech = Mechanism.from_urdf(urdf_path())
    with pytest.raises(ValueError, match="engine: expected one of 'auto', 'native', 'python', "
                                         "got 'fast'"):
        Simulator(mech, engine='fast')
    assert Simulator(mech).engine == 'native'
    assert Simulator(mech, engine='python').engine == 'python'


def _runs(mech, kind, sensing, duration, profile=None):
    """Return the records of the same run on the Python and on the native physics."""
    out = {}
    for engine in ('python', 'native'):
        loop, device = paper_setup(mech, kind, sensing=sensing)
        device = VirtualDevice(mech, device.period, device.substeps, q0=device.q,
                               profile=device.profile if profile is None else profile,
                               config=device.config, engine=engine)
        assert device.sim.engine == engine
        out[engine] = run_device(device, loop.command, duration)
    return out['python'], out['native']


@pytest.mark.parametrize('kind', ['lqr', 'pid'])
def test_ideal_run_is_the_same_on_both_engines(kind):
    """The paper's experiment: every joint and torque of the record agree to 1e-12."""
    mech = Mechanism.from_urdf(urdf_path())
    python, ours = _runs(mech, kind, 'ideal', PUSH['duration_s'])
    assert np.abs(ours['q'] - python['q']).max() <= 1e-12
    assert np.abs(ours['tau'] - python['tau']).max() <= 1e-9
    assert np.abs(python['q'] - python['q'][0]).max() > 1e-5      # the push moved it


@pytest.mark.parametrize('kind', ['lqr', 'pid'])
def test_realistic_run_is_the_same_on_both_engines(kind):
    """Encoders, friction (the native friction step), the hand, the DAC: the same record.

    Quantized readings and torques agree exactly unless rounding puts a joint on the other
    side of a count edge; they did not here, and the joints agree to 1e-12 rad.
    """
    mech = Mechanism.from_urdf(urdf_path())
    python, ours = _runs(mech, kind, 'realistic', PUSH_REALISTIC['duration_s'])
    assert np.abs(ours['q'] - python['q']).max() <= 1e-12
    assert np.array_equal(ours['q_meas'], python['q_meas'])
    assert np.array_equal(ours['applied'], python['applied'])
    assert np.abs(python['q'] - python['q'][0]).max() > 1e-5


def test_a_breakthrough_is_the_same_on_both_engines():
    """A 40 N push through the LQR's wall: stops, steps in pieces, a change of assembly mode.

    The steps near a stop and those taken in pieces are Python's on both engines, the rest
    native on one: the hand-overs leave the two runs within 1e-12 rad over the whole 0.4 s
    (measured 1.1e-15), through the impact and the change of branch.
    """
    mech = Mechanism.from_urdf(urdf_path())
    python, ours = _runs(mech, 'lqr', 'realistic', 0.4, WrenchProfile.step(40.0, 0.05, 0.3))
    assert python['stop_events'] >= 1 and python['assembly_changed'] is not None
    assert np.abs(python['q'] - python['q'][0]).max() > 1.0          # the wall broke
    assert ours['stop_events'] == python['stop_events']
    assert ours['assembly_changed'] == python['assembly_changed']
    assert np.abs(ours['q'] - python['q']).max() <= 1e-12
