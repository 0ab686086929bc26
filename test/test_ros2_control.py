"""ros2_control: the URDF's ``<ros2_control>`` system and ``config/controllers.yaml``.

On a device driven by ros2_control, ``joint_state_broadcaster`` publishes ``/joint_states``
and a ``JointGroupEffortController`` named ``effort_controller`` takes
``/effort_controller/commands``: the topics the wall controller (and ``tau_sim``, its
stand-in) use. These tests check the description and the controllers against what the
package itself reads: the actuated joints and effort limits of the parsed URDF
(:class:`~tau_haptics_ros.mechanism.Mechanism`, Pinocchio), the wall controller's
``joint_names`` (its defaults and every parameter file), the topics and message types the
nodes' source creates, and the files setup.py installs. Nothing here needs ros2_control
installed.
"""

import ast
import copy
import importlib
import inspect
import os
import xml.etree.ElementTree as ElementTree
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from tau_haptics_ros import dynamics
from tau_haptics_ros.control.config import DEFAULTS, load_params
from tau_haptics_ros.control.loop import WallLoop
from tau_haptics_ros.mechanism import Mechanism
from tau_haptics_ros.resources import config_path, PACKAGE_NAME, urdf_path
from tau_haptics_ros.ros.conversions import JointStateReader

REPO = Path(__file__).resolve().parent.parent
#: ros2_control's mock hardware: the shipped description loads without a device
MOCK_HARDWARE = 'mock_components/GenericSystem'
JOINT_STATE_BROADCASTER = 'joint_state_broadcaster/JointStateBroadcaster'
EFFORT_CONTROLLER = 'effort_controllers/JointGroupEffortController'
#: the only interfaces of each joint: what the wall controller commands and reads
COMMAND_INTERFACES = ['effort']
STATE_INTERFACES = ['position', 'velocity']


# -- reading the description, the controllers and the nodes -------------------------------
def ros2_control_systems(root):
    """Return the ``<ros2_control>`` elements of a parsed URDF."""
    return root.findall('ros2_control')


def system_joints(system):
    """Return {joint: (command interfaces, state interfaces, {command: {param: value}})}.

    In file order; each interface list in file order, repeats kept (so that they show).
    """
    joints = {}
    for joint in system.findall('joint'):
        commands = joint.findall('command_interface')
        joints[joint.get('name')] = (
            [c.get('name') for c in commands],
            [s.get('name') for s in joint.findall('state_interface')],
            {c.get('name'): {p.get('name'): p.text for p in c.findall('param')}
             for c in commands})
    return joints


def check_system(system, mech):
    """Return the problems of one ``<ros2_control>`` system against a mechanism."""
    problems = []
    if system.get('type') != 'system' or not system.get('name'):
        problems.append(f'type {system.get("type")!r}, name {system.get("name")!r}: expected '
                        f'a named system')
    plugin = system.findtext('hardware/plugin', '').strip()
    if not plugin:
        problems.append('no <hardware><plugin>')
    joints = system_joints(system)
    if len(joints) != len(system.findall('joint')):
        problems.append('a joint is listed twice')
    if list(joints) != list(mech.actuated_joints):
        problems.append(f'joints {list(joints)}, expected the actuated joints in order '
                        f'{list(mech.actuated_joints)}')
    for name, (commands, states, params) in joints.items():
        if name not in mech.joint_names:
            problems.append(f'{name}: not a joint of the URDF')
        if commands != COMMAND_INTERFACES:
            problems.append(f'{name}: command interfaces {commands}, expected '
                            f'{COMMAND_INTERFACES}')
        if states != STATE_INTERFACES:
            problems.append(f'{name}: state interfaces {states}, expected {STATE_INTERFACES}')
        if name in mech.actuated_joints and 'effort' in params:
            limit = mech.torque_limits[list(mech.actuated_joints).index(name)]
            got = params['effort']
            try:
                bounds = [float(got.get('min')), float(got.get('max'))]
            except (TypeError, ValueError):
                bounds = None
            if bounds != [-limit, limit]:
                problems.append(f'{name}: effort min/max {got}, expected the URDF\'s '
                                f'<limit effort> +-{limit:g} N m')
    return problems


def load_controllers(path):
    """Read a ros2_control controllers file: (controller_manager parameters, file)."""
    with open(path, encoding='utf-8') as f:
        data = yaml.safe_load(f)
    return data['controller_manager']['ros__parameters'], data


