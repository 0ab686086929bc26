"""Packaging: package.xml is valid, and a colcon build installs what ``ros2 run`` relies on.

The colcon tests build this checkout into a temporary folder (never into the repository)
with the interpreter running the tests, in each install layout users meet: isolated (colcon's
default), merged (``--merge-install``) and ``--symlink-install``. They then check the ament
index marker, one executable in ``<prefix>/lib/tau_haptics_ros/`` per console script declared
in setup.py, the installed share files, the environment ``setup.bash`` gives, that the CLI
starts, and that :mod:`tau_haptics_ros.resources` resolves into the install.
"""

import ast
import configparser
import filecmp
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
PACKAGE = 'tau_haptics_ros'
DATA_DIRS = ['urdf', 'config', 'launch']
# Variables that would chain the build to another ROS or colcon install.
FOREIGN_VARIABLES = ['AMENT_PREFIX_PATH', 'COLCON_PREFIX_PATH', 'CMAKE_PREFIX_PATH',
                     'PYTHONPATH', 'COLCON_HOME', 'COLCON_DEFAULTS_FILE']
COLCON_TIMEOUT = 600
RUN_TIMEOUT = 120

try:
    import colcon_core  # noqa: F401
except ImportError as error:
    COLCON_IMPORT_ERROR = error
else:
    COLCON_IMPORT_ERROR = None

needs_colcon = pytest.mark.skipif(
    COLCON_IMPORT_ERROR is not None,
    reason='colcon is not importable from {} ({}); install colcon-common-extensions '
           '(`make test` does)'.format(sys.executable, COLCON_IMPORT_ERROR))


def console_scripts():
    """Return setup.py's ``CONSOLE_SCRIPTS`` as {executable: 'module:function'} (parsed)."""
    tree = ast.parse((REPO / 'setup.py').read_text(), filename='setup.py')
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(
                isinstance(target, ast.Name) and target.id == 'CONSOLE_SCRIPTS'
                for target in node.targets):
            entries = ast.literal_eval(node.value)
            return dict((part.strip() for part in entry.split('=', 1)) for entry in entries)
    raise AssertionError('setup.py has no top-level CONSOLE_SCRIPTS = [...] list')


def declared_console_scripts():
    """Return the executable names of setup.py's ``CONSOLE_SCRIPTS`` list (parsed, not run)."""
    return list(console_scripts())


def source_data_files():
    """Return the data files of the checkout, relative to it (urdf/, config/, launch/)."""
    files = []
    for directory in DATA_DIRS:
        for path in sorted((REPO / directory).rglob('*')):
            relative = path.relative_to(REPO)
            if path.is_file() and not any(part.startswith(('.', '__')) for part in
                                          relative.parts):
                files.append(relative)
    return files


def clean_environment():
    """Return os.environ without variables that would chain to another install."""
    return {key: value for key, value in os.environ.items() if key not in FOREIGN_VARIABLES}


def run(command, cwd, env=None, timeout=RUN_TIMEOUT):
    """Run ``command``; return the completed process with its output captured."""
    return subprocess.run(command, cwd=cwd, env=env if env is not None else clean_environment(),
                          capture_output=True, text=True, timeout=timeout, check=False)


def run_sourced(install, command, cwd):
    """Run ``command`` in bash after ``source <install>/setup.bash``."""
    script = 'source "$1/setup.bash" && shift && exec "$@"'
    return run(['bash', '-c', script, 'bash', str(install)] + list(command), cwd=cwd)


def explain(process):
    """Return a failure message with the command and its output."""
    return 'command {} exited {}\n--- stdout:\n{}\n--- stderr:\n{}'.format(
        process.args, process.returncode, process.stdout, process.stderr)


LAYOUTS = {
    'isolated': [],
    'merged': ['--merge-install'],
    'symlink': ['--symlink-install'],
}


@pytest.fixture(scope='module', params=sorted(LAYOUTS))
def colcon_install(request, tmp_path_factory):
    """Build the checkout with colcon in one layout; return (layout, install base, prefix)."""
    layout = request.param
    base = tmp_path_factory.mktemp('colcon-' + layout)
    env = clean_environment()
    env['COLCON_HOME'] = str(base / 'colcon_home')  # no user defaults.yaml or mixins
    colcon = [sys.executable, '-c',
              'import sys; from colcon_core.command import main; '
              'sys.argv[0] = "colcon"; sys.exit(main())']
    command = colcon + [
        '--log-base', str(base / 'log'), 'build',
        '--base-paths', str(REPO), '--packages-select', PACKAGE,
        '--build-base', str(base / 'build'), '--install-base', str(base / 'install'),
        '--event-handlers', 'console_direct+',
    ] + LAYOUTS[layout]
    process = run(command, cwd=base, env=env, timeout=COLCON_TIMEOUT)
    assert process.returncode == 0, explain(process)
    install = base / 'install'
    prefix = install if layout == 'merged' else install / PACKAGE
    return layout, install, prefix


