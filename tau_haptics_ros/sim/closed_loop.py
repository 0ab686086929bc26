"""A controller in closed loop with the virtual prototype (offline, one process).

Sampled-data loop at the controller's period: at each sample the controller reads the
actuated joints' positions and velocities and its torque is held over the period (see
:class:`~tau_haptics_ros.sim.device.VirtualDevice`).
"""

import numpy as np

from .. import kinematics
from .device import SUBSTEPS, VirtualDevice

__all__ = ['run_closed_loop', 'run_device', 'RESIDUAL_EVERY']

#: Periods between two checks of the closure residual in a run (and the last period). The
#: residual moves with the Baumgarte dynamics (poles at -20 1/s), so every 10 ms sees its
#: largest value to within its change over 10 ms; checking every period cost ~10 % of a run.
RESIDUAL_EVERY = 10


def run_device(device, command, duration):
    """Run ``command(q, qd, t) -> tau`` against a device for ``duration`` s; record it.

    Returns
    -------
    dict
        ``t`` (k,), actuated ``q``, ``qd`` and commanded ``tau`` (k, n) at the samples, ``tcp``
        (k, 6) TCP pose, ``wrench`` (k, 6) applied over the following period,
        ``closure_residual`` (largest over the run, m, checked every ``RESIDUAL_EVERY``
        periods and at the end).
    """
    steps = int(round(duration / device.period))
    n = len(device.mech.actuated_idx)
    out = {key: np.zeros((steps + 1, n)) for key in ('q', 'qd', 'tau')}
    out['tcp'] = np.zeros((steps + 1, 6))
    out['wrench'] = np.zeros((steps + 1, 6))
    residual = 0.0
    for k in range(steps + 1):
        q, qd = device.actuated_state()
        tau = command(q, qd, device.t)
        out['q'][k], out['qd'][k], out['tau'][k] = q, qd, tau
        out['tcp'][k] = device.tcp_pose()
        out['wrench'][k] = device.profile(device.t)
        if k == steps:
            break
        device.advance(tau)
        if k % RESIDUAL_EVERY == 0 or k == steps - 1:
            closure = kinematics.closure_residual(device.mech, device.q)
            residual = max(residual, float(np.abs(closure).max()))
    out['t'] = np.arange(steps + 1) * device.period
    out['closure_residual'] = residual
    return out


def run_closed_loop(mech, controller, duration, q0=None, wrench=None, substeps=SUBSTEPS):
    """Simulate ``duration`` seconds of a reset controller in closed loop from rest at ``q0``.

    ``wrench`` is a WrenchProfile (or any callable of t) applied at the TCP.
    """
    device = VirtualDevice(mech, controller.period, substeps, q0, profile=wrench)
    return run_device(device, controller.step, duration)
