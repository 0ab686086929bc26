# The sampled closed loop as one linear discrete system (saturation ignored).
#
# Plant, zero-order hold of the LinearModel at the control period T:
#
#     x_{k+1} = Ad x_k + Bd (a_k + w_k),      x = [q - r; qd],   y_k = [I 0] x_k + n_k,
#
# with w the disturbance torque at the joints (a push F at the TCP: w = J^T F) and n the
# position measurement error (zero, or the encoder's quantization). The torque a_k acting
# over period k is the one commanded d periods earlier (measurement-to-torque delay):
#
#     a_k = u_{k-d},   delay line D_k = [u_{k-d}; ...; u_{k-1}],   D_{k+1} = S D_k + E u_k,
#
# (a_k = u_k when d = 0). The controller is any linear discrete law on the measurement
# m_k = [y_k; v_k] (positions, and the velocity the device reports: v = qd exactly, or the
# backward difference v_k = (y_k - y_{k-1}) / T of the measured positions):
#
#     c_{k+1} = Ac c_k + Bc m_k,     u_k = Cc c_k + Dc m_k      (controller.linear_law()).
#
# Stacking X = [x; p; D; c] (p = y_{k-1}, only for the backward difference) gives
#
#     X_{k+1} = F X_k + G y_k + Bw w_k,   u_k = Ux X_k + Uy y_k,   y_k = Cy X_k + n_k,
#
# so the closed loop is X_{k+1} = (F + G Cy) X_k: stable iff its spectral radius is < 1.
# With the quantizer in the loop, y_k = Q(Cy X_k), Q(e) = Delta (round(e / Delta + phi) - phi)
# for a set-point phi counts past a count (phi in [0, 1)): a bounded error, so a stable
# loop settles into a limit cycle (the rest noise) instead of at rest.
"""The sampled closed loop (plant, delay, estimator, controller) as one linear system.

Functions to build it (:func:`closed_loop`, :func:`closed_loop_matrix`), judge it
(:func:`spectral_radius`, :func:`delay_margin`), simulate it with or without the encoder's
quantizer (:func:`simulate`), and measure what a wall design renders on it
(:func:`rest_torque_noise`, :func:`push_response`, :func:`design_figures`). ROS-free;
SI units throughout (rad, rad/s, N m, s).
"""

from dataclasses import dataclass
import math

import control
import numpy as np

from .base import ControllerError

__all__ = ['ENCODER_RESOLUTION', 'DISTURBANCE_LIMITS', 'VELOCITIES', 'SampledLoop',
           'discrete_plant', 'delay_augmented', 'closed_loop', 'closed_loop_matrix',
           'spectral_radius', 'delay_margin', 'quantize', 'simulate', 'rest_torque_noise',
           'push_response', 'design_figures', 'check_sampled_stability']

#: rad at the joint: one count of a 4096-count/rev motor encoder through the 80:1 drive.
ENCODER_RESOLUTION = 2.0 * math.pi / (4096 * 80)

#: Table II's disturbance limits (the same numbers as ``requirements.TABLE_II``, which is
#: not imported here: it sits in the studies layer above the simulator).
DISTURBANCE_LIMITS = {'joint_deviation_rad': 1e-3, 'tcp_position_m': 1e-3,
                      'tcp_orientation_rad': 1e-3}

#: How the device reports the velocity the controller reads.
VELOCITIES = ('exact', 'backward_difference')


def discrete_plant(model, period):
    """Zero-order hold (Ad, Bd) of a LinearModel at ``period`` (s), as numpy arrays."""
    disc = control.sample_system(control.ss(model.A, model.B, np.eye(len(model.A)),
                                            np.zeros(model.B.shape)), period, method='zoh')
    return np.asarray(disc.A), np.asarray(disc.B)


