"""A wall the user can touch: a plane, a proxy on its free side, contact and release.

The haptic rendering loop (paper, Section I) is position sensing -> position computing ->
collision detection -> force computing -> actuation; position control replaces the last two
steps, and this module is the collision detection and the free side (``wall_mode: plane``;
``point`` is the wall held at one pose, control/loop.py alone):

- :class:`PlaneWall`: the plane of a wall set-point, its position p_w and its z axis as the
  outward normal n (the free side is n . (p - p_w) > 0);
- :class:`ForceObserver`: the user's wrench at the TCP, estimated without a force sensor
  (TAU has none) from the model and the motion, a disturbance observer in the actuated
  joints::

      tau_ext = Q [M qdd + D qd + g - tau_applied],   F^ = J^-T tau_ext

  (qdd and qd from the measured positions' differences, Q a low-pass)

  (M, D, g: the reduced mass, damping and gravity of the actuated joints, S^T M S, S^T D S,
  S^T g, at the reference; J the TCP Jacobian, square with six motors; ``tau_applied`` the
  torque that acted over the last period: the command sent ``delay`` periods before;
  optionally the URDF's Coulomb friction, ``friction`` N m per joint, as f tanh(qd / v_s));
- :class:`Proxy`: a virtual mass-damper at the TCP, m_p x_p'' + b_p x_p' = F^ (the apparent
  mass and damping the user feels, kg and N s/m), its orientation held or driven the same
  way (inertia I_p kg m^2, damping b_r N m s/rad). When it reaches the plane it *engages*:
  its normal coordinate is clamped on the plane (the normal velocity stopped), its
  tangential motion goes on (frictionless, or a Coulomb friction mu |F^ . n|). It releases
  when the user pulls away, F^ . n > ``release_force`` N; a new engagement is counted only
  after the proxy has left the plane by ``rearm_distance`` m (hysteresis: one engagement and
  one release per approach). The proxy stays in the workspace box;
- :class:`TouchFollower`: the reference position control follows: the actuated joints of the
  proxy's pose, moved each period by differential kinematics (dq = J^-1 [dp; dtheta]), the
  configuration's closure, J, M, g and the pose error refreshed in stages, one per period
  every ``REFRESH_EVERY`` periods (no period pays a whole inverse kinematics).

No ROS here: the wall controller node and the offline runs use the same objects.
"""

from dataclasses import dataclass
import math

import numpy as np
import pinocchio as pin

from .. import dynamics, kinematics
from .base import ControllerError
from .trajectory import ReferenceTrajectory

__all__ = ['WALL_MODES', 'ORIENTATIONS', 'REFRESH_EVERY', 'PlaneWall', 'ProxySettings',
           'Proxy', 'ForceObserver', 'TouchFollower', 'bare_device']

#: ``wall_mode`` values: ``point`` (the TCP held at the set-point), ``plane`` (this module).
WALL_MODES = ('point', 'plane')
#: ``wall.orientation`` values: the proxy's orientation held, or free (driven by the moment).
ORIENTATIONS = ('hold', 'free')
#: Periods of a refresh cycle of the follower's kinematics and dynamics (stages 0..3 in the
#: first four periods of each cycle).
REFRESH_EVERY = 20
#: m/s: the velocity scale of the smooth Coulomb friction model, f tanh(qd / v_s) (rad/s).
FRICTION_SPEED = 0.01
#: The share of the motors' torque headroom (beyond gravity) an impact's braking may use.
STOP_HEADROOM = 0.5
_ZERO1 = np.zeros(1)


class PlaneWall:
    """The plane of a wall set-point: point p_w (m) and outward normal n (its z axis).

    Parameters
    ----------
    pose : array_like
        [px, py, pz, alpha, beta, gamma] (m, rad, roll-pitch-yaw), world axes.
    """

    def __init__(self, pose):
        pose = np.asarray(pose, dtype=float).reshape(6)
        self.pose = pose.copy()
        self.point = pose[:3].copy()
        self.rotation = pin.rpy.rpyToMatrix(*pose[3:])
        self.normal = self.rotation[:, 2].copy()

    def distance(self, position):
        """Return the signed distance of a position from the plane, in m (> 0: free side)."""
        return float(self.normal @ (np.asarray(position, dtype=float) - self.point))

    def describe(self):
        """JSON-ready: the plane's point (m) and normal."""
        return {'point_m': self.point.tolist(), 'normal': self.normal.tolist()}


