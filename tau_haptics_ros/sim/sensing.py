# What the controller reads, and how its torque reaches the joints, on a real device.
#
# Encoder of actuated joint i (counts per motor revolution N, transmission reduction r_i),
# one count Delta_i = 2 pi / (N r_i) rad at the joint; q_ref = the home configuration (where
# the incremental encoders are zeroed), offset e in [0, 1) a fraction of a count:
#
#     n_i = floor((q_i - q_ref,i) / Delta_i - e + 1/2)        (the count, an integer)
#     q_meas,i = q_ref,i + (n_i + e) Delta_i                  (the reading)
#
# so a reading is q_ref + e Delta plus a whole number of counts, the nearest such level to the
# truth: |q_meas - q| <= Delta / 2. With e = 0 home reads exactly home; with e = 1/2 home lies
# on a count edge, half-way between two readings (the default: a set-point between counts).
#
# Reported velocity: 'exact' (the true qd) or 'backward_difference' of the counts,
#
#     qd_meas,k = (n_k - n_{k-1}) Delta / T                   (0 at the first sample)
#
# optionally low-pass filtered, y_k = y_{k-1} + a (u_k - y_{k-1}), a = 1 - exp(-2 pi f_c T),
# y_0 = u_0.
#
# Delay of d whole periods: the torque computed from the sample at step k acts over
# [k + d, k + d + 1) T; the d periods before the first command act with the first command
# (the line holds the DAC's output: saturation and quantization depend on the command only).
# Jitter j: each new torque starts late by u j T (u uniform in [0, 1), seeded), rounded to
# whole physics steps; the previous torque acts until then.
#
# DAC of b bits over +-L (L the joint's URDF effort limit): after saturation at +-L the torque
# is the code c = clip(round(tau / s), -2^(b-1), 2^(b-1) - 1) times the step s = 2 L / 2^b.
"""Device configuration (sensing and actuation effects, the user's hand) and its presets.

:class:`DeviceConfig` lists every effect the virtual prototype can simulate, each a field
with a documented default; :data:`PRESETS` names two: ``ideal`` (the paper's world, the
defaults, bit for bit the device as it was) and ``realistic`` (TAU as it will run).
:func:`device_config` builds one from a preset name and overrides, refusing bad values.
The classes below implement the header's equations; :class:`~.device.VirtualDevice` uses
them.
"""

from collections import deque
from dataclasses import dataclass, fields, replace
import math
from typing import Optional

import numpy as np

from .. import native
from .hand import HandModel

# the encoders' and the DAC's arithmetic in C++ (_laws.cpp), where built; else numpy's
_native_dac, _native_encode = native.law('dac'), native.law('encode')

__all__ = ['DeviceConfig', 'DeviceConfigError', 'PRESETS', 'VELOCITY_MODES', 'device_config',
           'Encoder', 'VelocitySensor', 'DelayLine', 'TorqueDac']

#: Accepted values of :attr:`DeviceConfig.velocity`.
VELOCITY_MODES = ('exact', 'backward_difference')


class DeviceConfigError(ValueError):
    """A device configuration value that cannot be used (the message names it)."""


def _is_int(value):
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


def _is_real(value):
    return isinstance(value, (int, float, np.integer, np.floating)) and \
        not isinstance(value, bool) and math.isfinite(value)


