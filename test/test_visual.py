"""Seeing the device: link poses, /tf, markers, bags a viewer draws, the picture, tau_sim's topics.

The /tf transforms are computed from the URDF joint by joint (as robot_state_publisher does)
and the link poses by Pinocchio's forward kinematics: the chain of the first must give the
second. Bags get /tf and /robot_description from the recorded joint states.
"""

import json

import numpy as np
import pinocchio as pin
import pytest

from tau_haptics_ros import kinematics
from tau_haptics_ros.bag import (TYPESTORE, bag_summary, read_messages, visual_messages,
                                 write_bag)
from tau_haptics_ros.visual import WALL_SIZE, WORLD_FRAME, DeviceView, Transform, urdf_joints

#: poses of the TCP (m, rad) inside TAU's workspace box, around its home
POSES = [np.zeros(6), np.array([0.02, -0.015, 0.01, 0.1, -0.12, 0.15]),
         np.array([-0.025, 0.025, -0.02, -0.17, 0.05, -0.1])]


@pytest.fixture(scope='module')
def view(tau):
    return DeviceView(tau)


def chain(transforms):
    """Compose /tf transforms from the world down: frame name -> world placement."""
    world = {WORLD_FRAME: pin.SE3.Identity()}
    pending = list(transforms)
    while pending:
        ready = [t for t in pending if t.parent in world]
        assert ready, f'transforms not connected to {WORLD_FRAME}: {pending}'
        for t in ready:
            world[t.child] = world[t.parent] * t.se3()
            pending.remove(t)
    return world


def closed(tau, pose):
    return kinematics.inverse_kinematics(tau, tau.tcp_home + pose)


def test_the_tf_chain_is_pinocchios_forward_kinematics(tau, view):
    """Two computations agree to 1e-12: URDF joint transforms composed, and oMf."""
    rng = np.random.default_rng(3)
    configurations = [closed(tau, p) for p in POSES] + [rng.uniform(-3, 3, tau.nv)]
    for q in configurations:
        transforms = view.transforms(q)
        # one transform per URDF joint and world -> root, every child named once
        children = [t.child for t in transforms]
        assert sorted(children) == sorted(view.links) and len(set(children)) == len(children)
        assert transforms[0].parent == WORLD_FRAME and transforms[0].child == 'base_link'
        for t in transforms:
            assert np.linalg.norm(t.quaternion) == pytest.approx(1.0, abs=1e-14)
        world = chain(transforms)
        poses = view.link_poses(q)
        assert set(poses) == set(view.links)
        for name, pose in poses.items():
            diff = np.abs(world[name].homogeneous - pose.homogeneous).max()
            assert diff < 1e-12, (name, diff)
    # the TCP link is where kinematics says the TCP is
    q = configurations[1]
    assert np.allclose(kinematics.se3_to_pose(chain(view.transforms(q))['tcp']),
                       kinematics.tcp_pose(tau, q), atol=1e-12)


@pytest.mark.parametrize('name', ['fivebar', 'fourbar6d'])
def test_other_mechanisms_too(name):
    """A root link named world gets no world -> root; a 6-D closure's ends meet too."""
    from conftest import TEST_DIR
    from tau_haptics_ros.mechanism import Mechanism
    mech = Mechanism.from_urdf(TEST_DIR / 'urdf' / f'{name}.urdf')
    view = DeviceView(mech)
    q = mech.q_home
    transforms = view.transforms(q)
    assert any(t.child == view.root for t in transforms) == (view.root != WORLD_FRAME)
    world = chain(transforms)
    for link, pose in view.link_poses(q).items():
        assert np.abs(world[link].homogeneous - pose.homogeneous).max() < 1e-12
    ends = view.closure_ends(q)
    assert len(ends) == len(mech.closures) and np.abs(ends[:, 0] - ends[:, 1]).max() < 1e-10


