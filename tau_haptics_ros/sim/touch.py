"""The touch scenario: a user's hand approaches a plane wall, presses, slides and lets go.

The wall (``wall_mode: plane``, control/wall.py) is the plane through the TCP's home with
the world z axis as its outward normal n. The user's hand (sim/hand.py: a point mass of
0.3 kg coupled to the handle by 500 N/m and 5 N s/m; the device gets the coupling force
F_c) starts relaxed at the handle, 20 mm from the wall on its free side, and the user's
force F_u on the hand follows a phase script (:class:`TouchScript`):

1. approach: along -n at 50 mm/s, F_u from the arm's own impedance, a PD on the hand's
   desired position and velocity (``ARM_STIFFNESS`` 300 N/m, ``ARM_DAMPING`` 15 N s/m),
   the desired position going ``OVERSHOOT`` 2 mm past the plane (the user expects the wall
   there and pushes a little into it);
2. press: 5 N along -n for 0.5 s (the tangential position held by the PD), from when
   once the user feels the wall (the hand stopped past half the way: under a fifth of the
   approach speed);
3. slide: 10 mm along the tangent t (world x) at 20 mm/s, still pressing with 5 N;
4. let go: the press ramped down to 0 over 0.1 s, then the hand pulled away along n at
   50 mm/s for 20 mm (the PD from where the hand is then), and held there.

:func:`run_touch` runs the wall controller (:class:`~tau_haptics_ros.control.loop.WallLoop`)
against the virtual device (``ideal`` sensing: exact measurements, with the hand; or
``realistic``) and :func:`touch_metrics` measures the run: engagements and releases, the
largest penetration, stability, the largest force the hand needed on the free side, the
apparent mass and damping (a fit of F_c . n = m a + b v on the free-side motion), the
tangential force while sliding, and the contact stiffness (the press over its penetration).
"""

import time

import numpy as np

from .. import kinematics
from ..control.config import build_controller
from ..control.loop import WallLoop
from ..control.wall import bare_device
from ..linear import linearize
from .closed_loop import run_device
from .device import SUBSTEPS, VirtualDevice
from .hand import HandModel
from .scenario import params_for
from .sensing import device_config

__all__ = ['TouchScript', 'run_touch', 'touch_metrics', 'touch_params', 'touch_start',
           'touch_device_config', 'START_DISTANCE',
           'APPROACH_SPEED', 'PRESS_N', 'PRESS_S', 'SLIDE_M', 'SLIDE_SPEED', 'ARM_STIFFNESS',
           'ARM_DAMPING', 'OVERSHOOT', 'TOUCH_CONTROLLERS']

#: m: the hand and the TCP start this far from the wall, on its free side.
START_DISTANCE = 0.020
#: m/s: the approach's speed and the pull-away's.
APPROACH_SPEED = 0.050
#: N: the press along -n; s: how long before the slide.
PRESS_N, PRESS_S = 5.0, 0.5
#: m and m/s: the slide along the wall's tangent (world x).
SLIDE_M, SLIDE_SPEED = 0.010, 0.020
#: The arm's impedance on the hand's desired motion: N/m and N s/m.
ARM_STIFFNESS, ARM_DAMPING = 300.0, 15.0
#: m: the approach's desired position ends this far past the plane.
OVERSHOOT = 0.002
#: s: the press ramped down to 0 over this before the pull-away; s the run ends after it.
LET_GO_S, SETTLE_S = 0.1, 0.4
#: m/s: the TCP's rms speed over the run's last 0.1 s (the hand holding it) in a stable run.
#: Its rms, not its peak: the realistic LQR's free side jitters there with encoder counts
#: (0.4-0.7 mm, 7-11 mm/s rms, peaks 15-21 mm/s that a rounding difference moves), which
#: is no growing oscillation; an unstable wall (the impedance wall past its bound) runs
#: off by metres per second.
TAIL_SPEED = 0.02
#: Hz: the force observer's cut-off on a device with encoders (the default's 100 Hz on exact
#: measurements).
REALISTIC_OBSERVER_HZ = 30.0
#: The controllers the touch scenario runs: the plane wall's proxy under the LQR and the PIDs,
#: and the impedance wall (control/impedance.py), the baseline.
TOUCH_CONTROLLERS = ('lqr', 'pid', 'impedance')


