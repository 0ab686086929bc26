# The TAU geometry, reconstructed, and the generator of urdf/tau.urdf.
#
# Paper (Table I): platform radius Rp, link lengths L1 (base side) and L2 (platform side), the
# shoulder spacing L3 on the I-column of length 3 L3. Everything else here is reconstructed:
# the column is vertical at horizontal distance `column_distance` behind the TCP, the three
# shoulders sit on it at heights +L3, 0, -L3. Every chain is
#
#     column --azimuth (actuated, about the column axis)--> yoke
#            --elevation (actuated, horizontal)--> link 1 --elbow (passive, parallel)--> link 2
#            --spherical--> platform
#
# so each arm moves in a vertical plane through the column axis. Chain 1's spherical joint is
# three revolute joints in the tree; chains 2 and 3 end at link 2 and are closed onto the
# platform by 3-D point closures (a spherical joint each). All joints are at 0 at home, where
# the TCP is at the origin with the platform frame aligned to the world.
"""Reconstructed TAU geometry and the generator of ``urdf/tau.urdf``.

Run ``python -m tau_haptics_ros.tau_design --write urdf/tau.urdf`` to regenerate the URDF from
:data:`TAU_GEOMETRY`; a test checks that the committed file matches. ``--search`` runs the
numerical search that chose the free parameters.
"""

from dataclasses import dataclass, field
from xml.sax.saxutils import escape, quoteattr
import argparse
import math

import numpy as np
import pinocchio as pin

from . import kinematics

__all__ = ['TableI', 'TauGeometry', 'TAU_GEOMETRY', 'MOCK_HARDWARE', 'ACTUATED_JOINTS',
           'home_points', 'tau_urdf', 'bounding_box', 'column_clearance', 'link_clearance',
           'search_cost', 'search']


@dataclass(frozen=True)
class TableI:
    """The paper's Table I (m)."""

    platform_radius: float = 0.055
    link1: float = 0.138
    link2: float = 0.180
    link3: float = 0.0915

    @property
    def column_length(self):
        """Length of the I-column, 3 L3 (m)."""
        return 3.0 * self.link3


@dataclass(frozen=True)
class TauGeometry:
    """Reconstructed geometry of TAU (m, rad).

    Attributes
    ----------
    table : TableI
        The paper's numbers.
    column_distance : float
        Horizontal distance from the column axis to the TCP at home (m); the column is at
        x = -column_distance.
    attach_angles : tuple of 3 float
        Angle of each chain's attachment point on the platform circle of radius Rp, in the
        platform plane, measured from +y towards +z of the plane's basis (rad).
    platform_rpy : tuple of 3 float
        Orientation of the attachment circle's plane: its basis is (y, z) of a frame rotated by
        these roll-pitch-yaw angles (rad); (0, 0, 0) puts the circle in the world y-z plane,
        facing the column.
    elbow_up : tuple of 3 int
        +1 to put chain i's elbow above the shoulder-to-attachment line, -1 below.
    """

    table: TableI = field(default_factory=TableI)
    column_distance: float = 0.2014
    attach_angles: tuple = (math.radians(-75.39), math.radians(44.86), math.radians(-141.35))
    platform_rpy: tuple = (math.radians(-118.78), math.radians(-10.28), math.radians(32.31))
    elbow_up: tuple = (1, 1, -1)
    column_halfwidth: float = 0.015

    @property
    def shoulder_heights(self):
        """Heights of the three shoulders on the column (m): +L3, 0, -L3."""
        return (self.table.link3, 0.0, -self.table.link3)


@dataclass(frozen=True)
class ChainPoints:
    """Home positions of one chain (world frame, m) and its home joint geometry (rad)."""

    shoulder: np.ndarray
    elbow: np.ndarray
    attach: np.ndarray
    azimuth: float
    elevation: float
    elbow_angle: float


