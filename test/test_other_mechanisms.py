"""Other mechanisms than TAU: a five-bar of our own and a serial arm without closures.

``test/urdf/fivebar.urdf``: a planar five-bar in the vertical plane (two motors, two
passive elbows, one point closure), its base 0.2 m above the world origin, home at motor
angles of +-0.55 rad given alone in ``<home>`` (the elbows are solved for), its own
``<workspace>``. ``test/urdf/serial_arm.urdf``: a two-link arm, no closure, home at 0.4 and
-0.9 rad. On both, with no parameter file (the installed ones, their joints and torque
limit from the URDF): the model, the linearisation (analytic against finite differences),
both designs meeting Table II, and the offline experiment; Table III and Figure 3 follow
the number of joints.
"""

import pathlib

import numpy as np
import pytest

from tau_haptics_ros import kinematics
from tau_haptics_ros.cli import design_report, experiment_report
from tau_haptics_ros.linear import linearize, relative_difference
from tau_haptics_ros.mechanism import Mechanism
from tau_haptics_ros.sim.scenario import format_table_iii
from tau_haptics_ros.workspace import model_summary

URDF = pathlib.Path(__file__).resolve().parent / 'urdf'
MECHANISMS = {'fivebar': (URDF / 'fivebar.urdf', [0.55, -0.55], 1),
              'serial_arm': (URDF / 'serial_arm.urdf', [0.4, -0.9], 0)}


@pytest.fixture(scope='module', params=sorted(MECHANISMS))
def other(request):
    path, home, closures = MECHANISMS[request.param]
    return Mechanism.from_urdf(path), home, closures


def test_the_model_of_another_mechanism(other):
    mech, home, closures = other
    summary = model_summary(mech)
    assert summary['dof'] == 2 and summary['closures'] == closures
    assert mech.q_home[mech.actuated_idx].tolist() == home     # home angles are not zero
    assert summary['closure_residual'] < 1e-12
    assert np.linalg.norm(mech.tcp_home[:3]) > 0.03            # the TCP is off the origin
    assert np.array_equal(mech.workspace.centre, mech.tcp_home)


def test_the_fivebar_elbows_are_solved_from_the_motors_alone():
    bar = Mechanism.from_urdf(URDF / 'fivebar.urdf')
    elbows = bar.q_home[bar.passive_idx]
    assert np.all(np.abs(elbows) > 1.0)                 # far from the zero guess
    assert np.allclose(elbows, [-1.4271, 1.4271], atol=1e-4)   # symmetric, handle below
    assert abs(bar.tcp_home[0]) < 1e-12 and 0.03 < bar.tcp_home[2] < 0.05
    assert bar.workspace.half_sides.tolist() == [0.01] * 3     # its own <workspace>


def test_a_lower_mobility_mechanism_sets_its_own_pose_coordinates(other, tau):
    """Two motors set two pose coordinates: the grid and the set-points are on those."""
    mech, _, _ = other
    assert tau.task_axes == tuple(range(6)) and len(tau.workspace.grid()) == 729
    assert mech.task_axes == (0, 2)                 # x and z: both arms move in that plane
    # the pose rates' Jacobian against finite differences of the forward kinematics
    jac = kinematics.pose_rate_jacobian(mech, mech.q_home)
    h = 1e-7
    for j in range(2):
        dq = np.zeros(2)
        dq[j] = h
        ahead, back = (kinematics.forward_kinematics(mech, mech.q_home[mech.actuated_idx] + s * dq,
                                                     mech.q_home)[0] for s in (1, -1))
        assert np.allclose((ahead - back) / (2 * h), jac[:, j], atol=1e-6)
    poses = kinematics.workspace_poses(mech)
    # 3 x 3 over x and z: every one reached on the five-bar; the arm's three at z - 25 mm
    # lie beyond its reach (fully stretched, Newton stalls 8-11 mm short)
    assert len(poses) == {'fivebar.urdf': 9, 'serial_arm.urdf': 6}[pathlib.Path(
        mech.source).name]
    half = mech.workspace.half_sides[0]
    assert np.allclose(np.unique(poses[:, 0].round(9)), mech.tcp_home[0] + half * np.r_[-1, 0, 1])
    for pose in poses:
        q = kinematics.inverse_kinematics(mech, pose)
        assert np.allclose(kinematics.tcp_pose(mech, q), pose, atol=1e-9)
        assert np.abs(kinematics.closure_residual(mech, q)).max(initial=0) < 1e-10
    # a set-point names the coordinates it sets; the others follow (any value accepted)
    target = mech.tcp_home + [0.005, 0.3, -0.004, 0.2, -0.1, 0.3]
    q = kinematics.inverse_kinematics(mech, mech.workspace.check(target))
    assert np.allclose(kinematics.tcp_pose(mech, q)[[0, 2]], target[[0, 2]], atol=1e-9)
    with pytest.raises(ValueError, match=r'px = .* \(limit'):
        mech.workspace.check(mech.tcp_home + [0.03, 0, 0, 0, 0, 0])
    assert model_summary(mech)['workspace']['axes'] == ['px', 'pz']


