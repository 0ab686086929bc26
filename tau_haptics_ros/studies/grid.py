"""The wall over the whole workspace: Table II at every pose of the grid, for both controllers.

At each pose of the mechanism's grid (:func:`~tau_haptics_ros.kinematics.workspace_poses`:
3 levels per axis, 729 poses for TAU; a mechanism of lower mobility, 3 levels on each
coordinate it sets) the wall is put at the pose with the device at rest there, the paper's push
is run through the wall loop (:func:`~tau_haptics_ros.sim.scenario.run_experiment`) and the
0.01 rad step of each joint is run from rest at the pose, toward the box (up, or down
where up would leave it more: :func:`~tau_haptics_ros.control.requirements.step_directions`;
:func:`~tau_haptics_ros.sim.scenario.step_compliance`): the same as
``experiment --pose``. A *policy* says where the LQR's model comes from:

- ``redesign``: linearised at the pose (what the linearizer serves for a set-point there);
- ``home``: the model of home at every pose (the first release's single operating point);
- ``scheduled``: no model at the pose: K interpolated from a
  :class:`~tau_haptics_ros.control.schedule.GainSchedule` designed at the
  ``SCHEDULE_LEVELS``-per-axis nodes of the box (2: its 64 corners, so every other pose of
  the 3-level grid is interpolated), built once per process.

The PIDs are always designed on the model at their set-point, as the wall loop does.

The cases run in local processes (``workers``, default every core) or on a Dask cluster
(``scheduler``, an address of a running ``distributed`` scheduler): each case is a pure
function of its arguments (the URDF's path, the controller, the pose, the sensing, the
policy and the parameter file), so every runner returns the same numbers.
"""

import functools
import os
import sys
import time

import numpy as np

from .. import kinematics
from ..control.requirements import TABLE_II

__all__ = ['POLICIES', 'LIMITS', 'pose_case', 'run_grid', 'summarize']

#: Where the LQR's gains come from (see the module text).
POLICIES = ('redesign', 'home', 'scheduled')
#: Nodes per axis of the ``scheduled`` policy's gain schedule.
SCHEDULE_LEVELS = 2
#: Each Table II quantity of a case and its limit: a case's ``ratios`` are value / limit.
LIMITS = {'overshoot_pct': TABLE_II['overshoot_pct'], 'rise_s': TABLE_II['rise_s'],
          'settling_s': TABLE_II['settling_s'],
          'joint_dev_rad': TABLE_II['joint_deviation_rad'],
          'tcp_dev_mm': 1e3 * TABLE_II['tcp_position_m'],
          'tcp_rot_rad': TABLE_II['tcp_orientation_rad'],
          'torque_nm': 2.0}


@functools.lru_cache(maxsize=4)
def _mechanism(urdf):
    from ..mechanism import Mechanism
    return Mechanism.from_urdf(urdf)


@functools.lru_cache(maxsize=4)
def _schedule(urdf, sensing, params):
    from ..control.schedule import GainSchedule
    from ..sim import scenario
    mech = _mechanism(urdf)
    return GainSchedule.build(mech, scenario.params_for(mech, 'lqr', sensing, params),
                              levels=SCHEDULE_LEVELS)


@functools.lru_cache(maxsize=4)
def _home_model(urdf):
    from ..linear import linearize
    return linearize(_mechanism(urdf))


