"""Sensing and actuation pieces of the virtual prototype, each against its formula.

Encoder counts and readings, the driver's velocity, the delay line, the torque DAC, the
device configuration with its presets and its refusals, and the user's hand: every check
here is a number known by hand (sim/sensing.py and sim/hand.py state the equations).
"""

import math

import numpy as np
import pytest

from tau_haptics_ros.sim.hand import Hand, HandModel
from tau_haptics_ros.sim.sensing import (PRESETS, DelayLine, DeviceConfig, DeviceConfigError,
                                         Encoder, TorqueDac, VelocitySensor, device_config)

#: one count of TAU's encoders at the joint: 4096 counts per motor turn, 80:1 (rad)
TAU_COUNT = 2 * math.pi / (4096 * 80)


def test_tau_encoder_count_is_the_designs():
    assert TAU_COUNT == pytest.approx(1.917e-5, rel=1e-3)


@pytest.mark.parametrize('offset', [0.0, 0.25, 0.5, 0.9])
def test_a_reading_is_a_level_within_half_a_count(offset):
    """q_meas = q_ref + (n + e) Delta with n whole, and |q_meas - q| <= Delta / 2."""
    delta = np.full(3, TAU_COUNT)
    ref = np.array([0.1, -0.2, 0.0])
    enc = Encoder(delta, ref, offset)
    rng = np.random.default_rng(1)
    q = ref + rng.uniform(-200, 200, (500, 3)) * TAU_COUNT
    for qk in q:
        n = enc.counts(qk)
        reading = enc.reading(n)
        assert np.array_equal(n, np.round(n))                     # whole counts
        levels = (reading - ref) / delta - offset
        assert np.abs(levels - np.round(levels)).max() < 1e-6     # on a level
        assert np.abs(reading - qk).max() <= 0.5 * TAU_COUNT * (1 + 1e-9)
        assert np.abs(reading - qk).max() > 0 or offset == 0.0


def test_the_offset_places_home_on_a_level_or_on_an_edge():
    """Offset 0: home reads home; 1/2: home is a count edge, half-way between readings."""
    on = Encoder([TAU_COUNT], [0.0], 0.0)
    assert on.reading(on.counts([0.0]))[0] == 0.0
    edge = Encoder([TAU_COUNT], [0.0], 0.5)
    above = edge.reading(edge.counts([1e-12]))[0]
    below = edge.reading(edge.counts([-1e-12]))[0]
    assert above == pytest.approx(0.5 * TAU_COUNT, rel=1e-12)
    assert below == pytest.approx(-0.5 * TAU_COUNT, rel=1e-12)


def test_backward_difference_is_the_count_difference_over_the_period():
    period = 1e-3
    sensor = VelocitySensor('backward_difference', period, [TAU_COUNT, 2 * TAU_COUNT])
    counts = [np.array([0.0, 0.0]), np.array([3.0, -1.0]), np.array([3.0, 5.0])]
    got = [sensor.update(np.array([9.0, 9.0]), None, n) for n in counts]
    assert got[0].tolist() == [0.0, 0.0]                          # no earlier sample
    assert got[1].tolist() == [3 * TAU_COUNT / period, -2 * TAU_COUNT / period]
    assert got[2].tolist() == [0.0, 12 * TAU_COUNT / period]
    exact = VelocitySensor('exact', period, [TAU_COUNT])
    assert exact.update(np.array([0.123]), None, np.array([7.0])).tolist() == [0.123]


def test_velocity_filter_is_first_order():
    period, cut = 1e-3, 50.0
    sensor = VelocitySensor('exact', period, [1.0], cutoff_hz=cut)
    alpha = 1 - math.exp(-2 * math.pi * cut * period)
    assert sensor.update(np.array([0.0]), None)[0] == 0.0
    out = [sensor.update(np.array([1.0]), None)[0] for _ in range(5)]
    assert out == pytest.approx([1 - (1 - alpha) ** (k + 1) for k in range(5)], rel=1e-12)


