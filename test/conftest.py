"""Shared fixtures (TAU and the test mechanisms, loaded once per session) and test marks.

Marks, set here so that no test file has to remember them:

``ros``
    the test runs ROS 2 nodes or talks over DDS (every ``test_ros_*.py``, and the tests
    marked in place). Each such test fails with a traceback after ``ROS_TEST_TIMEOUT`` s
    (pytest-timeout) instead of hanging CI; ``-m "not ros"`` runs the offline suite (what
    ``make mutants`` runs).
``subprocess``
    the test runs the package's command line or a build in other processes (slower, and
    invisible to in-process tools such as mutation testing); deselected with the above by
    ``-m "not ros and not subprocess"``.
"""

import gc
import os
import pathlib

import pytest

from tau_haptics_ros.linear import linearize
from tau_haptics_ros.mechanism import Mechanism
from tau_haptics_ros.resources import urdf_path
from tau_haptics_ros.ros.experiment import ros_environment

# DDS for every ROS test and node process: loopback only, a domain of this run's own
# (`make test` sets both; the package's defaults keep a bare `pytest` run off the network).
_dds = ros_environment()
for _name in ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_DOMAIN_ID'):
    os.environ[_name] = _dds[_name]

TEST_DIR = pathlib.Path(__file__).resolve().parent

#: s: a ROS test still running after this is stuck (the slowest takes some 20 s alone)
ROS_TEST_TIMEOUT = 240
#: test files whose tests run other processes (CLI, colcon builds, linters, installs)
SUBPROCESS_FILES = ('test_build.py', 'test_cli.py', 'test_lint.py', 'test_resources.py')


def pytest_configure(config):
    config.addinivalue_line('markers', 'ros: runs ROS 2 nodes or talks over DDS (time-limited)')
    config.addinivalue_line('markers', 'subprocess: runs the command line or a build in other '
                                       'processes')


def pytest_collection_modifyitems(config, items):
    for item in items:
        name = item.path.name
        if name.startswith('test_ros_') or item.get_closest_marker('ros'):
            item.add_marker(pytest.mark.ros)
            if not item.get_closest_marker('timeout'):
                item.add_marker(pytest.mark.timeout(ROS_TEST_TIMEOUT))
        if name in SUBPROCESS_FILES:
            item.add_marker(pytest.mark.subprocess)


@pytest.fixture(scope='session')
def tau():
    """Load the TAU device as shipped (gravity on)."""
    return Mechanism.from_urdf(urdf_path())


@pytest.fixture
def model(tau):
    """Return TAU's linear model at home (per test: mutation testing maps tests to calls)."""
    return linearize(tau)


@pytest.fixture(scope='session')
def fourbar_path():
    """Path of the planar four-bar URDF used as a second mechanism."""
    return TEST_DIR / 'urdf' / 'fourbar.urdf'


@pytest.fixture(scope='session')
def fourbar6d_path():
    """Path of the same four-bar closed by a 6-D (weld) closure instead of a point closure."""
    return TEST_DIR / 'urdf' / 'fourbar6d.urdf'


@pytest.fixture
def ros_node():
    """Create an rclpy context and a test node for one test, and shut both down after it."""
    import rclpy
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('test_probe', context=context)
    yield node
    gc.collect()  # executors the test made go first, while their context is alive
    node.destroy_node()
    rclpy.shutdown(context=context)
