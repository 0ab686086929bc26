# The conventional haptic wall (impedance rendering), the baseline beside our position
# controllers: what CHAI3D and OpenHaptics do on commercial devices.
#
# The wall is a half-space through the point p_w (m) with the outward unit normal n, both
# in world axes: the set-point pose's TCP position and its z axis. At each sample k, from the
# measured actuated positions q_a and velocities qd_a:
#
#     q        = closure solve of q_a (warm-started at the last configuration)
#     p        = TCP position at q (m);     J = J_tcp(q) S(q), rows 0..2 (m/rad)
#     d        = max(0, -n . (p - p_w))     penetration (m)
#     dd       = -n . (J qd_a)              penetration rate (m/s)
#     f        = max(0, K d + B dd)  if d > 0, else 0     normal force (N, never pulling)
#     tau      = sat(S^T g(q) + J^T (f n))                (N m)
#
# K (N/m) and B (N s/m) are the wall's stiffness and damping; S^T g(q) is the gravity torque
# at the measured configuration (dynamics.equilibrium_torque), so the device floats on the
# free side. The torque is held over the period (the device's zero-order hold): a sampled
# spring against the device's own viscous damping b, passive only while
# b > K T / 2 + |B| (Colgate and Schenkel 1997, for B on a backward-difference velocity;
# studies/compare.py measures where that bound lies on TAU).
#
# Left out: a virtual coupling (a spring-damper between the device and a proxy, Colgate,
# Stanley and Brown 1995) and a god-object proxy: the wall is a plane, the TCP's own
# penetration is the proxy's distance, and the coupling's only effect here would be a second
# spring in series with K (it bounds the rendered stiffness further; it adds no passivity
# the bound above does not already give).
"""Impedance (force-rendered) wall: F = n (K d + B d'), applied through the TCP Jacobian."""

from dataclasses import asdict, dataclass

import numpy as np
import pinocchio as pin

from .. import dynamics, kinematics
from .base import Controller, ControllerError, check_fields

__all__ = ['ImpedanceGains', 'ImpedanceController', 'wall_of_pose']


@dataclass(frozen=True)
class ImpedanceGains:
    """The wall's spring and damper along its normal.

    Attributes
    ----------
    stiffness : float
        K (N/m), > 0: force per metre of penetration.
    damping : float
        B (N s/m), >= 0: force per metre per second of penetration rate.
    """

    stiffness: float = 1000.0
    damping: float = 0.0

    def __post_init__(self):
        check_fields(self, 'impedance', ('stiffness',), 'a positive stiffness in N/m')
        check_fields(self, 'impedance', ('damping',), 'a damping >= 0 in N s/m', strict=False)


def wall_of_pose(pose):
    """Return the half-space ``(p_w, n)`` of a TCP pose [px, py, pz, alpha, beta, gamma].

    ``p_w`` (m) is the pose's position, ``n`` its z axis (a unit vector, world axes): the
    wall's outward normal; the free side is where ``n . (p - p_w) >= 0``.
    """
    pose = np.asarray(pose, dtype=float)
    return pose[:3].copy(), pin.rpy.rpyToMatrix(pose[3:])[:, 2].copy()


