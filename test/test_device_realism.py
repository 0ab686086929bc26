"""The virtual prototype as the real device: each effect of DeviceConfig, on TAU.

Ideal stays the device as it was (its positions against numbers recorded before these
effects existed, every ideal configuration bit for bit the same); each effect is then
checked on its own against what it must do: readings are encoder levels, the velocity is a
count difference, a torque acts exactly d periods late, friction holds below its level and
opposes motion above it, a joint stops at its limit, the hand transmits the user's push,
the DAC has 4/4096 N m steps, and a push that throws TAU into another assembly mode is
reported.
"""

import pathlib
import re

import numpy as np
import pytest

from tau_haptics_ros import dynamics, kinematics
from tau_haptics_ros.mechanism import Mechanism
from tau_haptics_ros.resources import urdf_path
from tau_haptics_ros.sim.closed_loop import run_closed_loop, run_device
from tau_haptics_ros.sim.device import (PRESETS, DeviceConfig, DeviceConfigError,
                                        VirtualDevice, WrenchProfile, device_config)

TAU_COUNT = 2 * np.pi / (4096 * 80)     # rad: one encoder count at a TAU joint

#: The actuated q at sample 300 of ``_pd_run`` (substeps 1) made with the device before
#: DeviceConfig existed (commit 980d02a). Whole-record digests were kept beside it until a
#: machine of another CPU (AMD EPYC, 2026-12-17) gave other digests with this q bit for bit:
#: rounding in the TCP pose and residual differs between Eigen's vector paths. The ideal
#: device must still give this q to 1e-12 rad, and every ideal configuration the same
#: record as the default device bit for bit.
BEFORE_Q300 = ['0x1.4a1c8687a3921p-11', '-0x1.a68a0c42a7227p-11', '0x1.956cbd6664c56p-12',
               '0x1.92937cf8608bap-14', '-0x1.0a6329602cf19p-10', '-0x1.40dfeb2d5a7cbp-10']


def _motor(mech, name):
    """Return the unit vector of the named motor in command (actuated-joint) order."""
    return np.eye(len(mech.actuated_joints))[mech.actuated_joints.index(name)]


def _pd(mech, kp=400.0, kd=4.0):
    """Return a joint PD about home with gravity compensation (its own gains, no file)."""
    hold = dynamics.equilibrium_torque(mech, mech.q_home)
    q_sp = mech.q_home[mech.actuated_idx].copy()

    def command(q, qd, t):
        return hold + kp * (q_sp - q) - kd * qd
    return command


def _pd_run(mech, substeps, config):
    device = VirtualDevice(mech, 1e-3, substeps, profile=WrenchProfile.step(5.0, 0.05, 0.30),
                           config=config)
    return run_device(device, _pd(mech), 0.6 if substeps == 1 else 0.1)


@pytest.mark.parametrize('substeps', [1, 4])
def test_ideal_is_the_device_as_it_was_bit_for_bit(tau, substeps):
    runs = [_pd_run(tau, substeps, c) for c in (None, 'ideal', PRESETS['ideal'],
                                                DeviceConfig())]
    if substeps == 1:
        before = np.array([float.fromhex(x) for x in BEFORE_Q300])
        assert np.abs(runs[0]['q'][300] - before).max() <= 1e-12
    for other in runs[1:]:
        for key in ('t', 'q', 'qd', 'tau', 'tcp', 'wrench', 'q_meas', 'qd_meas', 'applied',
                    'tcp_wrench', 'at_stops'):
            assert np.array_equal(runs[0][key], other[key]), key
    rec = runs[0]
    # the ideal record's new columns: the truth, the saturated command, the profile
    assert np.array_equal(rec['q_meas'], rec['q']) and np.array_equal(rec['qd_meas'], rec['qd'])
    assert np.array_equal(rec['applied'][:-1], np.clip(rec['tau'][:-1], -2.0, 2.0))
    assert np.array_equal(rec['tcp_wrench'][:-1], rec['wrench'][:-1])
    assert not rec['at_stops'].any() and rec['stop_events'] == 0
    assert rec['assembly_changed'] is None


