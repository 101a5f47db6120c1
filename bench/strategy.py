"""Compute time per mocap pose update: estimation + prediction + strategy (issue #5).

    python bench/strategy.py [--throws 30] [--seed 0] [--kernels both|numpy|compiled] [--clock wall|cpu]

Seeded human throws at the left robot are simulated in MuJoCo (volley_sim.sim_core, paddle
contacts off so each flight is a clean pass) and captured by the mocap emulator at 250 Hz with
the default noise (volley_perception.mocap). The frames of each throw are then replayed, once
per backend of ``volley_common.kernels`` (numpy, the reference, and compiled, interleaved
throw by throw so both see the same machine load), through what the hit_strategy node does
per frame: PuckEstimator.update, then -- once the estimate is trusted -- RequestFilter.step
(flight prediction + eq. 40 + hysteresis). The kernels are warmed up first (as
StrategySession does). Reported per backend: median and p99 per frame of
  estimator         PuckEstimator.update alone (baseline)
  frame_total       the whole per-frame path (estimator + filter when trusted)
  fresh_plan        frames that ran a fresh eq. 40 search (first request of a throw)
  update            frames that re-planned at the committed t_h (hysteresis path)
and the ratio numpy / compiled; the two backends' requests are compared (same count, same
t_h, hit state and return within 1e-9). Budget: one 4 ms frame; goal p99 <= 1 ms. Writes
bench/results/strategy.json.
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
from volley_common import kernels
from volley_planner.database.motion_database import MotionDatabase
from volley_planner.strategy.config import FilterConfig, StrategyConfig
from volley_planner.strategy.hit_search import HitStrategy, warm_up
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


def simulate_throws(cell, n: int, seed: int) -> list[list[tuple]]:
    """The mocap frames (capture ns, x, y, yaw) of ``n`` seeded throws at the left robot."""
    sim = AirTableSim()
    for i in range(sim.model.npair):  # clean passes: no paddle contacts
        if "paddle" in (mujoco.mj_id2name(sim.model, mujoco.mjtObj.mjOBJ_GEOM, sim.model.pair_geom2[i]) or ""):
            sim.model.pair_margin[i] = -10.0
    thrower = Thrower(cell.gravity_in_plane, cell.params["puck"]["linear_damping"], seed=seed)
    mocap = MocapEmulator(MocapConfig(seed=seed))
    period_ns, throws = 4_000_000, []
    for _ in range(n):
        sim.reset()
        sim.set_puck_state(thrower.throw("left"))
        frames, t_throw = [], sim.time_ns
        while sim.time_ns - t_throw < 900_000_000:
            sim.step()
            if sim.time_ns % period_ns:
                continue
            s = sim.puck_state()
            f = mocap.capture(sim.time_ns, s.x, s.y, s.yaw, [])
            if isinstance(f, MocapFrame):
                frames.append((f.capture_time_ns, f.x, f.y, f.yaw))
        throws.append(frames)
    return throws


def replay(cell, strategy: HitStrategy, frames, times: dict, plans: list, clock) -> None:
    """One throw's frames through estimator + filter; per-frame ms by ``clock`` (s) appended
    to ``times``, the published plans to ``plans``."""
    est, flt = PuckEstimator.from_cell_params(cell.params), RequestFilter(strategy, FilterConfig())
    for t_ns, x, y, yaw in frames:
        t0 = clock()
        try:
            est.update(t_ns, x, y, yaw)
        except ValueError:
            continue
        t1 = clock()
        e = est.state
        kind = None
        if e.frames >= MIN_FRAMES and math.sqrt(max(e.covariance[3, 3], e.covariance[4, 4])) <= MAX_VEL_SIGMA:
            kind = "update" if flt.committed is not None else "fresh_plan"
            d = flt.step(t_ns * 1e-9, PuckState(e.x, e.y, e.vx, e.vy, e.omega))
            if d.publish:
                plans.append(d.plan)
        t2 = clock()
        times["estimator"].append((t1 - t0) * 1e3)
        times["frame_total"].append((t2 - t0) * 1e3)
        if kind:
            times[kind].append((t2 - t0) * 1e3)


def same_plans(a: list, b: list, tol: float = 1e-9) -> bool:
    """The two backends published the same hits: t_h, hit state, return."""
    if len(a) != len(b):
        return False
    for p, q in zip(a, b):
        d = [abs(p.t_hit - q.t_hit), abs(p.flight_time - q.flight_time), abs(p.omega_out - q.omega_out)]
        d += [
            float(np.max(np.abs(u - v))) for u, v in ((p.x_base, q.x_base), (p.xd_base, q.xd_base), (p.v_out, q.v_out))
        ]
        if max(d) > tol:
            return False
    return True


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--throws", type=int, default=30)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--kernels", choices=("both", "numpy", "compiled"), default="both")
    ap.add_argument(
        "--clock",
        choices=("wall", "cpu"),
        default="wall",
        help="wall: perf_counter; cpu: the thread's CPU time (leaves out preemption on a shared machine)",
    )
    args = ap.parse_args(argv)

    cell = load_cell()
    fp = FlightPredictor(cell)
    hits = [(m.spec.hit, m.spec.hit_velocity) for m in MotionDatabase.load()]
    strategy = HitStrategy(cell, "left", StrategyConfig(), fp, database_hits=hits)
    warm_up()
    throws = simulate_throws(cell, args.throws, args.seed)
    clock = time.perf_counter if args.clock == "wall" else time.thread_time
    backends = ("numpy", "compiled") if args.kernels == "both" else (args.kernels,)
    paths = ("estimator", "frame_total", "fresh_plan", "update")
    times = {b: {p: [] for p in paths} for b in backends}
    plans = {b: [] for b in backends}
    for k, frames in enumerate(throws):
        for b in backends:
            with kernels.use(b):
                replay(cell, strategy, frames, times[b], plans[b], clock)
        print(f"throw {k + 1}/{args.throws}: {len(frames)} frames", file=sys.stderr)

    res = {b: {p: stats(times[b][p]) for p in paths} for b in backends}
    n_frames = len(times[backends[0]]["frame_total"])
    print(f"\nper mocap frame over {args.throws} throws ({n_frames} frames), {args.clock} clock:")
    print(f"{'backend':9s} {'path':12s} {'frames':>7s} {'median ms':>10s} {'p99 ms':>8s} {'max ms':>8s}")
    for b in backends:
        for name, r in res[b].items():
            print(f"{b:9s} {name:12s} {r['n']:7d} {r['median_ms']:10.3f} {r['p99_ms']:8.3f} {r['max_ms']:8.3f}")
        print(f"{b:9s} hit requests {len(plans[b])}")
    same = None
    if len(backends) == 2:
        print(f"{'ratio numpy/compiled':22s} {'median':>8s} {'p99':>8s}")
        for name in paths:
            a, c = res["numpy"][name], res["compiled"][name]
            print(f"{name:22s} {a['median_ms'] / c['median_ms']:8.1f} {a['p99_ms'] / c['p99_ms']:8.1f}")
        same = same_plans(plans["numpy"], plans["compiled"])
        print(f"same hit requests (t_h, hit state, return within 1e-9): {same}")
    p99 = res[backends[-1]]["frame_total"]["p99_ms"]
    print(
        f"{backends[-1]}: budget one 4 ms frame: p99 {p99:.3f} ms ({'within' if p99 <= 4 else 'OVER'}); "
        f"goal p99 <= 1 ms: {'met' if p99 <= 1.0 else 'not met'}"
    )
    out = Path(__file__).resolve().parent / "results"
    out.mkdir(exist_ok=True)
    meta = {"args": vars(args), "python": platform.python_version(), "machine": platform.machine()}
    requests = {b: len(plans[b]) for b in backends}
    (out / "strategy.json").write_text(
        json.dumps({**meta, "results": res, "requests": requests, "same_requests": same}, indent=2)
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
