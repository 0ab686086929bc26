# What a viewer needs to draw the device, computed from its model at a configuration q.
#
# Link poses (world frame, m and rad) are Pinocchio's forward kinematics, oMf(q). The TF
# transforms are what robot_state_publisher computes from the URDF, joint by joint, on its
# own (not from oMf):
#
#     parent_T_child(q) = origin_j * M_j(q_j)    M = Rot(axis, q) (revolute), Trans(axis q)
#                                                (prismatic), identity (fixed)
#
# so that the product along the tree, world_T_root * ... * parent_T_child, is oMf of the child
# link; the two computations must agree (tested). The root link of a URDF without a link
# named ``world`` sits at the world origin (Pinocchio's universe), so /tf also carries an
# identity world -> root. Markers are drawn from oMf: the tree's links as segments from each
# link frame's origin to its children's, the closures' ends (and the segments from each
# closing link's origin to its end), the TCP's axes, the workspace box and the wall.
"""Link poses, TF transforms and marker geometry of a mechanism at a configuration.

:class:`DeviceView` is the visual side of a :class:`~tau_haptics_ros.mechanism.Mechanism`: it
reads the URDF tree once and, for a configuration of every joint (rad; m for prismatic
joints), gives every link's world pose (Pinocchio's forward kinematics), the
parent -> child transforms of ``/tf`` (translation in m, quaternion x, y, z, w; the frame
names are the URDF's link names, so a viewer with the URDF draws the links), and
:class:`Marker` s in the world frame: what ``tau_sim`` publishes as a
``visualization_msgs/MarkerArray`` and what :func:`draw_device` draws. This module imports
no ROS package.
"""

from dataclasses import dataclass, field
import math
import os
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin

from . import kinematics

__all__ = ['WORLD_FRAME', 'WALL_SIZE', 'UrdfJoint', 'Transform', 'Marker', 'DeviceView',
           'urdf_joints', 'draw_device']

#: The frame of every marker and the parent of the URDF's root link in /tf.
WORLD_FRAME = 'world'
#: The wall's plate as drawn at the set-point: side (m) in the set-point frame's x-y plane,
#: and thickness (m) along its z axis (the paper's push is along z).
WALL_SIZE = (0.06, 0.001)
TCP_AXIS_LENGTH = 0.03      # m
LINE_WIDTH = 0.004          # m
JOINT_DIAMETER = 0.008      # m
CLOSURE_DIAMETER = 0.011    # m
_JOINT_TYPES = ('revolute', 'continuous', 'prismatic', 'fixed')
_COLORS = {
    'links': (0.35, 0.45, 0.6, 1.0), 'actuated': (0.9, 0.45, 0.1, 1.0),
    'passive': (0.25, 0.25, 0.25, 1.0), 'closures': (0.85, 0.1, 0.1, 1.0),
    'workspace': (0.2, 0.6, 0.2, 0.8), 'wall': (0.2, 0.4, 0.9, 0.35),
    'x': (0.9, 0.1, 0.1, 1.0), 'y': (0.1, 0.7, 0.1, 1.0), 'z': (0.1, 0.2, 0.9, 1.0),
}
#: the links of each branch of the tree from the root (a chain), in turn
_BRANCH_COLORS = ((0.12, 0.47, 0.71, 1.0), (0.58, 0.4, 0.74, 1.0), (0.09, 0.65, 0.7, 1.0),
                  (0.55, 0.34, 0.29, 1.0), (0.89, 0.47, 0.76, 1.0), (0.74, 0.74, 0.13, 1.0))


