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


def _fourbar_refusal(tmp_path, fourbar_path, old, new, **kwargs):
    path = _edited(tmp_path, old, new, source=fourbar_path)
    with pytest.raises(MechanismError) as err:
        Mechanism.from_urdf(path, **kwargs)
    return str(err.value), str(path)


@pytest.mark.parametrize('old, new, message', [
    ('<link1 link="coupler" xyz="0.13 0 0"/>', '<link1 link="coupler" xyz="0.13 0"/>',
     "loop_closure 'coupler_rocker' link1 xyz: expected 3 numbers, got '0.13 0'"),
    ('<link2 link="rocker" xyz="0.10 0 0"/>', '<link2 link="rocker" xyz="0.10 0 0" rpy="a b c"/>',
     "loop_closure 'coupler_rocker' link2 rpy: expected 3 numbers, got 'a b c'"),
    ('<link2 link="rocker" xyz="0.10 0 0"/>', '',
     'loop_closure \'coupler_rocker\': missing <link2 link="..."/> element'),
    ('<link1 link="coupler" xyz="0.13 0 0"/>', '<link1 xyz="0.13 0 0"/>',
     'loop_closure \'coupler_rocker\': missing <link1 link="..."/> element'),
    ('<loop_closure name="coupler_rocker" type="3d">', '<loop_closure type="2D">',
     'loop_closure \'closure0\': type \'2d\' is not supported, expected "3d" or "6d"'),
    ('<joint name="crank_joint"/>', '<joint/>',
     'transmission \'crank_transmission\': missing <joint name="..."/>'),
])
def test_bad_closures_and_transmissions_are_refused_naming_the_element(
        tmp_path, fourbar_path, old, new, message):
    assert _fourbar_refusal(tmp_path, fourbar_path, old, new)[0] == message


def _cut(text, start, end):
    i = text.index(start)
    return text[:i] + text[text.index(end, i) + len(end):]


@pytest.mark.parametrize('edit, message', [
    (lambda t: t.replace('<robot name="fourbar">', '<robot name="fourbar"'),
     ': not valid XML (not well-formed'),
    (lambda t: t.replace('<robot name="fourbar">', '<mechanism>').replace('</robot>',
                                                                          '</mechanism>'),
     ': root element is <mechanism>, expected <robot>'),
    (lambda t: t.replace('<parent link="base"/><child link="rocker"/>',
                         '<parent link="nolink"/><child link="rocker"/>'),
     ': Pinocchio could not load the URDF ('),
    (lambda t: t.replace('<joint name="crank_joint" type="revolute">',
                         '<joint name="crank_joint" type="continuous">'),
     ": joint 'crank_joint' has nq=2, nv=1; only 1-DOF joints are supported"),
    (lambda t: t.replace('<joint name="rocker_joint" position="1.40"/>',
                         '<joint name="rockr_joint" position="1.40"/>'),
     ": <home> names unknown joint 'rockr_joint'"),
    (lambda t: _cut(t, '<transmission', '</transmission>'),
     ': no actuated joints (no <transmission> elements and no explicit list)'),
    (lambda t: t.replace('<tool_center_point link="coupler_point"',
                         '<tool_center_point link="coupler_pt"'),
     ": TCP link 'coupler_pt' is not a link of the URDF"),
    (lambda t: t.replace('<link1 link="coupler"', '<link1 link="couple"'),
     ": loop_closure 'coupler_rocker' names link 'couple', which is not in the URDF (links: "
     "['base', 'coupler', 'coupler_point', 'crank', 'rocker'])"),
])
def test_unusable_urdfs_are_refused_naming_the_file_and_the_reason(
        tmp_path, fourbar_path, edit, message):
    path = tmp_path / 'edited.urdf'
    path.write_text(edit(pathlib.Path(fourbar_path).read_text()))
    with pytest.raises(MechanismError) as err:
        Mechanism.from_urdf(path)
    assert str(err.value).startswith(f'{path}{message}'), str(err.value)


def test_actuated_joints_are_checked(fourbar_path):
    with pytest.raises(MechanismError) as err:
        Mechanism.from_urdf(fourbar_path, actuated=['crank_joint', 'crank_joint'])
    assert str(err.value) == (f"{fourbar_path}: actuated joints repeat a name: "
                              f"['crank_joint', 'crank_joint']")
    # another joint may be actuated: the rocker (effort limit 0 in the URDF: no limit)
    fb = Mechanism.from_urdf(fourbar_path, actuated=['rocker_joint'])
    assert fb.actuated_joints == ['rocker_joint'] and fb.torque_limits.tolist() == [np.inf]
    assert fb.model.armature.tolist() == [0.0, 0.0, 0.0]     # no transmission, no rotor
    assert Mechanism.from_urdf(fourbar_path).torque_limits.tolist() == [1.0]


