"""Wall controllers (LQR with integral action, six 2-DOF PIDs) and the paper's metrics.

The sampled-data side: :mod:`.estimator` (steady-state Kalman filter on the delay-augmented
model) and :mod:`.sampled` (the sampled closed loop as one linear system: spectral radius,
delay margin, the linear loop with the encoder's quantizer).
"""

from .base import Controller, ControllerError
from .estimator import KalmanEstimator, KalmanSettings
from .lqr import LqrController, LqrWeights
from .pid import PidController, PidGains, PidTargets
from .sampled import closed_loop, delay_margin, spectral_radius

__all__ = ['Controller', 'ControllerError', 'KalmanEstimator', 'KalmanSettings',
           'LqrController', 'LqrWeights', 'PidController', 'PidGains', 'PidTargets',
           'closed_loop', 'delay_margin', 'spectral_radius']
