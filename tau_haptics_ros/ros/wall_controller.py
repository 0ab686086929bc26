"""Node ``wall_controller``: holds the TCP at the wall set-point (LQR or six PIDs).

Subscribes ``joint_states`` (sensor_msgs/JointState; actuated joints matched by name, the
device's other joints ignored), ``wall_setpoint`` (geometry_msgs/PoseStamped: the TCP pose
to hold; one volatile subscription, :data:`~.qos.SETPOINT`, which volatile and latched
publishers both match: it hears what is published once it has matched, not a latched
publisher's history, so a restarted controller holds the device where it takes it over until
a set-point is published again) and the linearizer's latched ``linear_model/A``, ``/B`` and
``/operating_point`` (a new model re-designs the LQR). Publishes one
std_msgs/Float64MultiArray on ``effort_controller/commands`` per trusted JointState, torques
in N m in ``joint_names`` order (ros2_control's JointGroupEffortController convention),
always within ``torque_limit``, and the same torques on ``joint_commands``
(sensor_msgs/JointState, efforts by name, stamped with the stamp of the state answered, or
with the node's clock for a safe torque sent on its own), which a simulator pairs with its
states exactly; each only while it has subscribers (a publication costs the 1 kHz loop about
0.1 ms of CPU here).

Nothing it receives is trusted blindly (see :mod:`tau_haptics_ros.control.loop`): a JointState
with non-finite values, missing, unknown or repeated joint names, arrays of the wrong length
or a stamp going backwards is ignored with a throttled warning; after ``state_timeout`` s
(steady clock) without a trusted state the node commands the safe torque (gravity holding
only) until trusted states return, then resumes bumplessly. A set-point outside the
workspace, unreachable, non-finite or with a non-unit quaternion is refused and the previous
one kept; a reachable one is approached at ``setpoint_speed``. A model of the wrong size,
non-finite or uncontrollable is refused and the previous gains kept. The latched
``wall_controller/status`` (std_msgs/String, JSON) gives the mode (waiting_for_state,
waiting_for_model, approaching, holding, safe), readiness, the fault, the last rejection,
counters, ``matched`` (the joint_states publishers and commands subscribers this node has
matched: its own side of discovery), the node's process id (``pid``: a restarted
controller's status is told from the latched one its predecessor left), ``stamp_s`` (the
stamp of the last trusted state, s) and ``designed`` (the law has its gains: the LQR once
designed on a model, the PIDs once designed at their set-point). It is published at each
change of these and, with ``wall_mode: plane``, of the contact (``wall``: the proxy
engaged or not, its engagements and releases), right after the command answering the state
it changed at.

Parameters (each described, with its unit and range, by ``ros2 param describe``; the files
are config/lqr.yaml, config/pid.yaml, config/impedance.yaml): ``controller`` ('lqr' | 'pid'
| 'impedance'), ``wall_mode`` ('point' | 'plane', read-only), ``urdf`` (read-only),
``gain_schedule`` (read-only; a gain schedule file, '' none: the LQR gives a new set-point
K interpolated at its pose at once; a file made for another URDF or other design
parameters is refused at start-up, see :mod:`~tau_haptics_ros.control.schedule`),
``joint_names`` (must be the URDF's actuated joints), ``period`` (s), ``torque_limit``
(N m, at most the URDF's effort limit of every actuated joint), ``world_frame``,
``state_timeout`` (s), ``setpoint_speed`` (rad/s), ``workspace.half_side`` (m),
``workspace.half_angle`` (rad) (0: the URDF's ``<workspace>`` around the TCP's home; a value
may only narrow it), ``lqr.*`` weights, ``pid.*``
design targets, and the process's scheduling ``niceness`` and ``realtime_priority`` (see
:mod:`.runner`; the status's ``scheduling`` says whether they were granted). An invalid
value is refused with the reason: at start-up the node exits
with it; at run time (``ros2 param set``) the node keeps running with the old values. A
valid change re-designs the controller, which takes over bumplessly.
"""

import array
import json
import os
import sys
import time

import control
import numpy as np
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String

from ..control.base import ControllerError
from ..control.config import DEFAULTS, DESCRIPTIONS, RANGES, READ_ONLY
from ..control.loop import WallLoop
from ..kinematics import KinematicsError
from ..linear import LinearModel
from ..mechanism import Mechanism
from ..resources import urdf_path
from .diagnostics import ERROR, OK, WARN, DiagnosticsPublisher, hardware_id
from .cdr import JointStateWriter, new_layout, read_joint_state
from .conversions import JointStateReader, msg_to_matrix, pose_msg_to_array
from .qos import LATCHED, SETPOINT
from .runner import (QuietShutdown, declare_scheduling, freeze_garbage, reapply_scheduling,
                     run_node)

