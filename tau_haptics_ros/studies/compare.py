# The impedance wall (control/impedance.py) beside the position controllers, on one device.
#
# Impedance: the largest stiffness K the wall renders stably at the control rate, found by a
# sweep. One run per K: the TCP meets the wall (the set-point pose's plane), at rest or at
# TAP_SPEED along -n (per preset), the user pressing with SWEEP_PRESS_N along -n from then
# on, for SWEEP_DURATION s (on the realistic device through the hand). Stable means
# (stability())
#
#   - bounded energy, no growing oscillation: the energy stored at the end of the run (the
#     device's kinetic energy, the wall spring's, the hand's kinetic and spring energies,
#     less the work of the user's force) is below its value at the start (the tap's kinetic
#     energy): under a constant press a growing swing (a bounce off the wall included) ends
#     with more, a decaying one with less (wall_energy(); half-cycle amplitudes reported),
#     and the penetration's range over the last LATE_WINDOW s below the run's first half's;
#   - finite, no torque at its limit in more than 1 % of the periods, no assembly change.
#
# The sweep is a bisection on log K from a bracket [K_lo stable, K_hi unstable], found by
# doubling/halving from a first guess, until K_hi / K_lo <= 1 + resolution: the result is
# K_lo, the largest K measured stable, within that relative resolution of the boundary.
#
# Passivity (Colgate and Schenkel 1997): the wall and the device seen from the user's port.
# The user imposes a motion along n through the samples d_k = d0 + A sin(w k T + phi) inside
# the wall, at a constant speed between samples (for given samples the least dissipation,
# the worst case), over whole cycles; the sampled law gives f_k from the samples and the
# driver's backward-difference velocity, held over the period. Energy the user puts in:
#
#     E_user = b_n sum_k (d_{k+1} - d_k)^2 / T  -  sum_k f_k (d_{k+1} - d_k)   (Delta kinetic 0)
#
# (b_n: the device's viscous damping along the path). With f = K d + B (d_k - d_{k-1}) / T,
# per sample E_user / (A^2 (1 - cos wT)) = b_n / T - K / 2 + B cos(wT) / T: passive at every
# frequency iff b_n > K T / 2 - B cos(w T) for all w up to Nyquist, whose worst case at
# w T -> pi is b_n > K T / 2 + |B| (B > 0; at w -> 0 for B < 0), the paper's bound.
# The stability of one mass against the wall is another boundary: a mass m with damping b
# is stable up to K = 2 (b + B) / T in the large-mass limit (w T -> 0: there B helps), which
# equals the passivity bound at B = 0 only.
"""The impedance wall beside the LQR and the PIDs: largest stable stiffness, penetration."""

import math
import time

import numpy as np

from .. import dynamics, kinematics
from ..control.config import build_controller, load_params
from ..control.impedance import wall_of_pose
from ..resources import config_path
from ..sim.closed_loop import run_device
from ..sim.device import SUBSTEPS, VirtualDevice, WrenchProfile
from ..sim.scenario import (SENSING, push_of, realism_metrics, record_metrics, run_experiment,
                            sensing_name, wall_configuration)
from ..sim.sensing import VelocitySensor, device_config

__all__ = ['PRESS_N', 'SWEEP_PRESS_N', 'PRESS_START', 'TAP_SPEED', 'SWEEP_DURATION', 'RESOLUTION',
           'half_cycle_amplitudes', 'wall_energy', 'impedance_params', 'impedance_controller',
           'impedance_run', 'penetration',
           'stability', 'sweep', 'max_stable_stiffness', 'normal_damping',
           'predicted_bound', 'linear_bound', 'port_energy', 'passive_margin',
           'max_passive_stiffness',
           'press_wrench', 'position_row', 'impedance_row', 'compare', 'format_compare']

