# The virtual prototype, one control period T at a time (k = 0, 1, ...):
#
#   sample      q_meas, qd_meas = sensing(q_a(kT), qd_a(kT))          (sim/sensing.py)
#   actuation   tau_k = dac(sat(u_{k-d}))  over [kT, (k+1)T) (late by a jitter if any),
#               u_j = u_0 for j < 0 (the delay line starts filled with the first command)
#   physics     M qdd + h = S_a (tau_k + tau_dist) - d qd + f_fric + f_stop + J_tcp^T w
#               with the closures (dynamics.py), RK4 in `substeps` steps of T / substeps
#   wrench      w = profile(kT) + extra, or with a hand: w = [F_c; moments], F_c the hand's
#               coupling force per physics step (sim/hand.py)
#   reports     joints at their stops, stop events, the assembly branch every few periods
#
# With the ideal configuration (the default) the sample is the true state and tau_k =
# sat(u_k): the device as it was, bit for bit.
"""The virtual prototype: the device as a controller sees it, one control period at a time.

Actuator torques are saturated at the joints' limits and held over the period (zero-order
hold) while the nonlinear constrained dynamics (every joint, closures Baumgarte-stabilised)
integrate ``substeps`` RK4 steps; the TCP wrench is the disturbance profile's value at the
start of the period plus any external wrench. This object is the whole of ``tau_sim``'s
physics, and what the offline experiments run.

A :class:`~.sensing.DeviceConfig` (or a preset name, ``'ideal'`` or ``'realistic'``) adds
what a real device does: encoder counts and a driver's velocity, a delay, friction, a torque
DAC, joint stops, assembly-mode detection and the user's hand (see the header).
"""

import bisect
import math

import numpy as np
import pinocchio as pin

from .. import kinematics
from ..dynamics import Simulator
from ..vectors import any_nonzero
from .hand import Hand, HandModel
from .sensing import (PRESETS, DelayLine, DeviceConfig, DeviceConfigError, Encoder,
                      TorqueDac, VelocitySensor, device_config)

__all__ = ['WrenchProfile', 'VirtualDevice', 'SUBSTEPS', 'REFERENCE_SUBSTEPS',
           'DeviceConfig', 'DeviceConfigError', 'HandModel', 'PRESETS', 'device_config']

#: RK4 steps per control period that we ship (tau_sim, the offline experiments): one, at the
#: 1 kHz control rate. The plant's fastest own dynamics (Baumgarte closure poles at -20 1/s,
#: open-loop poles within 6 1/s; the torque is held over the period) are slow against 1 kHz:
#: over the paper's experiment one step per period gives the same joint positions as four to
#: ~1e-15 rad (test_dynamics checks 1e-12), so the three extra steps bought nothing.
SUBSTEPS = 1
#: The finer rate the shipped one is checked against.
REFERENCE_SUBSTEPS = 4


class WrenchProfile:
    """Piecewise-constant TCP wrench: ``wrenches[i]`` from ``start_times[i]`` on (s, N, N m).

    Before the first start time the wrench is zero. The paper's push is
    ``WrenchProfile([0.05, 0.30], [[0, 0, 5, 0, 0, 0], [0] * 6])``.
    """

    def __init__(self, start_times=(), wrenches=()):
        times = np.asarray(start_times, dtype=float).reshape(-1)
        w = np.asarray(wrenches, dtype=float).reshape(-1)
        if w.size != 6 * times.size:
            raise ValueError(f'wrench profile: {times.size} start times need {6 * times.size} '
                             f'wrench values (6 each: fx fy fz mx my mz), got {w.size}')
        if np.any(np.diff(times) <= 0) or not np.all(np.isfinite(times)):
            raise ValueError(f'wrench profile: start times must increase, got {times.tolist()}')
        if not np.all(np.isfinite(w)):
            raise ValueError('wrench profile: non-finite wrench value')
        self.start_times = times
        self._starts = times.tolist()
        self.wrenches = w.reshape(-1, 6)
        self._active = [row if row.any() else None for row in self.wrenches]

    @classmethod
    def step(cls, force, start, stop, axis=2):
        """Build a force (N) along world ``axis`` from ``start`` to ``stop`` (s)."""
        on = np.zeros(6)
        on[axis] = force
        return cls([start, stop], [on, np.zeros(6)])

    def __call__(self, t):
        """Wrench [fx, fy, fz, mx, my, mz] (N, N m) at time ``t`` (s)."""
        i = bisect.bisect_right(self._starts, t + 1e-12) - 1  # np.searchsorted, side='right'
        return self.wrenches[i].copy() if i >= 0 else np.zeros(6)

    def active(self, t):
        """Return the wrench at ``t`` if it is not zero, else None (read-only: do not modify)."""
        i = bisect.bisect_right(self._starts, t + 1e-12) - 1
        return self._active[i] if i >= 0 else None