def home_points(geo):
    """Solve each chain's home posture: shoulder, elbow and attachment points (m)."""
    t = geo.table
    rot = pin.rpy.rpyToMatrix(np.array(geo.platform_rpy))
    chains = []
    for angle, height, up in zip(geo.attach_angles, geo.shoulder_heights, geo.elbow_up):
        attach = t.platform_radius * (math.cos(angle) * rot[:, 1] + math.sin(angle) * rot[:, 2])
        shoulder = np.array([-geo.column_distance, 0.0, height])
        rel = attach - shoulder
        azimuth = math.atan2(rel[1], rel[0])
        rho, h = math.hypot(rel[0], rel[1]), rel[2]
        dist = math.hypot(rho, h)
        cos_a = (t.link1 ** 2 + dist ** 2 - t.link2 ** 2) / (2 * t.link1 * dist)
        if not -1.0 < cos_a < 1.0:
            raise ValueError(f'chain at height {height} m cannot reach its attachment point '
                             f'{attach} (distance {dist:.4f} m)')
        elevation = math.atan2(h, rho) + up * math.acos(cos_a)
        radial = np.array([math.cos(azimuth), math.sin(azimuth), 0.0])
        elbow = shoulder + t.link1 * (math.cos(elevation) * radial
                                      + math.sin(elevation) * np.array([0.0, 0.0, 1.0]))
        er = attach - elbow
        forearm = math.atan2(er[2], float(er @ radial))
        chains.append(ChainPoints(shoulder, elbow, attach, azimuth, elevation,
                                  forearm - elevation))
    return chains


def bounding_box(geo, chains=None):
    """Extent [x, y, z] (m) of the device at home: column, link tubes and platform disc."""
    chains = home_points(geo) if chains is None else chains
    t = geo.table
    w = geo.column_halfwidth
    pts = [np.array([-geo.column_distance + sx * w, sy * w, sz * t.column_length / 2])
           for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]
    ball = [TUBE_RADIUS * s for s in np.vstack([np.eye(3), -np.eye(3)])]
    for c in chains:
        pts += [p + b for p in (c.shoulder, c.elbow, c.attach) for b in ball]
    rot = pin.rpy.rpyToMatrix(np.array(geo.platform_rpy))
    for a in np.linspace(0, 2 * math.pi, 72, endpoint=False):
        rim = t.platform_radius * (math.cos(a) * rot[:, 1] + math.sin(a) * rot[:, 2])
        half = rot[:, 0] * PLATFORM_THICKNESS / 2
        pts += [rim + half, rim - half]
    pts = np.array(pts)
    return pts.max(axis=0) - pts.min(axis=0)


def column_clearance(geo, chains=None, skip=0.03):
    """Return the smallest gap (m) from the links to the column, their own shoulder aside.

    Each link tube (radius :data:`TUBE_RADIUS`) is sampled, leaving out the first ``skip``
    metres of link 1 (where it leaves the yoke on the column); negative means a link passes
    through the column.
    """
    chains = home_points(geo) if chains is None else chains
    best = np.inf
    half = geo.table.column_length / 2
    for c in chains:
        for (a, b), start in zip(_segments(c), (skip / geo.table.link1, 0.0)):
            for s in np.linspace(start, 1.0, 40):
                p = a + s * (b - a)
                dx = max(abs(p[0] + geo.column_distance) - geo.column_halfwidth, 0.0)
                dy = max(abs(p[1]) - geo.column_halfwidth, 0.0)
                dz = max(abs(p[2]) - half, 0.0)
                gap = math.sqrt(dx * dx + dy * dy + dz * dz) if (dx or dy or dz) else -1.0
                best = min(best, gap - TUBE_RADIUS)
    return best


def _segments(chain):
    return ((chain.shoulder, chain.elbow), (chain.elbow, chain.attach))


def link_clearance(geo, chains=None):
    """Return the smallest gap (m) between link tubes of different chains at home."""
    chains = home_points(geo) if chains is None else chains
    s = np.linspace(0.0, 1.0, 25)
    best = np.inf
    for i in range(3):
        for j in range(i + 1, 3):
            for a1, b1 in _segments(chains[i]):
                for a2, b2 in _segments(chains[j]):
                    p = a1 + np.outer(s, b1 - a1)
                    q = a2 + np.outer(s, b2 - a2)
                    d = np.linalg.norm(p[:, None] - q[None], axis=2).min()
                    best = min(best, d - 2 * TUBE_RADIUS)
    return best