@dataclass(frozen=True)
class ProxySettings:
    """The proxy's and the observer's parameters (the ``wall.*`` parameters, SI units).

    Attributes
    ----------
    mass : float
        kg: apparent mass m_p of the free side (``wall.proxy_mass``).
    damping : float
        N s/m: apparent damping b_p (``wall.proxy_damping``).
    orientation : str
        'hold' (the orientation at take-over held) or 'free' (``wall.orientation``).
    inertia : float
        kg m^2: the proxy's rotational inertia, free orientation (``wall.proxy_inertia``).
    rot_damping : float
        N m s/rad: its rotational damping (``wall.proxy_rot_damping``).
    release_force : float
        N: contact ends when the estimated force pulls away by more (``wall.release_force``).
    rearm_distance : float
        m: the proxy leaves the plane by this before a new engagement counts
        (``wall.rearm_distance``).
    friction : float
        Coulomb coefficient mu of the virtual sliding friction, >= 0 (``wall.friction``).
    observer_hz : float
        Hz: cut-off of the observer's Q filter, two first-order low-passes
        (``wall.observer_hz``).
    friction_compensation : bool
        True: the observer takes the URDF's Coulomb friction of the motors off its estimate
        (``wall.friction_compensation``; a device with friction).
    """

    mass: float = 0.5
    damping: float = 10.0
    orientation: str = 'hold'
    inertia: float = 1e-3
    rot_damping: float = 0.05
    release_force: float = 0.5
    rearm_distance: float = 2e-4
    friction: float = 0.0
    observer_hz: float = 100.0
    friction_compensation: bool = False

    @classmethod
    def from_params(cls, params):
        """Build the settings from flat ``wall.*`` parameters (control/config.py)."""
        return cls(mass=float(params['wall.proxy_mass']),
                   damping=float(params['wall.proxy_damping']),
                   orientation=params['wall.orientation'],
                   inertia=float(params['wall.proxy_inertia']),
                   rot_damping=float(params['wall.proxy_rot_damping']),
                   release_force=float(params['wall.release_force']),
                   rearm_distance=float(params['wall.rearm_distance']),
                   friction=float(params['wall.friction']),
                   observer_hz=float(params['wall.observer_hz']),
                   friction_compensation=bool(params['wall.friction_compensation']))


