"""Compiled vs numpy kinematic bounds (eqs. 19, 22-26), side by side in one run.

    python bench/kernels_kinematic.py [--requests 10] [--rounds 3]

Plans the seeded requests of ``bench/planner_latency.py`` (near the paper example, each
from rest, the 1 kHz loop's own error in the bounds as the node runs it) with the numpy
reference and records every ``kinematic_bounds`` call Algorithm 1 makes (precomputed eq. 19
bounds at the first level, restricted original pieces on the refined grids), plus the
paper-like example of ``bounds_validation`` (68 intervals) in both modes. Then replays
the recorded calls, the two implementations interleaved call by call (``--rounds`` passes),
and prints per-call median / p99 of numpy and compiled and the ratio of the medians, for the
whole call and for the per-interval part after the grid (``task_space_bounds`` +
``joint_space_bounds``), by mode. Also checks on every replayed call that both give the
same validity and that compiled is never looser than numpy (1e-9 relative).
Writes bench/results/kernels_kinematic.json.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import planner_latency as pl  # noqa: E402  (the same requests)

from volley_description import load_cell
from volley_common import kernels
from volley_planner.algorithm1 import algorithm1 as a1
from volley_planner.bounds import kinematic_bounds as kb
from volley_planner.bounds import kinematic_kernels as kk
from volley_planner.bounds.bounds_validation import paper_like_motion
from volley_planner.bounds.sampled_loop import SampledLoop
from volley_planner.database.motion_database import MotionDatabase

FIELDS = ("x", "xd", "xdd", "q", "qd", "qdd", "theta", "omega")


def record_calls(n: int) -> tuple[list, object]:
    """``(arm, original, x_s, kwargs)`` of every kinematic_bounds call of ``n`` plans."""
    planner = a1.Algorithm1(MotionDatabase.load(), load_cell(), sampled_loop=SampledLoop())
    calls = []
    inner = a1.kinematic_bounds

    def recording(arm, original, x_s, **kw):
        calls.append((arm, original, x_s, kw))
        return inner(arm, original, x_s, **kw)

    a1.kinematic_bounds = recording
    try:
        with kernels.use("numpy"):
            for req in pl.requests(n):
                planner.plan(pl.from_rest_input(planner, req, compute_budget=pl.BUDGET))
    finally:
        a1.kinematic_bounds = inner
    # and the paper's example itself (Fig. 4: 68 superimposed intervals), both modes
    paper = paper_like_motion()
    ob = kb.OriginalBounds.precompute(paper.original, 2)
    for mode in ("precomputed", "restrict"):
        calls.append((planner.arm, ob, paper.spline, dict(extra_grids=[paper.deformation_grid], original_mode=mode)))
    return calls, planner


def per_interval_part(arm, original, x_s, kw):
    """The work after the grid: eq. 24 (task_space_bounds) and eq. 26 (joint_space_bounds)."""
    offset = kw.get("offset", getattr(x_s, "offset", None))
    x_s = kb.as_piecewise_polynomial(x_s)
    grid = kb.superimposed_grid(original.trajectory.breakpoints, x_s.breakpoints, *kw["extra_grids"])
    mode = kw.get("original_mode", "precomputed")

    def run():
        task = kb.task_space_bounds(grid, original, x_s, offset, mode)
        return kb.joint_space_bounds(arm.l, arm.elbow_sign, task)

    return run


def worst_looseness(ref, got) -> float:
    """Largest amount by which ``got`` is wider than ``ref``, relative to max(1, |end|)."""
    w = 0.0
    for name in FIELDS:
        r, g = getattr(ref, name), getattr(got, name)
        fin = np.isfinite(r.lo) & np.isfinite(r.hi)
        w = max(w, float(np.max(((r.lo - g.lo) / np.maximum(1, np.abs(r.lo)))[fin], initial=0.0)))
        w = max(w, float(np.max(((g.hi - r.hi) / np.maximum(1, np.abs(r.hi)))[fin], initial=0.0)))
    return w


def timed(f) -> float:
    t0 = time.perf_counter()
    f()
    return (time.perf_counter() - t0) * 1e3


def replay(calls, rounds: int) -> tuple[dict, dict]:
    times = {}  # (part, mode, backend) -> ms per call
    checks = {"calls": len(calls), "same_valid": True, "worst_looseness": 0.0}
    for _ in range(rounds):
        for arm, original, x_s, kw in calls:
            mode = kw.get("original_mode", "precomputed")
            whole = lambda: kb.kinematic_bounds(arm, original, x_s, **kw)  # noqa: E731
            part = per_interval_part(arm, original, x_s, kw)
            res = {}
            for backend in ("numpy", "compiled"):
                with kernels.use(backend), np.errstate(invalid="ignore"):
                    res[backend] = whole()
                    for name, f in (("kinematic_bounds", whole), ("per-interval part", part)):
                        for m in (mode, "all"):
                            times.setdefault((name, m, backend), []).append(timed(f))
            checks["same_valid"] &= bool(np.array_equal(res["numpy"].valid, res["compiled"].valid))
            checks["worst_looseness"] = max(checks["worst_looseness"], worst_looseness(res["numpy"], res["compiled"]))
    return times, checks


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--requests", type=int, default=10)
    ap.add_argument("--rounds", type=int, default=3)
    a = ap.parse_args()
    t0 = time.perf_counter()
    n_kernels = kk.warm_up()
    print(f"warm_up: {n_kernels} kernels in {(time.perf_counter() - t0) * 1e3:.0f} ms (compiled or loaded from cache)")
    calls, _ = record_calls(a.requests)
    sizes = [
        kb.superimposed_grid(o.trajectory.breakpoints, x.breakpoints, *kw["extra_grids"]).n_intervals
        for _, o, x, kw in calls
    ]
    print(
        f"{len(calls)} kinematic_bounds calls ({a.requests} plans + 2 of the paper example), "
        f"{min(sizes)}-{max(sizes)} intervals (median {int(np.median(sizes))})"
    )
    times, checks = replay(calls, a.rounds)
    out = {"checks": checks, "timing": []}
    print(f"{'part':18s} {'mode':12s} {'n':>5s} {'numpy med/p99 ms':>18s} {'compiled med/p99 ms':>20s} {'ratio':>7s}")
    for name in ("kinematic_bounds", "per-interval part"):
        for mode in ("precomputed", "restrict", "all"):
            if (name, mode, "numpy") not in times:
                continue
            ref, got = np.asarray(times[(name, mode, "numpy")]), np.asarray(times[(name, mode, "compiled")])
            row = {"part": name, "mode": mode, "n": int(ref.size)}
            for key, v in (("numpy", ref), ("compiled", got)):
                row[key] = {"median_ms": float(np.median(v)), "p99_ms": float(np.percentile(v, 99))}
            row["ratio"] = row["numpy"]["median_ms"] / row["compiled"]["median_ms"]
            out["timing"].append(row)
            print(
                f"{name:18s} {mode:12s} {ref.size:5d} {row['numpy']['median_ms']:8.3f} / {row['numpy']['p99_ms']:7.3f}"
                f" {row['compiled']['median_ms']:9.3f} / {row['compiled']['p99_ms']:7.3f} {row['ratio']:7.1f}x"
            )
    sigs = {k.__name__: len(k.signatures) for k in (kk.restricted_kernel, kk.task_sum_kernel, kk.joint_kernel)}
    checks["signatures"] = sigs
    print(
        f"same validity on every call: {checks['same_valid']}; worst looseness {checks['worst_looseness']:.1e} (<= 1e-9)"
        f"; signatures per kernel {sigs}"
    )
    print(f"wrote {pl.write_results('kernels_kinematic', out)}")
    one_signature = all(n == 1 for n in sigs.values())
    return 0 if checks["same_valid"] and checks["worst_looseness"] <= 1e-9 and one_signature else 1


if __name__ == "__main__":
    sys.exit(main())