class TouchScript:
    """The user's force on the hand (N, world axes) over the scenario's phases (module header).

    Call it as the device's wrench profile: ``script(t)`` reads :attr:`hand` (the device's
    :class:`~tau_haptics_ros.sim.hand.Hand`, set after the device is made) and returns
    [fx, fy, fz, 0, 0, 0]. The same ``t`` and hand state give the same force (the device's
    record calls it again at each sample).

    Parameters
    ----------
    start : array_like
        m: the hand's (and the TCP's) start position.
    normal, tangent : array_like
        The wall's outward normal and the slide's direction (unit vectors).
    """

    def __init__(self, start, normal, tangent):
        self.start = np.asarray(start, dtype=float)
        self.normal = np.asarray(normal, dtype=float)
        self.tangent = np.asarray(tangent, dtype=float)
        self.hand = None
        self.t_touch = None             # when the user felt the wall (s)
        self._pull_from = None          # the hand's normal offset when the pull starts (m)

    def _felt(self, t):
        """Tell whether the user feels the wall at ``t``: the hand stopped near the plane.

        Past half the way, the hand moving at under a fifth of the approach speed.
        """
        if self.t_touch is None and t > 0.0:
            rel = float((self.hand.x - self.start) @ self.normal)
            speed = float(self.hand.v @ self.normal)
            if rel < -0.5 * START_DISTANCE and speed > -0.2 * APPROACH_SPEED:
                self.t_touch = t
        return self.t_touch is not None and t >= self.t_touch

    def times(self):
        """Return the phases' start times, in s: press, slide, let_go, pull, held.

        None before the user felt the wall.
        """
        if self.t_touch is None:
            return None
        t_slide = self.t_touch + PRESS_S
        t_let_go = t_slide + SLIDE_M / SLIDE_SPEED
        t_pull = t_let_go + LET_GO_S
        return self.t_touch, t_slide, t_let_go, t_pull, t_pull + START_DISTANCE / APPROACH_SPEED

    @property
    def duration(self):
        """s: the scenario's length if the touch comes when planned (approach + 50 ms)."""
        t_touch = (START_DISTANCE + OVERSHOOT) / APPROACH_SPEED + 0.05
        return (t_touch + PRESS_S + SLIDE_M / SLIDE_SPEED + LET_GO_S
                + START_DISTANCE / APPROACH_SPEED + SETTLE_S)

    def phase(self, t):
        """Return the phase at ``t`` (s): approach, press, slide, let_go, pull or held."""
        times = self.times()
        if times is None or t < times[0]:
            return 'approach'
        for name, end in zip(('press', 'slide', 'let_go', 'pull'), times[1:]):
            if t < end - 1e-12:
                return name
        return 'held'

    def _tangential(self, t):
        """Return the desired tangential offset (m) and speed (m/s) at ``t``."""
        times = self.times()
        if times is None or t < times[1]:
            return 0.0, 0.0
        if t < times[2]:
            return SLIDE_SPEED * (t - times[1]), SLIDE_SPEED
        return SLIDE_M, 0.0

    def __call__(self, t):
        """Return the user's wrench on the hand [F (N); 0 (N m)] at ``t`` (s)."""
        x, v = self.hand.x, self.hand.v
        n, tan = self.normal, self.tangent
        rel = x - self.start
        felt = self._felt(t)
        off, speed = self._tangential(t)
        # tangential and lateral: the PD holds the hand on its path
        lateral = rel - (rel @ n) * n - (rel @ tan) * tan
        v_lat = v - (v @ n) * n - (v @ tan) * tan
        force = (ARM_STIFFNESS * ((off - rel @ tan) * tan - lateral)
                 + ARM_DAMPING * ((speed - v @ tan) * tan - v_lat))
        phase = self.phase(t) if felt else 'approach'
        if phase == 'approach':
            depth = min(APPROACH_SPEED * t, START_DISTANCE + OVERSHOOT)
            rate = APPROACH_SPEED if depth < START_DISTANCE + OVERSHOOT else 0.0
            force += (ARM_STIFFNESS * (-depth - rel @ n) + ARM_DAMPING * (-rate - v @ n)) * n
        elif phase in ('press', 'slide'):
            force -= PRESS_N * n
        elif phase == 'let_go':
            force -= PRESS_N * (1.0 - (t - self.times()[2]) / LET_GO_S) * n
        else:
            t_pull, t_held = self.times()[3:]
            if self._pull_from is None:
                self._pull_from = float(rel @ n)
            rise = APPROACH_SPEED * (min(t, t_held) - t_pull)
            rate = APPROACH_SPEED if phase == 'pull' else 0.0
            force += (ARM_STIFFNESS * (self._pull_from + rise - rel @ n)
                      + ARM_DAMPING * (rate - v @ n)) * n
        return np.concatenate([force, np.zeros(3)])