def test_console_scripts_are_declared():
    """setup.py declares the CLI, so the colcon checks below cover something."""
    scripts = declared_console_scripts()
    assert scripts, 'setup.py CONSOLE_SCRIPTS is empty'
    assert len(scripts) == len(set(scripts)), 'duplicate executables: {}'.format(scripts)
    assert 'tau-haptics' in scripts, 'tau-haptics missing from CONSOLE_SCRIPTS {}'.format(
        scripts)


def test_package_xml_is_valid_format_3():
    """package.xml parses with catkin_pkg (as colcon does) as a valid ament_python package."""
    catkin_package = pytest.importorskip('catkin_pkg.package')
    package = catkin_package.parse_package(str(REPO))  # raises InvalidPackage if invalid
    assert package.package_format == 3
    assert package.name == PACKAGE
    assert package.get_build_type() == 'ament_python'
    assert package.licenses == ['Apache-2.0']
    assert package.maintainers, 'package.xml names no maintainer'
    for maintainer in package.maintainers:
        assert re.fullmatch(r'[^@\s]+@[^@\s]+\.[A-Za-z]{2,}', maintainer.email or ''), \
            'maintainer {!r} has an invalid e-mail {!r}'.format(maintainer.name,
                                                                maintainer.email)
    exec_depends = {dependency.name for dependency in package.exec_depends}
    for name in ['rclpy', 'std_msgs', 'sensor_msgs', 'geometry_msgs', 'rosgraph_msgs',
                 'ament_index_python', 'python3-numpy', 'python3-scipy']:
        assert name in exec_depends, '{} missing from exec_depend'.format(name)


def test_versions_agree():
    """The package version is the same in package.xml and tau_haptics_ros.__version__."""
    catkin_package = pytest.importorskip('catkin_pkg.package')
    import tau_haptics_ros
    assert catkin_package.parse_package(str(REPO)).version == tau_haptics_ros.__version__


@needs_colcon
def test_ament_index_marker(colcon_install):
    """``ros2 run`` finds the package through the ament index marker."""
    _, _, prefix = colcon_install
    marker = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / PACKAGE
    assert marker.is_file(), '{} missing'.format(marker)


@needs_colcon
def test_every_console_script_is_installed(colcon_install):
    """Each executable of setup.py lands in ``<prefix>/lib/tau_haptics_ros/``."""
    _, _, prefix = colcon_install
    for name in declared_console_scripts():
        executable = prefix / 'lib' / PACKAGE / name
        assert executable.is_file(), '{} missing'.format(executable)
        assert os.access(str(executable), os.X_OK), '{} is not executable'.format(executable)


@needs_colcon
def test_installed_entry_points_match_declaration(colcon_install):
    """The installed metadata lists exactly the console scripts of CONSOLE_SCRIPTS."""
    layout, install, prefix = colcon_install
    if layout == 'symlink':  # metadata stays in the build folder, linked from an egg-link
        pattern = 'build/{0}/{0}.egg-info/entry_points.txt'.format(PACKAGE)
        entry_points = list(install.parent.glob(pattern))
    else:
        pattern = 'lib/python*/site-packages/{}-*/entry_points.txt'.format(PACKAGE)
        entry_points = list(prefix.glob(pattern))
    assert len(entry_points) == 1, 'expected one entry_points.txt, found {}'.format(
        entry_points)
    parser = configparser.ConfigParser()
    parser.read(entry_points[0])
    assert sorted(parser['console_scripts']) == sorted(declared_console_scripts())


@needs_colcon
def test_share_files_are_installed(colcon_install):
    """package.xml and every file of urdf/, config/ and launch/ land in share/tau_haptics_ros."""
    _, _, prefix = colcon_install
    share = prefix / 'share' / PACKAGE
    files = [Path('package.xml')] + source_data_files()
    for directory in DATA_DIRS:
        assert any(path.parts[0] == directory for path in files), 'no file in {}/{}'.format(
            REPO, directory)
    assert Path('launch', 'wall.launch.py') in files, 'no launch/wall.launch.py'
    for relative in files:
        installed = share / relative
        assert installed.is_file(), '{} missing'.format(installed)
        assert filecmp.cmp(str(REPO / relative), str(installed), shallow=False), \
            '{} differs from {}'.format(installed, REPO / relative)