class ImpedanceController(Controller):
    """Wall rendered as a force: spring-damper along the normal, zero on the free side.

    Parameters
    ----------
    joint_names, period, torque_limits
        See :class:`~tau_haptics_ros.control.base.Controller`.
    gains : ImpedanceGains, optional
        K and B (default ``ImpedanceGains()``).
    mech : Mechanism, optional
        The mechanism the law computes the TCP, its Jacobian and gravity on; its actuated
        joints must be ``joint_names``, in order. Without it, :meth:`bind` it before
        :meth:`reset`.

    Notes
    -----
    The set-point (``reset``/``track``: actuated joint positions, rad) is turned into the
    wall: its TCP position and z axis (:func:`wall_of_pose`); :meth:`set_wall` gives the
    half-space directly. The law has no memory, so a reset is bumpless only in that it
    warm-starts the closure solve at ``q``; ``tau`` is not continued. The gravity torque is
    the measured configuration's, not :attr:`feedforward` (which stays the safe torque).
    A measured position that does not assemble gives the safe torque, with :attr:`fault`.
    """

    kind = 'impedance'

    def __init__(self, joint_names, period, torque_limits, gains=None, mech=None):
        super().__init__(joint_names, period, torque_limits)
        gains = ImpedanceGains() if gains is None else gains
        if not isinstance(gains, ImpedanceGains):
            raise ControllerError(f'impedance gains: expected ImpedanceGains, got '
                                  f'{type(gains).__name__}')
        #: K and B (ImpedanceGains)
        self.wall_gains = gains
        self.mech = None
        self.wall_point = None           # p_w (m, world)
        self.normal = None               # n (unit, world)
        self.q_full = None               # last assembled configuration (every joint)
        #: the last sample's penetration d (m), its rate (m/s) and normal force f (N)
        self.penetration = 0.0
        self.penetration_rate = 0.0
        self.normal_force = 0.0
        if mech is not None:
            self.bind(mech)

    def bind(self, mech):
        """Use ``mech`` (a Mechanism whose actuated joints are this controller's)."""
        if list(mech.actuated_joints) != self.joint_names:
            raise ControllerError(f'impedance: the mechanism {mech.source} actuates '
                                  f'{mech.actuated_joints}, the controller commands '
                                  f'{self.joint_names}')
        self.mech = mech
        self.q_full = mech.q_home.copy()
        return self

    # -- the wall -----------------------------------------------------------------------
    def set_wall(self, point, normal):
        """Put the wall through ``point`` (m) with outward ``normal`` (world axes)."""
        point = np.asarray(point, dtype=float).reshape(-1)
        normal = np.asarray(normal, dtype=float).reshape(-1)
        size = float(np.linalg.norm(normal)) if normal.shape == (3,) else 0.0
        if point.shape != (3,) or not np.all(np.isfinite(point)) or not (
                np.isfinite(size) and size > 0):
            raise ControllerError(f'impedance wall: expected a point (3 values, m) and a '
                                  f'non-zero normal (3 values), got {point.tolist()} and '
                                  f'{normal.tolist()}')
        self.wall_point, self.normal = point.copy(), normal / size

    def _require_mech(self):
        if self.mech is None:
            raise ControllerError('impedance: no mechanism: bind(mech) first (the law needs '
                                  'the TCP, its Jacobian and gravity)')

    def _wall_at(self, setpoint):
        self._require_mech()
        # the device's own configuration: within the joints' limits (an undamped solve from a
        # far guess can close the loops with passive joints turned past them)
        try:
            q_full = kinematics.solve_closure(self.mech, setpoint, self.q_full,
                                              within_limits=True)
        except kinematics.KinematicsError:
            # warm-started from a configuration far from the set-point's (deep in the wall,
            # or mid-approach): from home's, the branch the wall loop's set-points are on
            q_full = kinematics.solve_closure(self.mech, setpoint, self.mech.q_home,
                                              within_limits=True)
        self.set_wall(*wall_of_pose(kinematics.tcp_pose(self.mech, q_full)))
        return q_full

    def reset(self, setpoint, q=None, qd=None, tau=None):
        """Put the wall at the set-point's TCP pose (actuated joints, rad).

        Raises
        ------
        ControllerError
            No mechanism is bound. KinematicsError: the set-point does not assemble.
        """
        self.setpoint = self.check('setpoint', setpoint).copy()
        q_full = self._wall_at(self.setpoint)
        if q is None:
            self.q_full = q_full
        else:
            try:
                self.q_full = kinematics.solve_closure(self.mech, self.check('q', q), q_full)
            except kinematics.KinematicsError:
                self.q_full = q_full
        if qd is not None:
            self.check('qd', qd)
        if tau is not None:
            self.check('tau', tau)

    def track(self, setpoint):
        """Move the wall to the set-point's TCP pose (rad); the law has no memory to keep.

        Never raises on a set-point that does not assemble (the wall loop calls it every
        period of an approach): the wall stays where it was, and :attr:`fault` says why
        until the next command.
        """
        setpoint = self.check('setpoint', setpoint)
        try:
            self._wall_at(setpoint)
        except kinematics.KinematicsError as err:
            self.fault = f'impedance: the set-point does not assemble, the wall stays: {err}'
            return
        self.setpoint = setpoint

    def gains(self):
        """JSON-ready description: K (N/m) and B (N s/m), as the other controllers' gains."""
        return {'wall': asdict(self.wall_gains)}

    # -- the law ------------------------------------------------------------------------
    def wall_force(self, q_full, qd):
        """Return ``(d, dd, f, jacobian, basis)`` at an assembled configuration.

        ``d`` penetration (m), ``dd`` its rate (m/s) from the actuated velocities ``qd``
        (rad/s), ``f`` the normal force (N, >= 0), ``jacobian`` the TCP Jacobian of the
        actuated joints (6 x n) and ``basis`` the closure's velocity basis S (nv x n).
        """
        mech = self.mech
        basis = kinematics.tangent_basis(mech, q_full)
        jacobian = kinematics.tcp_jacobian(mech, q_full, basis)
        # the frame's placement from the joints' kinematics the Jacobian computed at q_full
        p = pin.updateFramePlacement(mech.model, mech.data, mech.tcp_frame).translation
        n = self.normal
        d = -float(n @ (p - self.wall_point))
        dd = -float(n @ (jacobian[:3] @ qd))
        f = 0.0
        if d > 0.0:
            f = max(0.0, self.wall_gains.stiffness * d + self.wall_gains.damping * dd)
        return max(d, 0.0), dd, f, jacobian, basis

    def _law(self, q, qd, t):
        if self.mech is None or self.normal is None:
            self.fault = 'impedance: no mechanism or no wall (bind and reset first)'
            return self.safe_torque()
        try:
            q_full = kinematics.solve_closure(self.mech, q, self.q_full)
        except kinematics.KinematicsError as err:
            self.fault = f'impedance: the measured position does not assemble: {err}'
            return self.safe_torque()
        self.q_full = q_full
        d, dd, f, jacobian, basis = self.wall_force(q_full, qd)
        self.penetration, self.penetration_rate, self.normal_force = d, dd, f
        tau = dynamics.equilibrium_torque(self.mech, q_full, basis=basis)
        if f > 0.0:
            tau = tau + jacobian[:3].T @ (f * self.normal)
        return self.saturate(tau)