def resolve(topic, node, namespace='/'):
    """Return the fully qualified name of a topic a node in ``namespace`` names."""
    if topic.startswith('/'):
        return topic
    base = namespace.rstrip('/') + '/'
    if topic.startswith('~'):
        return f'{base}{node}{topic[1:]}'
    return base + topic


def node_topics(module_name):
    """Return {(kind, topic as written): message class} of a node module's source.

    ``kind`` is ``'publisher'`` or ``'subscription'``; the message type and the topic are
    the first two arguments of every ``create_publisher`` / ``create_subscription`` call,
    evaluated in the module's namespace (a literal, or a constant of the module or of a
    module it imports); a topic built at run time is left out.
    """
    module = importlib.import_module(module_name)
    tree = ast.parse(inspect.getsource(module))
    found = {}
    for call in ast.walk(tree):
        if not (isinstance(call, ast.Call) and isinstance(call.func, ast.Attribute)
                and call.func.attr in ('create_publisher', 'create_subscription')
                and len(call.args) >= 2):
            continue
        try:
            values = [eval(compile(ast.Expression(arg), module.__file__, 'eval'),  # noqa: S307
                           vars(module)) for arg in call.args[:2]]
        except (NameError, AttributeError):
            continue        # built at run time (an f-string of a loop variable, self...)
        kind = 'publisher' if call.func.attr == 'create_publisher' else 'subscription'
        found[(kind, values[1])] = values[0]
    return found


def resolved_topics(module_name, node):
    """Return {(kind, fully qualified topic): message class} of a node in the root namespace."""
    return {(kind, resolve(topic, node)): cls
            for (kind, topic), cls in node_topics(module_name).items()
            if isinstance(topic, str)}


def wall_controller_param_files():
    """Return the parameter files of config/ with a ``wall_controller`` block."""
    files = []
    for path in sorted((REPO / 'config').glob('*.yaml')):
        with open(path, encoding='utf-8') as f:
            if 'wall_controller' in (yaml.safe_load(f) or {}):
                files.append(path)
    return files


@pytest.fixture(scope='module')
def urdf_root():
    """Return the shipped URDF, parsed."""
    return ElementTree.parse(urdf_path()).getroot()


@pytest.fixture(scope='module')
def controllers():
    """Return config/controllers.yaml: (controller_manager parameters, the whole file)."""
    return load_controllers(config_path('controllers.yaml'))


# -- the <ros2_control> system -----------------------------------------------------------
def test_urdf_has_one_ros2_control_system_on_the_actuated_joints(urdf_root, tau):
    """One system: per actuated joint, in order, an effort command and position, velocity."""
    systems = ros2_control_systems(urdf_root)
    assert len(systems) == 1
    assert check_system(systems[0], tau) == []
    assert len(tau.actuated_joints) == tau.mobility == 6
    # the effort limits are Pinocchio's too (what tau_sim and the wall controller clip at)
    model = pin.buildModelFromXML(Path(urdf_path()).read_text())
    idx = [model.joints[model.getJointId(n)].idx_v for n in tau.actuated_joints]
    np.testing.assert_array_equal(np.asarray(model.effortLimit)[idx], tau.torque_limits)


def test_shipped_hardware_plugin_is_the_mock(urdf_root):
    """The shipped plugin is ros2_control's mock: the description loads without hardware."""
    system = ros2_control_systems(urdf_root)[0]
    assert system.findtext('hardware/plugin').strip() == MOCK_HARDWARE


def _joint(system, i):
    return system.findall('joint')[i]


def _add(parent, tag, name):
    parent.append(ElementTree.Element(tag, name=name))


def _set_text(element, text):
    element.text = text