def test_the_urdf_tree_is_read_as_written(view):
    root, joints = urdf_joints(view.urdf)
    assert root == 'base_link'
    names = [j.name for j in joints]
    assert names[:3] == ['chain1_azimuth', 'chain1_elevation', 'chain1_elbow']
    assert {j.kind for j in joints} == {'revolute', 'fixed'}
    assert view.branches == ['chain1_azimuth', 'chain2_azimuth', 'chain3_azimuth']
    with pytest.raises(ValueError, match="type 'floating'"):
        urdf_joints('<robot name="r"><link name="a"/><link name="b"/><joint name="j" '
                    'type="floating"><parent link="a"/><child link="b"/></joint></robot>')


def test_closure_ends_meet_at_a_closed_configuration(tau, view):
    for pose in POSES:
        ends = view.closure_ends(closed(tau, pose))
        assert ends.shape == (2, 2, 3)
        gap = np.linalg.norm(ends[:, 0] - ends[:, 1], axis=1).max()
        assert gap < 1e-10, gap
    # apart where a loop is open (the check can fail), by the closure residual c(q)
    q = tau.q_home.copy()
    q[tau.joint_index('chain2_elbow')] += 0.1
    ends = view.closure_ends(q)
    assert np.linalg.norm(ends[0, 0] - ends[0, 1]) > 1e-3
    assert np.allclose((ends[:, 0] - ends[:, 1]).ravel(), kinematics.closure_residual(tau, q),
                       atol=1e-15, rtol=0)


def test_markers_are_the_device_in_the_world_frame_with_the_wall(tau, view):
    setpoint = tau.tcp_home + POSES[1]
    q = closed(tau, POSES[1])
    markers = {m.ns: m for m in view.markers(q, setpoint)}
    assert list(markers) == ['links', 'joints', 'closures', 'tcp', 'workspace', 'wall',
                             'wall_axes']
    poses = view.link_poses(q)
    origins = np.array([p.translation for p in poses.values()])
    links = markers['links']
    assert links.kind == 'line_list' and len(links.points) % 2 == 0
    assert links.colors.shape == (len(links.points), 4)
    # every segment starts at a link origin; all but the closure spokes end at one
    starts, stops = links.points[0::2], links.points[1::2]
    assert all(np.min(np.linalg.norm(origins - p, axis=1)) < 1e-12 for p in starts)
    ends = view.closure_ends(q).reshape(-1, 3)
    for p in stops:
        assert min(np.min(np.linalg.norm(origins - p, axis=1)),
                   np.min(np.linalg.norm(ends - p, axis=1))) < 1e-12
    assert np.all(np.linalg.norm(stops - starts, axis=1) > 1e-9)
    # 3 shoulders (azimuth and elevation share a point), 3 elbows, chain 1's ball
    assert len(markers['joints'].points) == 7
    assert np.allclose(markers['closures'].points, ends, atol=0)
    # the TCP's axes start at the TCP, along its rotation's columns, 30 mm long
    tcp = kinematics.pose_to_se3(kinematics.tcp_pose(tau, q))
    axes = markers['tcp'].points
    assert np.allclose(axes[0::2], tcp.translation, atol=1e-12)
    assert np.allclose((axes[1::2] - axes[0::2]).T / 0.03, tcp.rotation, atol=1e-12)
    # the workspace box: 12 edges around the TCP's home, the URDF's half-sides
    box = markers['workspace'].points
    assert box.shape == (24, 3)
    assert np.allclose(box.min(axis=0), tau.tcp_home[:3] - 0.025, atol=1e-15)
    assert np.allclose(box.max(axis=0), tau.tcp_home[:3] + 0.025, atol=1e-15)
    # the wall: a plate at the set-point, its normal the set-point frame's z
    wall = markers['wall']
    assert wall.kind == 'cube' and wall.scale == (WALL_SIZE[0], WALL_SIZE[0], WALL_SIZE[1])
    assert np.allclose(wall.position, setpoint[:3], atol=1e-15)
    x, y, z, w = wall.orientation
    rot = pin.Quaternion(w, x, y, z).toRotationMatrix()
    assert np.allclose(rot, pin.rpy.rpyToMatrix(setpoint[3:]), atol=1e-12)
    # the set-point is held: the TCP is on the wall
    assert np.allclose(markers['wall_axes'].points[0], axes[0], atol=1e-10)
    # no set-point, no wall; the device moves with q
    home = {m.ns: m for m in view.markers(tau.q_home)}
    assert 'wall' not in home
    assert not np.allclose(home['links'].points, links.points)
    assert np.array_equal(home['workspace'].points, box)


