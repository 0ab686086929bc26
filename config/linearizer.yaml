# Parameters of the `linearizer` node:
#   ros2 run tau_haptics_ros linearizer --ros-args --params-file config/linearizer.yaml
linearizer:
  ros__parameters:
    urdf: ""                      # empty: the installed urdf/tau.urdf
    method: auto                  # auto (analytic, or fd with 6-D closures) | analytic | fd
    world_frame: world            # frame_id accepted on wall_setpoint
    # initial operating point, TCP pose [px, py, pz, alpha, beta, gamma] (m, rad); unset
    # (the default): the TCP's home, TAU's at the origin
    # operating_point: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    workspace:                    # set-points served: as wall_controller accepts them
      half_side: 0.0              # m per axis; 0: the URDF's <workspace> (TAU: 0.025)
      half_angle: 0.0             # rad per angle; 0: the URDF's (TAU: 10 deg); may only narrow it
