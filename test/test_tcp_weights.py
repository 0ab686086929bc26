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
from tau_haptics_ros.control.requirements import TABLE_II, step_directions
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
    """The paper's push at the corner, through the hand: 3.75 mrad joint-space, < 1 with it.

    The 5 N push through the hand (0.3 kg, 500 N/m, 5 N s/m: damping ratio 0.2) overshoots
    to about 7.85 N on the handle; holding the handle still against that takes
    tau0 - J^T F = 1.43 N m of chain1_azimuth (1.37 beyond its friction: the torque floor),
    within the 2 N m motors. Every check but the torque limit is met, the steps too; the
    limit is the controller's (its rest noise on that load), not the device's (README).
    """
    pose = tau.workspace.check(tau.tcp_home + CORNER)
    rot = {}
    for name, params in (('joint', REALISTIC), ('tcp', WORKSPACE)):
        record, loop = scenario.run_experiment(tau, 'lqr', params=params, sensing='realistic',
                                               pose=pose)
        metrics = scenario.record_metrics(record)
        rot[name] = max(metrics['tcp_max_rot_rad'])
        assert not loop.faults
        if name == 'tcp':
            checks = metrics['disturbance_checks']
            assert checks['joint_deviation'] and checks['tcp_position'], checks
            steps, step_checks = scenario.step_compliance(tau, loop, 'realistic')
            assert all(step_checks.values()), steps
            handle = np.asarray(record['tcp_wrench'])
            peak = handle[:, 2].argmax()
            assert 7.0 < handle[peak, 2] < 8.5                  # 5 N through the hand
            model = linearize(tau, pose)
            hold = np.abs(model.tau0 - model.tcp_jacobian.T @ handle[peak])
            floor = scenario.torque_floor(tau, loop.q_full, sensing='realistic')
            # the floor's largest joint is the peak's (the hand's force against the handle)
            assert floor.max() == pytest.approx(hold.max() - tau.friction.max(), abs=0.02)
            assert floor.max() < 0.75 * float(params['torque_limit'])   # within the motors
            assert (np.abs(record['tau']).max(axis=0) >= floor).all()
    assert rot['joint'] > 3 * TABLE_II['tcp_orientation_rad']
    assert rot['tcp'] < TABLE_II['tcp_orientation_rad']


def test_near_a_closure_singularity_a_step_leaves_the_designs_stable_region(tau):
    """[-25, +25, -25 mm; +10, -10, -10 deg]: the step out of the box the realistic LQR fails.

    chain2_azimuth's +0.01 rad step of Table II takes the passive joints' closure Jacobian
    from a condition number of 29 (8.2 at home) to 81: the linear model there differs from
    the one at the pose by 6.8x in A's largest entry, and the sampled loop designed at the
    pose is unstable on it (spectral radius 1.009 joint-space, 1.022 with the TCP weight),
    the largest of the 12 step ends' (next: chain2_elevation's +step, 0.995 and 1.001).
    That step's end lies 6.8 deg outside the box, a set-point the wall loop refuses; Table
    II's step there goes down (step_directions), where the design stays stable.
    """
    from tau_haptics_ros.control import sampled
    pose = tau.workspace.check(tau.workspace.centre + tau.workspace.limits
                               * np.array([-1, 1, -1, 1, -1, -1]))
    model = linearize(tau, pose)

    def cond(q):
        return np.linalg.cond(kinematics.closure_jacobian(tau, q)[:, tau.passive_idx])

    assert 25 < cond(model.q_full) < 35 and cond(tau.q_home) < 10
    for params in (REALISTIC, WORKSPACE):
        controller = build_controller(params, model)
        assert sampled.spectral_radius(model, controller, 1) < 0.95
        radius = {}
        for j in range(6):
            for sign in (1, -1):
                q = model.q_full.copy()
                q[tau.actuated_idx[j]] += sign * 0.01
                radius[j, sign] = sampled.spectral_radius(linearize(tau, q), controller, 1)
        assert radius[2, 1] > 1.0 and radius[2, 1] == max(radius.values())
        assert sum(v > 1.0 for v in radius.values()) <= 2         # chain2 up, chain2_elevation
        assert radius[2, -1] < 1.0        # the step toward the box: the one Table II takes
    q = model.q_full.copy()
    q[tau.actuated_idx[2]] += 0.01
    assert cond(kinematics.solve_closure(tau, q[tau.actuated_idx], q)) > 70
    assert step_directions(tau, model.q_full)[2] == -1.0


@pytest.mark.ros
@pytest.mark.timeout(600)
def test_over_ros_the_tcp_weighted_lqr_at_the_corner_is_the_offline_one(tau, tmp_path):
    """Run the three nodes at the corner: the bag is the offline run, count for count.

    The linearizer's model has no Jacobian; the node's loop computes it. The torques agree
    within 1e-6 N m, not to the bit: the node's Jacobian comes from its own closure solve of
    the model's joint positions (and the LQR's design from it), the offline one from the
    linearisation's configuration.
    """
    from tau_haptics_ros.bag import record_from_bag
    from tau_haptics_ros.ros.experiment import run_ros_experiment, sim_push_args
    pose = tau.workspace.check(tau.tcp_home + CORNER)
    push = scenario.push_of('realistic')
    run = run_ros_experiment('lqr', tmp_path, config_path('lqr_realistic_workspace.yaml'),
                             sim_args=sim_push_args(push, 'realistic'), pose=pose)
    assert run['missed_steps'] == 0
    record = record_from_bag(run['bag'], tau)
    offline, _ = scenario.run_experiment(tau, 'lqr', params=WORKSPACE, sensing='realistic',
                                         pose=pose)
    assert np.array_equal(record['q'], offline['q_meas'])
    diff = np.abs(record['tau'] - offline['tau']).max(axis=1)
    assert diff.max() < 1e-6, (np.nonzero(diff > 1e-9)[0][:5], diff.max())