# Inertial parameters (documented in the README). SI units.
ALUMINIUM_DENSITY = 2700.0        # kg/m^3
TUBE_RADIUS = 0.006               # m: links are 12 x 1.5 mm aluminium tubes
TUBE_AREA = math.pi * (TUBE_RADIUS ** 2 - 0.0045 ** 2)  # m^2
PLATFORM_THICKNESS = 0.005        # m
JOINT_HARDWARE_MASS = 0.010       # kg at each end of a link (bearings, clamps)
YOKE_MASS = 0.150                 # kg: azimuth yoke carrying the elevation motor
YOKE_INERTIA = 1.5e-4             # kg m^2 about each axis
PLATFORM_MASS = 0.160             # kg: 110 mm x 5 mm aluminium disc (0.128 kg) + tool handle
ROTOR_INERTIA = 1.42e-5           # kg m^2 at the motor (a 40 mm DC motor)
REDUCTION = 80.0                  # gear reduction, motor to joint
ACTUATED_DAMPING = 2.0e-3         # N m s / rad (motor + bearing viscous friction)
PASSIVE_DAMPING = 1.0e-4          # N m s / rad
MOTOR_FRICTION = 0.05             # N m Coulomb at the joint (realistic device preset only)
TORQUE_LIMIT = 2.0                # N m at the joint (paper, Section V)
#: the hardware plugin of the URDF's <ros2_control> system by default: ros2_control's mock
#: (the description loads without a device); a device's driver plugin replaces it
MOCK_HARDWARE = 'mock_components/GenericSystem'
#: the actuated joints, in the order of the transmissions and of the <ros2_control> system
ACTUATED_JOINTS = tuple(f'chain{k}_{role}' for k in range(1, 4)
                        for role in ('azimuth', 'elevation'))


def _fmt(values):
    return ' '.join(f'{v:.12g}' for v in values)


def _link_inertial(length):
    mass = ALUMINIUM_DENSITY * TUBE_AREA * length + 2 * JOINT_HARDWARE_MASS
    ixx = 1e-6
    iyy = mass * length ** 2 / 12.0
    return (f'    <visual>\n      <origin xyz="{length / 2:.12g} 0 0" '
            'rpy="0 1.5707963267949 0"/>\n'
            f'      <geometry><cylinder radius="{TUBE_RADIUS:g}" length="{length:.12g}"/>'
            '</geometry>\n    </visual>\n'
            f'    <inertial>\n      <origin xyz="{length / 2:.12g} 0 0" rpy="0 0 0"/>\n'
            f'      <mass value="{mass:.12g}"/>\n'
            f'      <inertia ixx="{ixx:.6g}" ixy="0" ixz="0" iyy="{iyy:.12g}" iyz="0" '
            f'izz="{iyy:.12g}"/>\n    </inertial>\n')


def _joint(name, parent, child, xyz, rpy, axis, actuated):
    effort = TORQUE_LIMIT if actuated else 0.0
    damping = ACTUATED_DAMPING if actuated else PASSIVE_DAMPING
    friction = MOTOR_FRICTION if actuated else 0.0
    return (f'  <joint name="{name}" type="revolute">\n'
            f'    <parent link="{parent}"/>\n    <child link="{child}"/>\n'
            f'    <origin xyz="{_fmt(xyz)}" rpy="{_fmt(rpy)}"/>\n'
            f'    <axis xyz="{_fmt(axis)}"/>\n'
            f'    <limit lower="-3.1" upper="3.1" effort="{effort:g}" velocity="20"/>\n'
            f'    <dynamics damping="{damping:g}" friction="{friction:g}"/>\n  </joint>\n')


def _rpy(rotation):
    return pin.rpy.matrixToRpy(rotation)


def _ry(angle):
    return pin.rpy.rpyToMatrix(np.array([0.0, angle, 0.0]))


def _ros2_control(plugin, params):
    # the ros2_control (Jazzy) system: per actuated joint an effort command limited to the
    # joint's <limit effort>, and position and velocity states (no "--" in XML comments)
    out = ['  <!-- ros2_control (Jazzy): one system; per actuated joint an effort command '
           '(N m at\n'
           '       the joint, within its <limit effort>) and position and velocity states.\n'
           '       Hardware plugin: the <plugin> below, by default mock_components/GenericSystem\n'
           "       (ros2_control's mock: the description loads without a device). For a device,\n"
           "       write a copy with its driver's plugin: python -m tau_haptics_ros.tau_design\n"
           '       with the options write PATH, hardware-plugin PKG/CLASS and, per parameter of\n'
           '       the plugin, hardware-param NAME=VALUE (README, "Running on ROS 2").\n'
           '       ros2_control takes interfaces and transmissions from this element only; this\n'
           '       package reads the reductions and rotor inertias from the <transmission>\n'
           '       elements above. -->\n',
           '  <ros2_control name="tau" type="system">\n',
           f'    <hardware>\n      <plugin>{escape(plugin)}</plugin>\n']
    out += [f'      <param name={quoteattr(name)}>{escape(value)}</param>\n'
            for name, value in params]
    out.append('    </hardware>\n')
    for j in ACTUATED_JOINTS:
        out.append(f'    <joint name="{j}">\n'
                   '      <command_interface name="effort">\n'
                   f'        <param name="min">{-TORQUE_LIMIT:g}</param>\n'
                   f'        <param name="max">{TORQUE_LIMIT:g}</param>\n'
                   '      </command_interface>\n'
                   '      <state_interface name="position"/>\n'
                   '      <state_interface name="velocity"/>\n'
                   '    </joint>\n')
    out.append('  </ros2_control>\n')
    return out