def test_defaults_of_the_closure_and_tcp_elements(tmp_path, fourbar_path, fourbar6d_path):
    """Unnamed closures are numbered, the type defaults to 3d and is not case sensitive."""
    path = _edited(tmp_path, '<loop_closure name="coupler_rocker" type="3d">', '<loop_closure>',
                   source=fourbar_path)
    fb = Mechanism.from_urdf(path)
    assert fb.closures[0].name == 'closure0' and fb.closures[0].kind == '3d'
    weld = Mechanism.from_urdf(_edited(tmp_path, 'type="6d"', 'type="6D"', name='w.urdf',
                                       source=fourbar6d_path))
    assert weld.closures[0].kind == '6d' and weld.nc == 6
    plain = Mechanism.from_urdf(_edited(tmp_path, ' length_scale="0.05"', '', name='s.urdf',
                                        source=fourbar_path))
    assert plain.length_scale == 1.0 and plain.tcp_link == 'coupler_point'
    assert Mechanism.from_urdf(fourbar_path).tcp_link == 'coupler_point'
    # a reduction without a rotor inertia reflects nothing; a rotor without a reduction 1:1
    no_rotor = Mechanism.from_urdf(_edited(
        tmp_path, '<rotorInertia>1e-6</rotorInertia>', '', name='r.urdf', source=fourbar_path))
    assert no_rotor.model.armature[0] == 0.0
    direct = Mechanism.from_urdf(_edited(
        tmp_path, '<mechanicalReduction>5</mechanicalReduction>', '', name='d.urdf',
        source=fourbar_path))
    assert direct.model.armature[0] == pytest.approx(1e-6)
    assert Mechanism.from_urdf(fourbar_path).model.armature[0] == pytest.approx(25e-6)
    # rpy of a closure end turns its frame: the weld then holds the tip turned by it
    turned = Mechanism.from_urdf(_edited(tmp_path, '<link1 link="coupler_tip"/>',
                                         '<link1 link="coupler_tip" rpy="0 0 0.2"/>',
                                         name='t.urdf', source=fourbar6d_path))
    straight = Mechanism.from_urdf(fourbar6d_path)
    tip = straight.joint_index('tip_joint')
    assert turned.q_home[tip] == pytest.approx(straight.q_home[tip] - 0.2, abs=1e-9)


def test_a_mechanism_built_from_a_model_names_its_source(fourbar_path):
    import pinocchio as pin
    model = pin.buildModelFromUrdf(str(fourbar_path))
    with pytest.raises(MechanismError, match=r"^<model>: TCP link 'nope' is not a link"):
        Mechanism(model, [], [('crank_joint', 0.0)], 'nope')


def test_a_mechanism_built_from_a_model_has_the_defaults(fourbar_path):
    import pinocchio as pin
    model = pin.buildModelFromUrdf(str(fourbar_path))
    from tau_haptics_ros.mechanism import parse_closures
    import xml.etree.ElementTree as ET
    closures = parse_closures(ET.parse(str(fourbar_path)).getroot())
    fb = Mechanism(model, closures, [('crank_joint', 0.0)], 'coupler_point',
                   q_guess=[1.2, -0.79, 1.4])
    assert fb.length_scale == 1.0 and fb.source == '<model>'
    continuous = pin.Model()
    continuous.addJoint(0, pin.JointModelRUBZ(), pin.SE3.Identity(), 'spin')
    with pytest.raises(MechanismError, match=r"^<model>: joint 'spin' has nq=2, nv=1"):
        Mechanism(continuous, [], [('spin', 0.0)], 'universe')


def test_home_follows_the_urdf_home_branch(fourbar_path):
    """<home> picks the assembly: the four-bar's listed one, not the mirror."""
    fb = Mechanism.from_urdf(fourbar_path)
    assert np.abs(fb.q_home - [1.2, -0.7894246, 1.3967819]).max() < 1e-6