#: N: the user's press along -n (the paper's 5 N push)
PRESS_N = 5.0
#: N: the sweep's press along -n, a light touch: it keeps the swing within a few mm of the
#: wall near the boundary (the sampled spring's stability does not depend on the force
#: while the device moves little; the 5 N press at TAU's boundary stiffness, ~15 mm deep,
#: saturates the motors)
SWEEP_PRESS_N = 1.0
#: s: when the sweep's press starts: with the tap, at once
PRESS_START = 0.0
#: m/s, per sensing preset: the sweep's tap, the TCP meeting the wall at this speed along
#: -n. Realistic: a gentle tap takes the device through the Coulomb friction's dead band
#: whatever K (a press from rest moves it by F / K only, a swing friction stops at any
#: stiffness, and the hand holds it laterally). Ideal: none, the press from rest; the
#: device is linear there (no dead band), and nothing holds it laterally (a tap sends it
#: sliding along the wall out of the workspace, ~26 s of damping time)
TAP_SPEED = {'ideal': 0.0, 'realistic': 0.05}
#: s: a stable run's penetration range over its last LATE_WINDOW s stays below its range
#: over the first half of the run
LATE_WINDOW = 0.5
#: s simulated per K of the sweep
SWEEP_DURATION = 2.0
#: relative resolution of the sweep: K_hi / K_lo at the end (2 %)
RESOLUTION = 0.02
#: the largest fraction of periods with a torque at its limit in a stable run
SATURATED_FRACTION = 0.01


def impedance_params(mech, stiffness=None, damping=None, path=None):
    """Return the flat parameters of the impedance wall for ``mech``.

    From ``path``, else the installed ``config/impedance.yaml``; the joint names, the
    smallest torque limit and the URDF path of ``mech`` when its joints are not the
    file's; ``stiffness`` (N/m) and ``damping`` (N s/m) replace the file's where given.
    """
    params = load_params(path or config_path('impedance.yaml'))
    if list(params['joint_names']) != list(mech.actuated_joints):
        limits = mech.torque_limits[np.isfinite(mech.torque_limits)]
        params['joint_names'] = list(mech.actuated_joints)
        if limits.size:
            params['torque_limit'] = float(limits.min())
        params['urdf'] = str(mech.source)
    if stiffness is not None:
        params['impedance.stiffness'] = float(stiffness)
    if damping is not None:
        params['impedance.damping'] = float(damping)
    return params


def impedance_controller(mech, params, q_full):
    """Build the impedance wall of ``params`` on ``mech``, its wall at ``q_full``'s TCP."""
    controller = build_controller(params, mech=mech)
    controller.reset(q_full[mech.actuated_idx], q=q_full[mech.actuated_idx])
    return controller


def press_wrench(normal, force=PRESS_N):
    """Return the wrench (6 values, N) of a press of ``force`` N along ``-normal``."""
    wrench = np.zeros(6)
    wrench[:3] = -force * np.asarray(normal, dtype=float)
    return wrench


def penetration(record, point, normal):
    """Return the depth (m) of the TCP inside the wall at each sample, negative outside."""
    return -(np.asarray(record['tcp'])[:, :3] - point) @ normal


def impedance_run(mech, stiffness, damping=0.0, sensing='ideal', duration=SWEEP_DURATION,
                  push=None, pose=None, params=None, substeps=SUBSTEPS, force=SWEEP_PRESS_N,
                  tap_speed=0.0):
    """Run the impedance wall with the user's press; return ``(record, controller)``.

    The device starts at the wall's pose (``pose``, default the TCP's home), at rest, or
    with ``tap_speed`` (m/s) its TCP moving into the wall along -n (joint velocities of a
    pure TCP translation; the hand, if any, starts at rest). ``push``: a dict like
    :func:`~tau_haptics_ros.sim.scenario.push_of`'s (its ``wrench`` and times); default the
    sweep's press, ``force`` N along -n from PRESS_START to the end. The record
    (``run_device``'s) also holds ``setpoint``, ``penetration`` (m per sample),
    ``wall_point``, ``normal``, ``push``, ``energy_start_j`` and ``energy_end_j``
    (:func:`wall_energy`).
    """
    pose, q_full = wall_configuration(mech, pose)
    base = impedance_params(mech) if params is None else dict(params)
    base['impedance.stiffness'] = float(stiffness)
    base['impedance.damping'] = float(damping)
    controller = impedance_controller(mech, base, q_full)
    point, normal = controller.wall_point, controller.normal
    if push is None:
        push = {'wrench': press_wrench(normal, force).tolist(), 'start_s': PRESS_START,
                'stop_s': duration + 1.0, 'duration_s': duration}
    profile = WrenchProfile([push['start_s'], push['stop_s']], [push['wrench'], np.zeros(6)])
    device = VirtualDevice(mech, controller.period, substeps, q0=q_full, profile=profile,
                           config=device_config(sensing))
    basis = kinematics.tangent_basis(mech, q_full)
    if tap_speed:
        twist = np.concatenate([-float(tap_speed) * normal, np.zeros(3)])
        jacobian = kinematics.tcp_jacobian(mech, q_full, basis)
        device.sim.v = basis @ np.linalg.lstsq(jacobian, twist, rcond=None)[0]
    energy_start = _kinetic(mech, q_full, device.sim.v)
    record = run_device(device, controller.step, push['duration_s'])
    record['setpoint'] = q_full[mech.actuated_idx].copy()
    record['penetration'] = penetration(record, point, normal)
    record['wall_point'], record['normal'] = point.tolist(), normal.tolist()
    record['push'] = dict(push)
    record['joint_names'] = list(controller.joint_names)
    record['energy_start_j'] = energy_start
    record['energy_end_j'] = wall_energy(mech, record, controller, device)
    return record, controller


