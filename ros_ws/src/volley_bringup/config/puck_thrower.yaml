# Parameters of volley_sim/puck_thrower (issue #5): the emulated human opponent.
/**/puck_thrower:
  ros__parameters:
    # Robot to throw at: left, right or alternate.
    target: left
    # per_rally: throw when the last rally is over; schedule: every `period` s of sim time.
    mode: per_rally
    period: 2.0
    first_throw_at: 0.5
    # per_rally: the puck must rest this long (s), or rally_timeout pass, before the next throw.
    settle_time: 0.3
    rest_speed: 0.05            # m/s: slower than this counts as resting
    lost_below_y: 0.0           # m: a puck below this touched the bottom board: lost (0: off)
    rally_timeout: 6.0
    # 0: no limit.
    max_throws: 0
    seed: 0
    # Where a throw passes (m, [lo, hi], drawn uniformly) for a throw at the left robot;
    # mirrored in x for the right one.
    target_x: [-0.75, -0.45]
    target_y: [0.35, 0.75]
    # The puck thrown: /sim/<puck>/set_state and /sim/<puck>/ground_truth (puck2: the
    # second puck of a two-puck cell).
    puck: puck
    # Juggling: other pucks a throw keeps throw_clearance (m) from over clearance_horizon (s)
    # of free flight (max_draws throws drawn, then again retry_after s later); [''] none.
    avoid_pucks: ['']
    throw_clearance: 0.15
    clearance_horizon: 0.8
    max_draws: 20
    retry_after: 0.05
    # A throw after the first waits, at most turn_max_wait s, until every other puck in play
    # moves away from the target robot between turn_band_start and turn_band_start + turn_band
    # m past the net (negative: in the target robot's field; turn_band 0: off).
    turn_band: 0.0
    turn_band_start: 0.0
    turn_max_wait: 2.5
    cell_file: ''
