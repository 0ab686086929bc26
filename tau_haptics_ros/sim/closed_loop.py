"""A controller in closed loop with the nonlinear constrained simulation of the device.

Sampled-data loop at the controller's period: at each sample the controller reads the
actuated joints' positions and velocities, its torque is held (zero-order hold) over the
period while the plant integrates ``substeps`` RK4 steps with the TCP wrench of that time.
"""

import numpy as np

from .. import kinematics
from ..dynamics import Simulator

__all__ = ['run_closed_loop', 'step_wrench']


def step_wrench(force, start, stop, axis=2):
    """Wrench profile: ``force`` (N) along world ``axis`` at the TCP, ``start`` to ``stop`` (s)."""
    def profile(t):
        w = np.zeros(6)
        if start <= t < stop:
            w[axis] = force
        return w
    return profile


def run_closed_loop(mech, controller, duration, q0=None, wrench=None, substeps=4):
    """Simulate ``duration`` seconds of closed loop from rest at ``q0`` (default home).

    Parameters
    ----------
    mech : Mechanism
    controller : Controller
        Already reset to its set-point.
    wrench : callable, optional
        ``wrench(t)`` -> [fx, fy, fz, mx, my, mz] (N, N m) at the TCP, world axes.

    Returns
    -------
    dict
        ``t`` (k,), ``q`` and ``qd`` (k, n) actuated joints at the samples, ``tau`` (k, n) the
        torques commanded at the samples, ``tcp`` (k, 6) the TCP pose, ``wrench`` (k, 6),
        ``closure_residual`` (largest over the run, m).
    """
    sim = Simulator(mech, dt=controller.period / substeps, q0=q0)
    steps = int(round(duration / controller.period))
    act = mech.actuated_idx
    out = {key: np.zeros((steps + 1, controller.n)) for key in ('q', 'qd', 'tau')}
    out['tcp'] = np.zeros((steps + 1, 6))
    out['wrench'] = np.zeros((steps + 1, 6))
    t = 0.0
    residual = 0.0
    for k in range(steps + 1):
        t = k * controller.period
        tau = controller.step(sim.q[act], sim.v[act], t)
        w = np.zeros(6) if wrench is None else np.asarray(wrench(t), float)
        out['q'][k], out['qd'][k], out['tau'][k] = sim.q[act], sim.v[act], tau
        out['tcp'][k] = kinematics.tcp_pose(mech, sim.q)
        out['wrench'][k] = w
        if k == steps:
            break
        for _ in range(substeps):
            sim.step(tau, w if np.any(w) else None)
        residual = max(residual, float(np.abs(kinematics.closure_residual(mech, sim.q)).max()))
    out['t'] = np.arange(steps + 1) * controller.period
    out['closure_residual'] = residual
    return out
