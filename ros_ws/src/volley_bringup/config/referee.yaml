# Parameters of volley_referee/referee (issue #6): hits, returns, faults, rally lengths, hit
# accuracy against the hit requests, the torque check against the certified bounds and,
# with several pucks, the juggling count.
# The rules are documented in volley_referee/referee.py and its modules. Defaults here equal the node's declared
# defaults.
/**/referee:
  ros__parameters:
    summary_file: ''            # JSON summary at the end of the run (also on SIGINT/SIGTERM); '' = none
    score_period: 0.1           # s sim time between /referee/score messages (and one per event)
    robots: [left, right]
    # Pucks refereed: /sim/<name>/ground_truth and /sim/<name>/set_state each, a game per puck
    # (the juggle scenario sets [puck, puck2]). /referee/score: the first puck's keys as with
    # one puck, the others' prefixed '<name>/', plus juggle/hits_in_a_row (robot hits of any
    # puck in play since the last fault of any puck), juggle/max_hits_in_a_row, juggle/hits.
    pucks: [puck]
    check_torques: true         # effort commands vs the bounds of /<robot>/feasibility
    max_events: 20000           # events kept in the summary file (all are counted and logged)
    log_hits: true              # a log line per hit report
    # Contact detection from the ground truth (free flight: gravity + damping of cell.yaml).
    contact_tolerance: 0.003    # m beyond the puck radius that still touches an object
    step_dv_threshold: 0.0005   # m/s normal velocity residual per sample = a contact impulse
    min_contact_dv: 0.05        # m/s accumulated normal velocity change that registers a contact
    merge_gap: 0.01             # s: impulses closer than this are one contact (soft contact ~15 ms)
    jump_tolerance: 0.005       # m: position off its velocity by more = teleport (throw/reset)
    max_sample_gap: 0.1         # s: a longer gap in the ground truth restarts the tracking
    # Throws (set_state) and rallies.
    min_throw_speed: 0.1        # m/s: slower set_state = placement, not a throw
    set_state_window: 0.5       # s for a set_state to show in the ground truth
    set_state_tolerance: 0.01   # m, m/s
    set_state_hold: 2.5         # s an unexplained teleport waits for a late set_state (0: none)
    rally_timeout: 10.0         # s without a hit end a rally
    processing_delay: 0.02      # s of ground truth held back (late joint states / set_states)
    # Hits vs requests.
    hit_match_window: 0.05      # s: |t_hit - t_contact| for a request to match a contact
    history: 1.0                # s of paddle history kept
    # Torque check.
    torque_tolerance: 1.0e-6    # Nm
    # Torques from this long before a paddle contact until this long after it are counted
    # apart (the planner certifies no contact by default; the CT+PD loop's answer to the push
    # decays as (1 + w t) exp(-w t), w = sqrt(kp) = 29 rad/s for joint 3: 2 % left at 0.2 s).
    contact_guard_before: 0.002
    contact_guard_after: 0.2
    # Torques from a step whose command the sim did not apply as sent (held after a lockstep
    # miss, or clipped: joint_states.effort) until this long after it are counted apart too.
    held_guard_after: 0.2
    torque_check_delay: 0.2     # s an effort command waits for its plan's feasibility record
    # ... and for the ground truth and joint states that judge it (contacts, held steps), when
    # one of them lags (a reliable stream stalls until a lost sample is repaired), at most:
    torque_check_max_wait: 5.0
    time_reversal_resync: 1000
    warn_throttle: 1.0
    cell_file: ''
