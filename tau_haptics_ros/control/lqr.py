# LQR with integral action on the joint-space linear model (the paper's Section IV.C), and
# its sampled-data version for a device with a measurement-to-torque delay.
#
# Ideal design (the paper's, delay_samples = 0 and no estimator): augmented state
# z = [q - r; qd; xi], xi = integral of (r - q) dt (3n states), discrete design at the
# control period T on the zero-order-hold model (Ad, Bd):
#
#     z_{k+1} = [[Ad, 0], [-T [I 0], I]] z_k + [Bd; 0] u_k,     u = -K z,
#     tau = tau0 + u   (tau0: the torque holding the set-point against gravity),
#
# K minimising sum z^T Q z + u^T R u with Q = diag(w_q I, w_v I, w_i I), R = w_r I
# (control.dlqr). With a TCP weight beta > 0 the position and integral blocks also weigh the
# TCP's deviation: w_q (I + beta Jt^T Jt) and w_i (I + beta Jt^T Jt), Jt = diag(I/l, I) J
# (J the TCP Jacobian at the operating point, 6 x n; l in m/rad: a translation of l theta
# weighs as a rotation of theta, 1 m/rad by default, Table II's 1 mm against its 1 mrad).
# Where the mechanism turns the TCP most per joint radian (the workspace's corners), the
# loop's bandwidth then goes into holding the TCP's orientation; the joint-space term keeps
# every joint's own step fast (Table II's step tests are per joint). The continuous design
# (control.lqr on the continuous augmented model) is available too. Saturated outputs
# freeze the integrator (conditional integration).
#
# Delay-augmented design (delay_samples = d >= 1 and/or the Kalman estimator): the torques
# in flight are states, s = [q - r; qd; xi; u_{k-d}; ...; u_{k-1}] (3n + n d),
#
#     x_{k+1} = Ad x_k + Bd u_{k-d},   xi_{k+1} = xi_k - T (q_k - r),
#     [u_{k-d+1}; ...; u_k] = shift of the line, u_k entering last,
#
# K = dlqr on it with Q = diag(w_q I, w_v I, w_i I, 0), R = w_r I; the in-flight torques
# are the controller's own past saturated outputs (minus the current tau0). With the
# Kalman estimator (estimator.py) [q - r; qd] is replaced by the current estimate x_f from
# the quantized positions, and a constant-disturbance estimate w_f (if configured) is
# cancelled: u = -K [x_f; xi; U] - w_f. The integrator integrates the measured q - r.
#
# Reference trajectory (reference_headroom h > 0; 0 is the paper's law): r above is not the
# set-point itself but r_f, which moves to the set-point along the fastest trajectory with
# each joint's acceleration bounded by a_i = h min_j (tau_lim_j - |tau0_j|) / |M_ji| (M the
# model's mass matrix, inv(B's lower block); the torque joint i's acceleration alone takes
# from every motor, within the headroom its gravity load leaves), and qd in z becomes
# qd - r_f', the feed-forward M r_f'' added (trajectory.py). A set-point step then reaches
# the loop as a motion the motors can follow instead of a step that saturates every motor
# (which distorts the MIMO law's torque direction); the feedback K, hence the loop's
# stiffness and stability, is unchanged. At a reset with q, r_f starts at q, at rest:
# nothing to make bumpless in the integral state.
"""LQR with integral action: design on a LinearModel and the discrete control law."""

from dataclasses import asdict, dataclass

import control
import numpy as np
from scipy.linalg import block_diag

from .base import Controller, ControllerError, check_fields
from .estimator import KalmanEstimator, KalmanSettings
from .sampled import check_sampled_stability, discrete_plant
from .trajectory import ReferenceTrajectory, mimo_accelerations

__all__ = ['LqrWeights', 'LqrController', 'augmented_model', 'delay_integral_model',
           'DEADBEAT_FLOOR']

#: Discrete eigenvalues smaller than this in magnitude (the delay line's deadbeat modes,
#: z = 0 exactly in exact arithmetic) are reported by ``closed_loop_poles`` as if of this
#: magnitude: ln(1e-12) / T = -27631 1/s at T = 1 ms, finite and stable.
DEADBEAT_FLOOR = 1e-12


