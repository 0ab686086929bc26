"""Bring up the stiff virtual wall: linearizer, wall_controller and (simulated) tau_sim.

    ros2 launch tau_haptics_ros wall.launch.py [controller:=lqr|pid|impedance]
        [sensing:=realistic|ideal] [sim:=true|false] [sim_mode:=lockstep|free]
        [duration:=SECONDS]

``controller``: the wall controller's design (default ``lqr``; ``impedance``: the
conventional force-rendered wall, ``config/impedance.yaml`` on either device); ``sensing``:
the device it is designed for (default ``realistic``: ``config/<controller>_realistic.yaml``;
``ideal``: ``config/<controller>.yaml``), and with the simulator the simulated device's preset;
``sim``: ``true`` (default) runs ``tau_sim`` (``config/tau_sim.yaml``, the paper's push in
lockstep), which publishes ``/clock``, and the other nodes on it (``use_sim_time``);
``false`` is the real-device variant: no tau_sim, the device's ros2_control
(``joint_state_broadcaster``, ``effort_controller``) on the same topics. ``sim_mode`` and
``duration`` override tau_sim's file: ``sim_mode:=free duration:=0`` is a device that runs
at the wall clock's rate until stopped (empty, the default: the file's, the paper's push in
lockstep for 0.6 s).

The nodes, their executables, parameter files and remappings come from
:mod:`tau_haptics_ros.ros.system`, the description the package's own orchestration
(experiment, soak, faults) starts its processes from.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from tau_haptics_ros.ros import system

SIM_CHOICES = ('true', 'false')


def launch_nodes(context):
    """Return one launch_ros Node per node of the variant the launch arguments choose."""
    controller = LaunchConfiguration('controller').perform(context)
    sensing = LaunchConfiguration('sensing').perform(context)
    sim = LaunchConfiguration('sim').perform(context) == 'true'
    sim_mode = LaunchConfiguration('sim_mode').perform(context) or None
    duration = LaunchConfiguration('duration').perform(context)
    specs = system.node_specs(controller, sensing, sim, sim_mode,
                              float(duration) if duration else None)
    return [Node(output='screen', **system.launch_arguments(spec)) for spec in specs]


def generate_launch_description():
    """Declare the launch arguments and the nodes they choose."""
    return LaunchDescription([
        DeclareLaunchArgument(
            'controller', default_value=system.CONTROLLERS[0],
            choices=list(system.CONTROLLERS),
            description="The wall controller's design: the LQR with integral action (the "
                        "paper's MIMO design), six 2-DOF PIDs (SISO) or the impedance "
                        "(force-rendered) wall, the baseline"),
        DeclareLaunchArgument(
            'sensing', default_value=system.SENSINGS[0], choices=list(system.SENSINGS),
            description='The device the controller is designed for (realistic: encoder '
                        'counts, one period of delay), and the simulated device preset'),
        DeclareLaunchArgument(
            'sim', default_value=SIM_CHOICES[0], choices=list(SIM_CHOICES),
            description='Run tau_sim (the virtual device, publishing /clock) and the other '
                        'nodes on its clock; false: a real device through ros2_control'),
        DeclareLaunchArgument(
            'sim_mode', default_value='', choices=['', *system.SIM_MODES],
            description="tau_sim's mode: lockstep (each state waits for its command) or free "
                        "(the wall clock's rate); empty: config/tau_sim.yaml's (lockstep)"),
        DeclareLaunchArgument(
            'duration', default_value='',
            description="s of simulated time tau_sim runs, 0: until stopped; empty: "
                        "config/tau_sim.yaml's (0.6 s, the paper's push)"),
        OpaqueFunction(function=launch_nodes),
    ])