def tau_urdf(geo=None, hardware_plugin=MOCK_HARDWARE, hardware_params=()):
    """Return the URDF text of TAU for a geometry (default :data:`TAU_GEOMETRY`).

    ``hardware_plugin`` and ``hardware_params`` ((name, value) pairs) are the ``<hardware>``
    of the ``<ros2_control>`` system: by default ros2_control's mock, without parameters.
    """
    geo = TAU_GEOMETRY if geo is None else geo
    t = geo.table
    chains = home_points(geo)
    box = bounding_box(geo, chains)
    out = [
        '<?xml version="1.0"?>\n',
        '<!-- TAU 6-DOF parallel haptic device: a kinematic tree plus two loop closures.\n',
        '     GENERATED by python -m tau_haptics_ros.tau_design (option write);\n',
        '     edit tau_haptics_ros/tau_design.py, not this file. SI units (m, kg, rad).\n',
        f'     Table I: Rp={t.platform_radius} L1={t.link1} L2={t.link2} L3={t.link3}.\n',
        f'     Reconstructed: column at x=-{geo.column_distance:g}, attachment angles (deg)\n',
        f'     {_fmt(np.round(np.degrees(geo.attach_angles), 6))}, platform rpy '
        f'{_fmt(geo.platform_rpy)}, elbows {_fmt(geo.elbow_up)}.\n',
        f'     Bounding box at home (mm): {_fmt(np.round(box * 1000, 1))}. -->\n',
        '<robot name="tau">\n',
        '  <link name="base_link">\n',
        '    <!-- the I-column; fixed to the desk. The world origin is the TCP at home. -->\n',
        '    <visual>\n',
        f'      <origin xyz="{-geo.column_distance:.12g} 0 0" rpy="0 0 0"/>\n',
        f'      <geometry><box size="{2 * geo.column_halfwidth:g} {2 * geo.column_halfwidth:g} '
        f'{t.column_length:.12g}"/></geometry>\n',
        '    </visual>\n',
        '  </link>\n',
    ]
    platform_rot = np.eye(3)  # the platform frame is the world frame at home
    closures = []
    for k, c in enumerate(chains, start=1):
        p = f'chain{k}'
        r_az = pin.rpy.rpyToMatrix(np.array([0.0, 0.0, c.azimuth]))
        r_l1 = r_az @ _ry(-c.elevation)
        r_l2 = r_l1 @ _ry(-c.elbow_angle)
        out.append(f'  <link name="{p}_yoke">\n    <inertial>\n      <origin xyz="0 0 0"/>\n'
                   f'      <mass value="{YOKE_MASS:g}"/>\n'
                   f'      <inertia ixx="{YOKE_INERTIA:g}" ixy="0" ixz="0" '
                   f'iyy="{YOKE_INERTIA:g}" iyz="0" izz="{YOKE_INERTIA:g}"/>\n'
                   f'    </inertial>\n  </link>\n')
        out.append(_joint(f'{p}_azimuth', 'base_link', f'{p}_yoke', c.shoulder,
                          [0, 0, c.azimuth], [0, 0, 1], True))
        out.append(f'  <link name="{p}_link1">\n{_link_inertial(t.link1)}  </link>\n')
        out.append(_joint(f'{p}_elevation', f'{p}_yoke', f'{p}_link1', [0, 0, 0],
                          [0, -c.elevation, 0], [0, 1, 0], True))
        out.append(f'  <link name="{p}_link2">\n{_link_inertial(t.link2)}  </link>\n')
        out.append(_joint(f'{p}_elbow', f'{p}_link1', f'{p}_link2', [t.link1, 0, 0],
                          [0, -c.elbow_angle, 0], [0, 1, 0], False))
        attach_local = platform_rot.T @ c.attach
        if k == 1:
            # spherical joint as three revolute joints about the platform's x, y, z axes
            parent = f'{p}_link2'
            ball_rpy = _rpy(r_l2.T @ platform_rot)
            for n, axis in enumerate(('x', 'y', 'z')):
                child = f'{p}_ball_{axis}_link' if axis != 'z' else 'platform_ball'
                xyz = [t.link2, 0, 0] if n == 0 else [0, 0, 0]
                rpy = ball_rpy if n == 0 else [0, 0, 0]
                vec = [1 if a == axis else 0 for a in 'xyz']
                out.append(f'  <link name="{child}"/>\n')
                out.append(_joint(f'{p}_ball_{axis}', parent, child, xyz, rpy, vec, False))
                parent = child
            disc = _rpy(pin.rpy.rpyToMatrix(np.array(geo.platform_rpy)) @ _ry(math.pi / 2))
            out.append('  <link name="platform">\n    <visual>\n'
                       f'      <origin xyz="0 0 0" rpy="{_fmt(disc)}"/>\n'
                       f'      <geometry><cylinder radius="{t.platform_radius:g}" '
                       f'length="{PLATFORM_THICKNESS:g}"/>'
                       '</geometry>\n    </visual>\n    <inertial>\n'
                       '      <origin xyz="0 0 0" rpy="0 0 0"/>\n'
                       f'      <mass value="{PLATFORM_MASS:g}"/>\n'
                       f'      <inertia ixx="{PLATFORM_MASS * t.platform_radius ** 2 / 2:.6g}"'
                       f' ixy="0" ixz="0" iyy="{PLATFORM_MASS * t.platform_radius ** 2 / 4:.6g}"'
                       f' iyz="0" izz="{PLATFORM_MASS * t.platform_radius ** 2 / 4:.6g}"/>\n'
                       '    </inertial>\n  </link>\n')
            out.append('  <joint name="platform_mount" type="fixed">\n'
                       '    <parent link="platform_ball"/>\n    <child link="platform"/>\n'
                       f'    <origin xyz="{_fmt(-attach_local)}" rpy="0 0 0"/>\n  </joint>\n')
            out.append('  <link name="tcp"/>\n  <joint name="tcp_mount" type="fixed">\n'
                       '    <parent link="platform"/>\n    <child link="tcp"/>\n'
                       '    <origin xyz="0 0 0" rpy="0 0 0"/>\n  </joint>\n')
        else:
            closures.append(
                f'  <loop_closure name="{p}_ball" type="3d">\n'
                f'    <link1 link="{p}_link2" xyz="{t.link2:.12g} 0 0" rpy="0 0 0"/>\n'
                f'    <link2 link="platform" xyz="{_fmt(attach_local)}" rpy="0 0 0"/>\n'
                f'  </loop_closure>\n')
    out += closures
    for j in ACTUATED_JOINTS:
        out.append(
            f'  <transmission name="{j}_transmission">\n'
            '    <type>transmission_interface/SimpleTransmission</type>\n'
            f'    <joint name="{j}">\n'
            '      <hardwareInterface>hardware_interface/EffortJointInterface'
            '</hardwareInterface>\n    </joint>\n'
            f'    <actuator name="{j}_motor">\n'
            f'      <mechanicalReduction>{REDUCTION:g}</mechanicalReduction>\n'
            f'      <rotorInertia>{ROTOR_INERTIA:g}</rotorInertia>\n'
            '    </actuator>\n  </transmission>\n')
    out += _ros2_control(hardware_plugin, hardware_params)
    out.append('  <tool_center_point link="tcp" length_scale="'
               f'{t.platform_radius:g}"/>\n')
    out.append("  <!-- set-points accepted around the TCP's home: +-25 mm per axis, +-10 deg "
               'per\n       roll-pitch-yaw angle (where inverse kinematics and the conditioning '
               'are verified) -->\n'
               f'  <workspace half_side="{kinematics.DEFAULT_HALF_SIDE!r}" '
               f'half_angle="{kinematics.DEFAULT_HALF_ANGLE!r}"/>\n')
    out.append('</robot>\n')
    return ''.join(out)


