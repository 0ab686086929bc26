"""Shared fixtures: the TAU mechanism and the test mechanisms, loaded once per session."""

import pathlib

import pytest

from tau_haptics_ros.mechanism import Mechanism
from tau_haptics_ros.resources import urdf_path

TEST_DIR = pathlib.Path(__file__).resolve().parent


@pytest.fixture(scope='session')
def tau():
    """The TAU device as shipped (gravity on)."""
    return Mechanism.from_urdf(urdf_path())


@pytest.fixture(scope='session')
def fourbar_path():
    """Path of the planar four-bar URDF used as a second mechanism."""
    return TEST_DIR / 'urdf' / 'fourbar.urdf'