def _kinetic(mech, q_full, v_full):
    return float(dynamics.kinetic_energy(mech, q_full, v_full))


def wall_energy(mech, record, controller, device):
    """Return the energy stored at the end of a run (J), counted from its start.

    H = the device's kinetic energy (every joint, rotors included, at its last sample) + the
    wall spring's 1/2 K d^2 (d > 0) - the work the user's force has done since the start
    (the press's potential; the press must act from the start, as the sweep's does); with a
    hand (``device.hand``, at rest on the TCP at the start), + its kinetic energy and its
    spring's 1/2 k |x_h - p|^2, the user's force acting on the hand's displacement. Gravity
    is compensated and left out. At the start H is the device's kinetic energy (the tap's,
    on the wall plane): ending below it, the run lost energy overall (its swing decays);
    above, the sampled wall gave the device and the hand more than their damping, friction
    and the hand took.
    """
    q_a, qd_a = np.asarray(record['q'])[-1], np.asarray(record['qd'])[-1]
    try:
        q_full = kinematics.solve_closure(mech, q_a, controller.q_full)
    except kinematics.KinematicsError:
        return math.inf
    v_full = kinematics.tangent_basis(mech, q_full) @ qd_a
    energy = _kinetic(mech, q_full, v_full)
    d = max(float(record['penetration'][-1]), 0.0)
    energy += 0.5 * controller.wall_gains.stiffness * d * d
    user = np.asarray(record['wrench'])[-1, :3]          # the user's force now (N)
    p, p0 = np.asarray(record['tcp'])[-1, :3], np.asarray(record['tcp'])[0, :3]
    hand = device.hand
    if hand is None:
        return float(energy - user @ (p - p0))
    model = hand.model
    energy += 0.5 * model.mass * float(hand.v @ hand.v)
    stretch = hand.x - p
    energy += 0.5 * model.stiffness * float(stretch @ stretch)
    return float(energy - user @ (hand.x - p0))


def half_cycle_amplitudes(error):
    """Return the largest |error| of each complete half-cycle (between two sign changes)."""
    e = np.asarray(error, dtype=float)
    crossings = np.flatnonzero(np.signbit(e[1:]) != np.signbit(e[:-1])) + 1
    return [float(np.abs(e[a:b]).max()) for a, b in zip(crossings[:-1], crossings[1:])]


