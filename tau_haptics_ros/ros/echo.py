"""Node ``echo``: the bare answering node the wall controller's latency is compared with.

Subscribes ``joint_states`` (sensor_msgs/JointState) and answers each message with one
std_msgs/Float64MultiArray of ``size`` zeros on ``effort_controller/commands``, with the
wall controller's QoS (depth 10) and message sizes, doing nothing else: the round trip
through it is what DDS, rclpy and the executor cost alone. Parameter: ``size`` (default 6,
the actuated joints of TAU). Used by ``python -m tau_haptics_ros bench``; run it in a
namespace of its own (``-r __ns:=/echo``) beside a wall controller.
"""

import sys

from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from .runner import run_node

__all__ = ['EchoNode', 'main']


class EchoNode(Node):
    """Answer every JointState with the same preallocated command of zeros."""

    def __init__(self, **kwargs):
        super().__init__('echo', **kwargs)
        size = self.declare_parameter('size', 6).value
        self.answer = Float64MultiArray(data=[0.0] * int(size))
        self.pub = self.create_publisher(Float64MultiArray, 'effort_controller/commands', 10)
        self.create_subscription(JointState, 'joint_states', self._on_joint_state, 10)

    def _on_joint_state(self, msg):
        self.pub.publish(self.answer)


def main(args=None):
    """Run the echo node until shutdown."""
    return run_node(EchoNode, __doc__, args)


if __name__ == '__main__':
    sys.exit(main())
