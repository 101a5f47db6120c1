"""Compiled vs numpy tracking-error and torque bounds (eqs. 27-39), side by side in one run.

    python bench/kernels_torque.py [--requests 10] [--rounds 3]

Plans the seeded requests of ``bench/planner_latency.py`` (near the paper example, each from
rest, the 1 kHz loop's own error in the bounds as the node runs it) with the numpy reference
and records every torque-bound call Algorithm 1 makes (``candidate_torque_bounds``: the node's
default, bound_method mixed, sampled loop on, zero disturbance, no contact), plus the paper-like
example of ``bounds_validation`` (68 intervals, no loop). Then replays the recorded calls, the
two implementations interleaved call by call (``--rounds`` passes), as recorded (mixed) and with
the analytic method, and a subset with a persistent disturbance ``|tau_dist| <= 0.01 Nm`` (the
certificate and the tracking-error bounds of eq. 30); prints per-call median / p99 of numpy and
compiled and the ratio of the medians (numpy's per-grid envelope cache is cleared before each
call, as ``certify.release_error_envelopes`` does after each plan). Also checks on every replayed call that both give the
same certificate and that compiled is never looser than numpy (1e-9 relative).
Writes bench/results/kernels_torque.json.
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
from volley_planner.bounds import dynamics_kernels as dk
from volley_planner.bounds import error_envelopes
from volley_planner.bounds import torque_bounds as tb
from volley_planner.bounds import torque_kernels as tk
from volley_planner.bounds.arm_dynamics import ArmDynamics
from volley_planner.bounds.bounds_validation import paper_like_motion
from volley_planner.bounds.kinematic_bounds import OriginalBounds, kinematic_bounds
from volley_planner.bounds.sampled_loop import SampledLoop
from volley_planner.database.motion_database import MotionDatabase


def record_calls(n: int) -> list:
    """``(method, kin, dyn, gains, disturbance, loop)`` of every torque-bound call of ``n``
    plans, plus the paper example."""
    cell = load_cell()
    planner = a1.Algorithm1(MotionDatabase.load(), cell, sampled_loop=SampledLoop())
    calls = []
    inner = dict(tb.TORQUE_BOUND_METHODS)

    def recorder(name):
        def recording(kin, dyn, gains, dist, loop=None):
            calls.append((name, kin, dyn, gains, dist, loop))
            return inner[name](kin, dyn, gains, dist, loop=loop)

        return recording

    tb.TORQUE_BOUND_METHODS.update({name: recorder(name) for name in inner})
    try:
        with kernels.use("numpy"):
            for req in pl.requests(n):
                planner.plan(pl.from_rest_input(planner, req, compute_budget=pl.BUDGET))
    finally:
        tb.TORQUE_BOUND_METHODS.update(inner)
    paper = paper_like_motion()
    with kernels.use("numpy"):
        kin = kinematic_bounds(
            cell.kinematics(),
            OriginalBounds.precompute(paper.original, 2),
            paper.spline,
            extra_grids=[paper.deformation_grid],
        )
    calls.append(("mixed", kin, ArmDynamics.from_cell(cell), tb.PDGains(), tb.Disturbance(), None))
    return calls


def worst_looseness(ref: tb.TorqueBounds, got: tb.TorqueBounds) -> float:
    """Largest amount by which ``got`` is wider than ``ref``, relative to max(1, |end|)."""
    pairs = [(-ref.tau.lo, -got.tau.lo), (ref.tau.hi, got.tau.hi), (ref.e, got.e), (ref.ed, got.ed), (ref.w, got.w)]
    w = 0.0
    for r, g in pairs:
        fin = np.isfinite(r)
        w = max(w, float(np.max(((g - r) / np.maximum(1, np.abs(r)))[fin], initial=0.0)))
    return w


def timed(f) -> tuple[float, object]:
    t0 = time.perf_counter()
    out = f()
    return (time.perf_counter() - t0) * 1e3, out


def replay(cases, rounds: int) -> tuple[dict, dict]:
    times = {}  # (case, backend) -> ms per call
    checks = {"calls": len(cases), "same_certified": True, "worst_looseness": 0.0}
    for _ in range(rounds):
        for label, method, kin, dyn, gains, dist, loop in cases:
            res = {}
            for backend in ("numpy", "compiled"):
                error_envelopes._envelope_matrices.cache_clear()  # a new grid per plan, as online (certify.py)
                with kernels.use(backend):
                    ms, res[backend] = timed(lambda: tb.TORQUE_BOUND_METHODS[method](kin, dyn, gains, dist, loop))
                times.setdefault((label, backend), []).append(ms)
            checks["same_certified"] &= res["numpy"].certified == res["compiled"].certified
            checks["worst_looseness"] = max(checks["worst_looseness"], worst_looseness(res["numpy"], res["compiled"]))
    return times, checks


def cases_from(calls) -> list:
    """The recorded calls as made, with the analytic method, and a subset with a disturbance."""
    out = [(f"{m} (as recorded)", m, *rest) for m, *rest in calls]
    out += [("analytic, same inputs", "analytic", *rest) for _, *rest in calls]
    dist = tb.Disturbance(tau_dist=0.01)
    for m in ("mixed", "analytic"):
        out += [(f"{m}, |tau_dist| <= 0.01", m, kin, dyn, g, dist, loop) for _, kin, dyn, g, _, loop in calls[::4]]
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--requests", type=int, default=10)
    ap.add_argument("--rounds", type=int, default=3)
    a = ap.parse_args()
    t0 = time.perf_counter()
    n_kernels = dk.warm_up() + tk.warm_up()
    print(f"warm_up: {n_kernels} kernels in {(time.perf_counter() - t0) * 1e3:.0f} ms (compiled or loaded from cache)")
    calls = record_calls(a.requests)
    sizes = [c[1].q.shape[0] for c in calls]
    kinds = {(m, loop is not None, tk._no_disturbance(d)) for m, _, _, _, d, loop in calls}
    print(
        f"{len(calls)} torque-bound calls ({a.requests} plans + the paper example), {min(sizes)}-{max(sizes)} "
        f"intervals (median {int(np.median(sizes))}); (method, loop, no disturbance): {sorted(kinds)}"
    )
    times, checks = replay(cases_from(calls), a.rounds)
    out = {"checks": checks, "timing": []}
    print(f"{'case':28s} {'n':>5s} {'numpy med/p99 ms':>18s} {'compiled med/p99 ms':>20s} {'ratio':>7s}")
    for label in dict.fromkeys(k[0] for k in times):
        ref, got = np.asarray(times[(label, "numpy")]), np.asarray(times[(label, "compiled")])
        row = {"case": label, "n": int(ref.size)}
        for key, v in (("numpy", ref), ("compiled", got)):
            row[key] = {"median_ms": float(np.median(v)), "p99_ms": float(np.percentile(v, 99))}
        row["ratio"] = row["numpy"]["median_ms"] / row["compiled"]["median_ms"]
        out["timing"].append(row)
        print(
            f"{label:28s} {ref.size:5d} {row['numpy']['median_ms']:8.3f} / {row['numpy']['p99_ms']:7.3f}"
            f" {row['compiled']['median_ms']:9.3f} / {row['compiled']['p99_ms']:7.3f} {row['ratio']:7.1f}x"
        )
    entry = (
        dk.mass_kernel,
        dk.rohn_kernel,
        dk.inverse_kernel,
        tk.zero_kernel,
        tk.mass_on_box_kernel,
        tk.torque_kernel,
        tk.mixed_w_kernel,
        tk.analytic_w_kernel,
    )
    entry += (tk.envelope_kernel, tk.tracking_kernel, tk.feedback_kernel)
    sigs = {k.__name__: len(k.signatures) for k in entry}
    checks["signatures"] = sigs
    print(
        f"same certificate on every call: {checks['same_certified']}; worst looseness "
        f"{checks['worst_looseness']:.1e} (<= 1e-9); signatures per kernel {sigs}"
    )
    print(f"wrote {pl.write_results('kernels_torque', out)}")
    ok = checks["same_certified"] and checks["worst_looseness"] <= 1e-9 and all(n == 1 for n in sigs.values())
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