def delay_augmented(ad, bd, delay):
    """Plant plus its delay line: state [x; u_{k-d}; ...; u_{k-1}], input u_k.

    ``x_{k+1} = Ad x_k + Bd u_{k-d}``, the line shifting by one and taking ``u_k`` last;
    with ``delay`` 0 this is (Ad, Bd) itself.

    Returns
    -------
    a, b : numpy.ndarray
        (nx + n d) x (nx + n d) and (nx + n d) x n.
    """
    ad, bd = np.asarray(ad, float), np.asarray(bd, float)
    if delay == 0:
        return ad.copy(), bd.copy()
    nx, n = bd.shape
    size = nx + n * delay
    a = np.zeros((size, size))
    a[:nx, :nx] = ad
    a[:nx, nx:nx + n] = bd
    a[nx:size - n, nx + n:] = np.eye(n * (delay - 1))
    b = np.zeros((size, n))
    b[size - n:] = np.eye(n)
    return a, b


@dataclass
class SampledLoop:
    """The closed loop ``X' = F X + G y + Bw w``, ``u = Ux X + Uy y``, ``y = Cy X (+ n)``.

    Attributes
    ----------
    F, G, Bw, Cy, Ux, Uy : numpy.ndarray
        See the module header. ``Cy`` picks the plant's joint positions (rad, deviation
        from the set-point); ``Bw`` takes a disturbance torque at the joints (N m).
    delay_samples : int
    velocity : str
        'exact' or 'backward_difference'.
    period : float
        s.
    n : int
        Number of joints.
    """

    F: np.ndarray
    G: np.ndarray
    Bw: np.ndarray
    Cy: np.ndarray
    Ux: np.ndarray
    Uy: np.ndarray
    delay_samples: int
    velocity: str
    period: float
    n: int

    @property
    def matrix(self):
        """Return the closed-loop matrix F + G Cy (measurement without error)."""
        return self.F + self.G @ self.Cy

    def spectral_radius(self):
        """Largest eigenvalue magnitude of :attr:`matrix` (< 1: stable)."""
        return float(np.abs(np.linalg.eigvals(self.matrix)).max())


def _check_delay(delay_samples, name='delay_samples'):
    if isinstance(delay_samples, (bool, np.bool_)) or not isinstance(
            delay_samples, (int, np.integer)) or delay_samples < 0:
        raise ControllerError(f'{name}: expected a whole number of control periods >= 0, '
                              f'got {delay_samples!r}')
    return int(delay_samples)


def closed_loop(model, controller, delay_samples=None, velocity='exact'):
    """Build the sampled closed loop of a designed controller on a LinearModel.

    Parameters
    ----------
    model : LinearModel
        The plant (continuous A, B; discretised here at the controller's period).
    controller : Controller
        A designed controller with ``linear_law()`` (LQR, PID).
    delay_samples : int, optional
        Measurement-to-torque delay of the loop (control periods); default the
        controller's own ``delay_samples``.
    velocity : {'exact', 'backward_difference'}
        The velocity the device reports: the true one, or the backward difference of the
        measured positions over one period.

    Returns
    -------
    SampledLoop

    Raises
    ------
    ControllerError
        An unknown ``velocity``, a negative or fractional delay, or a controller of other
        joints.
    """
    if velocity not in VELOCITIES:
        raise ControllerError(f'velocity: expected one of {VELOCITIES}, got {velocity!r}')
    d = _check_delay(getattr(controller, 'delay_samples', 0) if delay_samples is None
                     else delay_samples)
    controller.check_model(model)
    period = controller.period
    ad, bd = discrete_plant(model, period)
    ac, bc, cc, dc = controller.linear_law()
    n = controller.n
    nx, nc = 2 * n, ac.shape[0]
    npv = n if velocity == 'backward_difference' else 0
    # state X = [x; p; D; c]
    ix = slice(0, nx)
    ip = slice(nx, nx + npv)
    idl = slice(nx + npv, nx + npv + n * d)
    ic = slice(idl.stop, idl.stop + nc)
    size = ic.stop
    cy = np.zeros((n, size))
    cy[:, :n] = np.eye(n)
    # measurement m = [y; v] = Mx X + My y
    mx = np.zeros((2 * n, size))
    my = np.zeros((2 * n, n))
    my[:n] = np.eye(n)
    if velocity == 'exact':
        mx[n:, n:nx] = np.eye(n)
    else:
        my[n:] = np.eye(n) / period
        mx[n:, ip] = -np.eye(n) / period
    # u = Cc c + Dc m
    ux = dc @ mx
    ux[:, ic] += cc
    uy = dc @ my
    f = np.zeros((size, size))
    g = np.zeros((size, n))
    f[ix, ix] = ad
    if d == 0:
        f[ix] += bd @ ux
        g[ix] += bd @ uy
    else:
        f[ix, idl.start:idl.start + n] += bd               # a_k = u_{k-d}, the oldest
        f[idl.start:idl.stop - n, idl.start + n:idl.stop] = np.eye(n * (d - 1))
        f[idl.stop - n:idl.stop] += ux                     # u_k enters last
        g[idl.stop - n:idl.stop] += uy
    if npv:
        g[ip] = np.eye(n)                                  # p' = y
    f[ic] += bc @ mx
    f[ic, ic] += ac
    g[ic] += bc @ my
    bw = np.zeros((size, n))
    bw[ix] = bd
    return SampledLoop(f, g, bw, cy, ux, uy, d, velocity, period, n)