@dataclass(frozen=True)
class UrdfJoint:
    """One ``<joint>`` of a URDF.

    Attributes
    ----------
    name, kind, parent, child : str
        The joint, its type (``revolute``, ``continuous``, ``prismatic``, ``fixed``) and its
        parent and child links.
    origin : pinocchio.SE3
        The child's joint frame in the parent link's frame at q = 0 (m, rad).
    axis : numpy.ndarray
        Unit axis in the joint frame.
    """

    name: str
    kind: str
    parent: str
    child: str
    origin: pin.SE3
    axis: np.ndarray

    def __post_init__(self):
        # the origin's translation (read-only) and rotation as a quaternion (x, y, z, w), once
        xyz = np.array(self.origin.translation)
        xyz.flags.writeable = False
        object.__setattr__(self, '_xyz', xyz)
        object.__setattr__(self, '_quat', tuple(pin.Quaternion(self.origin.rotation).coeffs()))

    def transform(self, q):
        """Return the parent link -> child link transform at position ``q`` (rad or m).

        Returns
        -------
        (numpy.ndarray, tuple)
            Translation (m) and quaternion (x, y, z, w): for a revolute joint the origin's
            translation and ``quat(origin) * (axis sin(q/2), cos(q/2))``, for a prismatic
            one ``origin.translation + origin.rotation @ axis q`` and the origin's rotation.
        """
        if self.kind == 'fixed':
            return self._xyz, self._quat
        if self.kind == 'prismatic':
            return self._xyz + self.origin.rotation @ (self.axis * q), self._quat
        half = 0.5 * q
        sin = math.sin(half)
        return self._xyz, _quat_mul(self._quat, (
            self.axis[0] * sin, self.axis[1] * sin, self.axis[2] * sin, math.cos(half)))


def _quat_mul(a, b):
    # Hamilton product of quaternions (x, y, z, w)
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz)


@dataclass(frozen=True)
class Transform:
    """A parent -> child frame transform of ``/tf``: translation (m), quaternion x, y, z, w.

    ``translation`` and ``quaternion`` are read-only sequences of 3 and 4 floats.
    """

    parent: str
    child: str
    translation: np.ndarray
    quaternion: np.ndarray

    def se3(self):
        """Return the transform as a pinocchio.SE3."""
        x, y, z, w = self.quaternion
        return pin.SE3(pin.Quaternion(w, x, y, z).normalized().toRotationMatrix(),
                       self.translation)


@dataclass
class Marker:
    """One marker in the world frame, with the fields of a ``visualization_msgs/Marker``.

    Attributes
    ----------
    ns : str
        Its name space (``links``, ``joints``, ``closures``, ``tcp``, ``workspace``,
        ``wall``); with ``id`` the key a viewer replaces it by.
    kind : str
        ``line_list`` (pairs of points: segments), ``sphere_list`` (points) or ``cube``.
    points : numpy.ndarray, shape (n, 3)
        The points (m, world frame); none for a cube.
    scale : tuple of float
        Line width (m) of a line list; diameters (m) of a sphere list; a cube's sides (m).
    color : tuple of float
        RGBA in [0, 1]; ``colors`` (n x 4), when given, colours each point.
    position, orientation : numpy.ndarray
        The marker's pose (m; quaternion x, y, z, w): the identity, except for a cube.
    """

    ns: str
    kind: str
    points: np.ndarray
    scale: tuple
    color: tuple
    colors: np.ndarray = None
    id: int = 0
    position: np.ndarray = field(default_factory=lambda: np.zeros(3))
    orientation: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 0.0, 1.0]))


def _floats(text, default, what):
    try:
        values = np.array([float(v) for v in (text or default).split()])
    except ValueError:
        values = np.zeros(0)
    if values.shape != (3,) or not np.all(np.isfinite(values)):
        raise ValueError(f'{what}: expected 3 numbers, got {text!r}')
    return values


