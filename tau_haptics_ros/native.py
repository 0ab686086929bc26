"""The simulator's optional C++ hot path: a Pinocchio model rebuilt in ``_physics``.

:func:`plant` hands a Pinocchio model (its joints, inertias, armature, gravity), its closures,
their proximal settings and the TCP frame to the compiled ``tau_haptics_ros._physics``
(``_physics.cpp``; built by ``python -m tau_haptics_ros.build_native``, which ``make venv``
runs), and checks the rebuilt model against the Python bindings before it is used: the
constrained accelerations at two states must agree to :data:`AGREEMENT` (relative). Whatever
the module cannot take (a joint type other than 1-DOF revolute or prismatic, a closure not
expressed LOCAL, a model that does not agree) gives None and a reason, and the simulator runs
its Python path.

:func:`law` hands out the functions of the compiled ``_laws`` (``_laws.cpp``: the PIDs' law,
the loop's state test, the encoders, the DAC, the loss detector's deviation), or None.
``TAU_HAPTICS_NATIVE=0`` in the environment uses neither module, built or not: every caller
runs its Python path, the reference the compiled paths are tested against (``make test``
runs the offline tests so as well).
"""

import importlib
import os

import numpy as np
import pinocchio as pin

#: ``TAU_HAPTICS_NATIVE=0`` in the environment: no compiled module is used, built or not;
#: everything runs its Python path (the reference the compiled paths are held to)
DISABLED = os.environ.get('TAU_HAPTICS_NATIVE', '1') == '0'


def _load(name):
    # (the compiled module, None) or (None, why not)
    if DISABLED:
        return None, 'TAU_HAPTICS_NATIVE=0 in the environment'
    try:
        return importlib.import_module(f'{__package__}.{name}'), None
    except ImportError as err:          # not built (no compiler), or built for another Python
        return None, str(err)


_physics, _IMPORT_ERROR = _load('_physics')
_laws, _LAWS_ERROR = _load('_laws')

__all__ = ['available', 'plant', 'law', 'AGREEMENT', 'ENGINES', 'DISABLED']

#: Largest relative difference of the native accelerations from Pinocchio's Python bindings
#: at the check of :func:`plant` (two builds of the same algorithm differ by rounding only).
AGREEMENT = 1e-9
#: Accepted values of a simulator's ``engine``.
ENGINES = ('auto', 'native', 'python')


def available():
    """Return (True, '') if the compiled module imports, else (False, why)."""
    if DISABLED:
        return False, 'TAU_HAPTICS_NATIVE=0 in the environment: the Python paths run'
    if _physics is None:
        return False, (f'tau_haptics_ros._physics is not built ({_IMPORT_ERROR}); run '
                       f'python -m tau_haptics_ros.build_native')
    return True, ''


def law(name):
    """Return the compiled ``_laws.<name>`` (``_laws.cpp``), or None.

    None: not built, built before it had ``name``, or ``TAU_HAPTICS_NATIVE=0``; the caller
    then runs its Python path.
    """
    return None if _laws is None else getattr(_laws, name, None)


def _joints(model):
    out = []
    for i in range(1, model.njoints):
        joint = model.joints[i]
        if joint.nq != 1 or joint.nv != 1:
            return None, f'joint {model.names[i]!r} has {joint.nq} coordinates (1-DOF only)'
        kind = joint.shortname()
        axis = np.zeros(3)
        if kind in ('JointModelRevoluteUnaligned', 'JointModelPrismaticUnaligned'):
            axis = np.array(joint.extract().axis, dtype=float)
        elif kind not in ('JointModelRX', 'JointModelRY', 'JointModelRZ', 'JointModelPX',
                          'JointModelPY', 'JointModelPZ'):
            return None, f'joint {model.names[i]!r} is a {kind} (1-DOF revolute or prismatic only)'
        inertia = model.inertias[i]
        out.append((int(model.parents[i]), kind, axis, model.jointPlacements[i].homogeneous,
                    float(inertia.mass), np.array(inertia.lever), np.array(inertia.inertia)))
    return out, ''


def _closures(constraint_models):
    out = []
    for cmodel in constraint_models:
        if cmodel.reference_frame != pin.ReferenceFrame.LOCAL:
            return None, f'closure {cmodel.name!r} is not expressed LOCAL'
        size = 6 if cmodel.type == pin.ContactType.CONTACT_6D else 3
        gains = cmodel.m_baumgarte_parameters
        out.append((size, int(cmodel.joint1_id), cmodel.joint1_placement.homogeneous,
                    int(cmodel.joint2_id), cmodel.joint2_placement.homogeneous,
                    float(gains.Kp), float(gains.Kd)))
    return out, ''


def plant(model, data, constraint_models, constraint_datas, prox, tcp_frame, q_check):
    """Return (a ``_physics.Plant`` of ``model``, '') or (None, why it is not used).

    Parameters
    ----------
    model, data, constraint_models, constraint_datas, prox
        The Pinocchio model the simulator integrates (armature included), its data, closures
        and proximal settings (Python bindings).
    tcp_frame : int
        The TCP frame's index in ``model``.
    q_check : array_like
        A configuration (nv, rad or m) where the two builds are compared (home).
    """
    ok, why = available()
    if not ok:
        return None, why
    joints, why = _joints(model)
    if joints is None:
        return None, why
    closures, why = _closures(constraint_models)
    if closures is None:
        return None, why
    frame = model.frames[tcp_frame]
    built = _physics.Plant(joints, np.array(model.gravity.linear), np.array(model.armature),
                           -np.array(model.damping, dtype=float), int(frame.parentJoint),
                           frame.placement.homogeneous, closures,
                           (prox.absolute_accuracy, prox.relative_accuracy, prox.mu,
                            prox.max_iter))
    rng = np.random.default_rng(0)
    q = np.asarray(q_check, dtype=float)
    for v, tau in ((np.zeros(model.nv), np.zeros(model.nv)),
                   (rng.uniform(-1, 1, model.nv), rng.uniform(-1, 1, model.nv))):
        reference = pin.constraintDynamics(model, data, q, v, tau, constraint_models,
                                           constraint_datas, prox)
        ours = built.dynamics(q, v, tau)
        scale = max(1.0, float(np.abs(reference).max()))
        if not float(np.abs(ours - reference).max()) <= AGREEMENT * scale:
            return None, (f'the native model disagrees with Pinocchio by '
                          f'{float(np.abs(ours - reference).max()):.3g} rad/s^2 (allowed '
                          f'{AGREEMENT * scale:.3g})')
    return built, ''
