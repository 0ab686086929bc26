"""The system description: which nodes run, from which executables, with which parameters.

One description of the running system, read by everything that starts it:

- ``launch/wall.launch.py`` (``ros2 launch tau_haptics_ros wall.launch.py``) turns each
  :class:`NodeSpec` into a ``launch_ros.actions.Node`` (:func:`launch_arguments`);
- the package's own orchestration (:mod:`.experiment`, :mod:`.soak`, :mod:`.faults`,
  :mod:`.bench_ros`) turns it into the command line it runs (:func:`node_command`), with
  its scenario's parameters after the description's.

So what the tests start is what the launch file starts. A variant is chosen by

``controller`` (``'lqr'`` | ``'pid'`` | ``'impedance'``)
    the wall controller's design: its parameter file ``config/<controller>.yaml``
    (``impedance``: the conventional force-rendered wall, the baseline; one file for either
    device, and the linearizer runs beside it unused, as beside the PIDs);
``sensing`` (``'realistic'`` | ``'ideal'``)
    the device the controller is designed for and, with the simulator, the simulated
    device's preset: ``realistic`` takes ``config/<controller>_realistic.yaml``;
``sim`` (bool)
    ``True``: ``tau_sim`` runs the virtual device and publishes ``/clock``, and the other
    nodes run on it (``use_sim_time: true``); ``False``: a real device (ros2_control's
    ``joint_state_broadcaster`` and ``effort_controller``) takes tau_sim's place, on the
    topics the nodes already use, so no remapping is needed.

Parameters are applied in order, later over earlier, as ``--params-file`` and ``-p`` are on
a ROS command line and the entries of a launch ``Node``'s ``parameters``: the parameter
files, then the description's parameters (:attr:`NodeSpec.parameters`), then a caller's.

This module imports no ROS client library (the launch file imports it cheaply).
"""

import os
import sys
from dataclasses import dataclass, replace

from ..resources import PACKAGE_NAME, config_path

__all__ = ['PACKAGE_NAME', 'CONTROLLERS', 'SENSINGS', 'SIM_MODES', 'NODE_NAMES', 'SIM_TIME_NODES',
           'NodeSpec', 'NODES', 'controller_file', 'node_specs', 'node_spec',
           'parameter_paths', 'parameter_argument', 'node_command', 'launch_arguments']

#: The wall controller's designs (``controller`` of :func:`node_specs`): the paper's position
#: controllers and the impedance wall (control/impedance.py, ``wall_mode: point`` only).
CONTROLLERS = ('lqr', 'pid', 'impedance')
#: The devices a design is made for (``sensing``): the first is the default.
SENSINGS = ('realistic', 'ideal')
#: Every node of the system, in the order it is started.
NODE_NAMES = ('linearizer', 'wall_controller', 'tau_sim')
#: The nodes that run on tau_sim's ``/clock`` when it runs.
SIM_TIME_NODES = ('linearizer', 'wall_controller')


@dataclass(frozen=True)
class NodeSpec:
    """One node as it is started.

    Attributes
    ----------
    name : str
        The node's name (the key of its parameter files).
    executable : str
        Its console script (setup.py's ``CONSOLE_SCRIPTS``): ``ros2 run``'s and launch's
        executable, in ``<prefix>/lib/tau_haptics_ros/``.
    module : str
        The module of that script's ``main``, for ``python -m``.
    parameter_files : tuple of str
        Parameter file names in ``config/``, in the order applied.
    parameters : tuple of (str, object)
        Parameters over the files, in order: ``(name, value)`` with a bool, int, float or
        str value.
    remappings : tuple of (str, str)
        ``(from, to)`` name remappings.
    """

    name: str
    executable: str
    module: str
    parameter_files: tuple = ()
    parameters: tuple = ()
    remappings: tuple = ()

    @property
    def parameter_dict(self):
        """Return :attr:`parameters` as a dict (a launch ``Node``'s parameter entry)."""
        return dict(self.parameters)


#: The nodes, before a variant chooses their files and parameters.
NODES = tuple(NodeSpec(name, name, f'tau_haptics_ros.ros.{name}') for name in NODE_NAMES)


def _check_choice(what, value, choices):
    """Raise ValueError unless ``value`` is one of ``choices``."""
    if value not in choices:
        raise ValueError(f'{what}: expected one of {choices}, got {value!r}')


def controller_file(controller, sensing):
    """Return the wall controller's parameter file name for a design and a device.

    Parameters
    ----------
    controller : {'lqr', 'pid', 'impedance'}
    sensing : {'realistic', 'ideal'}

    Returns
    -------
    str
        ``'<controller>.yaml'`` for the ideal device, ``'<controller>_realistic.yaml'``
        for the realistic one (as :func:`tau_haptics_ros.sim.scenario.controller_file`);
        ``'impedance.yaml'`` for either (a law designed for no device model).
    """
    _check_choice('controller', controller, CONTROLLERS)
    _check_choice('sensing', sensing, SENSINGS)
    if controller == 'impedance' or sensing == 'ideal':
        return f'{controller}.yaml'
    return f'{controller}_{sensing}.yaml'


#: tau_sim's run modes (``sim_mode`` of :func:`node_specs`).
SIM_MODES = ('lockstep', 'free')


