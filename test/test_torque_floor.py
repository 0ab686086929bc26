"""The torque floor: what holding the wall still through the push takes of the motors.

A lower bound for any controller that keeps the TCP still (sim/scenario.torque_floor): the
simulated controllers never command less, and the hand's share of it is the step response
of a mass-spring-damper against a fixed handle.
"""

import control
import numpy as np
import pytest

from tau_haptics_ros import dynamics
from tau_haptics_ros.sim import scenario
from tau_haptics_ros.sim.hand import HandModel, held_handle_force
from tau_haptics_ros.sim.sensing import device_config

CORNER = np.array([0.025, 0.025, 0.025, -0.17453292519943295, 0.17453292519943295,
                   -0.17453292519943295])


def test_a_hand_on_a_held_handle_is_its_step_response():
    hand = HandModel()
    m, k, b = hand.mass, hand.stiffness, hand.damping
    period, steps = 1e-3, 400
    force = held_handle_force(hand, lambda t: [0.0, 0.0, 5.0], steps, period, 16)
    fine = 16
    t = np.arange((steps + 1) * fine + 1) * period / fine
    # F_c / F_u = (b s + k) / (m s^2 + b s + k), from rest (python-control), the mean over
    # each period by the trapezoid rule
    y = np.asarray(control.step_response(control.tf([b, k], [m, b, k]), t).outputs)
    mid = 0.5 * (y[:-1] + y[1:])
    exact = mid.reshape(steps + 1, fine).mean(axis=1)
    assert np.abs(force[:, :2]).max() == 0.0
    assert force[:, 2].max() == pytest.approx(5.0 * exact.max(), rel=2e-3)
    assert force[:, 2].max() > 1.5 * 5.0            # the underdamped hand overshoots 50 %
    assert np.abs(force[:, 2] - 5.0 * exact).max() < 0.02


def test_without_a_hand_the_floor_is_the_equilibrium_before_and_in_the_push(tau):
    floor = scenario.torque_floor(tau, tau.q_home)
    rest = dynamics.equilibrium_torque(tau, tau.q_home)
    pushed = dynamics.equilibrium_torque(tau, tau.q_home, [0, 0, scenario.PUSH['force_n'],
                                                           0, 0, 0])
    assert np.allclose(floor, np.maximum(np.abs(rest), np.abs(pushed)), atol=1e-12)


def test_friction_holds_its_share_of_the_floor(tau):
    with_friction = scenario.torque_floor(tau, tau.q_home, sensing='realistic')
    without = scenario.torque_floor(
        tau, tau.q_home, sensing=device_config('realistic', coulomb_friction=False))
    assert np.allclose(with_friction, np.maximum(without - tau.friction, 0.0), atol=1e-12)
    assert (without > with_friction).any()


@pytest.mark.parametrize('sensing', ['ideal', 'realistic'])
@pytest.mark.parametrize('kind', ['lqr', 'pid'])
def test_no_controller_holds_the_wall_on_less_than_the_floor(tau, kind, sensing):
    pose = CORNER if sensing == 'realistic' else None
    record, loop = scenario.run_experiment(tau, kind, sensing=sensing, pose=pose)
    floor = scenario.torque_floor(tau, loop.q_full, sensing=sensing)
    torque = np.abs(record['tau']).max(axis=0)
    # the TCP moves by less than Table II's 1 mm: the hand pushes within k x 1 mm of it
    assert (torque >= 0.97 * floor).all(), (torque, floor)
    assert np.max(floor) > 0.1


def test_the_experiment_reports_the_floor_at_the_wall(tau):
    from tau_haptics_ros.cli import experiment_report
    report = experiment_report(['lqr'], out_dir='out/test_torque_floor', sensing='realistic',
                               pose=CORNER)
    _, q_full = scenario.wall_configuration(tau, CORNER)
    assert report['torque_floor_nm'] == scenario.torque_floor(tau, q_full,
                                                              sensing='realistic').tolist()
    # the hardest corner's push needs 1.37 N m of chain1_azimuth: within the 2 N m motor
    assert 1.2 < max(report['torque_floor_nm']) < 1.6
