"""Joints are addressed by name: every reader takes a joint's value from the entry of its name.

A device may list its joints in any order, and change it (a driver restarted with another
configuration). Offline, without a ROS graph: the JointState reader of the nodes, and the
bag reader the experiment's tables come from.
"""

import numpy as np
import pytest
from sensor_msgs.msg import JointState

from tau_haptics_ros.bag import TYPESTORE, record_from_bag, write_bag
from tau_haptics_ros.ros.conversions import JointStateReader

ACTUATED = ['chain1_azimuth', 'chain1_elevation', 'chain2_azimuth', 'chain2_elevation',
            'chain3_azimuth', 'chain3_elevation']


def _values(names, offset):
    """Values that tell joints apart: position, velocity and effort of each name, in order.

    Each joint's values follow from its name alone (a number made of its letters), so the values
    of the actuated joints in ACTUATED order are ``_values(ACTUATED, offset)`` whatever the
    order of the message they were read from.
    """
    code = [sum(ord(c) * 31 ** i for i, c in enumerate(n)) % 997 for n in names]
    code = np.array(code, dtype=float)
    return offset + 1e-3 * code, offset - 1e-2 * code, 0.5 + code


@pytest.fixture
def layouts(tau):
    """Three name orders of every TAU joint: as the URDF lists them, reversed, shuffled."""
    rng = np.random.default_rng(11)
    names = list(tau.joint_names)
    return [names, names[::-1], list(rng.permutation(names))]


def test_joint_state_reader_takes_each_joint_by_name_through_layout_changes(tau, layouts):
    reader = JointStateReader(ACTUATED, tau.joint_names)
    for k, names in enumerate(layouts + layouts[:1]):      # back to the first layout, too
        position, velocity, effort = _values(names, 0.1 * k)
        msg = JointState(name=names, position=position.tolist(), velocity=velocity.tolist(),
                         effort=effort.tolist())
        q, qd = reader.read(msg)
        q_ref, qd_ref, effort_ref = _values(ACTUATED, 0.1 * k)
        assert np.array_equal(q, q_ref) and np.array_equal(qd, qd_ref), names
        assert np.array_equal(reader.effort(msg), effort_ref)


def _stamp(t):
    time = TYPESTORE.types['builtin_interfaces/msg/Time']
    return time(sec=int(t), nanosec=int(round((t - int(t)) * 1e9)))


def _cdr(msg):
    return TYPESTORE.serialize_cdr(msg, msg.__msgtype__)


def test_bag_reader_takes_each_joint_by_name(tau, layouts, tmp_path):
    types = TYPESTORE.types
    header = types['std_msgs/msg/Header']
    js_type = types['sensor_msgs/msg/JointState']
    array = types['std_msgs/msg/Float64MultiArray']
    layout = types['std_msgs/msg/MultiArrayLayout']
    pose_stamped, pose = types['geometry_msgs/msg/PoseStamped'], types['geometry_msgs/msg/Pose']
    point, quat = types['geometry_msgs/msg/Point'], types['geometry_msgs/msg/Quaternion']
    messages = []
    for k in range(6):                                      # the layout changes every 2 states
        t = 1e-3 * k
        names = layouts[(k // 2) % len(layouts)]
        position, velocity, effort = _values(names, 0.1 * k)
        js = js_type(header=header(stamp=_stamp(t), frame_id=''), name=list(names),
                     position=position, velocity=velocity, effort=effort)
        command = array(layout=layout(dim=[], data_offset=0), data=np.full(6, float(k)))
        tcp = pose_stamped(header=header(stamp=_stamp(t), frame_id='world'),
                           pose=pose(position=point(x=0.0, y=0.0, z=0.0),
                                     orientation=quat(x=0.0, y=0.0, z=0.0, w=1.0)))
        stamp_ns = int(1e9 + k * 1e6)
        messages += [('/joint_states', 'sensor_msgs/msg/JointState', stamp_ns, _cdr(js)),
                     ('/effort_controller/commands', 'std_msgs/msg/Float64MultiArray',
                      stamp_ns + 1, _cdr(command)),
                     ('/tcp_pose', 'geometry_msgs/msg/PoseStamped', stamp_ns + 2, _cdr(tcp))]
    write_bag(tmp_path / 'bag', messages)
    record = record_from_bag(tmp_path / 'bag', tau)
    assert record['joint_names'] == ACTUATED and record['counts']['joint_states'] == 6
    for k in range(6):
        q_ref, qd_ref, _ = _values(ACTUATED, 0.1 * k)
        assert np.array_equal(record['q'][k], q_ref) and np.array_equal(record['qd'][k], qd_ref)
        assert record['t'][k] == pytest.approx(1e-3 * k, abs=1e-12)
        assert np.array_equal(record['tau'][k], np.full(6, float(k)))
