"""Node ``tau_sim``: the virtual prototype of TAU in place of the hardware.

Subscribes ``effort_controller/commands`` (std_msgs/Float64MultiArray, actuated-joint order,
N m; saturated at the torque limit), ``joint_commands`` (sensor_msgs/JointState: efforts by
joint name, stamped with the state they answer) and ``tcp_wrench``
(geometry_msgs/WrenchStamped, world frame, at the TCP; added to the scripted disturbance).
Publishes ``joint_states`` (sensor_msgs/JointState, every joint; effort = applied torque),
``tcp_pose`` (geometry_msgs/PoseStamped), ``/clock`` (rosgraph_msgs/Clock, simulated time)
every control period (in free mode ``tcp_pose`` and ``/clock`` only while they have
subscribers: each publication costs the real-time loop about 0.1 ms of CPU here), and a
latched ``tau_sim/status`` (std_msgs/String, JSON: steps, missed_steps, done,
``matched``: the subscribers and publishers this node's side of discovery has matched on
each topic, republished when they change, and the process id ``pid``).

For viewers (RViz, Foxglove): ``robot_description`` (std_msgs/String, latched: the URDF
text, once at start) and ``tau_sim/markers`` (visualization_msgs/MarkerArray, latched, frame
``world``, stamped with simulated time: links, joints, closure ends, TCP axes, the
workspace box and the wall at the latest ``wall_setpoint`` heard (geometry_msgs/PoseStamped,
reliable and volatile as the other nodes subscribe it, see :mod:`.qos`); see
:mod:`tau_haptics_ros.visual`), every 1/30 s of simulated time (``MARKER_PERIOD``; in free
mode, of wall-clock time too) and at each new set-point, and only while it has subscribers:
each costs about 0.8 ms of CPU, sent right after a state, while the controller computes.

Modes: ``lockstep`` advances one control period per command received, so closed-loop results
do not depend on the machine's load; a command missing for ``command_timeout`` s is counted
(``missed_steps``) and the last command is held for that period. The unstamped
``effort_controller/commands`` carry nothing to pair them with a state: the first to arrive
after a state is taken as its answer (rclpy's EventsExecutor hands a callback no message
info, so not even the DDS source timestamp can tell a late answer to an earlier state).
Once a controller answers on ``joint_commands``, lockstep pairs
by stamp instead, which is exact: only the command stamped with the awaited state's stamp
advances the device, any other is held as the latest command (``stale_commands``); the
Float64MultiArray commands are then only held. Pairing stays one state, one answer, even
when the controller sends safe torques of its own after a fault.
``free`` advances at wall-clock rate with the latest command. Each state goes out at its
tick; with a delay in the preset (``realistic``: one period) the device then computes the
next period at once with the command in hand, which acts from this tick on: that tick is the
first period of the delay (the device delays by the rest), so a command answering the state
of tick k acts from tick k+1, as in lockstep, and the controller has the whole period to
answer. Without a delay (``ideal``) the period is computed at the next tick, with the
command that came during it. Once a controller answers on ``joint_commands``, free mode
drops its ``effort_controller/commands`` subscription (the copies would only be held; the
wall controller then stops sending them unless another node listens). A period at whose
tick the latest command does not answer the state published at the previous tick (its
``joint_commands`` stamp is an earlier state's, or a safe torque's, or the controller
answers only on ``effort_controller/commands``) is counted in ``late_commands`` (always 0
in lockstep, which waits for the answer); ``wall_time_s`` is the wall time from the first
state to the last (steady clock; null in lockstep), so ``sim_time_s / wall_time_s`` is the
real-time factor; ``late_run_max`` is the most periods in a row whose command was late, and
``late_run_max_at_s`` the simulated time that run ended. Free mode also times every state's
answer on ``joint_commands``, from just before the state is published to the arrival of the
first command stamped with it (steady clock): ``latency_us`` (``p50``, ``p99``, ``p999``,
``max``, over the run; reported once done, null before), ``answered`` (states answered at
all) and ``answered_late`` (answers later than one period).

Sensing and actuation: ``sensing`` names a preset of ``sim/sensing.py``, ``realistic`` by
default (encoder counts at the motors, the driver's backward-difference velocity, one period
of delay, Coulomb friction, a 12-bit torque DAC, joint stops, assembly detection, the
user's hand on the handle) or ``ideal`` (the paper's world: exact states, no delay). The
actuated joints' ``joint_states`` are then what the device measures (counts, the driver's
velocity); the passive joints', ``tcp_pose`` and the status are the simulation's truth, for
analysis. The status adds ``sensing``, ``physics_engine`` (``native``: the simulator's C++
hot path, ``python`` where it is not built), ``at_stops`` (joints at a URDF limit now),
``stop_events`` and ``assembly_changed_s`` (simulated time the device left the assembly
branch it started on, or null). With a hand (``hand`` in the status), ``tau_sim/handle_wrench``
(geometry_msgs/WrenchStamped, world frame, at the TCP) gives the wrench that acted on the
handle over each period (the hand's coupling force, mean over the period's physics steps,
with any scripted moments and ``tcp_wrench``), stamped with the state that period
followed: one per period, after the device's step (in free mode only while it has
subscribers).

Parameters: ``urdf``, ``initial_pose`` (the TCP pose [px, py, pz, alpha, beta, gamma], m and
rad, the device starts at rest at, inside the mechanism's workspace; unset: the TCP's home),
``sensing``, ``period`` (s), ``substeps``, ``mode``, ``command_timeout`` (s),
``duration`` (s of simulated time, 0 = forever), ``wait_for_subscribers`` (start once
``joint_states`` has this many subscribers and a commands publisher exists),
``wait_for_pose_subscribers`` (and ``tcp_pose`` this many: free mode publishes the pose only
to the subscribers it has matched, and each side of discovery matches on its own),
``start_timeout`` (s), the scripted disturbance ``disturbance.start_times`` (s) with
``disturbance.wrenches`` (6 values per start time: fx fy fz mx my mz, N and N m), or
``scenario`` ``touch`` in their place (sim/touch.py's user: the hand approaches the plane
wall at ``touch.wall_pose``, unset the TCP's home, from 20 mm off it at 50 mm/s, presses
5 N, slides 10 mm and pulls away; the device starts at rest at the hand, ``initial_pose``
unset, with the preset's hand or sim/hand.py's; the status adds ``touch``: the wall pose,
when the user felt the wall ``t_touch_s``, the script's ``phase``, its start, normal and
tangent), and the
process's scheduling ``niceness`` and ``realtime_priority`` (see :mod:`.runner`; the status's
``scheduling`` says whether they were granted).
"""

