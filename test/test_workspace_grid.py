"""The workspace study (``python -m tau_haptics_ros workspace``): Table II at every pose.

A case is ``experiment --pose``'s push and step tests at one pose; its numbers are the
experiment's. The cases run in this process, in local processes or on a Dask cluster
(``LocalCluster``): the same numbers whichever runs them, to the last digits that BLAS's
thread count moves (a Dask worker runs with one OpenBLAS thread, this process with one per
core: 1e-13 apart on an AMD EPYC, bit for bit on the machines before it).
"""

import math

import numpy as np
import pytest

from tau_haptics_ros.control.requirements import step_directions
from tau_haptics_ros.resources import urdf_path
from tau_haptics_ros.sim import scenario
from tau_haptics_ros.studies.grid import LIMITS, pose_case, run_grid, summarize

URDF = str(urdf_path())
OFF = [0.025, 0.0, -0.025, 0.0, 0.17453292519943295, -0.17453292519943295]   # a grid corner


def test_a_case_is_the_experiment_at_the_pose(tau):
    case = pose_case(URDF, 'lqr', OFF)
    record, loop = scenario.run_experiment(tau, 'lqr', pose=np.array(OFF))
    metrics = scenario.record_metrics(record)
    assert case['joint_dev_rad'] == max(metrics['max_dev_rad'])
    assert case['tcp_rot_rad'] == max(metrics['tcp_max_rot_rad'])
    steps, checks = scenario.step_compliance(tau, loop)
    assert case['settling_s'] == max(s['settling_s'] for s in steps)
    # at the corner some steps go down, toward the box, as step_directions has them
    down = [s['step_rad'] < 0 for s in steps]
    assert case['steps_down'] == sum(down) > 0
    assert down == (step_directions(tau, loop.q_full) < 0).tolist()
    assert case['checks'] == {**checks, **metrics['disturbance_checks']}
    assert case['meets_table_ii'] == all(case['checks'].values())
    assert case['ratios']['tcp_rot_rad'] == case['tcp_rot_rad'] / LIMITS['tcp_rot_rad']
    assert case['torque_floor_nm'] == max(scenario.torque_floor(tau, loop.q_full))
    assert case['torque_floor_nm'] <= case['torque_nm'] and not case['physics_limited']


def test_the_policy_is_where_the_lqr_model_comes_from(tau):
    home = tau.tcp_home.tolist()
    assert pose_case(URDF, 'lqr', home, policy='home') == pose_case(URDF, 'lqr', home)
    far_home = pose_case(URDF, 'lqr', OFF, policy='home')
    far_redesign = pose_case(URDF, 'lqr', OFF)
    assert far_home['joint_dev_rad'] != far_redesign['joint_dev_rad']
    # interpolated from the box's 64 corners: near the redesign (3.9 % at worst on the grid)
    far_scheduled = pose_case(URDF, 'lqr', OFF, policy='scheduled')
    assert far_scheduled['joint_dev_rad'] != far_redesign['joint_dev_rad']
    assert abs(far_scheduled['joint_dev_rad'] / far_redesign['joint_dev_rad'] - 1) < 0.05
    with pytest.raises(ValueError, match="policy: 'magic'"):
        pose_case(URDF, 'lqr', home, policy='magic')


def test_a_case_that_cannot_run_is_counted_not_raised():
    case = pose_case(URDF, 'pid', [0.2, 0.0, 0.0, 0.0, 0.0, 0.0])
    assert case['meets_table_ii'] is False and 'outside the workspace' in case['error']
    summary = summarize([case, {**case, 'error': None, 'meets_table_ii': True, 'checks': {},
                                'ratios': {'settling_s': 0.5}, 'settling_s': 0.05,
                                **{k: 0.0 for k in ('joint_dev_rad', 'tcp_dev_mm',
                                                    'tcp_rot_rad', 'overshoot_pct',
                                                    'torque_floor_nm')}}])
    assert summary['errors'] == 1 and summary['meets'] == 1 and summary['physics_limited'] == 0
    assert summary['steps_down'] == 0               # the case that ran has none; the other none
    beyond = {**case, 'error': None, 'checks': {'torque_limit': False}, 'physics_limited': True,
              'ratios': {'torque_nm': 1.0}, 'torque_nm': 2.0,
              **{k: 0.0 for k in ('joint_dev_rad', 'tcp_dev_mm', 'tcp_rot_rad', 'settling_s',
                                  'overshoot_pct')}, 'torque_floor_nm': 2.1}
    beyond = summarize([case, beyond])
    assert beyond['physics_limited'] == 1 and beyond['failures'] == {'torque_limit': 1}
    assert beyond['worst_torque_floor_nm'] == 2.1
    assert summary['meets_table_ii_fraction'] == 0.5
    assert summary['worst']['check'] == 'settling_s' and summary['worst']['value'] == 0.05


@pytest.mark.subprocess
@pytest.mark.timeout(600)
def _differences(a, b, path='', rel=1e-9):
    """Yield where two JSON-like results differ: floats beyond ``rel``, anything else at all."""
    if isinstance(a, dict) and isinstance(b, dict):
        if a.keys() != b.keys():
            yield path, sorted(a), sorted(b)
        for key in a.keys() & b.keys():
            yield from _differences(a[key], b[key], f'{path}.{key}', rel)
    elif isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        if len(a) != len(b):
            yield path, len(a), len(b)
        for i, (x, y) in enumerate(zip(a, b)):
            yield from _differences(x, y, f'{path}[{i}]', rel)
    elif type(a) is float and type(b) is float:
        if not (a == b or math.isclose(a, b, rel_tol=rel, abs_tol=1e-15)):
            yield path, a, b
    elif type(a) is not type(b) or a != b:
        yield path, a, b


def test_local_processes_and_dask_return_the_same_cases(tau):
    from distributed import Client, LocalCluster
    poses = tau.workspace.grid()[[0, 364, 728]]
    inline = run_grid(URDF, ['lqr', 'pid'], poses=poses, workers=1)
    pooled = run_grid(URDF, ['lqr', 'pid'], poses=poses, workers=2)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster, Client(cluster) as client:
        dask = run_grid(URDF, ['lqr', 'pid'], poses=poses, scheduler=client)
    assert dask['runner']['kind'] == 'dask' and dask['runner']['workers'] == 2
    assert pooled['runner'] == {'kind': 'local', 'workers': 2}
    for other in (pooled, dask):
        for key in ('cases', 'controllers'):
            assert not list(_differences(inline[key], other[key])), key
    # the grid's centre is home, where both meet Table II; the corners are measured
    assert inline['cases']['lqr'][1]['meets_table_ii'] and inline['cases']['pid'][1][
        'meets_table_ii']
    assert all(c['error'] is None for cases in inline['cases'].values() for c in cases)
