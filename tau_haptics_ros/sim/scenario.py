"""The paper's experiment (Section V): a stiff wall at the TCP's home, pushed with 5 N.

The TCP starts at the origin, at rest, in contact with the wall; a force along z steps from 0
to 5 N at 0.05 s, stays 0.25 s and returns to 0; 0.6 s are simulated. The wall controller is
the same :class:`~tau_haptics_ros.control.loop.WallLoop` that runs in the ``wall_controller``
node, the device the same :class:`~tau_haptics_ros.sim.device.VirtualDevice` that runs in
``tau_sim``, so offline and ROS runs compute the same thing. Metrics are computed from a
record (arrays of samples), however it was obtained: offline here, or read from a bag.
"""

import numpy as np

from ..control.config import load_params
from ..control.loop import WallLoop
from ..control.requirements import (PUSH_END, PUSH_N, PUSH_START, PUSH_STOP,
                                    disturbance_metrics, step_checks, step_tests)
from ..linear import linearize
from ..resources import config_path
from .closed_loop import run_device
from .device import SUBSTEPS, VirtualDevice, WrenchProfile

__all__ = ['PAPER_TABLE_III', 'PUSH', 'paper_profile', 'paper_setup', 'run_experiment',
           'record_metrics',
           'step_compliance', 'table_iii', 'format_table_iii', 'HOME_POSE']

#: The paper's disturbance: 5 N along z at the TCP from 0.05 s to 0.30 s; 0.6 s simulated.
PUSH = {'force_n': PUSH_N, 'start_s': PUSH_START, 'stop_s': PUSH_STOP, 'duration_s': PUSH_END,
        'axis': 2}
HOME_POSE = np.zeros(6)

#: Table III of the paper: per joint, max deviation (1e-5 rad) and max torque (N m).
PAPER_TABLE_III = {
    'mimo_dev_1e5_rad': [26.93, 7.92, 27.02, 8.46, 2.15, 11.33],
    'siso_dev_1e5_rad': [34.63, 17.70, 34.89, 16.65, 3.98, 9.86],
    'mimo_torque_nm': [0.77, 0.35, 0.77, 0.12, 0.02, 1.05],
    'siso_torque_nm': [0.81, 0.39, 0.79, 0.15, 0.09, 1.23],
}


def paper_profile(push=None):
    """Return the WrenchProfile of the paper's push (or of another dict like PUSH)."""
    p = PUSH if push is None else push
    return WrenchProfile.step(p['force_n'], p['start_s'], p['stop_s'], p['axis'])


def paper_setup(mech, kind, params=None, model=None, push=None, substeps=SUBSTEPS):
    """Return the experiment's wall loop, holding home, and its device with the push.

    Arguments as :func:`run_experiment`; nothing has run yet.
    """
    params = load_params(config_path(f'{kind}.yaml')) if params is None else params
    loop = WallLoop(mech, params)
    if kind == 'lqr':
        loop.set_model(linearize(mech) if model is None else model)
    loop.set_target_pose(HOME_POSE)
    return loop, VirtualDevice(mech, loop.controller.period, substeps,
                               profile=paper_profile(push))


def run_experiment(mech, kind, params=None, model=None, push=None, substeps=SUBSTEPS):
    """Run the paper's experiment offline for one controller; return its record.

    Parameters
    ----------
    kind : {'lqr', 'pid'}
    params : dict, optional
        Flat controller parameters (default: the installed ``config/<kind>.yaml``).
    model : LinearModel, optional
        The LQR's design model (default: linearised at home, as the linearizer serves it).
    """
    loop, device = paper_setup(mech, kind, params, model, push, substeps)
    record = run_device(device, loop.command, (PUSH if push is None else push)['duration_s'])
    record['setpoint'] = loop.setpoint.copy()
    record['joint_names'] = list(loop.controller.joint_names)
    return record, loop


def record_metrics(record, force=PUSH['force_n'], axis=PUSH['axis'], torque_limit=2.0):
    """Table III and Table II (disturbance part) numbers of a record (offline or a bag's)."""
    return disturbance_metrics(record, force, axis, torque_limit)


def step_compliance(mech, loop):
    """Table II's step-reference part for the loop's controller (offline, nonlinear plant)."""
    steps = step_tests(mech, loop.controller)
    return steps, step_checks(steps)


def table_iii(metrics_mimo, metrics_siso):
    """Our Table III (the paper's layout): per joint deviation (1e-5 rad), torque, ratios."""
    dev_m = np.array(metrics_mimo['max_dev_rad']) * 1e5
    dev_s = np.array(metrics_siso['max_dev_rad']) * 1e5
    tq_m = np.array(metrics_mimo['max_torque_nm'])
    tq_s = np.array(metrics_siso['max_torque_nm'])
    return {'mimo_dev_1e5_rad': dev_m.tolist(), 'siso_dev_1e5_rad': dev_s.tolist(),
            'dev_ratio': (dev_m / dev_s).tolist(), 'mimo_torque_nm': tq_m.tolist(),
            'siso_torque_nm': tq_s.tolist(), 'torque_ratio': (tq_m / tq_s).tolist()}


def format_table_iii(ours):
    """Text of Table III: the paper's numbers and ours, side by side, per joint."""
    paper = PAPER_TABLE_III
    lines = [
        'Table III: largest deviation (1e-5 rad) and largest torque (N m) per joint '
        'under the 5 N push; ratio = MIMO / SISO',
        f"{'':8}{'paper':^40}| {'ours':^40}",
        f"{'joint':<8}{'MIMO':>7}{'SISO':>7}{'ratio':>6}{'MIMO':>7}{'SISO':>7}{'ratio':>6} |"
        f"{'MIMO':>7}{'SISO':>7}{'ratio':>6}{'MIMO':>7}{'SISO':>7}{'ratio':>6}",
    ]
    for i in range(6):
        pd_m, pd_s = paper['mimo_dev_1e5_rad'][i], paper['siso_dev_1e5_rad'][i]
        pt_m, pt_s = paper['mimo_torque_nm'][i], paper['siso_torque_nm'][i]
        lines.append(
            f'{i + 1:<8}{pd_m:7.2f}{pd_s:7.2f}{pd_m / pd_s:6.2f}{pt_m:7.2f}{pt_s:7.2f}'
            f'{pt_m / pt_s:6.2f} |{ours["mimo_dev_1e5_rad"][i]:7.2f}'
            f'{ours["siso_dev_1e5_rad"][i]:7.2f}{ours["dev_ratio"][i]:6.2f}'
            f'{ours["mimo_torque_nm"][i]:7.3f}{ours["siso_torque_nm"][i]:7.3f}'
            f'{ours["torque_ratio"][i]:6.2f}')
    return '\n'.join(lines)
