# Parameters of volley_planner/deformation_planner (issue #6): Algorithm 1 online, one node
# per robot in its namespace (/left, /right): `/**/deformation_planner` matches both.
# Defaults here equal the node's declared defaults.
/**/deformation_planner:
  ros__parameters:
    robot: ''                       # empty: from the namespace
    # Δt_comp (Fig. 4): the new motion starts this long (sim s) after the request is received;
    # budget_clock sim: Algorithm 1 may compute until compute_budget - min_start_lead -
    # publish_reserve sim s have passed (wall: compute_budget / max_real_time_factor - publish_reserve wall s).
    compute_budget: 0.04
    # From rest, the swing starts at most this long (s) before the hit; it waits at rest before.
    max_swing_duration: 0.45
    # Chaining hits (juggling: one robot, two pucks). A request whose hit time is within
    # same_hit_window (s) of the active plan's hit updates that hit; a later one is the next
    # hit: it waits until hit_done_after (s) past the active hit, then is planned from rest
    # after the active motion ends if that leaves a swing of min_swing_from_rest (s), else
    # re-deformed from the returning arm.
    same_hit_window: 0.15
    hit_done_after: 0.03
    min_swing_from_rest: 0.3
    # The returns to rest tried in turn, as factors of each stored motion's own return: a
    # motion that failed only after the hit is tried again with the next, slower return
    # (algorithm1, "Slower returns"). [1.0]: the paper's fixed return; `volley launch cell
    # --scenario juggle` uses [1.0, 1.25, 1.5] (cells.JUGGLE_RETURN_SCALES).
    return_duration_scales: [1.0]
    # The hit's contact model (eq. 27's [F_ext]): the puck's peak push (N), its friction and
    # how far off the paddle centre it may act (m), over a window around t_hit (s). The values
    # enclose what bench/contact_wrench.py measures in MuJoCo (tests/test_contact_model.py).
    # certify_contact false: the bounds leave the contact out (the tracking-error certificate
    # fails with it for the paper example) and the referee counts those torques apart.
    certify_contact: false
    contact_force: 20.0
    contact_friction: 0.3
    contact_offset: 0.03
    contact_before: 0.015
    contact_after: 0.025
    budget_clock: sim               # sim | wall: the clock Algorithm 1's budget is measured on
    max_compute_budget: 0.2         # sim s: a later start (swing from rest) leaves up to this much compute time
    min_real_time_factor: 0.05      # sim: count at least this many sim s per wall s (a stalled sim)
    max_real_time_factor: 1.0       # wall: sim s per wall s at most (lockstep ~0.8, realtime 1.0)
    publish_reserve: 0.002          # wall s kept for building and sending the trajectory
    min_start_lead: 0.005           # sim s the start must still be ahead when publishing, else 'late'
                                    # (the controller must have it before t_start: transit + its queue)
    bound_method: analytic          # analytic | mixed | inf_norm (Sec. IV); the same without a
                                    # disturbance, analytic the tightest with one
    disturbance_torque: [0.0, 0.0, 0.0]   # assumed |tau_dist| per joint, Nm (eq. 29); keep bound_method
                                          # analytic with > 0 (bench/disturbance_methods.py)
    trajectory_point_period: 0.005  # s between joint_trajectory points (+ the samples at the hit and the end)
    sampled_loop_error: true        # the 1 kHz loop's own tracking error in the torque bounds
                                    # (volley_planner.bounds.sampled_loop); false: continuous-time loop only
    sampled_loop_margin: 0.05       # relative widening of that predicted error
    warm_start: true                # certify the database once at start-up, reuse its refinement grids
    warm_start_torque_fraction: 0.8 # ... refined further as if the torque limit were 0.8 tau_nom
                                    # (1.0: only as far as tau_nom; bench/planner_latency.py)
    max_candidates: 0               # i_max of Algorithm 1; 0: the whole database
    # While a plan is active, a request closer than all of these to its request is ignored.
    replan_position_threshold: 0.002          # m
    replan_angle_threshold: 0.01              # rad
    replan_velocity_threshold: 0.02           # m/s
    replan_angular_velocity_threshold: 0.1    # rad/s
    replan_time_threshold: 0.002              # s
    # A re-deformation takes over from an arm that is off its reference (the 1 kHz loop):
    # certify it from the controller's newest tracking_error instead of assuming zero error.
    initial_error_from_tracking: true
    tracking_error_max_age: 0.05    # sim s: an older tracking_error is not used
    # A request that comes before the controller answered the active plan (trajectory_status)
    # waits for that answer up to this long (sim s): a plan deformed from one the controller
    # then refuses would be refused too. 0: never waits.
    controller_answer_timeout: 0.1
    warn_throttle: 1.0              # wall s between repeated warnings per cause
    diagnostics_period: 1.0         # wall s between /diagnostics reports
    cell_file: ''
    motion_database: ''             # '': the default database volley_planner ships; 'juggle': the juggling one
