"""Loading mechanisms from URDF + loop closures, and refusing bad descriptions."""

import pathlib

import numpy as np
import pytest

from tau_haptics_ros import tau_design
from tau_haptics_ros.kinematics import closure_residual
from tau_haptics_ros.mechanism import Mechanism, MechanismError
from tau_haptics_ros.resources import urdf_path

TAU_JOINTS = ['chain1_azimuth', 'chain1_elevation', 'chain2_azimuth', 'chain2_elevation',
              'chain3_azimuth', 'chain3_elevation']


def test_tau_structure(tau):
    assert tau.actuated_joints == TAU_JOINTS
    assert tau.nv == 12 and tau.nc == 6 and len(tau.closures) == 2
    assert tau.mobility == 6
    assert np.all(tau.torque_limits == 2.0)
    # reflected rotor inertia (rotor x reduction^2) on actuated joints only
    reflected = tau_design.ROTOR_INERTIA * tau_design.REDUCTION ** 2
    assert np.allclose(tau.model.armature[tau.actuated_idx], reflected)
    assert np.all(tau.model.armature[tau.passive_idx] == 0)
    assert np.abs(closure_residual(tau, tau.q_home)).max() < 1e-10


def test_committed_urdf_is_the_generated_one():
    """urdf/tau.urdf must be what tau_design generates (no hand edits drift away)."""
    assert pathlib.Path(urdf_path()).read_text() == tau_design.tau_urdf()


def test_missing_file_is_named():
    with pytest.raises(FileNotFoundError, match='no_such.urdf'):
        Mechanism.from_urdf('/nonexistent/no_such.urdf')


def _edited(tmp_path, old, new, name='edited.urdf', source=None):
    text = pathlib.Path(source or urdf_path()).read_text()
    assert old in text
    path = tmp_path / name
    path.write_text(text.replace(old, new, 1))
    return path


def test_closure_with_unknown_link_is_named(tmp_path):
    path = _edited(tmp_path, '<link2 link="platform"', '<link2 link="platfrom"')
    with pytest.raises(MechanismError, match="platfrom"):
        Mechanism.from_urdf(path)


def test_mobility_mismatch_is_refused(tmp_path):
    # dropping one closure leaves mobility 9 with 6 actuators
    text = pathlib.Path(urdf_path()).read_text()
    start = text.index('<loop_closure name="chain3_ball"')
    end = text.index('</loop_closure>', start) + len('</loop_closure>')
    path = tmp_path / 'open.urdf'
    path.write_text(text[:start] + text[end:])
    with pytest.raises(MechanismError, match='mobility is 9.*6 joints are actuated'):
        Mechanism.from_urdf(path)


def test_too_few_actuators_is_refused():
    with pytest.raises(MechanismError, match='mobility is 6.*5 joints are actuated'):
        Mechanism.from_urdf(urdf_path(), actuated=TAU_JOINTS[:5])


def test_unknown_actuated_joint_is_named():
    with pytest.raises(MechanismError, match='chain9_azimuth'):
        Mechanism.from_urdf(urdf_path(), actuated=TAU_JOINTS[:5] + ['chain9_azimuth'])


def test_bad_closure_type_is_named(tmp_path):
    path = _edited(tmp_path, 'type="3d"', 'type="2d"')
    with pytest.raises(MechanismError, match="'2d'.*expected"):
        Mechanism.from_urdf(path)


def test_fourbar_loads(fourbar_path):
    fb = Mechanism.from_urdf(fourbar_path)
    assert fb.actuated_joints == ['crank_joint']
    assert fb.mobility == 1 and fb.nv == 3
    # a 3-D closure of a planar loop has rank 2: the out-of-plane row is identically zero
    assert fb.constraint_rank(fb.q_home) == 2
    assert np.abs(closure_residual(fb, fb.q_home)).max() < 1e-12
    assert fb.length_scale == 0.05
