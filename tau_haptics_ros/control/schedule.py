"""LQR gains scheduled over the workspace: designed once on a grid, interpolated at a pose.

A wall set-point that moves needs gains for the new pose. Designing them (linearise there,
solve the Riccati equation) takes 12-39 ms; a :class:`GainSchedule` holds the gains K of
the LQR designed on the model at every node of a regular grid of TCP poses (the
mechanism's workspace box, ``levels`` per axis) and returns, for a pose inside the box, K
interpolated multilinearly between the 2^6 nodes around it (at a node: that node's design
exactly). The feed-forward is not interpolated: the wall loop computes the torque that holds
the set-point against gravity at the pose itself.

A schedule is kept in a file (.npz) keyed by the SHA-256 of the URDF's text and of the
controller parameters that shape K (:data:`KEY_PARAMS`: the controller, its joints, period,
torque limit, delay and every ``lqr.*`` parameter; not the URDF's path, the file's own path,
the approach speed, time-outs, frames, the workspace narrowing, the wall-loss limits or the
process's scheduling, which leave K as it is): a file made for another mechanism or other
weights is refused, not used, and the message names the parameters that differ.
The LQR of every design is scheduled. The delay-augmented design's K covers the torques in
flight too; with its Kalman estimator the schedule also keeps, per node, the filter gain M
and the ZOH plant (Ad, Bd) the filter predicts with, each interpolated like K (the
estimator's terms depend on the pose as K does). The PIDs are not scheduled: the wall loop
designs them at their set-point (a diagonal pole placement, no Riccati equation).
"""

import hashlib
import json
import pathlib

import numpy as np

from .base import ControllerError

__all__ = ['GainSchedule', 'KEY_PARAMS', 'design_params', 'schedule_key',
           'require_schedulable']


#: The flat parameters that shape the LQR's gain K and its estimator, besides every
#: ``lqr.*`` one.
KEY_PARAMS = ('controller', 'joint_names', 'period', 'torque_limit', 'delay_samples',
              'encoder_resolution')


def design_params(params):
    """Return the parameters of ``params`` that shape K (:data:`KEY_PARAMS`, ``lqr.*``).

    Numbers are compared as floats (a YAML ``100000000`` and a ROS double ``1.0e8`` are one
    design), names as given.
    """
    def canonical(value):
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        if isinstance(value, (list, tuple)):
            return [canonical(v) for v in value]
        return value
    return {k: canonical(params[k]) for k in sorted(params)
            if k in KEY_PARAMS or k.startswith('lqr.')}


def schedule_key(urdf_text, params):
    """Return the SHA-256 (hex) of a URDF's text and a controller's design parameters.

    Only :func:`design_params` enter it: a schedule stays valid when the approach speed,
    a time-out, the frame, the workspace narrowing or the schedule file's path change.
    """
    h = hashlib.sha256()
    h.update(urdf_text.encode())
    h.update(json.dumps(design_params(params), sort_keys=True, default=str).encode())
    return h.hexdigest()


def require_schedulable(params):
    """Refuse parameters whose controller is not the LQR.

    Raises
    ------
    ControllerError
        Not the LQR (the PIDs are designed at their set-point, not scheduled).
    """
    from .config import build_controller
    probe = build_controller(params)
    if probe.kind != 'lqr':
        raise ControllerError(f'gain schedule: only the LQR is scheduled, got controller '
                              f'{probe.kind!r} (the PIDs are designed at their set-point)')


