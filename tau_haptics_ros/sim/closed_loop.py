"""A controller in closed loop with the virtual prototype (offline, one process).

Sampled-data loop at the controller's period: at each sample the controller reads what the
device measures (:meth:`~tau_haptics_ros.sim.device.VirtualDevice.measured_state`: the true
actuated positions and velocities on the ideal device, encoder counts and a driver's velocity
on a realistic one) and its torque is queued to the device (held over a period, after the
device's delay; see :class:`~tau_haptics_ros.sim.device.VirtualDevice`).
"""

import numpy as np

from .. import kinematics
from ..vectors import abs_max
from .device import SUBSTEPS, VirtualDevice

__all__ = ['run_closed_loop', 'run_device', 'RESIDUAL_EVERY']

#: Periods between two checks of the closure residual in a run (and the last period). The
#: residual moves with the Baumgarte dynamics (poles at -20 1/s), so every 10 ms sees its
#: largest value to within its change over 10 ms; checking every period cost ~10 % of a run.
RESIDUAL_EVERY = 10


def run_device(device, command, duration):
    """Run ``command(q, qd, t) -> tau`` against a device for ``duration`` s; record it.

    The command gets the device's measured state (``device.measured_state()``).

    Returns
    -------
    dict
        At the samples k = 0..K (K = duration / period): ``t`` (K+1,); the TRUE actuated
        ``q``, ``qd`` (rad, rad/s) and the measured ``q_meas``, ``qd_meas`` the command got,
        the commanded ``tau`` (N m), all (K+1, n); ``applied`` (K+1, n) the motor torque that
        acted over the period after sample k (after the delay, saturation and DAC; the last
        row repeats the one before: no period follows it); ``tcp`` (K+1, 6) TCP pose;
        ``wrench`` (K+1, 6) the profile's wrench at sample k (the user's push);
        ``tcp_wrench`` (K+1, 6) the wrench that acted at the TCP over the following period
        (with a hand, its coupling force; last row repeated); ``at_stops`` (K+1,) int, joints
        at a stop; ``stop_events`` (int, over the run); ``assembly_changed`` (float or None:
        the time (s) the device was first found off its starting assembly branch);
        ``closure_residual`` (largest over the run, m, checked every ``RESIDUAL_EVERY``
        periods and at the end).
    """
    steps = int(round(duration / device.period))
    n = len(device.mech.actuated_idx)
    out = {key: np.zeros((steps + 1, n))
           for key in ('q', 'qd', 'tau', 'q_meas', 'qd_meas', 'applied')}
    out['tcp'] = np.zeros((steps + 1, 6))
    out['wrench'] = np.zeros((steps + 1, 6))
    out['tcp_wrench'] = np.zeros((steps + 1, 6))
    out['at_stops'] = np.zeros(steps + 1, dtype=int)
    residual = 0.0
    ideal = device.config.is_ideal     # measured = true state, applied = saturated command
    meas_q, meas_qd, applied = out['q_meas'], out['qd_meas'], out['applied']
    tcp_wrench, at_stops = out['tcp_wrench'], out['at_stops']
    last = device.applied        # a command of None (a state refused): keep the last one
    rec_q, rec_qd, rec_tau, rec_tcp, rec_wrench = (
        out[key] for key in ('q', 'qd', 'tau', 'tcp', 'wrench'))
    # a WrenchProfile says None for a zero wrench: the record's row stays as it was made
    nonzero = getattr(device.profile, 'active', None)
    for k in range(steps + 1):
        q, qd = device.actuated_state()
        t = device.t
        if ideal:
            tau = command(q, qd, t)
        else:
            q_meas, qd_meas = device.measured_state()
            tau = command(q_meas, qd_meas, t)
            meas_q[k], meas_qd[k] = q_meas, qd_meas
            if device.n_at_stops:
                at_stops[k] = device.n_at_stops
        if tau is None:
            tau = last
        last = tau
        rec_q[k], rec_qd[k], rec_tau[k] = q, qd, tau
        rec_tcp[k] = device.tcp_pose()
        if nonzero is None:
            rec_wrench[k] = device.profile(t)
        else:
            wrench = nonzero(t)
            if wrench is not None:
                rec_wrench[k] = wrench
        if k == steps:
            break
        if ideal:
            device.advance(tau)
        else:
            applied[k] = device.advance(tau)
            device.tcp_wrench_into(tcp_wrench[k])
        if k % RESIDUAL_EVERY == 0 or k == steps - 1:
            closure = kinematics.closure_residual(device.mech, device.q)
            residual = max(residual, abs_max(closure))
    if ideal:                          # what the ideal device did, from the record
        meas_q[:], meas_qd[:] = out['q'], out['qd']
        lim = device.mech.torque_limits
        applied[:] = np.minimum(np.maximum(out['tau'], -lim), lim)
        tcp_wrench[:] = out['wrench']
    if steps:
        applied[steps] = applied[steps - 1]
        tcp_wrench[steps] = tcp_wrench[steps - 1]
    out['t'] = np.arange(steps + 1) * device.period
    out['closure_residual'] = residual
    out['stop_events'] = device.stop_events
    out['assembly_changed'] = device.assembly_changed_at
    return out


def run_closed_loop(mech, controller, duration, q0=None, wrench=None, substeps=SUBSTEPS,
                    config=None):
    """Simulate ``duration`` seconds of a reset controller in closed loop from rest at ``q0``.

    ``wrench`` is a WrenchProfile (or any callable of t) applied at the TCP (or, with a hand
    in ``config``, pushing the hand). ``config`` is the device's DeviceConfig or preset name
    (None: ideal).
    """
    device = VirtualDevice(mech, controller.period, substeps, q0, profile=wrench,
                           config=config)
    return run_device(device, controller.step, duration)
