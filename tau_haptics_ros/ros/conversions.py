"""Conversions between ROS messages and numpy arrays (the only place that knows both).

Units are SI: m, rad, N, N m, s. Poses are [px, py, pz, alpha, beta, gamma] with
roll-pitch-yaw angles about the world axes (R = Rz(gamma) Ry(beta) Rx(alpha)).
"""

import math

import numpy as np
import pinocchio as pin
from geometry_msgs.msg import Pose
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

__all__ = ['matrix_to_msg', 'msg_to_matrix', 'pose_msg_to_array',
           'array_to_pose_msg', 'joint_state_to_arrays', 'JointStateReader']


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
        if not (np.isfinite(q).all() and np.isfinite(v).all()):
            bad = [n for n, a, b in zip(self.names, q, v)
                   if not (math.isfinite(a) and math.isfinite(b))]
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
