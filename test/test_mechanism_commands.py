"""Commands that take a mechanism and a pose: ``design`` and ``experiment`` (offline).

``--urdf`` without ``--params`` takes the joints and torque limit from the URDF; ``--pose``
puts the operating point (the model, the wall, the device at rest, the step tests) at a
pose of the mechanism's workspace; ``design`` exits non-zero when Table II is not met,
with the JSON printed all the same.
"""

import json

import numpy as np
import pytest

from tau_haptics_ros import cli, kinematics
from tau_haptics_ros.sim.scenario import params_for, run_experiment

POSE = [0.02, -0.01, 0.015, 0.05, -0.03, 0.04]     # m, rad: off home, inside TAU's box


def _main(capsys, *argv):
    status = cli.main(list(argv))
    return status, capsys.readouterr()


def test_design_exits_non_zero_when_table_ii_is_not_met(capsys):
    # the PIDs at this pose: 1.3 mrad of TCP rotation under the push (Table II: 1 mrad)
    status, out = _main(capsys, 'design', '--controller', 'pid', '--pose', *map(str, POSE),
                        '--json')
    report = json.loads(out.out)
    assert status == 1 and report['meets_table_ii'] is False
    assert report['checks']['tcp_orientation'] is False
    assert report['pose'] == pytest.approx(POSE, abs=1e-12)
    # the LQR there meets it: 0
    status, out = _main(capsys, 'design', '--controller', 'lqr', '--pose', *map(str, POSE),
                        '--json')
    assert status == 0 and json.loads(out.out)['meets_table_ii'] is True


def test_design_of_another_mechanism_takes_its_joints_from_the_urdf(capsys, fourbar_path):
    status, out = _main(capsys, 'design', '--controller', 'lqr', '--urdf', str(fourbar_path),
                        '--json')
    report = json.loads(out.out)
    assert status == 0, out.err
    assert report['joint_names'] == ['crank_joint'] and report['urdf'] == str(fourbar_path)
    assert [s['joint'] for s in report['step']] == ['crank_joint']


def test_params_for_another_mechanism(tau, fourbar_path):
    from tau_haptics_ros.mechanism import Mechanism
    bar = Mechanism.from_urdf(fourbar_path)
    params = params_for(bar, 'pid')
    assert params['joint_names'] == ['crank_joint']
    assert params['torque_limit'] == 1.0                 # the URDF's effort limit
    assert params['urdf'] == str(fourbar_path)
    # TAU's own file is TAU's
    assert params_for(tau, 'pid')['joint_names'] == tau.actuated_joints


def test_the_experiment_at_a_pose_starts_at_rest_there(tau):
    record, loop = run_experiment(tau, 'lqr', pose=np.array(POSE))
    q_wall = kinematics.inverse_kinematics(tau, np.array(POSE))
    assert np.allclose(record['q'][0], q_wall[tau.actuated_idx], atol=1e-12)
    assert np.allclose(record['tcp'][0], POSE, atol=1e-9)
    assert np.allclose(loop.setpoint, q_wall[tau.actuated_idx], atol=1e-12)
    # before the push the device does not move (bumpless, at rest, gravity held)
    before = record['t'] < 0.05
    assert np.abs(record['q'][before] - record['q'][0]).max() < 1e-9
    # the push moves it, and the wall holds within Table II
    dev = np.abs(record['q'] - record['q'][0]).max()
    assert 1e-6 < dev < 1e-3


def test_experiment_refuses_a_pose_outside_the_workspace(capsys):
    status, out = _main(capsys, 'experiment', '--pose', '0.03', '0', '0', '0', '0', '0',
                        '--json')
    assert status == 2
    assert 'px = 0.03 m (limit +-0.025)' in out.err


def test_tau_sim_starts_at_its_initial_pose(tau):
    """tau_sim's ``initial_pose``: unset is home; a pose is solved; outside is refused, named."""
    from rclpy.parameter import Parameter
    from tau_haptics_ros.ros.tau_sim import initial_configuration
    unset = Parameter('initial_pose', Parameter.Type.NOT_SET)
    assert np.array_equal(initial_configuration(tau, unset), tau.q_home)
    q = initial_configuration(tau, Parameter('initial_pose', value=POSE))
    assert np.allclose(kinematics.tcp_pose(tau, q), POSE, atol=1e-9)
    with pytest.raises(ValueError, match=r'pz = 0.04 m \(limit \+-0.025\)'):
        initial_configuration(tau, Parameter('initial_pose',
                                             value=[0.0, 0.0, 0.04, 0.0, 0.0, 0.0]))
    with pytest.raises(ValueError, match='initial_pose: .*expected 6 numbers'):
        initial_configuration(tau, Parameter('initial_pose', value=[0.0, 0.0]))
