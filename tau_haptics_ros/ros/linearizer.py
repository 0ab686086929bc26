"""Node ``linearizer``: serves the linear model of the device at the wall set-point.

Publishes, transient-local (latched) so that late subscribers get the current model:
``linear_model/A``, ``/B``, ``/C``, ``/D`` (std_msgs/Float64MultiArray, rows x cols layout),
``linear_model/operating_point`` (sensor_msgs/JointState: actuated joints, position q0 in rad,
effort tau0 in N m) and ``linear_model/pose`` (geometry_msgs/PoseStamped, the TCP pose).
Subscribes ``wall_setpoint`` (geometry_msgs/PoseStamped; one volatile subscription,
:data:`~.qos.SETPOINT`, which volatile and latched publishers both match): a reachable pose
inside the
workspace box (the URDF's ``<workspace>`` around the TCP's home, narrowed by
``workspace.half_side``, ``workspace.half_angle`` where not 0, as the wall controller's) is
linearised and served; an unreachable, outside or malformed one is logged with the reason,
and the last model stays.

Parameters: ``urdf`` (read-only; empty = installed urdf/tau.urdf), ``method`` ('auto',
'analytic' or 'fd'), ``world_frame`` (frame_id accepted on wall_setpoint, default 'world'),
``operating_point`` (the TCP pose served [px, py, pz, alpha, beta, gamma], m and rad; unset
at start: the TCP's home). Setting ``operating_point`` at run time serves the model there (a
pose that cannot be linearised is refused with the reason, the model stays); a served
set-point sets it, so ``ros2 param get`` and ``linear_model/pose`` always agree. A pose
within ``SAME_POSE`` of the one served is not served again.
"""

import sys

import numpy as np
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from ..control.loop import SAME_POSE
from ..linear import LinearizationError, linearize
from ..mechanism import Mechanism
from ..resources import urdf_path
from .conversions import array_to_pose_msg, matrix_to_msg, pose_msg_to_array
from .diagnostics import OK, WARN, DiagnosticsPublisher, hardware_id
from .qos import LATCHED, SETPOINT
from .runner import QuietShutdown, run_node, unset

__all__ = ['LinearizerNode', 'main']

POSE_LIMIT = 0.2  # m: |position| accepted for the operating point parameter