TAU_GEOMETRY = TauGeometry()


def geometry_from_vector(x, elbow_up):
    """Build a TauGeometry from [column_distance, 3 attach angles, 3 plane rpy] (m, rad)."""
    return TauGeometry(column_distance=float(x[0]), attach_angles=tuple(map(float, x[1:4])),
                       platform_rpy=tuple(map(float, x[4:7])), elbow_up=tuple(elbow_up))


def search_cost(geo, poses, box=(0.250, 0.250, 0.300), min_gap=0.015, min_column=0.0):
    """Cost of a candidate geometry: log of the worst condition number over ``poses``.

    Plus penalties (per mm) for leaving the box, link tubes of different chains closer than
    ``min_gap`` and links closer than ``min_column`` to the column; 1e3 if it cannot be
    built, 500 + penalties if a pose is unreachable.
    """
    import os
    import tempfile
    from . import kinematics
    from .mechanism import Mechanism
    try:
        chains = home_points(geo)
    except ValueError:
        return 1e3
    size = bounding_box(geo, chains)
    penalty = 1000 * (sum(max(0.0, b - lim) for b, lim in zip(size, box))
                      + max(0.0, min_gap - link_clearance(geo, chains))
                      + max(0.0, min_column - column_clearance(geo, chains)))
    fd, path = tempfile.mkstemp(suffix='.urdf')
    try:
        with os.fdopen(fd, 'w') as f:
            f.write(tau_urdf(geo))
        mech = Mechanism.from_urdf(path)
    except ValueError:
        return 1e3
    finally:
        os.unlink(path)
    worst = kinematics.condition_number(kinematics.tcp_jacobian(mech, mech.q_home),
                                        mech.length_scale)
    for pose in poses:
        try:
            q = kinematics.inverse_kinematics(mech, pose)
        except kinematics.KinematicsError:
            return 500.0 + penalty
        worst = max(worst, kinematics.condition_number(kinematics.tcp_jacobian(mech, q),
                                                       mech.length_scale))
    return math.log(worst) + penalty


