"""tau_haptics_ros.resources finds package data in a checkout, a venv prefix and the ament index.

The install cases are built for real in temporary folders: a copy of the package's
``resources.py`` placed as a pip install places it (``<prefix>/lib/pythonX.Y/site-packages``)
next to a ``<prefix>/share/tau_haptics_ros`` tree, and a fake ament prefix found only through
``AMENT_PREFIX_PATH``. Each runs in a fresh interpreter with the working directory outside the
checkout. (The colcon install is checked in test_build.py.)
"""

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tau_haptics_ros import resources

REPO = Path(__file__).resolve().parent.parent
PACKAGE = 'tau_haptics_ros'


def make_share(prefix, files):
    """Create ``<prefix>/share/tau_haptics_ros/<file>`` for each relative file name."""
    share = prefix / 'share' / PACKAGE
    for name in files:
        path = share / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text('<!-- {} -->\n'.format(name))
    return share


def copy_package(destination):
    """Copy the package's ``__init__.py`` and ``resources.py`` into ``destination``."""
    package = destination / PACKAGE
    package.mkdir(parents=True)
    for name in ['__init__.py', 'resources.py']:
        shutil.copy2(str(REPO / PACKAGE / name), str(package / name))
    return package


def resolve_in_subprocess(import_dir, cwd, expression, extra_env=None):
    """Import the package from ``import_dir`` in a fresh python; return ``expression``'s str."""
    env = {key: value for key, value in os.environ.items()
           if key not in ('AMENT_PREFIX_PATH', 'PYTHONPATH')}
    env.update(extra_env or {})
    code = ('import sys; sys.path.insert(0, {!r}); '
            'from tau_haptics_ros import resources as r; '
            'print(r.__file__); print({})'.format(str(import_dir), expression))
    process = subprocess.run([sys.executable, '-c', code], cwd=str(cwd), env=env,
                             capture_output=True, text=True, timeout=120, check=False)
    assert process.returncode == 0, 'stdout:\n{}\nstderr:\n{}'.format(process.stdout,
                                                                      process.stderr)
    module_file, value = process.stdout.strip().splitlines()[-2:]
    assert Path(module_file).parent.parent == import_dir, \
        'imported {}, not the copy in {}'.format(module_file, import_dir)
    return value


def test_source_checkout_is_the_share_dir():
    """Run from this checkout, the data directory is the checkout itself."""
    assert Path(resources.__file__).resolve().parent.parent == REPO
    assert resources.share_dir() == REPO


def test_default_urdf_in_source_checkout():
    """urdf_path() finds urdf/tau.urdf of the checkout."""
    assert resources.urdf_path() == REPO / 'urdf' / 'tau.urdf'
    assert resources.urdf_path().is_file()


@pytest.mark.parametrize('name', sorted(path.name for path in (REPO / 'config').glob('*')
                                        if path.is_file()))
def test_config_files_in_source_checkout(name):
    """config_path() finds each file of config/ in the checkout."""
    assert resources.config_path(name) == REPO / 'config' / name


def test_explicit_prefix(tmp_path):
    """With ``prefix=``, files resolve under ``<prefix>/share/tau_haptics_ros``."""
    share = make_share(tmp_path, ['urdf/x.urdf', 'config/c.yaml'])
    assert resources.share_dir(prefix=tmp_path) == share
    assert resources.urdf_path('x.urdf', prefix=tmp_path) == share / 'urdf' / 'x.urdf'
    assert resources.config_path('c.yaml', prefix=tmp_path) == share / 'config' / 'c.yaml'


def test_venv_style_install(tmp_path):
    """A pip install: the module in site-packages finds ``<prefix>/share/tau_haptics_ros``."""
    prefix = tmp_path / 'venv'
    version = 'python{}.{}'.format(*sys.version_info[:2])
    site = prefix / 'lib' / version / 'site-packages'
    copy_package(site)
    share = make_share(prefix, ['package.xml', 'urdf/tau.urdf', 'config/lqr.yaml'])
    found = resolve_in_subprocess(site, tmp_path, 'r.urdf_path()')
    assert Path(found) == share / 'urdf' / 'tau.urdf'
    found = resolve_in_subprocess(site, tmp_path, 'r.config_path("lqr.yaml")')
    assert Path(found) == share / 'config' / 'lqr.yaml'


def test_ament_index(tmp_path):
    """Outside checkout and prefix layouts, the ament index (AMENT_PREFIX_PATH) is used."""
    pytest.importorskip('ament_index_python')
    prefix = tmp_path / 'ament_prefix'
    marker = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / PACKAGE
    marker.parent.mkdir(parents=True)
    marker.write_text('')
    share = make_share(prefix, ['package.xml', 'urdf/tau.urdf'])
    loose = tmp_path / 'loose'  # neither a checkout nor a site-packages folder
    copy_package(loose)
    found = resolve_in_subprocess(loose, tmp_path, 'r.urdf_path()',
                                  {'AMENT_PREFIX_PATH': str(prefix)})
    assert Path(found) == share / 'urdf' / 'tau.urdf'


def test_missing_file_names_every_place(tmp_path):
    """A missing file raises FileNotFoundError naming the file and each place searched."""
    with pytest.raises(FileNotFoundError) as raised:
        resources.urdf_path('no_such_robot.urdf')
    message = str(raised.value)
    assert 'no_such_robot.urdf' in message
    for label, path in resources.search_paths():
        assert label in message
        if path is not None:
            assert str(path) in message


def test_missing_share_dir_names_the_prefix(tmp_path):
    """An empty prefix raises FileNotFoundError naming where it looked."""
    with pytest.raises(FileNotFoundError, match='share/tau_haptics_ros'):
        resources.share_dir(prefix=tmp_path)
    with pytest.raises(FileNotFoundError, match=re.escape(str(tmp_path))):
        resources.config_path('lqr.yaml', prefix=tmp_path)


@pytest.mark.parametrize('name', ['', '../package.xml', '/etc/hostname'])
def test_names_must_stay_inside_their_folder(name):
    """File names are relative paths inside urdf/ or config/."""
    with pytest.raises(ValueError, match='relative path'):
        resources.urdf_path(name)


def test_imports_no_ros():
    """The module is usable without a ROS client library."""
    code = 'import sys, tau_haptics_ros.resources; print("rclpy" in sys.modules)'
    process = subprocess.run([sys.executable, '-c', code], cwd=str(REPO), capture_output=True,
                             text=True, timeout=120, check=False)
    assert process.returncode == 0, process.stderr
    assert process.stdout.strip() == 'False'
