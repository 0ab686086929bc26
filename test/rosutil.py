"""Helpers of the ROS tests: nodes as real processes, DDS on loopback, bounded waits."""

import contextlib
import json
import subprocess
import sys

import numpy as np
import rclpy.executors
from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String

from tau_haptics_ros.ros.experiment import ros_environment, spin_until
from tau_haptics_ros.ros.qos import LATCHED


#: wall_controller arguments for tests that publish one state at a time and compute in
#: between: no wall-clock gap there is a lost state, so the watchdog must not fire
LOCKSTEP = ('-p', 'state_timeout:=5.0')


@contextlib.contextmanager
def node_process(module, *ros_args, log_path=None):
    """Run ``python -m <module> --ros-args ...`` as a separate process for the block."""
    cmd = [sys.executable, '-m', module, '--ros-args', *ros_args]
    log = open(log_path, 'w') if log_path else subprocess.DEVNULL
    proc = subprocess.Popen(cmd, env=ros_environment(), stdout=log, stderr=subprocess.STDOUT)
    try:
        yield proc
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        if log_path:
            log.close()


class Probe:
    """Publishes JointStates with every joint of TAU and collects the commands.

    ``status`` is the latest ``wall_controller/status`` (JSON), or None.
    """

    def __init__(self, node, mech):
        self.node, self.mech = node, mech
        self.commands = []
        self.status = None
        self.command_sub = node.create_subscription(
            Float64MultiArray, 'effort_controller/commands',
            lambda m: self.commands.append(np.array(m.data)), 10)
        node.create_subscription(String, 'wall_controller/status',
                                 lambda m: setattr(self, 'status', json.loads(m.data)), LATCHED)
        self.pub = node.create_publisher(JointState, 'joint_states', 10)
        self.setpoint_pub = node.create_publisher(PoseStamped, 'wall_setpoint', LATCHED)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=node.context)
        self.executor.add_node(node)

    def wait_for_node(self, timeout):
        """Wait until both sides of discovery have matched, on both per-period topics.

        Discovery matches each end on its own; a message sent before the receiving end has
        matched is lost (volatile). So: our joint_states publisher and commands subscription
        have matched the node, and the node says (``matched`` in its status) that its
        joint_states subscription and commands publisher have matched us; and both sides
        have matched on set-points (the node's subscription is volatile: a set-point sent
        before its side matched ours is not heard).
        """
        def matched():
            theirs = (self.status or {}).get('matched', {})
            return (self.pub.get_subscription_count() > 0
                    and self.command_sub.get_publisher_count() > 0
                    and theirs.get('joint_states', 0) > 0
                    and theirs.get('effort_controller/commands', 0) > 0
                    and self.setpoint_pub.get_subscription_count() > 0
                    and theirs.get('wall_setpoint', 0) > 0)
        return self.spin_until(matched, timeout)

    def spin_until(self, predicate, timeout):
        return spin_until(self.executor, predicate, timeout)

    def state(self, q_full, v_full, t, names=None):
        """Build a JointState of every joint (or of ``names``) at time ``t`` (s)."""
        msg = JointState(name=list(names or self.mech.joint_names), position=list(q_full),
                         velocity=list(v_full))
        msg.header.stamp.sec = int(t)
        msg.header.stamp.nanosec = min(int(round((t - int(t)) * 1e9)), 999_999_999)
        return msg

    def exchange(self, q_full, v_full, t, timeout=5.0, names=None):
        """Publish one JointState and return the command that answers it."""
        count = len(self.commands)
        self.pub.publish(self.state(q_full, v_full, t, names))
        assert self.spin_until(lambda: len(self.commands) > count, timeout), 'no command'
        return self.commands[-1]
