"""Command line: ``python -m tau_haptics_ros <verb>`` (also the console script ``tau-haptics``).

Verbs
-----
model
    Load a mechanism (default: the installed TAU URDF) and print its kinematic summary:
    mobility, closures, conditioning over the workspace grid, IK success, bounding box.
linearize
    Linearise the closed-loop dynamics at a TCP pose (default home), analytically and by
    finite differences, and print A, B, q0, tau0, the open-loop poles and the agreement.
design
    Design a wall controller (LQR or six PIDs) from its parameter file on the model at home
    and check the paper's Table II on the nonlinear closed loop.
experiment
    The paper's experiment (Section V), offline or with ``--ros`` over ROS 2 (tau_sim,
    linearizer and wall_controller as processes, recorded to rosbag2): Table III beside the
    paper's, Table II compliance, rendered stiffness, Figure 3 as a PNG.
    With ``--move X Y Z ALPHA BETA GAMMA``: the wall held at home, then moved to that pose
    (approached at ``setpoint_speed``), held and pushed there (``sim/move.py``).
schedule
    Build the LQR's gain schedule over the mechanism's workspace box and save it (the
    wall controller's ``gain_schedule``).
bench
    Time the offline closed loop beside its bare Pinocchio calls, linearisation, the control
    laws, and (over ROS 2) round trips through the wall controller beside a bare echo node,
    a lockstep run and each node's peak memory, all in one run.
robustness
    The wall controllers designed for the realistic device, on it, with a delay of 0 to 5
    control periods and an encoder 1, 2, 4 and 8 times coarser: stability (simulated, and
    the spectral radius of the linear sampled loop), deviation, stiffness, rest noise.
compare
    The conventional impedance wall (config/impedance.yaml) beside the LQR and the PIDs,
    per sensing preset: its largest stiffness stable at 1 kHz (a sweep) and its penetration
    under the 5 N press there; the position controllers' penetration, rendered stiffness and
    stability under the same press.
soak
    The three nodes as separate processes in free (real-time) mode on the realistic device,
    with busy processes beside them and a 5 N push every few seconds: was the wall lost?
faults
    Break the ROS graph mid-contact (tau_sim or the controller killed and restarted, the
    linearizer late, the controller frozen) and measure how long the wall takes to be held
    again; every command is checked against the torque limit.
golden
    Record the golden bag of the regression test: the PID experiment over ROS, cut to its
    wall set-point and the first joint states and commands.
draw
    Draw the mechanism at home as a PNG (3-D: links, joints, loop closures, the TCP's axes,
    the workspace box), from the same geometry as tau_sim's markers.
"""

import argparse
import json
import sys

import numpy as np

__all__ = ['main']


def _load(args):
    from .mechanism import Mechanism
    from .resources import urdf_path
    return Mechanism.from_urdf(args.urdf or urdf_path())


def _cmd_model(args):
    from .workspace import model_summary
    summary = model_summary(_load(args))
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    print(f"Mechanism     {summary['urdf']}")
    print(f"Mobility      {summary['dof']} (tree joints {summary['nv']}, "
          f"{summary['closures']} loop closures)")
    print(f"Actuated      {', '.join(summary['actuated_joints'])}")
    print(f"Closure error {summary['closure_residual']:.2e} m at home")
    print(f"TCP at home   {np.round(summary['tcp_home'], 9).tolist()} (m, rad)")
    ws = summary['workspace']
    print(f"Workspace     +-{np.round(np.array(ws['half_sides_m']) * 1e3, 3).tolist()} mm, "
          f"+-{np.round(np.rad2deg(ws['half_angles_rad']), 3).tolist()} deg around the "
          f"TCP's home")
    worst = summary['cond_worst']
    worst = 'n/a (no grid pose reached)' if worst is None else f'{worst:.2f}'
    print(f"Jacobian cond {summary['cond_home']:.2f} at home, {worst} worst "
          f"over {summary['workspace_poses']} poses (angular rows x "
          f"{summary['length_scale_m']} m)")
    print(f"IK success    {100 * summary['ik_success']:.1f} % of the grid (to 1e-9)")
    box = summary['bbox_mm']
    print(f"Bounding box  {box[0]:.1f} x {box[1]:.1f} x {box[2]:.1f} mm at home")
    return 0


def _cmd_linearize(args):
    from .linear import linearize
    mech = _load(args)
    model = linearize(mech, args.pose, check=True)
    poles = model.poles()
    out = {
        'urdf': mech.source,
        'joint_names': model.joint_names,
        'pose': model.pose.tolist(),
        'q0': model.q0.tolist(),
        'tau0': model.tau0.tolist(),
        'A': model.A.tolist(),
        'B': model.B.tolist(),
        'poles': [[float(p.real), float(p.imag)] for p in poles],
        'max_real_pole': float(poles.real.max()),
        'controllable_rank': model.controllable_rank(),
        **model.info,
    }
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"Operating point  TCP {np.round(out['pose'], 6).tolist()} (m, rad)")
    for name, q, t in zip(model.joint_names, model.q0, model.tau0):
        print(f'  {name:<20} q0 = {q:+.6f} rad   tau0 = {t:+.5f} N m')
    print('Open-loop poles (1/s):')
    for p in poles:
        print(f'  {p.real:+10.4f} {p.imag:+10.4f}j')
    print(f"Controllable rank {out['controllable_rank']} of {model.A.shape[0]}")
    if out['fd_vs_analytic_rel_err'] is None:
        print(f"Finite differences ({1e3 * out['seconds_fd']:.2f} ms): the analytic "
              f"linearisation takes 3-D (point) closures only")
    else:
        print(f"Analytic vs finite differences: largest relative difference "
              f"{out['fd_vs_analytic_rel_err']:.2e}; {1e3 * out['seconds_analytic']:.2f} ms "
              f"analytic, {1e3 * out['seconds_fd']:.2f} ms finite differences")
    return 0


def _complex_list(values):
    return [[float(v.real), float(v.imag)] for v in values]


def design_report(kind, params_path=None, mech=None, pose=None):
    """Design one controller and measure Table II; the JSON the ``design`` verb prints.

    ``mech`` defaults to the parameter file's ``urdf`` (else TAU); without ``params_path``
    the installed ``config/<kind>.yaml`` with the mechanism's joints and torque limit
    (:func:`~tau_haptics_ros.sim.scenario.params_for`). ``pose``: the operating point, a
    TCP pose in the mechanism's workspace (default the TCP's home): the model, the step
    tests and the push are there.
    """
    from .control.config import build_controller, load_params
    from .control.requirements import TABLE_II, evaluate
    from .linear import linearize
    from .mechanism import Mechanism
    from .resources import urdf_path
    from .sim.scenario import params_for, wall_configuration
    if params_path is not None:
        params = load_params(params_path)
        if params['controller'] != kind:
            raise ValueError(f"{params_path}: sets controller {params['controller']!r}, "
                             f"not {kind!r}")
        if mech is None:
            mech = Mechanism.from_urdf(params['urdf'] or urdf_path())
    else:
        mech = Mechanism.from_urdf(urdf_path()) if mech is None else mech
        params = params_for(mech, kind)
    pose, q_full = wall_configuration(mech, pose)
    controller = build_controller(params, linearize(mech, q_full))
    result = evaluate(mech, controller, q_full=q_full)
    return {
        'controller': kind,
        'urdf': str(mech.source),
        'pose': pose.tolist(),
        'joint_names': controller.joint_names,
        'period_s': controller.period,
        'gains': controller.gains(),
        'closed_loop_poles': _complex_list(controller.closed_loop_poles()),
        'step': result['step'],
        'disturbance': result['disturbance'],
        'checks': result['checks'],
        'requirements': TABLE_II,
        'meets_table_ii': result['meets_table_ii'],
    }