def pose_case(urdf, kind, pose, sensing='ideal', policy='redesign', params=None):
    """Run Table II's tests for one controller with the wall at one pose; return the numbers.

    Parameters
    ----------
    urdf : str
        The mechanism's URDF (loaded once per process).
    kind : {'lqr', 'pid'}
    pose : sequence of 6 floats
        The wall's TCP pose (m, rad), in the mechanism's workspace.
    sensing : {'ideal', 'realistic'}
    policy : {'redesign', 'home', 'scheduled'}
    params : str, optional
        A parameter file (default :func:`~tau_haptics_ros.sim.scenario.params_for`).

    Returns
    -------
    dict
        ``pose``, ``kind``, ``meets_table_ii``, ``checks`` (per Table II check), the worst
        joint's ``overshoot_pct``, ``rise_s``, ``settling_s``, ``joint_dev_rad``, the worst
        axis' ``tcp_dev_mm`` and ``tcp_rot_rad``, ``torque_nm``, ``ratios`` (each / its
        limit), ``faults`` (count), ``steps_down`` (the joints whose step goes down, toward
        the box: :func:`~tau_haptics_ros.control.requirements.step_directions`),
        ``torque_floor_nm`` (the largest torque any controller
        that holds the TCP still through the push needs there:
        :func:`~tau_haptics_ros.sim.scenario.torque_floor`), ``physics_limited`` (the
        torque limit failed and that floor is at or above it: no controller meets it), and
        ``error`` (None, or why the case could not run: an unreachable pose, a design
        refused).
    """
    from ..sim import scenario
    if policy not in POLICIES:
        raise ValueError(f'policy: {policy!r}, expected one of {POLICIES}')
    mech = _mechanism(urdf)
    out = {'pose': [float(v) for v in pose], 'kind': kind, 'error': None}
    try:
        model = _home_model(urdf) if kind == 'lqr' and policy == 'home' else None
        schedule = _schedule(urdf, sensing, params) if kind == 'lqr' and \
            policy == 'scheduled' else None
        record, loop = scenario.run_experiment(
            mech, kind, params=scenario.params_for(mech, kind, sensing, params), model=model,
            sensing=sensing, pose=np.asarray(pose, float), schedule=schedule)
        steps, step_checks = scenario.step_compliance(mech, loop, sensing)
    except (ValueError, np.linalg.LinAlgError) as err:    # ControllerError, KinematicsError
        out.update({'meets_table_ii': False, 'checks': {}, 'ratios': {}, 'faults': 0,
                    'error': f'{type(err).__name__}: {err}'})
        return out
    metrics = scenario.record_metrics(record)
    values = {'overshoot_pct': max(s['overshoot_pct'] for s in steps),
              'rise_s': max(s['rise_s'] for s in steps),
              'settling_s': max(s['settling_s'] for s in steps),
              'joint_dev_rad': float(max(metrics['max_dev_rad'])),
              'tcp_dev_mm': float(max(metrics['tcp_max_dev_mm'])),
              'tcp_rot_rad': float(max(metrics['tcp_max_rot_rad'])),
              'torque_nm': float(max(metrics['max_torque_nm']))}
    checks = {**step_checks, **metrics['disturbance_checks']}
    floor = float(scenario.torque_floor(mech, loop.q_full, sensing=sensing).max())
    out.update(values)
    out['steps_down'] = sum(s['step_rad'] < 0 for s in steps)
    out['torque_floor_nm'] = floor
    out['physics_limited'] = bool(not checks['torque_limit'] and
                                  floor >= float(loop.controller.torque_limits.min()))
    out.update({'checks': checks, 'meets_table_ii': bool(all(checks.values())),
                'ratios': {k: float(v) / LIMITS[k] for k, v in values.items()},
                'faults': len(loop.faults)})
    return out


def _case(args):
    return pose_case(*args)


def summarize(cases):
    """Per-controller summary of a grid's cases (the JSON ``workspace`` prints).

    Returns ``{'meets_table_ii_fraction', 'meets', 'failures' (per check: count),
    'physics_limited' (cases whose torque limit no controller can meet: see
    :func:`pose_case`), 'errors', 'steps_down' (of the cases' steps, those toward the box
    that go down), 'worst' ({pose, check, value, limit}: the largest value /
    limit of any case),
    'worst_joint_dev_rad', 'worst_tcp_dev_mm', 'worst_tcp_rot_rad', 'worst_settling_s',
    'worst_overshoot_pct', 'worst_torque_floor_nm'}``.
    """
    met = sum(c['meets_table_ii'] for c in cases)
    failures = {}
    for c in cases:
        for name, ok in c['checks'].items():
            if not ok:
                failures[name] = failures.get(name, 0) + 1
    ran = [c for c in cases if c['error'] is None]
    worst = None
    for c in ran:
        name, ratio = max(c['ratios'].items(), key=lambda item: item[1])
        if worst is None or ratio > worst[0]:
            worst = (ratio, c, name)
    out = {'meets_table_ii_fraction': met / len(cases) if cases else None, 'meets': met,
           'failures': failures,
           'physics_limited': sum(bool(c.get('physics_limited')) for c in cases),
           'errors': len(cases) - len(ran),
           'steps_down': sum(c.get('steps_down', 0) for c in ran),
           'worst': None if worst is None else {
               'pose': worst[1]['pose'], 'check': worst[2],
               'value': worst[1][worst[2]], 'limit': LIMITS[worst[2]]}}
    for key in ('joint_dev_rad', 'tcp_dev_mm', 'tcp_rot_rad', 'settling_s', 'overshoot_pct',
                'torque_floor_nm'):
        out[f'worst_{key}'] = max((c[key] for c in ran), default=None)
    return out