def test_the_workspace_study_on_the_fivebar():
    """``workspace --urdf``: both controllers at every pose of its own (x, z) grid."""
    from tau_haptics_ros.studies.grid import run_grid
    report = run_grid(str(URDF / 'fivebar.urdf'), ['lqr', 'pid'], workers=1)
    assert report['poses'] == 9
    for kind in ('lqr', 'pid'):
        assert report['controllers'][kind]['meets'] == 9, report['controllers'][kind]


def test_the_linearisation_of_another_mechanism(other):
    mech, _, _ = other
    model = linearize(mech, check=True)
    assert model.A.shape == (4, 4) and model.B.shape == (4, 2)
    assert model.info['fd_vs_analytic_rel_err'] < 1e-6
    assert model.controllable_rank() == 4
    assert np.allclose(model.q0, mech.q_home[mech.actuated_idx])


@pytest.mark.parametrize('kind', ['lqr', 'pid'])
def test_both_designs_meet_table_ii_on_another_mechanism(other, kind):
    mech, _, _ = other
    report = design_report(kind, mech=mech)
    assert report['joint_names'] == mech.actuated_joints
    assert report['meets_table_ii'], report['checks']
    dist = report['disturbance']
    # the push moved the handle (a real measurement, not a vacuous pass) and it held
    assert 1e-6 < max(dist['tcp_max_dev_mm']) < 1.0
    assert 0.01 < max(dist['max_torque_nm']) < 2.0


def test_the_offline_experiment_on_another_mechanism(other, tmp_path):
    mech, _, _ = other
    report = experiment_report(['lqr', 'pid'], out_dir=tmp_path, urdf=str(mech.source))
    assert report['urdf'] == str(mech.source) and report['pose'] == mech.tcp_home.tolist()
    for entry in report['controllers'].values():
        assert entry['meets_table_ii'] and entry['stable'] and not entry['faults']
    # MIMO renders the stiffer wall here too
    c = report['controllers']
    assert c['lqr']['stiffness_n_per_mm'] > c['pid']['stiffness_n_per_mm']
    # Table III has two rows, ours only (the paper's are TAU's six joints)
    assert 'paper_table_iii' not in report
    text = format_table_iii(report['table_iii'], report.get('paper_table_iii'))
    assert len(text.splitlines()) == 2 + 2 and 'paper' not in text
    assert pathlib.Path(report['figure']).stat().st_size > 10_000


def test_a_wall_off_the_home_of_the_fivebar(tmp_path):
    """A set-point inside the five-bar's own box, reachable in its plane."""
    bar = Mechanism.from_urdf(URDF / 'fivebar.urdf')
    q = kinematics.solve_closure(bar, [0.6, -0.5], bar.q_home)
    pose = kinematics.tcp_pose(bar, q)
    assert bar.workspace.contains(pose) and not np.allclose(pose, bar.tcp_home)
    report = experiment_report(['lqr'], out_dir=tmp_path, urdf=str(bar.source), pose=pose)
    assert report['controllers']['lqr']['meets_table_ii']
    assert relative_difference(np.array(report['pose']), pose) < 1e-9