def closed_loop_matrix(model, controller, delay_samples=None, velocity='exact'):
    """Return the closed-loop matrix of :func:`closed_loop` (same parameters)."""
    return closed_loop(model, controller, delay_samples, velocity).matrix


def spectral_radius(model, controller, delay_samples=None, velocity='exact'):
    """Largest closed-loop eigenvalue magnitude (same parameters as :func:`closed_loop`)."""
    return closed_loop(model, controller, delay_samples, velocity).spectral_radius()


def delay_margin(model, controller, max_delay=5, velocity='exact'):
    """Largest delay d (periods) such that the loop is stable at every delay 0..d.

    Returns -1 if the loop is unstable without delay, ``max_delay`` if it is stable up to
    there (the margin may be larger).
    """
    max_delay = _check_delay(max_delay, 'max_delay')
    margin = -1
    for d in range(max_delay + 1):
        if spectral_radius(model, controller, d, velocity) >= 1.0:
            break
        margin = d
    return margin


def check_sampled_stability(model, controller, what, delay_samples=None):
    """Refuse a design unstable at its configured delay (exact velocity), saying why.

    ``what`` names the design in the message ('LQR', 'PID'); ``delay_samples`` defaults to
    the controller's. Returns the spectral radius.

    Raises
    ------
    ControllerError
        The spectral radius of the sampled closed loop at that delay is not below 1 (or
        not finite).
    """
    d = controller.delay_samples if delay_samples is None else _check_delay(delay_samples)
    rho = spectral_radius(model, controller, d)
    if not rho < 1.0:
        raise ControllerError(
            f'the {what} design is not stable at its configured delay_samples = {d}: the '
            f'sampled closed loop (plant, delay, estimator, controller) has spectral radius '
            f'{rho:.6g} (expected < 1)')
    return rho


def quantize(e, quantum, offset=0.0):
    """Read a deviation ``e`` (rad) in whole counts, the set-point ``offset`` counts past one.

    ``quantum * (round(e / quantum + offset) - offset)``: the position in whole counts,
    relative to the set-point; ``offset`` in [0, 1) (a scalar, or one per joint).
    """
    return quantum * (np.round(e / quantum + offset) - offset)