def test_measured_positions_are_encoder_levels(tau):
    """Every reading is q_home + (n + 1/2) counts, within half a count of the truth."""
    record = _pd_run(tau, 1, device_config(encoder_counts_per_rev=4096,
                                           velocity='backward_difference'))
    ref = tau.q_home[tau.actuated_idx]
    levels = (record['q_meas'] - ref) / TAU_COUNT - 0.5
    assert np.abs(levels - np.round(levels)).max() < 1e-6
    assert np.abs(record['q_meas'] - record['q']).max() <= 0.5 * TAU_COUNT * (1 + 1e-9)
    assert np.abs(record['q'] - ref).max() > 20 * TAU_COUNT          # it did move
    # the driver's velocity: the count difference over the period, never the true one
    counts = np.round(levels)
    expected = np.diff(counts, axis=0) * TAU_COUNT / 1e-3
    assert np.allclose(record['qd_meas'][1:], expected, rtol=1e-12, atol=1e-12)
    assert record['qd_meas'][0].tolist() == [0.0] * 6
    assert not np.array_equal(record['qd_meas'], record['qd'])
    # the controller got the measured state: the commands differ from the ideal run's
    assert not np.array_equal(record['tau'], _pd_run(tau, 1, None)['tau'])


@pytest.mark.parametrize('delay', [0, 1, 3])
def test_a_torque_acts_exactly_delay_periods_later(tau, delay):
    """An impulse commanded at period 20 moves the device from sample 21 + delay on."""
    hold = dynamics.equilibrium_torque(tau, tau.q_home)
    kick = 0.5 * _motor(tau, 'chain2_azimuth')
    cfg = device_config(delay_samples=delay)
    quiet, kicked = VirtualDevice(tau, config=cfg), VirtualDevice(tau, config=cfg)
    moved = None
    for k in range(30):
        quiet.advance(hold)
        applied = kicked.advance(hold + kick if k == 20 else hold)
        assert np.array_equal(applied, hold + kick if k == 20 + delay else hold)
        if moved is None and not np.array_equal(quiet.q, kicked.q):
            moved = k + 1                         # the sample after period k
    assert moved == 21 + delay
    # the line starts filled with the first command: no sag while the first torques fly
    late, now = VirtualDevice(tau, config=cfg), VirtualDevice(tau)
    for _ in range(5):
        late.advance(hold)
        now.advance(hold)
    assert np.array_equal(late.q, now.q)


def test_jitter_starts_the_new_torque_late_and_needs_substeps(tau):
    with pytest.raises(DeviceConfigError, match='jitter: 0.5 needs physics_substeps > 1'):
        VirtualDevice(tau, config=device_config(jitter=0.5))
    hold = dynamics.equilibrium_torque(tau, tau.q_home)
    step = hold + 0.5 * _motor(tau, 'chain1_azimuth')
    runs = {}
    for jitter in (0.0, 1.0):
        dev = VirtualDevice(tau, config=device_config(jitter=jitter, physics_substeps=8,
                                                      seed=3))
        dev.advance(hold)
        dev.advance(step)                         # a new torque, late by up to a period
        j = tau.joint_index('chain1_azimuth')
        runs[jitter] = dev.q[j] - tau.q_home[j]
    assert 0 < runs[1.0] < runs[0.0]


def _moving(tau, config, kick, periods):
    hold = dynamics.equilibrium_torque(tau, tau.q_home)
    dev = VirtualDevice(tau, config=config)
    for _ in range(periods):
        dev.advance(hold + kick)
    return dev.q - tau.q_home