def test_delay_line_delays_by_whole_periods_and_starts_filled():
    line = DelayLine(2)
    out = [line.push(np.array([float(k)]))[0] for k in range(5)]
    assert out == [0.0, 0.0, 0.0, 1.0, 2.0]       # the first command fills the line
    assert [c[0] for c in line.pending()] == [3.0, 4.0]
    none = DelayLine(0)
    cmd = np.array([1.5])
    assert none.push(cmd) is cmd


def test_dac_steps_are_4_over_4096_after_saturation():
    dac = TorqueDac(np.full(3, 2.0), 12)
    assert dac.step.tolist() == [4 / 4096] * 3
    rng = np.random.default_rng(2)
    for tau in rng.uniform(-3, 3, (200, 3)):
        out = dac(tau)
        codes = out / (4 / 4096)
        assert np.array_equal(codes, np.round(codes))
        assert np.all(codes >= -2048) and np.all(codes <= 2047)
        inside = np.abs(tau) < 2.0 - 4 / 4096
        assert np.all(np.abs(out - tau)[inside] <= 2 / 4096 + 1e-15)   # nearest code
    assert dac(np.array([5.0, -5.0, 0.0])).tolist() == [2.0 - 4 / 4096, -2.0, 0.0]
    assert dac(np.array([0.0012, -0.0012, 0.0009])).tolist() == \
        [4 / 4096, -4 / 4096, 4 / 4096]
    plain = TorqueDac(np.full(2, 2.0), None)
    assert plain(np.array([3.0, 0.1234567])).tolist() == [2.0, 0.1234567]


def test_dac_needs_a_finite_range():
    with pytest.raises(DeviceConfigError, match='finite torque range'):
        TorqueDac(np.array([2.0, np.inf]), 12)


def test_presets_hold_the_issues_numbers():
    ideal, real = PRESETS['ideal'], PRESETS['realistic']
    assert ideal == DeviceConfig() and ideal.is_ideal
    assert not real.is_ideal
    assert (real.encoder_counts_per_rev, real.encoder_offset) == (4096, 0.5)
    assert (real.velocity, real.velocity_filter_hz) == ('backward_difference', None)
    assert (real.delay_samples, real.jitter) == (1, 0.0)
    assert real.coulomb_friction and real.joint_stops and real.assembly_check
    assert real.torque_bits == 12 and real.passive_armature == 1e-6
    assert real.hand == HandModel(mass=0.3, stiffness=500.0, damping=5.0)
    assert real.physics_substeps is None


def test_device_config_builds_presets_with_overrides():
    assert device_config() is PRESETS['ideal']
    assert device_config('realistic') is PRESETS['realistic']
    cfg = device_config('realistic', delay_samples=3, hand={'mass': 0.5})
    assert cfg.delay_samples == 3 and cfg.hand == HandModel(mass=0.5)
    assert device_config(cfg, hand=None).hand is None
    assert device_config('ideal', encoder_counts_per_rev=4096).encoder_counts_per_rev == 4096


