"""The LQR's TCP weight: the TCP's deviation weighed beside the joints', anywhere in the box.

Q's position block is w_q (I + beta Jl^T Jl), Jl the TCP Jacobian at the operating point
with its translations over l (control/lqr.py). Checked against the quadratic form it
stands for; beta = 0 is the paper's design, bit for bit; a model rebuilt from ROS messages
(no Jacobian) gets the same design through the wall loop's mechanism; and at the box's
hardest corner on the realistic device, where the joint-space weights let the paper's push
turn the TCP by 3.75 mrad, config/lqr_realistic_workspace.yaml holds it within Table II.
"""

import dataclasses

import numpy as np
import pytest

from tau_haptics_ros import kinematics
from tau_haptics_ros.control.base import ControllerError
from tau_haptics_ros.control.config import build_controller, load_params
from tau_haptics_ros.control.loop import WallLoop
from tau_haptics_ros.control.lqr import LqrWeights
from tau_haptics_ros.control.requirements import TABLE_II
from tau_haptics_ros.linear import linearize
from tau_haptics_ros.resources import config_path
from tau_haptics_ros.sim import scenario

WORKSPACE = load_params(config_path('lqr_realistic_workspace.yaml'))
REALISTIC = load_params(config_path('lqr_realistic.yaml'))
#: the box's corner where the joint-space design turns the TCP most (README)
CORNER = np.array([0.025, 0.025, 0.025, -np.deg2rad(10), np.deg2rad(10), -np.deg2rad(10)])


@pytest.fixture(scope='module')
def corner_model(tau):
    return linearize(tau, tau.workspace.check(tau.tcp_home + CORNER))


def test_the_tcp_weight_is_the_quadratic_form_of_the_tcp_deviation(tau, corner_model):
    weights = LqrWeights(position=2.0, integral=3.0, tcp_weight=0.3, tcp_length=0.5)
    jac = corner_model.tcp_jacobian
    assert np.allclose(jac, kinematics.tcp_jacobian(tau, corner_model.q_full), rtol=0,
                       atol=1e-12)
    q_pos, q_int = weights.position_blocks(6, jac)
    rng = np.random.default_rng(1)
    for dq in rng.normal(size=(5, 6)):
        twist = jac @ dq
        form = dq @ dq + 0.3 * (twist[:3] @ twist[:3] / 0.5 ** 2 + twist[3:] @ twist[3:])
        assert dq @ q_pos @ dq == pytest.approx(2.0 * form, rel=1e-12)
        assert dq @ q_int @ dq == pytest.approx(3.0 * form, rel=1e-12)
    assert np.array_equal(q_pos, q_pos.T)
    # beta = 0: the joints alone, exactly the paper's blocks, no Jacobian needed
    plain = LqrWeights(position=2.0, integral=3.0)
    assert [np.array_equal(b, w * np.eye(6)) for b, w in
            zip(plain.position_blocks(6), (2.0, 3.0))] == [True, True]


def test_a_bad_tcp_weight_or_a_model_without_its_jacobian_is_refused_by_name(corner_model):
    with pytest.raises(ControllerError, match=r'tcp_weight: expected a number >= 0, got -1'):
        LqrWeights(tcp_weight=-1.0)
    with pytest.raises(ControllerError, match=r'tcp_length: expected a positive number'):
        LqrWeights(tcp_length=0.0)
    bare = dataclasses.replace(corner_model, tcp_jacobian=None, q_full=None)
    with pytest.raises(ControllerError, match=r'needs a finite TCP Jacobian of 6 x 6'):
        build_controller(WORKSPACE, bare)


def test_a_model_from_ros_messages_gets_the_jacobian_from_the_loops_mechanism(
        tau, corner_model):
    """The linearizer's messages carry A, B and the actuated joints only: same design."""
    loop = WallLoop(tau, WORKSPACE)
    loop.set_target_pose(tau.tcp_home + CORNER)
    loop.set_model(dataclasses.replace(corner_model, tcp_jacobian=None, q_full=None))
    direct = build_controller(WORKSPACE, corner_model)
    assert np.allclose(loop.controller.gain, direct.gain, rtol=1e-9,
                       atol=1e-9 * np.abs(direct.gain).max())


def test_without_a_tcp_weight_the_design_is_the_joint_space_one_bit_for_bit(corner_model):
    joint = build_controller({**WORKSPACE, 'lqr.tcp_weight': 0.0}, corner_model)
    alike = build_controller({**REALISTIC, 'lqr.reference_headroom': 0.5}, corner_model)
    assert np.array_equal(joint.gain, alike.gain)


def test_at_the_hardest_corner_the_tcp_weight_holds_the_orientation_on_the_realistic_device(
        tau):
    """The paper's push at the corner, through the hand: 3.75 mrad joint-space, < 1 with it."""
    pose = tau.workspace.check(tau.tcp_home + CORNER)
    rot = {}
    for name, params in (('joint', REALISTIC), ('tcp', WORKSPACE)):
        record, loop = scenario.run_experiment(tau, 'lqr', params=params, sensing='realistic',
                                               pose=pose)
        metrics = scenario.record_metrics(record)
        rot[name] = max(metrics['tcp_max_rot_rad'])
        assert not loop.faults
        if name == 'tcp':
            assert all(metrics['disturbance_checks'].values()), metrics['disturbance_checks']
            steps, checks = scenario.step_compliance(tau, loop, 'realistic')
            assert all(checks.values()), steps
    assert rot['joint'] > 3 * TABLE_II['tcp_orientation_rad']
    assert rot['tcp'] < TABLE_II['tcp_orientation_rad']