def test_a_configuration_from_the_actuated_joints_alone(tau, view):
    q = closed(tau, POSES[2])
    full = view.configuration(tau.joint_names[::-1], q[::-1])
    assert np.array_equal(full, q)
    names = list(tau.actuated_joints)
    solved = view.configuration(names, q[tau.actuated_idx])
    assert np.allclose(solved, q, atol=1e-9)
    with pytest.raises(ValueError, match="lack the actuated joints \\['chain3_elevation'\\]"):
        view.configuration(names[:-1], q[tau.actuated_idx][:-1])


def _joint_state(names, q, t):
    types = TYPESTORE.types
    sec = int(t)
    msg = types['sensor_msgs/msg/JointState'](
        header=types['std_msgs/msg/Header'](
            stamp=types['builtin_interfaces/msg/Time'](
                sec=sec, nanosec=int(round((t - sec) * 1e9))), frame_id=''),
        name=list(names), position=np.asarray(q, float), velocity=np.zeros(len(q)),
        effort=np.zeros(len(q)))
    return bytes(TYPESTORE.serialize_cdr(msg, 'sensor_msgs/msg/JointState'))


def _string(text):
    msg = TYPESTORE.types['std_msgs/msg/String'](data=text)
    return bytes(TYPESTORE.serialize_cdr(msg, 'std_msgs/msg/String'))


def _recording(tau, states=30, restart_at=None):
    # 1 kHz joint states of every joint along a path through two workspace poses
    out, log = [], 1_700_000_000_000_000_000
    for k in range(states):
        s = k / (states - 1)
        q = closed(tau, (1 - s) * POSES[0] + s * POSES[1])
        t = (k if restart_at is None or k < restart_at else k - restart_at) * 1e-3
        out.append(('/joint_states', 'sensor_msgs/msg/JointState', log + k * 1_000_000,
                    _joint_state(tau.joint_names, q, t)))
    out.append(('/tau_sim/status', 'std_msgs/msg/String', log - 5, _string('{}')))
    return out


def test_a_bag_gets_tf_and_the_robot_description(tau, view, tmp_path):
    recording = _recording(tau)
    added = visual_messages(recording, tau, period=0.0)
    assert [m[0] for m in added] == ['/robot_description'] + ['/tf'] * 30
    # the URDF, once, at the recording's first timestamp
    assert added[0][2] == min(m[2] for m in recording)
    path = write_bag(tmp_path / 'bag', recording + added)
    summary = bag_summary(path)
    assert summary['/tf'] == ('tf2_msgs/msg/TFMessage', 30)
    assert summary['/robot_description'] == ('std_msgs/msg/String', 1)
    states, tfs = {}, []
    for topic, stamp, msg in read_messages(path):
        if topic == '/robot_description':
            assert msg.data == view.urdf
            with open(tau.source, encoding='utf-8') as f:
                assert msg.data == f.read()
        elif topic == '/joint_states':
            states[(msg.header.stamp.sec, msg.header.stamp.nanosec)] = (stamp, msg)
        elif topic == '/tf':
            tfs.append((stamp, msg))
    # each /tf is its joint state's: the same stamps, and the links where Pinocchio puts them
    for stamp, msg in tfs:
        key = (msg.transforms[0].header.stamp.sec, msg.transforms[0].header.stamp.nanosec)
        state_stamp, state = states[key]
        assert stamp == state_stamp
        poses = view.link_poses(view.configuration(state.name, state.position))
        transforms = []
        for t in msg.transforms:
            assert (t.header.stamp.sec, t.header.stamp.nanosec) == key
            tr, ro = t.transform.translation, t.transform.rotation
            transforms.append(Transform(t.header.frame_id, t.child_frame_id,
                                        np.array([tr.x, tr.y, tr.z]),
                                        np.array([ro.x, ro.y, ro.z, ro.w])))
        world = chain(transforms)
        assert set(world) - {WORLD_FRAME} == set(poses)
        for name, pose in poses.items():
            assert np.abs(world[name].homogeneous - pose.homogeneous).max() < 1e-12


