"""Node ``wall_controller``: holds the TCP at the wall set-point (LQR or six PIDs).

Subscribes ``joint_states`` (sensor_msgs/JointState; actuated joints matched by name, other
joints ignored), ``wall_setpoint`` (geometry_msgs/PoseStamped: the TCP pose to hold) and, for
the LQR, the linearizer's latched ``linear_model/A``, ``/B`` and ``/operating_point`` (a new
model re-designs the gains). Publishes one std_msgs/Float64MultiArray on
``effort_controller/commands`` per JointState received, torques in N m in ``joint_names``
order (ros2_control's JointGroupEffortController convention). Until a set-point arrives it
holds the position first measured (latched ``wall_controller/status``, std_msgs/String JSON,
says whether it is ready and why not); set-point and gain changes are bumpless; a JointState
that cannot be trusted is answered with the gravity-holding torque and a logged reason.

Parameters (see config/lqr.yaml, config/pid.yaml): ``controller`` ('lqr' | 'pid'), ``urdf``,
``joint_names``, ``period`` (s), ``torque_limit`` (N m), ``world_frame``, ``lqr.*`` weights,
``pid.*`` design targets. They are read at start; changing one later is refused with the
reason (restart the node with another parameter file).
"""

import json
import sys

import control
import numpy as np
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String

from ..control.base import ControllerError
from ..control.config import DEFAULTS
from ..control.loop import WallLoop
from ..kinematics import KinematicsError
from ..linear import LinearModel
from ..mechanism import Mechanism
from ..resources import urdf_path
from .conversions import joint_state_to_arrays, msg_to_matrix, pose_msg_to_array, vector_to_msg
from .linearizer import LATCHED
from .runner import run_node

__all__ = ['WallControllerNode', 'main']

RANGES = {
    'period': (1e-4, 0.1),
    'torque_limit': (1e-3, 50.0),
    'pid.natural_frequency': (1.0, 1000.0),
    'pid.damping': (0.1, 2.0),
    'pid.pole_ratio': (0.1, 10.0),
    'pid.setpoint_weight_b': (0.0, 1.0),
    'pid.setpoint_weight_c': (0.0, 1.0),
    'pid.derivative_filter_n': (1.0, 1000.0),
    'pid.tracking_ratio': (0.01, 100.0),
    'lqr.setpoint_weight': (0.0, 1.0),
}


def _model_from_messages(a, b, op):
    n2 = a.shape[0]
    sys_ = control.ss(a, b, np.eye(n2), np.zeros((n2, b.shape[1])))
    return LinearModel(sys_, list(op.name), np.array(op.position), np.array(op.effort),
                       None, None)


class WallControllerNode(Node):
    """Wires :class:`~tau_haptics_ros.control.loop.WallLoop` to ROS topics."""

    def __init__(self, **kwargs):
        super().__init__('wall_controller', **kwargs)
        for name, default in DEFAULTS.items():
            desc = ParameterDescriptor(description=f'{name}: see config/lqr.yaml, config/pid.yaml')
            if name in RANGES:
                lo, hi = RANGES[name]
                desc.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi)]
            self.declare_parameter(name, default, desc)
        self.add_on_set_parameters_callback(self._refuse_changes)
        params = {name: self.get_parameter(name).value for name in DEFAULTS}
        mech = Mechanism.from_urdf(params['urdf'] or urdf_path())
        self.loop = WallLoop(mech, params)
        self.names = self.loop.controller.joint_names
        self.world_frame = params['world_frame']
        self.pub = self.create_publisher(Float64MultiArray, 'effort_controller/commands', 10)
        self.create_subscription(JointState, 'joint_states', self._on_joint_state, 10)
        self.create_subscription(PoseStamped, 'wall_setpoint', self._on_setpoint, 10)
        self._model_parts = {}
        if self.loop.kind == 'lqr':
            for part, kind in (('A', Float64MultiArray), ('B', Float64MultiArray),
                               ('operating_point', JointState)):
                self.create_subscription(kind, f'linear_model/{part}',
                                         lambda msg, p=part: self._on_model_part(p, msg),
                                         LATCHED)
        self.status_pub = self.create_publisher(String, 'wall_controller/status', LATCHED)
        self._last_fault = None
        self._status = None
        self._publish_status()
        self.started = True
        self.get_logger().info(f'{self.loop.kind.upper()} wall controller on {self.names}')

    def _refuse_changes(self, params):
        if not getattr(self, 'started', False):
            return SetParametersResult(successful=True)
        names = [p.name for p in params]
        return SetParametersResult(successful=False, reason=f'{names} are read at start: '
                                                            f'restart the node to change them')

    def _on_model_part(self, part, msg):
        # the linearizer publishes A, B, ..., operating_point for each model: design once
        # all three parts of a model are in, then wait for the next three
        self._model_parts[part] = msg
        if len(self._model_parts) < 3:
            return
        parts, self._model_parts = self._model_parts, {}
        try:
            a = msg_to_matrix(parts['A'])
            b = msg_to_matrix(parts['B'])
            model = _model_from_messages(a, b, parts['operating_point'])
            if (a.shape[0] != 2 * len(self.names) or b.shape != (a.shape[0], len(self.names))):
                raise ValueError(f'model of shape A {a.shape}, B {b.shape} does not fit '
                                 f'{len(self.names)} joints')
            self.loop.set_model(model)
        except (ValueError, ControllerError) as err:
            self.get_logger().warning(f'linear model ignored: {err}')
            return
        self.get_logger().info('LQR designed on the linear model at q0 = '
                               f'{[round(v, 6) for v in model.q0]}')
        self._publish_status()

    def _on_setpoint(self, msg):
        if msg.header.frame_id not in ('', self.world_frame):
            self.get_logger().warning(f'wall_setpoint in frame {msg.header.frame_id!r} '
                                      f'ignored, expected {self.world_frame!r}')
            return
        try:
            pose = pose_msg_to_array(msg.pose)
            self.loop.set_target_pose(pose)
        except (ValueError, KinematicsError) as err:
            self.get_logger().warning(f'wall_setpoint ignored, the set-point stays: {err}')
            return
        self.get_logger().info(f'holding the TCP at {[round(v, 6) for v in pose]} (m, rad)')
        self._publish_status()

    def _on_joint_state(self, msg):
        try:
            q, qd = joint_state_to_arrays(msg, self.names)
        except ValueError as err:
            q = qd = None
            reason = str(err)
        t = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        if q is None:
            tau = self.loop.safe_command(reason)
        else:
            tau = self.loop.command(q, qd, t)
        self.pub.publish(vector_to_msg(tau))
        if self.loop.fault != self._last_fault:
            if self.loop.fault:
                self.get_logger().warning(f'safe torque commanded: {self.loop.fault}')
            else:
                self.get_logger().info('control resumed')
            self._last_fault = self.loop.fault
            self._publish_status()

    def _publish_status(self):
        status = {'controller': self.loop.kind, 'ready': self.loop.ready,
                  'fault': self.loop.fault,
                  'setpoint': None if self.loop.setpoint is None else self.loop.setpoint.tolist()}
        if status != self._status:
            self._status = status
            self.status_pub.publish(String(data=json.dumps(status)))


def main(args=None):
    """Run the wall controller node until shutdown."""
    return run_node(WallControllerNode, __doc__, args)


if __name__ == '__main__':
    sys.exit(main())
