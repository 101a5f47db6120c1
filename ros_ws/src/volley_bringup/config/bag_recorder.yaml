# Parameters of volley_bringup/bag_recorder (issue #6): records the graph to a rosbag2 bag
# (metadata.yaml version 9 + MCAP, zstd chunks). `volley bag record` passes this file and
# its command-line options on top. Defaults here equal the node's declared defaults.
/**/bag_recorder:
  ros__parameters:
    output: ""                    # bag directory to create; "": rosbag2_YYYY_MM_DD-HH_MM_SS
    topics: [""]                  # [""]: every topic of the graph (polled), else only these
    exclude: [""]                 # fnmatch patterns left out, e.g. ["/rosout", "/parameter_events"]
    include_hidden_topics: false  # hidden topics (a name part starting with '_'), as rosbag2
    compression: zstd             # MCAP chunk compression: zstd or none
    queue_depth: 10000            # keep-last depth per subscription: 10 s of a 1 kHz topic
    discovery_period: 0.05        # wall s between polls of the graph for new topics (0.1 ms each)
    diagnostics_period: 1.0       # s (node clock) between /diagnostics reports
    flush_period: 1.0             # s (node clock) between chunk flushes: a killed recording loses about this much
    warn_throttle: 5.0            # wall s between repeated warnings about one topic
    # use_sim_time: false (ROS default, as `ros2 bag record`): log time is the system time
    # at receipt, so replay reproduces the wall-clock pacing of the run. `--use-sim-time`
    # makes it the sim time of the latest /clock instead (a lockstep run then replays at
    # sim speed).