def test_tf_is_decimated_by_device_time_and_the_urdf_read_from_the_recording(tau, view):
    recording = _recording(tau, states=30, restart_at=25)
    recording.append(('/robot_description', 'std_msgs/msg/String', recording[0][2] + 1,
                      _string(view.urdf)))
    added = visual_messages(recording)          # the mechanism from the recorded URDF
    assert [m[0] for m in added] == ['/tf'] * 4  # the recording's own description is kept
    stamps = [TYPESTORE.deserialize_cdr(m[3], 'tf2_msgs/msg/TFMessage').transforms[0]
              .header.stamp.nanosec for m in added]
    # every 10 ms of device time: 0, 10, 20 ms; the device restarted at 25: 0 again
    assert stamps == [0, 10_000_000, 20_000_000, 0]
    reference = visual_messages(recording, tau)
    assert [m[3] for m in reference] == [m[3] for m in added]
    with pytest.raises(ValueError, match='no /robot_description'):
        visual_messages(recording[:-1])
    with pytest.raises(ValueError, match='period'):
        visual_messages(recording, tau, period=-1.0)


def test_markers_become_a_marker_array_converted_once(tau, view):
    from visualization_msgs.msg import Marker
    from tau_haptics_ros.ros.conversions import MarkerArrayBuffer, markers_to_msg
    q = closed(tau, POSES[1])
    markers = view.markers(q, tau.tcp_home)
    msg = markers_to_msg(markers)
    assert [m.ns for m in msg.markers] == [m.ns for m in markers]
    assert {m.header.frame_id for m in msg.markers} == {'world'}
    assert [m.type for m in msg.markers] == [Marker.LINE_LIST, Marker.SPHERE_LIST,
                                             Marker.SPHERE_LIST, Marker.LINE_LIST,
                                             Marker.LINE_LIST, Marker.CUBE, Marker.LINE_LIST]
    links = msg.markers[0]
    assert len(links.points) == len(links.colors) == len(markers[0].points)
    assert links.points[3].x == markers[0].points[3, 0]
    buffer = MarkerArrayBuffer()
    first = buffer.update(view.markers(tau.q_home))
    box = first.markers[4].points
    second = buffer.update(view.markers(q))
    assert second is first and second.markers[4].points is box   # the box: not converted
    assert second.markers[0].points[3].x == markers[0].points[3, 0]
    third = buffer.update(markers)                                # the wall: built again
    assert [m.ns for m in third.markers][-2:] == ['wall', 'wall_axes']


def test_the_draw_command_writes_a_png(tmp_path):
    from tau_haptics_ros.cli import main
    path = tmp_path / 'tau.png'
    assert main(['draw', '--out', str(path)]) == 0
    data = path.read_bytes()
    assert data[:8] == b'\x89PNG\r\n\x1a\n' and len(data) > 20_000