def _cmd_design(args):
    mech = _load(args) if args.urdf else None
    report = design_report(args.controller, args.params, mech, args.pose)
    status = 0 if report['meets_table_ii'] else 1       # the JSON is printed either way
    if args.json:
        print(json.dumps(report, indent=2))
        return status
    print(f"{args.controller.upper()} at {1 / report['period_s']:.0f} Hz; Table II "
          f"{'met' if report['meets_table_ii'] else 'NOT met'} "
          f"({', '.join(k for k, ok in report['checks'].items() if not ok) or 'all checks'})")
    print(f"  {'joint':<18} {'overshoot %':>11} {'rise s':>8} {'settling s':>10} "
          f"{'push dev 1e-5 rad':>17} {'push torque N m':>15}")
    dist = report['disturbance']
    for s, dev, tau in zip(report['step'], dist['max_dev_rad'], dist['max_torque_nm']):
        print(f"  {s['joint']:<18} {s['overshoot_pct']:>11.2f} {s['rise_s']:>8.4f} "
              f"{s['settling_s']:>10.4f} {dev * 1e5:>17.2f} {tau:>15.3f}")
    print(f"  TCP under the 5 N push: position {np.round(dist['tcp_max_dev_mm'], 4).tolist()} "
          f"mm, orientation {np.round(dist['tcp_max_rot_rad'], 6).tolist()} rad, stiffness "
          f"{dist['stiffness_n_per_mm']:.1f} N/mm")
    return status


def _agreement(ros, offline):
    ros, offline = np.asarray(ros), np.asarray(offline)
    diff = np.abs(ros - offline)
    return {'max_abs_diff_rad': diff.tolist(),
            'within_1pct_or_1e-7': bool(np.all(diff <= np.maximum(0.01 * offline, 1e-7)))}


def experiment_report(kinds, ros=False, out_dir='out', progress=None, figure=None,
                      sensing='ideal', wrench=None, urdf=None, params=None, pose=None):
    """Run the paper's experiment for each controller; the JSON ``experiment`` prints.

    ``sensing`` is the device preset (``ideal``: the paper's; ``realistic``: with the
    controllers designed for it) and ``wrench`` (6 values, N and N m) replaces the push.
    ``urdf`` (default TAU), ``params`` (one parameter file, for one controller; default
    :func:`~tau_haptics_ros.sim.scenario.params_for`) and ``pose`` (the wall's TCP pose in
    the mechanism's workspace, the device at rest there; default the TCP's home) are for the
    offline run and over ROS alike (the three nodes share the URDF; the controller gets the
    parameter file, or the installed one with the URDF's joints and torque limit).
    """
    import pathlib
    from .figure import plot_figure3
    from .mechanism import Mechanism
    from .resources import config_path, urdf_path
    from .sim import scenario
    say = progress or (lambda line: None)
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if params is not None and len(kinds) != 1:
        raise ValueError(f'--params is one controller\'s file: choose --controller lqr or '
                         f'pid, not {kinds}')
    mech = Mechanism.from_urdf(urdf or urdf_path())
    wall_pose, q_wall = scenario.wall_configuration(mech, pose)
    push = scenario.push_of(sensing, wrench)
    w = scenario.push_wrench(push)
    report = {'mode': 'ros' if ros else 'offline', 'sensing': sensing, 'push': push,
              'urdf': str(mech.source), 'pose': wall_pose.tolist(),
              'torque_floor_nm': scenario.torque_floor(mech, q_wall, push, sensing).tolist(),
              'controllers': {}}
    records = {}
    for kind in kinds:
        kind_params = scenario.params_for(mech, kind, sensing, params)
        offline, loop = scenario.run_experiment(mech, kind, params=kind_params, push=push,
                                                sensing=sensing, pose=pose)
        steps, step_checks = scenario.step_compliance(mech, loop, sensing)
        entry = {'params': str(params) if params else scenario.controller_file(kind, sensing)}
        if ros:
            from .bag import bag_summary, record_from_bag
            from .ros.experiment import mechanism_args, run_ros_experiment, sim_push_args
            other = urdf is not None or pose is not None
            run = run_ros_experiment(
                kind, out, params or config_path(scenario.controller_file(kind, sensing)),
                progress=say, sim_args=sim_push_args(push, sensing),
                pose=wall_pose if other else None,
                node_args=mechanism_args(mech, kind_params) if urdf is not None else None)
            record = record_from_bag(run['bag'], mech)
            record['push'] = push
            metrics = scenario.record_metrics(record, wrench=w)
            entry.update(run)
            entry['bag_topics'] = {t: c for t, (_, c) in bag_summary(run['bag']).items()}
            # the bag's joint_states hold what the device measured (the truth when ideal)
            measured = {**offline, 'q': offline['q_meas']}
            entry['offline_agreement'] = _agreement(
                metrics['max_dev_rad'],
                scenario.record_metrics(measured, wrench=w)['max_dev_rad'])
            realism = scenario.realism_metrics(record, None)     # faults: from the bag
        else:
            record = offline
            metrics = scenario.record_metrics(record, wrench=w)
            realism = scenario.realism_metrics(record, loop)
        records[kind] = record
        entry.update(metrics)
        entry.update(realism)
        entry['step'] = steps
        entry['step_checks'] = step_checks
        entry['meets_table_ii'] = all(step_checks.values()) and all(
            metrics['disturbance_checks'].values())
        report['controllers'][kind] = entry
        say(f'{kind}: Table II {"met" if entry["meets_table_ii"] else "NOT met"}')
    if 'lqr' in records and 'pid' in records:
        c = report['controllers']
        report['table_iii'] = scenario.table_iii(c['lqr'], c['pid'])
        if len(report['table_iii']['mimo_dev_1e5_rad']) == len(
                scenario.PAPER_TABLE_III['mimo_dev_1e5_rad']) and urdf is None:
            report['paper_table_iii'] = scenario.PAPER_TABLE_III   # TAU's, the paper's
    suffix = ('_ros' if ros else '') + ('' if sensing == 'ideal' else f'_{sensing}')
    figure = pathlib.Path(figure) if figure else out / f'figure3{suffix}.png'
    plot_figure3(records, figure)
    report['figure'] = str(figure)
    return report