def stability(record, stiffness, force=PRESS_N, start=PRESS_START, torque_limit=None):
    """Tell whether a pressed run is stable (module header); return the measures too.

    Stable: finite, no torque at its limit in :data:`SATURATED_FRACTION` of the periods or
    more, no assembly change, the energy stored at the end below the energy at the
    start (``energy_gain_j`` < 0, :func:`wall_energy`: under the constant press a growing
    swing ends above where it started, a decaying one below), and the penetration's range
    over the last LATE_WINDOW s below its range over the run's first half (``range_late_m``,
    ``range_first_half_m``: a limit cycle, at the encoder's counts or the friction's
    band, below the first swings is bounded; one above them is not). The swing's half-cycle
    amplitudes (the penetration's error from its rest value F / K, largest between two
    sign changes) are reported, with ``growth``: the last peak (trough) over the first.

    Returns
    -------
    dict
        ``stable``; ``energy_gain_j``; ``amplitudes_m``; ``growth`` (None with fewer than
        three half-cycles); ``energy_to_user_j`` (the work the device did on the user or the
        hand over the run: - sum F . dp), ``saturated_fraction``, ``assembly_changed_s``.
    """
    t = np.asarray(record['t'])
    d = np.asarray(record['penetration'])
    tau = np.asarray(record['tau'])
    limit = torque_limit if torque_limit is not None else np.inf
    saturated = float(np.mean(np.any(np.abs(tau) >= limit - 1e-9, axis=1)))
    energy = float(record['energy_end_j']) - float(record['energy_start_j'])
    finite = bool(np.all(np.isfinite(d)) and np.all(np.isfinite(tau)) and math.isfinite(energy))
    tcp = np.asarray(record['tcp'])[:, :3]
    work = -float(np.sum(np.asarray(record['tcp_wrench'])[:-1, :3] * np.diff(tcp, axis=0)))
    amplitudes = half_cycle_amplitudes(d[t >= start] - force / stiffness) if finite else []
    late, first = t > t[-1] - LATE_WINDOW, t <= 0.5 * t[-1]
    range_late = float(np.ptp(d[late])) if finite else math.inf
    range_first = float(np.ptp(d[first])) if finite else 0.0
    growth = None
    if len(amplitudes) >= 3:
        growth = max(amplitudes[-1] / amplitudes[(len(amplitudes) - 1) % 2],
                     amplitudes[-2] / amplitudes[len(amplitudes) % 2])
    stable = bool(finite and energy < 0.0 and saturated < SATURATED_FRACTION
                  and range_late < range_first and record.get('assembly_changed') is None)
    return {'stable': stable, 'energy_gain_j': energy, 'range_late_m': range_late,
            'range_first_half_m': range_first, 'amplitudes_m': amplitudes,
            'growth': growth, 'energy_to_user_j': work if finite else math.inf,
            'saturated_fraction': saturated,
            'assembly_changed_s': record.get('assembly_changed')}


def sweep(is_stable, guess, resolution=RESOLUTION, lowest=1.0, highest=1e7):
    """Return the largest stiffness ``is_stable`` accepts, by bracketing and bisection.

    ``is_stable(k)`` -> bool for a stiffness k (N/m); ``guess`` the first k tried. The
    boundary is bracketed by halving (from an unstable guess) or doubling (from a stable
    one) within ``lowest``..``highest``, then bisected on log k until the bracket's ratio is
    at most ``1 + resolution``.

    Returns
    -------
    dict
        ``stable_n_per_m`` (the largest k found stable; None if even ``lowest`` is not),
        ``unstable_n_per_m`` (the smallest found unstable; None if ``highest`` is stable),
        ``evaluations`` [[k, stable], ...] in order.
    """
    seen = []

    def test(k):
        ok = bool(is_stable(k))
        seen.append([float(k), ok])
        return ok

    k = float(min(max(guess, lowest), highest))
    lo = hi = None
    if test(k):
        lo = k
        while hi is None and lo < highest:
            k = min(2.0 * lo, highest)
            if test(k):
                lo = k
            else:
                hi = k
    else:
        hi = k
        while lo is None and hi > lowest:
            k = max(0.5 * hi, lowest)
            if test(k):
                lo = k
            else:
                hi = k
    if lo is not None and hi is not None:
        while hi / lo > 1.0 + resolution:
            k = math.sqrt(lo * hi)
            if test(k):
                lo = k
            else:
                hi = k
    return {'stable_n_per_m': lo, 'unstable_n_per_m': hi, 'evaluations': seen}


def normal_damping(mech, q_full, normal):
    """Return the device's viscous damping (N s/m) and mass (kg) along ``normal`` at q_full.

    The contact mode: the joint motion a force along the normal starts, u = M_r^-1 J_n^T
    (M_r the reduced mass matrix, J_n = n^T J the normal row of the TCP Jacobian). Its mass
    is m_n = 1 / (J_n M_r^-1 J_n^T), its damping b_n = u^T D_r u / (J_n u)^2 (D_r = S^T D S,
    D the joints' ``<dynamics damping>``): the 1-D device the sampled spring acts on.
    """
    basis = kinematics.tangent_basis(mech, q_full)
    jn = np.asarray(normal, dtype=float) @ kinematics.tcp_jacobian(mech, q_full, basis)[:3]
    m_r = dynamics.reduced_mass_matrix(mech, q_full, basis)
    d_r = dynamics.reduced_damping_matrix(mech, basis)
    u = np.linalg.solve(m_r, jn)
    along = float(jn @ u)
    return float(u @ d_r @ u) / along ** 2, 1.0 / along


