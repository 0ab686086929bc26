"""Build the simulator's optional C++ hot path, ``tau_haptics_ros._physics`` (``make venv``).

``python -m tau_haptics_ros.build_native [--force] [--optional]`` compiles
``tau_haptics_ros/_physics.cpp`` with g++ against the C++ headers that the pinned wheels ship
(Pinocchio's and Boost's in ``pin``'s cmeel prefix, Eigen's in ``cmeel-eigen``, pybind11's),
header-only: the module builds its own Pinocchio model and links no Pinocchio library, so no
object crosses between two binding libraries. The module lands beside the source (an editable
install finds it; ``setup.py``'s package data takes it into a colcon install). It is rebuilt
when the source is newer. Without it (no compiler, ``--optional`` and a failed build), the
simulator runs its Python path, which computes the same (``dynamics.Simulator``, ``engine``).

One build takes about 3 minutes on a 2-core machine (Pinocchio's templates).
"""

import argparse
import os
import pathlib
import shutil
import subprocess
import sys
import sysconfig

HERE = pathlib.Path(__file__).resolve().parent
SOURCE = HERE / '_physics.cpp'
#: Pinocchio's own compile definitions (its CMake target's INTERFACE_COMPILE_DEFINITIONS,
#: less the template instantiation: this build instantiates what it uses itself)
DEFINES = ['BOOST_MPL_LIMIT_LIST_SIZE=30', 'BOOST_MPL_LIMIT_VECTOR_SIZE=30',
           'BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS', 'BOOST_FUSION_INVOKE_MAX_ARITY=12',
           'NDEBUG']


def target():
    """Return the path of the compiled module (beside its source)."""
    return HERE / ('_physics' + sysconfig.get_config_var('EXT_SUFFIX'))


def include_dirs():
    """Return the include folders: the cmeel prefix (Pinocchio, Boost), Eigen, pybind11, Python.

    Raises
    ------
    FileNotFoundError
        A header folder is missing (the message names it and the package that ships it).
    """
    import pinocchio
    import pybind11
    prefix = pathlib.Path(pinocchio.__file__).resolve().parents[4]   # .../cmeel.prefix
    folders = [(prefix / 'include', 'pin'), (prefix / 'include' / 'eigen3', 'cmeel-eigen'),
               (pathlib.Path(pybind11.get_include()), 'pybind11'),
               (pathlib.Path(sysconfig.get_paths()['include']), 'the Python headers')]
    for folder, package in folders:
        if not folder.is_dir():
            raise FileNotFoundError(f'{folder}: no such header folder (installed by {package})')
    if not (prefix / 'include' / 'eigen3' / 'Eigen' / 'Core').is_file():
        raise FileNotFoundError(f'{prefix}/include/eigen3/Eigen/Core: missing (cmeel-eigen)')
    return [str(folder) for folder, _ in folders]


def command(out):
    """Return the g++ command line that builds the module into ``out``."""
    compiler = os.environ.get('CXX') or shutil.which('g++') or shutil.which('c++')
    if compiler is None:
        raise FileNotFoundError('no C++ compiler: neither $CXX nor g++ nor c++ is on PATH '
                                '(apt-get install g++)')
    return ([compiler, '-O3', '-std=c++17', '-shared', '-fPIC', '-fvisibility=hidden',
             '-Wno-deprecated-declarations']
            + [f'-D{d}' for d in DEFINES] + [f'-I{d}' for d in include_dirs()]
            + [str(SOURCE), '-o', str(out)])


def build(force=False):
    """Build the module if it is missing or older than its source; return its path."""
    out = target()
    if not force and out.is_file() and out.stat().st_mtime >= SOURCE.stat().st_mtime:
        return out
    partial = out.with_name(out.name + '.partial')
    subprocess.run(command(partial), check=True)
    partial.replace(out)                     # never a half-written module in place
    return out


def main(argv=None):
    """Command line: build (``--force``: even if up to date; ``--optional``: warn on failure)."""
    parser = argparse.ArgumentParser(prog='python -m tau_haptics_ros.build_native',
                                     description=__doc__.splitlines()[0])
    parser.add_argument('--force', action='store_true', help='rebuild even if up to date')
    parser.add_argument('--optional', action='store_true',
                        help='a failed build is a warning (the Python physics is used)')
    args = parser.parse_args(argv)
    try:
        out = build(args.force)
    except (OSError, subprocess.CalledProcessError) as err:
        print(f'native physics not built: {err}', file=sys.stderr)
        return 0 if args.optional else 1
    print(f'native physics: {out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
