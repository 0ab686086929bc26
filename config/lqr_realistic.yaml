# wall_controller with the LQR for the device as it really runs (issue 12): designed on the
# discrete model including one control period of measurement-to-torque delay (the torques in
# flight as states), on a steady-state Kalman estimate from the encoder counts alone (the
# driver's velocity is never used), with a constant-disturbance estimate beside the integrator:
#   ros2 run tau_haptics_ros wall_controller --ros-args --params-file config/lqr_realistic.yaml
# Offline: `python -m tau_haptics_ros design --controller lqr --params config/lqr_realistic.yaml`.
# Tuned on the linear sampled loop with the encoder's quantizer (control/sampled.py,
# design_figures), at home, T = 1 ms, delay 1: delay margin 3 samples (spectral radius 0.996
# at 3, 1.037 at 4), stable with an encoder 4x coarser (no saturation at rest), 147 N/mm
# along z (90 x, 192 y), Table II met for 5 N along x, y and z (largest: 0.91 mrad about y,
# 0.2 mrad at a joint), rest torque noise <= 0.193 N m RMS on every joint (32 set-point
# offsets between counts). On the nonlinear prototype under the `realistic` preset (friction
# damps the encoder limit cycle): 162 N/mm along z at <= 0.09 N m RMS. With the integral
# resting within half a count (integral_in_counts, later): 203 N/mm at 0.0003 N m RMS, the
# same margins (python -m tau_haptics_ros robustness).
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
      # Q = diag(position I, velocity I, integral I, 0 on the torques in flight), R = effort I
      # on s = [q - r; qd; int(r - q); u_{k-1}]
      position_weight: 8.0e6      # 1/rad^2
      velocity_weight: 1.2e3      # s^2/rad^2
      integral_weight: 7.5e10     # 1/(rad s)^2
      effort_weight: 1.0          # 1/(N m)^2
      setpoint_weight: 0.0        # b: 0 = the set-point step reaches q through the integrator
      discrete: true              # the delay-augmented design is discrete
      estimator: kalman           # steady-state Kalman filter (control.dlqe) on the counts
      process_noise: 0.26         # N m: std of the white input-disturbance torque per period
      disturbance_noise: 0.015    # N m: std of the per-period change of the constant disturbance
    pid:                          # the PIDs that hold until the first linear model comes:
      natural_frequency: 125.0    # config/pid_realistic.yaml's
      damping: 0.77
      pole_ratio: 0.7
      setpoint_weight_b: 0.0
      setpoint_weight_c: 0.0
      derivative_filter_n: 12.0
      tracking_ratio: 1.0