def urdf_joints(text):
    """Read the tree of a URDF: its root link and its joints in file order.

    Parameters
    ----------
    text : str
        The URDF (XML).

    Returns
    -------
    (str, list of UrdfJoint)

    Raises
    ------
    ValueError
        Not a URDF with one root link, or a joint of another type than revolute,
        continuous, prismatic or fixed (the message names it).
    """
    root = ET.fromstring(text)
    if root.tag != 'robot':
        raise ValueError(f'URDF: root element is <{root.tag}>, expected <robot>')
    links = [link.get('name') for link in root.findall('link')]
    joints = []
    for element in root.findall('joint'):
        name, kind = element.get('name'), element.get('type')
        if kind not in _JOINT_TYPES:
            raise ValueError(f'URDF joint {name!r}: type {kind!r} is not drawn (expected one '
                             f'of {_JOINT_TYPES})')
        origin = element.find('origin')
        xyz = _floats(None if origin is None else origin.get('xyz'), '0 0 0',
                      f'joint {name!r} origin xyz')
        rpy = _floats(None if origin is None else origin.get('rpy'), '0 0 0',
                      f'joint {name!r} origin rpy')
        axis_el = element.find('axis')
        axis = _floats(None if axis_el is None else axis_el.get('xyz'), '1 0 0',
                       f'joint {name!r} axis')
        if kind != 'fixed':
            if np.linalg.norm(axis) == 0:
                raise ValueError(f'URDF joint {name!r}: zero axis')
            axis = axis / np.linalg.norm(axis)
        joints.append(UrdfJoint(name, kind, element.find('parent').get('link'),
                                element.find('child').get('link'),
                                pin.SE3(pin.rpy.rpyToMatrix(rpy), xyz), axis))
    roots = [link for link in links if link not in {j.child for j in joints}]
    if len(roots) != 1:
        raise ValueError(f'URDF: expected one root link, found {roots}')
    return roots[0], joints


def _box_edges(centre, half):
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    corners = centre + corners * half
    edges = [(i, j) for i in range(8) for j in range(i + 1, 8)
             if np.count_nonzero(corners[i] != corners[j]) == 1]
    return np.array([corners[k] for edge in edges for k in edge])


