"""rosbag2 files (mcap) written and read with rosbags: the experiment's record.

Messages arrive as CDR bytes (rclpy raw subscriptions) and are written unchanged; reading
uses rosbags' AnyReader with the ROS 2 Jazzy type store, so any rosbag2 reader opens them.
:func:`visual_messages` adds what a viewer (Foxglove, RViz) needs to draw the recorded
device: ``/tf`` from the recorded joint states and ``/robot_description``.
This module imports no ROS package.
"""

import pathlib

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from . import kinematics

__all__ = ['TYPESTORE', 'TF_PERIOD', 'write_bag', 'read_messages', 'bag_summary',
           'record_from_bag', 'copy_topics', 'pose_to_array', 'visual_messages']

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
#: s of device time (joint_states stamps) between two /tf messages of a bag: 100 Hz, above a
#: viewer's frame rate. Measured on the paper's PID run over ROS (601 states, 757 kB without
#: /tf): +99 kB (+13 %) and 0.04 s to compute, against +956 kB (+126 %) and 0.17 s for one
#: /tf per 1 kHz state (1.6 kB each: 15 transforms)
TF_PERIOD = 0.01


def write_bag(path, messages):
    """Write ``(topic, msgtype, timestamp_ns, cdr_bytes)`` tuples to a new mcap rosbag2.

    ``path`` must not exist (rosbags creates the folder with metadata.yaml and the .mcap).
    """
    path = pathlib.Path(path)
    if path.exists():
        raise FileExistsError(f'bag {path} exists already; rosbag2 writes a new folder')
    connections = {}
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        for topic, msgtype, stamp, data in sorted(messages, key=lambda m: m[2]):
            if topic not in connections:
                connections[topic] = writer.add_connection(topic, msgtype, typestore=TYPESTORE)
            writer.write(connections[topic], int(stamp), data)
    return path


def read_messages(path, topics=None):
    """Yield ``(topic, timestamp_ns, message)`` of a bag in time order (rosbags messages)."""
    with AnyReader([pathlib.Path(path)], default_typestore=TYPESTORE) as reader:
        conns = [c for c in reader.connections if topics is None or c.topic in topics]
        for conn, stamp, raw in reader.messages(connections=conns):
            yield conn.topic, stamp, reader.deserialize(raw, conn.msgtype)


def bag_summary(path):
    """Topic -> (message type, message count) of a bag, read through AnyReader."""
    with AnyReader([pathlib.Path(path)], default_typestore=TYPESTORE) as reader:
        return {c.topic: (c.msgtype, c.msgcount) for c in reader.connections}


def copy_topics(src, dst, topics, limit=None):
    """Copy the given topics of a bag (at most ``limit`` messages each) into a new bag."""
    counts, out = {}, []
    with AnyReader([pathlib.Path(src)], default_typestore=TYPESTORE) as reader:
        conns = [c for c in reader.connections if c.topic in topics]
        for conn, stamp, raw in reader.messages(connections=conns):
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
            if limit is None or counts[conn.topic] <= limit:
                out.append((conn.topic, conn.msgtype, stamp, bytes(raw)))
    return write_bag(dst, out)


def _stamp(header):
    return header.stamp.sec + 1e-9 * header.stamp.nanosec


def pose_to_array(pose):
    """Convert a rosbags geometry_msgs/Pose to [px, py, pz, alpha, beta, gamma] (m, rad)."""
    import pinocchio as pin
    o = pose.orientation
    rot = pin.Quaternion(o.w, o.x, o.y, o.z).normalized().toRotationMatrix()
    return np.concatenate([[pose.position.x, pose.position.y, pose.position.z],
                           pin.rpy.matrixToRpy(rot)])


def record_from_bag(path, mech):
    """Rebuild an experiment record (see sim.closed_loop.run_device) from a bag alone.

    States come from ``/joint_states`` (actuated joints picked by name; time from the
    header), torques from ``/effort_controller/commands`` (the k-th command answers the k-th
    state, which lockstep guarantees), the TCP from ``/tcp_pose``, the set-point from the
    last ``/wall_setpoint`` before the run (through inverse kinematics), the run's summary
    from the last ``/tau_sim/status`` (and its ``assembly_changed``), the lost walls
    (``faults``) from the last ``/wall_controller/status``.
    """
    import json
    states, commands, poses, setpoints, status, controller = [], [], [], [], None, {}
    for topic, _, msg in read_messages(path):
        if topic == '/joint_states':
            index = {n: i for i, n in enumerate(msg.name)}
            idx = [index[n] for n in mech.actuated_joints]
            states.append((_stamp(msg.header), np.asarray(msg.position)[idx],
                           np.asarray(msg.velocity)[idx]))
        elif topic == '/effort_controller/commands':
            commands.append(np.asarray(msg.data, dtype=float))
        elif topic == '/tcp_pose':
            poses.append(pose_to_array(msg.pose))
        elif topic == '/wall_setpoint' and not states:
            setpoints.append(pose_to_array(msg.pose))
        elif topic == '/tau_sim/status':
            status = json.loads(msg.data)
        elif topic == '/wall_controller/status':
            controller = json.loads(msg.data)
    k = min(len(states), len(commands), len(poses))
    if k == 0:
        raise ValueError(f'{path}: no joint_states/commands/tcp_pose to rebuild a run from')
    record = {
        't': np.array([s[0] for s in states[:k]]),
        'q': np.array([s[1] for s in states[:k]]),
        'qd': np.array([s[2] for s in states[:k]]),
        'tau': np.array(commands[:k]),
        'tcp': np.array(poses[:k]),
        'joint_names': list(mech.actuated_joints),
        'status': status,
        # what the run reported of itself: the controller's lost walls, the device's branch
        'faults': list(controller.get('faults_seen', [])),
        'assembly_changed': (status or {}).get('assembly_changed_s'),
        'counts': {'joint_states': len(states), 'commands': len(commands),
                   'tcp_pose': len(poses)},
    }
    if setpoints:
        q = kinematics.inverse_kinematics(mech, setpoints[-1])
        record['setpoint'] = q[mech.actuated_idx]
    else:
        record['setpoint'] = record['q'][0].copy()
    return record


