"""Shared fixtures: the TAU mechanism and the test mechanisms, loaded once per session."""

import gc
import os
import pathlib

import pytest

from tau_haptics_ros.mechanism import Mechanism
from tau_haptics_ros.resources import urdf_path

# DDS for every ROS test and node process: loopback only, a domain of this run's own
# (`make test` sets both; these defaults keep a bare `pytest` run off the network too).
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', str(100 + os.getpid() % 100))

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