@dataclass(frozen=True)
class DeviceConfig:
    """The effects the virtual prototype simulates; the defaults are the ideal device.

    Attributes
    ----------
    encoder_counts_per_rev : int or None
        Encoder counts per motor revolution; the actuated joints read in counts of
        ``2 pi / (counts * reduction)`` rad (the URDF transmission's reduction; TAU:
        4096 x 80, 1.917e-5 rad). None (default): exact positions.
    encoder_offset : float
        Where the reading levels lie, as a fraction e of a count in [0, 1): levels at
        ``q_home + (n + e) Delta`` (see the module's header). Default 0.5: home, the paper's
        set-point, half-way between two readings.
    velocity : {'exact', 'backward_difference'}
        Reported velocity: the true one (default), or the difference of the last two counts
        divided by the period (what a motor driver reports).
    velocity_filter_hz : float or None
        Cut-off (Hz) of a first-order low-pass filter on the reported velocity; None
        (default): unfiltered.
    delay_samples : int
        Whole control periods d >= 0 between a measurement and the torque computed from it
        taking effect (computation plus transport). Default 0: the torque computed at step k
        acts over [k, k+1).
    jitter : float
        Largest random late start of each new torque, as a fraction of the period in
        [0, 1]; needs ``physics_substeps`` > 1 (the start is a whole physics step). Default 0.
    seed : int
        Seed of the jitter's random generator. Default 0.
    coulomb_friction : bool
        Simulate the URDF's ``<dynamics friction=...>`` (N m) as Coulomb friction with
        stiction, per physics step (viscous ``damping`` is always simulated; TAU: 0.05 N m on
        each motor joint). The friction force is the one that stops the joint within the
        step, clipped at the level (see ``dynamics.py``): below its level a torque moves a
        joint by a creep only (TAU held at 0.8 of the level: ~1e-19 rad in 1 s; the tests
        allow 1e-12 rad), above it the joint moves as with the torque less the level.
        Default False.
    physics_substeps : int or None
        Physics (RK4) steps per control period, the torque held over the period; None
        (default): the device's ``substeps`` argument.
    torque_bits : int or None
        DAC resolution: the applied torque is quantized to ``2 L / 2**bits`` steps over
        +-L, L the joint's URDF effort limit, after saturation at +-L (12 bits over
        +-2 N m: 4/4096 N m). None (default): exact torques (saturated at +-L).
    passive_armature : float
        Inertia (kg m^2, or kg for a prismatic joint) added to every passive joint, as
        bearing and link inertia the URDF leaves out; >= 0. TAU's URDF models chain 1's ball
        joint as three revolute joints with massless links between them: at its gimbal lock
        (the middle joint at +-pi/2, where a 30-40 N breakthrough throws it) the mass matrix
        is singular and the simulation diverges; 1e-6 kg m^2 (1-2 % of a TAU link's inertia
        about a transverse axis, 6e-5 to 1.2e-4 kg m^2) keeps it regular. Default 0 (the
        URDF's inertias).
    joint_stops : bool
        Stop every joint (actuated and passive) at its URDF position limits instead of
        letting it pass: an inelastic unilateral constraint solved with the closures'
        dynamics (an impulse at impact, then the force that keeps the joint at its limit;
        see ``dynamics.py``). Pushed into its stop at 0.3 N m, a TAU motor passes it by
        ~4e-10 rad and a passive elbow by ~2e-7 rad; at an impact the velocity is cut so that
        the joint ends the step at its limit (measured: below 0.6 mrad past it for impacts
        at up to ~120 rad/s, in a 30-40 N breakthrough). Default False.
    assembly_check : bool
        Check, every ``assembly_check_every`` periods, whether the configuration is still on
        the assembly branch it started on (see ``kinematics.assembly_branch``). Default
        False.
    assembly_check_every : int
        Periods between two assembly checks (>= 1). Default 50 (at 1 kHz a 50 ms latency,
        and 1/50 of the check's cost, some ten RK4 stages, per period; the wall
        controller checks the measured state on its own).
    hand : HandModel or None
        The user's hand on the handle (mass-spring-damper, see ``sim/hand.py``): the device's
        wrench profile pushes the hand, and the hand's coupling force acts at the TCP. None
        (default): the profile's wrench acts at the TCP directly (an ideal force source).
    """

    encoder_counts_per_rev: Optional[int] = None
    encoder_offset: float = 0.5
    velocity: str = 'exact'
    velocity_filter_hz: Optional[float] = None
    delay_samples: int = 0
    jitter: float = 0.0
    seed: int = 0
    coulomb_friction: bool = False
    physics_substeps: Optional[int] = None
    torque_bits: Optional[int] = None
    passive_armature: float = 0.0
    joint_stops: bool = False
    assembly_check: bool = False
    assembly_check_every: int = 50
    hand: Optional[HandModel] = None

    def __post_init__(self):
        def bad(name, expected):
            return DeviceConfigError(f'device config {name}: expected {expected}, got '
                                     f'{getattr(self, name)!r}')
        counts = self.encoder_counts_per_rev
        if counts is not None and not (_is_int(counts) and counts >= 1):
            raise bad('encoder_counts_per_rev', 'None or an integer >= 1 (counts per motor '
                                                'revolution)')
        if not (_is_real(self.encoder_offset) and 0.0 <= self.encoder_offset < 1.0):
            raise bad('encoder_offset', 'a fraction of a count in [0, 1)')
        if self.velocity not in VELOCITY_MODES:
            raise bad('velocity', ' or '.join(repr(m) for m in VELOCITY_MODES))
        cut = self.velocity_filter_hz
        if cut is not None and not (_is_real(cut) and cut > 0):
            raise bad('velocity_filter_hz', 'None or a positive cut-off frequency in Hz')
        if not (_is_int(self.delay_samples) and self.delay_samples >= 0):
            raise bad('delay_samples', 'an integer >= 0 (control periods)')
        if not (_is_real(self.jitter) and 0.0 <= self.jitter <= 1.0):
            raise bad('jitter', 'a fraction of the period in [0, 1]')
        if not _is_int(self.seed):
            raise bad('seed', 'an integer')
        for name in ('coulomb_friction', 'joint_stops', 'assembly_check'):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise bad(name, 'True or False')
        sub = self.physics_substeps
        if sub is not None and not (_is_int(sub) and sub >= 1):
            raise bad('physics_substeps', 'None or an integer >= 1 (RK4 steps per period)')
        bits = self.torque_bits
        if bits is not None and not (_is_int(bits) and 2 <= bits <= 32):
            raise bad('torque_bits', 'None or an integer from 2 to 32 (DAC bits)')
        if not (_is_real(self.passive_armature) and self.passive_armature >= 0):
            raise bad('passive_armature', 'a finite inertia >= 0 in kg m^2')
        if not (_is_int(self.assembly_check_every) and self.assembly_check_every >= 1):
            raise bad('assembly_check_every', 'an integer >= 1 (control periods)')
        if self.hand is not None and not isinstance(self.hand, HandModel):
            raise bad('hand', 'None or a HandModel (or, through device_config, a dict of '
                              'its mass, stiffness, damping)')

    @property
    def is_ideal(self):
        """Return True if no effect is on (the device behaves as the ideal one)."""
        return (self.encoder_counts_per_rev is None and self.velocity == 'exact'
                and self.velocity_filter_hz is None and self.delay_samples == 0
                and self.jitter == 0 and not self.coulomb_friction
                and self.torque_bits is None and not self.joint_stops
                and self.passive_armature == 0
                and not self.assembly_check and self.hand is None)


