# Parameters of volley_perception/mocap_tracker (issue #5): the 250 Hz motion-capture
# emulator of the puck. Defaults here equal the node's declared defaults.
/**/mocap_tracker:
  ros__parameters:
    puck: puck                  # tracks /sim/<puck>/ground_truth, publishes /mocap/<puck>/pose
    rate: 250.0                 # Hz of sim time: frames at multiples of 4 ms
    latency: 0.004              # s sim time from capture to publish
    # Marker (x, y) pairs on the puck (m, puck frame), asymmetric so yaw is observable.
    marker_positions: [0.024, 0.0, -0.006, 0.021, -0.019, -0.008, 0.004, -0.017]
    noise_sigma: 0.0005         # m per marker and axis
    dropout_probability: 0.02   # per marker and frame
    burst_probability: 0.002    # per frame: a burst of lost frames starts
    burst_mean_frames: 5.0      # mean burst length (geometric)
    outlier_probability: 0.005  # per marker and frame: reflected to a wrong place
    outlier_distance_min: 0.003 # m
    outlier_distance_max: 0.02  # m
    ghost_rate: 0.02            # ghost points per frame (Poisson mean)
    ghost_radius: 0.06          # m around the puck
    min_markers: 3              # publish only with at least this many matched markers
    match_radius: 0.0025        # m
    max_residual: 0.0012        # m RMS rigid-fit residual
    occlusion: true             # paddles (from /<robot>/joint_states) hide markers
    occlusion_margin: 0.02      # m around a paddle's footprint
    robots: [left, right]
    seed: 0
    time_reversal_resync: 1000  # consecutive time-reversed ground truths before following a restarted sim
    warn_throttle: 1.0          # wall s between repeated warnings per field
    diagnostics_period: 1.0     # sim s between /diagnostics reports
    cell_file: ''