def node_specs(controller='lqr', sensing='realistic', sim=True, sim_mode=None, duration=None):
    """Return the nodes of one variant of the system, in start order.

    Parameters
    ----------
    controller : {'lqr', 'pid', 'impedance'}
        The wall controller's design.
    sensing : {'realistic', 'ideal'}
        The device: the controller's file designed for it, and tau_sim's preset.
    sim : bool
        Run ``tau_sim`` (and the other nodes on its ``/clock``); False: a real device.
    sim_mode : {'lockstep', 'free'}, optional
        tau_sim's ``mode`` over its file's (``lockstep``: the paper's experiment);
        ``free`` runs at the wall clock's rate, a device to touch.
    duration : float, optional
        tau_sim's ``duration`` (s of simulated time; 0: forever) over its file's (0.6 s:
        the paper's push, then it stops).

    Returns
    -------
    tuple of NodeSpec
        ``linearizer``, ``wall_controller`` and, with ``sim``, ``tau_sim``.

    Raises
    ------
    ValueError
        An unknown controller or sensing, or a ``sim`` that is not a bool.
    """
    _check_choice('controller', controller, CONTROLLERS)
    _check_choice('sensing', sensing, SENSINGS)
    if not isinstance(sim, bool):
        raise ValueError(f'sim: expected a bool, got {sim!r}')
    if sim_mode is not None:
        _check_choice('sim_mode', sim_mode, SIM_MODES)
    if duration is not None and not (isinstance(duration, (int, float))
                                     and not isinstance(duration, bool) and duration >= 0):
        raise ValueError(f'duration: expected s >= 0 (0: forever), got {duration!r}')
    files = {'linearizer': ('linearizer.yaml',),
             'wall_controller': (controller_file(controller, sensing),),
             'tau_sim': ('tau_sim.yaml',)}
    specs = []
    for base in NODES:
        if base.name == 'tau_sim' and not sim:
            continue
        parameters = ()
        if base.name == 'tau_sim':
            parameters = (('sensing', sensing),)     # the device the controller is made for
            parameters += (() if sim_mode is None else (('mode', sim_mode),)) + \
                (() if duration is None else (('duration', float(duration)),))
        elif sim and base.name in SIM_TIME_NODES:
            parameters = (('use_sim_time', True),)   # tau_sim's /clock
        specs.append(replace(base, parameter_files=files[base.name], parameters=parameters))
    return tuple(specs)


def node_spec(name, controller='lqr', sensing='realistic', sim=True):
    """Return the node ``name`` of a variant (see :func:`node_specs`).

    Raises
    ------
    ValueError
        ``name`` is not a node of the variant (tau_sim without ``sim``), or a bad variant.
    """
    specs = {spec.name: spec for spec in node_specs(controller, sensing, sim)}
    if name not in specs:
        raise ValueError(f'node: expected one of {tuple(specs)} (sim={sim}), got {name!r}')
    return specs[name]


def parameter_paths(spec, prefix=None):
    """Return the absolute paths of a node's parameter files, in order.

    Resolved by :func:`tau_haptics_ros.resources.config_path` (a source checkout, the
    install prefix of this module, the ament index; or only ``prefix``, an install prefix).

    Raises
    ------
    FileNotFoundError
        A file is missing; the message names the places searched.
    """
    return [config_path(name, prefix) for name in spec.parameter_files]


def _yaml_value(value):
    """Return a parameter value as a ROS command line's ``-p`` reads it (YAML)."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return value
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(_yaml_value(v) for v in value) + ']'
    raise TypeError(f'parameter value: expected a bool, int, float, str or a list of them, '
                    f'got {type(value).__name__}')


def parameter_argument(name, value):
    """Return ``name:=value``, the argument of ``-p`` for one parameter."""
    return f'{name}:={_yaml_value(value)}'


def _is_file(item):
    """Tell whether a caller's parameter item is a parameter file (a path, or a .yaml name)."""
    return isinstance(item, os.PathLike) or str(item).endswith(('.yaml', '.yml'))


def node_command(spec, extra=(), files=None, python=None, prefix=None):
    """Return the command line that runs a node: ``python -m <module> --ros-args ...``.

    Parameters
    ----------
    spec : NodeSpec
    extra : sequence of str or os.PathLike
        The caller's parameters, after the description's: ``'name:=value'`` strings
        (``-p``) and parameter files (a path, or a name ending in ``.yaml``:
        ``--params-file``), in order.
    files : sequence of str or os.PathLike, optional
        Parameter files replacing the spec's (a caller's own controller file, say);
        default: the spec's, resolved by :func:`parameter_paths`.
    python : str, optional
        The interpreter (default ``sys.executable``).
    prefix : str or os.PathLike, optional
        Resolve the spec's files in this install prefix only.

    Returns
    -------
    list of str
        ``[python, '-m', module, '--ros-args', '--params-file', F, ..., '-p', 'n:=v', ...,
        '-r', 'from:=to', ...]``: the files, the spec's parameters, ``extra``, the
        remappings.
    """
    paths = parameter_paths(spec, prefix) if files is None else list(files)
    command = [python or sys.executable, '-m', spec.module, '--ros-args']
    for path in paths:
        command += ['--params-file', str(path)]
    for name, value in spec.parameters:
        command += ['-p', parameter_argument(name, value)]
    for item in extra:
        command += ['--params-file', str(item)] if _is_file(item) else ['-p', str(item)]
    for source, target in spec.remappings:
        command += ['-r', f'{source}:={target}']
    return command


def launch_arguments(spec, prefix=None):
    """Return the keyword arguments of the ``launch_ros.actions.Node`` that runs a node.

    ``package``, ``executable``, ``name``, ``parameters`` (the files' absolute paths, then
    a dict of the spec's parameters if it has any) and ``remappings`` (a list of pairs):
    the same node, files, parameters and remappings as :func:`node_command`'s, in the same
    order.
    """
    parameters = [str(path) for path in parameter_paths(spec, prefix)]
    if spec.parameters:
        parameters.append(spec.parameter_dict)
    return {'package': PACKAGE_NAME, 'executable': spec.executable, 'name': spec.name,
            'parameters': parameters, 'remappings': list(spec.remappings)}