__all__ = ['WallControllerNode', 'main']

WARN_EVERY = 1.0  # s between repeated warnings about rejected input
SAY_WAITING_EVERY = 5.0  # s between the log lines saying what the controller waits for
#: What a controller that is not ready waits for, by mode.
WAITING_FOR = {'waiting_for_state': 'joint_states (sensor_msgs/JointState) from the device',
               'waiting_for_model': 'a linear model on linear_model/A, /B, /operating_point '
                                    '(the linearizer); stand-in PIDs hold meanwhile'}


def _model_from_messages(a, b, op):
    n2 = a.shape[0]
    if a.shape != (n2, n2) or b.shape[0] != n2:
        raise ValueError(f'linear model of shape A {a.shape}, B {b.shape}: expected A square '
                         f'and B with as many rows')
    sys_ = control.ss(a, b, np.eye(n2), np.zeros((n2, b.shape[1])))
    return LinearModel(sys_, list(op.name), np.array(op.position), np.array(op.effort),
                       None, None)


class WallControllerNode(QuietShutdown, Node):
    """Wires :class:`~tau_haptics_ros.control.loop.WallLoop` to ROS topics."""

    def __init__(self, **kwargs):
        super().__init__('wall_controller', **kwargs)
        self._declare('urdf')
        mech = Mechanism.from_urdf(self.get_parameter('urdf').value or urdf_path())
        effort = mech.torque_limits[np.isfinite(mech.torque_limits)]
        for name in DEFAULTS:
            if name != 'urdf':
                # the URDF's effort limit bounds torque_limit (checked by the loop too)
                self._declare(name, effort.min() if name == 'torque_limit' and effort.size
                              else None)
        declare_scheduling(self)
        self.scheduling = None        # run_node's outcome of the scheduling asked for, if any
        self.on_scheduling = self._publish_status
        self._states_seen = False
        params = {name: self.get_parameter(name).value for name in DEFAULTS}
        self.loop = WallLoop(mech, params)    # raises, with the reason, on a bad parameter
        self.known_joints = frozenset(mech.joint_names)
        self.reader = JointStateReader(self.loop.controller.joint_names, self.known_joints)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.pub = self.create_publisher(Float64MultiArray, 'effort_controller/commands', 10)
        self._command = Float64MultiArray()    # reused: publish() serialises at once
        self.stamped_pub = self.create_publisher(JointState, 'joint_commands', 10)
        # joint_commands as CDR bytes, joint_states taken as bytes (ros.cdr: each some
        # 20-35 us less on the path from a state to its command than the Python message)
        names = self.loop.controller.joint_names
        self._command_writer = JointStateWriter(names, (0, 0, len(names)))
        self._live = [False, False]            # commands, joint_commands seen subscribed
        self.state_sub = self.create_subscription(JointState, 'joint_states',
                                                  self._on_joint_state, 10, raw=True)
        self._state_layout = new_layout()
        self.setpoint_sub = self.create_subscription(PoseStamped, 'wall_setpoint',
                                                     self._on_setpoint, SETPOINT)
        self._model_parts = {}
        for part, kind in (('A', Float64MultiArray), ('B', Float64MultiArray),
                           ('operating_point', JointState)):
            self.create_subscription(kind, f'linear_model/{part}',
                                     lambda msg, p=part: self._on_model_part(p, msg), LATCHED)
        self.status_pub = self.create_publisher(String, 'wall_controller/status', LATCHED)
        self._pid = os.getpid()    # which process a status comes from (a restart is another)
        self._status = None
        self._last_fault = None
        self._warned = {}
        self._said_waiting = -np.inf
        self.diagnostics = DiagnosticsPublisher(self, 'wall', hardware_id(mech),
                                                self._diagnosis)
        self._publish_status()
        self.watchdog_timer = None
        # on the steady clock: with use_sim_time the node's clock stops with the device's
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._start_watchdog()
        self.get_logger().info(f'{self.loop.kind.upper()} wall controller on '
                               f'{self.loop.controller.joint_names}')

    def _declare(self, name, upper=None):
        """Declare one parameter of :data:`DEFAULTS` with its description and range.

        ``upper`` narrows the range's upper end (N m: the URDF's effort limit).
        """
        default = DEFAULTS[name]
        desc = ParameterDescriptor(description=f'{name}: {DESCRIPTIONS[name]}',
                                   read_only=name in READ_ONLY)
        if name in RANGES:
            lo, hi = RANGES[name]
            hi = hi if upper is None else min(hi, float(upper))
            if isinstance(default, int) and not isinstance(default, bool):
                desc.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi),
                                                   step=1)]
            else:
                desc.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi)]
        self.declare_parameter(name, default, desc)

    # -- parameters -------------------------------------------------------------------
    def _on_set_parameters(self, params):
        changes = {p.name: p.value for p in params if p.name in DEFAULTS}
        try:
            self.loop.update_params(changes)
        except ControllerError as err:
            self.get_logger().warning(str(err))
            self._publish_status()
            return SetParametersResult(successful=False, reason=str(err))
        freeze_garbage()         # a re-design's objects: out of the loop's collections
        self.get_logger().info(f'parameters changed: {changes}')
        if 'state_timeout' in changes:
            self._start_watchdog()
        self._publish_status()
        return SetParametersResult(successful=True)

    def _start_watchdog(self):
        if self.watchdog_timer is not None:
            self.destroy_timer(self.watchdog_timer)
        period = min(max(self.loop.params['state_timeout'] / 4, 1e-3), 0.02)
        self.watchdog_timer = self.create_timer(period, self._on_watchdog, clock=self._steady)

    # -- inputs -----------------------------------------------------------------------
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
            designed = self.loop.set_model(model)
        except (ValueError, ControllerError) as err:
            self.get_logger().warning(f'linear model refused, the previous gains stay: {err}')
            self._publish_status()
            return
        if designed:
            freeze_garbage()     # the design's objects: out of the 1 kHz loop's collections
            self.get_logger().info('LQR designed on the linear model at q0 = '
                                   f'{np.round(model.q0, 6).tolist()} (rad)')
        self._publish_status()

    def _on_setpoint(self, msg):
        frame = self.loop.params['world_frame']
        if msg.header.frame_id not in ('', frame):
            self.loop.reject_setpoint(f'frame {msg.header.frame_id!r}, expected {frame!r}')
            self.get_logger().warning(self.loop.rejected)
            self._publish_status()
            return
        try:
            pose = pose_msg_to_array(msg.pose)
        except ValueError as err:              # not a pose: counted as the loop's refusals are
            self.loop.reject_setpoint(str(err))
            self.get_logger().warning(self.loop.rejected)
            self._publish_status()
            return
        try:
            changed = self.loop.set_target_pose(pose)
        except (ValueError, KinematicsError) as err:
            self.get_logger().warning(f'wall_setpoint refused, the set-point stays: {err}')
            self._publish_status()
            return
        if changed:
            self.get_logger().info(f'holding the TCP at {np.round(pose, 6).tolist()} (m, rad)')
        self._publish_status()

    def _on_joint_state(self, raw):
        self._answer(raw)
        if not self._states_seen:
            # the threads DDS started matching the device, under the node's scheduling too:
            # after the first answer, not before it (~0.2 ms)
            self._states_seen = True
            reapply_scheduling(self)

    def _answer(self, raw):
        now = time.monotonic()
        msg = None
        try:
            msg = read_joint_state(raw, self._state_layout)
            q, qd = self.reader.read(msg)
        except ValueError as err:
            tau = self.loop.reject(f'joint state rejected: {err}')
        else:
            t = msg.stamp_s
            effort = None
            if self.loop.taking_over:
                try:
                    effort = self.reader.effort(msg)   # what a running device applies
                except ValueError:
                    pass                               # it reports none
            tau = self.loop.command(q, qd, t, now, effort)
        if tau is None:
            self._warn_rejected(now)
            return
        if msg is None:       # bytes that are no JointState: no stamp to answer with
            self._publish(tau, *self._now_stamp())
        else:
            self._publish(tau, msg.sec, msg.nanosec)
        self._report_fault()

    def _on_watchdog(self):
        if not self.context.ok():
            return          # shutting down (a signal): nothing to publish to any more
        now = time.monotonic()
        waiting = WAITING_FOR.get(self.loop.mode)
        if waiting and now - self._said_waiting >= SAY_WAITING_EVERY:
            self._said_waiting = now
            self.get_logger().info(f'waiting for {waiting}')
        self._live = [False, False]      # asked again at the next command (see _publish)
        tau = self.loop.watchdog(now)
        if tau is not None:
            self._publish(tau, *self._now_stamp())
        self._report_fault()
        if self._matched() != self._matched_seen:
            self._publish_status()

    def _now_stamp(self):
        # the node's clock now as a stamp's (sec, nanosec): a command answering no state
        return divmod(self.get_clock().now().nanoseconds, 10**9)

    def _publish(self, tau, sec, nanosec):
        # to the topics someone listens to (each publication costs ~0.1 ms of CPU here). A
        # topic seen subscribed stays so until the watchdog's timer looks again (every few
        # ms): the per-state path asks DDS only while nobody listens
        live = self._live
        if not live[0]:
            live[0] = self.pub.get_subscription_count() > 0
        if not live[1]:
            live[1] = self.stamped_pub.get_subscription_count() > 0
        if not (live[0] or live[1]):
            return
        # an array.array('d') is taken by the message as it is (a list is checked per value)
        values = array.array('d', np.asarray(tau, dtype=float).tobytes())
        if live[1]:           # a simulator pairs by stamp: first, so it acts on this one
            self.stamped_pub.publish(self._command_writer.payload(sec, nanosec,
                                                                  effort=values))
        if live[0]:
            self._command.data = values
            self.pub.publish(self._command)

    # -- reporting --------------------------------------------------------------------
    def _warn_rejected(self, now):
        # at most once per WARN_EVERY for each kind of rejection (its first words)
        reason = self.loop.rejected
        kind = reason[:48]
        if now - self._warned.get(kind, -np.inf) >= WARN_EVERY:
            self._warned[kind] = now
            self.get_logger().warning(f'{reason}; ignored (the device keeps the last command)')

    def _report_fault(self):
        fault = self.loop.fault
        if fault != self._last_fault:
            if fault:
                what = {'safe': 'safe torque commanded',
                        'fault': 'FAULT'}.get(self.loop.mode, 'not ready')
                self.get_logger().warning(f'{what}: {fault}')
            else:
                self.get_logger().info('control resumed')
            self._last_fault = fault
        if self._status_key() != self._status:
            self._publish_status()

    def _matched(self):
        # this node's side of discovery on its two per-period topics: the device publishers
        # its joint_states subscription has matched, the subscribers of its commands; and
        # the set-point publishers it has matched (volatile: a set-point sent before this
        # side matched is not heard)
        return {'joint_states': self.state_sub.get_publisher_count(),
                'effort_controller/commands': self.pub.get_subscription_count(),
                'wall_setpoint': self.setpoint_sub.get_publisher_count()}

    def _status_key(self):
        # what a status change is: mode, readiness, fault or a counter (per message), or a
        # match (looked at by the watchdog's timer only, every few ms)
        # the plane wall's contact too: its starts and ends, each at the state it came at
        loop = self.loop
        proxy = None if loop.touch is None else loop.touch.proxy
        contact = None if proxy is None else (proxy.engaged, proxy.engagements, proxy.releases)
        # the fault reaction's scale in tenths: a status every tenth of its ramp, not every
        # period (the fault's text, which the log follows, stays the same all through)
        scale = None if loop.fault_scale is None else round(loop.fault_scale, 1)
        return loop.mode, loop.ready, loop.fault, tuple(loop.counts.values()), contact, scale

    def _publish_status(self):
        self._status = self._status_key()
        self._matched_seen = self._matched()
        status = {**self.loop.status(), 'matched': self._matched_seen, 'pid': self._pid,
                  'scheduling': self.scheduling, 'stamp_s': self.loop.last_stamp,
                  'designed': self.loop.designed}
        self.status_pub.publish(String(data=json.dumps(status)))
        self.diagnostics.update()

    def _diagnosis(self):
        # /diagnostics: the level, why, and the status' values
        loop = self.loop
        if loop.mode == 'fault':
            level, message = ERROR, f'wall lost: {loop.fault}'
        elif loop.mode == 'safe':
            level, message = WARN, f'safe torque (gravity only): {loop.fault}'
        elif loop.mode in WAITING_FOR:
            level, message = WARN, f'waiting for {WAITING_FOR[loop.mode]}'
        elif not loop.ready:
            level, message = WARN, f'{loop.mode}, not ready: {loop.fault or "no set-point yet"}'
        else:
            level, message = OK, f'{loop.mode}: {loop.kind.upper()} holds the wall set-point'
        values = {**loop.status(), 'matched': self._matched_seen, 'pid': self._pid,
                  'scheduling': self.scheduling}
        return level, message, values


def main(args=None):
    """Run the wall controller node until shutdown."""
    return run_node(WallControllerNode, __doc__, args)


if __name__ == '__main__':
    sys.exit(main())
