"""The wall control loop: set-points as TCP poses, models, joint states in, torques out.

This is everything the ``wall_controller`` node does, without ROS, so that it runs the same
offline and in the node. A haptic device holds a person's hand, so the loop trusts no input:

- a wall set-point is a TCP pose inside the workspace box (the mechanism's, the URDF's
  ``<workspace>`` around the TCP's home, narrowed by ``workspace.*`` where they are not 0),
  turned into actuated-joint
  set-points by inverse kinematics (warm-started at the last solution, so it stays on the
  same assembly branch); an unreachable, non-finite or out-of-workspace pose is refused and
  the previous set-point stays;
- a new set-point is approached along a straight line in joint space with the fastest joint
  at ``setpoint_speed`` (rad/s), never as a step; the feed-forward (the torque holding the
  device against gravity) is blended from the start to the target along the way;
- the LQR is (re)designed on every linear model it is given (the linearizer's), the PIDs on
  the model at the set-point, linearised here; with a gain schedule (``gain_schedule``: a
  file, checked at start-up to be made for this URDF's text and these design parameters) a
  new set-point gets the LQR's K interpolated at its pose at once; a model of the wrong
  size, non-finite or uncontrollable, or a design that fails, is refused and the previous
  gains stay; new gains and parameters take over bumplessly (the new controller continues
  the last torque);
- a joint state that cannot be trusted (wrong size, not finite, outside the URDF's position
  or velocity limits, stamp going backwards, a position that does not assemble) is
  rejected: :meth:`WallLoop.command` returns ``None`` and ``rejected`` says why; the device
  keeps the last command;
- :meth:`WallLoop.watchdog`: after ``state_timeout`` s without a trusted state the loop
  enters the *safe state*, the torque that holds the last measured position against gravity
  and nothing more (saturated); the next trusted state resumes control bumplessly from it,
  whatever its stamp (a restarted device starts its clock again), and the set-point is
  approached again at the bounded speed;
- until a set-point is given the loop holds the position it first measured; until the LQR
  has a model, six PIDs (the ``pid.*`` parameters, designed here) hold the set-point, and
  the LQR takes over bumplessly when the model comes;
- taking over a running device (the first trusted state reports non-zero efforts: a
  restarted controller), the controller starts by continuing those torques, so it does not
  let go of a push;
- a lost wall is a *fault*, never ``holding`` (:mod:`~tau_haptics_ros.control.watch`): a
  joint further than ``loss.deviation`` from its set-point for longer than
  ``loss.deviation_time``, a torque at its limit for longer than ``loss.saturation_time``
  (both once the set-point has been held for ``loss.settle_time``, since a take-over or an
  approach ends: recovering from a drift saturates the motors for up to 28 ms), or a
  measured position that no longer assembles on the set-point's branch (checked every
  ``branch_every`` periods on the position measured then, its closure solve spread over the
  next periods, one Gauss-Newton iteration each, so that no period stalls). The reaction:
  gravity compensation of the measured position (the device floats: nothing pushes the
  hand) for ``fault.hold_time`` s, then the torque ramped down to zero over
  ``fault.ramp_time`` s. A new wall set-point (the same pose again will do) re-arms the
  loop: it takes over bumplessly at the next state and approaches the set-point at the
  bounded speed.

Every torque returned is finite and within the torque limits.
"""

import dataclasses
import math

import numpy as np

from .. import dynamics, kinematics, native
from ..linear import linearize
from ..vectors import finite_sum
from .base import ControllerError
from .config import READ_ONLY, build_controller, validate_params
from .schedule import (GainSchedule, design_params, require_schedulable,
                       schedule_key)
from .wall import PlaneWall, ProxySettings, TouchFollower
from .watch import FaultRamp, LossDetector, LossLimits

#: the state's test in C++ (_laws.cpp), where built: what the Python checks accept; else
#: the Python checks alone
_state_within = native.law('state_within')

__all__ = ['WallLoop', 'MODES']

#: The loop's modes, as reported on the node's status topic.
MODES = ('waiting_for_state', 'waiting_for_model', 'approaching', 'holding', 'safe', 'fault')

#: The assembly check's closure solve (one Gauss-Newton iteration per period): the largest
#: closure error accepted (m / rad) and the iterations before the position is said not to
#: assemble (as :func:`~tau_haptics_ros.kinematics.solve_closure`'s).
BRANCH_TOL = 1e-12
BRANCH_ITERATIONS = 50
#: m, rad: a set-point this close to the one held is the same one (re-arms only).
SAME_POSE = 1e-9

_count = np.count_nonzero

#: Flat parameter names of the wall-loss limits and the fault reaction (see LossLimits).
_LOSS_PARAMS = {'loss.deviation': 'deviation_rad', 'loss.deviation_time': 'deviation_time_s',
                'loss.saturation_time': 'saturation_time_s', 'loss.settle_time': 'settle_s',
                'fault.hold_time': 'hold_s', 'fault.ramp_time': 'ramp_s'}


#: s: ``loss.deviation_time`` and ``loss.saturation_time`` where they are 0 (or absent),
#: by wall: the point wall's (the paper's push) and the touchable walls'. A plane wall or
#: the impedance wall is met at speed: braking a 50 mm/s impact holds the motors' limit
#: for tens of ms (53 ms, the impedance wall on the ideal device) and lags the reference by
#: about 1 mrad as long (the realistic LQR at a side wall facing +x: 1.06 mrad for 51 ms,
#: called lost at the point wall's 50 ms, then pressed 333 mm through by the fault reaction)
WALL_LOSS_TIMES = {'point': (0.05, 0.02), 'plane': (0.1, 0.1), 'impedance': (0.1, 0.1)}


