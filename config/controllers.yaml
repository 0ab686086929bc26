# ros2_control (Jazzy) controllers of the TAU device, for controller_manager's
# ros2_control_node; its robot description (the /robot_description topic, e.g. from
# robot_state_publisher) is urdf/tau.urdf, whose <ros2_control> system gives each actuated
# joint an effort command and position and velocity states:
#   ros2 run controller_manager ros2_control_node --ros-args --params-file config/controllers.yaml
#   ros2 run controller_manager spawner joint_state_broadcaster effort_controller
# joint_state_broadcaster publishes /joint_states (sensor_msgs/JointState: position and
# velocity of the six joints); effort_controller takes /effort_controller/commands
# (std_msgs/Float64MultiArray: N m at the joints, in its `joints` order). wall_controller
# subscribes the one and publishes the other, in its `joint_names` order: the lists are the
# same (test/test_ros2_control.py checks them against the URDF and config/lqr.yaml, pid.yaml).
controller_manager:
  ros__parameters:
    update_rate: 1000             # Hz: the wall controller's period of 0.001 s
    joint_state_broadcaster:
      type: joint_state_broadcaster/JointStateBroadcaster
    # deprecated after Jazzy: there, forward_command_controller/ForwardCommandController with
    # interface_name: effort (same topic, same message)
    effort_controller:
      type: effort_controllers/JointGroupEffortController

effort_controller:
  ros__parameters:
    joints: [chain1_azimuth, chain1_elevation, chain2_azimuth, chain2_elevation,
             chain3_azimuth, chain3_elevation]
