"""The integral in encoder counts: the loop comes to rest between two counts.

On the realistic device the set-point lies between two encoder counts (offset 0.5): the
integral of the measured error never settles, the joint steps to the next count and back,
and the motors chatter at rest (the torque noise issue 12 measures). With
``integral_in_counts`` the integral rests while the joint reads a count next to the
set-point, and the loop stops still, with the wall as stiff.
"""

import numpy as np
import pytest

from tau_haptics_ros.control.base import Controller
from tau_haptics_ros.control.config import ControllerError, build_controller, validate_params
from tau_haptics_ros.sim import scenario
from tau_haptics_ros.sim.sensing import device_config

COUNT = 2 * np.pi / (4096 * 80)


def test_the_integral_rests_within_half_a_count_of_the_setpoint():
    c = Controller(['a', 'b', 'c', 'd'], 1e-3, 2.0)
    e = np.array([0.49, -0.5, -0.51, 2.4]) * COUNT
    assert c.integral_error(e) is e                       # the paper's law: as measured
    c.integral_quantum = COUNT
    # the neighbours of a set-point half-way between two counts read +-0.5: both at rest
    assert np.array_equal(c.integral_error(e), np.array([0.0, 0.0, -0.51, 2.4]) * COUNT)


def test_the_parameter_is_a_bool_and_reaches_both_controllers(tau):
    with pytest.raises(ControllerError, match="integral_in_counts: 'yes', expected true or "
                                              "false"):
        validate_params({'integral_in_counts': 'yes'})
    for kind in ('lqr', 'pid'):
        params = scenario.params_for(tau, kind, 'realistic')
        assert build_controller(params).integral_quantum == pytest.approx(COUNT, rel=1e-12)
        params = {**params, 'integral_in_counts': False}
        assert build_controller(params).integral_quantum is None


@pytest.mark.parametrize('kind', ['lqr', 'pid'])
def test_between_two_counts_the_loop_comes_to_rest_and_the_wall_is_as_stiff(tau, kind):
    device = device_config('realistic', encoder_offset=0.5)
    out = {}
    for counts in (False, True):
        params = {**scenario.params_for(tau, kind, 'realistic'), 'integral_in_counts': counts}
        record, loop = scenario.run_experiment(tau, kind, params=params, sensing=device)
        metrics = scenario.record_metrics(record)
        out[counts] = {**metrics, **scenario.realism_metrics(record, loop)}
        assert all(metrics['disturbance_checks'].values()), (counts, metrics)
        assert out[counts]['stable']
    assert out[False]['rest_torque_rms_nm'] > 0.05           # the limit cycle at rest
    assert out[True]['rest_torque_rms_nm'] < 1e-3            # still
    # the push is resisted as before: stiffness within 10 %, deviations within a count
    assert out[True]['stiffness_n_per_mm'] == pytest.approx(out[False]['stiffness_n_per_mm'],
                                                            rel=0.1)
    assert max(out[True]['max_dev_rad']) < max(out[False]['max_dev_rad']) + 2 * COUNT
