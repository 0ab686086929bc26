"""Locate the package's data files (URDF, parameter files) in every kind of install.

The data directory (``share_dir()``) holds ``package.xml``, ``urdf/`` and ``config/``. It is
looked for, in this order, and the first existing one is used:

1. the source checkout this module was imported from: the folder holding ``package.xml``
   next to the ``tau_haptics_ros/`` package folder (also an editable ``pip install -e``);
2. ``<prefix>/share/tau_haptics_ros`` of the prefix this module is installed in, derived
   from the module's own path ``<prefix>/lib/pythonX.Y/site-packages/tau_haptics_ros/``
   (a pip install into a venv, and a colcon install, merged or isolated);
3. the ament index: ``ament_index_python.packages.get_package_share_directory`` through
   ``AMENT_PREFIX_PATH`` (a sourced colcon or ROS install; skipped if ament_index_python is
   not installed);
4. ``<sys.prefix>/share/tau_haptics_ros`` (pip's location for ``data_files``).

Places 1 and 2 come first so that the data used always belongs to the code that runs, even
when several installs are on the path.

This module imports no ROS client library.
"""

import os
import sys
from pathlib import Path

__all__ = ['PACKAGE_NAME', 'search_paths', 'share_dir', 'urdf_path', 'config_path']

PACKAGE_NAME = 'tau_haptics_ros'


def _source_checkout():
    """Return the source checkout root of this module, or None if not in a checkout."""
    root = Path(__file__).resolve().parent.parent
    return root if (root / 'package.xml').is_file() else None


def _module_prefix_share():
    """Return ``<prefix>/share/<package>`` for the prefix this module is installed in.

    Returns None when the module does not sit in a ``lib*/python*/*-packages`` folder.
    """
    package_dir = Path(__file__).resolve().parent
    site_dir = package_dir.parent
    python_dir = site_dir.parent
    lib_dir = python_dir.parent
    if not (site_dir.name.endswith('-packages') and python_dir.name.startswith('python')
            and lib_dir.name.startswith('lib')):
        return None
    return lib_dir.parent / 'share' / PACKAGE_NAME


def _ament_share():
    """Return the ament index's share directory of the package and how it was looked up.

    Returns
    -------
    path : pathlib.Path or None
        The share directory, or None if the ament index does not know the package.
    label : str
        A description of the lookup, for error messages.
    """
    prefix_path = os.environ.get('AMENT_PREFIX_PATH', '')
    label = 'ament index (AMENT_PREFIX_PATH={!r})'.format(prefix_path)
    try:
        from ament_index_python.packages import get_package_share_directory
        from ament_index_python.packages import PackageNotFoundError
    except ImportError:
        return None, label + ': ament_index_python is not installed'
    try:
        return Path(get_package_share_directory(PACKAGE_NAME)), label
    except (PackageNotFoundError, LookupError, ValueError, OSError) as error:
        return None, '{}: {}'.format(label, error)


def search_paths(prefix=None):
    """List the candidate data directories, in the order they are searched.

    Parameters
    ----------
    prefix : str or os.PathLike, optional
        An install prefix (a venv, a colcon install, ...). If given, it is the only place
        searched: ``<prefix>/share/tau_haptics_ros``.

    Returns
    -------
    list of tuple(str, pathlib.Path or None)
        ``(description, directory)`` pairs; the directory is None where a lookup found
        nothing (the description then says why).
    """
    if prefix is not None:
        return [('prefix', Path(prefix) / 'share' / PACKAGE_NAME)]
    candidates = [
        ('source checkout', _source_checkout()),
        ('install prefix of the module', _module_prefix_share()),
    ]
    ament_path, ament_label = _ament_share()
    candidates.append((ament_label, ament_path))
    candidates.append(('sys.prefix', Path(sys.prefix) / 'share' / PACKAGE_NAME))
    return candidates


def _describe(candidates):
    """Return one line per searched place, for error messages."""
    return '\n'.join('  - {}: {}'.format(label, path if path is not None else 'not applicable')
                     for label, path in candidates)


def share_dir(prefix=None):
    """Return the package's data directory (the one holding ``urdf/`` and ``config/``).

    Parameters
    ----------
    prefix : str or os.PathLike, optional
        Search only this install prefix; see :func:`search_paths`.

    Returns
    -------
    pathlib.Path
        The first existing directory of :func:`search_paths`.

    Raises
    ------
    FileNotFoundError
        If none exists; the message names every place searched.
    """
    candidates = search_paths(prefix)
    for _, path in candidates:
        if path is not None and path.is_dir():
            return Path(os.path.abspath(path))
    raise FileNotFoundError(
        'no data directory of {} found; searched:\n{}'.format(PACKAGE_NAME,
                                                              _describe(candidates)))


def _data_file(folder, name, prefix):
    """Return ``<share_dir>/<folder>/<name>``, checking that the file exists."""
    if not name or Path(name).is_absolute() or '..' in Path(name).parts:
        raise ValueError('{} file name must be a relative path inside {}/, got {!r}'.format(
            folder, folder, name))
    directory = share_dir(prefix)
    path = directory / folder / name
    if not path.is_file():
        raise FileNotFoundError(
            '{} not found: {} does not exist (data directory chosen from:\n{})'.format(
                name, path, _describe(search_paths(prefix))))
    return path


def urdf_path(name='tau.urdf', prefix=None):
    """Return the path of a URDF file shipped with the package.

    Parameters
    ----------
    name : str, optional
        File name inside ``urdf/``; default ``'tau.urdf'``.
    prefix : str or os.PathLike, optional
        Search only this install prefix; see :func:`search_paths`.

    Returns
    -------
    pathlib.Path
        Absolute path of the existing file.

    Raises
    ------
    FileNotFoundError
        If the data directory or the file is missing; the message names the places searched.
    ValueError
        If ``name`` is empty, absolute or leaves ``urdf/``.
    """
    return _data_file('urdf', name, prefix)


def config_path(name, prefix=None):
    """Return the path of a parameter file shipped with the package.

    Parameters
    ----------
    name : str
        File name inside ``config/``, e.g. ``'lqr.yaml'``.
    prefix : str or os.PathLike, optional
        Search only this install prefix; see :func:`search_paths`.

    Returns
    -------
    pathlib.Path
        Absolute path of the existing file.

    Raises
    ------
    FileNotFoundError
        If the data directory or the file is missing; the message names the places searched.
    ValueError
        If ``name`` is empty, absolute or leaves ``config/``.
    """
    return _data_file('config', name, prefix)
