"""Render a stiff virtual wall on the TAU 6-DOF parallel haptic device by position control.

The core (model, kinematics, dynamics, linearization, controllers, virtual prototype) imports
no ROS module; the ROS 2 nodes in :mod:`tau_haptics_ros.ros` are thin adapters over it.
Package data (URDF, parameter files) is located by :mod:`tau_haptics_ros.resources`.
"""

__version__ = '0.1.0'

__all__ = ['__version__']
