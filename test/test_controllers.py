"""The controller objects in detail: checks and their messages, bumpless resets, designs.

What the closed-loop tests (test_control.py) do not pin down: every entry point refuses a
malformed input naming it; a reset with the torque being applied continues it exactly, off
the set-point too; the designs follow their parameters (no silent default) and report them;
the PID's plants are the model's; the parameter files are read and checked as documented.
"""

import numpy as np
import pytest

from tau_haptics_ros import dynamics, kinematics
from tau_haptics_ros.control import ControllerError, LqrController, PidController
from tau_haptics_ros.control.config import (DEFAULTS, build_controller, load_params,
                                            lqr_weights, pid_targets, validate_params)
from tau_haptics_ros.control.lqr import LqrWeights
from tau_haptics_ros.control.pid import PidTargets, design_gains, siso_plants
from tau_haptics_ros.linear import linearize
from tau_haptics_ros.resources import config_path

KINDS = ['lqr', 'pid']
NAMES = list(DEFAULTS['joint_names'])


def _controller(kind, model):
    return build_controller(load_params(config_path(f'{kind}.yaml')), model)


def _shape_message(name):
    return f'{name}: expected 6 values ({NAMES}), got shape (5,)'


@pytest.mark.filterwarnings('ignore:overflow encountered:RuntimeWarning')   # 1e308 * 6
@pytest.mark.parametrize('kind', KINDS)
def test_every_entry_point_names_the_bad_input(model, kind):
    c = _controller(kind, model)
    q0 = model.q0
    good = np.zeros(6)
    calls = {
        'setpoint': [lambda v: c.reset(v), lambda v: c.track(v)],
        'q': [lambda v: c.reset(q0, q=v)],
        'qd': [lambda v: c.reset(q0, q=q0, qd=v, tau=good)],
        'tau': [lambda v: c.reset(q0, q=q0, qd=good, tau=v)],
        'feedforward': [lambda v: c.set_feedforward(v)],
    }
    for name, entries in calls.items():
        for call in entries:
            with pytest.raises(ValueError) as err:
                call(np.zeros(5))
            assert str(err.value) == _shape_message(name)
            bad = np.zeros(6)
            bad[4] = np.nan
            with pytest.raises(ValueError) as err:
                call(bad)
            assert str(err.value) == f'{name}: non-finite value in {bad.tolist()}'
            huge = np.full(6, 1e308)
            with pytest.raises(ValueError) as err:
                call(huge)
            assert str(err.value) == (f'{name}: values too large to be joint quantities '
                                      f'(their sum overflows): {huge.tolist()}')
    c.reset(q0)
    for name, args in (('q', (np.zeros(5), good)), ('qd', (q0, np.zeros(5)))):
        tau = c.step(*args, 0.0)
        assert c.fault == _shape_message(name)
        assert np.array_equal(tau, c.safe_torque())
    fresh = build_controller(load_params(config_path(f'{kind}.yaml')))
    with pytest.raises(ControllerError) as err:
        fresh.reset(q0)
    what = 'LQR has no gain' if kind == 'lqr' else 'PID has no gains'
    assert str(err.value) == f'{what} yet: design(model) first'


@pytest.mark.parametrize('kind', KINDS)
def test_a_controller_without_a_setpoint_commands_the_safe_torque(model, kind):
    c = _controller(kind, model)
    for call in (lambda: c.step(model.q0, np.zeros(6), 0.0),
                 lambda: c.law(model.q0, np.zeros(6), 0.0)):
        c.fault = None
        assert np.array_equal(call(), c.safe_torque())
        assert c.fault == 'no set-point: reset(setpoint) first'


@pytest.mark.parametrize('kind', KINDS)
def test_reset_with_the_applied_torque_continues_it_off_the_setpoint(model, kind):
    """Bumpless: at a state away from the set-point, moving, the first output is tau."""
    c = _controller(kind, model)
    setpoint = model.q0 + np.array([0.002, -0.001, 0.003, 0.0, -0.002, 0.001])
    q = model.q0 - np.array([0.001, 0.002, -0.001, 0.003, 0.0, -0.002])
    qd = np.array([0.01, -0.02, 0.0, 0.03, -0.01, 0.02])
    applied = np.array([0.3, -0.4, 0.5, -0.2, 0.1, 0.6])
    c.reset(setpoint, q=q, qd=qd, tau=applied)
    out = c.step(q, qd, 0.0)
    assert np.abs(out - applied).max() < 1e-9
    assert not c.saturated.any()
    # and with q alone, from rest, the first output is finite and within the limits
    c.reset(setpoint, q=q)
    out = c.step(q, np.zeros(6), 0.0)
    assert np.all(np.isfinite(out)) and np.abs(out).max() <= 2.0