def _progress_bar(done, total, start, stream=sys.stderr):
    width = 30
    filled = int(width * done / total) if total else width
    rate = done / max(time.monotonic() - start, 1e-9)
    left = (total - done) / rate if rate > 0 else float('inf')
    stream.write(f"\r  [{'#' * filled}{'.' * (width - filled)}] {done}/{total} cases, "
                 f"{left:5.0f} s left ")
    if done == total:
        stream.write('\n')
    stream.flush()


def run_grid(urdf, kinds=('lqr', 'pid'), sensing='ideal', policy='redesign', workers=None,
             scheduler=None, poses=None, params=None, progress=False):
    """Run :func:`pose_case` at every pose for each controller; return cases and summary.

    Parameters
    ----------
    urdf : str
    kinds, sensing, policy, params
        As :func:`pose_case` (``params`` is one controller's file: one kind only).
    workers : int, optional
        Local processes (default every core; 1 runs in this process).
    scheduler : str, optional
        Address of a Dask ``distributed`` scheduler (``tcp://host:8786``) or a
        ``distributed.Client``: the cases run there instead.
    poses : array_like, optional
        (n, 6) poses (default the mechanism's grid).
    progress : bool
        A progress bar on stderr.

    Returns
    -------
    dict
        ``urdf``, ``sensing``, ``policy``, ``poses`` (count), ``runner``, ``wall_time_s``,
        ``controllers`` ({kind: :func:`summarize`'s}) and ``cases`` ({kind: [case per
        pose, in the grid's order]}).
    """
    kinds = list(kinds)
    if params is not None and len(kinds) != 1:
        raise ValueError(f"a parameter file is one controller's: choose one of {kinds}")
    if policy not in POLICIES:
        raise ValueError(f'policy: {policy!r}, expected one of {POLICIES}')
    urdf = str(urdf)
    poses = kinematics.workspace_poses(_mechanism(urdf)) if poses is None else \
        np.asarray(poses, float)
    tasks = [(urdf, kind, tuple(float(v) for v in pose), sensing, policy, params)
             for kind in kinds for pose in poses]
    start = time.monotonic()
    tick = (lambda done: _progress_bar(done, len(tasks), start)) if progress else \
        (lambda done: None)
    if scheduler is not None:
        results, runner = _run_dask(tasks, scheduler, tick)
    else:
        workers = os.cpu_count() if workers is None else int(workers)
        results, runner = _run_local(tasks, max(1, workers), tick)
    cases = {kind: results[i * len(poses):(i + 1) * len(poses)] for i, kind in enumerate(kinds)}
    return {'urdf': urdf, 'sensing': sensing, 'policy': policy, 'poses': len(poses),
            'runner': runner, 'wall_time_s': time.monotonic() - start,
            'controllers': {kind: summarize(cases[kind]) for kind in kinds},
            'cases': cases}


def _run_local(tasks, workers, tick):
    if workers == 1:
        out = []
        for task in tasks:
            out.append(_case(task))
            tick(len(out))
        return out, {'kind': 'local', 'workers': 1}
    from concurrent.futures import ProcessPoolExecutor
    out = []
    with ProcessPoolExecutor(max_workers=workers) as pool:
        for result in pool.map(_case, tasks, chunksize=4):
            out.append(result)
            tick(len(out))
    return out, {'kind': 'local', 'workers': workers}


def _run_dask(tasks, scheduler, tick):
    from distributed import Client, as_completed
    client = scheduler if isinstance(scheduler, Client) else Client(scheduler)
    try:
        futures = client.map(_case, tasks, pure=False)
        index = {f.key: i for i, f in enumerate(futures)}
        out = [None] * len(tasks)
        for done, future in enumerate(as_completed(futures), start=1):
            out[index[future.key]] = future.result()
            tick(done)
        workers = len(client.scheduler_info().get('workers', {}))
        return out, {'kind': 'dask', 'scheduler': client.scheduler.address,
                     'workers': workers}
    finally:
        if client is not scheduler:
            client.close()