def test_friction_holds_below_its_level(tau):
    """Torques below 0.05 N m on the motors (gravity compensated): no motion beyond a creep.

    The creep measured is of the order of 1e-19 rad over 1 s (the stick forces are exact
    for the Euler prediction; what remains is the RK4 step's second-order change); the test
    allows 1e-12 rad, 1e-7 counts. The same torques without friction move the device by
    more than 10 mrad.
    """
    below = np.array([0.04, -0.03, 0.045, 0.0, -0.04, 0.02])
    held = _moving(tau, device_config(coulomb_friction=True), below, 1000)
    assert np.abs(held).max() < 1e-12
    free = _moving(tau, None, below, 1000)
    assert np.abs(free[tau.actuated_idx]).max() > 1e-2


def test_friction_opposes_motion_above_its_level(tau):
    """0.1 N m on a motor with 0.05 N m of friction moves as 0.05 N m would without it."""
    j = tau.joint_index('chain2_azimuth')
    push = 0.1 * _motor(tau, 'chain2_azimuth')
    rubbed = _moving(tau, device_config(coulomb_friction=True), push, 200)[j]
    net = _moving(tau, None, push / 2, 200)[j]
    full = _moving(tau, None, push, 200)[j]
    assert 0 < rubbed < full
    assert rubbed == pytest.approx(net, rel=0.02)


def test_friction_stops_a_sliding_motor_in_its_time(tau):
    """A motor sliding at 0.1 rad/s stops after M v0 / F (M its inertia through the chain)."""
    hold = dynamics.equilibrium_torque(tau, tau.q_home)
    name = 'chain3_azimuth'
    j = tau.actuated_joints.index(name)
    v0 = kinematics.tangent_basis(tau, tau.q_home) @ (0.1 * _motor(tau, name))
    sim = dynamics.Simulator(tau, dt=1e-3, v0=v0, friction=tau.model.friction)
    speeds = []
    for _ in range(400):
        sim.advance(hold)
        speeds.append(sim.v[tau.joint_index(name)])
    inverse_mass = np.linalg.inv(dynamics.reduced_mass_matrix(tau, tau.q_home))[j, j]
    expected = 0.1 / (inverse_mass * 0.05)       # s
    stopped = 1e-3 * (1 + next(k for k, v in enumerate(speeds) if abs(v) < 1e-9))
    assert stopped == pytest.approx(expected, rel=0.1)
    assert np.all(np.diff(speeds[:int(0.8 * expected / 1e-3)]) < 0)   # it decelerates
    assert np.abs(speeds[int(1.2 * expected / 1e-3):]).max() < 1e-9   # and stays


def _limited(text, joint, upper):
    pattern = re.compile(r'(<joint name="%s" type="revolute">.*?<limit lower="[^"]*") '
                         r'upper="[^"]*"' % joint, re.S)
    text, count = pattern.subn(r'\g<1> upper="%r"' % upper, text)
    assert count == 1, joint
    return text


@pytest.fixture(scope='module')
def tau_limited(tmp_path_factory):
    """TAU with chain1_azimuth stopped at +0.02 rad and chain2_elbow at home + 0.01 rad."""
    text = pathlib.Path(urdf_path()).read_text()
    text = _limited(text, 'chain1_azimuth', 0.02)
    text = _limited(text, 'chain2_elbow', 0.01)
    path = tmp_path_factory.mktemp('stops') / 'tau_limited.urdf'
    path.write_text(text)
    return Mechanism.from_urdf(path)