def touch_params(mech, kind, sensing='ideal', **overrides):
    """Return the flat parameters of the touch scenario: the controller's, ``wall_mode: plane``.

    On a device with encoders (``realistic``) the force observer's Q filter is at
    ``REALISTIC_OBSERVER_HZ`` (twice-differenced counts are noise), and on one with Coulomb
    friction the observer takes the URDF's friction off its estimate (else the user
    would push the motors' 0.05 N m each as a damping of some 20 N s/m). The impedance
    wall's are config/impedance.yaml's (the same file on either device).
    """
    if kind == 'impedance':
        # the wall loop (over ROS) watches its saturation with the impedance wall's own
        # limit (the impact's 53 ms on the ideal device is no lost wall); the law itself
        # (run_touch's) reads no loss.* parameter
        return {**params_for(mech, kind, 'ideal'), **overrides}
    config = device_config(sensing)
    # the loss detector's limits are the plane wall's own (control/loop.py WALL_LOSS_TIMES)
    params = {**params_for(mech, kind, sensing), 'wall_mode': 'plane',
              'wall.friction_compensation': bool(config.coulomb_friction)}
    if config.encoder_counts_per_rev is not None:
        params['wall.observer_hz'] = REALISTIC_OBSERVER_HZ
    return {**params, **overrides}


def touch_start(mech, wall_pose):
    """Return ``(script, start, q_start)``: the touch scenario's user for a plane wall.

    ``wall_pose`` (m, rad) is the wall set-point: its position and z axis (the outward
    normal n) the plane, its x axis the slide's tangent. ``start`` is the TCP pose
    ``START_DISTANCE`` along n from it, with the TCP's home orientation (the hand's and the
    device's start, at rest) and
    ``q_start`` every joint there (inverse kinematics from the mechanism's home). The
    script's :attr:`~TouchScript.hand` is left for the caller to set once the device is made
    (:func:`run_touch`, and ``tau_sim`` with ``scenario: touch``).
    """
    wall_pose = np.asarray(wall_pose, dtype=float)
    rotation = kinematics.pose_to_se3(wall_pose).rotation
    normal, tangent = rotation[:, 2].copy(), rotation[:, 0].copy()
    start = mech.tcp_home.copy()                 # the handle as at home: any normal
    start[:3] = wall_pose[:3] + START_DISTANCE * normal
    q_start = kinematics.inverse_kinematics(mech, start, q_guess=mech.q_home)
    return TouchScript(start[:3], normal, tangent), start, q_start


def touch_device_config(sensing):
    """Return the device configuration of the touch scenario: ``sensing``'s, with a hand.

    The preset's hand where it has one (``realistic``), else sim/hand.py's default one.
    """
    config = device_config(sensing)
    if config.hand is None:
        config = device_config(config, hand=HandModel())
    return config


