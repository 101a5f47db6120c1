"""The declared parameters of ct_pd_controller (volley_common.params): one spec, which the
node declares, the YAML files are checked against and docs/parameters.md is generated from."""

from __future__ import annotations

from volley_common.params import Param, ParameterSpec
from volley_common.realtime import REALTIME_PARAMETERS
from volley_common.stamps import MAX_FUTURE_PARAMETERS

from .ct_pd import PAPER_KP, PAPER_KV

CONTROLLER_PARAMETERS = (
    ParameterSpec(
        Param("robot", "", "left or right; empty: taken from the namespace"),
        Param("kp", list(PAPER_KP), "proportional gains K_p per joint (1/s^2)"),
        Param("kv", list(PAPER_KV), "derivative gains K_v per joint (1/s)"),
        Param(
            "mass_scale",
            1.0,
            "scale the controller model's link masses and inertias (model mismatch, eq. 28)",
            range=(0.1, 10.0),
        ),
        Param(
            "disturbance_bound",
            0.0,
            "inject a uniform random joint torque in [-b, b] Nm each step (eq. 29)",
            range=(0.0, 20.0),
        ),
        Param("disturbance_seed", 0, "seed of the injected disturbance"),
        Param(
            "continuity_tolerance_position",
            0.01,
            "a trajectory's first point may differ this much (rad) from the current reference",
            range=(0.0, 10.0),
            read_only=False,
        ),
        Param("continuity_tolerance_velocity", 0.1, "same for velocities (rad/s)", range=(0.0, 100.0), read_only=False),
        Param(
            "max_start_lag",
            0.005,
            "a trajectory may start this long (s sim time) before it arrives",
            range=(0.0, 1.0),
            read_only=False,
        ),
        Param(
            "return_to_rest_time",
            1.0,
            "on (re)synchronisation, move from the measured state to rest in this time (s)",
            range=(0.05, 10.0),
            read_only=False,
        ),
        Param(
            "watchdog_timeout",
            0.5,
            "wall seconds without joint states before the controller reports them lost",
            range=(0.01, 60.0),
            read_only=False,
        ),
        Param(
            "diagnostics_period", 0.1, "sim seconds between /diagnostics reports", range=(0.001, 60.0), read_only=False
        ),
        Param("cell_file", "", "cell.yaml; empty: volley_description's default"),
    )
    + REALTIME_PARAMETERS
    + MAX_FUTURE_PARAMETERS
)