def simulate(loop, steps, disturbance=None, quantum=None, offset=0.0, x0=None):
    """Run the linear sampled loop for ``steps`` periods from ``x0`` (default at rest).

    Parameters
    ----------
    loop : SampledLoop
    steps : int
    disturbance : callable, optional
        ``disturbance(k)`` -> joint torque (n, N m) over period k.
    quantum : float, optional
        Encoder resolution (rad); ``None`` measures exactly.
    offset : float or array_like
        The set-point's place between two counts (fraction of a count): a scalar, (n,) per
        joint, or (n, b) to run b loops at once (one column each).
    x0 : array_like, optional
        Initial loop state (len(loop.F),) or (len(loop.F), b).

    Returns
    -------
    dict
        ``q`` (steps + 1, n[, b]) true joint deviations (rad), ``y`` measured, ``u`` torque
        deviations commanded (N m), at each sample.
    """
    offset = np.asarray(offset, float)
    batch = offset.shape[1] if offset.ndim == 2 else None
    size, n = loop.F.shape[0], loop.n
    shape = (size,) if batch is None else (size, batch)
    x = np.zeros(shape) if x0 is None else np.array(np.broadcast_to(x0, shape), float)
    if batch is None and offset.ndim == 0:
        offset = np.full(n, float(offset))
    out_shape = (steps + 1, n) if batch is None else (steps + 1, n, batch)
    out = {key: np.zeros(out_shape) for key in ('q', 'y', 'u')}
    f, g, cy, ux, uy, bw = loop.F, loop.G, loop.Cy, loop.Ux, loop.Uy, loop.Bw
    for k in range(steps + 1):
        q = cy @ x
        y = q if quantum is None else quantize(q, quantum, offset)
        u = ux @ x + uy @ y
        out['q'][k], out['y'][k], out['u'][k] = q, y, u
        if k == steps:
            break
        x = f @ x + g @ y
        if disturbance is not None:
            w = np.asarray(disturbance(k), float)
            x = x + (bw @ w if batch is None else (bw @ w)[:, None])
    return out


def rest_torque_noise(loop, quantum, offsets=8, steps=3000, settle=1000, seed=0):
    """Torque noise at rest with the encoder's quantizer in the loop (N m RMS per joint).

    The loop starts at rest at the set-point, which lies between two counts; each trial
    puts every joint's set-point at its own fraction of a count (the first trial at 0.5 on
    every joint, the others drawn uniformly, reproducibly from ``seed``). The RMS of each
    joint's torque about its mean is measured after ``settle`` periods.

    Returns
    -------
    dict
        ``rms_nm`` (n,) the largest RMS over the trials per joint, ``peak_nm`` (n,) the
        largest deviation of the torque from its mean, ``position_rms_rad`` (n,).
    """
    n = loop.n
    rng = np.random.default_rng(seed)
    phase = rng.uniform(0.0, 1.0, (n, offsets))
    phase[:, 0] = 0.5
    run = simulate(loop, steps, quantum=quantum, offset=phase)
    u = run['u'][settle:]
    dev = u - u.mean(axis=0)
    q = run['q'][settle:]
    return {'rms_nm': np.sqrt((dev ** 2).mean(axis=0)).max(axis=1),
            'peak_nm': np.abs(dev).max(axis=(0, 2)),
            'position_rms_rad': np.sqrt(((q - q.mean(axis=0)) ** 2).mean(axis=0)).max(axis=1)}


def push_response(loop, jacobian, force=5.0, axis=2, start=0.05, stop=0.30, end=0.60,
                  quantum=None, offset=0.5):
    """Run the paper's push on the linear sampled loop: ``force`` N along a TCP axis.

    The push is the joint torque ``J^T F`` (``jacobian``: 6 x n, actuated velocities to
    the TCP twist [v; w], world axes) from ``start`` to ``stop`` s; the TCP deviation is
    ``J dq`` (small displacements). Rendered stiffness: ``force`` over the largest TCP
    displacement along ``axis`` (N/mm).

    Returns
    -------
    dict
        ``max_dev_rad`` (n,), ``tcp_max_dev_mm`` (3,), ``tcp_max_rot_rad`` (3,),
        ``stiffness_n_per_mm``, ``max_torque_dev_nm`` (n,), ``meets_table_ii`` (bool) and
        the three ``checks``.
    """
    jacobian = np.asarray(jacobian, float)
    period = loop.period
    wrench = np.zeros(6)
    wrench[axis] = force
    torque = jacobian.T @ wrench
    k0, k1 = int(round(start / period)), int(round(stop / period))
    steps = int(round(end / period))
    zero = np.zeros(loop.n)
    run = simulate(loop, steps, lambda k: torque if k0 <= k < k1 else zero, quantum,
                   offset)
    dq = run['q']
    tcp = dq @ jacobian.T
    pos = np.abs(tcp[:, :3]).max(axis=0)
    rot = np.abs(tcp[:, 3:]).max(axis=0)
    dev = np.abs(dq).max(axis=0)
    lim = DISTURBANCE_LIMITS
    checks = {'joint_deviation': bool(dev.max() < lim['joint_deviation_rad']),
              'tcp_position': bool(pos.max() < lim['tcp_position_m']),
              'tcp_orientation': bool(rot.max() < lim['tcp_orientation_rad'])}
    along = pos[axis] if axis < 3 else 0.0
    return {'max_dev_rad': dev, 'tcp_max_dev_mm': pos * 1e3, 'tcp_max_rot_rad': rot,
            'stiffness_n_per_mm': float(force / max(along * 1e3, 1e-12)),
            'max_torque_dev_nm': np.abs(run['u']).max(axis=0),
            'checks': checks, 'meets_table_ii': all(checks.values())}


