"""The launch file and the system description it shares with the package's orchestration.

``launch/wall.launch.py`` and the package's own node starting (experiment, soak, faults,
bench) read one description, :mod:`tau_haptics_ros.ros.system`. These tests check:

- the launch file is valid Python, installed by setup.py to ``share/tau_haptics_ros/launch``,
  and names only executables setup.py declares and parameter files config/ holds and
  setup.py installs;
- each variant (lqr | pid x realistic | ideal x sim true | false) has the right node set;
- the launch file's Nodes are the description's: ROS 2's ``launch`` / ``launch_ros`` are not
  installable here (the PyPI package named ``launch`` is an unrelated placeholder), so the
  launch file runs against small stand-ins of the four classes it uses, injected into
  ``sys.modules`` only inside these tests (test doubles for an uninstallable dependency,
  keyword-strict like the real API), which record the arguments it passes;
- the commands the orchestration starts are the description's, by behaviour: the command
  lines its planning functions build for a scenario, and the ones its start paths hand to
  ``subprocess.Popen`` (stubbed: no node process starts; these tests run the orchestration's
  own ROS graph node, so they carry the ``ros`` mark).
"""

import ast
import runpy
import subprocess
import sys
import types
from pathlib import Path

import pytest
import yaml
from test_build import console_scripts

from tau_haptics_ros.resources import config_path
from tau_haptics_ros.ros import system

REPO = Path(__file__).resolve().parent.parent
LAUNCH_FILE = REPO / 'launch' / 'wall.launch.py'
VARIANTS = [(controller, sensing, sim) for controller in system.CONTROLLERS
            for sensing in system.SENSINGS for sim in (True, False)]


def setup_data_files(monkeypatch):
    """Return setup.py's ``data_files`` as {target folder: [source files]}, run, not built."""
    import setuptools
    captured = {}
    monkeypatch.setattr(setuptools, 'setup', lambda **kwargs: captured.update(kwargs))
    monkeypatch.chdir(REPO)
    runpy.run_path(str(REPO / 'setup.py'), run_name='__main__')
    files = {}
    for target, sources in captured['data_files']:
        files.setdefault(target, []).extend(sources)
    return files


def all_specs():
    """Return every node spec of every variant."""
    return [spec for variant in VARIANTS for spec in system.node_specs(*variant)]


def parse_command(command):
    """Split a node command line into (python, module, files, parameters, remappings).

    ``parameters`` keeps each ``-p`` argument (``name:=value``) in order; anything else
    after ``--ros-args`` fails the test.
    """
    assert command[1] == '-m' and command[3] == '--ros-args', command
    files, parameters, remappings = [], [], []
    rest = iter(command[4:])
    for flag in rest:
        value = next(rest)
        {'--params-file': files, '-p': parameters, '-r': remappings}[flag].append(value)
    return command[0], command[2], files, parameters, remappings


def assert_described(command, spec, files=None):
    """Check that ``command`` runs ``spec`` with its files and parameters, then only more.

    Returns the parameters the caller added after the description's.
    """
    python, module, given_files, parameters, remappings = parse_command(command)
    assert python == sys.executable
    assert module == spec.module
    expected_files = files if files is not None else system.parameter_paths(spec)
    assert given_files[:len(expected_files)] == [str(path) for path in expected_files]
    described = [system.parameter_argument(name, value) for name, value in spec.parameters]
    assert parameters[:len(described)] == described, (parameters, described)
    assert remappings == ['{}:={}'.format(*pair) for pair in spec.remappings]
    return parameters[len(described):]


# --- the launch file --------------------------------------------------------------------


