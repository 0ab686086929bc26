"""sensor_msgs/JointState as CDR bytes, written and read without a Python message between.

rclpy turns each JointState into a Python object on the way in (~45 us here for twelve
joints: every name a new ``str``) and converts it back on the way out (~20 us); the 1 kHz
loop does each twice per period, on the path from a state leaving the device to its
command coming back. rclpy also publishes and takes the serialized bytes as they are
(``publish(bytes)``, ``create_subscription(..., raw=True)``), so the nodes' per-period
JointStates go through these two classes:

- :class:`JointStateWriter`: the bytes of a JointState with fixed names and frame, its
  stamp and arrays written into a template. A node checks once that rclpy reads them back
  as the message meant (:meth:`JointStateWriter.matches_rclpy`), and publishes the message
  object instead if not.
- :func:`read_joint_state` / :class:`JointStateBytes`: the stamp, names and arrays of a
  JointState's bytes, the arrays as float64 views of the bytes; the names are decoded once
  per layout (a device sends the same names every time). Anything it does not read as it
  is (another encapsulation, a truncated message) goes to rclpy's deserializer, which says
  what is wrong.

Layout (XCDR1, little endian, as Fast DDS writes ROS 2 messages): a 4-byte encapsulation
header (``00 01 00 00``), then the fields in order, each aligned to its own size counted
from the end of that header: ``header.stamp`` (int32 sec, uint32 nanosec),
``header.frame_id`` (uint32 length with the NUL, the bytes, NUL), ``name`` (uint32 count,
then each string as ``frame_id``), ``position``, ``velocity``, ``effort`` (uint32 count,
then float64 values aligned to 8).
"""

import struct

import numpy as np
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState

__all__ = ['ENCAPSULATION', 'JointStateWriter', 'JointStateBytes', 'read_joint_state',
           'read_stamp', 'restamp', 'new_layout']

#: CDR, little endian (XCDR1): the encapsulation these classes read and write.
ENCAPSULATION = b'\x00\x01\x00\x00'
_BASE = len(ENCAPSULATION)      # alignment counts from here
_U32 = struct.Struct('<I')
_STAMP = struct.Struct('<iI')


def _align(offset, size):
    return _BASE + (offset - _BASE + size - 1) // size * size


def _pad(out, size):
    # zeros up to the next offset aligned to ``size``
    out += b'\x00' * (_align(len(out), size) - len(out))


def _string(out, text):
    data = text.encode('utf-8') + b'\x00'
    _pad(out, 4)
    out += _U32.pack(len(data)) + data


class JointStateWriter:
    """The CDR bytes of JointStates with fixed ``names`` and ``frame_id``.

    ``lengths``: how many values position, velocity and effort hold (each 0 or
    ``len(names)``). :meth:`encode` returns the bytes of a message with the given stamp and
    values (float64: rad, rad/s, N m as the message says); :meth:`payload` what a publisher
    takes for it: those bytes, or the message itself where ``verified`` is false (rclpy did
    not read the bytes back as meant when the writer was made: :meth:`matches_rclpy`).
    """

    def __init__(self, names, lengths, frame_id=''):
        self.names = [str(n) for n in names]
        self.frame_id = str(frame_id)
        self.lengths = tuple(int(n) for n in lengths)
        if len(self.lengths) != 3 or any(n < 0 for n in self.lengths):
            raise ValueError(f'JointStateWriter: lengths {lengths} must be three counts '
                             f'(position, velocity, effort) >= 0')
        out = bytearray(ENCAPSULATION) + bytes(_STAMP.size)
        _string(out, self.frame_id)
        _pad(out, 4)
        out += _U32.pack(len(self.names))
        for name in self.names:
            _string(out, name)
        self._offsets = []      # where each array's values start
        for n in self.lengths:
            _pad(out, 4)
            out += _U32.pack(n)
            if n:
                _pad(out, 8)
            self._offsets.append(len(out))
            out += bytes(8 * n)
        self._template = out
        self.verified = self.matches_rclpy()

    def encode(self, sec, nanosec, position=(), velocity=(), effort=()):
        """Return the message's bytes: stamp ``sec`` / ``nanosec``, the three arrays.

        Raises
        ------
        ValueError
            An array whose length is not this writer's.
        """
        out = bytearray(self._template)
        _STAMP.pack_into(out, _BASE, sec, nanosec)
        for values, n, at in zip((position, velocity, effort), self.lengths, self._offsets):
            data = np.ascontiguousarray(values, dtype='<f8')
            if data.shape != (n,):
                raise ValueError(f'JointStateWriter: expected {n} values, got '
                                 f'{data.shape} for names {self.names}')
            out[at:at + 8 * n] = data.tobytes()
        return bytes(out)

    def payload(self, sec, nanosec, position=(), velocity=(), effort=()):
        """Return what ``publish()`` takes for this message (the arguments of :meth:`encode`).

        :meth:`encode`'s bytes if ``verified``, else the JointState itself.
        """
        if self.verified:
            return self.encode(sec, nanosec, position, velocity, effort)
        msg = JointState(name=self.names, position=list(position), velocity=list(velocity),
                         effort=list(effort))
        msg.header.frame_id = self.frame_id
        msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
        return msg

    def matches_rclpy(self, rng=None):
        """Whether rclpy reads :meth:`encode`'s bytes as the message meant (random values).

        rclpy's own bytes for a message are not compared: the padding between fields, and
        eight bytes at the end, are left as they were in its buffer.
        """
        rng = np.random.default_rng(0) if rng is None else rng
        arrays = [rng.standard_normal(n) for n in self.lengths]
        sec, nanosec = int(rng.integers(-2**31, 2**31)), int(rng.integers(0, 10**9))
        msg = deserialize_message(self.encode(sec, nanosec, *arrays), JointState)
        return ((msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id,
                 list(msg.name)) == (sec, nanosec, self.frame_id, self.names)
                and all(np.asarray(got, dtype=float).tobytes() == want.tobytes()
                        for got, want in zip((msg.position, msg.velocity, msg.effort),
                                             arrays)))