def linear_bound(mech, q_full, normal, damping=0.0, period=1e-3, resolution=1e-3):
    """Return the stiffness (N/m) where the linearised sampled wall loop loses stability.

    The ideal device linearised at ``q_full`` (:func:`~tau_haptics_ros.linear.linearize`),
    discretised with the zero-order hold at ``period``, closed by the law's linearisation
    tau = g(q) + J_n^T (K d + B d'): the gravity compensation's stiffness (the derivative
    of the equilibrium torque) and -K J_n^T J_n on the joints (B on their exact velocities).
    The boundary is where the contact swing's eigenvalue pair (the complex ones; the free
    directions along the wall stay real, at 1) reaches the unit circle, bisected on log K
    to ``resolution``. None if no K in 1..1e7 N/m is stable.
    """
    from scipy.linalg import expm
    from ..linear import linearize
    model = linearize(mech, q_full)
    n = len(mech.actuated_idx)
    basis = kinematics.tangent_basis(mech, q_full)
    jn = np.asarray(normal, dtype=float) @ (kinematics.tcp_jacobian_full(mech, q_full)
                                            @ basis)[:3]
    q_a = q_full[mech.actuated_idx]
    hold = np.zeros((n, n))
    h = 1e-6
    for i in range(n):
        step = h * np.eye(n)[i]
        up = kinematics.solve_closure(mech, q_a + step, q_full)
        down = kinematics.solve_closure(mech, q_a - step, q_full)
        hold[:, i] = (dynamics.equilibrium_torque(mech, up)
                      - dynamics.equilibrium_torque(mech, down)) / (2 * h)
    big = expm(np.block([[model.A, model.B], [np.zeros((n, 3 * n))]]) * period)
    a_d, b_d = big[:2 * n, :2 * n], big[:2 * n, 2 * n:]
    contact = np.outer(jn, jn)

    def swing(k):
        gain = np.hstack([hold - k * contact, -damping * contact])
        ev = np.linalg.eigvals(a_d + b_d @ gain)
        pair = ev[np.abs(ev.imag) > 1e-9]
        return float(np.abs(pair).max()) if pair.size else 0.0

    lo, hi = 1.0, 1e7
    if swing(lo) >= 1.0:
        return None
    if swing(hi) < 1.0:
        return hi
    while hi / lo > 1.0 + resolution:
        k = math.sqrt(lo * hi)
        lo, hi = (k, hi) if swing(k) < 1.0 else (lo, k)
    return lo


def predicted_bound(mech, q_full, normal, damping=0.0, period=1e-3):
    """Return Colgate and Schenkel's passivity bound K = 2 (b_n - |B|) / T (N/m) at q_full.

    b_n: :func:`normal_damping`; ``damping`` B (N s/m); None if b_n <= |B|.
    """
    b_n, _ = normal_damping(mech, q_full, normal)
    bound = 2.0 * (b_n - abs(damping)) / period
    return bound if bound > 0 else None


