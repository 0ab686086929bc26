"""The wall control loop: set-points as TCP poses, models, joint states in, torques out.

This is everything the ``wall_controller`` node does, without ROS, so that it runs the same
offline and in the node:

- a wall set-point is a TCP pose, turned into actuated-joint set-points by inverse
  kinematics (warm-started at the last solution, so it stays on the same assembly branch);
- the feed-forward is the torque holding the set-point against gravity;
- the LQR is (re)designed on every linear model it is given (the linearizer's); the PIDs are
  designed on the model at the set-point, linearised here;
- until a set-point is given the loop holds the position it first measured; until the
  controller is designed (LQR without a model yet) it commands the gravity-holding torque;
- set-point and gain changes are bumpless: the controller continues the last torque;
- a joint state that cannot be trusted gets the safe torque and a reason (``fault``).
"""

import numpy as np

from .. import dynamics, kinematics
from ..linear import linearize
from .config import build_controller

__all__ = ['WallLoop']


class WallLoop:
    """ROS-free core of the wall controller node.

    Parameters
    ----------
    mech : Mechanism
    params : dict
        Flat controller parameters (see :mod:`tau_haptics_ros.control.config`).
    """

    def __init__(self, mech, params):
        self.mech = mech
        self.params = dict(params)
        self.controller = build_controller(self.params)
        names = self.controller.joint_names
        if names != mech.actuated_joints:
            missing = [n for n in names if n not in mech.actuated_joints]
            raise ValueError(f'joint_names {names} must be the actuated joints of '
                             f'{mech.source} in order: {mech.actuated_joints}'
                             + (f' (unknown: {missing})' if missing else ''))
        self.kind = self.controller.kind
        self.q_full = mech.q_home.copy()     # configuration of the current set-point
        self.setpoint = None                 # actuated joints (rad)
        self.setpoint_pose = None            # TCP pose (m, rad)
        self.last_tau = None
        self.last_q = None
        self.last_qd = None
        self.fault = None
        self.designed = False

    @property
    def ready(self):
        """Tell whether the controller is designed and has a set-point to hold."""
        return self.designed and self.setpoint is not None

    # -- inputs -------------------------------------------------------------------------
    def set_model(self, model):
        """Design the LQR on a linear model (ignored by the PIDs, which design their own)."""
        if self.kind != 'lqr':
            return False
        self.controller.design(model)
        self.designed = True
        self._apply_setpoint()
        return True

    def set_target_pose(self, pose):
        """Hold the TCP at ``pose`` [px, py, pz, alpha, beta, gamma] (m, rad).

        Raises
        ------
        KinematicsError
            The pose is unreachable; the previous set-point stays.
        """
        q = kinematics.inverse_kinematics(self.mech, pose, q_guess=self.q_full)
        self._set_configuration(q)
        self.setpoint_pose = np.asarray(pose, dtype=float).copy()

    def _set_configuration(self, q_full):
        self.q_full = q_full
        self.setpoint = q_full[self.mech.actuated_idx].copy()
        if self.kind == 'pid':
            self.controller.design(linearize(self.mech, q_full))
            self.designed = True
        self._apply_setpoint()

    def _apply_setpoint(self):
        if self.setpoint is None or not self.designed:
            return
        self.controller.set_feedforward(dynamics.equilibrium_torque(self.mech, self.q_full))
        if self.last_q is not None and self.last_tau is not None:
            self.controller.reset(self.setpoint, self.last_q, self.last_qd, self.last_tau)
        else:
            self.controller.reset(self.setpoint)

    # -- the loop -----------------------------------------------------------------------
    def command(self, q, qd, t):
        """Torques (N m) for one measured state of the actuated joints (rad, rad/s, s)."""
        try:
            q = self.controller.check('q', q)
            qd = self.controller.check('qd', qd)
        except ValueError as err:
            return self.safe_command(str(err))
        if self.last_q is None:
            # first trusted measurement: hold here until told otherwise
            try:
                q_full = kinematics.solve_closure(self.mech, q, self.mech.q_home)
            except kinematics.KinematicsError as err:
                return self.safe_command(f'cannot assemble the measured position: {err}')
            if self.setpoint is None:
                self.q_full = q_full
                self.controller.set_feedforward(dynamics.equilibrium_torque(self.mech, q_full))
                self.last_q = q
                self.last_qd = qd
                self._set_configuration(q_full)
            elif self.designed:
                # a set-point given before any measurement: start from where the device is
                # (set-point weighting and derivative filter see the measured start)
                self.controller.reset(self.setpoint, q=q)
        if not self.designed:
            tau = self.safe_command('waiting for a linear model (linear_model/*) to design '
                                    'the LQR')
        else:
            tau = self.controller.step(q, qd, t)
            self.fault = self.controller.fault
        self.last_q, self.last_qd, self.last_tau = q, qd, tau
        return tau

    def safe_command(self, reason):
        """Return the safe torque (gravity holding, saturated), recording ``reason``."""
        self.fault = reason
        return self.controller.safe_torque()
