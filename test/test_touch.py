"""The plane wall (wall_mode: plane): free motion, contact, sliding and release (issue 14).

The touch scenario (sim/touch.py) runs the wall loop against the virtual device with the
user's hand: approach at 50 mm/s from 20 mm, press with 5 N, slide 10 mm, pull away.
"""

import numpy as np
import pytest

from tau_haptics_ros.control.base import ControllerError
from tau_haptics_ros.control.config import validate_params
from tau_haptics_ros.control.wall import PlaneWall, Proxy, ProxySettings, bare_device
from tau_haptics_ros.sim.scenario import run_experiment
from tau_haptics_ros.sim.touch import (APPROACH_SPEED, SLIDE_M, run_touch, touch_metrics,
                                       touch_params)

#: N: the largest force the hand may need on the free side: the proxy's damping at the
#: approach speed (10 N s/m x 50 mm/s = 0.5 N), its 0.5 kg accelerating the hand's start,
#: and the pull just past the release threshold (0.5 N), with margin.
FREE_FORCE_N = 1.0
#: m: Table II's largest TCP deviation under the 5 N push.
TABLE_II_M = 1e-3


@pytest.fixture(scope='module')
def lqr_touch(tau):
    record, loop, script = run_touch(tau, 'lqr')
    return record, loop, touch_metrics(record, loop, tau)


@pytest.fixture(scope='module')
def pid_touch(tau):
    record, loop, script = run_touch(tau, 'pid')
    return record, loop, touch_metrics(record, loop, tau)


def _distance(record):
    return (np.asarray(record['tcp'])[:, :3] - record['wall_point']) @ record['normal']


@pytest.mark.parametrize('which', ['lqr_touch', 'pid_touch'])
def test_one_engagement_and_one_release_per_approach(which, request):
    record, loop, metrics = request.getfixturevalue(which)
    assert metrics['engagements'] == 1 and metrics['releases'] == 1
    engaged = np.asarray(record['engaged'], dtype=int)
    assert np.count_nonzero(np.diff(engaged) == 1) == 1      # no chatter in the record
    assert np.count_nonzero(np.diff(engaged) == -1) == 1
    assert metrics['stable'] and not metrics['faults']
    assert metrics['saturated_fraction'] < 0.005        # the impact's braking, a few periods