def schedule_report(out, urdf=None, params_path=None, levels=2, progress=None):
    """Build and save a gain schedule; return what the ``schedule`` verb prints (JSON).

    ``urdf`` defaults to the parameter file's (else TAU), ``params_path`` to the installed
    config/lqr.yaml with the URDF's joints and torque limit.

    Raises
    ------
    ValueError
        ``levels`` below 2, or parameters that are not the LQR of the paper's ideal design
        (ControllerError, named).
    """
    import time
    from .control.config import load_params
    from .control.schedule import GainSchedule, require_schedulable
    from .mechanism import Mechanism
    from .resources import urdf_path
    from .sim.scenario import params_for
    if isinstance(levels, bool) or not isinstance(levels, int) or levels < 2:
        raise ValueError(f'--levels: {levels!r}, expected a whole number of 2 or more levels '
                         f'per pose coordinate (2: the box\'s 64 corners)')
    if params_path is not None:
        params = load_params(params_path)
        mech = Mechanism.from_urdf(urdf or params['urdf'] or urdf_path())
    else:
        mech = Mechanism.from_urdf(urdf or urdf_path())
        params = params_for(mech, 'lqr')
    try:
        require_schedulable(params)
    except ValueError as err:
        raise ValueError(f"{params_path or 'the parameters'}: {err}") from err
    start = time.monotonic()
    schedule = GainSchedule.build(mech, params, levels=levels, progress=progress)
    built = time.monotonic() - start
    path = schedule.save(out)
    return {'out': str(path), 'key': schedule.key, 'levels': schedule.levels,
            'nodes': schedule.nodes, 'build_s': built, 'urdf': str(mech.source),
            'params': str(params_path) if params_path else 'config/lqr.yaml',
            'design': schedule.design}


def _cmd_schedule(args):
    def progress(i, n):
        if i == n or i % 64 == 0:
            print(f'  .. {i} of {n} designs', flush=True)
    report = schedule_report(args.out, args.urdf, args.params, args.levels,
                             None if args.json else progress)
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    print(f"Gain schedule {report['out']}: {report['nodes']} LQR designs "
          f"({report['levels'][0]} levels per axis) over the workspace of {report['urdf']}, "
          f"built in {report['build_s']:.1f} s")
    print(f"  key {report['key']} (SHA-256 of the URDF's text and the design parameters)")
    return 0


def move_report(kinds, target, ros=False, out_dir='out', gain_schedule=None, progress=None,
                urdf=None, params=None, sensing='ideal', start=None):
    """Run the move experiment for each controller; the JSON ``experiment --move`` prints.

    The wall at ``start`` (m, rad; default the TCP's home), then at ``target`` from
    ``sim.move.MOVE_AT`` s on, pushed there (see :mod:`~tau_haptics_ros.sim.move`), on the
    ``sensing`` device; offline, and with ``ros`` over ROS 2 as well (the bag measured
    alone, beside the offline run). ``gain_schedule``: a gain schedule file for the LQR
    (else the LQR is re-designed on the model at the new pose, the linearizer's over ROS).
    ``params``: one controller's parameter file (with one controller in ``kinds``; default
    the installed ones for ``sensing``).
    """
    import pathlib
    from .control.loop import WallLoop
    from .mechanism import Mechanism
    from .resources import config_path, urdf_path
    from .sim import move, scenario
    if ros and urdf is not None:
        raise ValueError('--move --ros runs TAU (the installed URDF) only; drop --urdf')
    if params is not None and len(kinds) != 1:
        raise ValueError(f"--params is one controller's parameter file: choose --controller "
                         f"(got {', '.join(kinds)})")
    say = progress or (lambda line: None)
    mech = Mechanism.from_urdf(urdf or urdf_path())
    target = mech.workspace.check(target)
    start = mech.tcp_home.copy() if start is None else mech.workspace.check(start)
    report = {'mode': 'ros' if ros else 'offline', 'urdf': str(mech.source),
              'sensing': sensing, 'start': start.tolist(), 'target': target.tolist(),
              'controllers': {}}
    for kind in kinds:
        flat = scenario.params_for(mech, kind, sensing, path=params)
        if flat['controller'] != kind:
            raise ValueError(f"--params {params}: a {flat['controller']} file, expected {kind}")
        gains, schedule = 'redesign', None
        if kind == 'lqr' and gain_schedule:
            gains = 'schedule'
            schedule = WallLoop(mech, {**flat, 'gain_schedule': str(gain_schedule)}).schedule
        record, loop = move.run_move(mech, kind, target, flat, gains, schedule,
                                     sensing=sensing, start=start)
        timeline = record['timeline']
        entry = {'gains': gains if kind == 'lqr' else 'designed at the set-point',
                 'timeline': timeline, 'offline': move.move_metrics(record, timeline),
                 'faults': record['faults']}
        entry['offline']['modes'] = [m for i, m in enumerate(record['mode'])
                                     if i == 0 or record['mode'][i - 1] != m]
        say(f"{kind}: offline move of {entry['offline']['move_s']:.3f} s")
        if ros:
            from .ros.move import move_record_from_bag, run_ros_move
            run = run_ros_move(kind, pathlib.Path(out_dir), target, gains,
                               gain_schedule and str(gain_schedule), progress=say,
                               controller_params=params or config_path(
                                   scenario.controller_file(kind, sensing)),
                               sensing=sensing, start=start)
            bag = move_record_from_bag(run['bag'], mech, timeline)
            metrics = move.move_metrics(bag, timeline)
            metrics['modes'] = [m for _, m in bag['modes']]
            off, on = entry['offline'], metrics
            if sensing != 'ideal':
                # the bag holds the joints as the encoders report them: compare with the
                # offline run's reports, not with its true joint positions
                off = move.move_metrics({**record, 'q': record['q_meas'],
                                         'qd': record['qd_meas']}, timeline)
            dev_off = np.array(off['push']['max_dev_rad'])
            dev_ros = np.array(on['push']['max_dev_rad'])
            entry['ros'] = {**{k: run[k] for k in ('bag', 'steps', 'missed_steps',
                                                   'wall_time_s', 'sent_at_s')},
                            **metrics, 'faults': bag['faults']}
            entry['agreement'] = {
                'push_max_dev_rel_diff': float(np.abs(dev_ros - dev_off).max()
                                               / dev_off.max()),
                'move_s_diff': on['move_s'] - off['move_s'],
                'tcp_final_diff_m': abs(on['tcp_error_final_m'] - off['tcp_error_final_m'])}
        chosen = entry.get('ros', entry['offline'])
        entry['arrived'] = chosen['arrival_s'] is not None and not chosen['faults'] \
            if 'ros' in entry else chosen['arrival_s'] is not None and not entry['faults']
        entry['meets_table_ii_push'] = chosen['meets_table_ii_push']
        report['controllers'][kind] = entry
    return report