@needs_colcon
def test_setup_bash_sets_ament_prefix_path(colcon_install, tmp_path):
    """Sourcing setup.bash puts the package prefix on AMENT_PREFIX_PATH."""
    _, install, prefix = colcon_install
    process = run_sourced(install, ['bash', '-c', 'echo "$AMENT_PREFIX_PATH"'], cwd=tmp_path)
    assert process.returncode == 0, explain(process)
    paths = process.stdout.strip().splitlines()[-1].split(os.pathsep)
    assert str(prefix) in paths, 'AMENT_PREFIX_PATH={} lacks {}'.format(paths, prefix)


@needs_colcon
def test_ament_index_resolves_executables(colcon_install, tmp_path):
    """As ``ros2 run`` does: get_package_prefix() + lib/<package>/<executable>."""
    _, install, prefix = colcon_install
    code = ('from ament_index_python.packages import get_package_prefix; '
            'print(get_package_prefix({!r}))'.format(PACKAGE))
    process = run_sourced(install, [sys.executable, '-c', code], cwd=tmp_path)
    assert process.returncode == 0, explain(process)
    found = Path(process.stdout.strip().splitlines()[-1])
    assert found == prefix
    for name in declared_console_scripts():
        assert (found / 'lib' / PACKAGE / name).is_file()


@needs_colcon
@pytest.mark.parametrize('name', declared_console_scripts())
def test_installed_executable_runs(colcon_install, tmp_path, name):
    """Each installed executable starts from the install and answers --help with exit 0.

    The nodes print their documentation without starting ROS (tau_haptics_ros.ros.runner).
    """
    _, install, prefix = colcon_install
    process = run_sourced(install, [str(prefix / 'lib' / PACKAGE / name), '--help'],
                          cwd=tmp_path)
    assert process.returncode == 0, explain(process)
    assert process.stdout.strip(), explain(process)


@needs_colcon
def test_resources_resolve_into_install(colcon_install, tmp_path):
    """From the colcon install, resources.urdf_path() finds the installed URDF."""
    layout, install, prefix = colcon_install
    code = ('import tau_haptics_ros.resources as r; print(r.__file__); '
            'print(r.urdf_path())')
    process = run_sourced(install, [sys.executable, '-c', code], cwd=tmp_path)
    assert process.returncode == 0, explain(process)
    module_file, urdf = (Path(line) for line in process.stdout.strip().splitlines()[-2:])
    installed_urdf = prefix / 'share' / PACKAGE / 'urdf' / 'tau.urdf'
    if layout == 'symlink':
        # The code is the checkout's (through symlinks), and so is the data it finds.
        assert urdf.resolve() == installed_urdf.resolve()
    else:
        assert install in module_file.parents, 'imported {} not from {}'.format(
            module_file, install)
        assert urdf == installed_urdf


@needs_colcon
def test_launch_description_resolves_into_install(colcon_install, tmp_path):
    """The launch file's nodes are installed executables with installed parameter files.

    Read from the install, as wall.launch.py reads it: tau_haptics_ros.ros.system, for
    every variant.
    """
    layout, install, prefix = colcon_install
    code = ('import json; from tau_haptics_ros.ros import system; '
            'print(json.dumps([system.launch_arguments(spec) '
            'for c in system.CONTROLLERS for s in system.SENSINGS for sim in (True, False) '
            'for spec in system.node_specs(c, s, sim)]))')
    process = run_sourced(install, [sys.executable, '-c', code], cwd=tmp_path)
    assert process.returncode == 0, explain(process)
    nodes = json.loads(process.stdout.strip().splitlines()[-1])
    share = (prefix / 'share' / PACKAGE).resolve()
    for node in nodes:
        executable = prefix / 'lib' / PACKAGE / node['executable']
        assert executable.is_file(), '{} missing'.format(executable)
        for entry in node['parameters']:
            if isinstance(entry, str):
                path = Path(entry)
                assert path.is_file(), '{} missing'.format(path)
                if layout != 'symlink':   # symlinked: the checkout's files, as resources says
                    assert share in path.resolve().parents, '{} not in {}'.format(path, share)