def run_touch(mech, kind='lqr', sensing='ideal', params=None, substeps=SUBSTEPS, model=None,
              wall_pose=None):
    """Run the touch scenario for one controller; return ``(record, runner, script)``.

    ``kind``: 'lqr' or 'pid' (the wall loop, ``wall_mode: plane``; ``runner`` is the
    :class:`~tau_haptics_ros.control.loop.WallLoop`) or 'impedance' (the force-rendered
    wall of control/impedance.py, its half-space through the wall's pose; ``runner`` is
    the controller: a law with no loop around it). ``params``: flat controller parameters
    (default :func:`touch_params`). ``model``: the LQR's linear model (default: linearised
    at the start pose; over ROS the linearizer serves the wall set-point's). ``wall_pose``:
    the wall set-point (m, rad; default the TCP's home): its z axis is the outward normal,
    its x axis the slide's direction. The record is
    :func:`~tau_haptics_ros.sim.closed_loop.run_device`'s, with per sample ``engaged``
    (bool, after the command: the proxy in contact, or the impedance wall pushing),
    ``proxy_distance`` (m; NaN without a proxy), ``estimated_force`` (N, 3; 0 without an
    observer) and ``cost_s`` (the command's time, s); and ``wall_point``, ``normal``,
    ``tangent``, ``phase`` (the script's phase names per sample).
    """
    params = touch_params(mech, kind, sensing) if params is None else params
    wall_pose = mech.tcp_home.copy() if wall_pose is None else np.asarray(wall_pose, float)
    script, _, q_start = touch_start(mech, wall_pose)
    normal, tangent = script.normal, script.tangent
    if kind == 'impedance':
        runner = build_controller(params, mech=mech)
        q_wall = kinematics.inverse_kinematics(mech, wall_pose, q_guess=mech.q_home)
        runner.reset(q_wall[mech.actuated_idx])             # the wall at its pose
        law = runner.step
    else:
        runner = WallLoop(mech, params)
        if runner.kind == 'lqr':
            runner.set_model(linearize(mech, q_start) if model is None else model)
        runner.set_target_pose(wall_pose)
        law = runner.command
    device = VirtualDevice(mech, runner.period, substeps, q0=q_start, profile=script,
                           config=touch_device_config(sensing))
    script.hand = device.hand
    log = {'engaged': [], 'proxy_distance': [], 'estimated_force': [], 'cost_s': []}
    clock = time.perf_counter
    none = np.zeros(3)

    def command(q, qd, t):
        begin = clock()
        tau = law(q, qd, t)
        log['cost_s'].append(clock() - begin)
        touch = getattr(runner, 'touch', None)
        if touch is None:
            log['engaged'].append(getattr(runner, 'normal_force', 0.0) > 0.0)
            log['proxy_distance'].append(np.nan)
            log['estimated_force'].append(none)
        else:
            log['engaged'].append(touch.proxy.engaged)
            log['proxy_distance'].append(touch.proxy.distance)
            log['estimated_force'].append(touch.observer.wrench[:3].copy())
        return tau

    record = run_device(device, command, script.duration)
    for key, values in log.items():
        record[key] = np.asarray(values)
    record['wall_point'] = wall_pose[:3].copy()
    record['normal'], record['tangent'] = normal, tangent
    record['phase'] = [script.phase(t) for t in record['t']]
    record['faults'] = [dict(f) for f in getattr(runner, 'faults', [])]
    record['q_start'] = q_start
    return record, runner, script


#: s: the moving average position and force are smoothed with before the fit (the same
#: linear filter on both sides keeps F = m a + b v; it takes out the observer's noise, which
#: moves the device without being a force of the hand's).
FIT_SMOOTHING_S = 0.025


def _fit_mass_damping(t, position, force, mask):
    """Fit force = m a + b v (kg, N s/m) on the samples of ``mask`` (finite differences).

    Position and force are first smoothed alike (:data:`FIT_SMOOTHING_S`).
    """
    dt = t[1] - t[0]
    width = max(int(round(FIT_SMOOTHING_S / dt)), 1)
    window = np.ones(width) / width
    position = np.convolve(position, window, mode='same')
    force = np.convolve(force, window, mode='same')
    v = np.gradient(position, dt)
    a = np.gradient(v, dt)
    keep = mask.copy()
    keep[:width + 2] = keep[-width - 2:] = False
    if keep.sum() < 10:
        return None, None
    design = np.column_stack([a[keep], v[keep]])
    (m, b), *_ = np.linalg.lstsq(design, force[keep], rcond=None)
    return float(m), float(b)


