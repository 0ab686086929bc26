"""Shared fixtures: the TAU mechanism and the test mechanisms, loaded once per session."""

import gc
import os
import pathlib

import pytest

from tau_haptics_ros.mechanism import Mechanism
from tau_haptics_ros.resources import urdf_path
from tau_haptics_ros.ros.experiment import ros_environment

# DDS for every ROS test and node process: loopback only, a domain of this run's own
# (`make test` sets both; the package's defaults keep a bare `pytest` run off the network).
_dds = ros_environment()
for _name in ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_DOMAIN_ID'):
    os.environ[_name] = _dds[_name]

TEST_DIR = pathlib.Path(__file__).resolve().parent


@pytest.fixture(scope='session')
def tau():
    """Load the TAU device as shipped (gravity on)."""
    return Mechanism.from_urdf(urdf_path())


@pytest.fixture(scope='session')
def fourbar_path():
    """Path of the planar four-bar URDF used as a second mechanism."""
    return TEST_DIR / 'urdf' / 'fourbar.urdf'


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