def test_controller_arguments_are_checked_with_their_defaults(model):
    with pytest.raises(ControllerError) as err:
        PidController(NAMES, 0.0, 2.0)
    assert str(err.value) == 'period: expected a positive control period in s, got 0.0'
    with pytest.raises(ControllerError) as err:
        PidController(NAMES, 1e-3, [2.0, 2.0, 0.0, 2.0, 2.0, 2.0])
    assert str(err.value) == ('torque_limits: expected positive limits in N m, got '
                              '[2.0, 2.0, 0.0, 2.0, 2.0, 2.0]')
    small = PidController(NAMES, 1e-3, 0.5)                  # a limit below 1 N m is fine
    assert small.torque_limits.tolist() == [0.5] * 6 and small.torque_limits.dtype == float
    pid, lqr = PidController(NAMES, 1e-3, 2), LqrController(NAMES, 1e-3, 2)
    assert pid.targets == PidTargets() and lqr.weights == LqrWeights()
    assert pid.anti_windup is True and lqr.anti_windup is True
    assert pid.setpoint is None and pid.fault is None and lqr.gain is None
    assert pid.saturated.tolist() == [False] * 6
    # the safe torque is the feed-forward, clipped on both sides
    pid.set_feedforward([3.0, -3.0, 1.0, 0.0, -1.0, 2.5])
    assert pid.safe_torque().tolist() == [2.0, -2.0, 1.0, 0.0, -1.0, 2.0]


@pytest.mark.parametrize('make, message', [
    (lambda: PidTargets(natural_frequency=0.0),
     'PID target natural_frequency: expected a positive number, got 0.0'),
    (lambda: PidTargets(damping=float('inf')),
     'PID target damping: expected a positive number, got inf'),
    (lambda: PidTargets(b=1.5), 'PID set-point weight b: expected 0..1, got 1.5'),
    (lambda: PidTargets(c=float('nan')), 'PID set-point weight c: expected 0..1, got nan'),
    (lambda: LqrWeights(position=-1.0),
     'LQR weight position: expected a finite number >= 0, got -1.0'),
    (lambda: LqrWeights(integral=float('inf')),
     'LQR weight integral: expected a finite number >= 0, got inf'),
    (lambda: LqrWeights(effort=0.0), 'LQR weight effort: must be > 0, got 0.0'),
    (lambda: LqrWeights(setpoint_weight=1.5), 'LQR setpoint_weight: expected 0..1, got 1.5'),
])
def test_design_targets_and_weights_are_checked(make, message):
    with pytest.raises(ControllerError) as err:
        make()
    assert str(err.value) == message


def test_design_targets_and_weights_accept_their_edges():
    assert PidTargets(b=1.0, c=1.0).b == 1.0 and PidTargets(b=0.0).b == 0.0
    assert PidTargets(damping=0.5, pole_ratio=0.5, tracking_ratio=0.5).damping == 0.5
    assert LqrWeights(position=0.0, velocity=0.5, setpoint_weight=1.0).position == 0.0
    assert LqrWeights(effort=0.5).effort == 0.5


def test_pid_gains_of_a_plant_by_hand():
    """Kp = J w^2 (1 + 2 z a), Ki = J a w^3, Kd = J w (2 z + a) - d, Tt = sqrt(Ti Td)."""
    targets = PidTargets(natural_frequency=10.0, damping=0.5, pole_ratio=2.0)
    g = design_gains(targets, 1e-3, 1e-3)
    assert g.kp == pytest.approx(1e-3 * 100 * 3) and g.ki == pytest.approx(1e-3 * 2 * 1000)
    assert g.kd == pytest.approx(1e-3 * 10 * 3 - 1e-3)       # 0.029: a small Kd is fine
    assert g.tt == pytest.approx(np.sqrt((g.kp / g.ki) * (g.kd / g.kp)))
    assert (g.inertia, g.damping, g.b, g.c) == (1e-3, 1e-3, 0.5, 0.0)   # b, c: defaults
    # the damping that w needs exactly: Kd = 0 is refused
    with pytest.raises(ControllerError) as err:
        design_gains(targets, 1e-3, 1e-3 * 10 * 3)
    assert str(err.value) == ('PID: the plant damping 0.03 N m s/rad exceeds what w = 10 '
                              'rad/s needs (Kd = 0 <= 0)')