@dataclass(frozen=True)
class LqrWeights:
    """Diagonal LQR weights (relative to each other): Q blocks and R.

    Attributes
    ----------
    position, velocity, integral : float
        Weights of q - r (1/rad^2), qd (s^2/rad^2) and the integral of r - q (1/(rad s)^2).
    effort : float
        Weight of the torque deviation u (1/(N m)^2).
    setpoint_weight : float
        b in 0..1: at a set-point change the proportional part acts on q - (b r + (1 - b) q),
        the rest reaching the joint through the integrator (2-DOF, like a PID's b); 1 is the
        plain LQR law.
    discrete : bool
        Design in discrete time at the control period (default) or in continuous time.
    reference_headroom : float
        h in 0..1: the fraction of each motor's torque headroom a set-point change may take
        to accelerate the reference trajectory (module header); 0 (the default, the
        paper's law): no trajectory, the set-point reaches the loop as it is.
    tcp_weight : float
        beta >= 0 (module header): the weight of the TCP's deviation beside the joints'
        in the position and integral blocks, through the TCP Jacobian at the operating
        point; 0 (the default, the paper's) weighs the joints alone.
    tcp_length : float
        l (m/rad, > 0) of the TCP term: a translation of l theta weighs as a rotation of
        theta (default 1: Table II's 1 mm against 1 mrad).
    """

    position: float = 1.0e6
    velocity: float = 1.0e2
    integral: float = 1.0e8
    effort: float = 1.0
    setpoint_weight: float = 1.0
    discrete: bool = True
    reference_headroom: float = 0.0
    tcp_weight: float = 0.0
    tcp_length: float = 1.0

    def __post_init__(self):
        check_fields(self, 'LQR weight', ('position', 'velocity', 'integral', 'effort'),
                     'a finite number >= 0', strict=False)
        if not self.effort > 0:
            raise ControllerError(f'LQR weight effort: must be > 0, got {self.effort!r}')
        if not 0 <= self.setpoint_weight <= 1:
            raise ControllerError(f'LQR setpoint_weight: expected 0..1, got '
                                  f'{self.setpoint_weight!r}')
        if not 0 <= self.reference_headroom <= 1:
            raise ControllerError(f'LQR reference_headroom: expected 0..1 (0: no reference '
                                  f'trajectory), got {self.reference_headroom!r}')
        if not (isinstance(self.tcp_weight, (int, float)) and np.isfinite(self.tcp_weight)
                and self.tcp_weight >= 0):
            raise ControllerError(f'LQR tcp_weight: expected a number >= 0, got '
                                  f'{self.tcp_weight!r}')
        if not (isinstance(self.tcp_length, (int, float)) and np.isfinite(self.tcp_length)
                and self.tcp_length > 0):
            raise ControllerError(f'LQR tcp_length: expected a positive number of m/rad, got '
                                  f'{self.tcp_length!r}')

    def position_blocks(self, n, jacobian=None):
        """Return the (position, integral) blocks of Q (n x n each) for n joints.

        ``jacobian``: the TCP Jacobian at the operating point (6 x n), needed with a
        ``tcp_weight`` above 0.

        Raises
        ------
        ControllerError
            A TCP weight without a finite Jacobian of shape 6 x n.
        """
        if self.tcp_weight == 0:
            return self.position * np.eye(n), self.integral * np.eye(n)
        jac = None if jacobian is None else np.asarray(jacobian, dtype=float)
        if jac is None or jac.shape != (6, n) or not np.all(np.isfinite(jac)):
            raise ControllerError(f'LQR tcp_weight {self.tcp_weight!r}: the model needs a '
                                  f'finite TCP Jacobian of 6 x {n}, got '
                                  f"{None if jac is None else jac.shape}")
        scaled = np.vstack([jac[:3] / self.tcp_length, jac[3:]])
        shape = np.eye(n) + self.tcp_weight * (scaled.T @ scaled)
        shape = 0.5 * (shape + shape.T)          # exactly symmetric, as the Riccati solver wants
        return self.position * shape, self.integral * shape


