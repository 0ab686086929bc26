"""rosbag2 files (mcap) written and read with rosbags: the experiment's record.

Messages arrive as CDR bytes (rclpy raw subscriptions) and are written unchanged; reading
uses rosbags' AnyReader with the ROS 2 Jazzy type store, so any rosbag2 reader opens them.
This module imports no ROS package.
"""

import pathlib

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from . import kinematics

__all__ = ['TYPESTORE', 'write_bag', 'read_messages', 'bag_summary', 'record_from_bag',
           'copy_topics', 'pose_to_array']

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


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