class DeviceView:
    """Link poses, /tf transforms and markers of a mechanism (see the module text).

    Parameters
    ----------
    mech : Mechanism
        The device.
    urdf : str, optional
        Its URDF text (default: read from ``mech.source``); :attr:`urdf` keeps it (what
        ``robot_description`` carries).

    Raises
    ------
    ValueError
        A URDF link that is not a body of the mechanism's model (another URDF's).
    """

    def __init__(self, mech, urdf=None):
        if urdf is None:
            if not os.path.isfile(mech.source):
                raise ValueError(f'DeviceView: the mechanism comes from {mech.source!r}, not a '
                                 f'URDF file; pass its URDF text')
            with open(mech.source, encoding='utf-8') as f:
                urdf = f.read()
        self.mech = mech
        self.urdf = urdf
        self.root, self.joints = urdf_joints(urdf)
        self.links = [self.root] + [j.child for j in self.joints]
        model = mech.model
        missing = [n for n in self.links if not model.existFrame(n, pin.FrameType.BODY)]
        if missing:
            raise ValueError(f'DeviceView: URDF links {missing} are not bodies of the model '
                             f'loaded from {mech.source}')
        self.frame_ids = {n: model.getFrameId(n, pin.FrameType.BODY) for n in self.links}
        # per joint: its index in q, or the transform of a fixed joint, computed once
        self._tree = [(j, mech.joint_index(j.name), None) if j.kind != 'fixed' else
                      (j, None, Transform(j.parent, j.child, *j.transform(0.0)))
                      for j in self.joints]
        self._root_tf = (None if self.root == WORLD_FRAME else
                         Transform(WORLD_FRAME, self.root, np.zeros(3),
                                   np.array([0.0, 0.0, 0.0, 1.0])))
        self._actuated = set(mech.actuated_joints)
        #: the joints on the root link, each the start of a branch (a chain), in file order
        self.branches = [j.name for j in self.joints if j.parent == self.root]

    def branch(self, link):
        """Return the index in :attr:`branches` of the branch ``link`` is on (None: the root)."""
        parent = {j.child: j for j in self.joints}
        while link in parent:
            joint = parent[link]
            if joint.parent == self.root:
                return self.branches.index(joint.name)
            link = joint.parent
        return None

    # -- configurations -------------------------------------------------------------------
    def configuration(self, names, positions, q_guess=None):
        """Return every joint's position (rad, m) from named positions (a JointState's).

        Every joint named: taken as is (what ``tau_sim`` publishes; on the realistic
        device the motors are their encoders' readings, the passive joints the truth). Only
        the actuated joints named: the passive ones from the closure solve, from
        ``q_guess`` (default home).

        Raises
        ------
        ValueError
            Neither every joint nor every actuated joint is named (the message names the
            missing ones), or the lengths disagree.
        """
        names = list(names)
        positions = np.asarray(positions, dtype=float)
        if positions.shape != (len(names),):
            raise ValueError(f'{len(names)} joint names but {positions.size} positions')
        index = {n: i for i, n in enumerate(names)}
        mech = self.mech
        if all(n in index for n in mech.joint_names):
            return positions[[index[n] for n in mech.joint_names]]
        missing = [n for n in mech.actuated_joints if n not in index]
        if missing:
            raise ValueError(f'joint positions lack the actuated joints {missing} (have '
                             f'{names})')
        q_act = positions[[index[n] for n in mech.actuated_joints]]
        return kinematics.solve_closure(mech, q_act, q_guess)

    def link_poses(self, q):
        """Return link name -> world pose (pinocchio.SE3, copies) by forward kinematics."""
        model, data = self.mech.model, self.mech.data
        pin.forwardKinematics(model, data, np.asarray(q, dtype=float))
        pin.updateFramePlacements(model, data)
        return {n: pin.SE3(data.oMf[i]) for n, i in self.frame_ids.items()}

    # -- /tf ------------------------------------------------------------------------------
    def transforms(self, q):
        """Return the /tf transforms at ``q``: world -> root, then one per URDF joint.

        Each is the parent link -> child link placement of the URDF joint at its position in
        ``q`` (file order), computed from the URDF alone, as robot_state_publisher does.
        """
        q = np.asarray(q, dtype=float)
        out = [] if self._root_tf is None else [self._root_tf]
        return out + [Transform(j.parent, j.child, *j.transform(q[i])) if fixed is None else fixed
                      for j, i, fixed in self._tree]

    # -- markers ----------------------------------------------------------------------------
    def _marker_layout(self):
        # what the markers are made of, found once at home (the tree's shape does not change
        # with q): per point, (frame id, point in that link's frame)
        mech, poses = self.mech, self.link_poses(self.mech.q_home)
        zero = np.zeros(3)
        segments = []
        base = [j.child for j in self.joints if j.parent == self.root]
        if len(base) > 1:         # the base: through its joints, along their spread
            pts = np.array([poses[n].translation for n in base])
            direction = np.linalg.svd(pts - pts.mean(axis=0))[2][0]
            order = [base[k] for k in np.argsort(pts @ direction)]
            segments += [((a, zero), (b, zero)) for a, b in zip(order[:-1], order[1:])]
        n_base = len(segments)
        segments += [((j.parent, zero), (j.child, zero)) for j in self.joints
                     if j.parent != self.root and (j.kind == 'prismatic'
                                                   or np.linalg.norm(j.origin.translation) > 0)]
        ends = [((s.link1, s.placement1.translation), (s.link2, s.placement2.translation))
                for s in mech.closures]
        segments += [((n, zero), (n, p)) for pair in ends for n, p in pair
                     if np.linalg.norm(p) > 0]
        joints, colors = [], []
        for j in self.joints:
            p = poses[j.child].translation
            if j.kind == 'fixed' or any(np.linalg.norm(p - poses[k].translation) < 1e-9
                                        for k in joints):
                continue
            joints.append(j.child)
            colors.append(_COLORS['actuated' if j.name in self._actuated else 'passive'])
        fid = self.frame_ids
        colors_of = [_COLORS['links'] if k < n_base else
                     _BRANCH_COLORS[self.branch(seg[1][0]) % len(_BRANCH_COLORS)]
                     for k, seg in enumerate(segments)]
        self._layout = {
            'links': [(fid[n], np.array(p)) for seg in segments for n, p in seg],
            'link_colors': np.repeat(np.array(colors_of).reshape(-1, 4), 2, axis=0),
            'joints': [(fid[n], zero) for n in joints],
            'closures': [(fid[n], np.array(p)) for pair in ends for n, p in pair],
            'joint_colors': np.array(colors).reshape(-1, 4),
            'box': _box_edges(mech.workspace.centre[:3], mech.workspace.half_sides),
        }
        return self._layout

    def closure_ends(self, q):
        """Return per closure the two ends' world positions (m), a (k, 2, 3) array."""
        poses = self.link_poses(q)
        return np.array([[(poses[s.link1] * s.placement1).translation,
                          (poses[s.link2] * s.placement2).translation]
                         for s in self.mech.closures]).reshape(-1, 2, 3)

    def markers(self, q, setpoint=None):
        """Return the markers of the device at ``q`` (and of the wall at ``setpoint``).

        Parameters
        ----------
        q : array_like
            Every joint's position (:meth:`configuration`).
        setpoint : array_like, optional
            The wall set-point, the TCP pose [px, py, pz, alpha, beta, gamma] (m, rad):
            drawn as a plate (:data:`WALL_SIZE`) with its axes.

        Returns
        -------
        list of Marker
            ``links`` (segments: each URDF joint's parent link origin to its child's, a
            polyline through the joints on the root link, each closing link's origin to its
            closure end; segments of zero length left out; coloured by :attr:`branches`,
            the base grey-blue), ``joints`` (the moving joints,
            actuated ones coloured apart), ``closures`` (both ends of every closure), ``tcp``
            (its x, y, z axes: red, green, blue), ``workspace`` (the box's edges around the
            TCP's home, positions only) and, with a set-point, ``wall`` and ``wall_axes``.
        """
        layout = getattr(self, '_layout', None) or self._marker_layout()
        model, data = self.mech.model, self.mech.data
        pin.forwardKinematics(model, data, np.asarray(q, dtype=float))
        pin.updateFramePlacements(model, data)
        omf = data.oMf

        def points(key):
            return np.array([omf[f].act(p) for f, p in layout[key]]).reshape(-1, 3)
        out = [
            Marker('links', 'line_list', points('links'), (LINE_WIDTH,) * 3, _COLORS['links'],
                   colors=layout['link_colors']),
            Marker('joints', 'sphere_list', points('joints'), (JOINT_DIAMETER,) * 3,
                   _COLORS['passive'], colors=layout['joint_colors']),
            Marker('closures', 'sphere_list', points('closures'), (CLOSURE_DIAMETER,) * 3,
                   _COLORS['closures']),
            _axes('tcp', omf[self.mech.tcp_frame], TCP_AXIS_LENGTH),
            Marker('workspace', 'line_list', layout['box'], (LINE_WIDTH / 4,) * 3,
                   _COLORS['workspace']),
        ]
        if setpoint is not None:
            wall = kinematics.pose_to_se3(setpoint)
            side, thickness = WALL_SIZE
            out.append(Marker('wall', 'cube', np.zeros((0, 3)), (side, side, thickness),
                              _COLORS['wall'], position=np.array(wall.translation),
                              orientation=np.array(pin.Quaternion(wall.rotation).coeffs())))
            out.append(_axes('wall_axes', wall, side / 2))
        return out


