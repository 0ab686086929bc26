# wall_controller with the LQR for the realistic device anywhere in the workspace (issue 13):
# config/lqr_realistic.yaml's design (one period of delay, the steady-state Kalman filter on
# the encoder counts, the constant-disturbance estimate) with the TCP's deviation weighed
# beside the joints' (lqr.tcp_weight: at the box's corners the mechanism turns the TCP
# several times more per joint radian than at home, and the joint-space weights alone let
# the paper's push turn it by up to 3.75 mrad), and a reference trajectory (h = 0.5) so that
# set-point steps do not drive the stiffer loop into the torque limit (README, "Anywhere in
# the workspace"):
#   ros2 run tau_haptics_ros wall_controller --ros-args --params-file \
#       config/lqr_realistic_workspace.yaml
#   python -m tau_haptics_ros workspace --sensing realistic --controller lqr \
#       --params config/lqr_realistic_workspace.yaml
wall_controller:
  ros__parameters:
    controller: lqr
    urdf: ""                      # empty: the installed urdf/tau.urdf
    joint_names: [chain1_azimuth, chain1_elevation, chain2_azimuth, chain2_elevation,
                  chain3_azimuth, chain3_elevation]
    period: 0.001                 # s: control period (one command per JointState)
    torque_limit: 2.0             # N m, every joint (paper, Section V)
    world_frame: world            # frame_id accepted on wall_setpoint
    delay_samples: 1              # control periods from a measurement to its torque acting
    encoder_resolution: 1.9174759848570515e-05  # rad at the joint: 2 pi / (4096 * 80)
    integral_in_counts: true      # the integral rests within half a count of the set-point:
                                  # between two counts the loop stops still (README)
    # safety (README, "Safety: bad input and faults")
    state_timeout: 0.05           # s without a trusted joint state before the safe state
    setpoint_speed: 0.2           # rad/s: a new set-point is approached this fast (fastest joint)
    workspace:                    # set-points accepted: TCP within this box around home
      half_side: 0.0              # m per axis; 0: the URDF's <workspace> (TAU: 0.025)
      half_angle: 0.0             # rad per angle; 0: the URDF's (TAU: 10 deg); may only narrow it
    lqr:
      # Q = diag(position S, velocity I, integral S, 0 on the torques in flight), R = effort I
      # on s = [q - r; qd; int(r - q); u_{k-1}], S = I + tcp_weight Jl^T Jl (control/lqr.py)
      position_weight: 8.0e6      # 1/rad^2
      velocity_weight: 1.2e3      # s^2/rad^2
      integral_weight: 7.5e10     # 1/(rad s)^2
      effort_weight: 1.0          # 1/(N m)^2
      tcp_weight: 0.4             # beta: the TCP's deviation beside the joints'
      tcp_length: 1.0             # m/rad: 1 mm of TCP translation weighs as 1 mrad of rotation
      setpoint_weight: 0.0        # b: 0 = the set-point step reaches q through the integrator
      reference_headroom: 0.5     # a set-point change accelerates within half of each
                                  # motor's torque headroom
      discrete: true              # the delay-augmented design is discrete
      estimator: kalman           # steady-state Kalman filter (control.dlqe) on the counts
      process_noise: 0.12         # N m: std of the white input-disturbance torque per period
                                  # (0.26 in lqr_realistic.yaml: a quieter filter here,
                                  # off the torque limit at the box's corners)
      disturbance_noise: 0.015    # N m: std of the per-period change of the constant disturbance
    pid:                          # the PIDs that hold until the first linear model comes:
      natural_frequency: 125.0    # config/pid_realistic.yaml's
      damping: 0.77
      pole_ratio: 0.7
      setpoint_weight_b: 0.0
      setpoint_weight_c: 0.0
      derivative_filter_n: 12.0
      tracking_ratio: 1.0