def search(samples=250, refine=3, max_evals=300, seed=0, elbows=None, report=print):
    """Random starts + Nelder-Mead over the free geometry, per elbow configuration.

    The cost is :func:`search_cost` on the 64 corner poses of the workspace grid; the best
    candidates are reported with their worst condition number on the whole 729-pose grid.
    This is how :data:`TAU_GEOMETRY` was chosen (then refined from the best candidate and
    rounded); expect minutes per elbow configuration.
    """
    import itertools
    from scipy.optimize import minimize
    from . import kinematics
    rng = np.random.default_rng(seed)
    corners = kinematics.workspace_grid(levels=2)
    full = kinematics.workspace_grid()
    results = []
    for up in ([tuple(elbows)] if elbows else itertools.product((1, -1), repeat=3)):
        def cost(x, poses=corners, up=up):
            return search_cost(geometry_from_vector(x, up), poses)
        starts = [np.concatenate([[rng.uniform(0.15, 0.23)], rng.uniform(-math.pi, math.pi, 6)])
                  for _ in range(samples)]
        starts.sort(key=cost)
        for x0 in starts[:refine]:
            res = minimize(cost, x0, method='Nelder-Mead',
                           options={'maxfev': max_evals, 'xatol': 1e-5, 'fatol': 1e-5})
            full_cost = cost(res.x, full)
            entry = {'elbow_up': list(up), 'x': res.x.tolist(), 'cost_full': full_cost,
                     'cond_worst': math.exp(full_cost) if full_cost < 100 else None}
            results.append(entry)
            report(entry)
    return sorted(results, key=lambda e: e['cost_full'])


def main(argv=None):
    """Write (or print) the TAU URDF, or search the free geometry."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--write', metavar='PATH', help='write the URDF here (default: print)')
    parser.add_argument('--search', action='store_true',
                        help='search the free geometry (minutes) and print candidates')
    parser.add_argument('--samples', type=int, default=250)
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--hardware-plugin', default=MOCK_HARDWARE, metavar='PKG/CLASS',
                        help='the <ros2_control> system\'s hardware plugin (default: %(default)s)')
    parser.add_argument('--hardware-param', action='append', default=[], metavar='NAME=VALUE',
                        help='a <param> of the hardware plugin (repeatable)')
    args = parser.parse_args(argv)
    params = [tuple(p.split('=', 1)) for p in args.hardware_param]
    if any(len(p) != 2 or not p[0] for p in params):
        parser.error(f'--hardware-param: expected NAME=VALUE, got {args.hardware_param}')
    if args.search:
        import json
        search(samples=args.samples, seed=args.seed,
               report=lambda e: print(json.dumps(e), flush=True))
        return
    text = tau_urdf(hardware_plugin=args.hardware_plugin, hardware_params=params)
    if args.write:
        with open(args.write, 'w', encoding='utf-8') as f:
            f.write(text)
    else:
        print(text, end='')


if __name__ == '__main__':
    main()
