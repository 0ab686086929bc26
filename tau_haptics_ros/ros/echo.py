"""Node ``echo``: the bare answering node the wall controller's latency is compared with.

Subscribes ``joint_states`` (sensor_msgs/JointState) and answers each message at once,
doing nothing else, with the wall controller's QoS (depth 10), message sizes and way of
taking them (the serialized bytes, :mod:`.cdr`): the round trip through it is what DDS,
rclpy and the executor cost alone.

- By default it answers with one std_msgs/Float64MultiArray of ``size`` zeros on
  ``effort_controller/commands`` (used by ``python -m tau_haptics_ros bench`` for the round
  trips; run it in a namespace of its own, ``-r __ns:=/echo``, beside a wall controller).
- With ``stamped`` it answers as the wall controller does on ``joint_commands``: a
  sensor_msgs/JointState stamped with the state's stamp, the efforts ``effort`` (N m) of
  the joints ``joint_names``, always the same. Against ``tau_sim`` in free mode that is the
  real-time loop with the control law taken out (``soak.run_floor``, the bench's
  ``rt_echo_*``): given the device's gravity torque at its pose, it holds the device there.

Parameters (read-only): ``size`` (default 6, the actuated joints of TAU), ``stamped``
(default false), ``joint_names`` and ``effort`` (stamped only: as many names as efforts, at
least one), and ``realtime_priority`` / ``niceness`` (see :mod:`.runner`), so that it can
run at the wall controller's priority.
"""

import math
import sys

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from .cdr import JointStateWriter, read_stamp, restamp
from .runner import QuietShutdown, declare_scheduling, reapply_scheduling, run_node

__all__ = ['EchoNode', 'main']


class EchoNode(QuietShutdown, Node):
    """Answer every JointState with the same preallocated command."""

    def __init__(self, **kwargs):
        super().__init__('echo', **kwargs)
        declare_scheduling(self)
        self.scheduling = None        # run_node's outcome of the scheduling asked for, if any
        self._states_seen = False
        size = self.declare_parameter('size', 6, ParameterDescriptor(
            description='how many zeros (N m) each Float64MultiArray answer holds',
            read_only=True)).value
        stamped = self.declare_parameter('stamped', False, ParameterDescriptor(
            description='answer on joint_commands (sensor_msgs/JointState, stamped with the '
                        'state answered) instead of effort_controller/commands',
            read_only=True)).value
        names = self.declare_parameter('joint_names', [''], ParameterDescriptor(
            description='stamped: the joints whose efforts each answer gives, by name',
            read_only=True)).value
        effort = self.declare_parameter('effort', [0.0], ParameterDescriptor(
            description='stamped: the efforts (N m) of joint_names, in order, in every answer',
            read_only=True)).value
        if stamped:
            names, effort = list(names), [float(x) for x in effort]
            if not names or '' in names or len(names) != len(effort):
                raise ValueError(f'echo: joint_names {names} and effort {effort} must name '
                                 f'at least one joint and give one effort (N m) per name')
            if not all(math.isfinite(x) for x in effort):
                raise ValueError(f'echo: effort {effort} must be finite (N m)')
            # the wall controller's path without its law: the state taken as bytes, the
            # answer's bytes (ros.cdr) restamped with the state's stamp, or the message
            # where rclpy would not read the bytes back
            self.writer, self.effort = JointStateWriter(names, (0, 0, len(names))), effort
            self.answer = (self.writer.encode(0, 0, effort=effort) if self.writer.verified
                           else None)
            self.pub = self.create_publisher(JointState, 'joint_commands', 10)
            self.create_subscription(JointState, 'joint_states', self._answer_stamped, 10,
                                     raw=True)
        else:
            self.answer = Float64MultiArray(data=[0.0] * int(size))
            self.pub = self.create_publisher(Float64MultiArray, 'effort_controller/commands',
                                             10)
            self.create_subscription(JointState, 'joint_states', self._on_joint_state, 10,
                                     raw=True)

    def _on_joint_state(self, raw):
        self.pub.publish(self.answer)

    def _answer_stamped(self, raw):
        try:
            sec, nanosec = read_stamp(raw)
        except ValueError as err:
            self.get_logger().warning(f'joint state ignored: {err}', throttle_duration_sec=1.0)
            return
        self.pub.publish(self.writer.payload(sec, nanosec, effort=self.effort)
                         if self.answer is None else restamp(self.answer, sec, nanosec))
        if not self._states_seen:
            self._states_seen = True
            reapply_scheduling(self)    # the threads DDS started matching the device


def main(args=None):
    """Run the echo node until shutdown."""
    return run_node(EchoNode, __doc__, args)


if __name__ == '__main__':
    sys.exit(main())