@pytest.mark.parametrize('joint, limit', [('chain1_azimuth', 0.02), ('chain2_elbow', 0.01)])
def test_a_joint_driven_to_its_limit_stops_there(tau_limited, joint, limit):
    """A joint driven into its stop stops there; without stops it goes through.

    Driven at 0.3 N m into its stop for 0.5 s, a joint (a motor, or a passive joint of a
    closed chain) passes its limit by less than 1e-6 rad.
    """
    mech = tau_limited
    j = mech.joint_index(joint)
    hold = dynamics.equilibrium_torque(mech, mech.q_home)
    if j in mech.actuated_idx:
        drive = 0.3 * (mech.actuated_idx == j)
    else:                     # the motors that open the passive joint the most, that way
        row = kinematics.tangent_basis(mech, mech.q_home)[j]
        drive = 0.3 * np.sign(row) * (np.abs(row) > 0.3 * np.abs(row).max())
    results = {}
    for stops in (False, True):
        dev = VirtualDevice(mech, config=device_config(joint_stops=stops))
        highest = -np.inf
        for _ in range(500):
            dev.advance(hold + drive)
            highest = max(highest, dev.q[j])
        results[stops] = (highest, dev)
    assert results[False][0] > limit + 0.1
    highest, dev = results[True]
    assert limit - 1e-3 < highest < limit + 1e-6
    assert joint in dev.at_stops and dev.n_at_stops == len(dev.at_stops)
    assert dev.stop_events >= 1
    assert np.abs(kinematics.closure_residual(mech, dev.q)).max() < 1e-6


def test_the_hand_transmits_the_push_in_steady_state(tau):
    """A stiff PD holds the handle; the hand pushing with 5 N along z hands over 5 N."""
    push = WrenchProfile.step(5.0, 0.0, 10.0)
    cfg = device_config(hand={'mass': 0.3, 'stiffness': 500.0, 'damping': 5.0})
    record = run_device(VirtualDevice(tau, profile=push, config=cfg), _pd(tau, 2000.0, 40.0),
                        1.5)
    force = record['tcp_wrench'][:, :3]
    assert force[-200:, 2] == pytest.approx(5.0, rel=2e-3)
    assert np.abs(force[-200:, :2]).max() < 1e-2
    assert force[0, 2] < 0.1 and force[:100, 2].max() > 5.0      # it rings up, not a step
    assert np.array_equal(record['wrench'][:, 2], np.full(len(force), 5.0))   # the push


def test_dac_steps_in_the_device(tau):
    record = run_device(VirtualDevice(tau, config=device_config(torque_bits=12)),
                        _pd(tau), 0.05)
    codes = record['applied'] / (4 / 4096)
    assert np.array_equal(codes, np.round(codes)) and np.abs(codes).max() <= 2048
    # the nearest code to each command (the last row repeats: no period follows it)
    assert np.abs(record['applied'][:-1] - record['tau'][:-1]).max() <= 2 / 4096 + 1e-15


def test_a_joint_torque_disturbance_is_not_the_motors(tau):
    """It adds to the command like a torque, but no limit or DAC applies to it."""
    hold = dynamics.equilibrium_torque(tau, tau.q_home)
    extra = np.array([0.3, 0.0, 0.0, 0.0, -0.2, 0.0])
    dist, summed = VirtualDevice(tau), VirtualDevice(tau)
    for _ in range(10):
        dist.advance(hold, joint_torque=extra)
        summed.advance(hold + extra)
    assert np.array_equal(dist.q, summed.q)
    first = _motor(tau, 'chain1_azimuth')
    big = np.where(first > 0, 1.9, hold)
    over, capped = (VirtualDevice(tau, config=device_config(torque_bits=12))
                    for _ in range(2))
    for _ in range(10):
        applied = over.advance(big, joint_torque=0.5 * first)
        capped.advance(big + 0.5 * first)
    assert applied @ first == pytest.approx(1.9, abs=4 / 4096)   # the motor's part only
    j = tau.joint_index('chain1_azimuth')
    assert over.q[j] > capped.q[j]


def test_assembly_branch_is_one_over_the_workspace_near_home(tau):
    home = kinematics.assembly_branch(tau, tau.q_home)
    assert home.tolist() == [1]                   # TAU: one closure group
    q = tau.q_home
    for pose in kinematics.workspace_grid(levels=2):
        q = kinematics.inverse_kinematics(tau, pose, q)
        assert np.array_equal(kinematics.assembly_branch(tau, q), home), pose