class VirtualDevice:
    """Simulated TAU: sample, command, advance one control period.

    Parameters
    ----------
    mech : Mechanism
    period : float
        Control period (s); the device advances by it per command.
    substeps : int
        RK4 steps per period (``config.physics_substeps``, when set, takes precedence).
    q0 : array_like, optional
        Initial configuration of every joint (default home); starts at rest.
    profile : WrenchProfile or callable, optional
        Scripted TCP disturbance, t (s) -> [fx, fy, fz, mx, my, mz] (N, N m, world axes):
        at the TCP directly, or, with a hand, its force pushes the hand.
    config : DeviceConfig or str, optional
        The sensing and actuation effects (:mod:`~tau_haptics_ros.sim.sensing`); a preset
        name ``'ideal'`` or ``'realistic'``; None: ideal.
    engine : {'auto', 'native', 'python'}
        Who integrates the physics' common steps (:class:`~tau_haptics_ros.dynamics.Simulator`);
        default native where built.

    Attributes
    ----------
    applied : numpy.ndarray
        The motor torque (N m, actuated order; saturated, through the DAC, after the delay)
        that acted over the last period (with a jitter: from its late start on).
    at_stops : list of str
        Joints at a position limit now (``joint_stops``).
    stop_events : int
        How many times a joint arrived at a stop.
    start_branch, branch : numpy.ndarray or None
        Assembly signature (``kinematics.assembly_branch``) at the start and at the last
        check (``assembly_check``).
    assembly_changed : bool
        True from the first check that found another branch than the start's on (latched).
    assembly_changed_at : float or None
        Time (s) of that check.
    """

    def __init__(self, mech, period=1e-3, substeps=SUBSTEPS, q0=None, profile=None,
                 config=None, engine='auto'):
        if int(substeps) < 1:
            raise ValueError(f'substeps: expected an integer >= 1, got {substeps!r}')
        cfg = device_config(config)
        self.config = cfg
        self.mech = mech
        self.period = float(period)
        self.substeps = int(substeps if cfg.physics_substeps is None else cfg.physics_substeps)
        if cfg.jitter > 0 and self.substeps < 2:
            raise DeviceConfigError(
                f'device config jitter: {cfg.jitter!r} needs physics_substeps > 1 (a late '
                f'start is a whole number of physics steps), got {self.substeps} per period')
        friction = np.asarray(mech.model.friction, dtype=float) if cfg.coulomb_friction \
            else None
        armature = None
        if cfg.passive_armature > 0:
            armature = mech.full_from_actuated(np.zeros(len(mech.actuated_idx)),
                                               fill=cfg.passive_armature)
        self.sim = Simulator(mech, dt=self.period / self.substeps, q0=q0, friction=friction,
                             joint_stops=cfg.joint_stops, armature=armature, engine=engine)
        self.profile = WrenchProfile() if profile is None else profile
        self.steps = 0
        self.applied = np.zeros(len(mech.actuated_idx))
        self._plain = cfg.is_ideal
        self._wrench = None
        self.stop_events = 0
        self._stop_mask = np.zeros(mech.nv, dtype=bool)
        self._stop_any = False
        #: how many joints are at a stop now (len(at_stops))
        self.n_at_stops = 0
        self.start_branch = self.branch = None
        self.assembly_changed, self.assembly_changed_at = False, None
        #: the user's hand (sim/hand.py's Hand), with ``config.hand``
        self.hand = None
        act = mech.actuated_idx
        self._act_q, self._act_v = act, mech.nv + act     # in the state [q; v]
        if self._plain:
            return
        self._act2 = np.concatenate([self._act_q, self._act_v])
        self._encoder = None
        resolution = np.ones(len(act))
        if cfg.encoder_counts_per_rev is not None:
            resolution = 2.0 * math.pi / (cfg.encoder_counts_per_rev * mech.reductions)
            self._encoder = Encoder(resolution, mech.q_home[act], cfg.encoder_offset)
        self._velocity = None
        if cfg.velocity != 'exact' or cfg.velocity_filter_hz is not None:
            self._velocity = VelocitySensor(cfg.velocity, self.period, resolution,
                                            cfg.velocity_filter_hz)
        self._delay = DelayLine(cfg.delay_samples)
        self._dac = TorqueDac(mech.torque_limits, cfg.torque_bits)
        self._rng = np.random.default_rng(cfg.seed) if cfg.jitter > 0 else None
        if cfg.hand is not None:
            self.hand = Hand(cfg.hand, self.tcp_pose()[:3])
        if cfg.assembly_check:
            self.start_branch = kinematics.assembly_branch(mech, self.sim.q)
            self.branch = self.start_branch
        self._sample()

    @property
    def t(self):
        """Return the simulated time (s): steps x period."""
        return self.steps * self.period

    @property
    def q(self):
        """Every joint's position (rad)."""
        return self.sim.q

    @property
    def v(self):
        """Every joint's velocity (rad/s)."""
        return self.sim.v

    @property
    def at_stops(self):
        """Names of the joints at a position limit now (empty without ``joint_stops``)."""
        return [self.mech.joint_names[i] for i in np.flatnonzero(self._stop_mask)]

    @property
    def tcp_wrench(self):
        """Return the wrench (N, N m, world axes, at the TCP) that acted over the last period.

        The profile's plus any extra wrench, or with a hand its coupling force (the mean over
        the period's physics steps) with the profile's and the extra moments.
        """
        wrench = self._wrench
        if isinstance(wrench, tuple):           # (the wrench beside the hand, its force)
            direct, force = wrench
            out = np.zeros(6) if direct is None else np.array(direct, dtype=float)
            out[:3] += force
            return out
        return np.zeros(6) if wrench is None else np.array(wrench, dtype=float)

    def tcp_wrench_into(self, out):
        """Write :attr:`tcp_wrench` into ``out`` (6 values; a record's row)."""
        wrench = self._wrench
        if isinstance(wrench, tuple):
            direct, force = wrench
            if direct is None:
                out[:3], out[3:] = force, 0.0
            else:
                out[:] = direct
                out[:3] += force
        elif wrench is None:
            out[:] = 0.0
        else:
            out[:] = wrench

    def actuated_state(self):
        """Return the TRUE (q, qd) of the actuated joints, in command order (rad, rad/s)."""
        x = self.sim.state
        return x[self._act_q], x[self._act_v]    # fancy indexing: copies

    def measured_state(self):
        """Return what the controller reads now: (q_meas, qd_meas), actuated order (rad, rad/s).

        Encoder readings (or the true positions) and the reported velocity (see
        :mod:`~tau_haptics_ros.sim.sensing`), sampled at the start of the current period;
        with the ideal configuration, the true state. The arrays are made anew at each
        sample: keep them, but do not modify them.
        """
        if self._plain:
            return self.actuated_state()
        return self._q_meas, self._qd_meas      # new arrays at every sample

    def tcp_pose(self):
        """TCP pose [px, py, pz, alpha, beta, gamma] (m, rad)."""
        return self.sim.tcp_pose()

    def tcp_velocity(self):
        """TCP position (m) and linear velocity (m/s), world axes."""
        model, data, frame = self.mech.model, self.mech.data, self.mech.tcp_frame
        pin.forwardKinematics(model, data, self.sim.q, self.sim.v)
        position = pin.updateFramePlacement(model, data, frame).translation.copy()
        velocity = pin.getFrameVelocity(model, data, frame,
                                        pin.ReferenceFrame.LOCAL_WORLD_ALIGNED).linear
        return position, np.array(velocity)

    def in_flight(self):
        """Return the commands queued by the delay, the next to act first (N m)."""
        return [] if self._plain else self._delay.pending()

    def advance(self, command, extra_wrench=None, joint_torque=None):
        """Queue ``command`` (N m, actuated order) and advance one period.

        Parameters
        ----------
        command : array_like
            Motor torques; through the delay, saturated at the URDF effort limits (and the
            DAC) before they act.
        extra_wrench : array_like, optional
            A wrench [fx, fy, fz, mx, my, mz] (N, N m, world axes) at the TCP beside the
            profile's, held over the period (at the TCP directly, also with a hand).
        joint_torque : array_like, optional
            Joint-side disturbance torque (N m, actuated order) over the period, not limited.

        Returns
        -------
        numpy.ndarray
            The motor torque that acts over this period (:attr:`applied`).
        """
        if not self._plain:
            return self._advance(command, extra_wrench, joint_torque)
        active = getattr(self.profile, 'active', None)   # a WrenchProfile: None when zero
        wrench = active(self.t) if active is not None else self.profile(self.t)
        if extra_wrench is not None:
            extra = np.asarray(extra_wrench, dtype=float)
            wrench = extra if wrench is None else wrench + extra
        tau = self.sim.advance(command, wrench, self.substeps, joint_torque)
        self._wrench = wrench
        self.applied = tau
        self.steps += 1
        return tau

    # -- the realistic path ----------------------------------------------------------------
    def _sample(self):
        x = self.sim.state[self._act2]          # [q_a; v_a], one gather
        n = len(self.mech.actuated_idx)
        q_act, v_act = x[:n], x[n:]
        counts = None
        if self._encoder is not None:
            counts, q_act = self._encoder.read(q_act)
        self._q_meas = q_act
        self._qd_meas = v_act if self._velocity is None else \
            self._velocity.update(v_act, q_act, counts)

    def _advance(self, command, extra_wrench, joint_torque):
        n = len(self.mech.actuated_idx)
        command = np.asarray(command, dtype=float)
        if command.shape != (n,):
            raise ValueError(f'command: expected {n} torques (N m, actuated order), got shape '
                             f'{command.shape}')
        # the DAC is a function of the command alone: the line holds what the motors will
        # apply (a new array, whatever the caller does to its command later)
        tau = self._delay.push(self._dac(command))
        previous = self.applied if self.steps else tau
        late = 0
        if self._rng is not None:
            late = int(round(self._rng.random() * self.config.jitter * self.substeps))
        sim, sub = self.sim, self.substeps
        if self.hand is None:
            wrench = np.array(self.profile(self.t), dtype=float)
            if extra_wrench is not None:
                wrench += np.asarray(extra_wrench, dtype=float)
            if late:
                sim.advance(previous, wrench, late, joint_torque, saturated=True)
            sim.advance(tau, wrench, sub - late, joint_torque, saturated=True)
            self._wrench = wrench
            return self._finish(tau)
        # the profile pushes the hand; its moments, and any extra wrench, act at the TCP
        active = getattr(self.profile, 'active', None)
        user = active(self.t) if active is not None else \
            np.asarray(self.profile(self.t), dtype=float)
        push = [0.0, 0.0, 0.0] if user is None else user[:3].tolist()
        wrench = None
        if user is not None and any_nonzero(user[3:]):
            wrench = np.concatenate([np.zeros(3), user[3:]])
        if extra_wrench is not None:
            extra = np.asarray(extra_wrench, dtype=float)
            wrench = extra.copy() if wrench is None else wrench + extra
        hand = self.hand
        hand.push = push                        # per physics step: hand.coupling(p, pd, h)
        hand.total = [0.0, 0.0, 0.0]
        if late:
            sim.advance(previous, wrench, late, joint_torque, saturated=True,
                        tcp_force=hand.coupling)
        sim.advance(tau, wrench, sub - late, joint_torque, saturated=True,
                    tcp_force=hand.coupling)
        self._wrench = (wrench, [f / sub for f in hand.total])
        return self._finish(tau)

    def _finish(self, tau):
        self.applied = tau
        self.steps += 1
        self._report()
        self._sample()
        return tau

    def _report(self):
        cfg = self.config
        sim = self.sim
        if cfg.joint_stops and (sim._near or sim._stopped or self._stop_any):
            at = sim.at_stops()
            if at.size or self._stop_any:
                mask = np.zeros(self.mech.nv, dtype=bool)
                mask[at] = True
                self.stop_events += int(np.count_nonzero(mask & ~self._stop_mask))
                self._stop_mask, self._stop_any = mask, bool(at.size)
                self.n_at_stops = int(at.size)
        if cfg.assembly_check and self.steps % cfg.assembly_check_every == 0:
            self.branch = kinematics.assembly_branch(self.mech, self.sim.q)
            if not self.assembly_changed and not np.array_equal(self.branch,
                                                                self.start_branch):
                self.assembly_changed, self.assembly_changed_at = True, self.t