def test_launch_file_is_valid_python():
    """The launch file parses and compiles, and defines generate_launch_description()."""
    source = LAUNCH_FILE.read_text()
    tree = ast.parse(source, filename=str(LAUNCH_FILE))
    compile(tree, str(LAUNCH_FILE), 'exec')
    functions = {node.name for node in tree.body if isinstance(node, ast.FunctionDef)}
    assert 'generate_launch_description' in functions
    imported = {node.module for node in tree.body if isinstance(node, ast.ImportFrom)}
    assert imported == {'launch', 'launch.actions', 'launch.substitutions', 'launch_ros.actions',
                        'tau_haptics_ros.ros'}, 'the launch file imports {}'.format(imported)


@pytest.mark.subprocess
def test_launch_file_is_linted():
    """flake8 and the pep257 docstring check (test_lint.py's) pass on launch/."""
    pytest.importorskip('flake8')
    process = subprocess.run([sys.executable, '-m', 'flake8', 'launch'], cwd=str(REPO),
                             capture_output=True, text=True, timeout=300, check=False)
    assert process.returncode == 0, process.stdout + process.stderr
    pydocstyle = pytest.importorskip('pydocstyle')
    from pydocstyle.violations import conventions
    from test_lint import AMENT_PEP257_IGNORE
    select = sorted(conventions['pep257'] - AMENT_PEP257_IGNORE)
    problems = [str(error) for error in pydocstyle.check([str(LAUNCH_FILE)], select=select)]
    assert not problems, problems


def test_launch_file_is_installed(monkeypatch):
    """setup.py installs launch/*.py into share/tau_haptics_ros/launch (ros2 launch's place)."""
    data_files = setup_data_files(monkeypatch)
    assert 'launch/wall.launch.py' in data_files.get('share/tau_haptics_ros/launch', []), \
        data_files


def test_executables_are_declared_console_scripts():
    """Every executable the description names is a console script of its module's main."""
    scripts = console_scripts()
    for spec in all_specs():
        assert spec.executable in scripts, '{} not in CONSOLE_SCRIPTS {}'.format(
            spec.executable, sorted(scripts))
        assert scripts[spec.executable] == spec.module + ':main', (spec, scripts)
    assert {spec.executable for spec in all_specs()} == set(system.NODE_NAMES)


def test_parameter_files_exist_and_are_installed(monkeypatch):
    """Every parameter file of the description is in config/ and installed by setup.py."""
    installed = setup_data_files(monkeypatch).get('share/tau_haptics_ros/config', [])
    names = {name for spec in all_specs() for name in spec.parameter_files}
    assert names >= {'linearizer.yaml', 'tau_sim.yaml', 'lqr.yaml', 'pid.yaml',
                     'lqr_realistic.yaml', 'pid_realistic.yaml'}
    for name in names:
        assert (REPO / 'config' / name).is_file(), 'config/{} missing'.format(name)
        assert 'config/' + name in installed, 'setup.py does not install config/' + name
        assert config_path(name) == REPO / 'config' / name
    for spec in all_specs():
        for name, path in zip(spec.parameter_files, system.parameter_paths(spec)):
            # each file sets parameters of the node it is given to
            assert spec.name in yaml.safe_load(path.read_text()), (name, spec.name)


# --- the variants -----------------------------------------------------------------------


@pytest.mark.parametrize('controller, sensing, sim', VARIANTS)
def test_node_set_of_each_variant(controller, sensing, sim):
    """The nodes, files and parameters of each variant; use_sim_time only with tau_sim."""
    from tau_haptics_ros.sim import scenario
    specs = {spec.name: spec for spec in system.node_specs(controller, sensing, sim)}
    expected = ['linearizer', 'wall_controller'] + (['tau_sim'] if sim else [])
    assert list(specs) == expected
    # the impedance wall's one file serves either device (a law designed for no model)
    assert specs['wall_controller'].parameter_files == (
        'impedance.yaml' if controller == 'impedance'
        else scenario.controller_file(controller, sensing),)
    assert specs['linearizer'].parameter_files == ('linearizer.yaml',)
    for name in ('linearizer', 'wall_controller'):
        assert specs[name].parameter_dict == ({'use_sim_time': True} if sim else {})
    if sim:
        assert specs['tau_sim'].parameter_files == ('tau_sim.yaml',)
        assert specs['tau_sim'].parameter_dict == {'sensing': sensing}
    for spec in specs.values():
        assert spec.remappings == ()     # the nodes' topics are ros2_control's already