from dataclasses import replace
import collections
import json
import os
import sys
import time

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, WrenchStamped
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String
from visualization_msgs.msg import MarkerArray

from .. import kinematics
from ..mechanism import Mechanism
from ..resources import urdf_path
from ..sim.device import SUBSTEPS, VirtualDevice, WrenchProfile
from ..sim.sensing import PRESETS, device_config
from ..sim.touch import touch_device_config, touch_start
from ..visual import WORLD_FRAME, DeviceView
from .cdr import JointStateWriter, new_layout, read_joint_state
from .conversions import (JointStateReader, MarkerArrayBuffer, array_to_pose_msg,
                          pose_msg_to_array)
from .diagnostics import ERROR, OK, WARN, DiagnosticsPublisher, hardware_id
from .qos import LATCHED, SETPOINT, STATE
from .runner import (QuietShutdown, declare_scheduling, freeze_garbage, reapply_scheduling,
                     run_node, unset)

__all__ = ['TauSimNode', 'SCENARIOS', 'touch_scenario', 'main']

#: tau_sim's users (``scenario``): '' the scripted ``disturbance.*`` wrenches; 'touch'
#: sim/touch.py's hand touching the plane wall.
SCENARIOS = ('', 'touch')

START_SETTLE = 0.5  # s between seeing the subscribers and publishing the first state
MATCH_CHECK = 0.02  # s between looks at this node's side of discovery (status on a change)
LATENCY_WINDOW = 1000   # states whose answer free mode still waits to time (1 s at 1 kHz)
MARKER_PERIOD = 1 / 30  # s of simulated time between two tau_sim/markers (while listened to)


def _split(t):
    # a time (s) as a stamp's (sec, nanosec)
    sec = int(t)
    nanosec = int(round((t - sec) * 1e9))
    if nanosec >= 1_000_000_000:
        sec, nanosec = sec + 1, nanosec - 1_000_000_000
    return sec, nanosec


def _stamp(msg, t):
    msg.sec, msg.nanosec = _split(t)
    return msg


