# Parameters of volley_bringup/cell_markers (issue #7): the cell as a MarkerArray on
# /cell/markers, everything in the `table` frame (no tf in this project). Defaults here
# equal the node's declared defaults; every parameter is read-only.
/**/cell_markers:
  ros__parameters:
    rate: 30.0                  # dynamic markers (arms, paddles, puck, paths) per s of sim time, 1-1000
    static_period: 1.0          # wall s between re-publications of table, boards, net, mounts, 0.05-3600
    robots: [left, right]       # arms to draw
    pucks: [puck]               # pucks to draw (/sim/<name>/ground_truth), the first one drives the rate
    max_path_points: 200        # predicted/planned paths thinned to at most this many points, 2-100000
    plan_linger: 0.5            # s sim time a planned path stays after its last point, 0-600
    prediction_horizon: 2.0     # s sim time a predicted path without pose times stays, 0.01-600
    line_width: 0.01            # m, path line strips, 0.001-0.2
    warn_throttle: 1.0          # wall s between repeated warnings per field, 0-60
    diagnostics_period: 1.0     # sim s between /diagnostics reports, 0.001-60
    cell_file: ''               # empty: volley_description's cell.yaml
