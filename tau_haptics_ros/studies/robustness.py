# Robustness of the wall controllers on the realistic device: delay and encoder resolution.
#
# Each controller (designed for the realistic device, config/<kind>_realistic.yaml, for one
# period of delay) runs the experiment's push on the nonlinear virtual prototype under the
# ``realistic`` preset with the delay d = 0..5 periods at the nominal encoder, and with the
# encoder s = 1, 2, 4, 8 times coarser (4096 / s counts per motor revolution) at one period of
# delay. Beside each simulation, the spectral radius of the linear sampled closed loop
# (plant, delay, estimator, controller; control/sampled.py) at that delay predicts it:
# rho < 1 stable. The linear loop knows no friction: the same delay sweep runs again without
# the preset's Coulomb friction, where the prediction must hold exactly; with it, friction's
# stiction damps a small oscillation the linear loop lets grow. The margins:
#
#   delay_margin_samples   the largest d such that every delay 0..d was stable (nominal encoder)
#   encoder_margin         the coarsest s such that every s' <= s was stable (1 period of delay)
"""Delay and encoder margins of the wall controllers on the realistic device (``robustness``)."""


from ..control.requirements import TABLE_II
from ..control.sampled import spectral_radius
from ..sim import scenario
from ..sim.sensing import PRESETS, device_config

__all__ = ['DELAYS', 'ENCODER_SCALES', 'robustness_case', 'robustness_report']

DELAYS = (0, 1, 2, 3, 4, 5)
ENCODER_SCALES = (1, 2, 4, 8)


def robustness_case(mech, kind, delay_samples, encoder_scale, model=None, params=None,
                    friction=True):
    """One case: the realistic device with this delay and encoder; the push on it.

    ``friction`` False takes the preset's Coulomb friction out (the linear loop's world).

    Returns
    -------
    dict
        ``delay_samples``, ``encoder_scale``, ``stable`` (the simulation:
        :func:`~tau_haptics_ros.sim.scenario.realism_metrics`), ``spectral_radius`` (the
        linear sampled loop at that delay), ``max_dev_rad``, ``stiffness_n_per_mm``,
        ``rest_torque_rms_nm``, ``meets_table_ii`` (disturbance part), ``faults``.
    """
    from ..linear import linearize
    base = PRESETS['realistic']
    counts = max(1, int(round(base.encoder_counts_per_rev / encoder_scale)))
    config = device_config('realistic', delay_samples=int(delay_samples),
                           encoder_counts_per_rev=counts, coulomb_friction=bool(friction))
    model = linearize(mech) if model is None else model
    params = scenario.params_for(mech, kind, 'realistic') if params is None else params
    record, loop = scenario.run_experiment(mech, kind, params=params, model=model,
                                           sensing=config)
    metrics = scenario.record_metrics(record)
    realism = scenario.realism_metrics(record, loop)
    controller = loop.controller
    rho = float(spectral_radius(linearize(mech, loop.q_full) if kind == 'pid' else model,
                                controller, delay_samples=int(delay_samples)))
    return {'delay_samples': int(delay_samples), 'encoder_scale': int(encoder_scale),
            'encoder_counts_per_rev': counts, 'stable': realism['stable'],
            'spectral_radius': rho, 'max_dev_rad': float(max(metrics['max_dev_rad'])),
            'stiffness_n_per_mm': metrics['stiffness_n_per_mm'],
            'rest_torque_rms_nm': realism['rest_torque_rms_nm'],
            'meets_table_ii': bool(all(metrics['disturbance_checks'].values())),
            'saturated_fraction': realism['saturated_fraction'],
            'faults': realism['faults']}


def _margin(cases, key, values):
    best = None
    for value in values:
        case = next(c for c in cases if c[key] == value)
        if not case['stable']:
            break
        best = value
    return -1 if best is None else best


def robustness_report(mech, kinds=('lqr', 'pid'), delays=DELAYS, scales=ENCODER_SCALES,
                      progress=None, params=None):
    """Every case of both sweeps for each controller, and the margins they give.

    Returns
    -------
    dict
        Per controller: ``delay_margin_samples``, ``encoder_margin`` (the realistic device),
        ``predicted_delay_margin_samples`` (from the spectral radii),
        ``delay_margin_without_friction_samples`` and ``prediction_holds_without_friction``
        (the simulation without friction and the spectral radius agree on stability at
        every delay), ``cases`` (see :func:`robustness_case`).

    ``params``: a parameter file for the one controller of ``kinds`` (default the installed
    ``config/<kind>_realistic.yaml``, with ``mech``'s joints and torque limit).
    """
    from ..linear import linearize
    say = progress or (lambda line: None)
    kinds = list(kinds)
    if params is not None and len(kinds) != 1:
        raise ValueError(f"a parameter file is one controller's: choose one of {kinds}")
    model = linearize(mech)
    out = {'preset': 'realistic', 'table_ii': TABLE_II, 'urdf': str(mech.source),
           'controllers': {}}
    for kind in kinds:
        kind_params = scenario.params_for(mech, kind, 'realistic', params)
        cases = []
        for d in delays:
            case = robustness_case(mech, kind, d, 1, model, kind_params)
            bare = robustness_case(mech, kind, d, 1, model, kind_params, friction=False)
            case['stable_without_friction'] = bare['stable']
            cases.append(case)
            say(f"{kind}: delay {d}, encoder x1: stable {case['stable']} (without friction "
                f"{bare['stable']}), rho {case['spectral_radius']:.4f}")
        for s in scales:
            if s == 1 and 1 in delays:
                continue          # the nominal case, run above at delay 1
            cases.append(robustness_case(mech, kind, 1, s, model, kind_params))
            say(f"{kind}: delay 1, encoder x{s}: stable {cases[-1]['stable']}")
        by_delay = [c for c in cases if c['encoder_scale'] == 1]
        by_scale = [c for c in cases if c['delay_samples'] == 1]
        predicted = _margin([{**c, 'stable': c['spectral_radius'] < 1} for c in by_delay],
                            'delay_samples', delays)
        bare = _margin([{**c, 'stable': c['stable_without_friction']} for c in by_delay],
                       'delay_samples', delays)
        out['controllers'][kind] = {
            'delay_margin_samples': _margin(by_delay, 'delay_samples', delays),
            'encoder_margin': _margin(by_scale, 'encoder_scale', scales),
            'predicted_delay_margin_samples': predicted,
            'delay_margin_without_friction_samples': bare,
            'prediction_holds_without_friction': all(
                (c['spectral_radius'] < 1) == c['stable_without_friction'] for c in by_delay),
            'cases': cases,
        }
    return out