def test_variant_errors_name_the_choices():
    """An unknown controller, sensing or node is refused with the values allowed."""
    with pytest.raises(ValueError,
                       match=r"controller: expected one of \('lqr', 'pid', 'impedance'\)"):
        system.node_specs('mpc')
    with pytest.raises(ValueError, match='sensing: expected one of'):
        system.node_specs('lqr', 'noisy')
    with pytest.raises(ValueError, match='sim: expected a bool'):
        system.node_specs('lqr', 'ideal', 'false')
    with pytest.raises(ValueError, match="got 'tau_sim'"):
        system.node_spec('tau_sim', sim=False)


def test_command_and_launch_arguments_agree():
    """node_command and launch_arguments give the same files, parameters and order."""
    for spec in all_specs():
        _, module, files, parameters, remappings = parse_command(system.node_command(spec))
        launch = system.launch_arguments(spec)
        assert launch['executable'] == spec.executable and launch['name'] == spec.name
        assert launch['package'] == 'tau_haptics_ros'
        entries = launch['parameters']
        paths = [entry for entry in entries if isinstance(entry, str)]
        assert paths == files and entries[:len(paths)] == paths
        overrides = dict(entries[len(paths)]) if len(entries) > len(paths) else {}
        parsed = {}
        for argument in parameters:
            name, value = argument.split(':=', 1)
            parsed[name] = yaml.safe_load(value)
        assert parsed == overrides
        assert launch['remappings'] == [tuple(pair) for pair in spec.remappings]


def test_node_command_extra_parameters_and_files():
    """A caller's parameters come after the description's; files can replace the spec's."""
    spec = system.node_spec('wall_controller', 'pid', 'ideal', True)
    command = system.node_command(spec, ['state_timeout:=5.0', '/tmp/more.yaml'],
                                  files=['/tmp/mine.yaml'], python='py')
    assert command == ['py', '-m', 'tau_haptics_ros.ros.wall_controller', '--ros-args',
                       '--params-file', '/tmp/mine.yaml', '-p', 'use_sim_time:=true',
                       '-p', 'state_timeout:=5.0', '--params-file', '/tmp/more.yaml']
    assert system.parameter_argument('q0', [0.0, 1.5]) == 'q0:=[0.0, 1.5]'
    with pytest.raises(TypeError, match='got dict'):
        system.parameter_argument('bad', {})


# --- the launch file against stand-ins of launch / launch_ros ---------------------------


class _LaunchDescription:
    def __init__(self, initial_entities=None):
        self.entities = list(initial_entities or [])


class _DeclareLaunchArgument:
    def __init__(self, name, *, default_value=None, description=None, choices=None):
        self.name, self.default_value = name, default_value
        self.description, self.choices = description, choices


class _OpaqueFunction:
    def __init__(self, *, function, args=None, kwargs=None):
        self.function, self.args, self.kwargs = function, args or [], kwargs or {}


class _LaunchConfiguration:
    def __init__(self, variable_name, *, default=None):
        self.variable_name = variable_name

    def perform(self, context):
        return context.launch_configurations[self.variable_name]


class _Node:
    def __init__(self, *, executable, package=None, name=None, namespace=None,
                 exec_name=None, parameters=None, remappings=None, ros_arguments=None,
                 arguments=None, output=None):
        self.kwargs = {'executable': executable, 'package': package, 'name': name,
                       'parameters': parameters, 'remappings': remappings, 'output': output}