def test_pid_plants_are_the_models_inertia_and_damping(tau, model):
    """The SISO plant of each joint: the diagonals of S^T M S and S^T D S at the point."""
    inertia, damping = siso_plants(model)
    s = kinematics.tangent_basis(tau, tau.q_home)
    m_r = dynamics.reduced_mass_matrix(tau, tau.q_home)
    d_r = s.T @ np.diag(tau.model.damping) @ s
    assert np.allclose(inertia, np.diag(m_r), rtol=1e-9)
    assert np.allclose(damping, np.diag(d_r), rtol=1e-6) and np.all(damping > 0)


def test_gains_report_the_design(model):
    lqr, pid = _controller('lqr', model), _controller('pid', model)
    g = lqr.gains()
    assert g['weights'] == {'position': 1e8, 'velocity': 1e4, 'integral': 1e12, 'effort': 1.0,
                            'setpoint_weight': 0.0, 'discrete': True,
                            'reference_headroom': 0.0, 'tcp_weight': 0.0, 'tcp_length': 1.0}
    assert np.array_equal(np.hstack([g['K_position'], g['K_velocity'], g['K_integral']]),
                          lqr.gain) and np.array_equal(g['K'], lqr.gain)
    g = pid.gains()
    assert g['targets'] == {'natural_frequency': 100.0, 'damping': 0.78, 'pole_ratio': 1.1,
                            'b': 0.0, 'c': 0.0, 'filter_n': 20.0, 'tracking_ratio': 1.0,
                            'reference_headroom': 0.0}
    assert list(g['joints']) == NAMES
    inertia, damping = siso_plants(model)
    for i, name in enumerate(NAMES):
        joint = g['joints'][name]
        assert joint['inertia'] == inertia[i] and joint['damping'] == damping[i]
        assert joint['kp'] == pid.kp[i] and joint['kd'] == pid.kd[i]


def test_lqr_closed_loop_poles_are_in_1_per_s(model):
    """The discrete design's poles, mapped to continuous time: tens to thousands of 1/s."""
    poles = _controller('lqr', model).closed_loop_poles()
    assert np.all(np.isfinite(poles)) and poles.real.max() < -10
    assert -2e4 < poles.real.min() < -300
    assert np.all(np.diff(poles.real) >= 0)


def test_parameters_reach_the_designs():
    """Every lqr.* and pid.* parameter reaches the weights and targets (no silent default)."""
    params = {**DEFAULTS, 'lqr.position_weight': 2.0, 'lqr.velocity_weight': 3.0,
              'lqr.integral_weight': 4.0, 'lqr.effort_weight': 5.0,
              'lqr.setpoint_weight': 0.5, 'lqr.discrete': False,
              'pid.natural_frequency': 50.0, 'pid.damping': 0.9, 'pid.pole_ratio': 2.0,
              'pid.setpoint_weight_b': 0.25, 'pid.setpoint_weight_c': 0.75,
              'pid.derivative_filter_n': 8.0, 'pid.tracking_ratio': 3.0}
    assert lqr_weights(params) == LqrWeights(2.0, 3.0, 4.0, 5.0, 0.5, False)
    assert pid_targets(params) == PidTargets(50.0, 0.9, 2.0, 0.25, 0.75, 8.0, 3.0)
    c = build_controller({**params, 'period': 2e-3, 'torque_limit': 1.5, 'controller': 'pid'})
    assert c.period == 2e-3 and c.torque_limits.tolist() == [1.5] * 6 and c.kind == 'pid'
    assert build_controller(params, anti_windup=False).anti_windup is False