def max_stable_stiffness(mech, damping=0.0, sensing='ideal', resolution=RESOLUTION,
                         duration=SWEEP_DURATION, guess=None, pose=None, params=None,
                         force=SWEEP_PRESS_N, tap_speed=None):
    """Sweep the impedance wall's stiffness; return :func:`sweep`'s result and the runs'.

    One :func:`impedance_run` of ``duration`` s per stiffness, the TCP tapping the wall at
    ``tap_speed`` m/s (default :data:`TAP_SPEED`'s for the preset) under a press of
    ``force`` N, judged by :func:`stability`
    (the torque limit: the controller's). ``guess`` (N/m) defaults to the passivity bound
    (:func:`predicted_bound`), else 1000. Adds ``stability`` (the measures at the result),
    ``resolution``, ``duration_s``, ``runs`` and ``wall_time_s``.
    """
    started = time.monotonic()
    pose_, q_full = wall_configuration(mech, pose)
    if guess is None:
        guess = predicted_bound(mech, q_full, wall_of_pose(pose_)[1], damping) or 1000.0
    if tap_speed is None:
        tap_speed = TAP_SPEED[sensing_name(sensing)]
    measures = {}

    def is_stable(k):
        record, controller = impedance_run(mech, k, damping, sensing, duration, pose=pose,
                                           params=params, force=force, tap_speed=tap_speed)
        result = stability(record, k, force, torque_limit=controller.torque_limits.min())
        measures[k] = result
        return result['stable']

    out = sweep(is_stable, guess, resolution)
    best = out['stable_n_per_m']
    out['stability'] = measures.get(best)
    out.update({'resolution': resolution, 'duration_s': duration, 'tap_speed_m_per_s':
                tap_speed, 'press_n': force,
                'runs': len(out['evaluations']),
                'wall_time_s': time.monotonic() - started})
    return out


def port_energy(controller, frequency, amplitude, depth, cycles, phase=0.3):
    """Energies at the user's port for an imposed motion along the wall's normal (J).

    The user holds the TCP of ``controller``'s (bound, reset) mechanism and moves it so that
    the penetration passes through d_k = ``depth`` + ``amplitude`` sin(2 pi ``frequency``
    k T + ``phase``) (m) at the samples, at a constant speed between them (the motion of
    least dissipation through those samples: Colgate and Schenkel's worst case), over
    ``cycles`` whole cycles, along the joint path q = q_w + u d with J_n u = -1 (u the
    least-norm solution: the TCP along -n to first order; exact on a one-joint mechanism
    along its axis). The law gets the samples and the driver's velocity, the backward
    difference (q_k - q_{k-1}) / T: on this motion the true velocity of the period before.

    Returns
    -------
    dict
        ``wall_work_j`` (the work of the held wall torques on the device, sum of
        (tau_k - g) . (q_{k+1} - q_k)), ``dissipated_j`` (the device's viscous damping
        along the path, u^T D_r u sum (d_{k+1} - d_k)^2 / T), ``user_j`` = dissipated -
        wall work: the energy the user puts in (the kinetic energy is back where it was
        after whole cycles); >= 0 at every motion: passive.
    """
    mech = controller.mech
    period = controller.period
    q_w = controller.setpoint.copy()
    q_full = kinematics.solve_closure(mech, q_w, mech.q_home)
    basis = kinematics.tangent_basis(mech, q_full)
    jn = controller.normal @ kinematics.tcp_jacobian(mech, q_full, basis)[:3]
    u = -np.linalg.pinv(jn[None, :])[:, 0]
    steps = int(round(cycles / (frequency * period)))
    k = np.arange(steps + 1)
    d = depth + amplitude * np.sin(2.0 * math.pi * frequency * k * period + phase)
    q = q_w[None, :] + d[:, None] * u[None, :]
    sensor = VelocitySensor('backward_difference', period, np.ones(len(u)))
    work = 0.0
    g_torque = None
    for i in range(steps):
        reported = sensor.update(None, q[i])
        tau = controller.law(q[i], reported, i * period)
        if g_torque is None or mech.model.gravity.linear.any():
            g_torque = dynamics.equilibrium_torque(mech, controller.q_full, basis=basis)
        work += float((tau - g_torque) @ (q[i + 1] - q[i]))
    d_r = dynamics.reduced_damping_matrix(mech, basis)
    dissipated = float(u @ d_r @ u) * float(np.sum(np.diff(d) ** 2)) / period
    return {'wall_work_j': work, 'dissipated_j': dissipated, 'user_j': dissipated - work}


def passive_margin(mech, stiffness, damping, frequencies=(0.1, 0.5, 0.9, 0.99),
                   amplitude=1e-5, duration=1.0, pose=None):
    """Return the smallest E_user / dissipated over imposed motions (>= 0: passive).

    One :func:`port_energy` per frequency, given as fractions of Nyquist (1 / (2 T)), over
    ``duration`` s, inside the wall at a depth where the force never reaches zero (the law
    stays linear).
    """
    pose_, q_full = wall_configuration(mech, pose)
    params = impedance_params(mech, stiffness, damping)
    controller = impedance_controller(mech, params, q_full)
    period = controller.period
    depth = amplitude * (2.0 + 4.0 * abs(damping) / (stiffness * period))
    margins = []
    for fraction in frequencies:
        frequency = fraction / (2.0 * period)
        energy = port_energy(controller, frequency, amplitude, depth,
                             max(1, round(duration * frequency)))
        margins.append(energy['user_j'] / energy['dissipated_j'])
    return min(margins)