def touch_metrics(record, loop, mech=None):
    """Measure a touch run (module header); JSON-ready.

    ``engagements``, ``releases`` (the proxy's counts; without a proxy, the contact's
    starts and ends in the record); ``max_penetration_mm`` (the TCP's
    largest distance behind the plane); ``stable`` (bounded and no growing oscillation:
    no fault, whose detector also calls a torque held at its limit a loss, no assembly
    change, the TCP within 50 mm of the plane and, held by the hand over the last 0.1 s,
    slower than ``TAIL_SPEED`` rms); ``saturated_fraction`` (of the samples with a torque
    at its limit); ``tail_speed_mm_s`` (that rms speed) and ``tail_peak_speed_mm_s`` (the
    largest there); ``free_motion_force_n`` (the
    largest |F_c| while not in contact); ``apparent_mass_kg``,
    ``apparent_damping_n_s_per_m`` (F_c . n = m a + b v fitted on the TCP's normal motion
    while not in contact); ``slide_force_n`` (the largest
    tangential |F_c| while sliding in contact), ``slide_mm`` (the TCP's move along the
    tangent from the slide's start to the pull's); ``press_force_n`` (mean normal F_c over the
    press's last half) and ``contact_stiffness_n_per_mm`` (it over the largest penetration
    then; None without penetration); ``period_cost_us`` (mean, 99th percentile and largest
    time of the loop's command; None for a record without ``cost_s``, a bag's); with
    ``mech``, the bare device's masses at the TCP
    (``bare_mass_kg``, eigenvalues, and ``bare_mass_normal_kg``) and damping.
    """
    t = record['t']
    tcp = np.asarray(record['tcp'])[:, :3]
    n, tan, p_w = record['normal'], record['tangent'], record['wall_point']
    distance = (tcp - p_w) @ n
    force = np.asarray(record['tcp_wrench'])[:, :3]
    f_n = force @ n
    engaged = np.asarray(record['engaged'], dtype=bool)
    phase = np.asarray(record['phase'])
    touch = getattr(loop, 'touch', None)
    proxy = None if touch is None else touch.proxy
    edges = np.diff(engaged.astype(int))
    free = ~engaged
    free_force = float(np.linalg.norm(force[free], axis=1).max()) if free.any() else 0.0
    moving = free & (phase != 'held') & (np.abs(np.gradient(distance, t)) > 1e-3)
    mass, damping = _fit_mass_damping(t, distance, f_n, moving)
    slide = engaged & (phase == 'slide')
    tangential = force - np.outer(f_n, n)
    slide_force = float(np.linalg.norm(tangential[slide], axis=1).max()) if slide.any() \
        else None
    slide_mm = None
    if (phase == 'slide').any():
        at = (tcp - p_w) @ tan
        i0 = int(np.argmax(phase == 'slide'))
        i1 = int(np.argmax(phase == 'pull'))
        slide_mm = float((at[i1] - at[i0]) * 1e3)
    press = (phase == 'press') & engaged
    press_force = stiffness = None
    if press.any():
        idx = np.flatnonzero(press)
        late = idx[len(idx) // 2:]
        press_force = float(-f_n[late].mean())
        depth = float(max(-distance[late].min(), 0.0))
        stiffness = press_force / (depth * 1e3) if depth > 0 else None
    tau = np.asarray(record['tau'])
    limit = getattr(loop, 'controller', loop).torque_limits
    saturated = float(np.mean(np.any(np.abs(tau) >= limit - 1e-9, axis=1)))
    tail = t >= t[-1] - 0.1
    speed = np.linalg.norm(np.gradient(tcp, t, axis=0), axis=1)
    tail_rms = float(np.sqrt(np.mean(speed[tail] ** 2)))
    faults = record.get('faults', [])
    stable = bool(not faults and record.get('assembly_changed') is None
                  and np.all(np.isfinite(tcp)) and np.abs(distance).max() < 0.05
                  and tail_rms < TAIL_SPEED)
    # the command's time: measured in this process offline; a bag does not hold it (None)
    cost = None if record.get('cost_s') is None else np.asarray(record['cost_s']) * 1e6
    params = getattr(loop, 'params', {})
    out = {'engagements': (proxy.engagements if proxy
                           else int(np.count_nonzero(edges == 1) + engaged[0])),
           'releases': proxy.releases if proxy else int(np.count_nonzero(edges == -1)),
           'max_penetration_mm': float(max(-distance.min(), 0.0) * 1e3),
           'stable': stable,
           'tail_speed_mm_s': tail_rms * 1e3,
           'tail_peak_speed_mm_s': float(speed[tail].max() * 1e3),
           'free_motion_force_n': free_force,
           'apparent_mass_kg': mass,
           'apparent_damping_n_s_per_m': damping,
           'proxy_mass_kg': params.get('wall.proxy_mass') if proxy else None,
           'proxy_damping_n_s_per_m': params.get('wall.proxy_damping') if proxy else None,
           'slide_force_n': slide_force,
           'slide_mm': slide_mm,
           'press_force_n': press_force,
           'contact_stiffness_n_per_mm': stiffness,
           'saturated_fraction': saturated,
           'faults': faults,
           'period_cost_us': None if cost is None else {'mean': float(cost.mean()),
                                                        'p99': float(np.percentile(cost, 99)),
                                                        'max': float(cost.max())}}
    if mech is not None:
        masses, dampings = bare_device(mech, record['q_start'])
        along, d_along = bare_device(mech, record['q_start'], n)
        out['bare_mass_kg'] = masses.tolist()
        out['bare_mass_normal_kg'] = along
        out['bare_damping_n_s_per_m'] = dampings.tolist()
        out['bare_damping_normal_n_s_per_m'] = d_along
    return out


def touch_report(mech, kinds=TOUCH_CONTROLLERS, sensing='ideal', figure=None, progress=None,
                 wall_pose=None):
    """Run the touch scenario for each controller; return the JSON-ready report.

    ``kinds``: 'lqr', 'pid' (position control of the plane wall's proxy) and 'impedance'
    (the force-rendered wall of control/impedance.py, config/impedance.yaml's K and B: on
    the free side the device only floats, so its whole mass is felt). ``figure``: a PNG of
    the distance to the wall and the contact force against time (:func:`plot_touch`).
    ``wall_pose``: the plane's [x, y, z, alpha, beta, gamma] (m, rad; its z axis the outward
    normal), default the TCP's home.
    """
    wall = mech.tcp_home.copy() if wall_pose is None else np.asarray(wall_pose, float)
    report = {'scenario': 'touch', 'sensing': sensing, 'wall_pose': wall.tolist(),
              'script': {'start_distance_mm': START_DISTANCE * 1e3,
                         'approach_speed_mm_s': APPROACH_SPEED * 1e3, 'press_n': PRESS_N,
                         'press_s': PRESS_S, 'slide_mm': SLIDE_M * 1e3,
                         'slide_speed_mm_s': SLIDE_SPEED * 1e3,
                         'arm_stiffness_n_per_m': ARM_STIFFNESS,
                         'arm_damping_n_s_per_m': ARM_DAMPING,
                         'hand': 'sim/hand.py: 0.3 kg, 500 N/m, 5 N s/m'},
              'controllers': {}}
    records = {}
    for kind in kinds:
        if progress:
            progress(f'touch: {kind}, {sensing} sensing')
        record, runner, _ = run_touch(mech, kind, sensing, wall_pose=wall)
        report['controllers'][kind] = touch_metrics(record, runner, mech)
        records[kind] = record
    if figure and records:
        report['figure'] = str(plot_touch(records, figure))
    return report


def plot_touch(records, path):
    """Write a PNG: distance to the wall (mm) and contact force along n (N) against time.

    ``records``: controller kind -> :func:`run_touch` record.
    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(9, 7.5), sharex=True)
    for i, (kind, rec) in enumerate(records.items()):
        color = f'C{i}'
        n, p_w = rec['normal'], rec['wall_point']
        distance = (np.asarray(rec['tcp'])[:, :3] - p_w) @ n * 1e3
        force = np.asarray(rec['tcp_wrench'])[:, :3]
        axes[0].plot(rec['t'], distance, color=color, label=f'{kind.upper()} TCP')
        if np.isfinite(rec['proxy_distance']).any():
            axes[0].plot(rec['t'], np.asarray(rec['proxy_distance']) * 1e3, ':', lw=1.2,
                         color=color, label=f'{kind.upper()} proxy')
        axes[1].plot(rec['t'], -(force @ n), color=color, label=kind.upper())
        tangential = force - np.outer(force @ n, n)
        axes[2].plot(rec['t'], np.linalg.norm(tangential, axis=1), color=color,
                     label=kind.upper())
    axes[0].axhline(0.0, color='k', lw=0.6)
    axes[0].set_ylabel('distance to the wall (mm)')
    axes[1].set_ylabel('contact force into\nthe wall (N)')
    axes[2].set_ylabel('tangential force (N)')
    axes[2].set_xlabel('time (s)')
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc='upper right')
    fig.suptitle('Touch: approach at 50 mm/s, press 5 N, slide 10 mm, pull away', fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