def _print_move(report):
    c = report['controllers']
    kinds = list(c)
    modes = ['offline'] + (['ros'] if report['mode'] == 'ros' else [])
    print(f"The wall moved from {np.round(report['start'], 6).tolist()} to "
          f"{np.round(report['target'], 6).tolist()} (m, rad) and pushed there, "
          f"{report['sensing']} device ({report['mode']} run)")
    cols = [(k, m) for k in kinds for m in modes]
    print(f"  {'':40}" + ''.join(f'{k.upper() + " " + m:>14}' for k, m in cols))
    rows = [('set-point given (s)', lambda e, m: e['timeline']['t1_s'] if m == 'offline'
             else e['ros']['sent_at_s']),
            ('first motion (s)', lambda e, m: e[m]['moved_s']),
            ('arrived within 1e-4 rad (s)', lambda e, m: e[m]['arrival_s']),
            ('approach, first motion to arrival (s)', lambda e, m: e[m]['move_s']),
            ('peak reference speed (rad/s)', lambda e, m: e[m]['peak_reference_speed_rad_s']),
            ('peak joint speed (rad/s)', lambda e, m: e[m]['peak_joint_speed_rad_s']),
            ('TCP error before the push (m)', lambda e, m: e[m]['tcp_error_before_push_m']),
            ('TCP error before the push (rad)', lambda e, m: e[m]['tcp_error_before_push_rad']),
            ('push: joint deviation, worst (rad)', lambda e, m: max(e[m]['push']['max_dev_rad'])),
            ('push: TCP position dev. (mm)', lambda e, m: max(e[m]['push']['tcp_max_dev_mm'])),
            ('push: TCP orientation dev. (rad)',
             lambda e, m: max(e[m]['push']['tcp_max_rot_rad'])),
            ('push: largest torque (N m)', lambda e, m: max(e[m]['push']['max_torque_nm']))]
    for label, get in rows:
        print(f'  {label:40}' + ''.join(f'{_num(get(c[k], m)):>14.4g}' for k, m in cols))
    print(f"  {'push meets Table II':40}" + ''.join(
        f"{str(c[k][m]['meets_table_ii_push']):>14}" for k, m in cols))
    for kind, e in c.items():
        if 'agreement' in e:
            a = e['agreement']
            print(f"{kind}: bag {e['ros']['bag']} ({e['ros']['steps']} steps, "
                  f"{e['ros']['missed_steps']} missed); modes {' -> '.join(e['ros']['modes'])};"
                  f" push deviation within {100 * a['push_max_dev_rel_diff']:.3g} % of the "
                  f"offline run, approach {1e3 * a['move_s_diff']:+.0f} ms")


def _num(value):
    return float('nan') if value is None else float(value)


def _print_experiment(report):
    from .control.requirements import TABLE_II
    from .sim.scenario import format_table_iii
    c = report['controllers']
    if 'table_iii' in report:
        print(format_table_iii(report['table_iii'], report.get('paper_table_iii')))
        print()
    push = report['push']
    what = (f"{push['force_n']:g} {'N along' if push['axis'] < 3 else 'N m about'} "
            f"{'xyz'[push['axis'] % 3]}" if 'force_n' in push else f"wrench {push['wrench']}")
    print(f"Table II compliance ({report['mode']} run, {report['sensing']} sensing, {what} "
          f"from {push['start_s']:g} to {push['stop_s']:g} s; step tests on the offline "
          f"nonlinear simulation)")
    rows = [
        ('overshoot, worst joint (%)', lambda e: max(s['overshoot_pct'] for s in e['step']),
         f"< {TABLE_II['overshoot_pct']}"),
        ('rise time 10-90 %, worst (s)', lambda e: max(s['rise_s'] for s in e['step']),
         f"< {TABLE_II['rise_s']}"),
        ('settling time 2 %, worst (s)', lambda e: max(s['settling_s'] for s in e['step']),
         f"< {TABLE_II['settling_s']}"),
        ('joint deviation, worst (rad)', lambda e: max(e['max_dev_rad']),
         f"< {TABLE_II['joint_deviation_rad']}"),
        ('TCP position dev., worst (mm)', lambda e: max(e['tcp_max_dev_mm']), '< 1'),
        ('TCP orientation dev., worst (rad)', lambda e: max(e['tcp_max_rot_rad']),
         f"< {TABLE_II['tcp_orientation_rad']}"),
        ('largest torque (N m)', lambda e: max(e['max_torque_nm']), '< 2'),
        ('stiffness along the push (N/mm)', lambda e: _num(e['stiffness_n_per_mm']), ''),
        ('stiffness about the push (N m/rad)',
         lambda e: _num(e['rotational_stiffness_nm_per_rad']), ''),
        ('torque noise at rest, RMS (N m)', lambda e: _num(e['rest_torque_rms_nm']), ''),
        ('stable (1) / not (0)', lambda e: float(e['stable']), ''),
        ('faults', lambda e: float(len(e['faults'])), ''),
    ]
    kinds = list(c)
    print(f"  {'':36}" + ''.join(f'{k.upper():>12}' for k in kinds) + f"{'required':>12}")
    for label, get, req in rows:
        print(f'  {label:36}' + ''.join(f'{get(c[k]):>12.4g}' for k in kinds) + f'{req:>12}')
    print(f"  {'meets Table II':36}" + ''.join(f"{str(c[k]['meets_table_ii']):>12}"
                                               for k in kinds))
    for kind, e in c.items():
        if 'bag' in e:
            agree = e['offline_agreement']['within_1pct_or_1e-7']
            print(f"{kind}: bag {e['bag']} ({e['steps']} steps, {e['missed_steps']} missed, "
                  f"{e['wall_time_s']:.1f} s); agrees with the offline run: {agree}")
    print(f"Figure 3: {report['figure']}")


SIDE_BY_SIDE = [
    ('joint deviation, worst (1e-5 rad)', lambda e: 1e5 * max(e['max_dev_rad'])),
    ('TCP position dev., worst (mm)', lambda e: max(e['tcp_max_dev_mm'])),
    ('TCP orientation dev., worst (mrad)', lambda e: 1e3 * max(e['tcp_max_rot_rad'])),
    ('largest torque (N m)', lambda e: max(e['max_torque_nm'])),
    ('stiffness along the push (N/mm)', lambda e: _num(e['stiffness_n_per_mm'])),
    ('torque noise at rest, RMS (N m)', lambda e: _num(e['rest_torque_rms_nm'])),
    ('stable (1) / not (0)', lambda e: float(e['stable'])),
    ('meets Table II (1) / not (0)', lambda e: float(e['meets_table_ii'])),
]


def _print_side_by_side(reports):
    cols = [(kind, sensing, r['controllers'][kind]) for sensing, r in reports.items()
            for kind in r['controllers']]
    cols.sort(key=lambda c: (c[0], c[1]))
    print(f"The wall in the paper's world and on the device as it really is "
          f"({next(iter(reports.values()))['mode']} runs; realistic: encoders, the driver's "
          f"velocity, 1 period of delay, friction, DAC, the hand; config/*_realistic.yaml)")
    print(f"  {'':36}" + ''.join(f'{(k.upper() + " " + s):>16}' for k, s, _ in cols))
    for label, get in SIDE_BY_SIDE:
        print(f'  {label:36}' + ''.join(f'{get(e):>16.4g}' for _, _, e in cols))


def _experiment_move(args, kinds, progress, start):
    import time
    other = [name for name, value in (('--sensing both', args.sensing == 'both'),
                                      ('--wrench', args.wrench is not None),
                                      ('--figure', args.figure is not None)) if value]
    if other:
        raise ValueError(f"--move runs one device (--sensing ideal or realistic) with the "
                         f"paper's push; drop {', '.join(other)}")
    report = move_report(kinds, args.move, args.ros, args.out, args.gain_schedule, progress,
                         args.urdf, args.params, args.sensing, args.pose)
    report['wall_time_s'] = time.monotonic() - start
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        _print_move(report)
        print(f"Done in {report['wall_time_s']:.1f} s.")
    entries = report['controllers'].values()
    return 0 if all(e['arrived'] and e['meets_table_ii_push'] for e in entries) else 1


