"""Conversions between ROS messages and numpy arrays (the only place that knows both).

Units are SI: m, rad, N, N m, s. Poses are [px, py, pz, alpha, beta, gamma] with
roll-pitch-yaw angles about the world axes (R = Rz(gamma) Ry(beta) Rx(alpha)).
"""

import math

import numpy as np
import pinocchio as pin
from geometry_msgs.msg import Pose
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from ..vectors import finite_sum

__all__ = ['matrix_to_msg', 'msg_to_matrix', 'pose_msg_to_array',
           'array_to_pose_msg', 'joint_state_to_arrays', 'JointStateReader', 'markers_to_msg',
           'MarkerArrayBuffer']


def matrix_to_msg(matrix):
    """2-D array -> Float64MultiArray with ``rows`` and ``cols`` layout dimensions."""
    m = np.atleast_2d(np.asarray(matrix, dtype=float))
    rows, cols = m.shape
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label='rows', size=rows, stride=rows * cols),
                      MultiArrayDimension(label='cols', size=cols, stride=cols)]
    msg.data = m.ravel().tolist()
    return msg


def msg_to_matrix(msg):
    """Float64MultiArray with ``rows``/``cols`` layout -> 2-D array; ValueError if malformed."""
    dims = msg.layout.dim
    if len(dims) != 2:
        raise ValueError(f'Float64MultiArray: expected 2 layout dimensions (rows, cols), got '
                         f'{len(dims)}')
    rows, cols = dims[0].size, dims[1].size
    data = np.asarray(msg.data, dtype=float)
    if data.size != rows * cols:
        raise ValueError(f'Float64MultiArray: layout says {rows}x{cols} = {rows * cols} '
                         f'values, data has {data.size}')
    return data.reshape(rows, cols)


def pose_msg_to_array(pose):
    """geometry_msgs/Pose -> [px, py, pz, alpha, beta, gamma] (m, rad).

    Raises
    ------
    ValueError
        A non-finite value or a quaternion whose norm is not 1 (within 1e-3).
    """
    p, o = pose.position, pose.orientation
    quat = np.array([o.x, o.y, o.z, o.w])
    xyz = np.array([p.x, p.y, p.z])
    if not (np.all(np.isfinite(quat)) and np.all(np.isfinite(xyz))):
        raise ValueError(f'pose: non-finite value in position {xyz.tolist()} or orientation '
                         f'{quat.tolist()}')
    norm = float(np.linalg.norm(quat))
    if abs(norm - 1.0) > 1e-3:
        raise ValueError(f'pose: orientation quaternion (x, y, z, w) = {quat.tolist()} has norm '
                         f'{norm:.6g}, expected a unit quaternion')
    rot = pin.Quaternion(quat[3], quat[0], quat[1], quat[2]).normalized().toRotationMatrix()
    return np.concatenate([xyz, pin.rpy.matrixToRpy(rot)])


def array_to_pose_msg(pose):
    """[px, py, pz, alpha, beta, gamma] (m, rad) -> geometry_msgs/Pose."""
    pose = np.asarray(pose, dtype=float)
    quat = pin.Quaternion(pin.rpy.rpyToMatrix(pose[3:]))
    msg = Pose()
    msg.position.x, msg.position.y, msg.position.z = (float(v) for v in pose[:3])
    msg.orientation.x, msg.orientation.y = float(quat.x), float(quat.y)
    msg.orientation.z, msg.orientation.w = float(quat.z), float(quat.w)
    return msg


class JointStateReader:
    """Picks positions and velocities of ``names`` out of JointStates, by name.

    The name layout of the last message is kept: a device sends the same names in the same
    order every time, so the per-message work is an index lookup; a new layout is checked in
    full (see :func:`joint_state_to_arrays`).
    """

    def __init__(self, names, known=None):
        self.names = list(names)
        self.known = None if known is None else frozenset(known)
        self._layout = None        # the last message's names, and the index of ``names``
        self._idx = None

    def read(self, msg):
        """Return (positions rad, velocities rad/s) in the order of ``names``; see below.

        Raises
        ------
        ValueError
            As :func:`joint_state_to_arrays`.
        """
        idx = self._index(msg.name)
        n = len(msg.name)
        if len(msg.position) != n:
            raise ValueError(f'JointState has {n} names but {len(msg.position)} positions')
        if len(msg.velocity) not in (0, n):
            raise ValueError(f'JointState has {n} names but {len(msg.velocity)} velocities')
        q = np.asarray(msg.position, dtype=float)[idx]
        v = (np.asarray(msg.velocity, dtype=float)[idx] if len(msg.velocity)
             else np.zeros(len(self.names)))
        # a sum is finite only if every term is (or overflows: then look value by value)
        if not (finite_sum(q) and finite_sum(v)):
            bad = [n for n, a, b in zip(self.names, q, v)
                   if not (math.isfinite(a) and math.isfinite(b))]
            if bad:
                raise ValueError(f'JointState has non-finite position or velocity for {bad}')
        return q, v

    def effort(self, msg):
        """Return the efforts (N m) of ``names`` in order (not checked for finiteness).

        Raises
        ------
        ValueError
            The names fail the checks of :meth:`read`, or there is not one effort per name.
        """
        idx = self._index(msg.name)
        if len(msg.effort) != len(msg.name):
            raise ValueError(f'JointState has {len(msg.name)} names but {len(msg.effort)} '
                             f'efforts')
        return np.asarray(msg.effort, dtype=float)[idx]

    def _index(self, names):
        # index of ``names`` in a message with these names: kept while the layout stays
        if names != self._layout:
            self._idx = self._check_names(names)
            self._layout = list(names)
        return self._idx

    def _check_names(self, names):
        index = {name: i for i, name in enumerate(names)}
        if len(index) != len(names):
            dup = sorted({n for n in names if list(names).count(n) > 1})
            raise ValueError(f'JointState names joints {dup} more than once')
        if self.known is not None:
            unknown = [n for n in names if n not in self.known]
            if unknown:
                raise ValueError(f'JointState has joints {unknown} that the device does not '
                                 f'have (expected names from {sorted(self.known)})')
        missing = [n for n in self.names if n not in index]
        if missing:
            raise ValueError(f'JointState lacks joints {missing} (has {list(names)})')
        return np.array([index[n] for n in self.names], dtype=np.intp)