def initial_configuration(mech, parameter):
    """Return every joint's position (rad) for ``initial_pose`` (home where it is unset).

    Raises
    ------
    ValueError
        Not 6 numbers, outside the mechanism's workspace, or unreachable (named).
    """
    if unset(parameter):
        return mech.q_home.copy()
    pose = list(parameter.value)
    if len(pose) != 6:
        raise ValueError(f'initial_pose: {pose}, expected 6 numbers [px, py, pz, alpha, beta, '
                         f'gamma] (m, rad)')
    pose = mech.workspace.check(pose)
    return kinematics.inverse_kinematics(mech, pose)


def touch_scenario(mech, sensing, initial_pose, wall_pose):
    """Return ``(script, q0, config, wall_pose)`` of ``scenario: touch`` (sim/touch.py).

    ``wall_pose`` is the ``touch.wall_pose`` parameter (unset: the TCP's home); the device
    starts at rest where :func:`~tau_haptics_ros.sim.touch.touch_start` puts the hand, 20 mm
    off the wall, with ``sensing``'s preset and a hand
    (:func:`~tau_haptics_ros.sim.touch.touch_device_config`).

    Raises
    ------
    ValueError
        ``initial_pose`` is set too (the wall sets the start), or the wall pose is not 6
        numbers, is outside the mechanism's workspace or unreachable.
    """
    if not unset(initial_pose):
        raise ValueError('initial_pose: scenario touch starts the device 20 mm off '
                         'touch.wall_pose; leave initial_pose unset')
    pose = mech.tcp_home.copy() if unset(wall_pose) else list(wall_pose.value)
    if len(pose) != 6:
        raise ValueError(f'touch.wall_pose: {pose}, expected 6 numbers [px, py, pz, alpha, '
                         f'beta, gamma] (m, rad)')
    pose = mech.workspace.check(pose)
    script, _, q0 = touch_start(mech, pose)
    return script, q0, touch_device_config(sensing), [float(v) for v in pose]