@pytest.mark.parametrize('change, message', [
    ({'bogus': 1}, f"unknown parameters ['bogus']; known: {sorted(DEFAULTS)}"),
    ({'joint_names': 'chain1_azimuth'},
     "joint_names: 'chain1_azimuth', expected a list of distinct joint names"),
    ({'joint_names': ['a', 'a']}, "joint_names: ['a', 'a'], expected a list of distinct joint "
                                  "names"),
    ({'joint_names': ['a', '']}, "joint_names: ['a', ''], expected a list of distinct joint "
                                 "names"),
    ({'joint_names': []}, 'joint_names: [], expected a list of distinct joint names'),
    ({'joint_names': ['a', 3]}, "joint_names: ['a', 3], expected a list of distinct joint "
                                "names"),
    ({'period': 'fast'}, "period: 'fast' is not a number, expected 0.0001..0.1 s"),
    ({'pid.damping': True}, 'pid.damping: True is not a number, expected 0.1..2'),
    ({'torque_limit': 60.0}, 'torque_limit: 60.0 is outside the accepted range 0.001..50 N m'),
    ({'pid.pole_ratio': 20.0}, 'pid.pole_ratio: 20.0 is outside the accepted range 0.1..10'),
    ({'state_timeout': float('nan')},
     'state_timeout: nan is outside the accepted range 0.001..10 s'),
])
def test_parameter_checks_name_the_parameter_value_and_range(change, message):
    with pytest.raises(ControllerError) as err:
        validate_params({**DEFAULTS, **change})
    assert str(err.value) == message


def test_parameter_files_are_read_as_ros_reads_them(tmp_path):
    path = tmp_path / 'p.yaml'
    # a leading slash on the node name, numbers PyYAML leaves as strings
    path.write_text('/wall_controller:\n  ros__parameters:\n    controller: pid\n'
                    '    lqr:\n      position_weight: 2.0e8\n    world_frame: base\n')
    params = load_params(path)
    assert params['controller'] == 'pid' and params['lqr.position_weight'] == 2e8
    assert params['world_frame'] == 'base' and params['period'] == DEFAULTS['period']
    path.write_text('linearizer:\n  ros__parameters:\n    method: fd\n')
    with pytest.raises(ControllerError) as err:
        load_params(path)
    assert str(err.value) == f'{path}: no "wall_controller: ros__parameters:" block'
    path.write_text('wall_controller:\n  parameters: {}\n')
    with pytest.raises(ControllerError) as err:
        load_params(path)
    assert str(err.value) == f'{path}: no "wall_controller: ros__parameters:" block'
    path.write_text('wall_controller:\n  ros__parameters:\n    world_frame: 1.0e3\n')
    assert load_params(path)['world_frame'] == '1.0e3'      # a string parameter stays one


def _ss_model(a, b):
    """Return a LinearModel of given (A, B), one joint per input (named j0, j1, ...)."""
    import control
    from tau_haptics_ros.linear import LinearModel
    a, b = np.atleast_2d(np.asarray(a, float)), np.atleast_2d(np.asarray(b, float))
    n = b.shape[1]
    return LinearModel(control.ss(a, b, np.eye(len(a)), np.zeros((len(a), n))),
                       [f'j{i}' for i in range(n)], np.zeros(n), np.zeros(n), np.zeros(n),
                       np.zeros(6))


def _pbh(model):
    """Run the controllability check of a one-joint controller; return its refusal or None."""
    c = PidController(model.joint_names, 1e-3, 1.0)
    try:
        c.check_model(model)
    except ControllerError as err:
        return str(err)
    return None


def test_controllability_is_judged_at_each_mode_relative_to_the_model():
    """PBH: rank [A - lam I, B] at each eigenvalue, relative to the model's scale.

    The singular values are compared with 1e-9 x the model's largest entry (at least 1).
    """
    def double_integrator(beta, scale_a=1.0):
        return _ss_model([[0.0, scale_a], [0.0, 0.0]], [[0.0], [beta]])
    assert _pbh(double_integrator(1.5e-9)) is None          # just above 1e-9: controllable
    assert 'not controllable' in _pbh(double_integrator(0.5e-9))
    # relative to the model's largest entry, A's or B's
    assert 'not controllable' in _pbh(double_integrator(1e-4, scale_a=1e6))
    big_b = _ss_model([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1e6]])
    big_b.sys.A[0, 1] = 1e-4                                 # the position barely moves
    assert 'not controllable' in _pbh(big_b)
    # a mode no input moves, away from zero: found at its own eigenvalue (-3), not at 3
    two = _ss_model([[-3.0, 0.0], [0.0, -1.0]], [[0.0], [1.0]])
    assert _pbh(two) == ('linear model: (A, B) is not controllable (the mode at eigenvalue '
                         '-3 1/s cannot be moved by the torques)')


