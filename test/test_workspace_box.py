"""The workspace belongs to the mechanism: the URDF's <workspace>, around the TCP's home.

The box of set-points is read from the URDF (a documented default without one), centred on
the TCP's pose at home (not the world origin), compared with a tolerance (the grid the
package reports around a home 1e-13 off the origin was refused at 665 of 729 poses); a
parameter may narrow it, never widen it. A ``<home>`` may list only the actuated joints.
"""

import pathlib
import re

import numpy as np
import pytest

from loops import wall_loop
from tau_haptics_ros import kinematics
from tau_haptics_ros.control.base import ControllerError
from tau_haptics_ros.mechanism import Mechanism, MechanismError
from tau_haptics_ros.resources import urdf_path
from tau_haptics_ros.workspace import model_summary


def _variant(tmp_path, source, old, new, name='variant.urdf'):
    text = pathlib.Path(source).read_text()
    assert old in text
    path = tmp_path / name
    path.write_text(text.replace(old, new))
    return path


def test_the_package_accepts_every_pose_of_its_own_grid(tau, model):
    grid = tau.workspace.grid()
    assert len(grid) == 729 and model_summary(tau)['workspace_poses'] == 729
    assert np.abs(tau.tcp_home).max() > 0          # computed: 1e-13 off the origin, not 0
    loop = wall_loop(tau, model, 'lqr')
    assert all(loop.workspace.contains(pose) for pose in grid)
    # and set-points there are held: a sample of the grid's corners, through the loop
    corners = tau.workspace.grid(levels=2)
    for pose in corners[::9]:
        assert loop.set_target_pose(pose)
        assert np.allclose(kinematics.tcp_pose(tau, loop.q_full), pose, atol=1e-9)
    # just outside a face by more than the tolerance: refused, the limit named
    outside = grid[-1] + np.array([1e-6, 0, 0, 0, 0, 0])
    with pytest.raises(ValueError, match=r'px = 0.025001 m \(limit \+-0.025\)'):
        loop.set_target_pose(outside)


def test_the_box_is_centred_on_the_tcp_home_of_a_mechanism_off_the_origin(fourbar_path):
    bar = Mechanism.from_urdf(fourbar_path)
    home = bar.tcp_home
    assert np.linalg.norm(home[:3]) > 0.05      # the four-bar's TCP is 0.1 m from the origin
    assert np.array_equal(bar.workspace.centre, home)
    # no <workspace> in its URDF: the documented default
    assert bar.workspace.half_sides.tolist() == [kinematics.DEFAULT_HALF_SIDE] * 3
    assert bar.workspace.half_angles.tolist() == [kinematics.DEFAULT_HALF_ANGLE] * 3
    assert bar.workspace.contains(home + [0.02, 0, 0, 0, 0, 0.1])
    assert not bar.workspace.contains(np.zeros(6))   # the world origin is 0.1 m away
    with pytest.raises(ValueError, match=r'px = 0 m \(limit 0.0777158 \+-0.025\)'):
        bar.workspace.check(np.zeros(6))


def test_a_urdf_workspace_per_axis_and_a_parameter_that_narrows_it(tmp_path, model):
    path = _variant(tmp_path, urdf_path(),
                    '<workspace half_side="0.025" half_angle="0.17453292519943295"/>',
                    '<workspace half_side="0.01 0.02 0.015" half_angle="0.1"/>')
    mech = Mechanism.from_urdf(path)
    assert mech.workspace.half_sides.tolist() == [0.01, 0.02, 0.015]
    assert mech.workspace.half_angles.tolist() == [0.1] * 3
    loop = wall_loop(mech, model, 'pid')
    assert loop.workspace.limits.tolist() == [0.01, 0.02, 0.015, 0.1, 0.1, 0.1]
    with pytest.raises(ValueError, match=r'py = 0.021 m \(limit \+-0.02\)'):
        loop.set_target_pose([0.0, 0.021, 0.0, 0.0, 0.0, 0.0])
    assert loop.set_target_pose([0.0, 0.019, 0.0, 0.0, 0.0, 0.0])
    # a parameter narrows the box on every axis; wider than the URDF's is refused, named
    narrow = wall_loop(mech, model, 'pid', **{'workspace.half_side': 0.005})
    assert narrow.workspace.half_sides.tolist() == [0.005] * 3
    with pytest.raises(ControllerError, match=r"workspace.half_side: 0.012 m is wider than "
                                              r"the mechanism's <workspace> \(\[0.01, 0.02, "
                                              r"0.015\] m\)"):
        wall_loop(mech, model, 'pid', **{'workspace.half_side': 0.012})
    with pytest.raises(ControllerError, match='wider'):
        narrow.update_params({'workspace.half_angle': 0.2})
    assert narrow.workspace.half_angles.tolist() == [0.1] * 3          # unchanged


@pytest.mark.parametrize('value, attribute', [('0.01 0.02', 'half_side'),
                                              ('-0.01', 'half_side'),
                                              ('wide', 'half_angle'),
                                              ('0', 'half_angle')])
def test_a_bad_workspace_element_is_named(tmp_path, value, attribute):
    path = _variant(tmp_path, urdf_path(),
                    '<workspace half_side="0.025" half_angle="0.17453292519943295"/>',
                    f'<workspace {attribute}="{value}"/>')
    with pytest.raises(MechanismError, match=re.escape(f'<workspace {attribute}="{value}">: '
                                                       f'expected 1 or 3 positive numbers')):
        Mechanism.from_urdf(path)


@pytest.mark.parametrize('crank', [2.5, 3.0])
def test_a_home_that_lists_only_the_actuated_joints(tmp_path, fourbar_path, crank):
    """The passive joints are solved for; a far guess is solved damped, within the limits.

    From zero passive angles the undamped Gauss-Newton iteration wanders off by turns (to
    21.8 and -27.5 rad at 2.5 rad of crank, outside the URDF's +-10 rad).
    """
    text = pathlib.Path(fourbar_path).read_text()
    only = re.sub(r'\s*<joint name="(coupler|rocker)_joint" position="[^"]*"/>', '', text)
    only = only.replace('<joint name="crank_joint" position="1.2"/>',
                        f'<joint name="crank_joint" position="{crank}"/>')
    path = tmp_path / 'fourbar_motors_only.urdf'
    path.write_text(only)
    bar = Mechanism.from_urdf(path)
    q = bar.q_home
    assert q[bar.actuated_idx].tolist() == [crank]
    assert np.abs(kinematics.closure_residual(bar, q)).max() < 1e-12
    assert np.all(np.abs(q[bar.passive_idx]) <= np.pi)
    guess = np.zeros(bar.nv)
    guess[bar.actuated_idx] = crank
    undamped = kinematics.solve_closure(bar, [crank], guess)
    assert np.abs(undamped).max() > 10.0                 # what the plain iteration gives
    # a whole turn apart: the same configuration of the mechanism
    turns = (undamped - q) / (2 * np.pi)
    assert np.allclose(turns, np.round(turns), atol=1e-9)
    # the shipped TAU is where the undamped solve puts it, bit for bit
    tau = Mechanism.from_urdf(urdf_path())
    assert np.array_equal(tau.q_home, kinematics.solve_closure(tau, np.zeros(6),
                                                               np.zeros(tau.nv)))