#: The two named configurations: ``ideal`` (every effect off: the paper's numbers) and
#: ``realistic`` (TAU as it will run: 4096-count encoders on the motors, the driver's
#: backward-difference velocity, one period of delay, 0.05 N m of Coulomb friction on the
#: motors from the URDF, a 12-bit torque DAC over +-2 N m, 1e-6 kg m^2 of bearing inertia on
#: the passive joints, joint stops, assembly detection, and the user's hand, 0.3 kg / 500 N/m /
#: 5 N s/m).
PRESETS = {
    'ideal': DeviceConfig(),
    'realistic': DeviceConfig(
        encoder_counts_per_rev=4096, encoder_offset=0.5, velocity='backward_difference',
        velocity_filter_hz=None, delay_samples=1, jitter=0.0, coulomb_friction=True,
        torque_bits=12, passive_armature=1e-6, joint_stops=True, assembly_check=True,
        hand=HandModel(mass=0.3, stiffness=500.0, damping=5.0)),
}


def device_config(name_or_config=None, **overrides):
    """Return a DeviceConfig: a preset by name (or a config), with fields overridden.

    Parameters
    ----------
    name_or_config : str or DeviceConfig or None
        ``'ideal'``, ``'realistic'``, a DeviceConfig, or None (``'ideal'``).
    **overrides
        DeviceConfig fields to replace; ``hand`` also takes a dict of HandModel's fields.

    Raises
    ------
    DeviceConfigError
        (a ValueError) An unknown preset or field, or a bad value; the message names it and
        says what is expected.
    """
    if name_or_config is None:
        base = PRESETS['ideal']
    elif isinstance(name_or_config, DeviceConfig):
        base = name_or_config
    elif isinstance(name_or_config, str):
        if name_or_config not in PRESETS:
            raise DeviceConfigError(
                f'device preset {name_or_config!r}: unknown, expected one of '
                f'{", ".join(repr(k) for k in PRESETS)}')
        base = PRESETS[name_or_config]
    else:
        raise DeviceConfigError(f'device config: expected a preset name '
                                f'({", ".join(repr(k) for k in PRESETS)}), a DeviceConfig or '
                                f'None, got {name_or_config!r}')
    names = [f.name for f in fields(DeviceConfig)]
    unknown = sorted(set(overrides) - set(names))
    if unknown:
        raise DeviceConfigError(f'device config: unknown field(s) {", ".join(unknown)}; '
                                f'expected some of {", ".join(names)}')
    hand = overrides.get('hand')
    if isinstance(hand, dict):
        unknown = sorted(set(hand) - {f.name for f in fields(HandModel)})
        if unknown:
            raise DeviceConfigError(f'device config hand: unknown field(s) '
                                    f'{", ".join(unknown)}; expected some of mass, '
                                    f'stiffness, damping')
        try:
            overrides['hand'] = HandModel(**hand)
        except ValueError as err:         # HandModel's own checks name the value
            raise DeviceConfigError(f'device config {err}') from err
    return replace(base, **overrides) if overrides else base


