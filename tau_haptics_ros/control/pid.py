# Six independent 2-DOF PIDs (the paper's Section IV.D), one per actuated joint.
#
# Each joint i sees the SISO plant J_i s^2 + d_i s (effective inertia and damping at that
# joint: the diagonals of the model's reduced mass and damping matrices; gravity is taken by
# the feed-forward tau0). Pole placement at the closed-loop natural frequency w and damping z
# with a third pole at a w (Astrom & Murray, Feedback Systems, PID for a second-order plant):
#
#     (s^2 + 2 z w s + w^2)(s + a w)  ==  J s^3 + (d + Kd) s^2 + Kp s + Ki, divided by J
#     Kp = J w^2 (1 + 2 z a),   Ki = J a w^3,   Kd = J w (2 z + a) - d
#
# The 2-DOF law with set-point weights b, c, derivative filter N and back-calculation
# anti-windup (tracking time Tt), discretised at period T (Astrom & Wittenmark, 8.3):
#
#     P   = Kp (b (r - o) - (y - o))
#     D_k = Td/(Td + N T) D_{k-1} + Kp Td N/(Td + N T) ((c r - y)_k - (c r - y)_{k-1})
#     v   = tau0 + P + I + D,   u = sat(v)
#     I  += Ki T (r - y) + T/Tt (u - v)
#
# in the coordinates of the operating point o, the position the PIDs were last reset at:
# no term depends on the absolute joint angles (the textbook's P = Kp (b r - y) differs by
# the constant Kp (1 - b) o, a kick of up to the torque limit when the loop takes over a
# device resting away from the zero angles with a zero integral). The D term's differences
# and the integral's r - y are shift-free already.
#
# y is the measured position only: the derivative comes from positions through the filter
# N, never from the velocity the device reports. The design is checked on the sampled loop
# (sampled.py) with the device's measurement-to-torque delay of d periods: a design whose
# spectral radius there is not below 1 is refused.
"""Six 2-DOF PIDs with derivative filter and back-calculation anti-windup."""

from dataclasses import asdict, dataclass

import numpy as np

from .. import native
from .base import Controller, ControllerError, check_fields
from .sampled import check_sampled_stability
from .trajectory import ReferenceTrajectory, siso_accelerations

#: the law's arithmetic in C++ (_laws.cpp), where built: the same to the bit; else the
#: Python law
_native_law = native.law('pid_law')

__all__ = ['PidTargets', 'PidGains', 'PidController', 'siso_plants']


@dataclass(frozen=True)
class PidTargets:
    """Design targets shared by the six PIDs.

    Attributes
    ----------
    natural_frequency : float
        Closed-loop natural frequency w (rad/s); the paper's 100.
    damping : float
        Closed-loop damping z; the paper's 0.78.
    pole_ratio : float
        Third closed-loop pole at -pole_ratio * w.
    b, c : float
        Set-point weights of the proportional and derivative terms.
    filter_n : float
        Derivative filter: the D term's high-frequency gain is limited to N Kp.
    tracking_ratio : float
        Anti-windup tracking time Tt = tracking_ratio * sqrt(Ti Td).
    reference_headroom : float
        h in 0..1: with h > 0 each PID regulates to a reference trajectory towards its
        set-point, accelerated within h of its own motor's torque headroom over its own
        inertia (trajectory.py, :func:`~.trajectory.siso_accelerations`), with the
        feed-forward J_i r_f''; 0 (default, the paper's law): the set-point as it is.
    """

    natural_frequency: float = 100.0
    damping: float = 0.78
    pole_ratio: float = 1.0
    b: float = 0.5
    c: float = 0.0
    filter_n: float = 10.0
    tracking_ratio: float = 1.0
    reference_headroom: float = 0.0

    def __post_init__(self):
        check_fields(self, 'PID target', ('natural_frequency', 'damping', 'pole_ratio',
                                          'filter_n', 'tracking_ratio'), 'a positive number')
        for name in ('b', 'c', 'reference_headroom'):
            value = getattr(self, name)
            if not (np.isfinite(value) and 0 <= value <= 1):
                what = name if name == 'reference_headroom' else f'set-point weight {name}'
                raise ControllerError(f'PID {what}: expected 0..1, got {value!r}')


@dataclass(frozen=True)
class PidGains:
    """The gains of one joint's PID (SI: N m/rad, N m/(rad s), N m s/rad, s)."""

    kp: float
    ki: float
    kd: float
    b: float
    c: float
    filter_n: float
    tt: float
    inertia: float
    damping: float


def siso_plants(model):
    """Effective inertia (kg m^2) and damping (N m s/rad) seen at each joint of a LinearModel.

    From B = [0; M_r^-1] and A_qv = -M_r^-1 D_r: the diagonals of M_r and D_r.
    """
    n = len(model.joint_names)
    m_r = np.linalg.inv(model.B[n:])
    d_r = -m_r @ model.A[n:, n:]
    return np.diag(m_r).copy(), np.diag(d_r).copy()


