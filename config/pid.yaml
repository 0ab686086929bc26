# wall_controller with six independent 2-DOF PIDs (the paper's SISO design):
#   ros2 run tau_haptics_ros wall_controller --ros-args --params-file config/pid.yaml
# The same file sets `python -m tau_haptics_ros design --controller pid`.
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
      natural_frequency: 100.0    # rad/s, closed loop (paper)
      damping: 0.78               # closed loop (paper)
      pole_ratio: 1.1             # third closed-loop pole at -1.1 * natural_frequency
      setpoint_weight_b: 0.0      # proportional set-point weight
      setpoint_weight_c: 0.0      # derivative set-point weight
      derivative_filter_n: 20.0   # N: derivative gain limited to N Kp
      tracking_ratio: 1.0         # anti-windup tracking time Tt = ratio * sqrt(Ti Td)
