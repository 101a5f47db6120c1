# Parameters of volley_control/ct_pd_controller (issue #4), one node per robot in its
# namespace (/left, /right): `/**/ct_pd_controller` matches both.
/**/ct_pd_controller:
  ros__parameters:
    # Outer PD gains of Sec. V-D (critically damped: kv = 2 sqrt(kp)).
    kp: [1369.0, 1089.0, 841.0]
    kv: [74.0, 66.0, 58.0]
    # Scale the controller model's link masses/inertias (model mismatch, eq. 28); 1.0 = exact.
    mass_scale: 1.0
    # Inject a uniform random joint torque in [-b, b] Nm every step (eq. 29); 0.0 = none.
    disturbance_bound: 0.0
    disturbance_seed: 0
    # A new trajectory's first point must match the current reference within these.
    continuity_tolerance_position: 0.01
    continuity_tolerance_velocity: 0.1
    # A trajectory may start this long (sim s) before it arrives.
    max_start_lag: 0.005
    # On (re)synchronisation move from the measured state to rest in this time (s).
    return_to_rest_time: 1.0
    # Wall seconds without joint states before they are reported lost.
    watchdog_timeout: 0.5
    diagnostics_period: 0.1
    cell_file: ''
    # Real-time scheduling of this process, as ros2_control's controller manager: SCHED_FIFO
    # priority (0 = off; volley launch --realtime-priority 50 sets it), CPUs (unset = any), mlockall.
    realtime_priority: 0
    # cpu_affinity: [1]    (unset: any CPU)
    lock_memory: false