@pytest.mark.parametrize('force, changes', [(10.0, False), (35.0, True)])
def test_a_hard_push_throws_tau_into_another_assembly_mode(tau, force, changes):
    """A saturated PD holds 10 N along z; 35 N change TAU's assembly, and the device says so.

    35 N throw TAU through a singularity (our notes: from about 30 N).
    """
    hold = dynamics.equilibrium_torque(tau, tau.q_home)
    q_sp = tau.q_home[tau.actuated_idx]

    def command(q, qd, t):
        return np.clip(hold + 200.0 * (q_sp - q) - 2.0 * qd, -2.0, 2.0)
    cfg = device_config(assembly_check=True, assembly_check_every=5)
    device = VirtualDevice(tau, profile=WrenchProfile.step(force, 0.0, 0.25), config=cfg)
    record = run_device(device, command, 0.3)
    assert device.start_branch.tolist() == [1]
    assert device.assembly_changed is changes
    if changes:
        assert 0.05 < record['assembly_changed'] < 0.3
        assert record['assembly_changed'] == device.assembly_changed_at
    else:
        assert record['assembly_changed'] is None


def test_realistic_survives_a_breakthrough(tau):
    """The realistic device survives a 40 N breakthrough, finite and closed.

    40 N along z against gravity compensation alone throws TAU through singular
    configurations (passive joints far past 100 rad/s), into its stops and another assembly
    mode: the realistic device stays finite and closed (the passive joints' bearing inertia
    keeps the URDF's ball joint regular at its gimbal lock), and the mechanism's own model
    is left without that inertia.
    """
    hold = dynamics.equilibrium_torque(tau, tau.q_home)
    device = VirtualDevice(tau, profile=WrenchProfile.step(40.0, 0.05, 0.30),
                           config='realistic')
    fastest = 0.0
    for _ in range(600):
        device.advance(hold)
        fastest = max(fastest, np.abs(device.v).max())
    assert fastest > 100.0
    assert np.all(np.isfinite(device.q)) and np.abs(device.q).max() < 3.1 + 1e-3
    assert np.abs(kinematics.closure_residual(tau, device.q)).max() < 1e-4
    assert device.stop_events >= 1 and device.assembly_changed
    assert not tau.model.armature[tau.passive_idx].any()
    assert device.sim._model.armature[tau.passive_idx].tolist() == [1e-6] * 6


def test_assembly_branch_handles_a_redundant_closure():
    """A planar four-bar closed in 3-D (3 closure rows, 2 passive joints): +1 at home."""
    four = Mechanism.from_urdf(pathlib.Path(__file__).parent / 'urdf' / 'fourbar.urdf')
    assert kinematics.assembly_branch(four, four.q_home).tolist() == [1]
    assert kinematics.assembly_branch(four, np.full(four.nv, np.nan)).tolist() == [0]


def test_realistic_runs_closed_loop_and_records_what_acted(tau):
    """The realistic preset end to end: the record's true and measured states, torques."""
    from tau_haptics_ros.control.config import build_controller, load_params
    from tau_haptics_ros.linear import linearize
    from tau_haptics_ros.resources import config_path
    pid = build_controller(load_params(config_path('pid.yaml')), linearize(tau))
    pid.reset(tau.q_home[tau.actuated_idx])
    record = run_closed_loop(tau, pid, 0.1, wrench=WrenchProfile.step(5.0, 0.02, 0.08),
                             config='realistic')
    assert np.all(np.isfinite(record['q'])) and record['closure_residual'] < 1e-6
    assert np.abs(record['q'] - tau.q_home[tau.actuated_idx]).max() < 1e-3
    assert not np.array_equal(record['q_meas'], record['q'])
    # one period of delay and the DAC: what acted at k is the DAC of the command at k - 1
    dac = np.clip(np.round(record['tau'] / (4 / 4096)), -2048, 2047) * (4 / 4096)
    assert np.array_equal(record['applied'][1:-1], dac[:-2])
    assert np.array_equal(record['applied'][0], dac[0])
    # with the hand, the TCP gets the coupling force, not the push as a step
    assert record['tcp_wrench'][25, 2] < record['wrench'][25, 2]