class LinearizerNode(QuietShutdown, Node):
    """Wires the core linearisation to ROS topics and parameters."""

    def __init__(self, **kwargs):
        super().__init__('linearizer', **kwargs)
        self.declare_parameter('urdf', '', ParameterDescriptor(
            description='URDF with loop closures; empty: the installed urdf/tau.urdf',
            read_only=True))
        self.declare_parameter('method', 'auto', ParameterDescriptor(
            description="'auto' (analytic where every closure is 3-D, else finite "
                        "differences), 'analytic' (Pinocchio derivatives) or 'fd' (finite "
                        "differences)"))
        self.declare_parameter('world_frame', 'world', ParameterDescriptor(
            description='frame_id accepted on wall_setpoint (empty frame_id is accepted too)'))
        start_desc = ParameterDescriptor(
            description='initial TCP pose [px, py, pz, alpha, beta, gamma] (m, rad), '
                        f"|p| <= {POSE_LIMIT} m, |angle| <= pi; unset: the TCP's home",
            floating_point_range=[FloatingPointRange(from_value=-np.pi, to_value=np.pi)])
        self.declare_parameter('operating_point', Parameter.Type.DOUBLE_ARRAY, start_desc)
        self.declare_parameter('workspace.half_side', 0.0, ParameterDescriptor(
            description="m: set-points served within this box around the TCP's home, per "
                        "axis (as wall_controller); 0: the URDF's <workspace>, which a "
                        'value may only narrow',
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=POSE_LIMIT)]))
        self.declare_parameter('workspace.half_angle', 0.0, ParameterDescriptor(
            description="rad: and within this angle per roll-pitch-yaw angle; 0: the URDF's",
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=np.pi / 2)]))
        self.add_on_set_parameters_callback(self._validate)
        path = self.get_parameter('urdf').value or urdf_path()
        self.mechanism = Mechanism.from_urdf(path)
        self._box()      # a start-up value wider than the URDF's box is refused, named
        self.pubs = {name: self.create_publisher(Float64MultiArray, f'linear_model/{name}',
                                                 LATCHED) for name in 'ABCD'}
        self.op_pub = self.create_publisher(JointState, 'linear_model/operating_point',
                                            LATCHED)
        self.pose_pub = self.create_publisher(PoseStamped, 'linear_model/pose', LATCHED)
        self.create_subscription(PoseStamped, 'wall_setpoint', self._on_setpoint, SETPOINT)
        self._syncing = False   # serve() setting operating_point to what it serves
        self.model = None
        self.served = None      # the pose the served model was asked for
        self.counts = {'served': 0, 'refused': 0}
        self.refused = None     # why the last pose was not served
        self.diagnostics = DiagnosticsPublisher(
            self, 'linear model', hardware_id(self.mechanism),
            self._diagnosis)
        start = self.get_parameter_or('operating_point', None)
        self.serve(self.mechanism.tcp_home.copy() if unset(start)
                   else np.array(start.value, dtype=float))

    def _validate(self, params):
        for p in params:
            if p.name == 'method' and p.value not in ('auto', 'analytic', 'fd'):
                return SetParametersResult(successful=False,
                                           reason=f"method: {p.value!r}, expected 'auto', "
                                                  f"'analytic' or 'fd'")
            if p.name == 'operating_point':
                value = list(p.value)
                if len(value) != 6 or any(abs(v) > POSE_LIMIT for v in value[:3]):
                    return SetParametersResult(
                        successful=False,
                        reason=f'operating_point: {value}, expected 6 numbers [px, py, pz, '
                               f'alpha, beta, gamma] with |p| <= {POSE_LIMIT} m')
                if not self._syncing and hasattr(self, 'pose_pub'):
                    # at run time (ros2 param set): serve it now, or refuse it with why
                    error = self.serve(np.array(value, dtype=float), sync=False)
                    if error:
                        return SetParametersResult(
                            successful=False,
                            reason=f'operating_point: {value} not served ({error}); the '
                                   f'model at {self._pose_text()} stays')
        changes = {p.name: p.value for p in params if p.name.startswith('workspace.')}
        if changes and hasattr(self, 'mechanism'):
            try:
                self._box(changes)
            except ValueError as err:
                return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    def _box(self, changes=None):
        """Return the workspace the set-points are checked in (ValueError if too wide)."""
        changes = changes or {}
        values = [changes.get(name, self.get_parameter(name).value)
                  for name in ('workspace.half_side', 'workspace.half_angle')]
        return self.mechanism.workspace.narrowed(*values)

    def serve(self, pose, sync=True):
        """Linearise at ``pose`` (m, rad) and publish the model; keep the last one on failure.

        Returns None when served (or served already), else why not. ``sync``: set
        ``operating_point`` to the pose served (False from that parameter's own change).
        """
        if self.served is not None and np.allclose(pose, self.served, rtol=0.0,
                                                   atol=SAME_POSE):
            return None
        try:
            model = linearize(self.mechanism, pose,
                              method=self.get_parameter('method').value)
        except (LinearizationError, ValueError) as err:
            self.get_logger().warning(f'set-point not served, the model at '
                                      f'{self._pose_text()} stays: {err}')
            self._refuse(f'{np.round(pose, 6).tolist()}: {err}')
            return str(err)
        self.model = model
        self.served = np.array(pose, dtype=float)
        stamp = self.get_clock().now().to_msg()
        for name, matrix in zip('ABCD', (model.A, model.B, model.sys.C, model.sys.D)):
            self.pubs[name].publish(matrix_to_msg(np.asarray(matrix)))
        op = JointState(name=list(model.joint_names), position=model.q0.tolist(),
                        effort=model.tau0.tolist())
        op.header.stamp = stamp
        self.op_pub.publish(op)
        pose_msg = PoseStamped(pose=array_to_pose_msg(model.pose))
        pose_msg.header.stamp = stamp
        pose_msg.header.frame_id = self.get_parameter('world_frame').value
        self.pose_pub.publish(pose_msg)
        self.get_logger().info(f'serving the model at TCP pose {self._pose_text()} (m, rad); '
                               f'open-loop poles max real part '
                               f'{model.poles().real.max():.3f} 1/s')
        self.counts['served'] += 1
        self.refused = None
        self.diagnostics.update()
        if sync:
            self._syncing = True
            try:
                self.set_parameters([Parameter('operating_point',
                                               value=[float(v) for v in pose])])
            finally:
                self._syncing = False
        return None

    def _refuse(self, why):
        self.counts['refused'] += 1
        self.refused = why
        self.diagnostics.update()

    def _diagnosis(self):
        # /diagnostics: serving (OK), or the last pose refused (WARN) or nothing (ERROR)
        values = {'pose': self._pose_text(), 'method': self.get_parameter('method').value,
                  **self.counts, 'refused_last': self.refused or ''}
        if self.model is None:
            return WARN, f'no model served: {self.refused}', values
        if self.refused:
            return WARN, (f'serving the model at {self._pose_text()}; the last pose was '
                          f'refused: {self.refused}'), values
        return OK, f'serving the model at TCP pose {self._pose_text()} (m, rad)', values

    def _pose_text(self):
        if self.model is None:
            return '(none)'
        return np.round(self.model.pose, 6).tolist()

    def _on_setpoint(self, msg):
        frame = self.get_parameter('world_frame').value
        if msg.header.frame_id not in ('', frame):
            self.get_logger().warning(f'wall_setpoint in frame {msg.header.frame_id!r} '
                                      f'ignored, expected {frame!r}')
            return
        try:
            pose = self._box().check(pose_msg_to_array(msg.pose))
        except ValueError as err:
            # the wall controller refuses it too: serving it would re-design the LQR at a
            # pose it does not hold
            self.get_logger().warning(f'wall_setpoint ignored: {err}')
            self._refuse(str(err))
            return
        self.serve(pose)


def main(args=None):
    """Run the linearizer node until shutdown."""
    return run_node(LinearizerNode, __doc__, args)


if __name__ == '__main__':
    sys.exit(main())