def max_passive_stiffness(mech, damping=0.0, resolution=RESOLUTION, guess=None, **kwargs):
    """Sweep the stiffness for passivity (:func:`passive_margin` >= 0); :func:`sweep`'s result."""
    pose_, q_full = wall_configuration(mech, kwargs.get('pose'))
    if guess is None:
        guess = predicted_bound(mech, q_full, wall_of_pose(pose_)[1], damping) or 1000.0
    return sweep(lambda k: passive_margin(mech, k, damping, **kwargs) >= 0.0, guess,
                 resolution)


def position_row(mech, kind, sensing='ideal', params=None, pose=None):
    """Press a position controller's wall with 5 N; return its penetration, stiffness, stable.

    The paper's experiment (:func:`~tau_haptics_ros.sim.scenario.run_experiment`, its
    timing for ``sensing``) with the press along -n, n the wall pose's z axis.
    """
    started = time.monotonic()
    pose_, _ = wall_configuration(mech, pose)
    wrench = press_wrench(wall_of_pose(pose_)[1])
    push = push_of(sensing, wrench=wrench)
    record, loop = run_experiment(mech, kind, params=params, push=push, sensing=sensing,
                                  pose=pose)
    metrics = record_metrics(record, wrench=wrench,
                             torque_limit=float(loop.controller.torque_limits.min()))
    realism = realism_metrics(record, loop, float(loop.controller.torque_limits.min()))
    stiffness = metrics['stiffness_n_per_mm']
    return {'method': kind, 'sensing': sensing_name(sensing),
            'penetration_mm': PRESS_N / stiffness, 'stiffness_n_per_mm': stiffness,
            'stable': realism['stable'], 'max_stable_stiffness_n_per_mm': None,
            'wall_time_s': time.monotonic() - started}


def impedance_row(mech, sensing='ideal', damping=None, resolution=RESOLUTION,
                  duration=SWEEP_DURATION, pose=None):
    """Sweep the impedance wall's stiffness; return the largest stable one, and 5 N pressed there.

    ``damping`` B (N s/m) defaults to config/impedance.yaml's. The press at the result is
    the paper's experiment's (:func:`~tau_haptics_ros.sim.scenario.push_of`, along -n):
    ``penetration_mm`` its largest penetration (the rendered ``stiffness_n_per_mm`` =
    5 N over it, as the position controllers'; the TCP leaving the wall after the press is
    not a penetration), ``steady_penetration_mm`` its mean over the press's last 50 ms (5 N
    / K once the swing has settled; on the ideal TAU the swing's period, ~0.6 s, outlasts
    the 0.25 s press). Beside the sweep: ``passivity_bound_n_per_mm`` (2 (b_n - |B|) / T)
    and ``linear_bound_n_per_mm`` (:func:`linear_bound`, the ideal device only).
    """
    started = time.monotonic()
    params = impedance_params(mech)
    damping = float(params['impedance.damping'] if damping is None else damping)
    found = max_stable_stiffness(mech, damping, sensing, resolution, duration, pose=pose,
                                 params=params)
    k = found['stable_n_per_m']
    row = {'method': 'impedance', 'sensing': sensing_name(sensing),
           'max_stable_stiffness_n_per_mm': None if k is None else k / 1000.0,
           'unstable_above_n_per_mm': (None if found['unstable_n_per_m'] is None
                                       else found['unstable_n_per_m'] / 1000.0),
           'damping_n_s_per_m': damping, 'sweep_resolution': resolution,
           'sweep_duration_s': duration, 'sweep_runs': found['runs'],
           'sweep_evaluations_n_per_mm': [[e[0] / 1000.0, e[1]]
                                          for e in found['evaluations']]}
    pose_, q_full = wall_configuration(mech, pose)
    point, normal = wall_of_pose(pose_)
    b_n, m_n = normal_damping(mech, q_full, normal)
    row['normal_damping_n_s_per_m'], row['normal_mass_kg'] = b_n, m_n
    bound = predicted_bound(mech, q_full, normal, damping, params['period'])
    row['passivity_bound_n_per_mm'] = None if bound is None else bound / 1000.0
    row['linear_bound_n_per_mm'] = None
    if sensing_name(sensing) == 'ideal':
        linear = linear_bound(mech, q_full, normal, damping, params['period'])
        row['linear_bound_n_per_mm'] = None if linear is None else linear / 1000.0
    if k is None:
        row.update({'penetration_mm': None, 'stiffness_n_per_mm': None, 'stable': False,
                    'wall_time_s': time.monotonic() - started})
        return row
    push = push_of(sensing, wrench=press_wrench(normal))
    record, controller = impedance_run(mech, k, damping, sensing, push=push, pose=pose,
                                       params=params)
    t = np.asarray(record['t'])
    held = (t >= push['stop_s'] - 0.05) & (t < push['stop_s'])
    deepest = float(np.max(record['penetration']))
    tau = np.asarray(record['tau'])
    row.update({'penetration_mm': deepest * 1000.0,
                'stiffness_n_per_mm': PRESS_N / (deepest * 1000.0),
                'steady_penetration_mm': float(np.mean(record['penetration'][held])) * 1000.0,
                'press_saturated_fraction': float(np.mean(np.any(
                    np.abs(tau) >= controller.torque_limits.min() - 1e-9, axis=1))),
                'stable': bool(found['stability']['stable']),
                'wall_time_s': time.monotonic() - started})
    return row