@pytest.mark.ros
def test_the_ros_experiment_on_the_fivebar(tmp_path):
    """The three nodes on the five-bar's URDF, recorded to a bag: the offline run's numbers.

    The linearizer serves the five-bar's model, the wall controller runs the installed LQR
    file with the five-bar's joints, tau_sim simulates the five-bar; the bag holds its two
    joints and agrees with the offline run.
    """
    from tau_haptics_ros.bag import record_from_bag
    bar = Mechanism.from_urdf(URDF / 'fivebar.urdf')
    report = experiment_report(['lqr'], ros=True, out_dir=tmp_path, urdf=str(bar.source))
    entry = report['controllers']['lqr']
    assert entry['missed_steps'] == 0 and entry['offline_agreement']['within_1pct_or_1e-7']
    assert entry['meets_table_ii']
    record = record_from_bag(entry['bag'], bar)
    assert record['joint_names'] == bar.actuated_joints
    assert np.allclose(record['q'][0], bar.q_home[bar.actuated_idx], atol=1e-12)
    offline = experiment_report(['lqr'], out_dir=tmp_path / 'offline', urdf=str(bar.source))
    assert max(entry['max_dev_rad']) == pytest.approx(
        max(offline['controllers']['lqr']['max_dev_rad']), rel=1e-6)


def test_the_robustness_study_on_the_fivebar():
    """The realistic device on the five-bar (its reductions from its URDF), one case."""
    from tau_haptics_ros.studies.robustness import robustness_report
    bar = Mechanism.from_urdf(URDF / 'fivebar.urdf')
    report = robustness_report(bar, ['lqr'], delays=(1,), scales=(1,))
    assert report['urdf'] == str(bar.source)
    (case,) = report['controllers']['lqr']['cases']
    assert case['stable'] and case['meets_table_ii'] and case['spectral_radius'] < 1
    assert 0.01 < case['rest_torque_rms_nm'] < 0.5      # the encoder limit cycle, not zero
    with pytest.raises(ValueError, match="one controller's"):
        robustness_report(bar, ['lqr', 'pid'], params='config/lqr_realistic.yaml')


def test_the_offline_benchmark_on_the_fivebar():
    """``bench --urdf``: the five-bar's own controllers and simulation are what is timed."""
    from tau_haptics_ros.bench import run_benchmarks
    bar = Mechanism.from_urdf(URDF / 'fivebar.urdf')
    r = run_benchmarks(bar, ros=False, quick=True)
    assert r['sim_rtf'] > 0 and r['sim_rtf_realistic'] > 0
    assert 0 < r['lqr_step_us'] and 0 < r['pid_step_us'] and r['linearize_fd_ms'] > 0


@pytest.mark.ros
def test_a_fault_on_the_fivebar_over_ros(tmp_path):
    """``faults --urdf``: the controller frozen mid-contact on the five-bar, then held again.

    The wall at the five-bar's TCP home (not the world origin), the three nodes on its URDF;
    under the 5 N push the PIDs hold it (every joint within HOLD_TOL of the wall for
    HOLD_STATES states, which run_fault waits for) before the stall and again after it,
    within the torque limit. As for TAU (test_ros_faults.py), the deviation during the
    stall is not bounded here: the device runs on the stale command for as many periods as
    the frozen controller misses, a count the machine's load sets (0.04 rad seen in one CI
    run, 1.2e-4 in another).
    """
    from tau_haptics_ros.ros.faults import HOLD_STATES, STALL_MISSES, run_fault
    bar = Mechanism.from_urdf(URDF / 'fivebar.urdf')
    r = run_fault('controller_stall', tmp_path, urdf=str(bar.source))
    assert r['controller'] == 'pid' and r['max_abs_torque'] <= r['torque_limit']
    assert r['sim_status']['missed_steps'] >= STALL_MISSES and r['held_steps'] >= STALL_MISSES
    assert r['controller_status']['mode'] == 'holding' and r['states'] > HOLD_STATES