@pytest.fixture
def launch_module(monkeypatch):
    """Load the launch file with stand-ins of launch / launch_ros in sys.modules."""
    modules = {
        'launch': {'LaunchDescription': _LaunchDescription},
        'launch.actions': {'DeclareLaunchArgument': _DeclareLaunchArgument,
                           'OpaqueFunction': _OpaqueFunction},
        'launch.substitutions': {'LaunchConfiguration': _LaunchConfiguration},
        'launch_ros': {},
        'launch_ros.actions': {'Node': _Node},
    }
    for name, members in modules.items():
        module = types.ModuleType(name)
        module.__dict__.update(members)
        monkeypatch.setitem(sys.modules, name, module)
    namespace = {'__name__': 'wall_launch', '__file__': str(LAUNCH_FILE)}
    exec(compile(LAUNCH_FILE.read_text(), str(LAUNCH_FILE), 'exec'), namespace)
    return namespace


def _launch(description, **arguments):
    """Run the description's declarations and opaque functions; return the Nodes' kwargs."""
    context = types.SimpleNamespace(launch_configurations={})
    nodes = []
    for entity in description.entities:
        if isinstance(entity, _DeclareLaunchArgument):
            value = arguments.get(entity.name, entity.default_value)
            assert entity.choices is None or value in entity.choices, \
                (entity.name, value, entity.choices)
            context.launch_configurations[entity.name] = value
        elif isinstance(entity, _OpaqueFunction):
            nodes += entity.function(context, *entity.args, **entity.kwargs)
        else:
            raise AssertionError('unexpected launch entity {!r}'.format(entity))
    return [node.kwargs for node in nodes]


def test_launch_arguments_declared(launch_module):
    """controller, sensing and sim are declared with their choices and defaults."""
    description = launch_module['generate_launch_description']()
    declared = {entity.name: entity for entity in description.entities
                if isinstance(entity, _DeclareLaunchArgument)}
    assert {name: (arg.default_value, arg.choices) for name, arg in declared.items()} == {
        'controller': ('lqr', ['lqr', 'pid', 'impedance']),
        'sensing': ('realistic', ['realistic', 'ideal']),
        'sim': ('true', ['true', 'false']),
        'sim_mode': ('', ['', 'lockstep', 'free']),
        'duration': ('', None)}
    assert all(arg.description for arg in declared.values())


def test_launch_a_device_to_touch(launch_module):
    """sim_mode:=free duration:=0: tau_sim at the wall clock's rate until stopped."""
    description = launch_module['generate_launch_description']()
    nodes = _launch(description, sim_mode='free', duration='0')
    sim = next(node for node in nodes if node['executable'] == 'tau_sim')
    assert sim['parameters'][-1] == {'sensing': 'realistic', 'mode': 'free', 'duration': 0.0}
    expected = [dict(system.launch_arguments(spec), output='screen')
                for spec in system.node_specs('lqr', 'realistic', True, 'free', 0.0)]
    assert nodes == expected
    with pytest.raises(ValueError, match='sim_mode'):
        system.node_specs(sim_mode='fast')
    with pytest.raises(ValueError, match='duration'):
        system.node_specs(duration=-1.0)


@pytest.mark.parametrize('controller, sensing, sim', VARIANTS)
def test_launch_file_starts_the_description(launch_module, controller, sensing, sim):
    """For each variant the launch file's Nodes are the description's, output on screen."""
    description = launch_module['generate_launch_description']()
    nodes = _launch(description, controller=controller, sensing=sensing,
                    sim='true' if sim else 'false')
    expected = [dict(system.launch_arguments(spec), output='screen')
                for spec in system.node_specs(controller, sensing, sim)]
    assert nodes == expected
    assert [node['executable'] for node in nodes] == (
        ['linearizer', 'wall_controller'] + (['tau_sim'] if sim else []))
    for node in nodes:
        for entry in node['parameters']:
            assert isinstance(entry, dict) or Path(entry).is_file(), entry


def test_launch_defaults_are_lqr_realistic_simulated(launch_module):
    """With no arguments: the LQR for the realistic device on the simulated one."""
    nodes = _launch(launch_module['generate_launch_description']())
    assert nodes == [dict(system.launch_arguments(spec), output='screen')
                     for spec in system.node_specs('lqr', 'realistic', True)]