def test_model_checks_name_what_is_wrong(model):
    c = _controller('pid', model)
    bad_a = _ss_model(model.A[:10, :10], model.B[:10])
    bad_a.joint_names[:] = NAMES
    from tau_haptics_ros.linear import LinearModel
    only_a = LinearModel(model.sys, NAMES, model.q0, model.tau0, None, None)
    only_a.sys = type(model.sys)(model.A[:10, :10], np.zeros((10, 6)), np.eye(10),
                                 np.zeros((10, 6)))
    with pytest.raises(ControllerError) as err:
        c.check_model(only_a)
    assert str(err.value) == ('linear model: expected A 12x12 and B 12x6 for 6 joints, got A '
                              '(10, 10) and B (10, 6)')
    nan = LinearModel(model.sys, NAMES, model.q0, model.tau0, None, None)
    a = model.A.copy()
    a[2, 3] = np.inf
    nan.sys = type(model.sys)(a, model.B, np.eye(12), np.zeros((12, 6)))
    with pytest.raises(ControllerError) as err:
        c.check_model(nan)
    assert str(err.value) == 'linear model: A or B has non-finite entries'


def test_checks_return_floats_and_limits_are_floats():
    c = PidController(NAMES, 1e-3, 2)                         # an integer limit
    assert c.torque_limits.dtype == float and c.saturated.dtype == bool
    checked = c.check('q', [0, 1, 2, 3, 4, 5])
    assert checked.dtype == float and checked.tolist() == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]


def test_lqr_setpoint_weight_splits_a_step_between_gain_and_integrator(tau):
    """With b = 0.5 a reset off the set-point, or a set-point moved, acts by b K_q only."""
    params = {**load_params(config_path('lqr.yaml')), 'lqr.setpoint_weight': 0.5}
    c = build_controller(params, linearize(tau))
    kq = np.split(c.gain, 3, axis=1)[0]
    r = np.zeros(6)
    e = np.array([1e-4, -2e-4, 0.0, 3e-4, 0.0, -1e-4])
    c.reset(r, q=r + e)                                       # from rest, off by e
    out = c.step(r + e, np.zeros(6), 0.0)
    assert np.allclose(out, c.feedforward - 0.5 * kq @ e, rtol=0, atol=1e-9)
    # two twins in one state; one has its set-point moved by delta: its next output differs
    # by b K_q delta, the rest of the step (1 - b) K_q delta having gone into its integrator
    twins = [build_controller(params, linearize(tau)) for _ in range(2)]
    for twin in twins:
        twin.reset(r, q=r + e)
        twin.step(r + e, np.zeros(6), 0.0)
    delta = np.array([0.0, 1e-4, 0.0, 0.0, -1e-4, 0.0])
    twins[1].track(r + delta)
    kept, moved = (twin.step(r + e, np.zeros(6), 0.001) for twin in twins)
    assert np.allclose(moved - kept, 0.5 * kq @ delta, rtol=0, atol=1e-9)
    # track before any reset just sets the set-point; a reset without qd takes it as zero
    fresh = build_controller(params, linearize(tau))
    fresh.track(r + delta)
    assert np.array_equal(fresh.setpoint, r + delta)
    fresh.reset(r, q=r + e, tau=np.full(6, 0.1))
    assert np.allclose(fresh.step(r + e, np.zeros(6), 0.0), 0.1, atol=1e-9)


def test_lqr_closed_loop_has_oscillating_modes(model):
    """Some closed-loop poles are complex pairs (up to 50 rad/s): kept complex, in 1/s."""
    poles = _controller('lqr', model).closed_loop_poles()
    assert np.abs(poles.imag).max() > 10
    assert np.allclose(np.sort_complex(poles[poles.imag > 1e-9].conj()),
                       np.sort_complex(poles[poles.imag < -1e-9]))


