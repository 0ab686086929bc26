# wall_controller with six independent 2-DOF PIDs for the device as it really runs (issue 12):
# the derivative from the encoder counts through the filter N (never the driver's velocity),
# the design checked on the sampled loop with one control period of delay:
#   ros2 run tau_haptics_ros wall_controller --ros-args --params-file config/pid_realistic.yaml
# Offline: `python -m tau_haptics_ros design --controller pid --params config/pid_realistic.yaml`.
# Tuned on the realistic virtual device (encoder counts, the driver's velocity, one period of
# delay, Coulomb friction, the DAC, the hand), at home, T = 1 ms: the natural frequency up to
# where the derivative's filter N still keeps the loop stable with an encoder 4x coarser
# (N = 12 passes the count noise on 2.7x less than N = 32; at 130 rad/s or N = 20 it does
# not). 5 N along +-x, +-y, +-z: 103, 228, 167 N/mm, the TCP within 0.82 mrad and 0.006 mm,
# Table II met on every axis; rest torque noise 0.088 N m RMS (0.000 with integral_in_counts,
# added later; 168 N/mm along z then); delay margin 3 periods (4
# unstable), encoder margin 4x (8x unstable). The first design (110 rad/s, N = 32), tuned on
# the frictionless linear loop, missed the orientation limit along z (1.11 mrad).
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
    encoder_resolution: 1.9174759848570515e-05  # rad at the joint: 2 pi / (4096 * 80)
    integral_in_counts: true      # the integral rests within half a count of the set-point:
                                  # between two counts the loop stops still (README)
    # safety (README, "Safety: bad input and faults")
    state_timeout: 0.05           # s without a trusted joint state before the safe state
    setpoint_speed: 0.2           # rad/s: a new set-point is approached this fast (fastest joint)
    workspace:                    # set-points accepted: TCP within this box around home
      half_side: 0.0              # m per axis; 0: the URDF's <workspace> (TAU: 0.025)
      half_angle: 0.0             # rad per angle; 0: the URDF's (TAU: 10 deg); may only narrow it
    pid:
      natural_frequency: 125.0    # rad/s, closed loop
      damping: 0.77               # closed loop
      pole_ratio: 0.7             # third closed-loop pole at -0.7 * natural_frequency
      setpoint_weight_b: 0.0      # proportional set-point weight
      setpoint_weight_c: 0.0      # derivative set-point weight
      derivative_filter_n: 12.0   # N: derivative gain limited to N Kp
      tracking_ratio: 1.0         # anti-windup tracking time Tt = ratio * sqrt(Ti Td)
