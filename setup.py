"""Build and install ``tau_haptics_ros`` (ament_python: colcon, or pip into a venv)."""

import os
import xml.etree.ElementTree as ElementTree

from setuptools import find_packages
from setuptools import setup

PACKAGE_NAME = 'tau_haptics_ros'
HERE = os.path.dirname(os.path.abspath(__file__))

# Every executable of the package, in ONE place.  colcon installs each into
# <prefix>/lib/tau_haptics_ros/<name> (see setup.cfg), which is where `ros2 run` looks;
# test/test_build.py reads this list (by parsing, so keep it a literal list of strings).
CONSOLE_SCRIPTS = [
    'tau-haptics = tau_haptics_ros.cli:main',
    'linearizer = tau_haptics_ros.ros.linearizer:main',
    'wall_controller = tau_haptics_ros.ros.wall_controller:main',
    'tau_sim = tau_haptics_ros.ros.tau_sim:main',
]


def package_version():
    """Return the version declared in package.xml (the single source of the version)."""
    root = ElementTree.parse(os.path.join(HERE, 'package.xml')).getroot()
    return root.findtext('version').strip()


def share_data_files(*directories):
    """Map each file under ``directories`` to ``share/<package>/<same relative folder>``.

    Missing or empty directories contribute nothing, so e.g. ``config/`` may be absent.
    Paths are relative to this file, as setuptools requires.
    """
    entries = []
    for directory in directories:
        for folder, subfolders, files in os.walk(os.path.join(HERE, directory)):
            subfolders[:] = sorted(d for d in subfolders if not d.startswith(('.', '__')))
            files = sorted(f for f in files if not f.startswith('.'))
            if not files:
                continue
            relative = os.path.relpath(folder, HERE)
            target = os.path.join('share', PACKAGE_NAME, relative)
            entries.append((target, [os.path.join(relative, f) for f in files]))
    return entries


setup(
    name=PACKAGE_NAME,
    version=package_version(),
    packages=find_packages(exclude=['test', 'test.*']),
    # the native physics, when `make native` built it in this checkout (not built here: a
    # colcon build without it runs the simulator's Python path)
    package_data={PACKAGE_NAME: ['_physics*.so', '_laws*.so']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE_NAME]),
        ('share/' + PACKAGE_NAME, ['package.xml']),
    ] + share_data_files('urdf', 'config', 'launch'),
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='TAU haptics maintainers',
    maintainer_email='tau-haptics@example.com',
    description='Position control of a stiff virtual wall on the TAU 6-DOF parallel haptic '
                'device (LQR with integral action vs 2-DOF PIDs), with ROS 2 nodes.',
    license='Apache-2.0',
    python_requires='>=3.10',
    entry_points={
        'console_scripts': CONSOLE_SCRIPTS,
    },
)