class JointStateBytes:
    """A JointState read from its bytes.

    ``sec`` and ``nanosec`` (the stamp's fields), ``frame_id``, ``name``, ``position``,
    ``velocity``, ``effort`` as a message has them, the arrays as read-only float64 views.
    """

    __slots__ = ('sec', 'nanosec', 'frame_id', 'name', 'position', 'velocity', 'effort')

    @property
    def stamp_s(self):
        """Return the stamp in s."""
        return self.sec + 1e-9 * self.nanosec


class _Layout:
    # the bytes from frame_id to the last name of a message, with what they say
    last = None


def _names(data, at):
    # frame_id and names from ``at``; returns (frame_id, names, end offset)
    (size,) = _U32.unpack_from(data, at)
    frame = data[at + 4:at + 3 + size].decode('utf-8')
    at = _align(at + 4 + size, 4)
    (count,) = _U32.unpack_from(data, at)
    at += 4
    names = []
    for _ in range(count):
        at = _align(at, 4)
        (size,) = _U32.unpack_from(data, at)
        if size == 0 or at + 4 + size > len(data):
            raise ValueError('string out of bounds')
        names.append(data[at + 4:at + 3 + size].decode('utf-8'))
        at += 4 + size
    return frame, names, at


def _array(data, at):
    at = _align(at, 4)
    (count,) = _U32.unpack_from(data, at)
    at += 4
    if count:
        at = _align(at, 8)
    if at + 8 * count > len(data):
        raise ValueError('array out of bounds')
    return np.frombuffer(data, '<f8', count, at), at + 8 * count


def read_joint_state(data, layout=None):
    """Return a :class:`JointStateBytes` read from a JointState's CDR bytes ``data``.

    ``layout``: an object whose ``last`` attribute keeps the names' bytes of the last
    message read (a subscription's own, from :func:`new_layout`): a message with the same
    bytes there reuses its names instead of decoding them. Bytes this function does not read
    as they are go to rclpy's deserializer (its message's fields are returned alike).

    Raises
    ------
    ValueError
        Bytes that rclpy's deserializer does not read as a JointState either (its reason).
    """
    out = JointStateBytes()
    try:
        if data[:2] != ENCAPSULATION[:2]:
            raise ValueError('not CDR little endian')
        out.sec, out.nanosec = _STAMP.unpack_from(data, _BASE)
        start = _BASE + _STAMP.size
        last = None if layout is None else layout.last
        if last is not None and data[start:last[3]] == last[0]:
            out.frame_id, out.name, at = last[1], last[2], last[3]
        else:
            out.frame_id, out.name, at = _names(data, start)
            if layout is not None:
                layout.last = (bytes(data[start:at]), out.frame_id, out.name, at)
        out.position, at = _array(data, at)
        out.velocity, at = _array(data, at)
        out.effort, at = _array(data, at)
        return out
    except (ValueError, struct.error, UnicodeDecodeError):
        try:
            msg = deserialize_message(data, JointState)
        except Exception as err:      # rclpy's reason, as a bad state's
            raise ValueError(f'not a sensor_msgs/JointState ({len(data)} bytes): '
                             f'{type(err).__name__}: {err}') from None
        out.sec, out.nanosec = msg.header.stamp.sec, msg.header.stamp.nanosec
        out.frame_id, out.name = msg.header.frame_id, list(msg.name)
        out.position = np.asarray(msg.position, dtype=float)
        out.velocity = np.asarray(msg.velocity, dtype=float)
        out.effort = np.asarray(msg.effort, dtype=float)
        return out


def restamp(data, sec, nanosec):
    """Return a message's CDR bytes ``data`` (any stamped type) with the stamp replaced."""
    out = bytearray(data)
    _STAMP.pack_into(out, _BASE, sec, nanosec)
    return bytes(out)


def read_stamp(data):
    """Return ``(sec, nanosec)`` of a JointState's CDR bytes (rclpy's reading if not CDR LE).

    Raises
    ------
    ValueError
        As :func:`read_joint_state`.
    """
    if data[:2] == ENCAPSULATION[:2] and len(data) >= _BASE + _STAMP.size:
        return _STAMP.unpack_from(data, _BASE)
    msg = read_joint_state(data)
    return msg.sec, msg.nanosec


def new_layout():
    """Return a layout cache for :func:`read_joint_state` (one per subscription)."""
    return _Layout()