def _axes(ns, placement, length):
    tips = placement.translation + length * placement.rotation.T
    points = np.array([p for tip in tips for p in (placement.translation, tip)])
    colors = np.array([_COLORS[a] for a in 'xyz' for _ in range(2)])
    return Marker(ns, 'line_list', points, (LINE_WIDTH / 2,) * 3, _COLORS['x'], colors=colors)


def draw_device(view, path, q=None, setpoint=None, title=None, elevation=20.0,
                azimuth=-120.0):
    """Write a 3-D picture (PNG) of the device's markers at ``q`` (default home).

    The same geometry :meth:`DeviceView.markers` gives ``tau_sim``'s MarkerArray: links,
    joints (actuated ones orange), closure ends, the TCP's axes, the workspace box and, with
    ``setpoint``, the wall. Axes in mm, equal scales. ``elevation``, ``azimuth``: the view
    (deg).
    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    q = view.mech.q_home if q is None else q
    fig = plt.figure(figsize=(8, 7.6))
    ax = fig.add_subplot(projection='3d')
    everything = []
    for marker in view.markers(q, setpoint):
        pts = marker.points * 1e3
        everything.append(pts)
        if marker.kind == 'line_list':
            colors = marker.colors if marker.colors is not None else [marker.color] * len(pts)
            width = {'links': 3.0, 'workspace': 0.8}.get(marker.ns, 1.8)
            style = '--' if marker.ns == 'workspace' else '-'
            for k in range(0, len(pts) - 1, 2):
                ax.plot(*pts[k:k + 2].T, style, color=colors[k], lw=width)
        elif marker.kind == 'sphere_list':
            colors = marker.colors if marker.colors is not None else [marker.color]
            ax.scatter(*pts.T, s={'closures': 45}.get(marker.ns, 25), c=colors,
                       depthshade=False, edgecolors='k', linewidths=0.3)
        elif marker.kind == 'cube':
            wall = kinematics.pose_to_se3(setpoint)
            half = marker.scale[0] / 2
            corners = np.array([[-half, -half, 0], [half, -half, 0], [half, half, 0],
                                [-half, half, 0], [-half, -half, 0]])
            plate = (wall.rotation @ corners.T).T + wall.translation
            ax.plot(*(plate * 1e3).T, color=marker.color[:3], lw=1.5)
            everything.append(plate * 1e3)
    legend = [Line2D([], [], color=_COLORS['links'], lw=3, label='base (joints on the root)')]
    legend += [Line2D([], [], color=_BRANCH_COLORS[i % len(_BRANCH_COLORS)], lw=3,
                      label=f'chain from {name}') for i, name in enumerate(view.branches)]
    legend += [
        Line2D([], [], marker='o', ls='', color=_COLORS['actuated'], label='actuated joints'),
        Line2D([], [], marker='o', ls='', color=_COLORS['passive'], label='passive joints'),
        Line2D([], [], marker='o', ls='', color=_COLORS['closures'],
               label='loop closures (both ends)'),
        Line2D([], [], color=_COLORS['z'], label='TCP axes (x red, y green, z blue)'),
        Line2D([], [], ls='--', color=_COLORS['workspace'],
               label='workspace box (positions) around the TCP home'),
    ]
    pts = np.vstack(everything)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre, half = (lo + hi) / 2, (hi - lo).max() / 2 * 1.05
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel('x (mm)')
    ax.set_ylabel('y (mm)')
    ax.set_zlabel('z (mm)')
    ax.view_init(elev=elevation, azim=azimuth)
    tcp = view.link_poses(q)[view.mech.tcp_link].translation * 1e3
    ax.text(*(tcp + [0.0, 0.0, 8.0]), 'TCP', fontsize=8)
    fig.legend(handles=legend, fontsize=8, loc='lower center', ncol=3, frameon=False)
    ax.set_title(title or f'{os.path.basename(view.mech.source)} at home', fontsize=10)
    fig.subplots_adjust(left=0.02, right=0.95, top=0.95, bottom=0.12)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
