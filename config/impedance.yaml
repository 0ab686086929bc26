# wall_controller with the conventional impedance (force-rendered) wall, the baseline beside
# the paper's position controllers (what CHAI3D and OpenHaptics do on commercial devices):
#   force n (K d + B d') along the wall's normal n (the set-point pose's z axis) while the TCP
#   penetrates by d, zero on the free side, through the TCP Jacobian's transpose, with gravity
#   compensation at the measured configuration (control/impedance.py).
#   python -m tau_haptics_ros compare    # the largest stable K on TAU, beside the LQR and PIDs
wall_controller:
  ros__parameters:
    controller: impedance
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
    impedance:
      # K under TAU's sampled-data bound at 1 kHz: 2 b_n / T = 332 N/m for its damping along z
      # (b_n = 0.17 N s/m), 346 N/m for the linearised loop; the compare sweep's 2 s runs find
      # 454 N/m on the ideal device, 43 kN/m on the realistic one (friction and the hand)
      stiffness: 300.0            # N/m: K (0.3 N/mm; 5 N rests 17 mm deep)
      damping: 0.0                # N s/m: B (on the driver's velocity it lowers the passive K)
