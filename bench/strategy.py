"""Compute time per mocap pose update: estimation + prediction + strategy (issue #5).

    python bench/strategy.py [--throws 30] [--seed 0]

Seeded human throws at the left robot are simulated in MuJoCo (volley_sim.sim_core, paddle
contacts off so each flight is a clean pass), captured by the mocap emulator at 250 Hz with
the default noise (volley_perception.mocap), and every frame goes through what the
hit_strategy node does per frame: PuckEstimator.update, then -- once the estimate is
trusted -- RequestFilter.step (flight prediction + eq. 40 + hysteresis). Per frame, in the
same loop, the estimator alone is the baseline. Reported: median and p99 per frame of
  estimator         PuckEstimator.update alone (baseline)
  frame_total       the whole per-frame path (estimator + filter when trusted)
  fresh_plan        frames that ran a fresh eq. 40 search (first request of a throw)
  update            frames that re-planned at the committed t_h (hysteresis path)
Budget: one 4 ms frame; goal p99 <= 1 ms. Writes bench/results/strategy.json.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import sys
import time
from pathlib import Path

import mujoco
import numpy as np

from volley_description import load_cell
from volley_perception.mocap import MocapConfig, MocapEmulator, MocapFrame
from volley_perception.puck_estimator import PuckEstimator
from volley_perception.flight_predictor import FlightPredictor, PuckState
from volley_planner.database.motion_database import MotionDatabase
from volley_planner.strategy.config import FilterConfig, StrategyConfig
from volley_planner.strategy.hit_search import HitStrategy
from volley_planner.strategy.request_filter import RequestFilter
from volley_sim.sim_core import AirTableSim
from volley_sim.throws import Thrower

MIN_FRAMES, MAX_VEL_SIGMA = 10, 0.03  # the node's defaults (config/hit_strategy.yaml)


def stats(ms):
    a = np.asarray(ms, float)
    return {
        "n": int(a.size),
        "median_ms": float(np.median(a)) if a.size else math.nan,
        "p99_ms": float(np.percentile(a, 99)) if a.size else math.nan,
        "max_ms": float(a.max()) if a.size else math.nan,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--throws", type=int, default=30)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)

    cell = load_cell()
    sim = AirTableSim()
    for i in range(sim.model.npair):  # clean passes: no paddle contacts
        if "paddle" in (mujoco.mj_id2name(sim.model, mujoco.mjtObj.mjOBJ_GEOM, sim.model.pair_geom2[i]) or ""):
            sim.model.pair_margin[i] = -10.0
    fp = FlightPredictor(cell)
    hits = [(m.spec.hit, m.spec.hit_velocity) for m in MotionDatabase.load()]
    strategy = HitStrategy(cell, "left", StrategyConfig(), fp, database_hits=hits)
    thrower = Thrower(cell.gravity_in_plane, cell.params["puck"]["linear_damping"], seed=args.seed)
    mocap = MocapEmulator(MocapConfig(seed=args.seed))
    period_ns = 4_000_000
    t_est, t_total, t_fresh, t_update = [], [], [], []
    requests = 0
    for k in range(args.throws):
        sim.reset()
        sim.set_puck_state(thrower.throw("left"))
        est, flt = PuckEstimator.from_cell_params(cell.params), RequestFilter(strategy, FilterConfig())
        t_throw = sim.time_ns
        while sim.time_ns - t_throw < 900_000_000:
            sim.step()
            if sim.time_ns % period_ns:
                continue
            s = sim.puck_state()
            f = mocap.capture(sim.time_ns, s.x, s.y, s.yaw, [])
            if not isinstance(f, MocapFrame):
                continue
            t0 = time.perf_counter()
            try:
                est.update(f.capture_time_ns, f.x, f.y, f.yaw)
            except ValueError:
                continue
            t1 = time.perf_counter()
            e = est.state
            kind = None
            if e.frames >= MIN_FRAMES and math.sqrt(max(e.covariance[3, 3], e.covariance[4, 4])) <= MAX_VEL_SIGMA:
                kind = "update" if flt.committed is not None else "fresh"
                d = flt.step(f.capture_time_ns * 1e-9, PuckState(e.x, e.y, e.vx, e.vy, e.omega))
                requests += d.publish
            t2 = time.perf_counter()
            t_est.append((t1 - t0) * 1e3)
            t_total.append((t2 - t0) * 1e3)
            if kind == "fresh":
                t_fresh.append((t2 - t0) * 1e3)
            elif kind == "update":
                t_update.append((t2 - t0) * 1e3)
        print(f"throw {k + 1}/{args.throws}: {len(t_total)} frames so far, {requests} requests", file=sys.stderr)

    res = {
        "estimator": stats(t_est),
        "frame_total": stats(t_total),
        "fresh_plan": stats(t_fresh),
        "update": stats(t_update),
    }
    base = res["estimator"]["median_ms"]
    print(f"\nper mocap frame over {args.throws} throws ({len(t_total)} frames, {requests} hit requests):")
    print(f"{'path':14s} {'frames':>7s} {'median ms':>10s} {'p99 ms':>8s} {'max ms':>8s} {'median/estimator':>17s}")
    for name, r in res.items():
        print(
            f"{name:14s} {r['n']:7d} {r['median_ms']:10.3f} {r['p99_ms']:8.3f} {r['max_ms']:8.3f} "
            f"{r['median_ms'] / base:17.1f}"
        )
    p99 = res["frame_total"]["p99_ms"]
    print(
        f"budget one 4 ms frame: p99 {p99:.3f} ms ({'within' if p99 <= 4 else 'OVER'}); goal p99 <= 1 ms: "
        f"{'met' if p99 <= 1.0 else 'not met'}"
    )
    out = Path(__file__).resolve().parent / "results"
    out.mkdir(exist_ok=True)
    (out / "strategy.json").write_text(
        json.dumps(
            {
                "args": vars(args),
                "python": platform.python_version(),
                "machine": platform.machine(),
                "results": res,
                "requests": requests,
            },
            indent=2,
        )
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