@pytest.mark.parametrize('args, kwargs, message', [
    (('real',), {}, "device preset 'real': unknown, expected one of 'ideal', 'realistic'"),
    ((3,), {}, 'expected a preset name'),
    ((), {'delay': 1}, 'unknown field(s) delay'),
    ((), {'encoder_counts_per_rev': 0}, 'encoder_counts_per_rev: expected None or an '
                                        'integer >= 1'),
    ((), {'encoder_counts_per_rev': 4096.0}, 'encoder_counts_per_rev'),
    ((), {'encoder_offset': 1.0}, 'encoder_offset: expected a fraction of a count in [0, 1)'),
    ((), {'velocity': 'central'}, "velocity: expected 'exact' or 'backward_difference', "
                                  "got 'central'"),
    ((), {'velocity_filter_hz': -5}, 'velocity_filter_hz: expected None or a positive'),
    ((), {'delay_samples': -1}, 'delay_samples: expected an integer >= 0'),
    ((), {'delay_samples': True}, 'delay_samples'),
    ((), {'jitter': 1.5}, 'jitter: expected a fraction of the period in [0, 1]'),
    ((), {'coulomb_friction': 'yes'}, 'coulomb_friction: expected True or False'),
    ((), {'physics_substeps': 0}, 'physics_substeps: expected None or an integer >= 1'),
    ((), {'torque_bits': 1}, 'torque_bits: expected None or an integer from 2 to 32'),
    ((), {'assembly_check_every': 0}, 'assembly_check_every: expected an integer >= 1'),
    ((), {'passive_armature': -1e-6}, 'passive_armature: expected a finite inertia >= 0'),
    ((), {'hand': 'firm'}, 'hand: expected None or a HandModel'),
    ((), {'hand': {'mass': -1}}, 'hand mass: expected a positive finite number, got -1'),
    ((), {'hand': {'grip': 1}}, 'hand: unknown field(s) grip; expected some of mass, '
                                'stiffness, damping'),
    ((), {'delay': 1, 'lag': 2}, 'unknown field(s) delay, lag; expected some of '
                                 'encoder_counts_per_rev, encoder_offset,'),
    ((None,), {'seed': 1.5}, 'device config seed: expected an integer, got 1.5'),
    ((), {'encoder_counts_per_rev': 0}, 'None or an integer >= 1 (counts per motor '
                                        'revolution), got 0'),
    ((), {'torque_bits': 33}, 'torque_bits: expected None or an integer from 2 to 32'),
    ((), {'velocity_filter_hz': 0.0}, 'velocity_filter_hz: expected None or a positive'),
    ((), {'velocity_filter_hz': float('inf')}, 'velocity_filter_hz'),
    ((), {'encoder_offset': float('nan')}, 'encoder_offset'),
    ((), {'hand': 3}, 'hand: expected None or a HandModel (or, through device_config, a '
                      'dict of its mass, stiffness, damping)'),
    ((['ideal'],), {}, "expected a preset name ('ideal', 'realistic'), a DeviceConfig or "
                       "None, got ['ideal']"),
])
def test_bad_configurations_are_refused_by_name(args, kwargs, message):
    with pytest.raises(DeviceConfigError) as err:
        device_config(*args, **kwargs)
    assert message in str(err.value)
    assert isinstance(err.value, ValueError)


def test_hand_model_refuses_bad_values():
    with pytest.raises(ValueError, match='hand stiffness: expected a positive'):
        HandModel(stiffness=0.0)
    with pytest.raises(ValueError, match='hand damping: expected a finite number >= 0'):
        HandModel(damping=float('nan'))
    assert HandModel(damping=0.0).damping == 0.0


@pytest.mark.parametrize('model', [HandModel(), HandModel(mass=1e-3, stiffness=5e4,
                                                          damping=50.0)])
def test_a_hand_on_a_held_handle_settles_at_the_push(model):
    """Handle held still: the coupling force tends to the user's force, stably at any step.

    The second hand (1 g on 50 kN/m with 50 N s/m) is far too stiff for an explicit 1 ms
    step (h b / m = 50); the implicit step stays stable. Without input the hand's energy
    (kinetic + spring) never grows.
    """
    hand = Hand(model, [0.1, 0.0, 0.2])
    p, pd = [0.1, 0.0, 0.2], [0.0, 0.0, 0.0]
    for _ in range(3000):
        force = hand.step(1e-3, [1.0, -2.0, 5.0], p, pd)
    assert force == pytest.approx([1.0, -2.0, 5.0], rel=1e-6)
    stretch = hand.x - np.array(p)
    assert stretch == pytest.approx(np.array([1.0, -2.0, 5.0]) / model.stiffness, rel=1e-6)
    energy = []
    for _ in range(500):                          # let go of the push: it rings down
        hand.step(1e-3, [0.0, 0.0, 0.0], p, pd)
        energy.append(0.5 * model.mass * hand.v @ hand.v + 0.5 * model.stiffness
                      * (hand.x - np.array(p)) @ (hand.x - np.array(p)))
    assert np.all(np.diff(energy) <= 1e-15) and energy[-1] < 1e-3 * energy[0]