#: a change of the shipped system, and the words of the problem it must raise
MUTATIONS = {
    'joint missing': (lambda s: s.remove(_joint(s, -1)), 'joints'),
    'passive joint': (lambda s: _joint(s, 0).set('name', 'chain1_elbow'), 'joints'),
    'joint twice': (lambda s: s.insert(1, _joint(s, -1)), 'twice'),
    'position command': (
        lambda s: _joint(s, 2).find('command_interface').set('name', 'position'),
        'command interfaces'),
    'extra command': (lambda s: _add(_joint(s, 1), 'command_interface', 'velocity'),
                      'command interfaces'),
    'velocity state missing': (
        lambda s: _joint(s, 3).remove(_joint(s, 3).findall('state_interface')[1]),
        'state interfaces'),
    'extra state': (lambda s: _add(_joint(s, 4), 'state_interface', 'effort'),
                    'state interfaces'),
    'effort limit': (lambda s: _set_text(s.find('joint/command_interface/param'), '-50'),
                     'effort min/max'),
    'no plugin': (lambda s: s.find('hardware').remove(s.find('hardware/plugin')), 'plugin'),
    'not a system': (lambda s: s.set('type', 'actuator'), 'system'),
}


@pytest.mark.parametrize('mutation', sorted(MUTATIONS))
def test_the_system_check_catches(urdf_root, tau, mutation):
    """A missing or foreign joint, a wrong interface or limit, no plugin: each is reported."""
    system = copy.deepcopy(ros2_control_systems(urdf_root)[0])
    assert check_system(system, tau) == []
    mutate, problem = MUTATIONS[mutation]
    mutate(system)
    problems = check_system(system, tau)
    assert any(problem in p for p in problems), problems


def test_ros2_control_element_leaves_the_model_unchanged(tmp_path, tau):
    """Mechanism and Pinocchio read the URDF with and without it alike (same numbers)."""
    root = ElementTree.parse(urdf_path()).getroot()
    for system in ros2_control_systems(root):
        root.remove(system)
    bare = tmp_path / 'tau_bare.urdf'
    ElementTree.ElementTree(root).write(bare, encoding='unicode', xml_declaration=True)
    other = Mechanism.from_urdf(str(bare))
    assert other.joint_names == tau.joint_names
    assert other.actuated_joints == tau.actuated_joints
    np.testing.assert_array_equal(other.q_home, tau.q_home)
    np.testing.assert_array_equal(other.tcp_home, tau.tcp_home)
    for name in ('torque_limits', 'reductions', 'friction'):
        np.testing.assert_array_equal(getattr(other, name), getattr(tau, name), err_msg=name)
    v = np.linspace(-0.1, 0.1, tau.nv)
    torque = np.linspace(0.2, -0.1, len(tau.actuated_joints))
    np.testing.assert_array_equal(dynamics.forward_dynamics(other, other.q_home, v, torque),
                                  dynamics.forward_dynamics(tau, tau.q_home, v, torque))
    np.testing.assert_array_equal(dynamics.reduced_mass_matrix(other, other.q_home),
                                  dynamics.reduced_mass_matrix(tau, tau.q_home))


# -- config/controllers.yaml -------------------------------------------------------------
def test_controllers_file_sets_up_the_broadcaster_and_the_effort_controller(controllers):
    """joint_state_broadcaster, and effort_controller as a JointGroupEffortController."""
    manager, data = controllers
    assert manager['joint_state_broadcaster'] == {'type': JOINT_STATE_BROADCASTER}
    assert manager['effort_controller'] == {'type': EFFORT_CONTROLLER}
    # the broadcaster publishes on /joint_states unless told to use its own namespace
    jsb = data.get('joint_state_broadcaster', {}).get('ros__parameters', {})
    assert not jsb.get('use_local_topics', False)
    assert not jsb.get('joints') and not jsb.get('interfaces')   # every joint, every state


def test_effort_controller_joints_are_the_wall_controllers(controllers, tau):
    """Its joints are the URDF's actuated joints and every wall controller's joint_names."""
    _, data = controllers
    joints = data['effort_controller']['ros__parameters']['joints']
    assert joints == list(tau.actuated_joints)
    assert joints == list(DEFAULTS['joint_names'])
    files = wall_controller_param_files()
    assert {'lqr.yaml', 'pid.yaml'} <= {path.name for path in files}
    for path in files:
        assert load_params(path)['joint_names'] == joints, path.name


def test_update_rate_is_the_control_rate(controllers):
    """The controller manager runs at the wall controller's rate (one command per state)."""
    manager, _ = controllers
    for path in wall_controller_param_files():
        assert manager['update_rate'] * load_params(path)['period'] == pytest.approx(1.0), \
            path.name