def _experiment_touch(args):
    """``experiment --scenario touch``: the plane wall touched, pressed, slid on, let go."""
    import os
    from .sim.touch import TOUCH_CONTROLLERS, touch_report
    other = [name for name, value in (('--move', args.move is not None),
                                      ('--wrench', args.wrench is not None),
                                      ('--params', args.params is not None),
                                      ('--gain-schedule', args.gain_schedule is not None),
                                      ('--sensing both', args.sensing == 'both')) if value]
    if other:
        raise ValueError(f"--scenario touch runs one device (--sensing ideal or "
                         f"realistic), the wall at --pose (default the TCP's home); drop "
                         f"{', '.join(other)}")
    wall_pose = None if args.pose is None else np.array(args.pose, dtype=float)
    progress = None if args.json else (lambda line: print(f'  .. {line}', flush=True))
    figure = args.figure or os.path.join(args.out, f"touch_{args.sensing}"
                                         f"{'_ros' if args.ros else ''}.png")
    os.makedirs(os.path.dirname(figure) or '.', exist_ok=True)
    if args.ros:
        # the nodes (lqr, pid, impedance) in lockstep, each run's bag in --out, every number
        # from it
        from .ros.touch import ROS_TOUCH_CONTROLLERS, ros_touch_report
        kinds = list(ROS_TOUCH_CONTROLLERS) if args.controller == 'all' else [args.controller]
        report = ros_touch_report(_load(args), kinds, args.sensing, args.out, figure,
                                  progress, wall_pose=wall_pose)
    else:
        kinds = list(TOUCH_CONTROLLERS) if args.controller == 'all' else [args.controller]
        report = touch_report(_load(args), kinds, args.sensing, figure, progress,
                              wall_pose=wall_pose)
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        rows = [('engagements', 'engagements'), ('releases', 'releases'),
                ('max penetration (mm)', 'max_penetration_mm'), ('stable', 'stable'),
                ('free-motion force (N)', 'free_motion_force_n'),
                ('apparent mass (kg)', 'apparent_mass_kg'),
                ('apparent damping (N s/m)', 'apparent_damping_n_s_per_m'),
                ('bare mass along n (kg)', 'bare_mass_normal_kg'),
                ('slide force (N)', 'slide_force_n'), ('slide (mm)', 'slide_mm'),
                ('contact stiffness (N/mm)', 'contact_stiffness_n_per_mm')]
        ran = report['controllers']
        print(f"Touch scenario ({args.sensing} sensing{', over ROS 2' if args.ros else ''})")
        print(f"  {'':28}" + ''.join(f'{k.upper():>12}' for k in ran))
        for label, key in rows:
            print(f'  {label:28}' + ''.join(f'{_num(e[key]):>12.4g}' for e in ran.values()))
        print(f"Figure: {report.get('figure')}")
    # the position controllers must render the wall; the impedance baseline reports what it does
    ok = all(e['stable'] and e['engagements'] == 1 and e['releases'] == 1
             for k, e in report['controllers'].items() if k != 'impedance')
    return 0 if ok else 1


def _cmd_experiment(args):
    import time
    if args.scenario == 'touch':
        return _experiment_touch(args)
    if args.controller == 'impedance':
        raise ValueError("--controller impedance: the touch scenario's (--scenario touch)")
    kinds = ['lqr', 'pid'] if args.controller == 'all' else [args.controller]
    start = time.monotonic()
    progress = None if args.json else (lambda line: print(f'  .. {line}', flush=True))
    if args.move is not None:
        return _experiment_move(args, kinds, progress, start)
    if args.gain_schedule:
        raise ValueError('--gain-schedule is for --move (the LQR at the moved set-point)')
    if args.sensing == 'both':
        reports = {sensing: experiment_report(kinds, ros=args.ros, out_dir=args.out,
                                              progress=progress, sensing=sensing,
                                              wrench=args.wrench, urdf=args.urdf,
                                              params=args.params, pose=args.pose)
                   for sensing in ('ideal', 'realistic')}
        if args.json:
            print(json.dumps(reports, indent=2))
            return 0
        for sensing, report in reports.items():
            _print_experiment(report)
            print()
        _print_side_by_side(reports)
        print(f'Done in {time.monotonic() - start:.1f} s.')
        ideal = reports['ideal']['controllers'].values()
        return 0 if args.wrench is not None or all(e['meets_table_ii'] for e in ideal) else 1
    report = experiment_report(kinds, ros=args.ros, out_dir=args.out, progress=progress,
                               figure=args.figure, sensing=args.sensing, wrench=args.wrench,
                               urdf=args.urdf, params=args.params, pose=args.pose)
    report['wall_time_s'] = time.monotonic() - start
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        _print_experiment(report)
        print(f"Done in {report['wall_time_s']:.1f} s.")
    # the paper's world must reproduce the paper; the realistic one reports what it gets
    if args.sensing != 'ideal' or args.wrench is not None:
        return 0
    return 0 if all(e['meets_table_ii'] for e in report['controllers'].values()) else 1


def _cmd_bench(args):
    from .bench import run_benchmarks
    progress = None if args.json else (lambda line: print(f'  ... {line}', flush=True))
    r = run_benchmarks(_load(args), ros=not args.no_ros, quick=args.quick, progress=progress)
    if args.json:
        print(json.dumps(r, indent=2))
        return 0
    m = r['machine']
    print(f"machine: {m['nproc']} x {m['cpu']}, Python {m['python']}, "
          f"Pinocchio {m['pinocchio']}{' (quick run)' if r['quick'] else ''}")
    print(f"closed-loop experiment offline: sim_rtf {r['sim_rtf']:.2f} (floor of the bare "
          f"constraintDynamics calls {r['sim_floor_rtf']:.2f}, {r['sim_floor_over_rtf']:.2f}x; "
          f"{r['sim_period_us']:.0f} us per 1 ms period)")
    parts = r['sim_breakdown_us']
    print('  one period, us: ' + ', '.join(f'{name} {us:.1f}' for name, us in parts.items()))
    print(f"linearize: analytic {r['linearize_analytic_ms']:.2f} ms, finite differences "
          f"{r['linearize_fd_ms']:.2f} ms (fd / analytic = {r['fd_over_analytic']:.1f})")
    for kind in ('lqr', 'pid'):
        print(f"{kind} control step: {r[f'{kind}_step_us']:.1f} us = "
              f"{100 * r[f'{kind}_step_over_period']:.2f} % of the 1 ms period")
    if 'rtt_ratio_p50' in r:
        print(f"round trip JointState -> command: wall_controller p50 {r['ros_rtt_p50_us']:.0f} "
              f"us, p99 {r['ros_rtt_p99_us']:.0f} us; echo p50 {r['echo_rtt_p50_us']:.0f} us, "
              f"p99 {r['echo_rtt_p99_us']:.0f} us; ratio p50 {r['rtt_ratio_p50']:.2f}, "
              f"p99 {r['rtt_ratio_p99']:.2f}")
        rate = 'rate unseen' if r['lockstep_rtf'] is None else \
            f"{r['lockstep_rtf']:.2f} x real time"
        print(f"lockstep over ROS: {r['lockstep_missed_steps']} missed of "
              f"{r['lockstep_steps']} steps ({r['lockstep_sim_s']:g} s simulated, {rate})")
    if 'rt_late_fraction' in r:
        for key, what in (('rt', 'free mode'), ('rt_loaded', 'free mode, 2 busy'),
                          ('rt_echo', 'echo floor'), ('rt_echo_loaded', 'echo floor, 2 busy')):
            lat = r[f'{key}_latency_us'] or {}
            print(f"real time, {what}: late {r[f'{key}_late_fraction']:.4f}, latency us "
                  + ', '.join(f'{p} {lat[p]:.0f}' for p in ('p50', 'p99', 'p999', 'max')
                              if lat.get(p) is not None))
    if 'cpu_stall_per_s' in r:
        stall = r['cpu_stall_us'] or {}
        print(f"busy loop on every CPU: {r['cpu_stall_per_s']:.1f} stalls/s per CPU, "
              f"{r['cpu_stall_fraction']:.2%} of the time"
              + (f", p50 {stall['p50']:.0f} us, max {stall['max']:.0f} us" if stall else ''))
    memory = ', '.join(f'{name} {mb:.0f} MB' for name, mb in r['peak_rss_mb'].items())
    print(f'peak resident memory: {memory}')
    return 0