class Encoder:
    """Quantization of the actuated joints' positions (module header's equations).

    Parameters
    ----------
    resolution : array_like
        One count Delta per actuated joint (rad or m at the joint).
    reference : array_like
        q_ref per actuated joint (rad or m): where the count is 0 (home).
    offset : float
        e, fraction of a count in [0, 1).
    """

    def __init__(self, resolution, reference, offset):
        self.resolution = np.asarray(resolution, dtype=float)
        self.reference = np.asarray(reference, dtype=float)
        self.offset = float(offset)
        self._inv = 1.0 / self.resolution
        self._shift = 0.5 - self.offset - self.reference * self._inv
        self._level0 = self.reference + self.offset * self.resolution

    def counts(self, q):
        """Return the counts n of actuated positions ``q`` (whole numbers, as floats).

        ``floor(q / Delta + 1/2 - e - q_ref / Delta)``: the header's formula, with the
        constant terms summed once (the count can differ from the header's order of
        operations only within a rounding error of a count edge).
        """
        return np.floor(np.asarray(q, float) * self._inv + self._shift)

    def reading(self, counts):
        """Return the position the counts stand for, q_ref + (n + e) Delta (rad, m)."""
        return self._level0 + counts * self.resolution

    def read(self, q):
        """Return (counts, reading) of actuated positions ``q`` (rad, m): the two above.

        In one C++ call where ``_laws`` is built and ``q`` is a float64 vector (the same
        arithmetic: test_native_laws), else by :meth:`counts` and :meth:`reading`.
        """
        if _native_encode is not None:
            try:
                return _native_encode(q, self._inv, self._shift, self._level0,
                                      self.resolution)
            except ValueError:           # not an array it takes as it is
                pass
        counts = self.counts(q)
        return counts, self.reading(counts)