@pytest.mark.ros
def test_tau_sim_publishes_the_urdf_latched_and_markers_in_the_world(tau, ros_node, tmp_path):
    """robot_description reaches a late subscriber; markers follow the device and the wall."""
    import rclpy.executors
    from geometry_msgs.msg import PoseStamped
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray, String
    from visualization_msgs.msg import MarkerArray

    from rosutil import node_process
    from tau_haptics_ros.ros.conversions import array_to_pose_msg
    from tau_haptics_ros.ros.experiment import spin_until
    from tau_haptics_ros.ros.qos import LATCHED, RECORD_LATCHED

    log = tmp_path / 'sim.log'
    got = {'description': [], 'markers': [], 'status': None}
    executor = rclpy.executors.SingleThreadedExecutor(context=ros_node.context)
    executor.add_node(ros_node)
    # free running for 0.3 s of simulated time, without a controller: it starts once it
    # sees a joint_states subscriber and a commands publisher, which this test makes only
    # when the markers reach it (the wall, drawn before the start)
    with node_process('tau_haptics_ros.ros.tau_sim', '-p', 'mode:=free', '-p',
                      'sensing:=ideal', '-p', 'duration:=0.3', log_path=log):
        ros_node.create_subscription(
            String, 'tau_sim/status', lambda m: got.update(status=json.loads(m.data)),
            LATCHED)
        ros_node.create_subscription(MarkerArray, 'tau_sim/markers', got['markers'].append,
                                     RECORD_LATCHED)
        wall_pub = ros_node.create_publisher(PoseStamped, 'wall_setpoint', LATCHED)
        setpoint = tau.tcp_home + POSES[1]
        wall = PoseStamped(pose=array_to_pose_msg(setpoint))
        wall.header.frame_id = 'world'

        def with_wall():
            if wall_pub.get_subscription_count():
                wall_pub.publish(wall)
            return any(len(a.markers) == 7 for a in got['markers'])
        assert spin_until(executor, with_wall, 30.0, step=0.05), log.read_text()
        # a set-point in another frame is not drawn (the markers are in the world frame)
        elsewhere = PoseStamped(pose=array_to_pose_msg(tau.tcp_home))
        elsewhere.header.frame_id = 'map'
        wall_pub.publish(elsewhere)
        assert spin_until(executor, lambda: "frame 'map' not drawn" in log.read_text(), 10.0)
        ros_node.create_subscription(JointState, 'joint_states', lambda m: None, 10)
        ros_node.create_publisher(Float64MultiArray, 'effort_controller/commands', 10)

        def done():
            return bool(got['status'] and got['status']['done'])
        assert spin_until(executor, done, 30.0), (got['status'], log.read_text())
        # a subscriber that comes after the start still gets the URDF (transient local)
        ros_node.create_subscription(String, 'robot_description', got['description'].append,
                                     LATCHED)
        assert spin_until(executor, lambda: got['description'], 10.0)
        spin_until(executor, lambda: False, 0.3)
    with open(tau.source, encoding='utf-8') as f:
        assert got['description'][0].data == f.read()
    arrays = got['markers']
    assert all(m.header.frame_id == 'world' for a in arrays for m in a.markers)
    walled = [a for a in arrays if len(a.markers) == 7]
    for array in walled:          # the world frame's wall throughout, never the 'map' one
        cube = array.markers[5]
        assert cube.ns == 'wall'
        assert np.allclose([cube.pose.position.x, cube.pose.position.y, cube.pose.position.z],
                           setpoint[:3], atol=1e-12)
    # every 1/30 s of simulated time while running (0.3 s: states 0, 33, ..., 297), stamped
    # with it; the device falls without a controller, so the links move
    stamps = sorted({a.markers[0].header.stamp.nanosec for a in arrays
                     if a.markers[0].header.stamp.sec == 0})
    assert set(range(0, 300_000_000, 33_000_000)) <= set(stamps), stamps
    first = [(p.x, p.y, p.z) for p in arrays[0].markers[0].points]
    last = [(p.x, p.y, p.z) for p in arrays[-1].markers[0].points]
    assert np.abs(np.array(first) - np.array(last)).max() > 1e-5