def test_model_checks_count_inputs_and_scale_small_models(model):
    """Five inputs for six joints are refused by shape; small models judged against 1e-9.

    A model of entries all below 1 is judged against the floor, 1e-9, not against its own
    largest entry.
    """
    import control
    from tau_haptics_ros.linear import LinearModel
    five = LinearModel(control.ss(model.A, model.B[:, :5], np.eye(12), np.zeros((12, 5))),
                       NAMES, model.q0, model.tau0, None, None)
    with pytest.raises(ControllerError) as err:
        _controller('pid', model).check_model(five)
    assert str(err.value) == ('linear model: expected A 12x12 and B 12x6 for 6 joints, got A '
                              '(12, 12) and B (12, 5)')
    small = _ss_model([[0.0, 0.5], [0.0, 0.0]], [[0.0], [7e-10]])
    assert 'not controllable' in _pbh(small)                 # 7e-10 <= 1e-9 x 1


# -- the sampled-data designs (issue 12): delay, Kalman estimate, realistic parameter files --

#: parameter changes over config/lqr.yaml giving each kind of delay-augmented LQR
AUGMENTED = {
    'delay line': {'delay_samples': 1},
    'kalman': {'lqr.estimator': 'kalman'},
    'kalman, delay 2, disturbance': {'lqr.estimator': 'kalman', 'delay_samples': 2,
                                     'lqr.disturbance_noise': 0.015},
}


def _augmented(model, name):
    return build_controller({**load_params(config_path('lqr.yaml')), **AUGMENTED[name]},
                            model)


@pytest.mark.parametrize('name', list(AUGMENTED))
def test_augmented_lqr_reset_with_the_applied_torque_continues_it(model, name):
    c = _augmented(model, name)
    q = model.q0 + np.array([1e-4, -2e-4, 0.0, 5e-5, 0.0, -1e-4])
    qd = np.array([0.01, 0.0, -0.02, 0.0, 0.005, 0.0])
    tau = np.array([0.5, -0.3, 0.2, 0.1, -0.6, 0.4])
    c.reset(model.q0, q, qd, tau)
    assert np.array_equal(c.inflight, np.tile(tau, (c.delay_samples, 1)))
    if c.estimator is not None:
        assert np.allclose(c.estimator.current[:12], np.concatenate([q - model.q0, qd]),
                           rtol=0, atol=1e-15)
        if c.estimator.nw:
            # the disturbance estimate: the constant torque holding still against tau
            assert np.allclose(c.estimator.current[12:], c.feedforward - tau)
    assert np.allclose(c.step(q, qd, 0.0), tau, rtol=0, atol=1e-9)
    # without the torque: from rest, the torques in flight at the feed-forward
    c.reset(model.q0)
    assert np.array_equal(c.inflight, np.tile(c.feedforward, (c.delay_samples, 1)))
    assert np.allclose(c.step(model.q0, np.zeros(6), 0.0), c.feedforward, rtol=0, atol=1e-12)


@pytest.mark.parametrize('make', [
    lambda model: _augmented(model, 'kalman'),
    lambda model: _augmented(model, 'kalman, delay 2, disturbance'),
    lambda model: _controller('pid', model),
    lambda model: build_controller(load_params(config_path('lqr_realistic.yaml')), model),
    lambda model: build_controller(load_params(config_path('pid_realistic.yaml')), model),
])
def test_position_only_designs_never_read_the_reported_velocity(model, make):
    """The Kalman LQR and the PIDs: any velocity, the same torques, bit for bit."""
    twins = [make(model), make(model)]
    for twin in twins:
        twin.reset(model.q0, model.q0, np.zeros(6), twin.feedforward)
    rng = np.random.default_rng(2)
    for k in range(50):
        q = model.q0 + rng.normal(0.0, 2e-5, 6)
        a = twins[0].step(q, np.zeros(6), k * 1e-3)
        b = twins[1].step(q, rng.normal(0.0, 10.0, 6), k * 1e-3)
        assert np.array_equal(a, b)