class VelocitySensor:
    """The reported velocity: exact or backward difference of counts, optionally filtered.

    Parameters
    ----------
    mode : {'exact', 'backward_difference'}
    period : float
        Control period T (s).
    resolution : array_like
        One count per actuated joint (rad or m); used by 'backward_difference'.
    cutoff_hz : float or None
        First-order low-pass cut-off (Hz), or None.
    """

    def __init__(self, mode, period, resolution, cutoff_hz=None):
        self.mode = mode
        self.period = float(period)
        self._scale = np.asarray(resolution, dtype=float) / self.period
        self._alpha = None if cutoff_hz is None else \
            1.0 - math.exp(-2.0 * math.pi * float(cutoff_hz) * self.period)
        self._last_counts = None
        self._filtered = None

    def update(self, v_true, position, counts=None):
        """Return the velocity reported at this sample (one call per sample, in order).

        Parameters
        ----------
        v_true : numpy.ndarray
            The true velocity (used by 'exact').
        position : numpy.ndarray
            The position reading (used by 'backward_difference' without an encoder).
        counts : numpy.ndarray, optional
            The encoder counts, whole numbers (used by 'backward_difference':
            (n_k - n_{k-1}) Delta / T).
        """
        if self.mode == 'exact':
            raw = np.array(v_true, dtype=float)
        else:
            now = counts if counts is not None else np.array(position, dtype=float)
            previous = now if self._last_counts is None else self._last_counts
            raw = (now - previous) * (self._scale if counts is not None else 1 / self.period)
            self._last_counts = now
        if self._alpha is None:
            return raw
        if self._filtered is None:
            self._filtered = raw
        else:
            self._filtered = self._filtered + self._alpha * (raw - self._filtered)
        return self._filtered.copy()


class DelayLine:
    """Whole-period delay of the torque command, filled with the first command."""

    def __init__(self, samples):
        self.samples = int(samples)
        self._queue = deque()

    def push(self, command):
        """Queue ``command``; return the one that acts in this period.

        The command is kept as it is: pass a new array.
        """
        if self.samples == 0:
            return command
        if not self._queue:
            self._queue.extend([command] * self.samples)
        self._queue.append(command)
        return self._queue.popleft()

    def pending(self):
        """Return the commands in flight, oldest first (the next to act first)."""
        return list(self._queue)


class TorqueDac:
    """Saturation at +-L and quantization to ``bits`` (module header's equations).

    Parameters
    ----------
    limits : array_like
        L per actuated joint (N m), finite.
    bits : int or None
        DAC bits; None: saturation only.
    """

    def __init__(self, limits, bits):
        self.limits = np.asarray(limits, dtype=float)
        self.bits = bits
        if bits is not None:
            if not np.all(np.isfinite(self.limits)) or np.any(self.limits <= 0):
                raise DeviceConfigError(
                    f'device config torque_bits: a DAC needs a finite torque range, but the '
                    f'effort limits are {self.limits.tolist()} N m (set <limit effort=...> on '
                    f'every actuated joint)')
            self.step = 2.0 * self.limits / 2.0 ** bits
            self._inv_step = 1.0 / self.step
            self._lo, self._hi = -2.0 ** (bits - 1), 2.0 ** (bits - 1) - 1.0
        else:
            self.step = None
        self._low = -self.limits

    def __call__(self, tau):
        """Return the torque the motors apply for ``tau`` (N m), a new array."""
        tau = np.asarray(tau, dtype=float)
        if self.step is None:
            return np.minimum(np.maximum(tau, self._low), self.limits)
        if _native_dac is not None:      # one C++ call, the same arithmetic (test_native_laws)
            try:
                return _native_dac(tau, self._inv_step, self._lo, self._hi, self.step)
            except ValueError:           # not an array it takes as it is
                pass
        # +-L is +-2^(b-1) codes: saturating the code is saturating the torque (+L itself
        # maps to the largest code, one step below)
        code = np.minimum(np.maximum(np.rint(tau * self._inv_step), self._lo), self._hi)
        return code * self.step
