"""The exceptions of the mechanism layer, below both the model and its kinematics.

:class:`MechanismError` is raised for a mechanism description that cannot be used (a URDF or
closure that is malformed, a mobility that does not match the motors);
:class:`KinematicsError` for a kinematic problem with no solution. Both are ValueErrors, so a
caller that only knows the standard library can still catch bad input.
"""

__all__ = ['MechanismError', 'KinematicsError']


class MechanismError(ValueError):
    """A mechanism description that cannot be used, with the reason."""


class KinematicsError(MechanismError):
    """A kinematic problem that has no solution (unreachable pose, no convergence)."""
