# A parallel mechanism = a kinematic tree (the URDF) + loop closures (extra URDF elements).
#
# The tree is loaded by Pinocchio's URDF parser. Each closure glues a point (3-D closure) or a
# frame (6-D closure) on one link to a point/frame on another; Pinocchio represents it as a
# RigidConstraintModel. With q in R^nv (every joint of the tree is a 1-DOF joint here) the
# closures are the equations
#
#     c(q) = 0,   c_k(q) = p_k1(q) - p_k2(q)            (3-D closure k, world frame, m)
#                 c_k(q) = [p_k1 - p_k2; log3(R_k2^T R_k1)] (6-D closure k)
#
# and the mobility of the mechanism is nv - rank(dc/dq). The actuated joints come from the
# URDF's <transmission> elements (or an explicit list) and must number exactly the mobility.
"""Load a parallel mechanism from a URDF with loop-closure elements.

The URDF describes the mechanism as a tree; extra ``<loop_closure>`` elements, which ordinary
URDF parsers ignore, close the loops::

    <loop_closure name="chain2_ball" type="3d">
      <link1 link="chain2_link2" xyz="0.18 0 0" rpy="0 0 0"/>
      <link2 link="platform" xyz="0 0.055 0" rpy="0 0 0"/>
    </loop_closure>

``type`` is ``3d`` (a point on ``link1`` coincides with a point on ``link2``: a spherical
joint) or ``6d`` (the two frames coincide: a rigid weld). ``xyz`` (m) and ``rpy`` (rad) place
the point/frame in each link's frame.

Actuated joints are the joints named by ``<transmission>`` elements, in file order, unless an
explicit list is given. A transmission's ``<actuator>`` may hold ``<mechanicalReduction>`` and
``<rotorInertia>`` (kg m^2, at the motor); the reflected inertia ``rotorInertia *
mechanicalReduction**2`` is added to the joint as Pinocchio armature. Torque limits (N m) are
the joints' URDF ``<limit effort=...>``; damping (N m s/rad) their ``<dynamics damping=...>``
and Coulomb friction (N m) their ``<dynamics friction=...>`` (Pinocchio's parser fills
``model.damping`` and ``model.friction``; the simulator uses the friction only when asked).
An optional ``<tool_center_point link=... length_scale=.../>`` names the TCP link and the length
(m) that scales angular velocities in the conditioning of the TCP Jacobian (TAU: Rp).
An optional ``<home>`` element lists ``<joint name=... position=.../>`` (rad) as the initial
guess of the home configuration; by default every joint is at 0. It may list only the
actuated joints: the closure solve finds the passive ones (Gauss-Newton, and where that fails
or leaves the joint limits, Levenberg-Marquardt from the guess with the passive revolute
joints brought back by whole turns).

An optional ``<workspace half_side="..." half_angle="..."/>`` gives the box of TCP poses the
package accepts as set-points and spans with its grids: half-sides (m, one number or one
per world axis) and half-angles (rad, one or one per roll-pitch-yaw angle) around the TCP's
home (its pose at the home configuration, :attr:`Mechanism.tcp_home`). Without it, +-25 mm
and +-10 deg (``kinematics.DEFAULT_HALF_SIDE``, ``DEFAULT_HALF_ANGLE``).
"""

from dataclasses import dataclass
import os
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin

from . import kinematics
from .errors import MechanismError

__all__ = ['MechanismError', 'ClosureSpec', 'Mechanism', 'parse_closures',
           'parse_transmissions', 'parse_reductions', 'parse_workspace']

#: Baumgarte stabilisation of the closures used in simulation (1/s^2 and 1/s).
DEFAULT_BAUMGARTE = (400.0, 40.0)


@dataclass(frozen=True)
class ClosureSpec:
    """One loop closure as declared in the URDF.

    Attributes
    ----------
    name : str
        Name of the closure.
    kind : str
        ``'3d'`` (point coincidence) or ``'6d'`` (frame coincidence).
    link1, link2 : str
        The two links the closure connects.
    placement1, placement2 : pinocchio.SE3
        Placement of the closure point/frame in each link's frame (m, rad).
    """

    name: str
    kind: str
    link1: str
    placement1: pin.SE3
    link2: str
    placement2: pin.SE3

    @property
    def size(self):
        """Return the number of scalar constraint equations of this closure."""
        return 3 if self.kind == '3d' else 6