def _cmd_faults(args):
    from .ros.faults import HOLD_STATES, HOLD_TOL, SCENARIOS, run_faults
    progress = None if args.json else (lambda line: print(f'  .. {line}', flush=True))
    results = run_faults(args.out, args.scenario or SCENARIOS, progress, urdf=args.urdf,
                         params=args.params)
    if args.json:
        print(json.dumps(results, indent=2))
    else:
        print(f'Held again = every joint within {HOLD_TOL:g} rad of the wall for '
              f'{HOLD_STATES} states, under a 5 N push.')
        print(f"{'scenario':20s} {'ctrl':4s} {'recovery wall s':>16s} {'device s':>9s} "
              f"{'max dev rad':>12s} {'max |tau| N m':>14s}")
        for name, r in results.items():
            print(f"{name:20s} {r['controller']:4s} {r['recovery_wall_s']:16.2f} "
                  f"{r['recovery_sim_s']:9.3f} {r['max_deviation_rad']:12.2e} "
                  f"{r['max_abs_torque']:14.3f}")
    ok = all(r['max_abs_torque'] <= r['torque_limit'] for r in results.values())
    return 0 if ok else 1


def _cmd_robustness(args):
    from .mechanism import Mechanism
    from .resources import urdf_path
    from .studies.robustness import robustness_report
    kinds = ['lqr', 'pid'] if args.controller == 'all' else [args.controller]
    progress = None if args.json else (lambda line: print(f'  .. {line}', flush=True))
    report = robustness_report(Mechanism.from_urdf(args.urdf or urdf_path()), kinds,
                               progress=progress, params=args.params)
    if args.figure:
        from .figure import plot_tradeoff
        report['figure'] = str(plot_tradeoff(report, args.figure))
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    for kind, e in report['controllers'].items():
        print(f"{kind.upper()} ({args.params or kind + '_realistic.yaml'}) on the realistic "
              f"device: delay margin "
              f"{e['delay_margin_samples']} samples (linear prediction "
              f"{e['predicted_delay_margin_samples']}, without friction "
              f"{e['delay_margin_without_friction_samples']}), encoder margin "
              f"{e['encoder_margin']}x")
        print(f"  {'delay':>5} {'encoder':>7} {'stable':>6} {'rho':>7} {'max dev rad':>11} "
              f"{'N/mm':>7} {'rest N m':>8} {'Table II':>8}")
        for c in e['cases']:
            stiff = c['stiffness_n_per_mm']
            print(f"  {c['delay_samples']:>5} {c['encoder_scale']:>6}x {str(c['stable']):>6} "
                  f"{c['spectral_radius']:7.4f} {c['max_dev_rad']:11.2e} {stiff:7.1f} "
                  f"{c['rest_torque_rms_nm']:8.3f} {str(c['meets_table_ii']):>8}")
    return 0


def _cmd_workspace(args):
    from .resources import urdf_path
    from .studies.grid import run_grid
    kinds = ['lqr', 'pid'] if args.controller == 'all' else [args.controller]
    report = run_grid(args.urdf or str(urdf_path()), kinds, sensing=args.sensing,
                      policy=args.policy, workers=args.workers, scheduler=args.scheduler,
                      params=args.params, progress=not args.json)
    if args.figure:
        from .figure import plot_grid
        report['figure'] = str(plot_grid(report, args.figure))
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    print(f"The wall at {report['poses']} poses of the workspace ({report['sensing']} "
          f"device; the LQR's model: {report['policy']}; {report['runner']['kind']}, "
          f"{report['runner']['workers']} workers, {report['wall_time_s']:.0f} s)")
    for kind, e in report['controllers'].items():
        worst = e['worst']
        print(f"  {kind.upper()}: Table II met at {e['meets']} of {report['poses']} "
              f"({100 * e['meets_table_ii_fraction']:.1f} %); failures by check "
              f"{e['failures'] or 'none'}; {e['errors']} not run; "
              f"{e['physics_limited']} beyond any controller's torque limit")
        if worst:
            print(f"    worst: {worst['check']} {worst['value']:.4g} (limit {worst['limit']:g})"
                  f" at {np.round(worst['pose'], 4).tolist()}")
        print(f"    worst joint deviation {e['worst_joint_dev_rad']:.3g} rad, TCP "
              f"{e['worst_tcp_dev_mm']:.3g} mm / {e['worst_tcp_rot_rad']:.3g} rad, settling "
              f"{e['worst_settling_s']:.3g} s, overshoot {e['worst_overshoot_pct']:.3g} %, "
              f"torque floor {e['worst_torque_floor_nm']:.3g} N m")
    if args.figure:
        print(f"Figure: {report['figure']}")
    return 0


def _cmd_compare(args):
    from .studies.compare import RESOLUTION, SWEEP_DURATION, compare, format_compare
    sensings = ('ideal', 'realistic') if args.sensing == 'all' else (args.sensing,)
    resolution, duration = (0.1, 1.0) if args.quick else (RESOLUTION, SWEEP_DURATION)
    progress = None if args.json else (lambda line: print(f'  .. {line}', flush=True))
    report = compare(_load(args), sensings, resolution=resolution, duration=duration,
                     progress=progress)
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(format_compare(report))
    return 0