def compare(mech, sensings=SENSING, kinds=('lqr', 'pid'), resolution=RESOLUTION,
            duration=SWEEP_DURATION, progress=None):
    """Every method on every sensing preset: the rows of ``python -m tau_haptics_ros compare``.

    Returns
    -------
    dict
        ``rows`` (per method and preset: ``method``, ``sensing``,
        ``max_stable_stiffness_n_per_mm`` (impedance; None for the others),
        ``penetration_mm``, ``stiffness_n_per_mm``, ``stable``, and the impedance sweep's
        details), ``resolution``, ``sweep_duration_s``, ``press_n``, ``wall_time_s``.
    """
    started = time.monotonic()
    rows = []
    for sensing in sensings:
        for kind in kinds:
            rows.append(position_row(mech, kind, sensing))
            if progress:
                progress(f'{kind} {sensing}: {rows[-1]["stiffness_n_per_mm"]:.1f} N/mm')
        rows.append(impedance_row(mech, sensing, resolution=resolution, duration=duration))
        if progress:
            best = rows[-1]['max_stable_stiffness_n_per_mm']
            progress(f'impedance {sensing}: max stable '
                     f'{"none" if best is None else format(best, ".3g")} N/mm')
    return {'rows': rows, 'press_n': PRESS_N, 'resolution': resolution,
            'sweep_duration_s': duration, 'urdf': str(mech.source),
            'wall_time_s': time.monotonic() - started}


def format_compare(report):
    """Text table of :func:`compare`'s report, one line per method and sensing preset."""
    def num(value, fmt):
        return f'{value:{fmt}}' if value is not None else f"{'-':>{fmt.split('.')[0]}}"
    lines = [f"The wall under a {report['press_n']:g} N press along -n (the wall pose's z axis)"
             f"; impedance: the largest stiffness stable at 1 kHz over "
             f"{report['sweep_duration_s']:g} s (sweep resolution "
             f"{100 * report['resolution']:g} %)",
             f"{'method':<10}{'sensing':<11}{'max stable N/mm':>16}{'penetration mm':>16}"
             f"{'N/mm':>10}{'stable':>8}"]
    for r in report['rows']:
        lines.append(f"{r['method']:<10}{r['sensing']:<11}"
                     f"{num(r['max_stable_stiffness_n_per_mm'], '16.3f')}"
                     f"{num(r['penetration_mm'], '16.4f')}"
                     f"{num(r['stiffness_n_per_mm'], '10.2f')}{str(r['stable']):>8}")
    lines.append(f"({report['wall_time_s']:.0f} s)")
    return '\n'.join(lines)
