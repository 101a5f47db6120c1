# Parameters of volley_planner/hit_strategy (issue #5): puck estimation, flight prediction
# and the eq. 40 strategy for one robot. Run one per robot in /left, /right.
# Defaults here equal the node's declared defaults.
/**/hit_strategy:
  ros__parameters:
    robot: ''                   # '' = from the namespace
    puck: puck                  # follows /mocap/<puck>/pose (juggling: a second node with puck2)
    # eq. 40 weights: cooperative (R, K > 0: gentle balls at a well-conditioned partner hit
    # point), competitive (R, K < 0), human (K = 0).
    mode: cooperative
    min_lead: 0.3               # s: a new hit is at least this far ahead (swing + compute budget)
    max_lead: 1.5               # s
    flight_time: [0.6, 1.2]     # s: the return from the hit to the bottom board
    landing_fraction: [0.25, 0.75]   # where it lands in the opponent half: 0 = net, 1 = side board
    apex_min: 0.0               # m: juggling orbits; apex_max = 0.0 means no band
    apex_max: 0.0
    net_clearance: 0.06         # m between the puck edge and the top of the net
    max_paddle_speed: 2.5       # m/s
    database_weight: 1.0        # eq. 41 distance of the hit state to the stored motions
    max_database_distance: 0.2  # m: hit position at most this far from a stored motion's
    max_wrist_distance: 0.0     # m: wrist at most this far from the base while a hit can; 0: off
    use_motion_database: true
    motion_database: ''         # '' default, 'juggle', or a directory (the planner's database)
    # juggling (the cell sets these for its two pucks): returns keep puck_clearance (m) from
    # the avoid_pucks' predicted flights, hits keep hit_spacing (s) from the robot's planned
    # hits of other pucks (else as far from them as can be), returns reach the partner
    # opponent_spacing (s) from the other pucks' visits to its hitting region, each while
    # some admissible hit can
    avoid_pucks: ['']
    puck_clearance: 0.12
    hit_spacing: 0.0
    opponent_spacing: 0.0
    # a request the planner could not certify is avoided, another hit chosen for the flight
    replan_on_infeasible: true
    # hysteresis (no replanning storm)
    position_tolerance: 0.005   # m
    velocity_tolerance: 0.05    # m/s
    t_window: 0.01              # s
    freeze_lead: 0.08           # s
    min_interval: 0.04          # s sim time between requests
    evaluate_period: 0.02       # s: re-plan a committed hit at most this often
    # when the estimate is trusted
    min_frames: 10
    max_velocity_sigma: 0.015   # m/s
    path_dt: 0.01               # s between poses of puck_prediction
    warn_throttle: 1.0
    diagnostics_period: 1.0
    cell_file: ''
