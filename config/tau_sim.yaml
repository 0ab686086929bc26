# Parameters of the `tau_sim` node (the virtual prototype), set for the paper's experiment:
#   ros2 run tau_haptics_ros tau_sim --ros-args --params-file config/tau_sim.yaml
tau_sim:
  ros__parameters:
    urdf: ""                      # empty: the installed urdf/tau.urdf
    sensing: ideal                # the paper's world; tau_sim alone defaults to realistic
    period: 0.001                 # s: I/O at 1 kHz
    substeps: 1                   # RK4 steps per period: 1 = 1 kHz, as accurate as 4 (README)
    mode: lockstep                # lockstep: one period per command; free: wall-clock rate
    command_timeout: 2.0          # s: lockstep waits this long before counting a missed step
    duration: 0.6                 # s of simulated time; 0 runs forever
    wait_for_subscribers: 1       # start once joint_states has this many subscribers
    start_timeout: 30.0           # s: start anyway after this
    disturbance:
      # the paper's push: 5 N along z at the TCP from 0.05 s to 0.30 s
      start_times: [0.05, 0.30]
      wrenches: [0.0, 0.0, 5.0, 0.0, 0.0, 0.0,
                 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