def augmented_model(a, b, period=None):
    """Augmented (A, B) with the integral of r - q: continuous, or discrete (ZOH) at period."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    n2, m = b.shape
    n = n2 // 2
    sel = np.hstack([np.eye(n), np.zeros((n, n))])
    if period is None:
        aa = np.block([[a, np.zeros((n2, n))], [-sel, np.zeros((n, n))]])
        return aa, np.vstack([b, np.zeros((n, m))])
    disc = control.sample_system(control.ss(a, b, np.eye(n2), np.zeros((n2, m))), period,
                                 method='zoh')
    ad, bd = np.asarray(disc.A), np.asarray(disc.B)
    aa = np.block([[ad, np.zeros((n2, n))], [-period * sel, np.eye(n)]])
    return aa, np.vstack([bd, np.zeros((n, m))])


def delay_integral_model(ad, bd, period, delay):
    """Discrete (A, B) on s = [x; xi; u_{k-d}; ...; u_{k-1}] (see the module header).

    ``ad``, ``bd``: the ZOH plant at ``period`` (s); ``delay``: d >= 0 periods.
    """
    ad, bd = np.asarray(ad, float), np.asarray(bd, float)
    nx, n = bd.shape
    size = nx + n + n * delay
    a = np.zeros((size, size))
    a[:nx, :nx] = ad
    a[nx:nx + n, :n] = -period * np.eye(n)
    a[nx:nx + n, nx:nx + n] = np.eye(n)
    b = np.zeros((size, n))
    if delay == 0:
        b[:nx] = bd
    else:
        line = nx + n
        a[:nx, line:line + n] = bd                       # the oldest torque acts now
        a[line:size - n, line + n:] = np.eye(n * (delay - 1))
        b[size - n:] = np.eye(n)
    return a, b


def _continuous_equivalent(eig, period):
    """log(z) / T with |z| floored at :data:`DEADBEAT_FLOOR` (finite for z = 0)."""
    eig = np.asarray(eig, dtype=complex)
    mag = np.maximum(np.abs(eig), DEADBEAT_FLOOR)
    return (np.log(mag) + 1j * np.angle(eig)) / period


#: Smallest singular value of [[A, B], [C, 0]] relative to its largest for integral action
#: to be possible (TAU at home: 7.3e-3; a motor that moves nothing: 2.5e-18).
INTEGRAL_ACTION_RANK_TOL = 1e-9


def check_integral_action(a, b):
    """Refuse a plant whose joints cannot all be held at a set-point by integral action.

    Integral action on every joint's position error settles only if the square matrix
    [[A, B], [C, 0]] (C the positions of x = [q; qd]) has full rank: as many independent
    torques as joints, and no transmission zero at s = 0 (z = 1 sampled). Where it is
    rank-deficient the augmented loop has an uncontrollable mode at exactly s = 0, which a
    Riccati solver and a spectral-radius check then accept or refuse by rounding alone.

    Raises
    ------
    ControllerError
        The rank condition fails (with the relative singular value found).
    """
    a, b = np.asarray(a, float), np.asarray(b, float)
    n2, m = b.shape
    n = n2 // 2
    c = np.hstack([np.eye(n), np.zeros((n, n))])
    full = np.block([[a, b], [c, np.zeros((n, m))]])
    sv = np.linalg.svd(full, compute_uv=False)
    if full.shape[0] != full.shape[1] or not sv[-1] > INTEGRAL_ACTION_RANK_TOL * sv[0]:
        raise ControllerError(
            f'linear model: the LQR\'s integral action is not stable on it: [[A, B], [C, 0]] '
            f'({full.shape[0]} x {full.shape[1]}) has relative singular value '
            f'{sv[-1] / sv[0]:.3g} (expected > {INTEGRAL_ACTION_RANK_TOL:g}): the motors cannot '
            f'hold every joint at its set-point (fewer independent torques than joints, or a '
            f'transmission zero at s = 0)')


def _riccati_gain(solve, aa, bb, q, r):
    """Return the LQR gain of ``solve`` (control.dlqr or control.lqr); ControllerError if none.

    A Riccati equation without a finite stabilising solution (a joint no motor moves, say)
    makes the solver raise; where rounding lets it return, the sampled-stability check
    refuses the gains instead. Either way the design is refused as not stable.
    """
    try:
        gain, _, _ = solve(aa, bb, q, r)
    except (ValueError, np.linalg.LinAlgError) as err:
        raise ControllerError(f'LQR design: the closed loop is not stable with any gain: the '
                              f'Riccati equation has no finite stabilising solution ({err})')
    return gain


class LqrController(Controller):
    """Centralised (MIMO) wall controller: LQR state feedback with integral action.

    Parameters
    ----------
    joint_names, period, torque_limits
        See :class:`~tau_haptics_ros.control.base.Controller`.
    weights : LqrWeights
    model : LinearModel, optional
        Design immediately on this model (see :meth:`design`).
    anti_windup : bool
        Freeze the integrator while an output saturates (default). ``False`` gives the naive
        integrator, for comparison.
    delay_samples : int
        The device's measurement-to-torque delay (control periods) the design accounts for:
        the torques in flight become states (default 0: the paper's ideal design).
    estimator : KalmanSettings, optional
        Run on a steady-state Kalman estimate of [q - r; qd] from the positions alone (the
        reported velocity is then never used); ``None`` (default) feeds back the measured
        q and qd.
    """

    kind = 'lqr'

    def __init__(self, joint_names, period, torque_limits, weights=None, model=None,
                 anti_windup=True, delay_samples=0, estimator=None):
        super().__init__(joint_names, period, torque_limits)
        self.weights = LqrWeights() if weights is None else weights
        self.anti_windup = anti_windup
        if (isinstance(delay_samples, bool) or not isinstance(delay_samples, (int, np.integer))
                or not 0 <= delay_samples):
            raise ControllerError(f'delay_samples: expected a whole number of control periods '
                                  f'>= 0, got {delay_samples!r}')
        if estimator is not None and not isinstance(estimator, KalmanSettings):
            raise ControllerError(f'estimator: expected KalmanSettings or None, got '
                                  f'{estimator!r}')
        self.delay_samples = int(delay_samples)
        self.estimator_settings = estimator
        self.ideal = self.delay_samples == 0 and estimator is None
        if not (self.ideal or self.weights.discrete):
            raise ControllerError('lqr.discrete: the delay-augmented design (delay_samples '
                                  f'{self.delay_samples}, estimator '
                                  f'{"kalman" if estimator else "none"}) is discrete only, got '
                                  'discrete = False')
        self.gain = None
        self.estimator = None
        self.xi = np.zeros(self.n)
        self.inflight = np.zeros((self.delay_samples, self.n))   # absolute torques, oldest first
        self._z = np.zeros(3 * self.n + self.n * self.delay_samples)
        # z's in-flight block as a (delay, n) view: the law writes inflight - ff into it
        self._z_inflight = self._z[3 * self.n:].reshape(self.inflight.shape)
        self._trajectory = self.weights.reference_headroom > 0   # a reference trajectory
        self.trajectory = None                # its ReferenceTrajectory, set with the gains
        if model is not None:
            self.design(model)

    # -- design -------------------------------------------------------------------------
    def design(self, model):
        """Compute the gain K (n x (3n + n d)) on a LinearModel; feed-forward = its tau0.

        Raises
        ------
        ControllerError
            The model is unusable, the Kalman design fails, or (discrete designs) the
            sampled closed loop is unstable at ``delay_samples``; the previous gains stay.
        """
        self.check_model(model)
        check_integral_action(model.A, model.B)
        w = self.weights
        n, d = self.n, self.delay_samples
        q_pos, q_int = w.position_blocks(n, model.tcp_jacobian)
        blocks = [q_pos, w.velocity * np.eye(n), q_int]
        r = w.effort * np.eye(n)
        estimator = None
        if self.ideal:
            q = block_diag(*blocks)
            if w.discrete:
                aa, bb = augmented_model(model.A, model.B, self.period)
                gain = _riccati_gain(control.dlqr, aa, bb, q, r)
            else:
                aa, bb = augmented_model(model.A, model.B)
                gain = _riccati_gain(control.lqr, aa, bb, q, r)
        else:
            ad, bd = discrete_plant(model, self.period)
            aa, bb = delay_integral_model(ad, bd, self.period, d)
            q = block_diag(*blocks, np.zeros((n * d, n * d)))
            gain = _riccati_gain(control.dlqr, aa, bb, q, r)
            if self.estimator_settings is not None:
                estimator = KalmanEstimator(ad, bd, d, self.estimator_settings, self.period)
        previous = (self.gain, self.estimator, getattr(self, '_aa', None),
                    getattr(self, '_bb', None))
        self.gain, self.estimator = np.asarray(gain), estimator
        self._aa, self._bb = aa, bb
        if w.discrete:       # (a continuous design has no sampled law to check)
            try:
                check_sampled_stability(model, self, 'LQR')
            except ControllerError:
                self.gain, self.estimator, self._aa, self._bb = previous
                raise
        self.set_feedforward(model.tau0)
        if self._trajectory:
            self.set_reference_dynamics(np.linalg.inv(model.B[n:]), model.tau0)
        return self.gain

    def schedule_terms(self):
        """Return what a gain schedule keeps of this design, by name (arrays).

        ``gain``: K. With the Kalman estimator also ``kalman_gain`` (its filter gain M) and
        ``ad`` / ``bd`` (the ZOH plant it predicts with): all of it depends on the pose,
        so all of it is interpolated between the schedule's nodes.
        """
        if self.gain is None:
            raise ControllerError('LQR has no gain yet: design(model) first')
        terms = {'gain': self.gain}
        if self.estimator is not None:
            terms.update(kalman_gain=self.estimator.M, ad=self.estimator.ad,
                         bd=self.estimator.bd)
        return terms

    def set_schedule_terms(self, terms):
        """Take a design made elsewhere (a :class:`~.schedule.GainSchedule`'s terms): no design.

        ``terms`` as :meth:`schedule_terms` returns them. The feed-forward is set apart
        (:meth:`set_feedforward`). :meth:`closed_loop_poles` needs a design model and is not
        available after this.

        Raises
        ------
        ControllerError
            A term missing, not finite or of the wrong shape (named); the gains stay.
        """
        n, d = self.n, self.delay_samples
        gain = np.asarray(terms.get('gain'), dtype=float)
        if gain.shape != (n, 3 * n + n * d) or not np.all(np.isfinite(gain)):
            raise ControllerError(f'LQR gain: expected {n} x {3 * n + n * d} finite values, '
                                  f'got shape {gain.shape}')
        estimator = None
        if self.estimator_settings is not None:
            missing = [k for k in ('kalman_gain', 'ad', 'bd') if k not in terms]
            if missing:
                raise ControllerError(f'LQR with the Kalman estimator: the schedule gives no '
                                      f'{", ".join(missing)}')
            ad, bd = (np.asarray(terms[k], dtype=float) for k in ('ad', 'bd'))
            if ad.shape != (2 * n, 2 * n) or bd.shape != (2 * n, n):
                raise ControllerError(f'LQR estimator model: expected ad {2 * n} x {2 * n} '
                                      f'and bd {2 * n} x {n}, got {ad.shape} and {bd.shape}')
            estimator = KalmanEstimator(ad, bd, d, self.estimator_settings, self.period,
                                        gain=terms['kalman_gain'])
        self.gain, self.estimator = gain.copy(), estimator
        self._aa = self._bb = None
        return self.gain

    def _blocks(self):
        """K split as (K_q, K_v, K_i, K_u): positions, velocities, integral, in flight."""
        n = self.n
        g = self.gain
        return g[:, :n], g[:, n:2 * n], g[:, 2 * n:3 * n], g[:, 3 * n:]

    def closed_loop_poles(self):
        """Closed-loop poles: continuous-equivalent (1/s) of the discrete eigenvalues.

        Ideal design: the eigenvalues of A - B K (mapped by log(z) / T when discrete).
        Delay-augmented design: those of the regulator, A - B K on the delay-augmented
        model, and of the Kalman estimator's error, Phi (I - M C) (separation principle:
        together, the eigenvalues of the sampled closed loop on the design model), mapped by
        log(z) / T with |z| floored at :data:`DEADBEAT_FLOOR`: the delay line's modes at
        z = 0 come out at ln(1e-12) / T (-27631 1/s at 1 ms), finite and stable.
        """
        if self._aa is None:
            raise ControllerError('LQR: closed-loop poles need the design model (the gain '
                                  'came from a schedule)')
        eig = np.linalg.eigvals(self._aa - self._bb @ self.gain)
        if self.ideal:
            if self.weights.discrete:
                eig = np.log(eig.astype(complex)) / self.period
        else:
            if self.estimator is not None:
                est = self.estimator
                c = np.zeros((self.n, est.ne))
                c[:, :self.n] = np.eye(self.n)
                eig = np.concatenate([eig, np.linalg.eigvals(
                    est.phi @ (np.eye(est.ne) - est.M @ c))])
            eig = _continuous_equivalent(eig, self.period)
        return eig[np.lexsort((eig.imag, eig.real))]

    def gains(self):
        """JSON-ready description of the design: weights and K split by block."""
        kq, kv, ki, ku = self._blocks()
        out = {'weights': asdict(self.weights), 'K': self.gain.tolist(),
               'K_position': kq.tolist(), 'K_velocity': kv.tolist(),
               'K_integral': ki.tolist(), 'delay_samples': self.delay_samples,
               'estimator': (None if self.estimator_settings is None
                             else {'kind': 'kalman', **asdict(self.estimator_settings)})}
        if not self.ideal:
            out['K_inflight'] = ku.tolist()
        if self.estimator is not None:
            out['kalman_gain'] = self.estimator.M.tolist()
            out['estimator_poles_abs'] = np.abs(np.linalg.eigvals(
                self.estimator.phi - self.estimator.phi @ self.estimator.M
                @ np.eye(self.n, self.estimator.ne))).tolist()
        return out

    def linear_law(self):
        """Return the law as a discrete linear system on m = [q - r; qd] (no saturation).

        Returns (Ac, Bc, Cc, Dc): ``c' = Ac c + Bc m``, ``u = Cc c + Dc m``; the controller
        state c is [xi] (ideal), [xi; U] (delay line U, no estimator) or [s_p; xi; U]
        (Kalman prior s_p = [x_p; w_p]).
        """
        if self.gain is None:
            raise ControllerError('LQR has no gain yet: design(model) first')
        if not self.weights.discrete:
            raise ControllerError('linear_law: the sampled law of a continuous LQR design '
                                  'is not defined (lqr.discrete = False)')
        n, d, t = self.n, self.delay_samples, self.period
        kq, kv, ki, ku = self._blocks()
        eye = np.eye(n)
        nu = n * d
        shift = np.eye(nu, k=n)                      # the line moves up by one slot
        enter = np.zeros((nu, n))
        if d:
            enter[-n:] = eye
        if self.estimator is None:
            # c = [xi; U],  u = -Kq e - Kv v - Ki xi - Ku U
            cc = np.hstack([-ki, -ku])
            dc = np.hstack([-kq, -kv])
            ac = np.block([[eye, np.zeros((n, nu))], [-enter @ ki, shift - enter @ ku]])
            bc = np.block([[-t * eye, np.zeros((n, n))], [enter @ dc]])
            return ac, bc, cc, dc
        est = self.estimator
        ne = est.ne
        ce = np.zeros((n, ne))
        ce[:, :n] = eye
        jf = np.eye(ne) - est.M @ ce                 # s_f = Jf s_p + M e
        kw = np.zeros((n, ne))
        kw[:, :2 * n] = np.hstack([kq, kv])
        if est.nw:
            kw[:, 2 * n:] = eye                      # cancel the disturbance estimate
        cc = np.hstack([-kw @ jf, -ki, -ku])
        dc = np.hstack([-kw @ est.M, np.zeros((n, n))])
        size = ne + n + nu
        ac = np.zeros((size, size))
        bc = np.zeros((size, 2 * n))
        ac[:ne, :ne] = est.phi @ jf
        bc[:ne, :n] = est.phi @ est.M
        if d:
            ac[:ne, ne + n:ne + n + n] = est.gamma   # the oldest torque acts now
        else:
            ac[:ne] += est.gamma @ cc
            bc[:ne] += est.gamma @ dc
        ac[ne:ne + n, ne:ne + n] = eye
        bc[ne:ne + n, :n] = -t * eye
        ac[ne + n:] = enter @ cc
        ac[ne + n:, ne + n:] += shift
        bc[ne + n:] = enter @ dc
        return ac, bc, cc, dc

    # -- running ------------------------------------------------------------------------
    def reset(self, setpoint, q=None, qd=None, tau=None):
        """Hold ``setpoint`` (rad).

        With the torque ``tau`` being applied (and ``q``, ``qd``): bumpless, the integral
        state is set so that the next output continues ``tau``. With ``q`` only: the
        set-point weight b applies, the integral state taking (1 - b) of the proportional
        step. With neither: zero integral state.

        Delay-augmented design: the torques in flight start at ``tau`` (else at the
        feed-forward), the Kalman estimate at [q - r; qd] (0 velocity without ``qd``, at
        the set-point without ``q``) and its disturbance estimate at tau0 - tau, the
        constant torque that holds the device still against ``tau`` (0 without ``tau``).
        """
        if self.gain is None:
            raise ControllerError('LQR has no gain yet: design(model) first')
        self.setpoint = self.check('setpoint', setpoint)
        self.xi = np.zeros(self.n)
        if self._trajectory:
            if self.trajectory is None:
                raise ControllerError('LQR reference trajectory: no mass matrix yet '
                                      '(design(model) or set_reference_dynamics)')
            # from the measured state: a controller taking over mid-approach continues
            # the motion, not a trajectory restarted at rest that then catches up faster
            moving = None if q is None or qd is None else self.check('qd', qd)
            # a start from rest (no velocity given: a take-over) near a held set-point
            # starts on it; a hand-over with the measured velocity (a re-design during an
            # approach, whose set-point is the moving ramp) continues from q as it was
            self.trajectory.reset(self.setpoint if q is None else self.check('q', q), moving,
                                  self.setpoint if moving is None else None)
        if not self.ideal:
            self._reset_augmented(q, qd, tau)
            return
        if q is None:
            return
        e = self.check('q', q) - self._target()
        kq, kv, ki = np.split(self.gain, 3, axis=1)
        if tau is not None:
            qd = np.zeros(self.n) if qd is None else self.check('qd', qd)
            rhs = -kq @ e - kv @ (qd - self._target_rate()) + self.feedforward \
                - self.check('tau', tau)
        else:
            rhs = -(1.0 - self.weights.setpoint_weight) * (kq @ e)
        self.xi = np.linalg.lstsq(ki, rhs, rcond=None)[0]

    def _reset_augmented(self, q, qd, tau):
        n = self.n
        kq, kv, ki, ku = self._blocks()
        ff = self.feedforward
        tau = None if tau is None else self.check('tau', tau)
        self.inflight[:] = ff if tau is None else tau
        e = np.zeros(n) if q is None else self.check('q', q) - self._target()
        v = np.zeros(n) if qd is None else self.check('qd', qd)
        w = None
        if self.estimator is not None:
            if tau is not None and self.estimator.nw:
                w = ff - tau
            self.estimator.reset(np.concatenate([e, v]), w)
        if q is None:
            return
        u_line = (self.inflight - ff).reshape(-1)
        if tau is not None:
            rhs = (ff - tau - kq @ e - kv @ (v - self._target_rate()) - ku @ u_line
                   - (0.0 if w is None else w))
        else:
            rhs = -(1.0 - self.weights.setpoint_weight) * (kq @ e)
        self.xi = np.linalg.lstsq(ki, rhs, rcond=None)[0]

    def track(self, setpoint):
        """Move the set-point (rad) a little, through the set-point weight b.

        A reference step of d changes the proportional part by only b K_q d; the rest,
        (1 - b) K_q d, is moved into the integral state (as :meth:`reset` does at a
        set-point step), so a reference ramp reaches the joints through the integrator,
        smoothly, instead of as a kick of K_q d per period. The Kalman estimate of q - r
        moves with the set-point.
        """
        new = self.check('setpoint', setpoint)
        if self._trajectory:      # r_f follows on its own: nothing to move
            self.setpoint = new
            return
        if self.setpoint is not None and self.gain is not None:
            kq, _, ki, _ = self._blocks()
            delta = new - self.setpoint
            shift = (1.0 - self.weights.setpoint_weight) * (kq @ delta)
            self.xi = self.xi + np.linalg.lstsq(ki, shift, rcond=None)[0]
            if self.estimator is not None:
                self.estimator.shift(delta)
        self.setpoint = new

    def _target(self):
        # the r the loop regulates to: r_f with the trajectory, else the set-point
        return self.setpoint if not self._trajectory else self.trajectory.position

    def _target_rate(self):
        # r's rate (rad/s): r_f' with the trajectory, else 0 (a held set-point)
        return 0.0 if not self._trajectory else self.trajectory.rate

    def set_reference_dynamics(self, mass, tau0):
        """Set the reference trajectory's mass matrix and, from it, its acceleration bounds.

        ``mass``: n x n (kg m^2, actuated joints) at the set-point, for the feed-forward
        M r_f'' and each joint's bound (:func:`~.trajectory.mimo_accelerations` with the
        weights' headroom); ``tau0``: the torques holding the set-point (N m).
        :meth:`design` calls it with the model's.
        """
        accel = mimo_accelerations(mass, self.check('tau0', tau0), self.torque_limits,
                                   self.weights.reference_headroom)
        self.trajectory = ReferenceTrajectory(mass, accel, self.period)

    def _law(self, q, qd, t):
        if not self.ideal:
            return self._law_augmented(q, qd)
        n, z = self.n, self._z
        if not self._trajectory:
            e = q - self.setpoint
            z[:n], z[n:2 * n], z[2 * n:] = e, qd, self.xi   # z = [q - r; qd; xi], reused
        else:
            e = q - self.trajectory.position
            z[:n], z[n:2 * n], z[2 * n:] = e, qd - self.trajectory.rate, self.xi
        u = self.gain @ z
        np.negative(u, out=u)                           # u = -K z, exactly as (-K) z
        if self._trajectory:
            self.trajectory.advance(self.setpoint)
            u += self.trajectory.torque                 # M r_f'' over this period
        tau = self.saturate(self.feedforward + u)
        if not (self.anti_windup and True in self.saturated.tolist()):
            self.xi = self.xi - self.period * self.integral_error(e)
        return tau

    def _law_augmented(self, q, qd):
        # the module header's delay-augmented law; the in-flight torques are the saturated
        # outputs already sent, relative to the current feed-forward
        e = q - self._target()
        n, z, ff = self.n, self._z, self.feedforward
        est = self.estimator
        w = None
        if est is None:
            z[:n], z[n:2 * n] = e, qd
        else:
            s = est.update(e)
            z[:2 * n] = s[:2 * n]
            if est.nw:
                w = s[2 * n:]
        if self._trajectory:
            z[n:2 * n] -= self.trajectory.rate          # the velocity error qd - r_f'
        z[2 * n:3 * n] = self.xi
        np.subtract(self.inflight, ff, out=self._z_inflight)   # z[3n:], in place
        u = -(self.gain @ z)
        if w is not None:
            u = u - w
        if self._trajectory:
            delta = self.trajectory.advance(self.setpoint)
            u = u + self.trajectory.torque              # M r_f'' over this period
        tau = self.saturate(ff + u)
        if not (self.anti_windup and True in self.saturated.tolist()):
            self.xi = self.xi - self.period * self.integral_error(e)
        if self.delay_samples:
            applied = self.inflight[0] - ff
            self.inflight[:-1] = self.inflight[1:]
            self.inflight[-1] = tau
        else:
            applied = tau - ff
        if est is not None:
            est.predict(applied)
        if self._trajectory and est is not None:
            est.shift(delta)           # the estimate is of q - r_f: r_f moved
        return tau
