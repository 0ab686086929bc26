# wall_controller with six independent 2-DOF PIDs for the whole workspace: the paper's SISO
# design (config/pid.yaml, pole placement on each joint's own inertia at the set-point)
# with the closed loop at 250 rad/s instead of 100, so that the paper's push stays within
# Table II's orientation limit across the box, and each joint's set-point change made a
# trajectory within half its motor's headroom (reference_headroom; the set-point weights
# b = c = 1 then act on that smooth reference) so that the stiffer loop's steps do not
# saturate and wind up (README, "Anywhere in the workspace"):
#   ros2 run tau_haptics_ros wall_controller --ros-args --params-file config/pid_workspace.yaml
#   python -m tau_haptics_ros workspace --controller pid --params config/pid_workspace.yaml
wall_controller:
  ros__parameters:
    controller: pid
    urdf: ""                      # empty: the installed urdf/tau.urdf
    joint_names: [chain1_azimuth, chain1_elevation, chain2_azimuth, chain2_elevation,
                  chain3_azimuth, chain3_elevation]
    period: 0.001                 # s
    torque_limit: 2.0             # N m, every joint (paper, Section V)
    world_frame: world
    # safety (README, "Safety: bad input and faults")
    state_timeout: 0.05           # s without a trusted joint state before the safe state
    setpoint_speed: 0.2           # rad/s: a new set-point is approached this fast (fastest joint)
    workspace:                    # set-points accepted: TCP within this box around home
      half_side: 0.0              # m per axis; 0: the URDF's <workspace> (TAU: 0.025)
      half_angle: 0.0             # rad per angle; 0: the URDF's (TAU: 10 deg); may only narrow it
    pid:
      natural_frequency: 250.0    # rad/s, closed loop (the paper's 100 x 2.5)
      damping: 0.78               # closed loop (paper)
      pole_ratio: 1.1             # third closed-loop pole at -1.1 * natural_frequency
      setpoint_weight_b: 1.0      # proportional set-point weight (on the trajectory)
      setpoint_weight_c: 1.0      # derivative set-point weight (on the trajectory)
      derivative_filter_n: 20.0   # N: derivative gain limited to N Kp
      tracking_ratio: 1.0         # anti-windup tracking time Tt = ratio * sqrt(Ti Td)
      reference_headroom: 0.5     # a set-point change accelerates each joint within half
                                  # of its motor's torque headroom (0: the paper's step)
