"""Build the optional C++ hot paths, ``tau_haptics_ros._physics`` and ``_laws`` (``make venv``).

``python -m tau_haptics_ros.build_native [--force] [--optional]`` compiles
``tau_haptics_ros/_physics.cpp`` with g++ against the C++ headers that the pinned wheels ship
(Pinocchio's and Boost's in ``pin``'s cmeel prefix, Eigen's in ``cmeel-eigen``, pybind11's),
header-only: the module builds its own Pinocchio model and links no Pinocchio library, so no
object crosses between two binding libraries; and ``tau_haptics_ros/_laws.cpp`` (the control
laws' and the device's sensing's per-period arithmetic) against pybind11's alone. The
modules land beside their sources (an editable install finds them; ``setup.py``'s package
data takes them into a colcon install). Each is rebuilt when its source is newer. Without
them (no compiler, ``--optional`` and a failed build), the simulator and the laws run their
Python paths, which compute the same (``dynamics.Simulator``, ``engine``;
``control/pid.py``, ``control/loop.py``, ``sim/sensing.py``).

One build of ``_physics`` takes about 3 minutes on a 2-core machine (Pinocchio's templates),
one of ``_laws`` a few seconds.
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
#: The modules built, by name: their sources, whether they need Pinocchio's headers, and
#: their own flags (``_laws`` without floating-point contraction: it computes what its
#: Python reference computes in numpy's order, and a fused multiply-add would round once
#: where numpy rounds twice)
MODULES = {'_laws': (HERE / '_laws.cpp', False, ('-ffp-contract=off',)),
           '_physics': (SOURCE, True, ())}
#: Pinocchio's own compile definitions (its CMake target's INTERFACE_COMPILE_DEFINITIONS,
#: less the template instantiation: this build instantiates what it uses itself)
DEFINES = ['BOOST_MPL_LIMIT_LIST_SIZE=30', 'BOOST_MPL_LIMIT_VECTOR_SIZE=30',
           'BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS', 'BOOST_FUSION_INVOKE_MAX_ARITY=12',
           'NDEBUG']


def target(name='_physics'):
    """Return the path of a compiled module (beside its source)."""
    return HERE / (name + sysconfig.get_config_var('EXT_SUFFIX'))


def include_dirs(pinocchio_headers=True):
    """Return the include folders: the cmeel prefix (Pinocchio, Boost), Eigen, pybind11, Python.

    Without ``pinocchio_headers``: pybind11's and Python's only.

    Raises
    ------
    FileNotFoundError
        A header folder is missing (the message names it and the package that ships it).
    """
    import pybind11
    folders = [(pathlib.Path(pybind11.get_include()), 'pybind11'),
               (pathlib.Path(sysconfig.get_paths()['include']), 'the Python headers')]
    if pinocchio_headers:
        import pinocchio
        prefix = pathlib.Path(pinocchio.__file__).resolve().parents[4]   # .../cmeel.prefix
        folders = [(prefix / 'include', 'pin'),
                   (prefix / 'include' / 'eigen3', 'cmeel-eigen')] + folders
        if not (prefix / 'include' / 'eigen3' / 'Eigen' / 'Core').is_file():
            raise FileNotFoundError(f'{prefix}/include/eigen3/Eigen/Core: missing '
                                    f'(cmeel-eigen)')
    for folder, package in folders:
        if not folder.is_dir():
            raise FileNotFoundError(f'{folder}: no such header folder (installed by {package})')
    return [str(folder) for folder, _ in folders]


def command(out, name='_physics'):
    """Return the g++ command line that builds module ``name`` (:data:`MODULES`) into ``out``."""
    compiler = os.environ.get('CXX') or shutil.which('g++') or shutil.which('c++')
    if compiler is None:
        raise FileNotFoundError('no C++ compiler: neither $CXX nor g++ nor c++ is on PATH '
                                '(apt-get install g++)')
    source, pinocchio_headers, flags = MODULES[name]
    defines = DEFINES if pinocchio_headers else ['NDEBUG']
    return ([compiler, '-O3', '-std=c++17', '-shared', '-fPIC', '-fvisibility=hidden',
             '-Wno-deprecated-declarations', *flags]
            + [f'-D{d}' for d in defines]
            + [f'-I{d}' for d in include_dirs(pinocchio_headers)]
            + [str(source), '-o', str(out)])


def build(force=False):
    """Build each module that is missing or older than its source; return their paths."""
    built = []
    for name, (source, _, _) in MODULES.items():
        out = target(name)
        if force or not out.is_file() or out.stat().st_mtime < source.stat().st_mtime:
            partial = out.with_name(out.name + '.partial')
            subprocess.run(command(partial, name), check=True)
            partial.replace(out)                 # never a half-written module in place
        built.append(out)
    return built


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
        print(f'native modules not built: {err}', file=sys.stderr)
        return 0 if args.optional else 1
    print('native modules: ' + ', '.join(str(path) for path in out))
    return 0


if __name__ == '__main__':
    sys.exit(main())