def test_augmented_lqr_tracks_a_moving_setpoint_in_its_estimate(model):
    params = {**load_params(config_path('lqr_realistic.yaml')), 'lqr.setpoint_weight': 1.0}
    c = build_controller(params, model)
    c.reset(model.q0, model.q0)
    c.step(model.q0, np.zeros(6), 0.0)
    before, xi = c.estimator.prior.copy(), c.xi.copy()
    delta = np.array([1e-4, 0.0, -1e-4, 0.0, 0.0, 2e-4])
    c.track(model.q0 + delta)
    assert np.allclose(c.estimator.prior[:6], before[:6] - delta, rtol=0, atol=1e-18)
    assert np.array_equal(c.estimator.prior[6:], before[6:])
    assert np.array_equal(c.xi, xi)                        # b = 1: nothing to the integrator


def test_augmented_lqr_keeps_its_saturated_outputs_in_flight(model):
    c = _augmented(model, 'kalman, delay 2, disturbance')
    c.reset(model.q0, model.q0)
    far = model.q0 + 0.05                                   # far enough to saturate
    out = c.step(far, np.zeros(6), 0.0)
    assert c.saturated.any() and np.abs(out).max() == 2.0
    assert np.array_equal(c.inflight[-1], out)              # what was sent, not what was asked
    assert not c.xi.any()                                   # integrator frozen (anti-windup)


def test_augmented_lqr_poles_and_gains_are_reported_and_accepted_by_the_loop(model):
    from tau_haptics_ros.control.loop import _check_stable
    c = build_controller(load_params(config_path('lqr_realistic.yaml')), model)
    poles = c.closed_loop_poles()
    # regulator (18 + 6 in flight) and estimator (18) poles, the deadbeat ones floored
    assert len(poles) == 42 and np.all(np.isfinite(poles)) and poles.real.max() < -10
    assert np.isclose(poles.real.min(), np.log(1e-12) / 1e-3)
    _check_stable(c)                                        # accepted
    # the nonzero ones are the sampled loop's own (separation principle)
    from tau_haptics_ros.control.sampled import closed_loop_matrix
    z = np.linalg.eigvals(closed_loop_matrix(model, c))
    zp = np.exp(poles * c.period)
    assert np.allclose(np.sort_complex(z[np.abs(z) > 1e-3]),
                       np.sort_complex(zp[np.abs(zp) > 1e-3]), rtol=0, atol=1e-9)
    g = c.gains()
    assert g['delay_samples'] == 1 and np.shape(g['K']) == (6, 24)
    assert np.shape(g['K_inflight']) == (6, 6) and np.shape(g['kalman_gain']) == (18, 6)
    assert g['estimator'] == {'kind': 'kalman', 'encoder_resolution': 2 * np.pi / (4096 * 80),
                              'process_noise': 0.26, 'disturbance_noise': 0.015}
    assert max(g['estimator_poles_abs']) < 1
    ideal = _controller('lqr', model).gains()
    assert ideal['delay_samples'] == 0 and ideal['estimator'] is None
    assert 'K_inflight' not in ideal and 'kalman_gain' not in ideal


def test_the_realistic_files_reach_the_designs():
    from tau_haptics_ros.control.config import kalman_settings
    from tau_haptics_ros.control.estimator import KalmanSettings
    lqr = build_controller(load_params(config_path('lqr_realistic.yaml')))
    assert lqr.delay_samples == 1 and not lqr.ideal
    assert lqr.estimator_settings == KalmanSettings(2 * np.pi / (4096 * 80), 0.26, 0.015)
    assert lqr_weights(load_params(config_path('lqr_realistic.yaml'))) == LqrWeights(
        8e6, 1.2e3, 7.5e10, 1.0, 0.0, True)
    pid = build_controller(load_params(config_path('pid_realistic.yaml')))
    assert pid.delay_samples == 1 and pid.targets == PidTargets(125.0, 0.77, 0.7, 0.0, 0.0,
                                                                12.0, 1.0)
    # the PIDs that hold before the LQR's first model are the realistic ones too
    fallback = {**load_params(config_path('lqr_realistic.yaml')), 'controller': 'pid'}
    assert pid_targets(fallback) == pid.targets
    assert kalman_settings(DEFAULTS) is None
    ideal = build_controller(load_params(config_path('lqr.yaml')))
    assert ideal.ideal and ideal.delay_samples == 0 and ideal.estimator_settings is None