@pytest.mark.parametrize('which', ['lqr_touch', 'pid_touch'])
def test_contact_holds_the_penetration_within_table_ii(which, request):
    record, loop, metrics = request.getfixturevalue(which)
    distance = _distance(record)
    phase = np.asarray(record['phase'])
    press = phase == 'press'
    assert press.sum() > 400
    # the impact at 50 mm/s and the whole 5 N press: behind the plane by less than 1 mm
    assert metrics['max_penetration_mm'] < TABLE_II_M * 1e3
    assert -distance[press].min() < TABLE_II_M
    # the press reached the wall: the hand's 5 N, held there (not the free side's 0.5 N)
    assert metrics['press_force_n'] == pytest.approx(5.0, abs=0.3)
    # once the impact is braked, the press moves the TCP by microns only
    late = np.flatnonzero(press)[len(np.flatnonzero(press)) // 2:]
    assert np.abs(distance[late]).max() < 0.05e-3


@pytest.mark.parametrize('which', ['lqr_touch', 'pid_touch'])
def test_free_motion_costs_the_hand_no_more_than_the_stated_force(which, request):
    record, loop, metrics = request.getfixturevalue(which)
    assert 0.3 < metrics['free_motion_force_n'] <= FREE_FORCE_N
    # the handle moved with the hand: 20 mm in, 20 mm out
    distance = _distance(record)
    assert distance.min() < 0.0 < 0.019 < distance[-1]


def test_apparent_mass_and_damping_are_the_proxys_not_the_devices(tau, lqr_touch):
    record, loop, metrics = lqr_touch
    assert metrics['apparent_mass_kg'] == pytest.approx(0.5, rel=0.2)
    assert metrics['apparent_damping_n_s_per_m'] == pytest.approx(10.0, rel=0.1)
    masses, _ = bare_device(tau, record['q_start'])
    assert masses.min() > 3.0 and masses.max() > 11.0     # 3.1 .. 12.2 kg at home
    assert metrics['apparent_mass_kg'] < masses.min() / 5


def test_sliding_moves_the_tcp_along_the_plane(lqr_touch):
    record, loop, metrics = lqr_touch
    assert metrics['slide_mm'] == pytest.approx(SLIDE_M * 1e3, abs=1.0)
    phase = np.asarray(record['phase'])
    slide = phase == 'slide'
    assert np.abs(_distance(record)[slide]).max() < 0.05e-3     # on the plane all along
    # frictionless: the tangential force is the proxy's damping at the slide's speed
    assert metrics['slide_force_n'] < 0.5


def test_metrics_follow_the_proxy_parameters(tau):
    # a heavier proxy is felt heavier, and a wall that never lets go is never released
    params = touch_params(tau, 'lqr', **{'wall.proxy_mass': 2.0, 'wall.release_force': 50.0})
    record, loop, script = run_touch(tau, 'lqr', params=params)
    metrics = touch_metrics(record, loop)
    assert metrics['apparent_mass_kg'] == pytest.approx(2.0, rel=0.2)
    assert metrics['engagements'] == 1 and metrics['releases'] == 0


def test_point_mode_is_unchanged(tau):
    # wall_mode point ignores the plane's parameters: the paper's run, bit for bit
    base, _ = run_experiment(tau, 'lqr', push={'force_n': 5.0, 'start_s': 0.01,
                                               'stop_s': 0.05, 'duration_s': 0.06, 'axis': 2})
    from tau_haptics_ros.sim.scenario import params_for
    params = {**params_for(tau, 'lqr'), 'wall_mode': 'point', 'wall.proxy_mass': 3.0,
              'wall.orientation': 'free'}
    same, loop = run_experiment(tau, 'lqr', params=params,
                                push={'force_n': 5.0, 'start_s': 0.01, 'stop_s': 0.05,
                                      'duration_s': 0.06, 'axis': 2})
    assert np.array_equal(base['tau'], same['tau']) and np.array_equal(base['q'], same['q'])
    assert loop.touch is None and 'wall' not in loop.status()


def test_plane_parameters_are_validated():
    with pytest.raises(ControllerError, match=r"wall_mode: 'wall', expected one of 'point'"):
        validate_params({'wall_mode': 'wall'})
    with pytest.raises(ControllerError, match=r"wall.orientation: 'loose'.*'hold', 'free'"):
        validate_params({'wall.orientation': 'loose'})
    with pytest.raises(ControllerError, match=r'wall.proxy_mass: 0.0 is outside .* kg'):
        validate_params({'wall.proxy_mass': 0.0})


def test_proxy_engages_and_releases_once_with_hysteresis():
    wall = PlaneWall([0, 0, 0, 0, 0, 0])
    settings = ProxySettings()
    proxy = Proxy(wall, settings, [0, 0, 0.001], np.eye(3), 1e-3)
    proxy.stop_accel = None                         # a hard stop (no braking)
    push = np.array([0, 0, -2.0, 0, 0, 0])
    for _ in range(300):
        proxy.step(push)
    assert proxy.engaged and proxy.engagements == 1 and proxy.distance == 0.0
    # a force wobbling about zero at the wall (a hand letting go): no chatter
    for k in range(300):
        proxy.step(np.array([0, 0, 0.4 * np.sin(k * 0.3), 0, 0, 0]))
    assert proxy.engaged and proxy.engagements == 1 and proxy.releases == 0
    # sliding along the plane while pressed: the normal stays on the plane
    for _ in range(200):
        proxy.step(np.array([1.0, 0, -3.0, 0, 0, 0]))
    assert proxy.position[0] > 1e-3 and proxy.distance == 0.0
    # a pull past the threshold releases; pressing again right away is not a new approach
    for _ in range(3):
        proxy.step(np.array([0, 0, 1.0, 0, 0, 0]))
    assert not proxy.engaged and proxy.releases == 1
    for _ in range(50):
        proxy.step(np.array([0, 0, -1.0, 0, 0, 0]))
    assert proxy.engagements == 1 and proxy.distance >= 0.0
    # a real new approach (off by more than rearm_distance first) counts again
    for _ in range(300):
        proxy.step(np.array([0, 0, 1.0, 0, 0, 0]))
    assert proxy.distance > settings.rearm_distance
    for _ in range(600):
        proxy.step(push)
    assert proxy.engagements == 2 and proxy.releases == 1


def test_a_proxy_outside_the_box_comes_in_and_never_jumps():
    """The box stops the proxy going on out; one taken over outside it is not moved to it.

    The ninth wall's user started 4 mm outside the box: the proxy was clipped onto the box in
    its first period, the reference jumped 4 mm, and chain3_elevation's torque stayed at its
    limit for 0.23 s of the approach (the LQR's wall and the realistic PIDs' were then lost).
    """
    wall = PlaneWall([0, 0, 0, 0, 0, 0])
    box = (np.zeros(3), np.full(3, 0.05))
    proxy = Proxy(wall, ProxySettings(), [0.054, 0, 0.02], np.eye(3), 1e-3, box=box)
    proxy.step(np.zeros(6))
    assert proxy.position.tolist() == [0.054, 0, 0.02]         # at rest where it was
    for _ in range(100):                                       # pushed on out along +x
        proxy.step(np.array([1.0, 0, 0, 0, 0, 0]))
    assert proxy.position[0] == 0.054 and proxy.velocity[0] == 0.0
    for _ in range(300):                                       # pulled in, it comes in
        proxy.step(np.array([-1.0, 0, 0, 0, 0, 0]))
    assert proxy.position[0] < 0.05
    for _ in range(1000):                                      # and the box holds it now
        proxy.step(np.array([1.0, 0, 0, 0, 0, 0]))
    assert proxy.position[0] == 0.05


def test_impact_is_braked_at_the_bounded_deceleration():
    wall = PlaneWall([0, 0, 0, 0, 0, 0])
    proxy = Proxy(wall, ProxySettings(damping=0.0), [0, 0, 0.0005], np.eye(3), 1e-3)
    proxy.stop_accel = 2.0                          # m/s^2
    proxy.velocity = np.array([0, 0, -APPROACH_SPEED])
    depth = 0.0
    for _ in range(200):
        proxy.step(np.zeros(6))
        depth = max(depth, -proxy.distance)
        assert np.abs(proxy.acceleration).max() <= 2.0 + 1e-9
    assert depth == pytest.approx(APPROACH_SPEED ** 2 / (2 * 2.0), rel=0.1)
    assert proxy.distance == 0.0 and not proxy.braking and proxy.engagements == 1


@pytest.mark.parametrize('kind', ['lqr', 'pid'])
def test_realistic_device_touch(tau, kind):
    # encoder counts, the driver's velocity, a period of delay, friction, the DAC: the
    # observer on positions, with the URDF's friction taken off, still tells the user's push
    record, loop, script = run_touch(tau, kind, 'realistic')
    metrics = touch_metrics(record, loop)
    assert metrics['engagements'] == 1 and metrics['releases'] == 1
    assert metrics['stable'] and not metrics['faults']
    # the motors at their limit only while braking the impact and taking the press's peak
    assert metrics['saturated_fraction'] < 0.03
    assert metrics['max_penetration_mm'] < TABLE_II_M * 1e3
    assert metrics['free_motion_force_n'] <= FREE_FORCE_N
    assert metrics['apparent_damping_n_s_per_m'] == pytest.approx(10.0, rel=0.2)
    assert metrics['apparent_mass_kg'] == pytest.approx(0.5, rel=0.3)    # not 10.7 kg
    assert metrics['slide_mm'] == pytest.approx(SLIDE_M * 1e3, abs=1.0)


def test_free_orientation_keeps_the_wall(tau):
    # the proxy's orientation driven by the estimated moment: the hand pushes no moment,
    # so the TCP turns little, and the wall holds as with the orientation held
    params = touch_params(tau, 'lqr', **{'wall.orientation': 'free'})
    record, loop, script = run_touch(tau, 'lqr', params=params)
    metrics = touch_metrics(record, loop)
    assert metrics['engagements'] == 1 and metrics['releases'] == 1 and metrics['stable']
    assert metrics['max_penetration_mm'] < TABLE_II_M * 1e3
    rpy = np.asarray(record['tcp'])[:, 3:]
    assert np.abs(rpy).max() < 0.05                    # rad


def test_experiment_touch_command_line(tmp_path, capsys):
    import json
    from tau_haptics_ros.cli import main
    status = main(['experiment', '--scenario', 'touch', '--controller', 'lqr', '--json',
                   '--out', str(tmp_path)])
    report = json.loads(capsys.readouterr().out)
    assert status == 0 and report['scenario'] == 'touch'
    entry = report['controllers']['lqr']
    for key in ('engagements', 'releases', 'max_penetration_mm', 'stable',
                'free_motion_force_n', 'apparent_mass_kg', 'apparent_damping_n_s_per_m',
                'slide_force_n', 'contact_stiffness_n_per_mm'):
        assert key in entry
    assert (tmp_path / 'touch_ideal.png').stat().st_size > 10000
    assert report['wall_pose'] == pytest.approx([0.0] * 6, abs=1e-12)     # TAU's home
    assert main(['experiment', '--scenario', 'touch', '--move', '0', '0', '0', '0', '0',
                 '0']) == 2


@pytest.mark.parametrize('kind', ['pid', 'lqr'])
def test_the_free_side_has_no_wall_to_lose(tau, kind):
    """On the free side the device lags the user's proxy; only contact is watched for a loss.

    The plane 10 mm up and tilted 10 deg about x, y and z: the user starts 29 mm up, 4 mm
    outside the box, and at 50 mm/s the device lagged its reference by 1.8 mrad for 0.1 s
    before any contact, which the loss detector called a lost wall (the fault reaction then
    let the press sink the handle 258 mm). With the proxy clipped onto the box at the start
    (test above), the LQR's wall was lost there even so; now both meet it once, within 1 mm,
    with the torque at its limit in under 2 % of the periods (10.7 % for the PIDs then).
    """
    pose = tau.tcp_home + np.array([0.0, 0.0, 0.010, *np.full(3, np.deg2rad(10.0))])
    record, loop, script = run_touch(tau, kind, wall_pose=pose)
    metrics = touch_metrics(record, loop, tau)
    assert not metrics['faults'] and metrics['stable']
    assert metrics['engagements'] == 1 and metrics['releases'] == 1
    assert metrics['max_penetration_mm'] < TABLE_II_M * 1e3
    assert metrics['saturated_fraction'] < 0.02


def test_experiment_touch_at_another_wall(tmp_path, capsys):
    # --pose is the plane: a ceiling (normal -z) for the PIDs, met and left once, within 1 mm
    import json
    from tau_haptics_ros.cli import main
    ceiling = ['0', '0', '0', str(np.pi), '0', '0']
    status = main(['experiment', '--scenario', 'touch', '--controller', 'pid', '--json',
                   '--pose', *ceiling, '--out', str(tmp_path)])
    report = json.loads(capsys.readouterr().out)
    assert status == 0 and report['wall_pose'] == pytest.approx([0, 0, 0, np.pi, 0, 0])
    entry = report['controllers']['pid']
    assert entry['engagements'] == 1 and entry['releases'] == 1 and entry['stable']
    assert entry['max_penetration_mm'] < TABLE_II_M * 1e3
    # a plane whose point lies outside the workspace box is refused, with the reason
    assert main(['experiment', '--scenario', 'touch', '--controller', 'pid', '--pose',
                 '0', '0', '0.04', '0', '0', '0', '--out', str(tmp_path)]) == 2
    assert 'workspace' in capsys.readouterr().err


def test_plane_wall_runs_with_stand_in_pids_until_the_lqr_has_a_model(tau):
    from tau_haptics_ros import kinematics
    from tau_haptics_ros.control.loop import WallLoop
    from tau_haptics_ros.linear import linearize
    from tau_haptics_ros.sim.device import VirtualDevice
    start = tau.tcp_home.copy()
    start[2] += 0.005
    q0 = kinematics.inverse_kinematics(tau, start, q_guess=tau.q_home)
    loop = WallLoop(tau, touch_params(tau, 'lqr'))
    loop.set_target_pose(tau.tcp_home)
    device = VirtualDevice(tau, loop.period, q0=q0)
    for k in range(300):
        if k == 150:
            assert loop.fallback and loop.controller.kind == 'pid' and loop.touch is not None
            loop.set_model(linearize(tau, q0))
        q, qd = device.actuated_state()
        device.advance(loop.command(q, qd, device.t))
    assert not loop.fallback and loop.controller.kind == 'lqr' and loop.mode == 'holding'
    wall = loop.status()['wall']
    # nobody pushes: the proxy stays where it started, 5 mm off the plane, not in contact
    assert wall['distance_m'] == pytest.approx(0.005, abs=1e-4) and not wall['engaged']
    assert abs(kinematics.tcp_pose(tau, device.q)[2] - 0.005) < 1e-4
    # the proxy's parameters change at run time (its state and counts carry on); the mode
    # does not
    loop.update_params({'wall.proxy_mass': 1.0})
    assert loop.touch.settings.mass == 1.0
    assert loop.touch.proxy.distance == pytest.approx(0.005, abs=1e-4)
    with pytest.raises(ControllerError, match='wall_mode: fixed at start-up'):
        loop.update_params({'wall_mode': 'point'})


def test_virtual_sliding_friction_is_felt(tau, lqr_touch):
    # mu = 0.3 under the 5 N press: some 1.5 N against the slide, beside the damping's 0.2
    params = touch_params(tau, 'lqr', **{'wall.friction': 0.3})
    record, loop, script = run_touch(tau, 'lqr', params=params)
    metrics = touch_metrics(record, loop)
    assert metrics['engagements'] == 1 and metrics['releases'] == 1 and metrics['stable']
    assert 0.3 * 5.0 * 0.9 < metrics['slide_force_n'] < 0.3 * 5.0 + 0.7
    frictionless = lqr_touch[2]
    assert metrics['slide_mm'] < frictionless['slide_mm'] - 2.0   # the arm's PD sticks


@pytest.mark.parametrize('rpy, normal', [((0.0, np.pi / 2, 0.0), (1.0, 0.0, 0.0)),
                                         ((np.pi, 0.0, 0.0), (0.0, 0.0, -1.0))],
                         ids=['side_wall', 'ceiling'])
def test_a_wall_faces_any_direction(tau, rpy, normal):
    """The set-point's orientation is the plane's normal, beyond the box's +-10 degrees.

    The handle keeps its home orientation; the TCP meets a side wall (normal +x) and a
    ceiling (normal -z) once each, within Table II, and slides along it.
    """
    pose = tau.tcp_home + np.array([0.0, 0.0, 0.0, *rpy])
    with pytest.raises(ValueError, match='outside the workspace'):
        tau.workspace.check(pose)                       # not a TCP pose the box accepts ...
    record, loop, script = run_touch(tau, 'lqr', wall_pose=pose)   # ... but a plane
    metrics = touch_metrics(record, loop, tau)
    assert np.allclose(record['normal'], normal, atol=1e-12)
    assert metrics['engagements'] == 1 and metrics['releases'] == 1 and metrics['stable']
    assert metrics['max_penetration_mm'] < TABLE_II_M * 1e3
    assert metrics['free_motion_force_n'] <= FREE_FORCE_N
    assert metrics['slide_mm'] == pytest.approx(SLIDE_M * 1e3, abs=1.0)
    tcp = np.asarray(record['tcp'])
    assert np.abs(tcp[:, 3:] - tau.tcp_home[3:]).max() < 1e-3   # the handle's orientation held
