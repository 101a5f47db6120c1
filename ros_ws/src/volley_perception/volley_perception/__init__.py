"""Puck perception of the volley cell: the 250 Hz mocap emulator (mocap_tracker) and the
puck state estimator (pure libraries beside a thin node)."""
