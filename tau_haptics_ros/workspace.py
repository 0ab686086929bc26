"""Workspace analysis of a mechanism: reachability, conditioning and size.

Everything here is computed from the loaded model (URDF + closures), so it applies to any
mechanism the package can load; :func:`model_summary` is what ``python -m tau_haptics_ros
model`` prints.
"""

import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin

from . import kinematics

__all__ = ['grid_analysis', 'visual_bounding_box', 'model_summary']


def grid_analysis(mech, poses, tol=1e-9):
    """Inverse kinematics and Jacobian conditioning over a set of TCP poses.

    Each pose is solved from home (so every solution lies on the home assembly branch).

    Parameters
    ----------
    poses : array_like, shape (n, 6)
        TCP poses [px, py, pz, alpha, beta, gamma] (m, rad).
    tol : float
        A pose counts as solved when closures and TCP pose are met to ``tol`` (m, rad).

    Returns
    -------
    dict
        ``solved`` (bool per pose), ``cond`` (condition number per pose, ``nan`` where
        unsolved), ``q`` (solutions, ``nan`` rows where unsolved).
    """
    poses = np.asarray(poses, float)
    solved = np.zeros(len(poses), dtype=bool)
    cond = np.full(len(poses), np.nan)
    qs = np.full((len(poses), mech.nv), np.nan)
    for i, pose in enumerate(poses):
        try:
            q = kinematics.inverse_kinematics(mech, pose, tol=tol)
        except kinematics.KinematicsError:
            continue
        solved[i] = True
        qs[i] = q
        cond[i] = kinematics.condition_number(kinematics.tcp_jacobian(mech, q),
                                              mech.length_scale)
    return {'solved': solved, 'cond': cond, 'q': qs}


def _geometry_corners(geometry):
    box = geometry.find('box')
    if box is not None:
        half = np.array([float(v) for v in box.get('size').split()]) / 2
    elif geometry.find('cylinder') is not None:
        # the two rims, sampled every 5 degrees (a box around a tilted disc would overstate it)
        cyl = geometry.find('cylinder')
        r, length = float(cyl.get('radius')), float(cyl.get('length'))
        a = np.linspace(0.0, 2 * np.pi, 72, endpoint=False)
        rim = np.column_stack([r * np.cos(a), r * np.sin(a), np.zeros_like(a)])
        return np.vstack([rim + [0, 0, length / 2], rim - [0, 0, length / 2]])
    elif geometry.find('sphere') is not None:
        half = np.full(3, float(geometry.find('sphere').get('radius')))
    else:
        return np.zeros((1, 3))  # meshes: only their origin is counted
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    return signs * half


def visual_bounding_box(mech, q=None, urdf_path=None):
    """Axis-aligned extent [x, y, z] (m) of the device's visual geometry at ``q`` (home).

    Boxes and spheres of the URDF's ``<visual>`` elements count with their corners,
    cylinders with points on their rims; every link frame origin counts as a point, so links
    without visuals still do.
    """
    q = mech.q_home if q is None else q
    pin.forwardKinematics(mech.model, mech.data, q)
    pin.updateFramePlacements(mech.model, mech.data)
    points = [mech.data.oMf[i].translation for i in range(len(mech.model.frames))]
    root = ET.parse(urdf_path or mech.source).getroot()
    for link in root.findall('link'):
        name = link.get('name')
        if not mech.model.existFrame(name):
            continue
        oMl = mech.data.oMf[mech.model.getFrameId(name)]
        for visual in link.findall('visual'):
            origin = visual.find('origin')
            local = pin.SE3.Identity()
            if origin is not None:
                xyz = np.array([float(v) for v in origin.get('xyz', '0 0 0').split()])
                rpy = np.array([float(v) for v in origin.get('rpy', '0 0 0').split()])
                local = pin.SE3(pin.rpy.rpyToMatrix(rpy), xyz)
            placement = oMl * local
            for corner in _geometry_corners(visual.find('geometry')):
                points.append(placement.act(corner))
    points = np.array(points)
    return points.max(axis=0) - points.min(axis=0)


def model_summary(mech, poses=None):
    """Collect the facts ``python -m tau_haptics_ros model`` reports, as a JSON-ready dict.

    Parameters
    ----------
    poses : array_like, optional
        Workspace grid (default: the mechanism's box, ``mech.workspace``, at three levels
        per axis around the TCP's home pose, 729 poses; TAU's: -25/0/+25 mm times
        -10/0/+10 deg, around a home pose within 1e-12 of the origin; a mechanism of lower
        mobility: three levels on each coordinate it sets, :func:`kinematics.workspace_poses`).
    """
    home = mech.q_home
    if poses is None:
        poses = kinematics.workspace_poses(mech)
    poses = np.asarray(poses, float)
    grid = grid_analysis(mech, poses)
    cond_home = kinematics.condition_number(kinematics.tcp_jacobian(mech, home),
                                            mech.length_scale)
    worst_i = int(np.nanargmax(grid['cond'])) if grid['solved'].any() else None
    return {
        'urdf': mech.source,
        'dof': int(mech.mobility),
        'nv': int(mech.nv),
        'actuated_joints': list(mech.actuated_joints),
        'passive_joints': list(mech.passive_joints),
        'closures': len(mech.closures),
        'closure_residual': float(
            np.abs(kinematics.closure_residual(mech, home)).max(initial=0.0)),
        'tcp_home': kinematics.tcp_pose(mech, home).tolist(),
        'torque_limits_nm': mech.torque_limits.tolist(),
        'length_scale_m': mech.length_scale,
        'cond_home': cond_home,
        'cond_worst': float(grid['cond'][worst_i]) if worst_i is not None else None,
        'cond_worst_pose': poses[worst_i].tolist() if worst_i is not None else None,
        'workspace_poses': int(len(poses)),
        'workspace': mech.workspace.describe(),
        'ik_success': float(grid['solved'].mean()),
        'bbox_mm': (visual_bounding_box(mech) * 1000.0).round(1).tolist(),
    }