def _urdf_mechanism(text):
    # a Mechanism from URDF text (what robot_description carries): through a file, as
    # Pinocchio's parser and Mechanism.from_urdf read one
    import os
    import tempfile
    from .mechanism import Mechanism
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, 'robot_description.urdf')
        with open(path, 'w', encoding='utf-8') as f:
            f.write(text)
        return Mechanism.from_urdf(path)


def visual_messages(messages, mech=None, period=TF_PERIOD, joint_states='/joint_states'):
    """Return the ``/tf`` and ``/robot_description`` messages that let a viewer draw a run.

    Parameters
    ----------
    messages : sequence of (topic, msgtype, timestamp_ns, cdr_bytes)
        A recording (the experiment recorder's ``messages``).
    mech : Mechanism, optional
        The device; default: the one of the recording's first ``/robot_description`` (the
        URDF ``tau_sim`` ran).
    period : float
        s of device time (the joint states' header stamps) between two ``/tf`` messages
        (default :data:`TF_PERIOD`); 0: one per joint state. A stamp earlier than the last
        one kept (a restarted device) starts again.
    joint_states : str
        The recorded topic of sensor_msgs/JointState with every joint (``tau_sim``'s), or
        the actuated ones only (the passive joints then come from the closure solve).

    Returns
    -------
    list of (topic, msgtype, timestamp_ns, cdr_bytes)
        A tf2_msgs/msg/TFMessage on ``/tf`` per kept joint state, at its timestamp and with
        its header stamp: world -> root link and each URDF joint's parent -> child link
        (:meth:`~tau_haptics_ros.visual.DeviceView.transforms`); and, when the recording
        holds none, a std_msgs/msg/String on ``/robot_description`` with the URDF text at
        the recording's first timestamp.

    Raises
    ------
    ValueError
        No ``mech`` and no ``/robot_description`` in the recording, a negative ``period``,
        or joint states that name neither every joint nor every actuated one.
    """
    from .visual import DeviceView
    if not period >= 0:
        raise ValueError(f'period: {period!r} s, expected >= 0')
    description = next((m for m in messages if m[0] == '/robot_description'), None)
    if mech is None:
        if description is None:
            raise ValueError('visual_messages: no mechanism given and no /robot_description '
                             'recorded to take it from')
        text = TYPESTORE.deserialize_cdr(description[3], 'std_msgs/msg/String').data
        mech = _urdf_mechanism(text)
        view = DeviceView(mech, urdf=text)
    else:
        view = DeviceView(mech)
    types = TYPESTORE.types
    time_msg, header_msg = types['builtin_interfaces/msg/Time'], types['std_msgs/msg/Header']
    vector, quaternion = types['geometry_msgs/msg/Vector3'], types['geometry_msgs/msg/Quaternion']
    transform, stamped = (types['geometry_msgs/msg/Transform'],
                          types['geometry_msgs/msg/TransformStamped'])
    tf_message = types['tf2_msgs/msg/TFMessage']
    out = []
    if description is None and messages:
        out.append(('/robot_description', 'std_msgs/msg/String',
                    min(int(m[2]) for m in messages), bytes(TYPESTORE.serialize_cdr(
                        types['std_msgs/msg/String'](data=view.urdf), 'std_msgs/msg/String'))))
    period_ns, last, q = int(round(period * 1e9)), None, None
    for topic, _, log_ns, data in messages:
        if topic != joint_states:
            continue
        msg = TYPESTORE.deserialize_cdr(data, 'sensor_msgs/msg/JointState')
        stamp = msg.header.stamp
        now = stamp.sec * 1_000_000_000 + stamp.nanosec
        # kept: the first, one period (to half a microsecond) after the last kept, or after
        # the device's clock went back
        if last is not None and last <= now < last + period_ns - 500:
            continue
        last = now
        q = view.configuration(msg.name, msg.position, q)
        when = time_msg(sec=stamp.sec, nanosec=stamp.nanosec)
        tfs = [stamped(header=header_msg(stamp=when, frame_id=t.parent),
                       child_frame_id=t.child,
                       transform=transform(translation=vector(x=float(t.translation[0]),
                                                              y=float(t.translation[1]),
                                                              z=float(t.translation[2])),
                                           rotation=quaternion(x=float(t.quaternion[0]),
                                                               y=float(t.quaternion[1]),
                                                               z=float(t.quaternion[2]),
                                                               w=float(t.quaternion[3]))))
               for t in view.transforms(q)]
        out.append(('/tf', 'tf2_msgs/msg/TFMessage', int(log_ns),
                    bytes(TYPESTORE.serialize_cdr(tf_message(transforms=tfs),
                                                  'tf2_msgs/msg/TFMessage'))))
    return out