def _floats(text, count, what):
    try:
        values = [float(v) for v in text.split()]
    except ValueError:
        values = []
    if len(values) != count:
        raise MechanismError(f'{what}: expected {count} numbers, got {text!r}')
    return np.array(values)


def _placement(element, what):
    xyz = _floats(element.get('xyz', '0 0 0'), 3, f'{what} xyz')
    rpy = _floats(element.get('rpy', '0 0 0'), 3, f'{what} rpy')
    return pin.SE3(pin.rpy.rpyToMatrix(rpy), xyz)


def parse_closures(root):
    """Read the ``<loop_closure>`` elements of a parsed URDF.

    Parameters
    ----------
    root : xml.etree.ElementTree.Element
        The ``<robot>`` element.

    Returns
    -------
    list of ClosureSpec
    """
    closures = []
    for element in root.findall('loop_closure'):
        name = element.get('name', f'closure{len(closures)}')
        kind = element.get('type', '3d').lower()
        if kind not in ('3d', '6d'):
            raise MechanismError(
                f'loop_closure {name!r}: type {kind!r} is not supported, expected "3d" or "6d"')
        sides = []
        for tag in ('link1', 'link2'):
            side = element.find(tag)
            if side is None or not side.get('link'):
                raise MechanismError(
                    f'loop_closure {name!r}: missing <{tag} link="..."/> element')
            sides.append((side.get('link'), _placement(side, f'loop_closure {name!r} {tag}')))
        closures.append(ClosureSpec(name, kind, sides[0][0], sides[0][1],
                                    sides[1][0], sides[1][1]))
    return closures


def parse_transmissions(root):
    """Read the actuated joints and their reflected rotor inertia from ``<transmission>``.

    Returns
    -------
    list of (str, float)
        Joint name and reflected rotor inertia (kg m^2) per transmission, in file order.
    """
    actuated = []
    for trans in root.findall('transmission'):
        joint = trans.find('joint')
        if joint is None or not joint.get('name'):
            raise MechanismError(
                f'transmission {trans.get("name")!r}: missing <joint name="..."/>')
        reflected = 0.0
        actuator = trans.find('actuator')
        if actuator is not None:
            reduction = actuator.findtext('mechanicalReduction')
            rotor = actuator.findtext('rotorInertia')
            if rotor is not None:
                ratio = float(reduction) if reduction is not None else 1.0
                reflected = float(rotor) * ratio ** 2
        actuated.append((joint.get('name'), reflected))
    return actuated


def parse_workspace(root, source='<urdf>'):
    """Return ``(half_sides, half_angles)`` of the URDF's ``<workspace>``, or None without one.

    Each attribute holds one number or three (m; rad); an absent attribute takes the
    default (``kinematics.DEFAULT_HALF_SIDE`` / ``DEFAULT_HALF_ANGLE``).

    Raises
    ------
    MechanismError
        A value that is not a number, not positive, or a count other than 1 or 3.
    """
    element = root.find('workspace')
    if element is None:
        return None
    out = []
    for name, default, unit in (('half_side', kinematics.DEFAULT_HALF_SIDE, 'm'),
                                ('half_angle', kinematics.DEFAULT_HALF_ANGLE, 'rad')):
        text = element.get(name)
        if text is None:
            out.append(np.full(3, default))
            continue
        try:
            values = np.array([float(v) for v in text.split()])
        except ValueError:
            values = np.array([])
        if values.size not in (1, 3) or not np.all(np.isfinite(values)) or \
                not np.all(values > 0):
            raise MechanismError(f'{source}: <workspace {name}="{text}">: expected 1 or 3 '
                                 f'positive numbers ({unit})')
        out.append(np.broadcast_to(values, 3).copy())
    return tuple(out)


