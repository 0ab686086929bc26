# wall_controller with the centralised LQR + integral action (the paper's MIMO design):
#   ros2 run tau_haptics_ros wall_controller --ros-args --params-file config/lqr.yaml
# The same file sets `python -m tau_haptics_ros design --controller lqr`.
wall_controller:
  ros__parameters:
    controller: lqr
    urdf: ""                      # empty: the installed urdf/tau.urdf
    joint_names: [chain1_azimuth, chain1_elevation, chain2_azimuth, chain2_elevation,
                  chain3_azimuth, chain3_elevation]
    period: 0.001                 # s: control period (one command per JointState)
    torque_limit: 2.0             # N m, every joint (paper, Section V)
    world_frame: world            # frame_id accepted on wall_setpoint
    # safety (README, "Safety: bad input and faults")
    state_timeout: 0.05           # s without a trusted joint state before the safe state
    setpoint_speed: 0.2           # rad/s: a new set-point is approached this fast (fastest joint)
    workspace:                    # set-points accepted: TCP within this box around home
      half_side: 0.0              # m per axis; 0: the URDF's <workspace> (TAU: 0.025)
      half_angle: 0.0             # rad per angle; 0: the URDF's (TAU: 10 deg); may only narrow it
    # a gain schedule file (python -m tau_haptics_ros schedule --out FILE): K interpolated at
    # each new set-point at once; refused at start-up if made for another URDF or other
    # design parameters (lqr.*, period, torque_limit, joints). Empty: none (read-only)
    gain_schedule: ""
    lqr:
      # Q = diag(position I, velocity I, integral I), R = effort I on x = [q - r; qd; int(r - q)]
      position_weight: 1.0e8      # 1/rad^2
      velocity_weight: 1.0e4      # s^2/rad^2
      integral_weight: 1.0e12     # 1/(rad s)^2
      effort_weight: 1.0          # 1/(N m)^2
      setpoint_weight: 0.0        # b: 0 = the set-point step reaches q through the integrator
      discrete: true              # design at the control period (ZOH model)