def _cmd_soak(args):
    from .ros.soak import DEFAULT_REALTIME_PRIORITY, run_floor, run_soaks
    progress = None if args.json else (lambda line: print(f'  .. {line}', flush=True))
    priority = (DEFAULT_REALTIME_PRIORITY if args.realtime_priority is None
                else args.realtime_priority)
    if args.controller == 'echo':
        return _print_floor(run_floor(args.seconds, args.load, args.out, progress,
                                      niceness=args.niceness, realtime_priority=priority),
                            args.json)
    kinds = ['lqr', 'pid'] if args.controller == 'all' else [args.controller]
    report = run_soaks(kinds, args.seconds, args.load, args.out, progress,
                       load_nice=args.load_nice, niceness=args.niceness,
                       realtime_priority=priority)
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(f"Soak: {report['seconds']:g} s in free (real-time) mode on the realistic "
              f"device, {report['load']} busy processes beside the nodes (nice "
              f"{report['load_nice']}; the nodes at nice {report['niceness']}, SCHED_FIFO "
              f"{report['realtime_priority'] or 'none'}), a 5 N push every 3 s in changing "
              f"directions")
        print(f"  {'':5} {'lost':>5} {'max TCP dev mm':>14} {'max rot mrad':>12} "
              f"{'late commands':>13} {'faults':>6} {'RTF':>5}")
        for kind, r in report['controllers'].items():
            print(f"  {kind.upper():5} {str(r['lost']):>5} {r['max_tcp_dev_mm']:14.4f} "
                  f"{1e3 * r['max_tcp_rot_rad']:12.3f} {r['late_commands']:13d} "
                  f"{len(r['faults']):6d} {r['real_time_factor']:5.2f}")
    return 0 if not any(r['lost'] for r in report['controllers'].values()) else 1


def _print_floor(report, as_json):
    # soak --controller echo: the loop's floor (soak.run_floor)
    if as_json:
        print(json.dumps(report, indent=2))
        return 0
    lat = report['latency_us'] or {}
    print(f"Floor: tau_sim {report['seconds']:g} s in free mode on the realistic device "
          f"against the bare echo, {report['load']} busy processes beside them")
    print('  from a state leaving tau_sim to its answer arriving (us): '
          + ', '.join(f'{q} {lat[q]:.0f}' for q in ('p50', 'p99', 'p999', 'max') if q in lat))
    print(f"  late or unanswered: {report['late_fraction']:.4f} of {report['steps']} states; "
          f"real-time factor {report['real_time_factor'] or 0:.2f}")
    return 0


GOLDEN_TOPICS = ['/wall_setpoint', '/joint_states', '/effort_controller/commands']


def _cmd_golden(args):
    import pathlib
    import shutil
    import tempfile
    from .bag import bag_summary, copy_topics
    from .ros.experiment import run_ros_experiment
    dst = pathlib.Path(args.out)
    if dst.exists():
        shutil.rmtree(dst)
    node_args = None
    if args.urdf:
        from .ros.experiment import mechanism_args
        from .sim.scenario import params_for
        mech = _load(args)
        params = params_for(mech, args.controller, path=args.params)
        node_args = mechanism_args(mech, params)
    with tempfile.TemporaryDirectory() as tmp:
        run = run_ros_experiment(args.controller, tmp, controller_params=args.params,
                                 progress=print, node_args=node_args)
        copy_topics(run['bag'], dst, GOLDEN_TOPICS, limit=args.steps)
    print(f'golden bag {dst}: {bag_summary(dst)}')
    return 0


def _cmd_draw(args):
    from .visual import DeviceView, draw_device
    draw_device(DeviceView(_load(args)), args.out)
    print(f'wrote {args.out}')
    return 0


def _pose_argument(parser, text):
    parser.add_argument('--pose', type=float, nargs=6,
                        metavar=('X', 'Y', 'Z', 'ALPHA', 'BETA', 'GAMMA'), help=text)