class GainSchedule:
    """LQR gains on a regular grid of TCP poses, interpolated multilinearly.

    Parameters
    ----------
    axes : sequence of 6 arrays
        The grid's levels per pose coordinate [px, py, pz, alpha, beta, gamma] (m, rad),
        each increasing.
    gains : numpy.ndarray
        Shape ``(len(axes[0]), ..., len(axes[5]), n, m)``: K at every node.
    key : str
        :func:`schedule_key` of the mechanism and parameters it was made for.
    design : dict, optional
        Their :func:`design_params`, kept to name what differs when a key does not match.
    terms : dict, optional
        The design's other terms by name, each a matrix at every node like ``gains``
        (:meth:`~.lqr.LqrController.schedule_terms`: the Kalman estimator's ``kalman_gain``,
        ``ad``, ``bd``).
    """

    def __init__(self, axes, gains, key, design=None, terms=None):
        self.axes = [np.asarray(a, dtype=float) for a in axes]
        self.gains = np.asarray(gains, dtype=float)
        self.terms = {name: np.asarray(t, dtype=float) for name, t in (terms or {}).items()}
        shape = tuple(len(a) for a in self.axes)
        for name, table in {'gains': self.gains, **self.terms}.items():
            if len(self.axes) != 6 or table.shape[:6] != shape or table.ndim != 8:
                raise ControllerError(f'gain schedule: {name} of shape {table.shape} do not '
                                      f'fit a grid of {shape} nodes')
        if any(len(a) < 2 or np.any(np.diff(a) <= 0) for a in self.axes):
            raise ControllerError('gain schedule: every axis needs two or more increasing '
                                  'levels')
        self.key = key
        self.design = design      # the design parameters it was built with, if known
        # the 2^6 corners of a cell, as offsets (0 or 1) per axis
        self._corners = np.array(np.meshgrid(*[[0, 1]] * 6, indexing='ij')).reshape(6, -1).T

    @classmethod
    def build(cls, mech, params, levels=3, progress=None):
        """Design the LQR at every node of ``mech``'s workspace grid (``levels`` per axis).

        Raises
        ------
        ControllerError
            The parameters are not the LQR's, or a design fails at a node (the node named).
        """
        from ..linear import linearize
        from .config import build_controller
        require_schedulable(params)
        ws = mech.workspace
        axes = [np.linspace(c - h, c + h, levels) for c, h in zip(ws.centre, ws.limits)]
        tables = None
        nodes = np.stack(np.meshgrid(*axes, indexing='ij'), axis=-1).reshape(-1, 6)
        for i, pose in enumerate(nodes):
            try:
                controller = build_controller(params, linearize(mech, pose))
            except (ControllerError, ValueError) as err:
                raise ControllerError(f'gain schedule: no LQR design at node '
                                      f'{np.round(pose, 6).tolist()}: {err}') from err
            terms = controller.schedule_terms()
            if tables is None:
                tables = {k: np.zeros((len(nodes),) + v.shape) for k, v in terms.items()}
            for k, v in terms.items():
                tables[k][i] = v
            if progress is not None:
                progress(i + 1, len(nodes))
        text = pathlib.Path(mech.source).read_text()
        grid = {k: v.reshape(tuple([levels] * 6) + v.shape[1:]) for k, v in tables.items()}
        gains = grid.pop('gain')
        return cls(axes, gains, schedule_key(text, params), design_params(params), grid)

    @property
    def levels(self):
        """Return the number of levels of the grid per pose coordinate (6 ints)."""
        return [len(a) for a in self.axes]

    @property
    def nodes(self):
        """Return how many LQR designs, one per grid node, the schedule holds."""
        return int(np.prod(self.levels))

    def gain_at(self, pose):
        """Return K interpolated at ``pose`` (6 floats, m and rad) inside the grid's box.

        Raises
        ------
        ValueError
            The pose lies outside the grid (named).
        """
        return self.terms_at(pose)['gain']

    def terms_at(self, pose):
        """Return every term (``gain`` and :attr:`terms`) interpolated at ``pose``, by name.

        What :meth:`~.lqr.LqrController.set_schedule_terms` takes.

        Raises
        ------
        ValueError
            The pose lies outside the grid (named).
        """
        weights, index = self._weights(pose)
        return {name: np.tensordot(weights, table[index], axes=1)
                for name, table in {'gain': self.gains, **self.terms}.items()}

    def _weights(self, pose):
        """Return the 64 corners' multilinear weights at ``pose`` and their grid indices."""
        pose = np.asarray(pose, dtype=float)
        lo = np.array([a[0] for a in self.axes])
        hi = np.array([a[-1] for a in self.axes])
        # the grid's faces are inside: a set-point on them (to rounding) is clipped onto them
        tol = 1e-9
        if pose.shape != (6,) or np.any(pose < lo - tol) or np.any(pose > hi + tol):
            raise ValueError(f'gain schedule: pose {np.round(pose, 6).tolist()} outside the '
                             f'scheduled box {lo.tolist()} .. {hi.tolist()}')
        pose = np.clip(pose, lo, hi)
        # per axis: the cell [a_i, a_i+1] holding the pose and the fraction t along it
        cell = np.empty(6, dtype=int)
        frac = np.empty(6)
        for k, a in enumerate(self.axes):
            i = min(int(np.searchsorted(a, pose[k], side='right')) - 1, len(a) - 2)
            cell[k], frac[k] = i, (pose[k] - a[i]) / (a[i + 1] - a[i])
        # multilinear weights of the 64 corners: prod over axes of t or 1 - t
        weights = np.prod(np.where(self._corners == 1, frac, 1.0 - frac), axis=1)
        return weights, tuple((cell + self._corners).T)

    def save(self, path):
        """Write the schedule to ``path`` (.npz)."""
        design = json.dumps(self.design, sort_keys=True, default=str)
        np.savez_compressed(path, gains=self.gains, key=self.key, design=design,
                            **{f'axis{i}': a for i, a in enumerate(self.axes)},
                            **{f'term_{k}': v for k, v in self.terms.items()})
        return pathlib.Path(path)

    @classmethod
    def load(cls, path, key=None, design=None):
        """Read a schedule; with ``key``, refuse one made for another mechanism or weights.

        ``design`` (the :func:`design_params` ``key`` was computed from) lets the refusal
        name the parameters that differ.

        Raises
        ------
        ControllerError
            The file is not a schedule, or its key is not ``key``.
        """
        try:
            with np.load(path) as data:
                axes = [data[f'axis{i}'] for i in range(6)]
                gains, stored = data['gains'], str(data['key'])
                built = json.loads(str(data['design'])) if 'design' in data.files else None
                terms = {k[len('term_'):]: data[k] for k in data.files
                         if k.startswith('term_')}
        except (OSError, KeyError, ValueError) as err:
            raise ControllerError(f'gain schedule {path}: not readable ({err})') from err
        if key is not None and stored != key:
            raise ControllerError(f'gain schedule {path} was made for another mechanism or '
                                  f'other parameters (key {stored[:12]}..., expected '
                                  f'{key[:12]}...{_differences(built, design)}): build it '
                                  f'again (python -m tau_haptics_ros schedule)')
        return cls(axes, gains, stored, built, terms)


def _differences(built, design):
    """Text naming the design parameters that differ (empty when unknown or the same)."""
    if not built or not design:
        return ''
    names = sorted(k for k in set(built) | set(design) if built.get(k) != design.get(k))
    if not names:
        return '; the same design parameters: the URDF differs'
    return '; ' + ', '.join(f'{k}: {built.get(k)!r} in the file, {design.get(k)!r} here'
                            for k in names)