@pytest.mark.parametrize('change, message', [
    ({'delay_samples': 1.5}, 'delay_samples: 1.5 is not a whole number, expected 0..10 '
                             'control periods'),
    ({'delay_samples': True}, 'delay_samples: True is not a whole number, expected 0..10 '
                              'control periods'),
    ({'delay_samples': 11}, 'delay_samples: 11 is outside the accepted range 0..10 control '
                            'periods'),
    ({'delay_samples': -1}, 'delay_samples: -1 is outside the accepted range 0..10 control '
                            'periods'),
    ({'lqr.estimator': 'ekf'}, "lqr.estimator: 'ekf', expected one of 'none', 'kalman'"),
    ({'encoder_resolution': 0.0}, 'encoder_resolution: 0.0 is outside the accepted range '
                                  '1e-09..0.1 rad'),
    ({'lqr.process_noise': 0.0}, 'lqr.process_noise: 0.0 is outside the accepted range '
                                 '1e-09..1000 N m'),
    ({'lqr.disturbance_noise': -0.5}, 'lqr.disturbance_noise: -0.5 is outside the accepted '
                                      'range 0..1000 N m'),
])
def test_sampled_design_parameters_are_checked(change, message):
    with pytest.raises(ControllerError) as err:
        validate_params({**DEFAULTS, **change})
    assert str(err.value) == message


def test_sampled_design_arguments_are_checked():
    with pytest.raises(ControllerError) as err:
        LqrController(NAMES, 1e-3, 2.0, delay_samples=-1)
    assert str(err.value) == ('delay_samples: expected a whole number of control periods >= 0, '
                              'got -1')
    with pytest.raises(ControllerError) as err:
        PidController(NAMES, 1e-3, 2.0, delay_samples=1.0)
    assert str(err.value) == ('delay_samples: expected a whole number of control periods >= 0, '
                              'got 1.0')
    with pytest.raises(ControllerError, match='expected KalmanSettings or None'):
        LqrController(NAMES, 1e-3, 2.0, estimator='kalman')
    with pytest.raises(ControllerError) as err:
        build_controller({**DEFAULTS, 'delay_samples': 1, 'lqr.discrete': False})
    assert str(err.value) == ('lqr.discrete: the delay-augmented design (delay_samples 1, '
                              'estimator none) is discrete only, got discrete = False')


def test_realistic_lqr_holds_the_wall_on_the_realistic_prototype(tau, model):
    """The nonlinear prototype under ``realistic`` (force at the TCP): Table II held.

    Counts, the driver's velocity, one period of delay, friction and the torque DAC: the
    realistic LQR meets Table II with >= 130 N/mm along z; the paper's LQR does not hold
    (issue 12).
    """
    from tau_haptics_ros.control.requirements import disturbance_metrics
    from tau_haptics_ros.sim.closed_loop import run_closed_loop
    from tau_haptics_ros.sim.device import WrenchProfile, device_config
    config = device_config('realistic', hand=None)
    q0 = tau.q_home[tau.actuated_idx]
    push = WrenchProfile.step(5.0, 0.3, 0.55)
    runs = {}
    for name in ('lqr_realistic.yaml', 'lqr.yaml'):
        c = build_controller(load_params(config_path(name)), model)
        c.reset(q0, q=q0)
        runs[name] = run_closed_loop(tau, c, 0.7, wrench=push, config=config)
    run = runs['lqr_realistic.yaml']
    after = run['t'] >= 0.25
    record = {'q': run['q'][after], 'tau': run['tau'][after], 'tcp': run['tcp'][after],
              'setpoint': q0}
    metrics = disturbance_metrics(record, 5.0, 2)
    assert all(metrics['disturbance_checks'].values()), metrics
    assert metrics['stiffness_n_per_mm'] >= 130
    rest = run['tau'][(run['t'] >= 0.1) & (run['t'] < 0.3)]
    assert np.sqrt(((rest - rest.mean(axis=0)) ** 2).mean(axis=0)).max() <= 0.25
    paper = runs['lqr.yaml']['tau'][(run['t'] >= 0.1) & (run['t'] < 0.3)]
    assert (np.abs(paper) >= 2.0 - 1e-9).mean() > 0.05          # chattering at the limits
    assert np.sqrt(((paper - paper.mean(axis=0)) ** 2).mean(axis=0)).max() > 0.5
