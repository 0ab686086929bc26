"""Controllers in the coordinates of the operating point: bumpless from rest anywhere.

No term of a control law depends on the absolute joint angles, so a loop that takes over a
device resting away from home (efforts reported 0, as at power-up) starts with the torque
that holds it there against gravity and does not move it: the PIDs, the LQR, and the PIDs
that stand in for the LQR until its model comes. Before, the PIDs' proportional term
Kp (b r - y) kicked by Kp (1 - b) r: +-2 N m on every motor for 120+ ms, 62 mrad of motion.
"""

import numpy as np
import pytest

from loops import wall_loop
from tau_haptics_ros import dynamics, kinematics
from tau_haptics_ros.control.config import build_controller, load_params
from tau_haptics_ros.control.loop import WallLoop
from tau_haptics_ros.linear import linearize
from tau_haptics_ros.resources import config_path
from tau_haptics_ros.sim.closed_loop import run_device
from tau_haptics_ros.sim.device import VirtualDevice, WrenchProfile

#: m, rad: rest poses off home (the second at the edge of TAU's workspace box)
POSES = {'off_home': np.array([0.02, -0.01, 0.015, 0.05, -0.03, 0.04]),
         'corner': np.array([-0.025, 0.025, -0.025, -0.17, 0.17, -0.17])}
SECONDS = 0.3


def _take_over(tau, kind, rest_pose, wall_pose):
    """Run the loop from rest at ``rest_pose``, zero efforts reported; return what it did.

    ``kind``: 'pid', 'lqr' (designed on the model at the wall's pose) or 'standin' (the
    LQR without a model: its PIDs hold).
    """
    q_rest = kinematics.inverse_kinematics(tau, rest_pose)
    if kind == 'lqr':
        loop = wall_loop(tau, linearize(tau, kinematics.inverse_kinematics(tau, wall_pose)),
                         'lqr')
    else:
        loop = WallLoop(tau, load_params(config_path(
            'pid.yaml' if kind == 'pid' else 'lqr.yaml')))
    loop.set_target_pose(wall_pose)
    device = VirtualDevice(tau, loop.period, q0=q_rest)
    torques = []

    def command(q, qd, t):
        out = loop.command(q, qd, t, effort=np.zeros(6))
        torques.append(out.copy())
        return out
    record = run_device(device, command, SECONDS)
    hold = dynamics.equilibrium_torque(tau, q_rest)
    return loop, np.array(torques), record, q_rest[tau.actuated_idx], hold


@pytest.mark.parametrize('where', sorted(POSES))
@pytest.mark.parametrize('kind', ['pid', 'lqr', 'standin'])
def test_taking_over_at_rest_off_home_holds_still(tau, kind, where):
    """The wall where the device rests: the first torque holds it, and it does not move."""
    pose = POSES[where]
    loop, torques, record, q_a, hold = _take_over(tau, kind, pose, pose)
    assert loop.mode == ('waiting_for_model' if kind == 'standin' else 'holding')
    assert loop.fallback == (kind == 'standin')
    # the first command is gravity holding of the measured state: bumpless from rest
    assert np.abs(torques[0] - hold).max() < 1e-6, (torques[0], hold)
    # and the device stays (the kick moved it 62 mrad; gravity is held, nothing pushes)
    assert np.abs(record['q'] - q_a).max() < 1e-6
    assert np.abs(torques).max() < 1.99 and np.abs(torques - hold).max() < 1e-3


@pytest.mark.parametrize('kind', ['pid', 'standin'])
def test_a_wall_elsewhere_is_approached_without_saturating(tau, kind):
    """At rest off home, the wall at home: the approach starts from gravity holding."""
    loop, torques, record, q_a, hold = _take_over(tau, kind, POSES['off_home'], np.zeros(6))
    assert np.abs(torques[0] - hold).max() < 1e-3          # at most a period's step ahead
    assert not (np.abs(torques) >= 1.99).any()             # no motor at its limit
    # the reference moves at the bounded speed: the joints follow it, never ahead of it
    speed = load_params(config_path('pid.yaml'))['setpoint_speed']
    moved = np.abs(record['q'] - q_a).max(axis=1)
    assert moved[-1] > 0.5 * speed * SECONDS and (moved <= speed * record['t'] + 1e-3).all()


def test_the_pid_law_does_not_depend_on_the_absolute_angles(tau, model):
    """The same PIDs, reset at r and at r + s, driven with q and q + s: the same torques."""
    params = load_params(config_path('pid.yaml'))
    shift = np.array([0.3, -0.2, 0.25, -0.1, 0.15, 0.05])
    r = np.array([0.01, -0.02, 0.0, 0.03, -0.01, 0.02])
    rng = np.random.default_rng(3)
    q = r + 1e-3 * rng.standard_normal((40, 6))
    outs = []
    for s in (np.zeros(6), shift):
        pid = build_controller(params, model)
        pid.set_feedforward(np.full(6, 0.1))
        pid.reset(r + s, q=q[0] + s, qd=np.zeros(6), tau=np.full(6, 0.1))
        out = []
        for k, qk in enumerate(q):
            if k == 20:
                pid.track(r + s + 0.002)          # a reference move through the weights
            out.append(pid.step(qk + s, np.zeros(6), 1e-3 * k))
        outs.append(np.array(out))
    assert np.abs(outs[0]).max() > 0.2                       # the law did something
    assert np.allclose(outs[0], outs[1], rtol=0, atol=1e-9)
    # at rest at the set-point with a zero integral, the output is the feed-forward
    pid = build_controller(params, model)
    pid.set_feedforward(np.full(6, 0.1))
    pid.reset(r + shift, q=r + shift)
    assert np.allclose(pid.step(r + shift, np.zeros(6), 0.0), 0.1, rtol=0, atol=1e-12)


def test_a_push_on_a_wall_off_home_started_there(tau):
    """The paper's push on a wall 20 mm off home, the device started at rest there.

    The PIDs deviated 3.7e-2 rad with the kick; now 1.6e-4 rad, and the LQR 3.7e-5 rad.
    """
    pose = np.array([0.02, 0.0, 0.0, 0.0, 0.0, 0.0])
    q_rest = kinematics.inverse_kinematics(tau, pose)
    worst = {}
    for kind in ('pid', 'lqr'):
        loop = wall_loop(tau, linearize(tau, q_rest), kind)
        loop.set_target_pose(pose)
        device = VirtualDevice(tau, loop.period, q0=q_rest,
                               profile=WrenchProfile.step(5.0, 0.05, 0.30))
        record = run_device(device, lambda q, qd, t: loop.command(q, qd, t, effort=np.zeros(6)),
                            0.5)
        assert not loop.faults
        worst[kind] = np.abs(record['q'] - q_rest[tau.actuated_idx]).max()
    assert worst['pid'] < 5e-4 and worst['lqr'] < 1e-4, worst