def build_parser():
    """Build the argument parser of the command line."""
    parser = argparse.ArgumentParser(
        prog='tau-haptics',
        description='Stiff virtual wall rendering on the TAU parallel haptic device.')
    verbs = parser.add_subparsers(dest='verb', required=True)
    model = verbs.add_parser('model', help='kinematic summary of the mechanism')
    model.add_argument('--urdf', help='URDF with loop closures (default: installed TAU)')
    model.add_argument('--json', action='store_true', help='print one JSON object')
    model.set_defaults(func=_cmd_model)
    lin = verbs.add_parser('linearize', help='state-space model at an operating point')
    lin.add_argument('--urdf', help='URDF with loop closures (default: installed TAU)')
    _pose_argument(lin, 'TCP pose (m, rad; roll-pitch-yaw), default home')
    lin.add_argument('--json', action='store_true', help='print one JSON object')
    lin.set_defaults(func=_cmd_linearize)
    des = verbs.add_parser('design', help='design a wall controller and check Table II')
    des.add_argument('--controller', choices=('lqr', 'pid'), required=True)
    des.add_argument('--urdf', help='URDF with loop closures (default: the parameter '
                                    "file's, else installed TAU)")
    _pose_argument(des, "operating point: TCP pose (m, rad) in the mechanism's workspace "
                        "(default the TCP's home)")
    des.add_argument('--params', help='ROS parameter file (default: installed config/'
                                      '<controller>.yaml)')
    des.add_argument('--json', action='store_true', help='print one JSON object')
    des.set_defaults(func=_cmd_design)
    exp = verbs.add_parser('experiment', help="the paper's experiment: Tables II and III")
    exp.add_argument('--ros', action='store_true',
                     help='run the nodes over ROS 2 and record rosbag2 files')
    exp.add_argument('--controller', choices=('lqr', 'pid', 'impedance', 'all'), default='all')
    exp.add_argument('--scenario', choices=('paper', 'touch'), default='paper',
                     help="'paper': the 5 N push on the wall held at a point (default); "
                          "'touch': the plane wall (wall_mode plane) approached at 50 mm/s, "
                          "pressed with 5 N, slid on for 10 mm and let go (with --ros: the "
                          "LQR and the PIDs through the nodes, computed from the bags)")
    exp.add_argument('--out', default='out', help='folder for bags and the figure (out/)')
    exp.add_argument('--figure', help='PNG of Figure 3 (default: in --out)')
    exp.add_argument('--sensing', choices=('ideal', 'realistic', 'both'), default='ideal',
                     help="the device: 'ideal' (the paper's, default), 'realistic' "
                          "(encoders, delay, friction, DAC, hand; the controllers of "
                          "config/*_realistic.yaml) or 'both', side by side")
    exp.add_argument('--wrench', type=float, nargs=6, metavar=('FX', 'FY', 'FZ', 'MX', 'MY',
                                                               'MZ'),
                     help='the push instead of the paper\'s (N, N m, at the TCP, world '
                          'axes), for the same 0.25 s')
    exp.add_argument('--urdf', help='URDF with loop closures (default: installed TAU), for '
                                    'every node')
    exp.add_argument('--params', help="one controller's parameter file (default: installed "
                                      "config/<controller>[_realistic].yaml, the joints and "
                                      "torque limit of --urdf's)")
    _pose_argument(exp, "the wall's TCP pose (m, rad) in the mechanism's workspace, the "
                        "device at rest there (default the TCP's home); with --scenario "
                        "touch the plane's pose, its z axis the outward normal (the user "
                        "starts 20 mm off it)")
    exp.add_argument('--move', type=float, nargs=6,
                     metavar=('X', 'Y', 'Z', 'ALPHA', 'BETA', 'GAMMA'),
                     help="the wall held at the TCP's home (or at --pose), then moved to "
                          "this TCP pose (m, rad) at 0.1 s, approached at setpoint_speed, "
                          "held and pushed there (exits 1 if it does not arrive or the push "
                          "fails Table II)")
    exp.add_argument('--gain-schedule', help='with --move: a gain schedule file (the '
                                             "'schedule' verb's) for the LQR's gains at the "
                                             'new pose (default: re-designed there)')
    exp.add_argument('--json', action='store_true', help='print one JSON object')
    exp.set_defaults(func=_cmd_experiment)
    sch = verbs.add_parser('schedule', help="the LQR's gain schedule over the workspace, "
                                            'to a file')
    sch.add_argument('--urdf', help="URDF with loop closures (default: the parameter file's, "
                                    'else installed TAU)')
    sch.add_argument('--params', help='LQR parameter file (default: installed config/lqr.yaml '
                                      "with the URDF's joints and torque limit)")
    sch.add_argument('--levels', type=int, default=2,
                     help='grid levels per pose coordinate, 2 or more (default 2: the box\'s '
                          '64 corners; 3: 729 designs)')
    sch.add_argument('--out', required=True, help='the schedule file to write (.npz)')
    sch.add_argument('--json', action='store_true', help='print one JSON object')
    sch.set_defaults(func=_cmd_schedule)
    bench = verbs.add_parser('bench', help='benchmarks, as ratios measured in one run')
    bench.add_argument('--urdf', help='URDF with loop closures (default: installed TAU)')
    bench.add_argument('--json', action='store_true', help='print one JSON object')
    bench.add_argument('--quick', action='store_true',
                       help='fewer repeats and round trips, 1 s lockstep (noisier; for tests)')
    bench.add_argument('--no-ros', action='store_true',
                       help='offline figures only (no node processes)')
    bench.set_defaults(func=_cmd_bench)
    flt = verbs.add_parser('faults', help='faults over ROS 2 mid-contact, and the recovery')
    flt.add_argument('--scenario', action='append',
                     choices=('sim_restart', 'controller_restart', 'linearizer_late',
                              'controller_stall'), help='run only this one (repeatable)')
    flt.add_argument('--out', default='out', help='folder for bags and logs (out/faults/)')
    flt.add_argument('--urdf', help='URDF with loop closures (default: installed TAU), the '
                                    "wall at the TCP's home")
    flt.add_argument('--params', help='a controller parameter file, for the scenarios of its '
                                      'controller (the others: the installed file)')
    flt.add_argument('--json', action='store_true', help='print one JSON object')
    flt.set_defaults(func=_cmd_faults)
    rob = verbs.add_parser('robustness', help='delay and encoder margins on the realistic '
                                              'device')
    rob.add_argument('--controller', choices=('lqr', 'pid', 'all'), default='all')
    rob.add_argument('--urdf', help='URDF with loop closures (default: installed TAU)')
    rob.add_argument('--params', help="one controller's parameter file (default: installed "
                                      "config/<controller>_realistic.yaml, the joints and "
                                      "torque limit of --urdf's)")
    rob.add_argument('--figure', help='PNG of the trade-off: stiffness, rest noise and '
                                      'spectral radius against delay')
    rob.add_argument('--json', action='store_true', help='print one JSON object')
    rob.set_defaults(func=_cmd_robustness)

    grid = verbs.add_parser('workspace', help='Table II at every pose of the workspace grid')
    grid.add_argument('--controller', choices=('lqr', 'pid', 'all'), default='all')
    grid.add_argument('--sensing', choices=('ideal', 'realistic'), default='ideal')
    grid.add_argument('--policy', choices=('redesign', 'home', 'scheduled'),
                      default='redesign',
                      help="the LQR's gains: designed on the model at each pose (default), "
                           "on home's, or interpolated from a schedule over the box's corners")
    grid.add_argument('--workers', type=int, help='local processes (default: every core)')
    grid.add_argument('--scheduler', help='address of a Dask scheduler (tcp://host:8786): '
                                          'run the cases there')
    grid.add_argument('--urdf', help='URDF with loop closures (default: installed TAU)')
    grid.add_argument('--params', help="one controller's parameter file")
    grid.add_argument('--figure', help='PNG of the failures over the grid')
    grid.add_argument('--json', action='store_true', help='print one JSON object')
    grid.set_defaults(func=_cmd_workspace)

    cmp = verbs.add_parser('compare', help='the impedance wall beside the LQR and the PIDs: '
                                           'largest stable stiffness, penetration under 5 N')
    cmp.add_argument('--sensing', choices=('ideal', 'realistic', 'all'), default='all')
    cmp.add_argument('--urdf', help='URDF with loop closures (default: installed TAU)')
    cmp.add_argument('--quick', action='store_true',
                     help='a coarser sweep (10 %% resolution, 1 s per stiffness), for tests')
    cmp.add_argument('--json', action='store_true', help='print one JSON object')
    cmp.set_defaults(func=_cmd_compare)

    soak = verbs.add_parser('soak', help='the three nodes in real time under load, pushed')
    soak.add_argument('--seconds', type=float, default=60.0, help='simulated s (default 60)')
    soak.add_argument('--load', type=int, default=2, help='busy processes beside the nodes')
    soak.add_argument('--load-nice', type=int, default=0, choices=range(0, 20),
                      metavar='0..19', help="the busy processes' niceness (default 0, the "
                                            "nodes' priority; 19: below the control loop)")
    soak.add_argument('--realtime-priority', type=int, default=None, choices=range(100),
                      metavar='0..99', help="SCHED_FIFO priority of tau_sim and "
                                            "wall_controller, as a real device's loop runs "
                                            "(default 50; 0: none)")
    soak.add_argument('--niceness', type=int, default=0, choices=range(-20, 20),
                      metavar='-20..19', help='niceness of tau_sim and wall_controller '
                                              '(default 0: as started)')
    soak.add_argument('--controller', choices=('lqr', 'pid', 'all', 'echo'), default='all',
                      help="'echo': the loop's floor, the bare echo node in the controller's "
                           "place (the bench's rt_echo_*)")
    soak.add_argument('--out', default='out', help='folder for the node logs (out/soak/)')
    soak.add_argument('--json', action='store_true', help='print one JSON object')
    soak.set_defaults(func=_cmd_soak)

    gold = verbs.add_parser('golden', help='record the golden bag of the regression test')
    gold.add_argument('--controller', choices=('lqr', 'pid'), default='pid')
    gold.add_argument('--urdf', help='URDF with loop closures, for every node (default: '
                                     'installed TAU)')
    gold.add_argument('--params', help='the controller\'s parameter file (default: installed '
                                       'config/<controller>.yaml, the joints and torque '
                                       "limit of --urdf's)")
    gold.add_argument('--steps', type=int, default=120, help='joint states to keep')
    gold.add_argument('--out', default='test/golden/pid_push')
    gold.set_defaults(func=_cmd_golden)
    draw = verbs.add_parser('draw', help='draw the mechanism at home (PNG)')
    draw.add_argument('--urdf', help='URDF with loop closures (default: installed TAU)')
    draw.add_argument('--out', required=True, help='PNG to write')
    draw.set_defaults(func=_cmd_draw)
    return parser


def main(argv=None):
    """Run the command line; return the exit status."""
    args = build_parser().parse_args(argv)
    from .mechanism import MechanismError
    try:
        return args.func(args)
    except (MechanismError, ValueError, FileNotFoundError) as err:
        print(f'tau-haptics: error: {err}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