def design_gains(targets, inertia, damping):
    """Pole-placement gains of one PID for the plant inertia s^2 + damping s."""
    w, z, a = targets.natural_frequency, targets.damping, targets.pole_ratio
    kp = inertia * w ** 2 * (1 + 2 * z * a)
    ki = inertia * a * w ** 3
    kd = inertia * w * (2 * z + a) - damping
    if kd <= 0:
        raise ControllerError(f'PID: the plant damping {damping:g} N m s/rad exceeds what '
                              f'w = {w:g} rad/s needs (Kd = {kd:g} <= 0)')
    tt = targets.tracking_ratio * np.sqrt((kp / ki) * (kd / kp))
    return PidGains(kp, ki, kd, targets.b, targets.c, targets.filter_n, tt, inertia, damping)


class PidController(Controller):
    """Decentralised (SISO) wall controller: one 2-DOF PID per actuated joint.

    Parameters
    ----------
    joint_names, period, torque_limits
        See :class:`~tau_haptics_ros.control.base.Controller`.
    targets : PidTargets
    model : LinearModel, optional
        Design immediately on this model's SISO plants (see :meth:`design`).
    anti_windup : bool
        Back-calculation (default); ``False`` gives the naive integrator, for comparison.
    delay_samples : int
        The device's measurement-to-torque delay (control periods) the design is checked
        at (default 0): :meth:`design` refuses gains whose sampled loop is unstable there.
    """

    kind = 'pid'

    def __init__(self, joint_names, period, torque_limits, targets=None, model=None,
                 anti_windup=True, delay_samples=0):
        super().__init__(joint_names, period, torque_limits)
        if (isinstance(delay_samples, bool) or not isinstance(delay_samples, (int, np.integer))
                or not 0 <= delay_samples):
            raise ControllerError(f'delay_samples: expected a whole number of control periods '
                                  f'>= 0, got {delay_samples!r}')
        self.delay_samples = int(delay_samples)
        self.targets = PidTargets() if targets is None else targets
        self.anti_windup = anti_windup
        self.pids = None
        self.integral = np.zeros(self.n)
        self.deriv = np.zeros(self.n)
        self.prev_dy = None
        self.origin = None              # the operating point o (rad), set by reset()
        self._weighted_for = None
        self.trajectory = None          # ReferenceTrajectory with reference_headroom > 0
        #: compute the law in _laws.cpp where it is built (False: in Python, the reference)
        self.native = _native_law is not None
        if model is not None:
            self.design(model)

    def design(self, model):
        """Compute the six PIDs from the model's SISO plants; feed-forward = model tau0.

        Raises
        ------
        ControllerError
            The model is unusable, a gain is not positive, or the sampled closed loop on
            the (MIMO) model is unstable at ``delay_samples``; the previous gains stay.
        """
        self.check_model(model)
        inertia, damping = siso_plants(model)
        pids = [design_gains(self.targets, j, d) for j, d in zip(inertia, damping)]
        previous = self.__dict__.copy()
        self._set_gains(pids)
        try:
            check_sampled_stability(model, self, 'PID')
        except ControllerError:
            self.__dict__.update(previous)
            raise
        self.set_feedforward(model.tau0)
        h = self.targets.reference_headroom
        if h > 0:     # SISO: each joint's own inertia and motor
            self.trajectory = ReferenceTrajectory(
                np.diag(inertia), siso_accelerations(inertia, model.tau0, self.torque_limits, h),
                self.period)
        return self.pids

    def _set_gains(self, pids):
        self.pids = pids
        v = np.array([[p.kp, p.ki, p.kd, p.b, p.c, p.filter_n, p.tt] for p in self.pids])
        self.kp, self.ki, self.kd, self.b, self.c, self.nf, self.tt = v.T.copy()   # (rows)
        td = self.kd / self.kp
        self.ad = td / (td + self.nf * self.period)
        self.bd = self.kp * td * self.nf / (td + self.nf * self.period)
        self._ki_t = self.ki * self.period      # grouped as in ki * period * (r - q)
        self._t_tt = self.period / self.tt
        self._weighted_for = None

    def linear_law(self):
        """Return the six PIDs as one discrete linear system on m = [q - r; qd] (no saturation).

        Controller state c = [D_{k-1}; e_{k-1}; I_k] (e = q - r, constant set-point):
        ``D_k = a D_{k-1} - b_d (e_k - e_{k-1})``, ``u_k = -Kp e_k + I_k + D_k``,
        ``I_{k+1} = I_k - Ki T e_k``. The qd columns of Bc and Dc are zero.

        Returns
        -------
        Ac, Bc, Cc, Dc : numpy.ndarray
            ``c' = Ac c + Bc m``, ``u = Cc c + Dc m``.
        """
        if self.pids is None:
            raise ControllerError('PID has no gains yet: design(model) first')
        n = self.n
        a, bd = np.diag(self.ad), np.diag(self.bd)
        eye, zero = np.eye(n), np.zeros((n, n))
        cc = np.hstack([a, bd, eye])
        dc = np.hstack([-np.diag(self.kp) - bd, zero])
        ac = np.block([[a, bd, zero], [zero, zero, zero], [zero, zero, eye]])
        bc = np.block([[-bd, zero], [eye, zero], [-np.diag(self._ki_t), zero]])
        return ac, bc, cc, dc

    def closed_loop_poles(self):
        """Design poles of each joint's loop (1/s): the targets, identical for every joint."""
        t = self.targets
        w, z = t.natural_frequency, t.damping
        pair = -z * w + 1j * w * np.sqrt(max(0.0, 1 - z * z))
        return np.array([pair, np.conj(pair), -t.pole_ratio * w] * self.n)

    def gains(self):
        """JSON-ready description: targets and each joint's gains."""
        return {'targets': asdict(self.targets),
                'joints': {name: asdict(p) for name, p in zip(self.joint_names, self.pids)}}

    def reset(self, setpoint, q=None, qd=None, tau=None):
        """Hold ``setpoint`` (rad).

        The operating point o of the set-point weighting (module header) becomes ``q``, the
        measured position the PIDs start from (``setpoint`` without it): a step of the
        set-point from there is weighted by b, as the 2-DOF structure means, whatever the
        absolute angles. With ``q``: no derivative kick (the filter starts from the current
        error). With the torque ``tau`` being applied too: bumpless, the integral is set so
        that the next output continues ``tau``. Otherwise the integral starts at zero, so
        the next output is the feed-forward plus b Kp (setpoint - q): exactly the
        feed-forward for a reference at the measured position (the wall loop's take-over).
        ``qd`` is checked like the other inputs but not needed: the filtered derivative
        starts at zero.
        """
        if self.pids is None:
            raise ControllerError('PID has no gains yet: design(model) first')
        self.setpoint = self.check('setpoint', setpoint).copy()
        self.origin = self.setpoint
        self._weighted_for = None
        self.deriv = np.zeros(self.n)
        self.integral = np.zeros(self.n)
        self.prev_dy = None
        if self.trajectory is not None:     # from the measured state, as the LQR's
            moving = None if q is None or qd is None else self.check('qd', qd)
            # a start from rest (no velocity given: a take-over) near a held set-point
            # starts on it; a hand-over with the measured velocity (a re-design during an
            # approach, whose set-point is the moving ramp) continues from q as it was
            self.trajectory.reset(self.setpoint if q is None else self.check('q', q), moving,
                                  self.setpoint if moving is None else None)
        if q is None:
            return
        y = self.check('q', q)
        self.origin = y.copy()
        if qd is not None:
            self.check('qd', qd)
        cr, br = self._weighted_setpoints()
        self.prev_dy = cr - y
        if tau is not None:
            p = self.kp * (br - y)
            self.integral = self.check('tau', tau) - self.feedforward - p

    def _weighted_setpoints(self):
        # o + c (r - o) and o + b (r - o), recomputed when reset() or track() (or an
        # assignment) replaces the set-point: P = Kp (b (r - o) - (y - o)) = Kp (br - y);
        # with a trajectory r is r_f, moving every period
        if self.trajectory is not None:
            r, o = self.trajectory.position, self.origin
            d = r - o
            return o + self.c * d, o + self.b * d
        r, o = self.setpoint, self.origin
        if self._weighted_for is not r:
            if o is None:
                o = self.origin = r
            d = r - o
            self._cr, self._br, self._weighted_for = o + self.c * d, o + self.b * d, r
        return self._cr, self._br

    def _law(self, q, qd, t):
        # the module header's law; products of constants (Ki T, T / Tt) formed once at design
        cr, br = self._weighted_setpoints()
        if self.native and self.trajectory is None:
            # the same arithmetic in one C++ call (_laws.cpp; test_native_laws holds it to
            # the Python below to the bit), the state updated in place: these arrays are
            # this controller's own (every assignment here and in reset() makes a new one)
            if self.prev_dy is None:
                self.prev_dy = cr - q
            zone = self.integral_dead_zone()
            try:
                return _native_law(q, cr, br, self.setpoint, self.kp, self.ad, self.bd,
                                   self.feedforward, self._ki_t, self._t_tt,
                                   self.torque_limits, self.deriv, self.prev_dy,
                                   self.integral, self.saturated, self.anti_windup,
                                   -1.0 if zone is None else zone)
            except ValueError:
                pass    # an array it does not take as it is (a strided view): refused
                # before anything changed, so the Python law below computes this period
        dy = cr - q
        if self.prev_dy is None:
            self.prev_dy = dy
        self.deriv = self.ad * self.deriv + self.bd * (dy - self.prev_dy)
        self.prev_dy = dy
        v = self.feedforward + self.kp * (br - q) + self.integral + self.deriv
        r = self.setpoint
        if self.trajectory is not None:
            r = self.trajectory.position
            self.trajectory.advance(self.setpoint)
            v = v + self.trajectory.torque               # J_i r_f'' over this period
        u = self.saturate(v)
        self.integral = self.integral + self._ki_t * self.integral_error(r - q)
        if self.anti_windup:
            self.integral = self.integral + self._t_tt * (u - v)
        return u
