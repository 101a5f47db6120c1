"""Which torque-bound method certifies plans under an assumed disturbance (issue #6).

    python bench/disturbance_methods.py [--requests 10] [--levels 0 0.001 0.01 0.05]

The deformation planner's ``disturbance_torque`` is the paper's |tau_d,i| <= d (eq. 29). Side
by side in one process, on the seeded requests of bench/planner_latency.py (each planned from
rest with a generous 2 s budget, so a stop is the certificate's verdict, not the clock's),
the bare ``Algorithm1.plan`` call for every bound method (Sec. IV: mixed, analytic,
inf_norm) and disturbance level d (Nm, every joint). The baseline is the planner's default:
mixed bounds, no disturbance.

Why the methods part ways: the mixed bound (eq. 38) encloses every element of M^-1 by
sqrt(3) / lambda_min([M]), and lambda_min is set by the light distal link, so a disturbance
on any joint is felt on joint 1 as if joint 1 were that light (joint 1's PD answer times
M_11); the analytic bound (eq. 31, adj/det) keeps M^-1 per element. inf_norm (eqs. 34-37)
multiplies each row sum of |M| by the largest joint acceleration of the interval: the stored
motions stop at rest with their acceleration free (the paper's boundary conditions,
optimal_motion), e.g. paper_example ends with a wrist acceleration of -265 rad/s^2, which
that product turns into hundreds of Nm on joint 1.

Prints, per method and level: feasible plans, median and p90 time, the ratio of the median
to the baseline's, the median smallest torque margin of the feasible plans, and the first
reason of a stop. Writes bench/results/disturbance_methods.json.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from planner_latency import from_rest_input, requests, timing, write_results

from volley_description import load_cell
from volley_planner.algorithm1 import algorithm1 as a1
from volley_planner.database.motion_database import MotionDatabase
from volley_planner.bounds.torque_bounds import TORQUE_BOUND_METHODS, Disturbance

METHODS = ("mixed", "analytic", "inf_norm")
BASELINE = ("mixed", 0.0)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--requests", type=int, default=10)
    ap.add_argument(
        "--levels", type=float, nargs="+", default=[0.0, 0.001, 0.01, 0.05], help="assumed |tau_dist| per joint, Nm"
    )
    args = ap.parse_args()
    assert set(METHODS) <= set(TORQUE_BOUND_METHODS)
    planner = a1.Algorithm1(MotionDatabase.load(), load_cell())
    cases = [(m, float(d)) for m in METHODS for d in args.levels]
    if BASELINE not in cases:
        cases.insert(0, BASELINE)
    ms = {c: [] for c in cases}
    margin = {c: [] for c in cases}
    why = {c: "" for c in cases}
    reqs = list(requests(args.requests))
    for i, req in enumerate(reqs):
        for c in cases:  # interleaved: the machine is shared
            method, d = c
            inp = from_rest_input(
                planner, req, compute_budget=2.0, bound_method=method, disturbance=Disturbance(tau_dist=d)
            )
            t0 = time.perf_counter()
            r = planner.plan(inp)
            ms[c].append((time.perf_counter() - t0) * 1e3)
            if r.feasible:
                margin[c].append(float(np.min(r.min_margin)))
            elif not why[c] and r.reasons:
                why[c] = str(r.reasons[0]).split(" (bound,")[0]
        print(f"  request {i + 1}/{len(reqs)}", end="\r", flush=True)
    base = float(np.median(ms[BASELINE]))
    out = []
    print(
        f"\nAlgorithm 1 under an assumed disturbance, {len(reqs)} requests from rest (bare call; baseline "
        f"{BASELINE[0]}, d = 0: median {base:.1f} ms)"
    )
    print(
        f"  {'method':9s} {'d (Nm)':>7s} {'feasible':>9s} {'median ms':>10s} {'p90 ms':>7s} {'ratio':>6s} "
        f"{'margin Nm':>10s}  first stop"
    )
    for c in cases:
        n_ok = len(margin[c])
        row = {
            "method": c[0],
            "disturbance_torque": c[1],
            "feasible": n_ok,
            "requests": len(reqs),
            **timing(ms[c], base),
            "median_min_margin_nm": float(np.median(margin[c])) if n_ok else None,
            "first_stop": why[c],
        }
        out.append(row)
        mg = f"{row['median_min_margin_nm']:10.3f}" if n_ok else f"{'-':>10s}"
        print(
            f"  {c[0]:9s} {c[1]:7.3g} {n_ok:>4d}/{len(reqs):<4d} {row['median_ms']:10.1f} {row['p90_ms']:7.1f} "
            f"{row['ratio']:5.2f}x {mg}  {why[c][:110]}"
        )
    write_results("disturbance_methods", out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