class TauSimNode(QuietShutdown, Node):
    """Wires :class:`~tau_haptics_ros.sim.device.VirtualDevice` to ROS topics."""

    def __init__(self, **kwargs):
        super().__init__('tau_sim', **kwargs)
        d = self.declare_parameter
        d('urdf', '', ParameterDescriptor(description='URDF; empty: installed tau.urdf',
                                          read_only=True))
        d('initial_pose', Parameter.Type.DOUBLE_ARRAY, ParameterDescriptor(
            description="TCP pose [px, py, pz, alpha, beta, gamma] (m, rad) the device starts "
                        "at rest at, inside the URDF's <workspace>; unset: the TCP's home",
            read_only=True))
        d('sensing', 'realistic', ParameterDescriptor(
            description=f"device preset: {' or '.join(repr(k) for k in PRESETS)} (see "
                        f"sim/sensing.py; 'ideal' is the paper's world)", read_only=True))
        d('period', 0.001, ParameterDescriptor(
            description='s: control period, one state per period', read_only=True,
            floating_point_range=[FloatingPointRange(from_value=1e-4, to_value=0.1)]))
        d('substeps', SUBSTEPS, ParameterDescriptor(
            description='RK4 steps per period', read_only=True,
            integer_range=[IntegerRange(from_value=1, to_value=100, step=1)]))
        d('mode', 'lockstep', ParameterDescriptor(
            description="'lockstep' (each state waits for the command answering the last, "
                        "the paper's world) or 'free' (a state every period of wall time, "
                        "commands or not)", read_only=True))
        d('command_timeout', 0.5, ParameterDescriptor(
            description='lockstep: s to wait for a command before counting it missed',
            read_only=True,
            floating_point_range=[FloatingPointRange(from_value=1e-3, to_value=60.0)]))
        d('duration', 0.0, ParameterDescriptor(
            description='s of simulated time to run, then stop; 0 = forever', read_only=True,
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=1e7)]))
        d('wait_for_subscribers', 1, ParameterDescriptor(
            description='start once joint_states has this many subscribers (and a command '
                        'publisher exists); 0: at once', read_only=True,
            integer_range=[IntegerRange(from_value=0, to_value=100, step=1)]))
        d('wait_for_pose_subscribers', 0, ParameterDescriptor(
            description='start once tcp_pose has this many subscribers too (free mode '
                        'publishes the pose only to those it has matched: a monitor that '
                        'wants every pose from the first asks for 1); 0: do not wait',
            read_only=True, integer_range=[IntegerRange(from_value=0, to_value=100, step=1)]))
        d('start_timeout', 30.0, ParameterDescriptor(
            description='s to wait for those subscribers before starting anyway',
            read_only=True,
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=3600.0)]))
        d('disturbance.start_times', [0.0], ParameterDescriptor(
            description='s: the wrench i applies from start_times[i] on', read_only=True))
        d('disturbance.wrenches', [0.0] * 6, ParameterDescriptor(
            description='6 values per start time: fx fy fz (N) mx my mz (N m)',
            read_only=True))
        d('scenario', '', ParameterDescriptor(
            description="the user: '' (the disturbance.* wrenches) or 'touch' (sim/touch.py's "
                        "hand approaching the plane wall at touch.wall_pose, pressing, "
                        "sliding, pulling away; the device starts at rest 20 mm off it)",
            read_only=True))
        d('touch.wall_pose', Parameter.Type.DOUBLE_ARRAY, ParameterDescriptor(
            description="scenario touch: the wall set-point [px, py, pz, alpha, beta, gamma] "
                        "(m, rad; its z axis the plane's outward normal); unset: the TCP's "
                        "home", read_only=True))
        declare_scheduling(self)
        p = {name: self.get_parameter(name).value for name in (
            'urdf', 'sensing', 'period', 'substeps', 'mode', 'command_timeout', 'duration',
            'wait_for_subscribers', 'wait_for_pose_subscribers', 'start_timeout',
            'disturbance.start_times', 'disturbance.wrenches', 'scenario')}
        if p['mode'] not in ('lockstep', 'free'):
            raise ValueError(f"mode: {p['mode']!r}, expected 'lockstep' or 'free'")
        if p['scenario'] not in SCENARIOS:
            raise ValueError(f"scenario: {p['scenario']!r}, expected one of {SCENARIOS}")
        self.p = p
        mech = Mechanism.from_urdf(p['urdf'] or urdf_path())
        self.script = None            # scenario touch: sim/touch.py's TouchScript
        if p['scenario'] == 'touch':
            self.script, q0, config, self._wall_pose = touch_scenario(
                mech, p['sensing'], self.get_parameter_or('initial_pose', None),
                self.get_parameter_or('touch.wall_pose', None))
            profile = self.script
        else:
            q0 = initial_configuration(mech, self.get_parameter_or('initial_pose', None))
            profile = WrenchProfile(p['disturbance.start_times'], p['disturbance.wrenches'])
            config = device_config(p['sensing'])
        # free mode with a delay: the state goes out at its tick and the command in hand
        # then acts over the next period, which is one period of delay already
        self._free = p['mode'] == 'free'
        self._ahead = self._free and config.delay_samples >= 1
        if self._ahead:
            config = replace(config, delay_samples=config.delay_samples - 1)
        self.device = VirtualDevice(mech, p['period'], p['substeps'], q0=q0, profile=profile,
                                    config=config)
        if self.script is not None:
            self.script.hand = self.device.hand
        self._ideal = self.device.config.is_ideal
        self._act = mech.actuated_idx
        self._assembly_reported = False
        self.n_act = len(mech.actuated_idx)
        self.command = np.zeros(self.n_act)
        self.external = np.zeros(6)
        self.missed = 0
        self.bad_commands = 0
        self.stale_commands = 0
        self.late_commands = 0        # free mode: periods whose command answered no state
        self._late_run = 0            # ... in a row now,
        self.late_run_max = 0         # ... the most in a row,
        self.late_run_max_at = None   # ... and the simulated time (s) that run ended
        self.answered_stamp = None    # the stamp of the state the latest command answers
        self._sent = collections.OrderedDict()   # free mode: stamp -> steady s it left
        self.latencies = []           # free mode: s from a state leaving to its answer
        self.latency_us = None        # their percentiles, once done
        self.answered_late = 0        # ... how many took longer than a period
        self.started_at = None        # free mode: steady clock s at the first state ...
        self.stopped_at = None        # ... and at the last
        self.awaiting = False
        self.sent_at = 0.0
        self.started = False
        self.done = False
        self.created = time.monotonic()
        self._waiting_said = -np.inf     # when it last said what it waits for
        self.pid = os.getpid()        # which process a status comes from
        self.scheduling = None        # run_node's outcome of the scheduling asked for, if any
        self.on_scheduling = self._publish_status
        self.matched_at = None

        # transient local, 1 s of history: a recorder whose side of discovery completes
        # late still gets every state (see ros.qos)
        self.js_pub = self.create_publisher(JointState, 'joint_states', STATE)
        # the state goes out as its CDR bytes (ros.cdr: ~20 us less each period than the
        # message), or as the message where rclpy would not read them back as it
        n = len(mech.joint_names)
        self._state_writer = JointStateWriter(mech.joint_names, (n, n, n))
        self.state_out = None         # (sec, nanosec, position, velocity, effort) last sent
        # the other messages of every period, built once (publish() serialises them at once)
        self._pose_msg = PoseStamped()
        self._pose_msg.header.frame_id = WORLD_FRAME
        self._clock_msg = Clock()
        self.pose_pub = self.create_publisher(PoseStamped, 'tcp_pose', STATE)
        self.clock_pub = self.create_publisher(Clock, '/clock', STATE)
        # with a hand: the wrench it put on the handle over each period (stamped with the
        # state that period followed); the hand's force is the simulation's, nothing else has it
        self.handle_pub = None
        if self.device.hand is not None:
            self.handle_pub = self.create_publisher(WrenchStamped, 'tau_sim/handle_wrench',
                                                    STATE)
            self._handle_msg = WrenchStamped()
            self._handle_msg.header.frame_id = WORLD_FRAME
        self.status_pub = self.create_publisher(String, 'tau_sim/status', LATCHED)
        # what a viewer draws (RViz, Foxglove): the URDF, latched, and the device with the
        # wall as markers in the world frame (see _publish_markers)
        self.view = DeviceView(mech)
        self.description_pub = self.create_publisher(String, 'robot_description', LATCHED)
        self.description_pub.publish(String(data=self.view.urdf))
        self.marker_pub = self.create_publisher(MarkerArray, 'tau_sim/markers', LATCHED)
        self._markers = MarkerArrayBuffer()
        self._marker_every = max(1, int(round(MARKER_PERIOD / p['period'])))
        self.wall = None              # the latest wall set-point heard (m, rad), drawn
        self.setpoint_sub = self.create_subscription(PoseStamped, 'wall_setpoint',
                                                     self._on_setpoint, SETPOINT)
        self.cmd_sub = self.create_subscription(Float64MultiArray, 'effort_controller/commands',
                                                self._on_command, 10)
        # taken as bytes (ros.cdr), read without a Python message between
        self.stamped_sub = self.create_subscription(JointState, 'joint_commands',
                                                    self._on_stamped_command, 10, raw=True)
        self._command_layout = new_layout()
        self.command_reader = JointStateReader(mech.actuated_joints)
        self.stamped = False          # a controller answers on joint_commands, by stamp
        self.awaited_stamp = None
        self.wrench_sub = self.create_subscription(WrenchStamped, 'tcp_wrench', self._on_wrench,
                                                   10)
        self._matched_seen = None
        self._status = {}
        # stamped with simulated time, as its states are (the other nodes' use_sim_time)
        self.diagnostics = DiagnosticsPublisher(self, 'simulated device',
                                                hardware_id(mech), self._diagnosis,
                                                now=lambda: self.device.t)
        self._publish_status()
        self.create_timer(MATCH_CHECK, self._watch_matching)
        if p['mode'] == 'lockstep':
            self.timer = self.create_timer(min(0.01, p['command_timeout'] / 5), self._watch)
        else:
            self.timer = self.create_timer(p['period'], self._free_tick)

    # -- inputs -------------------------------------------------------------------------
    def _on_command(self, msg):
        data = np.asarray(msg.data, dtype=float)
        if data.shape != (self.n_act,) or not np.all(np.isfinite(data)):
            self._bad_command(f'command ignored: expected {self.n_act} finite torques (N m), '
                              f'got {data.tolist()}; holding the last command')
            return
        if self.stamped and self.p['mode'] == 'lockstep':
            # the stamped joint_commands pair commands with states; this one is only held
            self.command = data
            return
        self._take(data)

    def _on_stamped_command(self, raw):
        names = self.command_reader.names
        try:
            msg = read_joint_state(raw, self._command_layout)
        except ValueError as err:
            self._bad_command(f'joint_commands ignored: {err}')
            return
        try:
            data = self.command_reader.effort(msg)
        except ValueError:
            data = None
        if data is None or not np.all(np.isfinite(data)):
            self._bad_command(f'joint_commands ignored: expected finite efforts (N m) for '
                              f'{names}, got names {list(msg.name)} and efforts '
                              f'{msg.effort.tolist()}')
            return
        self.stamped = True
        stamp = (msg.sec, msg.nanosec)
        if self.p['mode'] == 'free':
            self.answered_stamp = stamp
            sent = self._sent.pop(stamp, None)     # None: answered already, or too old
            if sent is not None:
                latency = time.monotonic() - sent
                self.latencies.append(latency)
                self.answered_late += latency > self.p['period']
        if self.p['mode'] == 'lockstep' and self.awaiting and stamp != self.awaited_stamp:
            # not the answer to the state we wait for (an earlier state's, or a safe torque
            # the controller sent on its own): hold it, keep waiting
            self.stale_commands += 1
            self.command = data
            return
        self._take(data)

    def _bad_command(self, reason):
        # counted and reported at once (a bad command is news), the warning throttled
        self.bad_commands += 1
        self.get_logger().warning(reason, throttle_duration_sec=1.0)
        self._publish_status()

    def _take(self, data):
        # the command to hold from now on; in lockstep, the answer that advances the device
        self.command = data
        if self.p['mode'] == 'lockstep' and self.awaiting:
            self.awaiting = False
            self._advance()

    def _on_wrench(self, msg):
        w = msg.wrench
        self.external = np.array([w.force.x, w.force.y, w.force.z,
                                  w.torque.x, w.torque.y, w.torque.z], dtype=float)
        if not np.all(np.isfinite(self.external)):
            self.get_logger().warning('tcp_wrench with non-finite values ignored')
            self.external = np.zeros(6)

    # -- stepping -------------------------------------------------------------------------
    def _ready_to_start(self):
        # Discovery matches each side on its own: once we see the subscribers and a
        # commands publisher, give the other sides START_SETTLE s to see us too, so that
        # the first state and its answer are not lost.
        wanted = int(self.p['wait_for_subscribers'])
        ok = (self.js_pub.get_subscription_count() >= wanted
              and self.pose_pub.get_subscription_count() >= self.p['wait_for_pose_subscribers']
              and self._command_publishers() >= 1)
        now = time.monotonic()
        if not ok:
            self.matched_at = None
            waited = now - self.created
            if waited > self.p['start_timeout']:
                self.get_logger().warning(self._waiting_for(wanted) + ': starting anyway after '
                                          f"start_timeout {self.p['start_timeout']:g} s")
                return True
            if now - self._waiting_said >= 1.0:      # what it waits for, once a second
                self._waiting_said = now
                self.get_logger().info(f'{self._waiting_for(wanted)} ({waited:.0f} s of '
                                       f"start_timeout {self.p['start_timeout']:g} s)")
            return False
        if self.matched_at is None:
            self.matched_at = now
        return now - self.matched_at >= START_SETTLE

    def _waiting_for(self, wanted):
        poses = int(self.p['wait_for_pose_subscribers'])
        return (f'waiting for {wanted} joint_states subscriber(s) (have '
                f'{self.js_pub.get_subscription_count()}), '
                + (f'{poses} tcp_pose subscriber(s) (have '
                   f'{self.pose_pub.get_subscription_count()}), ' if poses else '')
                + f'and a command publisher on effort_controller/commands or joint_commands '
                f'(have {self._command_publishers()})')

    def _finished(self):
        return self.p['duration'] > 0 and self.device.t >= self.p['duration'] - 1e-12

    def _watch(self):
        if self.done:
            return
        if not self.started:
            if not self._ready_to_start():
                return
            self.started = True
            self._scheduling_again()
            self._publish_state()
            self._publish_status()
            return
        if self.awaiting and time.monotonic() - self.sent_at > self.p['command_timeout']:
            self.missed += 1
            self.awaiting = False
            self._advance()
            self._publish_status()     # a miss is news: do not wait for the next 100 steps

    def _scheduling_again(self):
        # at the start: the threads DDS started since run_node set the priority (matching
        # the peers), and the objects discovery built, out of the loop's collections
        freeze_garbage()
        reapply_scheduling(self)

    def _step(self):
        # one period with the command in hand; then the hand's wrench over it, if any
        t = self.device.t
        self.device.advance(self.command, self.external)
        if self.handle_pub is not None and (not self._free
                                            or self.handle_pub.get_subscription_count()):
            msg = self._handle_msg
            _stamp(msg.header.stamp, t)
            fx, fy, fz, mx, my, mz = self.device.tcp_wrench.tolist()
            f, m = msg.wrench.force, msg.wrench.torque
            f.x, f.y, f.z, m.x, m.y, m.z = fx, fy, fz, mx, my, mz
            self.handle_pub.publish(msg)

    def _advance(self):
        self._step()
        if self._finished():
            self._publish_state(final=True)
            self.done = True
            self._publish_status()
            self.get_logger().info(f'done: {self.device.steps} steps, {self.missed} missed')
            return
        self._publish_state()

    def _free_tick(self):
        if self.done:
            return
        if not self.started:
            self.started = self._ready_to_start()
            if self.started:
                # the start's work (the threads DDS started, the status) in a tick of its
                # own: the first state goes out at the next, and nothing waits before its
                # answer (it made the first three states late, 1.7 ms, in every soak)
                self._scheduling_again()
                self._publish_status()
            return
        if self.started_at is None:
            self.started_at = time.monotonic()        # the first state
        else:
            if self.answered_stamp != self.awaited_stamp:
                # the latest command answers an earlier state (or none): it missed its period
                self.late_commands += 1
                self._late_run += 1
                if self._late_run > self.late_run_max:
                    self.late_run_max, self.late_run_max_at = self._late_run, self.device.t
            else:
                self._late_run = 0
            if not self._ahead:
                self._step()
        self._publish_state()
        if self._finished():
            self.done = True
            self.stopped_at = time.monotonic()
            if self.latencies:
                us = 1e6 * np.asarray(self.latencies)
                self.latency_us = {'p50': float(np.percentile(us, 50)),
                                   'p99': float(np.percentile(us, 99)),
                                   'p999': float(np.percentile(us, 99.9)),
                                   'max': float(us.max())}
            self._publish_status()
        elif self._ahead:
            # the state of the next tick, computed now: the command in hand acts from this
            # tick on (the preset's first period of delay is this tick's timing itself)
            self._step()

    def _publish_state(self, final=False):
        dev = self.device
        t = dev.t
        position, velocity = dev.q.copy(), dev.v.copy()
        if not self._ideal:     # the motors as their encoders and drivers report them
            position[self._act], velocity[self._act] = dev.measured_state()
        effort = dev.mech.full_from_actuated(dev.applied)
        sec, nanosec = _split(t)
        self.state_out = (sec, nanosec, position, velocity, effort)
        if not final:
            self.awaiting = not self._free
            self.sent_at = time.monotonic()
            self.awaited_stamp = (sec, nanosec)
            if self._free:
                self._sent[self.awaited_stamp] = self.sent_at
                if len(self._sent) > LATENCY_WINDOW:
                    self._sent.popitem(last=False)    # never answered: late for good
        # the state first: the controller answers it while the clock and the pose go out
        # (the clock first put one more message before each state in the controller's queue)
        self.js_pub.publish(self._state_writer.payload(sec, nanosec, position, velocity,
                                                       effort))
        # free mode publishes the pose and the clock only to subscribers (each publication
        # costs the real-time loop ~0.1 ms of CPU); lockstep always, for the recorders
        if not self._free or self.clock_pub.get_subscription_count():
            _stamp(self._clock_msg.clock, t)
            self.clock_pub.publish(self._clock_msg)
        if not self._free or self.pose_pub.get_subscription_count():
            pose = self._pose_msg
            pose.pose = array_to_pose_msg(dev.tcp_pose())
            _stamp(pose.header.stamp, t)
            self.pose_pub.publish(pose)
        if dev.steps % self._marker_every == 0:
            self._publish_markers()    # after the state: while the controller computes
        if dev.assembly_changed and not self._assembly_reported:
            self._assembly_reported = True
            self.get_logger().error(f'the device left its assembly branch at '
                                    f'{dev.assembly_changed_at:.3f} s')
            self._publish_status()
        elif dev.steps % 100 == 0 and dev.steps:    # (the start published its own)
            self._publish_status()

    def _float_command_publishers(self):
        # effort_controller/commands' publishers (0 once free mode has dropped it)
        return 0 if self.cmd_sub is None else self.cmd_sub.get_publisher_count()

    def _command_publishers(self):
        return max(self._float_command_publishers(), self.stamped_sub.get_publisher_count())

    def _matched(self):
        # this node's side of discovery: the subscribers of its states, the publishers of
        # the commands and wrenches it takes
        return {'joint_states': self.js_pub.get_subscription_count(),
                'effort_controller/commands': self._float_command_publishers(),
                'joint_commands': self.stamped_sub.get_publisher_count(),
                'tcp_wrench': self.wrench_sub.get_publisher_count()}

    def _watch_matching(self):
        if not self.context.ok():
            return          # shutting down (a signal): the graph is gone
        if self._free and self.stamped and self.cmd_sub is not None:
            # free mode, and the controller answers on joint_commands: its copies on
            # effort_controller/commands would only be held, and receiving each costs the
            # real-time loop as much CPU as the device's step (the wall controller stops
            # sending them once nobody else listens)
            self.destroy_subscription(self.cmd_sub)
            self.cmd_sub = None
        if self._matched() != self._matched_seen:
            self._publish_status()

    def _publish_status(self):
        self._matched_seen = self._matched()
        self._status = {
            'steps': self.device.steps, 'sim_time_s': self.device.t, 'missed_steps': self.missed,
            'bad_commands': self.bad_commands, 'stale_commands': self.stale_commands,
            'late_commands': self.late_commands, 'late_run_max': self.late_run_max,
            'late_run_max_at_s': self.late_run_max_at,
            'latency_us': self.latency_us, 'answered': len(self.latencies),
            'answered_late': int(self.answered_late),
            'wall_time_s': (None if self.started_at is None
                            else (self.stopped_at or time.monotonic()) - self.started_at),
            'started': self.started, 'done': self.done, 'matched': self._matched_seen,
            'pid': self.pid, 'sensing': self.p['sensing'], 'scheduling': self.scheduling,
            'physics_engine': self.device.sim.engine, 'at_stops': list(self.device.at_stops),
            'stop_events': self.device.stop_events,
            'assembly_changed_s': self.device.assembly_changed_at,
            'hand': self.handle_pub is not None}
        if self.script is not None:
            script = self.script
            self._status['touch'] = {'wall_pose': self._wall_pose, 't_touch_s': script.t_touch,
                                     'phase': script.phase(self.device.t),
                                     'start_m': script.start.tolist(),
                                     'normal': script.normal.tolist(),
                                     'tangent': script.tangent.tolist()}
        self.status_pub.publish(String(data=json.dumps(self._status)))
        self.diagnostics.update()

    def _diagnosis(self):
        # /diagnostics: running (OK), commands missed or bad (WARN), the assembly lost (ERROR)
        status = self._status
        mode = self.p['mode']
        if status.get('assembly_changed_s') is not None:
            return ERROR, (f"the device left its assembly branch at "
                           f"{status['assembly_changed_s']:.3f} s"), status
        if not self.started:
            return WARN, self._waiting_for(int(self.p['wait_for_subscribers'])), status
        troubles = [name for name in ('missed_steps', 'bad_commands', 'stale_commands')
                    if status.get(name)]
        state = 'done' if self.done else f'running ({mode})'
        if troubles:
            return WARN, f"{state}; {', '.join(troubles)} since the start", status
        return OK, state, status

    def _on_setpoint(self, msg):
        if msg.header.frame_id not in ('', WORLD_FRAME):
            # drawn in the world frame only, as the controller holds it (its world_frame)
            self.get_logger().warning(f'wall_setpoint in frame {msg.header.frame_id!r} not '
                                      f'drawn, expected {WORLD_FRAME!r}',
                                      throttle_duration_sec=1.0)
            return
        try:
            self.wall = pose_msg_to_array(msg.pose)
        except ValueError as err:
            self.get_logger().warning(f'wall_setpoint not drawn: {err}',
                                      throttle_duration_sec=1.0)
            return
        self._publish_markers()

    def _publish_markers(self):
        # every MARKER_PERIOD s of simulated time (every state of a longer period), and at
        # each new wall set-point; only while someone listens: ~0.8 ms of CPU each here
        if not self.marker_pub.get_subscription_count() or not self.context.ok():
            return
        self.marker_pub.publish(self._markers.update(
            self.view.markers(self.device.q, self.wall), _stamp(Time(), self.device.t)))


def main(args=None):
    """Run the simulated device until shutdown."""
    return run_node(TauSimNode, __doc__, args)


if __name__ == '__main__':
    sys.exit(main())