# -- the topics --------------------------------------------------------------------------
def test_wall_controller_topics_are_the_controllers(controllers):
    """wall_controller reads /joint_states and writes /<effort controller>/commands."""
    manager, _ = controllers
    effort = [name for name, spec in manager.items()
              if isinstance(spec, dict) and spec.get('type') == EFFORT_CONTROLLER]
    assert effort == ['effort_controller']
    # joint_state_broadcaster: /joint_states; a forward command controller: ~/commands
    broadcast = ('subscription', '/joint_states')
    commands = ('publisher', resolve('~/commands', effort[0]))
    topics = resolved_topics('tau_haptics_ros.ros.wall_controller', 'wall_controller')
    assert topics.get(broadcast) is JointState, sorted(topics)
    assert topics.get(commands) is Float64MultiArray, sorted(topics)
    # tau_sim stands in for the device: the other end of both
    sim = resolved_topics('tau_haptics_ros.ros.tau_sim', 'tau_sim')
    assert sim.get(('publisher', '/joint_states')) is JointState, sorted(sim)
    assert sim.get(('subscription', commands[1])) is Float64MultiArray, sorted(sim)


def test_node_topic_reader_sees_a_missing_topic():
    """The source reader finds what a node creates, and only that."""
    topics = resolved_topics('tau_haptics_ros.ros.wall_controller', 'wall_controller')
    assert ('publisher', '/joint_states') not in topics
    assert ('subscription', '/effort_controller/commands') not in topics
    assert resolve('~/commands', 'effort_controller') == '/effort_controller/commands'
    assert resolve('joint_states', 'x', '/ns') == '/ns/joint_states'


def test_wall_loop_runs_on_a_broadcaster_joint_state(tau, urdf_root):
    """A JointState as the broadcaster sends it is read and answered within the limits.

    The broadcaster sends the system's joints in its order, positions and velocities and
    no efforts (no effort state interface).
    """
    names = list(system_joints(ros2_control_systems(urdf_root)[0]))
    q = tau.q_home[tau.actuated_idx]
    msg = JointState(name=names, position=list(q), velocity=[0.0] * len(names))
    loop = WallLoop(tau, load_params(config_path('pid.yaml')))
    reader = JointStateReader(loop.controller.joint_names, tau.joint_names)
    q_read, v_read = reader.read(msg)
    np.testing.assert_array_equal(q_read, q)
    with pytest.raises(ValueError):
        reader.effort(msg)          # no efforts: the node then starts without them
    torque = loop.command(q_read, v_read, 0.0)
    assert torque is not None and torque.shape == (len(names),)
    assert np.all(np.abs(torque) <= tau.torque_limits)


# -- installation ------------------------------------------------------------------------
def test_setup_installs_the_controllers_file_and_the_urdf():
    """setup.py's data files put config/controllers.yaml and urdf/tau.urdf in share/."""
    tree = ast.parse((REPO / 'setup.py').read_text(), filename='setup.py')

    def wanted(node):
        # the imports, PACKAGE_NAME, HERE and share_data_files: not setup() itself
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            return True
        if isinstance(node, ast.FunctionDef):
            return node.name == 'share_data_files'
        return isinstance(node, ast.Assign) and any(
            isinstance(t, ast.Name) and t.id in ('PACKAGE_NAME', 'HERE') for t in node.targets)

    kept = [node for node in tree.body if wanted(node)]
    namespace = {'__file__': str(REPO / 'setup.py')}
    exec(compile(ast.Module(body=kept, type_ignores=[]), 'setup.py', 'exec'),  # noqa: S102
         namespace)
    setup_call = next(node for node in ast.walk(tree) if isinstance(node, ast.Call)
                      and getattr(node.func, 'id', None) == 'setup')
    data_files = next(k.value for k in setup_call.keywords if k.arg == 'data_files')
    calls = [node for node in ast.walk(data_files) if isinstance(node, ast.Call)
             and getattr(node.func, 'id', None) == 'share_data_files']
    installed = set()
    for call in calls:
        args = [ast.literal_eval(arg) for arg in call.args]
        for target, files in namespace['share_data_files'](*args):
            installed.update(os.path.join(target, os.path.basename(f)) for f in files)
    assert namespace['PACKAGE_NAME'] == PACKAGE_NAME
    for relative in ('config/controllers.yaml', 'urdf/tau.urdf'):
        assert os.path.join('share', PACKAGE_NAME, relative) in installed, sorted(installed)
