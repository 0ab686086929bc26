# wall_controller with six independent 2-DOF PIDs for the device as it really runs (issue 12):
# the derivative from the encoder counts through the filter N (never the driver's velocity),
# the design checked on the sampled loop with one control period of delay:
#   ros2 run tau_haptics_ros wall_controller --ros-args --params-file config/pid_realistic.yaml
# Offline: `python -m tau_haptics_ros design --controller pid --params config/pid_realistic.yaml`.
# Tuned on the linear sampled loop with the encoder's quantizer (control/sampled.py,
# design_figures), at home, T = 1 ms, delay 1: delay margin 3 samples, stable with an
# encoder 4x coarser, 118 N/mm along z (72 x, 160 y), rest torque noise <= 0.179 N m RMS.
# Table II is NOT met along z: the orientation deviation is 1.16 mrad (limit 1 mrad); no PID
# with a delay margin of 3 met it in the search (best 1.007 mrad).
wall_controller:
  ros__parameters:
    controller: pid
    urdf: ""                      # empty: the installed urdf/tau.urdf
    joint_names: [chain1_azimuth, chain1_elevation, chain2_azimuth, chain2_elevation,
                  chain3_azimuth, chain3_elevation]
    period: 0.001                 # s
    torque_limit: 2.0             # N m, every joint (paper, Section V)
    world_frame: world
    delay_samples: 1              # control periods from a measurement to its torque acting
    # safety (README, "Safety: bad input and faults")
    state_timeout: 0.05           # s without a trusted joint state before the safe state
    setpoint_speed: 0.2           # rad/s: a new set-point is approached this fast (fastest joint)
    workspace:                    # set-points accepted: TCP within this box around home
      half_side: 0.025            # m, per axis
      half_angle: 0.17453292519943295  # rad (10 deg), per roll-pitch-yaw angle
    pid:
      natural_frequency: 110.0    # rad/s, closed loop
      damping: 0.77               # closed loop
      pole_ratio: 0.7             # third closed-loop pole at -0.7 * natural_frequency
      setpoint_weight_b: 0.0      # proportional set-point weight
      setpoint_weight_c: 0.0      # derivative set-point weight
      derivative_filter_n: 32.0   # N: derivative gain limited to N Kp
      tracking_ratio: 1.0         # anti-windup tracking time Tt = ratio * sqrt(Ti Td)