class Proxy:
    """The virtual mass-damper the TCP follows, with the plane's contact and release.

    Parameters
    ----------
    wall : PlaneWall
    settings : ProxySettings
    position : array_like
        Start position (m), projected onto the free side if behind the plane.
    rotation : array_like
        Start orientation (3 x 3 rotation matrix, world axes).
    period : float
        s: the step.
    box : tuple, optional
        (centre, half_sides) (m, 3 each): the proxy's position stays in this box.
    """

    def __init__(self, wall, settings, position, rotation, period, box=None):
        self.wall, self.settings, self.period = wall, settings, float(period)
        position = np.array(position, dtype=float)
        depth = wall.distance(position)
        if depth < 0.0:
            position -= depth * wall.normal
        self.position = position
        self.velocity = np.zeros(3)
        self.acceleration = np.zeros(3)     # m/s^2 over the last step
        self.rotation = np.array(rotation, dtype=float)
        self.omega = np.zeros(3)
        self.box = None if box is None else (np.asarray(box[0], float) - box[1],
                                             np.asarray(box[0], float) + box[1])
        self.engaged = False
        self.armed = depth >= settings.rearm_distance
        self.engagements = 0
        self.releases = 0
        #: m/s^2: the deceleration an impact is braked at (None: stopped in one period)
        self.stop_accel = None
        self._stop = None               # the impact's braking (ReferenceTrajectory, 1-D)
        # implicit damping: v+ = (m v + T F) / (m + T b)
        t = self.period
        self._keep = settings.mass / (settings.mass + t * settings.damping)
        self._gain = t / (settings.mass + t * settings.damping)
        self._rot_keep = settings.inertia / (settings.inertia + t * settings.rot_damping)
        self._rot_gain = t / (settings.inertia + t * settings.rot_damping)

    @property
    def distance(self):
        """Return the proxy's signed distance from the plane, in m (> 0: the free side)."""
        return self.wall.distance(self.position)

    def step(self, wrench):
        """Advance one period under the estimated wrench [F (N); moment (N m)].

        Returns
        -------
        numpy.ndarray
            The proxy's move [dp (m); dtheta (rad, world axes)] over the period.
        """
        t, s, n = self.period, self.settings, self.wall.normal
        force = wrench[:3]
        v = self._keep * self.velocity + self._gain * force
        f_n = float(n @ force)
        if self.engaged and f_n > s.release_force:
            self.engaged, self._stop = False, None
            self.releases += 1
        held = False                    # the plane stops the normal motion this step
        if self.engaged:
            held = True
            v = v - (n @ v) * n
            if s.friction > 0.0 and f_n < 0.0:
                speed = math.sqrt(float(v @ v))
                slow = self._gain * s.friction * (-f_n)
                v = v * (max(speed - slow, 0.0) / speed) if speed > 0.0 else v
        x = self.position + t * v
        if self._stop is None and not self.engaged:
            d = self.wall.distance(x)
            if d <= 0.0:
                inward = float(n @ v)
                if inward < 0.0 and self.stop_accel is not None:
                    # an impact: the normal coordinate brakes at the bounded deceleration,
                    # past the plane by v^2 / (2 a) and back onto it
                    self._stop = ReferenceTrajectory(np.eye(1), [self.stop_accel], t)
                    self._stop.reset([self.distance], [inward])
                else:
                    held = True
                    x = x - d * n
                    if inward < 0.0:
                        v = v - inward * n
                if self.armed:
                    self.engaged, self.armed = True, False
                    self.engagements += 1
            elif d >= s.rearm_distance:
                self.armed = True
        if self._stop is not None:
            stop = self._stop
            stop.advance(_ZERO1)
            depth, rate = float(stop.position[0]), float(stop.rate[0])
            x = x + (depth - self.wall.distance(x)) * n
            v = v + (rate - float(n @ v)) * n
            held = False                # a bounded deceleration: fed forward
            if depth == 0.0 and rate == 0.0:
                self._stop = None
        if self.box is not None:
            low, high = self.box
            # a proxy outside the box (the device taken over there) may come in, not go on
            # out: its bounds take in where it is, so it never jumps to the box
            low, high = np.minimum(low, self.position), np.maximum(high, self.position)
            if (x < low).any() or (x > high).any():
                clipped = np.minimum(np.maximum(x, low), high)
                v = np.where(clipped != x, 0.0, v)
                x = clipped
        move = np.zeros(6)
        move[:3] = x - self.position
        accel = (v - self.velocity) / t
        if held:        # the plane's stop is an impulse, not an acceleration to feed forward
            accel = accel - (n @ accel) * n
        self.acceleration = accel
        self.position, self.velocity = x, v
        if s.orientation == 'free':
            self.omega = self._rot_keep * self.omega + self._rot_gain * wrench[3:]
            move[3:] = t * self.omega
            self.rotation = pin.exp3(move[3:]) @ self.rotation
        return move

    @property
    def braking(self):
        """Tell whether an impact's braking is under way (the proxy may be past the plane)."""
        return self._stop is not None

    def describe(self):
        """JSON-ready state: engaged, counts, distance (m), position (m), velocity (m/s)."""
        return {'engaged': self.engaged, 'engagements': self.engagements,
                'releases': self.releases, 'distance_m': self.distance,
                'position_m': self.position.tolist(), 'velocity_m_s': self.velocity.tolist()}


