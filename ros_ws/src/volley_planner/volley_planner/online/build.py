"""The online planner of the deformation_planner's parameters, and its start-up line."""

from __future__ import annotations

from volley_planner.algorithm1.algorithm1 import Algorithm1
from volley_planner.online.config import OnlineConfig
from volley_planner.online.online_planner import OnlinePlanner


def planner_from_parameters(values: dict, robot: str) -> OnlinePlanner:
    """The online planner of the deformation_planner's parameter values
    (``PLANNER_PARAMETERS``): the cell, the motion database, Algorithm 1 with its warm start
    and the 1 kHz loop's own error, and the :class:`OnlineConfig`."""
    from volley_description import load_cell

    from volley_planner.bounds.sampled_loop import SampledLoop
    from volley_planner.database.motion_database import MotionDatabase

    p = values
    loop = (
        SampledLoop(point_period=p["trajectory_point_period"], relative_margin=p["sampled_loop_margin"])
        if p["sampled_loop_error"]
        else None
    )
    planner = Algorithm1(
        MotionDatabase.load(p["motion_database"] or None),
        load_cell(p["cell_file"] or None),
        warm_start=p["warm_start"],
        warm_start_torque_fraction=p["warm_start_torque_fraction"],
        sampled_loop=loop,
    )
    return OnlinePlanner(planner, robot, OnlineConfig.from_parameters(p))


def startup_summary(online: OnlinePlanner) -> str:
    """One line on what the planner certifies with: motions, bounds, loop, budget, warm start."""
    planner, cfg = online.planner, online.config
    loop, names = planner.sampled_loop, [m.name for m in planner.motions]
    hints = [r[1] for r in planner.warm_start_report]
    return (
        f"{len(names)} motions ({', '.join(names)}), {cfg.bound_method} bounds"
        + (
            f" with the 1 kHz loop's own error (margin {loop.relative_margin:g})"
            if loop
            else " (continuous-time loop only)"
        )
        + f", compute budget {cfg.compute_budget * 1e3:.1f} ms, points every "
        f"{cfg.trajectory_point_period * 1e3:.0f} ms, warm start "
        + (
            f"on, refined to {planner.warm_start_torque_fraction:.2f} tau_nom (hints of "
            f"{min(hints)}-{max(hints)} intervals)"
            if hints
            else "off"
        )
    )