def parse_reductions(root):
    """Read each transmission's ``<mechanicalReduction>`` (motor turns per joint turn).

    Returns
    -------
    dict of str to float
        Joint name to reduction, 1.0 where the transmission gives none.

    Raises
    ------
    MechanismError
        A reduction that is not a positive finite number (the message names the joint).
    """
    reductions = {}
    for trans in root.findall('transmission'):
        joint = trans.find('joint')
        name = joint.get('name') if joint is not None else None
        actuator = trans.find('actuator')
        text = actuator.findtext('mechanicalReduction') if actuator is not None else None
        if text is None:
            reductions[name] = 1.0
            continue
        try:
            value = float(text)
        except ValueError:
            value = float('nan')
        if not (np.isfinite(value) and value > 0):
            raise MechanismError(f'transmission of joint {name!r}: mechanicalReduction '
                                 f'{text.strip()!r}, expected a positive number')
        reductions[name] = value
    return reductions


def _check_one_dof(model, source):
    """Refuse a tree with a joint of more than one coordinate (naming it)."""
    for joint in model.joints[1:]:
        if joint.nq != 1 or joint.nv != 1:
            raise MechanismError(
                f'{source}: joint {model.names[joint.id]!r} has nq={joint.nq}, '
                f'nv={joint.nv}; only 1-DOF joints are supported')


