# Parameters of volley_sim/air_table_sim (DESIGN.md §6). Standard ROS 2 params file:
#   ros2 run volley_sim air_table_sim --ros-args --params-file air_table_sim.yaml
# `/**/air_table_sim` matches the node in any namespace. Write floats with a decimal
# point: parameters are typed and 0 is not a valid double.
# The sim owns /clock, so it does not use sim time (no use_sim_time here).
/**/air_table_sim:
  ros__parameters:
    # 'lockstep': step k+1 only once every active controller answered the joint state of
    # step k (or lockstep_timeout passed): deterministic, as fast as the CPUs allow.
    # 'realtime': paced to the wall clock; controllers answer asynchronously.
    # (volley launch / cells.cell_nodes() set this from --sync.)
    sync_mode: lockstep
    # Robots simulated and published under /<robot>/...
    robots: [left, right]
    # Pucks simulated, one MuJoCo body each, published on /sim/<name>/ground_truth and
    # placed through /sim/<name>/set_state (read-only; unique names [a-z][a-z0-9_]*).
    # [puck, puck2] for juggling: same physical spec (cell.yaml puck:), puck2 rests at
    # cell.yaml puck.extra_initial_positions[0] (the first puck mirrored across the net).
    pucks: [puck]
    # Wall seconds lockstep waits for a controller command before it holds the last
    # command and counts a miss.
    lockstep_timeout: 0.05
    # Sim seconds after which an effort command is too old to apply (realtime mode).
    command_max_age: 0.02
    # Sim seconds an active controller's newest command may be held; older, the brake takes
    # the arm until a fresh command (ros2_control's command timeout).
    command_timeout: 0.02
    # Realtime mode: sim seconds per wall second.
    real_time_factor: 1.0
    # Sim seconds after which the sim logs a summary and exits 0; 0.0 = run forever.
    max_sim_time: 0.0
    # Sim seconds between /clock messages (a whole number of 1 ms steps). Every node with
    # use_sim_time handles each one; nodes that need finer time (planner "now" and budget,
    # thrower schedule, tracker captures) read the stamps of the data they act on.
    clock_period: 0.01
    # Real-time scheduling of this process, as ros2_control's controller manager: SCHED_FIFO
    # priority (0 = off; volley launch --realtime-priority 50 sets it), CPUs to run on
    # ([] = any), mlockall. Refused by the OS: a warning, and the sim goes on.
    realtime_priority: 0
    # cpu_affinity: [1]    (unset: any CPU)
    lock_memory: false
    # Sim seconds between /diagnostics messages.
    diagnostics_period: 0.1
    # cell.yaml to load; '' = volley_description's default cell.
    cell_file: ''
    # Before the first step, wait up to this many wall seconds for a controller of every
    # robot (a publisher on /<robot>/effort_command); 0.0 = start at once.
    wait_for_controllers: 0.0
    # Wall seconds between repeated warnings about the same problem (bad input, misses).
    warn_throttle: 1.0
    # rclpy executor: 'events' (rclpy.experimental.EventsExecutor, about half the
    # per-step overhead) or 'single_threaded'.
    executor: events
