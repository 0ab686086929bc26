"""Benchmarks of the hot paths, reported as ratios measured in one run.

The machines are shared and noisy, so absolute times mean little; what is reported is each
cost relative to the budget it must fit (the 1 ms control period) or to its alternative
(analytic vs finite-difference linearisation), all measured in the same process and run.
"""

import resource
import time

import numpy as np

from .control.config import build_controller, load_params
from .linear import linearize
from .resources import config_path
from .sim.device import VirtualDevice

__all__ = ['run_benchmarks']


def _best_of(fn, repeat, number):
    best = np.inf
    for _ in range(repeat):
        start = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - start) / number)
    return best


def run_benchmarks(mech, repeat=5):
    """Time linearisation, both control laws and the simulated device; return ratios."""
    t_analytic = _best_of(lambda: linearize(mech), repeat, 3)
    t_fd = _best_of(lambda: linearize(mech, method='fd'), repeat, 3)
    model = linearize(mech)
    out = {'linearize_analytic_s': t_analytic, 'linearize_fd_s': t_fd,
           'fd_over_analytic': t_fd / t_analytic}
    q0 = mech.q_home[mech.actuated_idx]
    qd = np.zeros(len(q0))
    for kind in ('lqr', 'pid'):
        controller = build_controller(load_params(config_path(f'{kind}.yaml')), model)
        controller.reset(q0)
        t_step = _best_of(lambda: controller.step(q0, qd, 0.0), repeat, 2000)
        out[f'{kind}_step_s'] = t_step
        out[f'{kind}_step_over_period'] = t_step / controller.period
    device = VirtualDevice(mech, 1e-3, 4)
    zero = np.zeros(len(q0))
    t_period = _best_of(lambda: device.advance(zero), repeat, 50)
    out['sim_period_s'] = t_period
    out['sim_real_time_factor'] = 1e-3 / t_period
    out['peak_rss_mb'] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return out