class Mechanism:
    """A closed-loop mechanism: Pinocchio tree model, closure constraints, actuated joints.

    Build it with :meth:`from_urdf`. Every joint of the tree must be a revolute or prismatic
    joint (one coordinate; Pinocchio gives a continuous joint two, cos and sin, so it is
    refused), so configuration and velocity vectors both have ``nv`` entries,
    ordered as Pinocchio's joints; use :attr:`joint_names` and :meth:`joint_index` to address
    them by name.

    Attributes
    ----------
    model, data : pinocchio.Model, pinocchio.Data
        The tree.
    closures : list of ClosureSpec
        The closures as declared.
    constraint_models, constraint_datas : pinocchio.StdVec_RigidConstraintModel, ...Data
        Pinocchio RigidConstraintModel / RigidConstraintData, parallel to ``closures``.
    actuated_joints : list of str
        Actuated joint names, in command order.
    actuated_idx, passive_idx : numpy.ndarray of int
        Indices of actuated / passive joints in q and v.
    torque_limits : numpy.ndarray
        Torque limit per actuated joint (N m); ``inf`` where the URDF gives none.
    reductions : numpy.ndarray
        Transmission reduction per actuated joint (motor turns per joint turn; 1.0 where the
        URDF gives no ``<mechanicalReduction>``): an encoder on the motor resolves
        ``2 pi / (counts_per_rev * reduction)`` rad at the joint.
    friction : numpy.ndarray
        Coulomb friction level per actuated joint (N m), the URDF's
        ``<dynamics friction=...>`` (``model.friction`` holds every joint's).
    tcp_frame : int
        Pinocchio frame id of the tool centre point.
    q_home : numpy.ndarray
        Home configuration (rad), closures solved.
    tcp_home : numpy.ndarray
        The TCP's pose at home [px, py, pz, alpha, beta, gamma] (m, rad).
    workspace : kinematics.Workspace
        The box of set-points around ``tcp_home`` (the URDF's ``<workspace>``), on the
        coordinates the mechanism sets.
    task_axes : tuple of int
        Those coordinates (indices of [px, py, pz, alpha, beta, gamma]): all six with six
        motors, else as many as the mobility (:func:`~.kinematics.task_axes`).
    """

    def __init__(self, model, closures, actuated, tcp_link, source='<model>', q_guess=None,
                 reductions=None, workspace=None):
        self.source = source
        self.length_scale = 1.0
        self.model = model
        self.closures = list(closures)
        _check_one_dof(model, source)
        self.joint_names = list(model.names[1:])
        self.nv = model.nv
        if not model.existFrame(tcp_link):
            raise MechanismError(f'{source}: TCP link {tcp_link!r} is not a link of the URDF')
        self.tcp_frame = model.getFrameId(tcp_link)
        self.tcp_link = tcp_link

        self.constraint_models = []
        self._closure_frames = []
        for spec in self.closures:
            ends = []
            for link, placement in ((spec.link1, spec.placement1),
                                    (spec.link2, spec.placement2)):
                if not model.existFrame(link):
                    raise MechanismError(
                        f'{source}: loop_closure {spec.name!r} names link {link!r}, '
                        f'which is not in the URDF (links: {self._link_names()})')
                frame = model.frames[model.getFrameId(link)]
                ends.append((frame.parentJoint, frame.placement * placement))
            contact = pin.ContactType.CONTACT_3D if spec.kind == '3d' else \
                pin.ContactType.CONTACT_6D
            cmodel = pin.RigidConstraintModel(contact, model, ends[0][0], ends[0][1],
                                              ends[1][0], ends[1][1], pin.ReferenceFrame.LOCAL)
            cmodel.name = spec.name
            cmodel.setBaumgarteCorrectorParameters(
                pin.BaumgarteCorrectorParameters(*DEFAULT_BAUMGARTE))
            self.constraint_models.append(cmodel)
            self._closure_frames.append(ends)
        self.nc = sum(spec.size for spec in self.closures)

        names = [name for name, _ in actuated]
        for name in names:
            if name not in self.joint_names:
                raise MechanismError(
                    f'{source}: actuated joint {name!r} is not a joint of the URDF '
                    f'(joints: {self.joint_names})')
        if len(set(names)) != len(names):
            raise MechanismError(f'{source}: actuated joints repeat a name: {names}')
        self.actuated_joints = names
        self.actuated_idx = np.array([self.joint_index(n) for n in names], dtype=int)
        self.passive_idx = np.array(
            [i for i in range(self.nv) if i not in set(self.actuated_idx)], dtype=int)
        self.passive_joints = [self.joint_names[i] for i in self.passive_idx]
        for (name, reflected), idx in zip(actuated, self.actuated_idx):
            model.armature[idx] += reflected
        self.torque_limits = np.array(
            [model.effortLimit[i] if model.effortLimit[i] > 0 else np.inf
             for i in self.actuated_idx])
        reductions = {} if reductions is None else dict(reductions)
        self.reductions = np.array([float(reductions.get(n, 1.0)) for n in names])
        self.friction = np.array(model.friction, dtype=float)[self.actuated_idx]

        self.data = model.createData()
        # Pinocchio's own std::vector containers, not Python lists: a list is converted (its
        # models and datas copied) on every call, which doubles the cost of constraintDynamics
        models = pin.StdVec_RigidConstraintModel()
        for cmodel in self.constraint_models:
            models.append(cmodel)
        self.constraint_models = models
        self.constraint_datas = pin.StdVec_RigidConstraintData()
        for cmodel in self.constraint_models:
            self.constraint_datas.append(cmodel.createData())
        pin.initConstraintDynamics(model, self.data, self.constraint_models,
                                   self.constraint_datas)

        guess = np.zeros(self.nv) if q_guess is None else np.asarray(q_guess, float)
        try:
            self.q_home = kinematics.solve_closure(self, guess[self.actuated_idx], guess,
                                                   globalise=True)
        except kinematics.KinematicsError as err:
            raise MechanismError(f'{source}: the home configuration does not assemble from '
                                 f'<home>: {err}') from err
        self.mobility = self.nv - self.constraint_rank(self.q_home)
        if self.mobility != len(names):
            raise MechanismError(
                f'{source}: mobility is {self.mobility} (nv={self.nv} joints minus constraint '
                f'rank {self.nv - self.mobility}) but {len(names)} joints are actuated '
                f'({names}); the actuated joints must number exactly the mobility')
        # Full-rank closures: one exact KKT solve per dynamics call. Redundant closures (a 3-D
        # closure of a planar loop): Pinocchio's proximal iterations, converging to the same.
        if self.nv - self.mobility == self.nc:
            self.proximal_settings = pin.ProximalSettings(1e-12, 1e-12, 0.0, 1)
        else:
            self.proximal_settings = pin.ProximalSettings(1e-12, 1e-12, 1e-6, 50)
        jp = kinematics.closure_jacobian(self, self.q_home)[:, self.passive_idx]
        if np.linalg.matrix_rank(jp) != len(self.passive_idx):
            raise MechanismError(
                f'{source}: the actuated joints {names} do not determine the passive joints '
                f'at home (passive constraint Jacobian rank {np.linalg.matrix_rank(jp)} < '
                f'{len(self.passive_idx)})')
        self.tcp_home = kinematics.tcp_pose(self, self.q_home)
        #: the pose coordinates the mechanism sets (kinematics.task_axes): all six for six
        #: motors; fewer motors set as many, the others follow
        self.task_axes = kinematics.task_axes(self)
        try:     # without <workspace>: the Workspace's defaults
            self.workspace = kinematics.Workspace(self.tcp_home, *(workspace or ()),
                                                  axes=self.task_axes)
        except ValueError as err:
            raise MechanismError(f'{source}: <workspace>: {err}') from err
        # the closures' kinematics in C++ where they can run (built and checked now, not at a
        # control loop's first state: a millisecond)
        kinematics.native_closures(self)

    def _link_names(self):
        return sorted({f.name for f in self.model.frames if f.type == pin.FrameType.BODY})

    @classmethod
    def from_urdf(cls, path, tcp_link=None, actuated=None, gravity=True):
        """Load a mechanism from a URDF file with ``<loop_closure>`` elements.

        Parameters
        ----------
        path : str or os.PathLike
            URDF file.
        tcp_link : str, optional
            Link whose frame is the tool centre point; default: the URDF's
            ``<tool_center_point link=...>``, else ``'tcp'``.
        actuated : list of str, optional
            Actuated joint names in command order; default: the joints of the URDF's
            ``<transmission>`` elements, in file order.
        gravity : bool
            Whether gravity (-9.81 m/s^2 along world z) acts.

        Raises
        ------
        FileNotFoundError
            The file does not exist.
        MechanismError
            The description is unusable (the message says why).
        """
        path = os.fspath(path)
        if not os.path.isfile(path):
            raise FileNotFoundError(f'URDF file not found: {path!r}')
        try:
            root = ET.parse(path).getroot()
        except ET.ParseError as err:
            raise MechanismError(f'{path}: not valid XML ({err})') from err
        if root.tag != 'robot':
            raise MechanismError(f'{path}: root element is <{root.tag}>, expected <robot>')
        try:
            model = pin.buildModelFromUrdf(path)
        except (RuntimeError, ValueError) as err:
            raise MechanismError(f'{path}: Pinocchio could not load the URDF ({err})') from err
        _check_one_dof(model, path)      # before <home> is read into q by joint
        if not gravity:
            model.gravity.linear[:] = 0.0
        transmissions = parse_transmissions(root)
        if actuated is not None:
            rotor = dict(transmissions)
            transmissions = [(name, rotor.get(name, 0.0)) for name in actuated]
        if not transmissions:
            raise MechanismError(f'{path}: no actuated joints (no <transmission> elements and '
                                 f'no explicit list)')
        home = root.find('home')
        q_guess = np.zeros(model.nv)
        if home is not None:
            for joint in home.findall('joint'):
                name = joint.get('name')
                if not model.existJointName(name):
                    raise MechanismError(f'{path}: <home> names unknown joint {name!r}')
                q_guess[model.joints[model.getJointId(name)].idx_q] = float(joint.get('position'))
        tcp = root.find('tool_center_point')
        if tcp_link is None:
            tcp_link = tcp.get('link', 'tcp') if tcp is not None else 'tcp'
        length_scale = 1.0
        if tcp is not None and tcp.get('length_scale') is not None:
            length_scale = float(tcp.get('length_scale'))
        mech = cls(model, parse_closures(root), transmissions, tcp_link, source=path,
                   q_guess=q_guess, reductions=parse_reductions(root),
                   workspace=parse_workspace(root, path))
        mech.length_scale = length_scale
        return mech

    def joint_index(self, name):
        """Index of the named joint in q and v."""
        if name not in self.joint_names:
            raise KeyError(f'unknown joint {name!r}; joints are {self.joint_names}')
        return self.model.joints[self.model.getJointId(name)].idx_v

    def constraint_rank(self, q, tol=1e-9):
        """Rank of the closure Jacobian at configuration ``q``."""
        jc = kinematics.closure_jacobian(self, q)
        if jc.size == 0:
            return 0
        return int(np.linalg.matrix_rank(jc, tol=tol * max(1.0, np.abs(jc).max())))

    def full_from_actuated(self, values, fill=0.0):
        """Scatter actuated-joint values into a vector of every joint (others = ``fill``)."""
        out = np.full(self.nv, fill, dtype=float)
        out[self.actuated_idx] = values
        return out
