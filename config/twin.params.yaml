# Node parameters of the twin (ROS 2 parameter file). Physical parameters live in fish.yaml;
# every node reads them through its `params_file` parameter (empty = config/fish.yaml).
# Units are in each parameter's descriptor; `/**/` matches any namespace.
/**/reel_commander:
  ros__parameters:
    frequency_hz: 6.0          # Hz
    rate_hz: 1000.0            # Hz
    clock_mode: wall           # wall | sim
    real_time_factor: 1.0      # sim seconds per wall second (clock_mode: sim)
    joints: both               # both | motor | reel
    burst: 3                   # commands published per wake-up (stamps stay on the rate_hz grid):
                               # 3 keeps the 1 kHz graph under one core with p99 < 5 ms (95 %, 4.6 ms
                               # in make bench-graph); 1 gives the lowest latency (p99 2.4 ms, 128 %)
    start_phase: 0.0           # rad

/**/tail_dynamics:
  ros__parameters:
    max_step_s: 0.0            # s, 0 = automatic
    command_timeout_s: 0.5     # s
    command_stamps: header     # header | receive: time commands on arrival (a controller that does not stamp)
    command_joints: motor,reel # the controller's names of the motor and reel joints (stiffness_scheduler too)
    # QoS of a topic an outside node connects to, through ROS 2's standard qos_overrides
    # (read once at start; the topic's fully qualified name, so with the namespace). Every table
    # topic offers reliability, durability, history and depth. reel/command is subscribed best
    # effort by default, which matches reliable and best-effort publishers alike:
    # qos_overrides:
    #   /fish/reel/command:
    #     subscription:
    #       reliability: reliable     # only reliable publishers then match
    #       depth: 5000

/**/motor_power:
  ros__parameters:
    window_cycles: 6           # whole cycles per motor/power_stats window (more cycles = less scatter
                               # on low-rate, jittery streams: ±2 % of the variance at 100 Hz ± 3 ms)
    measured_joint: motor      # the joint of motor/state_measured (power_source: measured)
    measured_delay_s: 0.0      # s a measured power is timed after the motor's instant (transport, filter)
    # qos_overrides:           # e.g. a reliable source of measured power (default best effort)
    #   /fish/motor/power_measured:
    #     subscription:
    #       reliability: reliable

/**/stiffness_tuner:
  ros__parameters:
    source: live               # live | model
    frequency_hz: 6.0          # Hz, for source: model
    objective: variance        # variance | peak-to-peak
    motor_power_node: motor_power
    apply_timeout_s: 5.0       # s
    stats_timeout_s: 5.0       # s: ~/tune refuses statistics older than this plus their window
