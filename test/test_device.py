"""The virtual prototype's bookkeeping: its defaults, its wrenches, and what a run records.

The physics of the device is checked elsewhere (energy, closures, the plain RK4, Table II);
these check the record a run leaves and the inputs a device takes, on cases known by hand.
"""

import numpy as np
import pytest

from tau_haptics_ros import dynamics, kinematics


def test_run_device_checks_the_closure_every_tenth_period_and_the_last(tau):
    """The recorded residual is the largest over periods 0, 10, 20, ... and the last one."""
    from tau_haptics_ros.sim.closed_loop import RESIDUAL_EVERY, run_device
    from tau_haptics_ros.sim.device import VirtualDevice, WrenchProfile
    hold = dynamics.equilibrium_torque(tau, tau.q_home)
    # 20 N for 20 ms: the residual grows while pushed, peaks and shrinks (at period 19)
    push = WrenchProfile.step(20.0, 0.0, 0.02)

    def command(q, qd, t):
        return hold
    steps = 37
    record = run_device(VirtualDevice(tau, profile=push), command, steps * 1e-3)
    replay = VirtualDevice(tau, profile=push)
    residuals = []
    for _ in range(steps):
        replay.advance(hold)
        residuals.append(float(np.abs(kinematics.closure_residual(tau, replay.q)).max()))
    sampled = [residuals[k] for k in range(steps) if k % RESIDUAL_EVERY == 0 or k == steps - 1]
    assert record['closure_residual'] == max(sampled)
    assert max(residuals) > max(sampled) > residuals[-1] > 0      # the sampling shows
    for key in ('q', 'qd', 'tau', 'tcp', 'wrench', 't'):
        assert len(record[key]) == steps + 1, key
    assert np.array_equal(record['wrench'][:20], np.tile([0, 0, 20.0, 0, 0, 0], (20, 1)))
    assert not record['wrench'][20:].any()
    assert np.allclose(record['t'], np.arange(steps + 1) * 1e-3, rtol=0, atol=1e-15)


def test_virtual_device_defaults_start_and_both_wrenches(tau):
    from tau_haptics_ros.sim.closed_loop import run_closed_loop
    from tau_haptics_ros.sim.device import VirtualDevice, WrenchProfile
    device = VirtualDevice(tau)
    assert device.period == 1e-3 and device.t == 0.0
    assert device.applied.tolist() == [0.0] * 6             # nothing applied yet
    with pytest.raises(ValueError) as err:
        VirtualDevice(tau, substeps=0)
    assert str(err.value) == 'substeps: expected an integer >= 1, got 0'
    q0 = kinematics.solve_closure(tau, tau.q_home[tau.actuated_idx] + 0.01)
    assert np.array_equal(VirtualDevice(tau, q0=q0).q, q0)
    # the scripted profile and an extra wrench add up
    hold = dynamics.equilibrium_torque(tau, tau.q_home)
    both = VirtualDevice(tau, profile=WrenchProfile.step(3.0, 0.0, 1.0, axis=0))
    summed = VirtualDevice(tau, profile=WrenchProfile([0.0], [3.0, 0, 2.0, 0, 0, 0.1]))
    for _ in range(5):
        both.advance(hold, [0, 0, 2.0, 0, 0, 0.1])
        summed.advance(hold)
    assert np.array_equal(both.q, summed.q)
    assert np.abs(both.q - tau.q_home).max() > 1e-7
    # an extra wrench alone, before a profile starts or with none
    late = VirtualDevice(tau, profile=WrenchProfile.step(3.0, 1.0, 2.0))
    bare = VirtualDevice(tau)
    extra_only = VirtualDevice(tau, profile=WrenchProfile([0.0], [0, 0, 2.0, 0, 0, 0.1]))
    for _ in range(5):
        late.advance(hold, [0, 0, 2.0, 0, 0, 0.1])
        bare.advance(hold, [0, 0, 2.0, 0, 0, 0.1])
        extra_only.advance(hold)
    assert np.array_equal(late.q, extra_only.q) and np.array_equal(bare.q, extra_only.q)
    # a closed loop starts from the configuration it is given
    from tau_haptics_ros.control.config import build_controller, load_params
    from tau_haptics_ros.linear import linearize
    from tau_haptics_ros.resources import config_path
    pid = build_controller(load_params(config_path('pid.yaml')), linearize(tau))
    pid.reset(q0[tau.actuated_idx])
    run = run_closed_loop(tau, pid, 0.002, q0=q0)
    assert np.array_equal(run['q'][0], q0[tau.actuated_idx])


def test_wrench_profile_checks_and_keeps_its_steps():
    from tau_haptics_ros.sim.device import WrenchProfile
    p = WrenchProfile([0.1, 0.2], [[1, 0, 0, 0, 0, 0], [0] * 6])
    assert p.start_times.tolist() == [0.1, 0.2] and p.wrenches.shape == (2, 6)
    assert p.active(0.05) is None and p.active(0.25) is None
    assert p.active(0.15).tolist() == [1.0, 0, 0, 0, 0, 0]
    with pytest.raises(ValueError) as err:
        WrenchProfile([0.1, 0.1], [0.0] * 12)
    assert str(err.value) == 'wrench profile: start times must increase, got [0.1, 0.1]'
    with pytest.raises(ValueError) as err:
        WrenchProfile([0.1], [0, 0, np.nan, 0, 0, 0])
    assert str(err.value) == 'wrench profile: non-finite wrench value'