class ForceObserver:
    """The user's wrench at the TCP from the model and the motion (module header).

    A disturbance observer on the measured positions: over the last two periods,

        qdd = (q_k - 2 q_{k-1} + q_{k-2}) / T^2,   qd = (q_k - q_{k-2}) / (2 T),
        tau = (tau_{k-1} + tau_{k-2}) / 2

    (tau_j the torque that acted over period j), which is exact for torques held over a
    period (the second difference of q is the mean of the two periods' accelerations: no
    timing error between M qdd and tau, which would act as a damping of the order of the
    device's own 10 kg times w^2 T / 2); then M qdd + D qd + g - tau through the Q filter,
    two first-order low-passes in cascade at ``cutoff_hz`` (the encoder's counts twice
    differenced are noise that needs it).

    Parameters
    ----------
    period : float
        s.
    cutoff_hz : float
        Hz: each low-pass's cut-off.
    delay : int
        Periods between a command and the period it acts over (the device's delay).
    friction : array_like, optional
        N m per actuated joint: Coulomb friction taken off the estimate (None: none).
    """

    def __init__(self, period, cutoff_hz, delay=0, friction=None):
        self.period = float(period)
        wt = 2.0 * math.pi * float(cutoff_hz) * self.period
        self.alpha = wt / (1.0 + wt)                # backward Euler, each section
        self.delay = int(delay)
        self.friction = None if friction is None else np.asarray(friction, dtype=float)
        self.tau_ext = None          # N m, actuated joints, filtered
        self.wrench = np.zeros(6)    # N, N m at the TCP, world axes
        self._q = []                 # the last three positions, oldest first
        self._sent = []              # the last commands, oldest first
        self._stage1 = self._speed = self._speed1 = None

    def sent(self, tau):
        """Record the command just sent to the device, in N m."""
        self._sent.append(tau)
        if len(self._sent) > self.delay + 2:
            del self._sent[0]

    def update(self, q, mass, damping, gravity, jinv_t):
        """Take the measured positions (rad); return the estimated wrench (N, N m).

        ``mass``, ``damping`` (n x n), ``gravity`` (n, N m) the reduced model at the
        reference, ``jinv_t`` J^-T (6 x n). Until two commands have acted and three
        positions come, the estimate is 0.
        """
        qs = self._q
        qs.append(q)
        if len(qs) > 3:
            del qs[0]
        if len(qs) < 3 or len(self._sent) < self.delay + 2:
            return self.wrench
        t = self.period
        accel = (qs[2] - 2.0 * qs[1] + qs[0]) / (t * t)
        speed = (qs[2] - qs[0]) / (2.0 * t)
        applied = 0.5 * (self._sent[-1 - self.delay] + self._sent[-2 - self.delay])
        raw = mass @ accel + damping @ speed + gravity - applied
        a = self.alpha
        if self._stage1 is None:
            self._stage1, self.tau_ext = raw, raw
            self._speed1 = self._speed = speed
        else:
            self._stage1 = self._stage1 + a * (raw - self._stage1)
            self.tau_ext = self.tau_ext + a * (self._stage1 - self.tau_ext)
        tau_ext = self.tau_ext
        if self.friction is not None:       # the friction's sign from the filtered speed
            self._speed1 = self._speed1 + a * (speed - self._speed1)
            self._speed = self._speed + a * (self._speed1 - self._speed)
            tau_ext = tau_ext + self.friction * np.tanh(self._speed / FRICTION_SPEED)
        self.wrench = jinv_t @ tau_ext
        return self.wrench


