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
    print(f"Jacobian cond {summary['cond_home']:.2f} at home, {summary['cond_worst']:.2f} worst "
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
    print(f"Analytic vs finite differences: largest relative difference "
          f"{out['fd_vs_analytic_rel_err']:.2e}; {1e3 * out['seconds_analytic']:.2f} ms "
          f"analytic, {1e3 * out['seconds_fd']:.2f} ms finite differences")
    return 0


def _complex_list(values):
    return [[float(v.real), float(v.imag)] for v in values]


def design_report(kind, params_path=None, mech=None):
    """Design one controller and measure Table II; the JSON the ``design`` verb prints."""
    from .control.config import build_controller, load_params
    from .control.requirements import TABLE_II, evaluate
    from .linear import linearize
    from .mechanism import Mechanism
    from .resources import config_path, urdf_path
    params = load_params(params_path or config_path(f'{kind}.yaml'))
    if params['controller'] != kind:
        raise ValueError(f"{params_path}: sets controller {params['controller']!r}, "
                         f"not {kind!r}")
    if mech is None:
        mech = Mechanism.from_urdf(params['urdf'] or urdf_path())
    controller = build_controller(params, linearize(mech))
    result = evaluate(mech, controller)
    return {
        'controller': kind,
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
    report = design_report(args.controller, args.params)
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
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
    return 0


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
    lin.add_argument('--pose', type=float, nargs=6, metavar=('X', 'Y', 'Z', 'ALPHA', 'BETA',
                                                             'GAMMA'),
                     help='TCP pose (m, rad; roll-pitch-yaw), default home')
    lin.add_argument('--json', action='store_true', help='print one JSON object')
    lin.set_defaults(func=_cmd_linearize)
    des = verbs.add_parser('design', help='design a wall controller and check Table II')
    des.add_argument('--controller', choices=('lqr', 'pid'), required=True)
    des.add_argument('--params', help='ROS parameter file (default: installed config/'
                                      '<controller>.yaml)')
    des.add_argument('--json', action='store_true', help='print one JSON object')
    des.set_defaults(func=_cmd_design)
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
