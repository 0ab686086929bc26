"""Linters as tests, in the ament style: flake8 (ament_flake8) and pep257 (ament_pep257).

flake8 reads its settings from the ``[flake8]`` section of setup.cfg (max-line-length 99).
The docstring check is pydocstyle's pep257 convention less ament_pep257's default ignores,
so a missing docstring is not an error but a malformed one is.
"""

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
LINTED = ['setup.py', 'tau_haptics_ros', 'test', 'launch']
# ament_pep257's default --ignore list.
AMENT_PEP257_IGNORE = {'D100', 'D101', 'D102', 'D103', 'D104', 'D105', 'D106', 'D107',
                       'D203', 'D212', 'D404'}


def python_files():
    """Return the linted Python files, sorted."""
    files = []
    for name in LINTED:
        path = REPO / name
        files.extend(sorted(path.rglob('*.py')) if path.is_dir() else [path])
    return [path for path in files if '__pycache__' not in path.parts]


def test_flake8():
    """flake8 reports nothing on the package, the tests and setup.py."""
    pytest.importorskip('flake8')
    process = subprocess.run([sys.executable, '-m', 'flake8'] + LINTED, cwd=str(REPO),
                             capture_output=True, text=True, timeout=300, check=False)
    assert process.returncode == 0, 'flake8 found problems:\n{}{}'.format(
        process.stdout, process.stderr)


def test_pep257():
    """Docstrings follow pep257 as ament_pep257 checks it."""
    pydocstyle = pytest.importorskip('pydocstyle')
    from pydocstyle.violations import conventions
    select = sorted(conventions['pep257'] - AMENT_PEP257_IGNORE)
    problems = []
    for error in pydocstyle.check([str(path) for path in python_files()], select=select):
        if hasattr(error, 'code'):
            problems.append('{}:{}: {}'.format(
                Path(error.filename).relative_to(REPO), error.line, error.message))
        else:  # a file pydocstyle could not parse
            problems.append(str(error))
    assert not problems, '{} docstring problems:\n{}'.format(len(problems),
                                                             '\n'.join(problems))