def test_a_weld_keeps_the_tip_turning_with_the_loop(fourbar_path, fourbar6d_path):
    """The 6-D closure constrains orientation in the dynamics too: qdd_tip follows."""
    from tau_haptics_ros import dynamics, kinematics
    weld = Mechanism.from_urdf(fourbar6d_path)
    q = kinematics.solve_closure(weld, [1.0])
    v = kinematics.tangent_basis(weld, q) @ [2.0]
    qdd = dynamics.forward_dynamics(weld, q, v, [0.01])
    crank, coupler, tip, rocker = (weld.joint_index(n) for n in (
        'crank_joint', 'coupler_joint', 'tip_joint', 'rocker_joint'))
    assert qdd[tip] == pytest.approx(qdd[rocker] - qdd[crank] - qdd[coupler], rel=1e-6)


def test_full_rank_closures_get_one_exact_solve_redundant_ones_iterations(tau, fourbar_path):
    """Closures of full rank get one exact KKT solve; redundant ones, proximal iterations.

    TAU's closures have full rank (no regularisation); the planar four-bar's 3-D closure has
    a row that is always zero.
    """
    exact, proximal = tau.proximal_settings, Mechanism.from_urdf(fourbar_path).proximal_settings
    assert (exact.absolute_accuracy, exact.relative_accuracy, exact.mu, exact.max_iter) == (
        1e-12, 1e-12, 0.0, 1)
    assert (proximal.absolute_accuracy, proximal.relative_accuracy, proximal.mu,
            proximal.max_iter) == (1e-12, 1e-12, 1e-6, 50)


def test_messages_of_mobility_and_singular_homes(tmp_path, fourbar_path):
    with pytest.raises(MechanismError) as err:
        Mechanism.from_urdf(urdf_path(), actuated=TAU_JOINTS[:5])
    assert str(err.value) == (f'{urdf_path()}: mobility is 6 (nv=12 joints minus constraint '
                              f'rank 6) but 5 joints are actuated ({TAU_JOINTS[:5]}); the '
                              f'actuated joints must number exactly the mobility')
    # the rocker driven at its extreme (crank and coupler in line): the passive joints are
    # not determined there
    # (crank 0.5513 rad: the 0.18 m crank-and-coupler, the 0.12 m ground and the 0.10 m
    # rocker as a triangle, by the law of cosines)
    home = ''.join(f'<joint name="{n}" position="{v!r}"/>' for n, v in (
        ('crank_joint', 0.551285598432531), ('coupler_joint', 0.0),
        ('rocker_joint', 1.2309594173407747)))
    text = pathlib.Path(fourbar_path).read_text()
    start, end = text.index('<home>') + len('<home>'), text.index('</home>')
    path = tmp_path / 'extreme.urdf'
    path.write_text(text[:start] + home + text[end:])
    with pytest.raises(MechanismError) as err:
        Mechanism.from_urdf(path, actuated=['rocker_joint'])
    assert str(err.value) == (f"{path}: the actuated joints ['rocker_joint'] do not determine "
                              f"the passive joints at home (passive constraint Jacobian rank 1 "
                              f"< 2)")


def test_explicit_actuated_joints_keep_their_rotors_and_the_tcp_defaults(
        tmp_path, fourbar_path):
    fb = Mechanism.from_urdf(fourbar_path, actuated=['crank_joint'])
    assert fb.model.armature[0] == pytest.approx(25e-6)      # 1e-6 x 5^2 from <transmission>
    for old, new in (('<tool_center_point link="coupler_point" length_scale="0.05"/>', ''),
                     ('<tool_center_point link="coupler_point"', '<tool_center_point')):
        path = _edited(tmp_path, old, new, source=fourbar_path)
        with pytest.raises(MechanismError) as err:
            Mechanism.from_urdf(path)
        assert str(err.value) == f"{path}: TCP link 'tcp' is not a link of the URDF"


def test_joints_by_name_and_values_by_joint(tau):
    with pytest.raises(KeyError) as err:
        tau.joint_index('chain9_azimuth')
    assert err.value.args[0] == f"unknown joint 'chain9_azimuth'; joints are {tau.joint_names}"
    full = tau.full_from_actuated([1, 2, 3, 4, 5, 6])
    assert full.dtype == float and full[tau.actuated_idx].tolist() == [1, 2, 3, 4, 5, 6]
    assert full[tau.passive_idx].tolist() == [0.0] * 6
    assert tau.full_from_actuated(np.zeros(6), fill=np.nan)[tau.passive_idx].tolist() != \
        [0.0] * 6