class TouchFollower:
    """The reference of the plane wall: the actuated joints of the proxy's pose.

    Parameters
    ----------
    mech : Mechanism
    wall : PlaneWall
    settings : ProxySettings
    period : float
        s.
    q_full : array_like
        Every joint (rad) at the start: the proxy starts at its TCP pose, which must lie on
        the free side (the caller puts it there).
    box : tuple, optional
        (centre, half_sides) (m): the proxy's box (the workspace's).
    delay : int
        Periods of the device's measurement-to-torque delay.
    torque_limits : array_like, optional
        N m per actuated joint: an impact is braked at the deceleration along the normal
        that takes :data:`STOP_HEADROOM` of the torque gravity leaves (None: stopped in a
        period, whatever it takes).

    Raises
    ------
    ControllerError
        The start is behind the plane, or the TCP Jacobian there is singular.
    """

    def __init__(self, mech, wall, settings, period, q_full, box=None, delay=0,
                 torque_limits=None):
        self.mech, self.wall, self.settings = mech, wall, settings
        self.period = float(period)
        self.q_ref = np.array(q_full, dtype=float)
        self._act = mech.actuated_idx
        friction = mech.friction if settings.friction_compensation else None
        self.observer = ForceObserver(period, settings.observer_hz, delay, friction)
        self._stage = 0
        for stage in range(4):
            self._refresh(stage)
        self._correction = np.zeros(6)      # the pose error is nil at the start
        placement = self._placement()
        if wall.distance(placement.translation) < -1e-9:
            depth = -wall.distance(placement.translation)
            raise ControllerError(f'plane wall: the start is {depth:.6g} m behind the plane')
        self.proxy = Proxy(wall, settings, placement.translation, placement.rotation, period,
                           box)
        if torque_limits is not None:
            self.proxy.stop_accel = self.stop_deceleration(torque_limits)
        self.moves = 0

    def stop_deceleration(self, torque_limits):
        """Return the deceleration (m/s^2) along the normal an impact is braked at.

        STOP_HEADROOM of min_i (tau_lim_i - |g_i|) / |(M J^-1 [n; 0])_i|: the torque that
        joint i needs per m/s^2 of the TCP along n, its orientation held.
        """
        per_accel = np.abs(self.mass @ (self.jinv @ np.concatenate([self.wall.normal,
                                                                    np.zeros(3)])))
        spare = np.maximum(np.asarray(torque_limits, float) - np.abs(self.gravity), 0.0)
        with np.errstate(divide='ignore'):
            accel = STOP_HEADROOM * float(np.min(spare / per_accel))
        return accel if accel > 0.0 else None

    def _placement(self):
        model, data = self.mech.model, self.mech.data
        pin.forwardKinematics(model, data, self.q_ref)
        return pin.updateFramePlacement(model, data, self.mech.tcp_frame)

    def _refresh(self, stage):
        """One stage of the refresh: closure; S and J; M and D; g and the pose error."""
        mech, q = self.mech, self.q_ref
        if stage == 0:
            kinematics.closure_newton_step(mech, q)
        elif stage == 1:
            self._basis = kinematics.tangent_basis(mech, q)
            jac = kinematics.tcp_jacobian(mech, q, self._basis)
            try:
                self.jinv = np.linalg.inv(jac)
            except np.linalg.LinAlgError as err:
                raise ControllerError('plane wall: the TCP Jacobian is singular at the '
                                      'reference') from err
            self.jacobian = jac
            self.jinv_t = self.jinv.T
        elif stage == 2:
            self.mass = dynamics.reduced_mass_matrix(mech, q, self._basis)
            self.damping = dynamics.reduced_damping_matrix(mech, self._basis)
        else:
            self.gravity = dynamics.equilibrium_torque(mech, q, basis=self._basis)
            if hasattr(self, 'proxy'):
                placement = self._placement()
                error = np.empty(6)
                error[:3] = self.proxy.position - placement.translation
                error[3:] = pin.log3(self.proxy.rotation @ placement.rotation.T)
                self._correction = error

    @property
    def reference(self):
        """Return the actuated joints' reference, in rad: the proxy's pose."""
        return self.q_ref[self._act]

    def rates(self):
        """Return the reference's rate (rad/s) and acceleration (rad/s^2): the proxy's.

        J^-1 [v_p; w_p] and J^-1 [a_p; 0] (the rotation's acceleration left out).
        """
        proxy = self.proxy
        twist = np.concatenate([proxy.velocity, proxy.omega])
        accel = np.concatenate([proxy.acceleration, np.zeros(3)])
        return self.jinv @ twist, self.jinv @ accel

    def sent(self, tau):
        """Record the command just sent, in N m (the observer's applied torque)."""
        self.observer.sent(tau)

    def step(self, q):
        """Advance one period at the measured positions (rad); return the reference (rad).

        The observer's wrench drives the proxy; the reference moves with it.
        """
        wrench = self.observer.update(q, self.mass, self.damping, self.gravity, self.jinv_t)
        move = self.proxy.step(wrench)
        stage = self._stage
        if stage == 3:
            # the error of the reference's pose from the proxy's, this period's move in it
            self._refresh(3)
            move = self._correction
        elif stage < 3:
            self._refresh(stage)
        self._stage = (stage + 1) % REFRESH_EVERY
        if move.any():
            dq = self.jinv @ move
            self.q_ref += self._basis @ dq
            self.moves += 1
        return self.q_ref[self._act]

    def describe(self):
        """JSON-ready: the plane, the proxy's state and the estimated wrench (N, N m)."""
        return {**self.wall.describe(), **self.proxy.describe(),
                'estimated_wrench': self.observer.wrench.tolist()}


def bare_device(mech, q_full, direction=None):
    """Return the bare device's inertia and damping at the TCP (operational space).

    Returns ``(masses, dampings)``: the eigenvalues of the translational block of
    Lambda = (J M^-1 J^T)^-1 (kg) and of J^-T D J^-1 (N s/m), M, D the reduced mass and
    damping of the actuated joints; with ``direction`` (3 values), the values along it
    (n^T Lambda n, n^T J^-T D J^-1 n) instead.
    """
    q = np.asarray(q_full, dtype=float)
    basis = kinematics.tangent_basis(mech, q)
    jac = kinematics.tcp_jacobian(mech, q, basis)
    mass = dynamics.reduced_mass_matrix(mech, q, basis)
    damping = dynamics.reduced_damping_matrix(mech, basis)
    lam = np.linalg.inv(jac @ np.linalg.solve(mass, jac.T))
    jinv = np.linalg.inv(jac)
    d_tcp = jinv.T @ damping @ jinv
    if direction is None:
        return np.linalg.eigvalsh(lam[:3, :3]), np.linalg.eigvalsh(d_tcp[:3, :3])
    n = np.asarray(direction, dtype=float)
    n = n / np.linalg.norm(n)
    return float(n @ lam[:3, :3] @ n), float(n @ d_tcp[:3, :3] @ n)