# --- the orchestration's command lines ----------------------------------------------------


def test_experiment_commands_are_the_description(tau):
    """The experiment's nodes: the description's (ideal device, tau_sim) plus its own."""
    from tau_haptics_ros.ros.experiment import experiment_commands, mechanism_args
    from tau_haptics_ros.sim.scenario import params_for
    commands = experiment_commands('lqr')
    assert list(commands) == ['linearizer', 'wall_controller', 'tau_sim']
    specs = {spec.name: spec for spec in system.node_specs('lqr', 'ideal', True)}
    assert assert_described(commands['linearizer'], specs['linearizer']) == []
    assert assert_described(commands['wall_controller'], specs['wall_controller']) == [
        'state_timeout:=5.0']
    assert assert_described(commands['tau_sim'], specs['tau_sim']) == [
        'wait_for_subscribers:=2']
    # a caller's files, the PIDs without a linearizer, the scenario's parameters last
    mine = config_path('pid_realistic.yaml')
    node_args = mechanism_args(tau, params_for(tau, 'pid'))
    commands = experiment_commands('pid', mine, sim_args=['sensing:=realistic'],
                                   pose=[0.0] * 6, node_args=node_args, sensing='realistic')
    assert list(commands) == ['wall_controller', 'tau_sim']
    specs = {spec.name: spec for spec in system.node_specs('pid', 'realistic', True)}
    assert assert_described(commands['wall_controller'], specs['wall_controller'],
                            files=[mine]) == ['state_timeout:=5.0',
                                              *node_args['wall_controller']]
    extra = assert_described(commands['tau_sim'], specs['tau_sim'])
    assert extra[:2] == ['wait_for_subscribers:=2', 'sensing:=realistic']
    assert extra[2:-1] == node_args['tau_sim'] and extra[-1].startswith('initial_pose:=[')


def test_soak_commands_are_the_description():
    """The soak's nodes: the description's (realistic device, tau_sim) plus its own."""
    from tau_haptics_ros.ros.soak import soak_commands
    for kind in system.CONTROLLERS:
        commands = soak_commands(kind, 5.0, push_every=1.5, niceness=0, realtime_priority=50)
        assert list(commands) == (['linearizer'] if kind == 'lqr' else []) + [
            'wall_controller', 'tau_sim']
        specs = {spec.name: spec for spec in system.node_specs(kind, 'realistic', True)}
        realtime = ['realtime_priority:=50', 'niceness:=0']
        if kind == 'lqr':
            assert assert_described(commands['linearizer'], specs['linearizer']) == []
        assert assert_described(commands['wall_controller'],
                                specs['wall_controller']) == realtime
        extra = assert_described(commands['tau_sim'], specs['tau_sim'])
        assert extra[:6] == [*realtime, 'mode:=free', 'duration:=5.0',
                             'wait_for_subscribers:=1', 'wait_for_pose_subscribers:=1']
        assert [p.split(':=')[0] for p in extra[6:]] == ['disturbance.start_times',
                                                         'disturbance.wrenches']


@pytest.mark.parametrize('scenario', ['sim_restart', 'controller_stall'])
def test_fault_commands_are_the_description(tau, scenario):
    """The fault scenarios' nodes: the description's (ideal device, tau_sim) plus their own."""
    from tau_haptics_ros.ros.experiment import mechanism_args
    from tau_haptics_ros.ros.faults import SIM_ARGS, STATE_TIMEOUT, fault_commands
    kind, commands, flat = fault_commands(scenario, tau)
    assert kind == ('pid' if scenario == 'controller_stall' else 'lqr')
    per_node = mechanism_args(tau, flat)
    specs = {spec.name: spec for spec in system.node_specs(kind, 'ideal', True)}
    assert assert_described(commands['linearizer'], specs['linearizer']) == per_node[
        'linearizer']
    assert assert_described(commands['wall_controller'], specs['wall_controller']) == [
        'state_timeout:={}'.format(STATE_TIMEOUT), *per_node['wall_controller']]
    assert assert_described(commands['tau_sim'], specs['tau_sim']) == [
        *SIM_ARGS, *per_node['tau_sim']]