def loss_limits(params):
    """Return the LossLimits of flat parameters (defaults where they name none).

    A ``loss.deviation_time`` or ``loss.saturation_time`` of 0, or none, is the wall's own
    (:data:`WALL_LOSS_TIMES`, by ``wall_mode``, or ``impedance`` for that controller).
    """
    values = {field: float(params[name]) for name, field in _LOSS_PARAMS.items()
              if name in params}
    wall = 'impedance' if params.get('controller') == 'impedance' else \
        params.get('wall_mode', 'point')
    deviation, saturation = WALL_LOSS_TIMES.get(wall, WALL_LOSS_TIMES['point'])
    if not values.get('deviation_time_s'):
        values['deviation_time_s'] = deviation
    if not values.get('saturation_time_s'):
        values['saturation_time_s'] = saturation
    return LossLimits(**values)


class WallLoop:
    """ROS-free core of the wall controller node.

    Parameters
    ----------
    mech : Mechanism
    params : dict
        Flat controller parameters (see :mod:`tau_haptics_ros.control.config`).

    Raises
    ------
    ControllerError
        A parameter is invalid, ``joint_names`` are not the mechanism's actuated joints, or
        the ``gain_schedule`` file is unreadable, not for the LQR, or made for another URDF
        or other design parameters.
    """

    def __init__(self, mech, params):
        self.mech = mech
        self.params = self._checked(params)
        self.workspace = self._workspace(self.params)
        self.controller = build_controller(self.params, mech=mech)
        self.kind = self.controller.kind
        self.model = None                    # last accepted linear model (LQR design)
        self.setpoint = None                 # target, actuated joints (rad)
        self.setpoint_pose = None            # target TCP pose (m, rad)
        self.q_full = mech.q_home.copy()     # configuration of the target
        self.reference = None                # where the controller is told to be now (rad)
        self._ramp = None                    # (start reference, start ff, target ff)
        self._approaching = False            # from a ramp's start to the trajectory's arrival
        self.q_measured = mech.q_home.copy()  # last assembled measured configuration
        self.last_q = self.last_qd = self.last_tau = None
        self.last_stamp = None               # s, of the last trusted state
        self.last_valid = None               # s, caller's clock, when it arrived
        self.designed = self.kind == 'impedance'     # a force law: it needs no model
        self.mode = 'waiting_for_state'
        self.fault = None                    # why the safe / holding torque is commanded
        self.rejected = None                 # why the last input was refused
        self.counts = {'rejected_states': 0, 'rejected_setpoints': 0, 'rejected_models': 0,
                       'rejected_params': 0, 'timeouts': 0, 'faults': 0}
        self.faults = []                     # [{'t_s': stamp, 'reason': ...}], each lost wall
        self.loss = LossDetector(loss_limits(self.params), mech.actuated_joints)
        self._fault_ramp = None              # the fault reaction's torque scale
        self.fault_scale = None              # its factor now (0..1), None outside a fault
        self._branch = None                  # assembly branch of the set-point
        self._since_branch_check = 0
        self._branch_solve = None            # [configuration, iterations] of a check under way
        self._held_from = None               # stamp the set-point began to be held (s)
        self._safe_tau = None                # gravity holding at the last start
        self.fallback = False                # the LQR waits for its model: PIDs hold
        self.schedule = None                 # LQR gains over the workspace (set_schedule)
        self.plane = None                    # wall_mode plane: the set-point's PlaneWall
        self.touch = None                    # its TouchFollower (the proxy), once running
        self._touch_counts = (0, 0)          # engagements, releases of followers before
        # the URDF's limits of the actuated joints (a velocity limit of 0 means none)
        act = mech.actuated_idx
        # (lower rad, upper rad, speed rad/s) per joint, as Python floats: six comparisons of
        # floats cost a third of three numpy comparisons and their counts (7 us a period on
        # the 2-core VM)
        vmax = mech.model.velocityLimit[act]
        self._bounds = list(zip(mech.model.lowerPositionLimit[act].tolist(),
                                mech.model.upperPositionLimit[act].tolist(),
                                np.where(vmax > 0, vmax, np.inf).tolist()))
        # the same, as arrays, for the one C++ call that accepts a good state (_laws.cpp)
        self._bound_arrays = tuple(np.array(column, dtype=float)
                                   for column in zip(*self._bounds))
        self._urdf_text = None               # the URDF's text, read for the schedule key
        if self.params['gain_schedule']:
            self.load_schedule(self.params['gain_schedule'])

    def _checked(self, params):
        params = validate_params(params)
        names = list(params['joint_names'])
        if names != self.mech.actuated_joints:
            missing = [n for n in names if n not in self.mech.actuated_joints]
            raise ControllerError(f'joint_names {names} must be the actuated joints of '
                                  f'{self.mech.source} in order: {self.mech.actuated_joints}'
                                  + (f' (unknown: {missing})' if missing else ''))
        effort = self.mech.torque_limits
        if params['torque_limit'] > effort.min() * (1 + 1e-12):
            over = [n for n, e in zip(names, effort) if params['torque_limit'] > e]
            raise ControllerError(f"torque_limit: {params['torque_limit']!r} N m exceeds the "
                                  f"URDF's effort limit of {over} "
                                  f"({[float(e) for e in effort]} N m per joint); expected at "
                                  f"most {float(effort.min())!r}")
        return params

    def _workspace(self, params):
        try:
            return self.mech.workspace.narrowed(params['workspace.half_side'],
                                                params['workspace.half_angle'])
        except ValueError as err:
            raise ControllerError(str(err)) from err

    @property
    def ready(self):
        """Tell whether the controller is designed and has a set-point to hold."""
        return (self.designed and not self.fallback and self.setpoint is not None
                and self.mode not in ('safe', 'fault'))

    @property
    def taking_over(self):
        """Tell whether the next trusted state starts control (the first one, or after safe)."""
        return self.mode in ('waiting_for_state', 'safe')

    @property
    def safe_torque(self):
        """Return the torque (N m) the safe state would command now, or None before any state.

        Gravity holding of the position measured at the last start (the first trusted
        state, or the end of a safe state) or at the last time-out, saturated at the torque
        limits; what the loop answers when it cannot trust its own law.
        """
        return self._safe_tau

    @property
    def period(self):
        """Return the control period, in s."""
        return self.controller.period

    def status(self):
        """JSON-ready summary: mode, readiness, fault, last rejection, counters, set-point.

        ``fault_scale`` is the fault reaction's factor on the gravity torque (1 while it
        holds, down to 0 over its ramp; None outside a fault). ``setpoint`` is the target's
        actuated joints (rad), ``setpoint_pose`` the wall set-point's TCP pose (m, rad; None
        while the loop holds where it took over).
        """
        out = {'controller': self.kind, 'mode': self.mode, 'ready': self.ready,
               'fault': self.fault, 'fault_scale': self.fault_scale,
               'rejected': self.rejected, **self.counts,
               'faults_seen': self.faults[-10:],
               'setpoint': None if self.setpoint is None else self.setpoint.tolist(),
               'setpoint_pose': (None if self.setpoint_pose is None
                                 else self.setpoint_pose.tolist())}
        if self.params['wall_mode'] == 'plane':
            # the plane wall's state: its plane, the proxy, contact and the counts
            out['wall'] = None if self.touch is None else self.touch.describe()
        return out

    # -- inputs -------------------------------------------------------------------------
    def set_model(self, model):
        """Design the LQR on a linear model; the PIDs keep it but design their own.

        Raises
        ------
        ControllerError
            The model or the design is unusable; the previous gains stay.
        """
        try:
            candidate = build_controller(self.params, mech=self.mech)
            candidate.check_model(model)
            if self.kind == 'lqr':
                model = self._with_jacobian(model, candidate)
                candidate.design(model)
                _check_stable(candidate)
        except (ControllerError, ValueError, np.linalg.LinAlgError) as err:
            self.counts['rejected_models'] += 1
            self.rejected = f'linear model refused, the previous gains stay: {err}'
            raise ControllerError(self.rejected) from err
        self.model = model
        if self.kind != 'lqr':
            return False
        self.fallback = False
        self._swap(candidate)
        if self.mode == 'waiting_for_model':
            self.mode = 'approaching' if self._ramp is not None else 'holding'
            self.fault = None
        return True

    def _with_jacobian(self, model, controller):
        """Return the model with its TCP Jacobian, if the LQR's weights need it and lack it.

        A model rebuilt from the linearizer's messages holds the actuated joints' positions
        only: the configuration is solved from them (the closure, from the last one) and
        the Jacobian computed there, on this loop's mechanism.
        """
        if model.tcp_jacobian is not None or controller.weights.tcp_weight == 0:
            return model
        try:
            q = kinematics.solve_closure(self.mech, model.q0, self.q_full)
            jacobian = kinematics.tcp_jacobian(self.mech, q)
        except kinematics.KinematicsError as err:
            raise ControllerError(f'linear model at {np.round(model.q0, 6).tolist()} rad: no '
                                  f'TCP Jacobian for lqr.tcp_weight ({err})') from err
        return dataclasses.replace(model, tcp_jacobian=jacobian)

    def schedule_key(self, params=None):
        """Return the key a gain schedule for this mechanism and ``params`` has (hex).

        The SHA-256 of the URDF's text and the design parameters (default the loop's own;
        see :func:`~tau_haptics_ros.control.schedule.schedule_key`).
        """
        if self._urdf_text is None:
            try:
                with open(self.mech.source, encoding='utf-8') as f:
                    self._urdf_text = f.read()
            except OSError as err:
                raise ControllerError(f'gain schedule: the URDF {self.mech.source!r} the key '
                                      f'is computed from is not readable ({err})') from err
        return schedule_key(self._urdf_text, self.params if params is None else params)

    def load_schedule(self, path):
        """Read a GainSchedule file made for this URDF and these parameters; use it.

        Raises
        ------
        ControllerError
            The file is unreadable, made for another URDF or other design parameters (the
            message names those that differ), or the controller is not the LQR.
        """
        self._require_schedulable()
        schedule = GainSchedule.load(path, self.schedule_key(), design_params(self.params))
        self.set_schedule(schedule)
        return schedule

    def _require_schedulable(self):
        try:
            require_schedulable(self.params)
        except ControllerError as err:
            raise ControllerError(f'a gain schedule serves the LQR; this loop runs '
                                  f'{self.kind}') from err

    def set_schedule(self, schedule):
        """Take the LQR's gains at each new set-point from a GainSchedule (control/schedule.py).

        A set-point then gets K interpolated at its pose at once, without a model or a
        design (the feed-forward is the gravity torque at the pose, as always); a linear
        model that comes later is still designed on and takes over bumplessly.

        Raises
        ------
        ControllerError
            The controller is not the LQR, or the schedule's key is not this mechanism's and
            parameters' (:meth:`schedule_key`).
        """
        self._require_schedulable()
        key = self.schedule_key()
        if schedule.key != key:
            raise ControllerError(f'gain schedule made for another mechanism or other design '
                                  f'parameters (key {str(schedule.key)[:12]}..., this loop\'s '
                                  f'{key[:12]}...): build it again')
        self.schedule = schedule

    def _model_at_setpoint(self):
        """Tell whether the last model was linearised at the set-point (its q0, to 1e-9 rad)."""
        return (self.model is not None and self.setpoint is not None
                and np.allclose(self.model.q0, self.setpoint, rtol=0.0, atol=1e-9))

    def _scheduled(self, pose, q_full, params=None):
        candidate = build_controller(self.params if params is None else params)
        candidate.set_schedule_terms(self.schedule.terms_at(pose))
        if candidate.weights.reference_headroom > 0:    # the trajectory's M and headroom
            candidate.set_reference_dynamics(dynamics.reduced_mass_matrix(self.mech, q_full),
                                             dynamics.equilibrium_torque(self.mech, q_full))
        return candidate

    def set_target_pose(self, pose):
        """Hold the TCP at ``pose`` [px, py, pz, alpha, beta, gamma] (m, rad).

        Raises
        ------
        ValueError
            The pose is not finite or outside the workspace box (:attr:`workspace`: the
            mechanism's, narrowed by ``workspace.half_side`` and ``workspace.half_angle``);
            with ``wall_mode: plane`` its position only (its orientation is the plane's
            normal, any direction).
        KinematicsError
            The pose is unreachable. In every case the previous set-point stays.
        """
        try:
            if self.params['wall_mode'] == 'plane':
                # a plane's orientation is its normal, not the TCP's: any normal; its point
                # must lie in the box
                box = self.workspace
                pose = kinematics.check_workspace(pose, box.half_sides, box.half_angles,
                                                  box.centre, axes=[i for i in box.axes if i < 3])
            else:
                pose = self.workspace.check(pose)
            if self.setpoint_pose is not None and np.allclose(pose, self.setpoint_pose, rtol=0.0,
                                                              atol=SAME_POSE):
                return self._rearm()
            if self.params['wall_mode'] == 'plane':
                self._set_plane(PlaneWall(pose))
                self._rearm()
                self.setpoint_pose = pose.copy()
                return True
            q_full = kinematics.inverse_kinematics(self.mech, pose, q_guess=self.q_full)
            candidate = None
            if self.kind == 'pid':
                candidate = build_controller(self.params, linearize(self.mech, q_full))
            elif self.schedule is not None:
                candidate = self._scheduled(pose, q_full)
            elif self.fallback:
                candidate = self._fallback_pid(q_full)
        except (ValueError, kinematics.KinematicsError, ControllerError) as err:
            self.counts['rejected_setpoints'] += 1
            self.rejected = f'wall set-point refused, the set-point stays: {err}'
            raise
        self._rearm()
        self.setpoint_pose = pose.copy()
        if self.schedule is not None and self.kind == 'lqr':
            self.fallback = False           # the scheduled LQR holds: no stand-in PIDs
            if self.mode == 'waiting_for_model':
                self.mode = 'holding'
                self.fault = None
        self._set_target(q_full, candidate)
        return True

    def update_params(self, changes):
        """Apply new parameter values at run time, bumplessly; all or nothing.

        Raises
        ------
        ControllerError
            A value is invalid, or the controller cannot be designed with it; the old
            values and gains stay.
        """
        try:
            fixed = [k for k in READ_ONLY + ('wall_mode',)
                     if k in changes and changes[k] != self.params[k]]
            if fixed:
                raise ControllerError(f'{", ".join(fixed)}: fixed at start-up (read-only), '
                                      f'stays {[self.params[k] for k in fixed]}')
            params = self._checked({**self.params, **changes})
            if self.schedule is not None and self.schedule_key(params) != self.schedule.key:
                changed = sorted(k for k, v in design_params(params).items()
                                 if design_params(self.params).get(k) != v)
                raise ControllerError(f'{", ".join(changed)}: the gain schedule was built '
                                      f'for the present values; build one for the new ones '
                                      f'and restart with it')
            workspace = self._workspace(params)
            candidate = build_controller(params, mech=self.mech)
            scheduled = (candidate.kind == 'lqr' and self.schedule is not None
                         and self.setpoint_pose is not None and not self._model_at_setpoint())
            if scheduled:
                # the set-point's K comes from the schedule (no model there, or a stale one)
                candidate = self._scheduled(self.setpoint_pose, self.q_full, params)
            elif candidate.kind == 'lqr' and self.model is not None:
                candidate.design(self._with_jacobian(self.model, candidate))
                _check_stable(candidate)
            elif candidate.kind == 'pid' and self.setpoint is not None:
                candidate.design(linearize(self.mech, self.q_full))
        except (ControllerError, ValueError, np.linalg.LinAlgError) as err:
            self.counts['rejected_params'] += 1
            self.rejected = f'parameters refused, the old values stay: {err}'
            raise ControllerError(self.rejected) from err
        self.params = params
        self.workspace = workspace
        self.kind = candidate.kind
        self.loss.limits = loss_limits(params)      # loss.* and fault.* act at once
        if self.touch is not None:          # the proxy's new wall.* parameters
            self._keep_counts()
            self.touch = self._make_follower(self.touch.q_ref.copy())
        if self.kind == 'pid':
            designed = self.setpoint is not None
        elif self.kind == 'impedance':
            designed = True
        else:
            designed = self.model is not None or scheduled
        self.fallback = False
        if designed:
            self._swap(candidate)
        elif self.setpoint is not None:
            # the LQR without a model yet: PIDs hold the set-point until one comes
            self._swap(self._fallback_pid(self.q_full))
            self.fallback = True
        else:
            self.controller, self.designed = candidate, False
        return True

    # -- the loop -----------------------------------------------------------------------
    def command(self, q, qd, t, now=None, effort=None):
        """Torques (N m) for one measured state of the actuated joints, or ``None``.

        Parameters
        ----------
        q, qd : array_like
            Positions (rad) and velocities (rad/s) of the actuated joints, in order.
        t : float
            The state's stamp (s); stamps must not go backwards.
        now : float, optional
            Arrival time on the caller's clock (s), for :meth:`watchdog` (default ``t``).
        effort : array_like, optional
            The torques the device reports applying (N m). Used once, when the loop takes
            over a running device (its first trusted state): the controller starts by
            continuing them, so a restarted controller does not let go of a push.

        Returns
        -------
        numpy.ndarray or None
            The saturated torques; ``None`` if the state was rejected (``rejected`` says
            why): the device keeps the last command.
        """
        # a good state of float64 arrays in one C++ call (_laws.cpp: what the checks below
        # accept, a sixth of their cost); anything else, or no native build, to the checks,
        # which say what is wrong
        trusted = _state_within is not None and _state_within(q, qd, *self._bound_arrays)
        try:
            if not trusted:
                q = self.controller.check('q', q)
                qd = self.controller.check('qd', qd)
            t = float(t)
            if not math.isfinite(t):
                raise ValueError(f'stamp: {t!r} s is not finite')
        except (ValueError, TypeError) as err:
            return self.reject(f'joint state rejected: {err}')
        if not trusted:
            for x, v, (low, high, vmax) in zip(q.tolist(), qd.tolist(), self._bounds):
                if not low <= x <= high or abs(v) > vmax:
                    return self.reject(f'joint state rejected: {self._outside_limits(q, qd)}')
        restart = self.taking_over
        if not restart and self.last_stamp is not None and t < self.last_stamp:
            return self.reject(f'joint state rejected: stamp {t:.9f} s is earlier than the '
                               f'last accepted {self.last_stamp:.9f} s (stamps must not go '
                               f'backwards)')
        if self.mode == 'fault':
            return self._fault_command(q, qd, t, now)
        if restart:
            try:
                self.q_measured = kinematics.solve_closure(self.mech, q, self.q_measured)
            except kinematics.KinematicsError as err:
                return self.reject(f'joint state rejected: the measured position does not '
                                   f'assemble: {err}')
            try:
                self._start(q, qd, _finite_or_none(effort, self.controller.n))
            except ControllerError as err:
                # no controller can be designed here (the PIDs' sampled loop unstable at
                # this pose, say): hold against gravity only, and try again at the next state
                self.mode = 'safe'
                self.fault = f'cannot take over here: {err}; safe state'
                self.last_stamp = t
                self.last_valid = t if now is None else float(now)
                self.last_q, self.last_qd, self.last_tau = q, qd, self._safe_tau
                return self._safe_tau
        self.last_stamp = t
        self.last_valid = t if now is None else float(now)
        if not self.designed:       # (not reached: the LQR waits holding with PIDs)
            self.fault = 'no controller designed'
            tau = self._safe_tau
        else:
            if self._ramp is not None:
                self._advance_reference()
            elif self.plane is not None:
                self._follow(q)
            self._bound_reference_speed()
            tau = self.controller.law(q, qd, t)      # q, qd checked above
            self.fault = self.controller.fault
            if not finite_sum(tau):
                # finite but absurd inputs (1e300 rad) overflow the law, and its memory with
                # it: the safe state, so that the next trusted state starts control afresh
                self.mode = 'safe'
                self.fault = f'the control law gave non-finite torques {tau.tolist()}'
                tau = self._safe_tau
            else:
                lost = self._watch(q, t)
                if lost is not None:
                    return self._enter_fault(q, qd, t, now, lost)
                if self.fallback:
                    self.mode = 'waiting_for_model'
                    self.fault = ('waiting for a linear model (linear_model/*) to design the '
                                  'LQR; PIDs hold the set-point meanwhile')
                if self.touch is not None:
                    self.touch.sent(tau)         # the force observer's applied torque
        self.rejected = None
        self.last_q, self.last_qd, self.last_tau = q, qd, tau
        return tau

    def watchdog(self, now):
        """Return the safe torque if no trusted state came for ``state_timeout`` s, else None.

        ``now`` is on the clock of :meth:`command`'s ``now``. Nothing is commanded before
        the first trusted state (there is no position to hold yet).
        """
        if self.last_valid is None or self.mode == 'fault':
            return None     # in a fault the device keeps the fault reaction's last torque
        elapsed = now - self.last_valid
        if self.mode != 'safe' and elapsed <= self.params['state_timeout']:
            return None
        if self.mode != 'safe':
            self.counts['timeouts'] += 1
            self.mode = 'safe'
            self.fault = (f'no trusted joint state for {elapsed:.3f} s (state_timeout '
                          f'{self.params["state_timeout"]:g} s): safe state, holding against '
                          f'gravity only')
            self._safe_tau = self._gravity_torque(self.last_q)
            self.last_tau = self._safe_tau
        return self._safe_tau

    # -- the wall-loss detector and the fault reaction ----------------------------------
    def _watch(self, q, t):
        """Return why the wall is lost at this state, or None (see control/watch.py)."""
        if self._ramp is not None:
            self._held_from = None
        elif self._held_from is None:
            self._held_from = t
        # a plane wall is there to be lost only in contact: on the free side the device
        # follows the user's proxy, and lags it at speed (1.8 mrad for 0.1 s at 50 mm/s, 29 mm
        # up a compound-tilted wall) without any wall to lose
        free = self.touch is not None and not self.touch.proxy.engaged
        if (not free and self._held_from is not None
                and t - self._held_from >= self.loss.limits.settle_s):
            # the impedance wall lets the device move (and sink F / K into the wall): no
            # joint deviation is a lost wall for it, only the torque held at the limit
            held = q if self.kind == 'impedance' else self.setpoint
            lost = self.loss.update(t, q, held, self.controller.saturated)
            if lost is not None:
                return lost
        else:
            self.loss.reset()     # an approach or a take-over and their settling: no symptom
        if self._branch_solve is None:
            self._since_branch_check += 1
            if self._since_branch_check < self.loss.limits.branch_every:
                return None
            self._since_branch_check = 0
            start = self.q_measured.copy()
            start[self.mech.actuated_idx] = q
            self._branch_solve = [start, 0]
        # the closure solve of the position measured then, one iteration per period (a whole
        # solve, 3 Jacobians, stalled one period by 2.3 ms on a slow 2-core VM)
        q_full = self._branch_solve[0]
        done = kinematics.closure_newton_step(self.mech, q_full, BRANCH_TOL)
        self._branch_solve[1] += 1
        if not done:
            if self._branch_solve[1] <= BRANCH_ITERATIONS:
                return None
            self._branch_solve = None
            residual = np.abs(kinematics.closure_residual(self.mech, q_full)).max()
            return (f'wall lost: the measured position no longer assembles: closure error '
                    f'{residual:.3g} after {BRANCH_ITERATIONS} iterations')
        self._branch_solve = None
        self.q_measured = q_full
        branch = kinematics.assembly_branch(self.mech, q_full)   # the last step's Jacobian
        if self._branch is None:
            self._branch = kinematics.assembly_branch(self.mech, self.q_full)
        if not np.array_equal(branch, self._branch):
            return (f'wall lost: the measured position assembles on another branch than the '
                    f'set-point (assembly signature {branch.tolist()}, set-point '
                    f'{self._branch.tolist()})')
        return None

    def _enter_fault(self, q, qd, t, now, reason):
        """Stop holding: record the fault, start the reaction, return its first torque."""
        self.mode = 'fault'
        self._branch_solve = None         # a check under way: of a position before the fault
        self.counts['faults'] += 1
        self.faults.append({'t_s': float(t), 'reason': reason})
        self._fault_ramp = FaultRamp(self.loss.limits, t)
        self.loss.reset()
        return self._fault_command(q, qd, t, now)

    def _fault_command(self, q, qd, t, now):
        """Return the fault reaction's torque: gravity compensation of ``q``, scaled in time."""
        ramp = self._fault_ramp
        self.fault_scale = ramp.scale(t)
        tau = self._gravity_torque(q) * self.fault_scale
        # the same text all through the reaction: a node logs and publishes a fault as it
        # changes (with the scale in it, 80 warnings a second while the torque ramped down)
        self.fault = (f'{self.faults[-1]["reason"]}; fault reaction: gravity compensation, '
                      f'held {ramp.hold_s:g} s, then ramped to zero over {ramp.ramp_s:g} s '
                      f'(fault_scale; a new wall set-point re-arms)')
        self.last_stamp = t
        self.last_valid = t if now is None else float(now)
        self.rejected = None
        self.last_q, self.last_qd, self.last_tau = q, qd, tau
        return tau

    def _rearm(self):
        """Leave a fault: the next trusted state takes over bumplessly (as after safe)."""
        if self.mode != 'fault':
            return False
        self.mode = 'safe'
        self.fault = 'fault cleared by a new wall set-point: control resumes at the next state'
        self._fault_ramp = self.fault_scale = None
        return True

    # -- the plane wall (wall_mode: plane, control/wall.py) -------------------------------
    def _set_plane(self, plane):
        """Take a new plane; a running proxy behind it is brought onto it at the bounded speed."""
        if self.taking_over or self.touch is None:
            self._keep_counts()
            self.plane = plane          # the next start (or the approach's end) takes it
            self.touch = None
            return
        old = self.plane
        self.plane = plane
        try:
            start = self.touch.q_ref.copy()
            if plane.distance(kinematics.tcp_pose(self.mech, start)[:3]) >= 0.0:
                self._keep_counts()
                self.touch = self._make_follower(start)
                return
            q_full, candidate = self._plane_target(start)
        except (ValueError, kinematics.KinematicsError, ControllerError):
            self.plane = old
            raise
        self._keep_counts()
        self.touch = None                # made again when the approach ends
        self._set_target(q_full, candidate)

    def _keep_counts(self):
        if self.touch is not None:
            proxy = self.touch.proxy
            self._touch_counts = (proxy.engagements, proxy.releases)

    def _plane_target(self, q_full):
        """Return (configuration, controller or None) of the proxy's start at ``q_full``.

        The TCP's pose there, moved onto the plane if it is behind it (by inverse
        kinematics); PIDs are designed there (or stand in for an LQR without a model).
        """
        pose = kinematics.tcp_pose(self.mech, q_full)
        depth = self.plane.distance(pose[:3])
        if depth < 0.0:
            pose[:3] -= depth * self.plane.normal
            q_full = kinematics.inverse_kinematics(self.mech, pose, q_guess=q_full)
        candidate = None
        if self.kind == 'pid':
            candidate = build_controller(self.params, linearize(self.mech, q_full))
        elif not self.designed:
            candidate, self.fallback = self._fallback_pid(q_full), True
        return q_full, candidate

    def _start_plane(self, q, qd, hold, running, continued):
        """Start the plane wall at the measured state: the proxy at the TCP, free side."""
        self.controller.set_feedforward(hold)
        self.last_q, self.last_qd = q, qd
        self._keep_counts()
        self.touch = None
        try:
            q_full, candidate = self._plane_target(self.q_measured.copy())
        except kinematics.KinematicsError as err:
            raise ControllerError(f'plane wall: the TCP cannot be put on the plane: '
                                  f'{err}') from err
        self.reference = q.copy()
        self._set_target(q_full, candidate)
        if running:
            self.controller.reset(self.reference, q, qd, continued)

    def _make_follower(self, q_full):
        follower = TouchFollower(self.mech, self.plane, ProxySettings.from_params(self.params),
                                 self.period, q_full,
                                 (self.workspace.centre[:3], self.workspace.half_sides),
                                 int(self.params['delay_samples']),
                                 self.controller.torque_limits)
        follower.proxy.engagements, follower.proxy.releases = self._touch_counts
        return follower

    def _follow(self, q):
        """Move the reference with the proxy (one period); the controller tracks it."""
        touch = self.touch
        if touch is None:
            try:
                touch = self.touch = self._make_follower(self.q_full)
            except ControllerError:      # the approach ended behind a newer plane
                try:
                    self._set_target(*self._plane_target(self.q_full))
                except (kinematics.KinematicsError, ControllerError) as err:
                    self.fault = f'plane wall: the TCP cannot be put on the plane: {err}'
                return
        ref = touch.step(q)
        self.reference = self.setpoint = ref
        self.q_full = touch.q_ref
        self._track_moving(ref, *touch.rates())
        self.mode = 'holding'

    def _track_moving(self, ref, rate, accel):
        """Hand the controller a moving reference (rad, rad/s, rad/s^2), without lag.

        ``track`` puts a reference's move through the integrator (set-point weight b = 0:
        no kick at a set-point step), which a ramp then lags by v K_q / K_i (5 mrad at
        0.5 rad/s for the LQR): for the proxy's motion the whole error acts instead (b = 1;
        the PIDs' derivative too, c = 1), the LQR's velocity gain on qd - r' (K_v r' fed
        forward), and the reference's inverse dynamics M r'' + D r' fed forward with the
        gravity at the reference. The gains are the designed ones.
        """
        controller, touch = self.controller, self.touch
        extra = touch.mass @ accel + touch.damping @ rate
        if controller.kind == 'lqr':             # (PIDs stand in while an LQR waits)
            # LqrController.track without its integral shift (b = 1 for the moving
            # reference): the set-point moves, and the Kalman estimate of q - r with it
            estimator = controller.estimator
            if estimator is not None and controller.trajectory is None:
                estimator.shift(ref - controller.setpoint)
            controller.setpoint = ref
            n = controller.n
            extra += controller.gain[:, n:2 * n] @ rate
        else:
            controller.track(ref)
            controller.origin = ref                 # b = c = 1 about the moving reference
        controller.set_feedforward(touch.gravity + extra)

    # -- internals ----------------------------------------------------------------------
    def reject_setpoint(self, reason):
        """Count a set-point refused before it reached the loop (not a pose, another frame)."""
        self.counts['rejected_setpoints'] += 1
        self.rejected = f'wall set-point refused, the set-point stays: {reason}'

    def reject(self, reason):
        """Count a rejected input and return None (nothing to command)."""
        self.counts['rejected_states'] += 1
        self.rejected = reason
        return None

    def _outside_limits(self, q, qd):
        names = self.controller.joint_names
        parts = [f'{n} at {v:.6g} rad (URDF limits {lo:g}..{hi:g})'
                 for n, v, (lo, hi, _) in zip(names, q, self._bounds) if not lo <= v <= hi]
        parts += [f'{n} at {v:.6g} rad/s (URDF limit {m:g})'
                  for n, v, (_, _, m) in zip(names, qd, self._bounds) if abs(v) > m]
        return 'outside the joint limits: ' + ', '.join(parts)

    def _limited(self, tau):
        """Return ``tau`` (N m) clipped at the controller's torque limits."""
        limits = self.controller.torque_limits
        return np.clip(tau, -limits, limits)

    def _gravity_torque(self, q):
        try:
            q_full = kinematics.solve_closure(self.mech, q, self.q_measured)
            tau = dynamics.equilibrium_torque(self.mech, q_full)
            self.q_measured = q_full
        except (kinematics.KinematicsError, ValueError):
            tau = self.controller.feedforward
        return self._limited(tau)

    def _start(self, q, qd, effort=None):
        """Take responsibility at the measured state (first one, or after the safe state)."""
        hold = dynamics.equilibrium_torque(self.mech, self.q_measured)
        self._safe_tau = self._limited(hold)
        was_safe = self.mode == 'safe'
        # a running device (it applies torques; a restarted controller): continue them, so
        # as not to let go of a push
        running = effort is not None and not was_safe and bool(np.any(effort != 0.0))
        continued = self._limited(effort) if running else None
        self.mode = 'holding'
        self.fault = None
        self.loss.reset()
        self._held_from = None
        if self.plane is not None:
            self._start_plane(q, qd, hold, running, continued)
            return
        if self.setpoint is None:
            # nothing to hold yet: hold here
            self.controller.set_feedforward(hold)
            self.last_q, self.last_qd = q, qd
            candidate = None
            if self.kind == 'pid':
                candidate = build_controller(self.params, linearize(self.mech, self.q_measured))
            elif not self.designed:
                candidate, self.fallback = self._fallback_pid(self.q_measured), True
            self._set_target(self.q_measured.copy(), candidate)
            if running:
                self.controller.reset(self.reference, q, qd, continued)
            return
        if not self.designed:
            # the LQR has no model yet: PIDs hold the set-point until one comes
            self._swap(self._fallback_pid(self.q_full), apply=False)
            self.fallback = True
        self.reference = q.copy()
        target_ff = dynamics.equilibrium_torque(self.mech, self.q_full)
        if self.kind == 'impedance' or np.abs(self.setpoint - q).max() <= self._max_step():
            # at the set-point already (the paper's experiment); or the impedance wall's
            # set-point, a half-space there before control starts (no reference to step)
            self._snap(target_ff)
        else:
            self._ramp = (q.copy(), hold, target_ff)
            self.controller.set_feedforward(hold)
        if was_safe and self.last_tau is not None:
            self.controller.reset(self.reference, q, qd, self.last_tau)
        elif running:
            self.controller.reset(self.reference, q, qd, continued)
        else:
            # set-point weighting and derivative filter see the measured start
            self.controller.reset(self.reference, q=q)

    def _set_target(self, q_full, candidate):
        """Aim at a new target configuration, approached from the current reference."""
        self.q_full = q_full
        self.setpoint = q_full[self.mech.actuated_idx].copy()
        self._branch = None
        self._branch_solve = None
        self._held_from = None
        self.loss.reset()
        if candidate is not None:
            self._swap(candidate, apply=False)
        if not self.designed:
            return
        target_ff = dynamics.equilibrium_torque(self.mech, q_full)
        if (self.reference is None or self.last_q is None
                or np.abs(self.setpoint - self.reference).max() <= self._max_step()):
            self._snap(target_ff)      # nothing to approach from, or there already
        else:
            self._ramp = (self.reference.copy(), self.controller.feedforward.copy(),
                          target_ff)
        self._reset()

    def _swap(self, candidate, apply=True):
        """Put a designed controller in place, continuing the torque being applied."""
        candidate.set_feedforward(self.controller.feedforward)
        self.controller = candidate
        self.designed = True
        if apply:
            self._reset()

    def _fallback_pid(self, q_full):
        """Return PIDs (the ``pid.*`` parameters) designed at ``q_full``, to hold with."""
        return build_controller({**self.params, 'controller': 'pid'},
                                linearize(self.mech, q_full))

    def _reset(self):
        if self.reference is None:
            if self.setpoint is None:
                return
            self.reference = self.setpoint.copy()
        if self.last_q is not None and self.last_tau is not None:
            self.controller.reset(self.reference, self.last_q, self.last_qd, self.last_tau)
        else:
            self.controller.reset(self.reference)

    def _snap(self, target_ff):
        """Put the reference at the set-point, with its feed-forward (no approach)."""
        self.reference = self.setpoint.copy()
        self._ramp = None
        self.controller.set_feedforward(target_ff)

    def _max_step(self):
        return self.params['setpoint_speed'] * self.controller.period

    def _bound_reference_speed(self):
        """Bound the controller's trajectory at ``setpoint_speed`` from an approach to arrival.

        A controller re-designed mid-approach restarts its trajectory from the measured
        state, behind the ramp: unbounded, it would catch up faster than the ramp moves.
        """
        if self._ramp is not None:
            self._approaching = True
        trajectory = getattr(self.controller, 'trajectory', None)
        if trajectory is None or not self._approaching:
            return
        if (self._ramp is None and not _count(trajectory.rate)
                and np.array_equal(trajectory.position, self.controller.setpoint)):
            self._approaching = False
            trajectory.max_rate = None      # arrived: steps are the acceleration's alone
        else:                               # (again after a re-design's new trajectory)
            trajectory.max_rate = self.params['setpoint_speed']

    def _advance_reference(self):
        if self._ramp is None:
            return
        start, ff_start, ff_target = self._ramp
        delta = self.setpoint - self.reference
        largest = np.abs(delta).max()
        if largest <= self._max_step():
            self._snap(ff_target)
        else:
            self.reference = self.reference + delta * (self._max_step() / largest)
            total = np.abs(self.setpoint - start).max()
            s = 1.0 - np.abs(self.setpoint - self.reference).max() / total
            self.controller.set_feedforward(ff_start + s * (ff_target - ff_start))
        self.controller.track(self.reference)
        self.mode = 'approaching' if self._ramp is not None else 'holding'


def _finite_or_none(values, n):
    if values is None:
        return None
    values = np.asarray(values, dtype=float)
    return values if values.shape == (n,) and np.all(np.isfinite(values)) else None


def _check_stable(controller):
    """Refuse an LQR design whose closed loop is not stable."""
    poles = controller.closed_loop_poles()
    if not np.all(np.isfinite(poles)) or poles.real.max() >= 0:
        raise ControllerError(f'the LQR design is not stable (closed-loop pole with real '
                              f'part {poles.real.max():.6g} 1/s)')