def test_hand_coupling_sums_its_forces():
    hand = Hand(HandModel(), [0.0, 0.0, 0.0])
    hand.push = [0.0, 0.0, 5.0]
    first = hand.coupling([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], 1e-3)
    second = hand.coupling([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], 1e-3)
    assert hand.total == pytest.approx([a + b for a, b in zip(first, second)])
    assert hand.force.tolist() == second and 0 < first[2] < second[2] < 5.0


def test_the_edges_of_each_range_are_accepted():
    config = device_config(encoder_counts_per_rev=1, encoder_offset=0.0, physics_substeps=1,
                           torque_bits=2, assembly_check_every=1, velocity_filter_hz=0.5,
                           seed=np.int64(3))
    assert (config.encoder_counts_per_rev, config.physics_substeps, config.torque_bits,
            config.assembly_check_every) == (1, 1, 2, 1)
    assert device_config(torque_bits=32).torque_bits == 32


def test_backward_difference_of_exact_positions_without_an_encoder():
    """No encoder: the driver differences the true positions over the period."""
    period = 1e-3
    sensor = VelocitySensor('backward_difference', period, [TAU_COUNT])
    got = [sensor.update(np.array([9.0]), np.array([q]), None) for q in (0.5, 0.5025, 0.5)]
    assert got[0].tolist() == [0.0]
    assert got[1][0] == pytest.approx(2.5) and got[2][0] == pytest.approx(-2.5)


def test_a_dac_refuses_limits_it_cannot_span():
    for limits in ([2.0, 0.0], [2.0, -1.0]):
        with pytest.raises(ValueError):
            TorqueDac(np.array(limits), 12)
    dac = TorqueDac(np.array([0.5, 0.5]), 4)          # steps of 2 * 0.5 / 16 = 1/16 N m
    assert dac([0.1, -0.49]).tolist() == [0.125, -0.5]


def test_the_hand_on_a_moving_handle_follows_its_ode_on_every_axis():
    """Against a fine explicit RK4 of m xdd = F_u - k (x - p) - b (xd - pd), p = p0 + u t.

    The handle moves at a constant velocity u (different per axis) and the push differs per
    axis: the implicit midpoint at 1 ms follows the fine solution's force to 1 %, and the
    coupling adds each axis's force to its own total.
    """
    model = HandModel(mass=0.3, stiffness=500.0, damping=5.0)
    p0, u = np.array([0.01, -0.02, 0.03]), np.array([0.05, -0.02, 0.01])
    push = np.array([2.0, -1.0, 5.0])
    hand = Hand(model, p0)
    hand.push = push.tolist()
    h, steps = 1e-3, 200
    forces = []
    for k in range(steps):
        hand.total = [0.0, 0.0, 0.0]
        forces.append(hand.coupling((p0 + u * k * h).tolist(), u.tolist(), h))
        assert hand.total == forces[-1]
    # the reference: RK4 at 1e-6 s of the same ODE, from rest at p0
    m, kk, b = model.mass, model.stiffness, model.damping
    x, v, fine = p0.copy(), np.zeros(3), []
    dt = 1e-6

    def acc(t, x, v):
        return (push - kk * (x - (p0 + u * t)) - b * (v - u)) / m
    for n in range(int(steps * h / dt)):
        t = n * dt
        k1x, k1v = v, acc(t, x, v)
        k2x, k2v = v + 0.5 * dt * k1v, acc(t + 0.5 * dt, x + 0.5 * dt * k1x, v + 0.5 * dt * k1v)
        k3x, k3v = v + 0.5 * dt * k2v, acc(t + 0.5 * dt, x + 0.5 * dt * k2x, v + 0.5 * dt * k2v)
        k4x, k4v = v + dt * k3v, acc(t + dt, x + dt * k3x, v + dt * k3v)
        x = x + dt / 6 * (k1x + 2 * k2x + 2 * k3x + k4x)
        v = v + dt / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        if (n + 1) % int(h / dt) == 0:
            fine.append(kk * (x - (p0 + u * (t + dt))) + b * (v - u))
    forces, fine = np.array(forces), np.array(fine)
    scale = np.abs(fine).max(axis=0)
    assert np.all(np.abs(forces[50:] - fine[50:]).max(axis=0) < 0.01 * scale), (
        np.abs(forces - fine).max(axis=0), scale)
