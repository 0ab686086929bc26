"""JointStates as CDR bytes (ros.cdr) against rclpy's own serializer and deserializer.

The nodes publish their per-period JointStates as bytes written by hand and read the ones
they take from the bytes: rclpy must read what we write as the message meant, and we must
read what rclpy writes as rclpy does, for any names, frame, lengths and values (NaN and
infinities included), or the loop would act on other numbers than the device sent.
"""

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

from tau_haptics_ros.ros.cdr import (JointStateWriter, new_layout, read_joint_state,
                                     read_stamp, restamp)

ALPHABET = list('abcxyz_09é/')


def _random_case(rng):
    n = int(rng.integers(0, 14))
    names = [''.join(rng.choice(ALPHABET, int(rng.integers(1, 24)))) for _ in range(n)]
    lengths = [int(rng.choice([0, n])) for _ in range(3)]
    frame = str(rng.choice(['', 'w', 'world', 'base_link_xyz']))
    arrays = []
    for k in lengths:
        a = rng.standard_normal(k) * 10.0 ** rng.integers(-300, 300, k)
        a[rng.random(k) < 0.1] = np.nan
        a[rng.random(k) < 0.05] = -np.inf
        arrays.append(a)
    stamp = (int(rng.integers(-2**31, 2**31)), int(rng.integers(0, 10**9)))
    return names, lengths, frame, arrays, stamp


def _message(names, frame, arrays, stamp):
    msg = JointState(name=names, position=arrays[0].tolist(), velocity=arrays[1].tolist(),
                     effort=arrays[2].tolist())
    msg.header.frame_id = frame
    msg.header.stamp.sec, msg.header.stamp.nanosec = stamp
    return msg


def _same(a, b):
    return np.asarray(a, dtype=float).tobytes() == np.asarray(b, dtype=float).tobytes()


def test_rclpy_reads_our_bytes_and_we_read_rclpys_as_rclpy_does():
    rng = np.random.default_rng(3)
    for _ in range(400):
        names, lengths, frame, arrays, stamp = _random_case(rng)
        writer = JointStateWriter(names, lengths, frame)
        assert writer.matches_rclpy(rng)
        ours = writer.encode(*stamp, *arrays)
        back = deserialize_message(ours, JointState)
        assert list(back.name) == names and back.header.frame_id == frame
        assert (back.header.stamp.sec, back.header.stamp.nanosec) == stamp
        assert all(_same(x, y)
                   for x, y in zip((back.position, back.velocity, back.effort), arrays))
        theirs = bytes(serialize_message(_message(names, frame, arrays, stamp)))
        layout = new_layout()
        for data in (theirs, theirs, ours, ours):    # the names kept, then read again
            got = read_joint_state(data, layout)
            assert (got.sec, got.nanosec, got.frame_id, got.name) == (*stamp, frame, names)
            assert all(_same(x, y)
                       for x, y in zip((got.position, got.velocity, got.effort), arrays))
            assert read_stamp(data) == stamp


def test_a_new_name_layout_is_read_again_not_taken_from_the_last():
    layout = new_layout()
    first = JointStateWriter(['a', 'b'], (2, 0, 0)).encode(1, 2, [1.0, 2.0])
    swapped = JointStateWriter(['b', 'a'], (2, 0, 0)).encode(1, 3, [1.0, 2.0])
    longer = JointStateWriter(['a', 'bc'], (2, 0, 0)).encode(1, 4, [1.0, 2.0])
    assert read_joint_state(first, layout).name == ['a', 'b']
    assert read_joint_state(swapped, layout).name == ['b', 'a']
    assert read_joint_state(longer, layout).name == ['a', 'bc']
    assert read_joint_state(first, layout).name == ['a', 'b']


def test_bytes_that_are_no_joint_state_are_a_value_error_with_rclpys_reason():
    good = JointStateWriter(['a'], (1, 1, 1)).encode(5, 6, [1.0], [2.0], [3.0])
    for bad in (b'', b'\x00\x01\x00\x00abc', good[:len(good) - 9], b'\x00\x01\x00\x00' +
                b'\xff' * 40):
        with pytest.raises(ValueError, match='not a sensor_msgs/JointState'):
            read_joint_state(bad, new_layout())


def test_restamp_changes_the_stamp_only():
    data = JointStateWriter(['j1', 'j2'], (0, 0, 2)).encode(0, 0, effort=[0.5, -0.25])
    msg = deserialize_message(restamp(data, 42, 999_999_999), JointState)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (42, 999_999_999)
    assert list(msg.name) == ['j1', 'j2'] and list(msg.effort) == [0.5, -0.25]


def test_a_writer_refuses_arrays_of_another_length():
    writer = JointStateWriter(['a', 'b'], (2, 2, 0))
    with pytest.raises(ValueError, match='expected 2 values'):
        writer.encode(0, 0, [1.0], [1.0, 2.0])
    with pytest.raises(ValueError, match='lengths'):
        JointStateWriter(['a'], (1, 1))


def test_the_payload_is_the_bytes_when_verified_and_the_message_when_not():
    writer = JointStateWriter(['j1', 'j2'], (2, 0, 2), 'world')
    assert writer.verified
    assert writer.payload(3, 4, [1.0, 2.0], (), [0.5, -0.5]) == \
        writer.encode(3, 4, [1.0, 2.0], (), [0.5, -0.5])
    writer.verified = False          # as a writer whose bytes rclpy did not read back
    msg = writer.payload(3, 4, np.array([1.0, 2.0]), (), np.array([0.5, -0.5]))
    assert isinstance(msg, JointState)
    assert msg == deserialize_message(writer.encode(3, 4, [1.0, 2.0], (), [0.5, -0.5]),
                                      JointState)