def joint_state_to_arrays(msg, names, known=None):
    """Pick positions and velocities of ``names`` from a JointState, by name.

    Joints in the message that are not in ``names`` (passive joints) are ignored, as long as
    they are in ``known`` (the device's joints, if given): a name outside it means the
    message is from another device.

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        Positions (rad) and velocities (rad/s) in the order of ``names``.

    Raises
    ------
    ValueError
        A joint is missing, unknown or named twice, the message's arrays disagree in length,
        or a value is not finite.
    """
    return JointStateReader(names, known).read(msg)


def markers_to_msg(markers, stamp=None, frame_id='world'):
    """:class:`~tau_haptics_ros.visual.Marker` s -> visualization_msgs/MarkerArray.

    Every marker in ``frame_id`` (the world; points in m, colours RGBA in [0, 1]), stamped
    ``stamp`` (builtin_interfaces/Time; default zero), action ADD, no lifetime.
    """
    from geometry_msgs.msg import Point
    from std_msgs.msg import ColorRGBA
    from visualization_msgs.msg import Marker, MarkerArray
    kinds = {'line_list': Marker.LINE_LIST, 'sphere_list': Marker.SPHERE_LIST,
             'cube': Marker.CUBE}
    out = MarkerArray()
    for m in markers:
        msg = Marker(ns=m.ns, id=int(m.id), type=kinds[m.kind], action=Marker.ADD)
        msg.header.frame_id = frame_id
        if stamp is not None:
            msg.header.stamp = stamp
        p, o = msg.pose.position, msg.pose.orientation
        p.x, p.y, p.z = (float(v) for v in m.position)
        o.x, o.y, o.z, o.w = (float(v) for v in m.orientation)
        msg.scale.x, msg.scale.y, msg.scale.z = (float(v) for v in m.scale)
        msg.color = ColorRGBA(r=float(m.color[0]), g=float(m.color[1]), b=float(m.color[2]),
                              a=float(m.color[3]))
        msg.points = [Point(x=x, y=y, z=z) for x, y, z in m.points.tolist()]
        if m.colors is not None:
            msg.colors = [ColorRGBA(r=r, g=g, b=b, a=a) for r, g, b, a in m.colors.tolist()]
        out.markers.append(msg)
    return out


class MarkerArrayBuffer:
    """A MarkerArray kept between publications: only what changed is converted again.

    Building and serialising a message field by field is what costs (some 1.3 ms for
    ``tau_sim``'s seven markers here, against 0.4 ms to serialise a ready message): so the
    message is built once, and :meth:`update` replaces a marker's points or pose only when
    they changed (the workspace box never does); colours and scales stay those of the first
    build. A different set of markers (the wall appears) builds it again.
    """

    def __init__(self, frame_id='world'):
        self.frame_id = frame_id
        self.msg = None
        self._keys = None
        self._seen = None

    def update(self, markers, stamp=None):
        """Return the MarkerArray of ``markers`` (:func:`markers_to_msg`'s), stamped ``stamp``."""
        from geometry_msgs.msg import Point
        keys = [(m.ns, m.id, m.kind) for m in markers]
        if keys != self._keys:
            self.msg = markers_to_msg(markers, stamp, self.frame_id)
            self._keys = keys
            self._seen = [(m.points, m.position, m.orientation) for m in markers]
            return self.msg
        for msg, m, (points, position, orientation) in zip(self.msg.markers, markers,
                                                           self._seen):
            if stamp is not None:
                msg.header.stamp = stamp
            if not np.array_equal(points, m.points):
                msg.points = [Point(x=x, y=y, z=z) for x, y, z in m.points.tolist()]
            if not (np.array_equal(position, m.position)
                    and np.array_equal(orientation, m.orientation)):
                p, o = msg.pose.position, msg.pose.orientation
                p.x, p.y, p.z = (float(v) for v in m.position)
                o.x, o.y, o.z, o.w = (float(v) for v in m.orientation)
        self._seen = [(m.points, m.position, m.orientation) for m in markers]
        return self.msg