def design_figures(model, controller, jacobian, delay_samples=1, velocity='exact',
                   quantum=ENCODER_RESOLUTION, encoder_scales=(1, 2, 4, 8), max_delay=5,
                   offsets=8, torque_limit=None):
    """Measure what a design renders on the linear sampled loop: margins, stiffness, noise.

    At ``delay_samples`` (default 1, the realistic device): the 5 N push along x, y and z
    (:func:`push_response`), the torque noise at rest with the quantizer
    (:func:`rest_torque_noise`) at each encoder scale (multiples of ``quantum``). The
    encoder margin is the coarsest scale at which the loop is stable and its rest torque
    (feed-forward ``model.tau0`` plus the noise's peak) stays inside ``torque_limit``
    (default the controller's): no saturation chatter. The delay margin is
    :func:`delay_margin`'s.

    This is the function the tuned parameter files (config/*_realistic.yaml) were chosen
    with: a few hundred designs, each judged by these figures.

    Returns
    -------
    dict
        ``delay_margin_samples``, ``spectral_radius`` (at ``delay_samples``),
        ``encoder_margin``, ``encoder`` {scale: {rms_nm, peak_nm}}, ``push`` {axis:
        :func:`push_response`}, ``stiffness_n_per_mm`` (x, y, z), ``rest_torque_rms_nm``
        (n,) at the nominal encoder, ``meets_table_ii``.
    """
    loop = closed_loop(model, controller, delay_samples, velocity)
    rho = loop.spectral_radius()
    limits = controller.torque_limits if torque_limit is None else np.broadcast_to(
        np.asarray(torque_limit, float), (controller.n,))
    out = {'delay_margin_samples': delay_margin(model, controller, max_delay, velocity),
           'spectral_radius': rho, 'encoder': {}, 'push': {}}
    margin = 0
    for scale in encoder_scales:
        if rho >= 1.0:
            break
        noise = rest_torque_noise(loop, quantum * scale, offsets)
        out['encoder'][scale] = {key: noise[key].tolist() for key in ('rms_nm', 'peak_nm')}
        if np.all(np.abs(model.tau0) + noise['peak_nm'] < limits):
            margin = scale
        else:
            break
    out['encoder_margin'] = margin
    if rho < 1.0:
        for axis, name in enumerate('xyz'):
            out['push'][name] = push_response(loop, jacobian, axis=axis)
        out['stiffness_n_per_mm'] = [out['push'][a]['stiffness_n_per_mm'] for a in 'xyz']
        out['meets_table_ii'] = all(out['push'][a]['meets_table_ii'] for a in 'xyz')
        first = out['encoder'].get(encoder_scales[0])
        out['rest_torque_rms_nm'] = None if first is None else first['rms_nm']
    else:
        out['stiffness_n_per_mm'] = None
        out['meets_table_ii'] = False
        out['rest_torque_rms_nm'] = None
    return out
