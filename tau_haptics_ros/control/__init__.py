"""Wall controllers (LQR with integral action, six 2-DOF PIDs) and the paper's metrics."""

from .base import Controller, ControllerError
from .lqr import LqrController, LqrWeights
from .pid import PidController, PidGains, PidTargets

__all__ = ['Controller', 'ControllerError', 'LqrController', 'LqrWeights', 'PidController',
           'PidGains', 'PidTargets']