def test_bench_commands_are_the_description(tau):
    """The bench's controller is the real-device PID (it is the device), tau_sim simulated."""
    from tau_haptics_ros.ros.bench_ros import ECHO_COMMAND, bench_commands
    from tau_haptics_ros.ros.experiment import mechanism_args
    from tau_haptics_ros.sim.scenario import params_for
    commands = bench_commands(tau, lockstep_s=2.0)
    per_node = mechanism_args(tau, params_for(tau, 'pid'))
    controller = system.node_spec('wall_controller', 'pid', 'ideal', sim=False)
    assert assert_described(commands['wall_controller'], controller) == per_node[
        'wall_controller']
    sim = system.node_spec('tau_sim', 'pid', 'ideal', sim=True)
    assert assert_described(commands['tau_sim'], sim) == [
        'duration:=2.0', 'wait_for_subscribers:=1', *per_node['tau_sim']]
    assert commands['echo'] == list(ECHO_COMMAND)


# --- the orchestration's start paths ------------------------------------------------------


class _Stop(Exception):
    """Raised by the Popen stand-in once it has seen the commands a test asks for."""


class _Process:
    pid = 0
    returncode = 0

    def poll(self):
        return 0

    def wait(self, timeout=None):
        return 0


@pytest.fixture
def popen(monkeypatch):
    """Replace subprocess.Popen: record each command; stop the run at the ``stop_at``-th."""
    calls = types.SimpleNamespace(commands=[], stop_at=1)

    def fake(command, **kwargs):
        calls.commands.append(list(command))
        if len(calls.commands) >= calls.stop_at:
            raise _Stop()
        return _Process()
    monkeypatch.setattr(subprocess, 'Popen', fake)
    return calls


@pytest.mark.ros
def test_experiment_starts_its_commands(popen, tmp_path):
    """run_ros_experiment starts experiment_commands', in order (up to its first wait)."""
    from tau_haptics_ros.ros.experiment import experiment_commands, run_ros_experiment
    popen.stop_at = 2
    with pytest.raises(_Stop):
        run_ros_experiment('lqr', tmp_path)
    commands = experiment_commands('lqr')
    assert popen.commands == [commands['linearizer'], commands['wall_controller']]


@pytest.mark.ros
def test_soak_starts_its_commands(popen, tmp_path):
    """run_soak starts soak_commands' (up to its first wait)."""
    from tau_haptics_ros.ros.soak import run_soak, soak_commands
    popen.stop_at = 1
    with pytest.raises(_Stop):
        run_soak('pid', seconds=2.0, load=0, out_dir=tmp_path, period_us=1.0)
    assert popen.commands == [soak_commands('pid', 2.0)['wall_controller']]


@pytest.mark.ros
def test_faults_start_their_commands(popen, tmp_path, tau):
    """run_fault starts fault_commands', all three before its first wait."""
    from tau_haptics_ros.ros.faults import fault_commands, run_fault
    popen.stop_at = 3
    with pytest.raises(_Stop):
        run_fault('sim_restart', tmp_path)
    _, commands, _ = fault_commands('sim_restart', tau)
    assert popen.commands == list(commands.values())


@pytest.mark.ros
def test_bench_starts_its_commands(popen, tmp_path, tau):
    """run_ros_benchmarks starts bench_commands' (up to its first wait)."""
    from tau_haptics_ros.ros.bench_ros import bench_commands, run_ros_benchmarks
    popen.stop_at = 2
    with pytest.raises(_Stop):
        run_ros_benchmarks(tau, log_dir=tmp_path)
    commands = bench_commands(tau)
    assert popen.commands == [commands['wall_controller'], commands['echo']]
