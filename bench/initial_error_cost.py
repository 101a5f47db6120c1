"""What certifying a plan from a measured tracking error costs Algorithm 1 (issue #6).

    python bench/initial_error_cost.py [--requests 30]

The deformation planner certifies a re-deformation from the controller's measured tracking
error (online_planner, *Inherited tracking error*). Side by side in one process, on the same
seeded requests as bench/planner_latency.py (each planned from rest, so every case runs the
same motions), the bare ``Algorithm1.plan`` call:

1. zero initial error (the baseline: the certificate's zero-error path);
2. a typical inherited error (1 mrad, 20 mrad/s per joint) through the direct bound, the free
   response of the error dynamics (torque_bounds._certified_errors);
3. the largest one seen at a re-deformation's start in a 30 s rally (0.3 / 1.1 / 3.5 mrad,
   8 / 50 / 180 mrad/s);
4. case 2 through the general certificate loop (forced by a 1e-300 Nm disturbance): what
   the direct bound saves.

Prints medians, p90 and ratios to case 1; writes bench/results/initial_error_cost.json.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from planner_latency import from_rest_input, requests, timing, write_results

from volley_description import load_cell
from volley_planner.algorithm1 import algorithm1 as a1
from volley_planner.database.motion_database import MotionDatabase
from volley_planner.bounds.torque_bounds import Disturbance

TYPICAL = (np.full(3, 1e-3), np.full(3, 0.02))
LARGEST = (np.array([0.3e-3, 1.1e-3, 3.5e-3]), np.array([0.008, 0.05, 0.18]))
CASES = {
    "zero error": Disturbance(),
    "typical error, direct bound": Disturbance(initial_error=TYPICAL),
    "largest error, direct bound": Disturbance(initial_error=LARGEST),
    "typical error, general loop": Disturbance(tau_dist=1e-300, initial_error=TYPICAL),
}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--requests", type=int, default=30)
    args = ap.parse_args()
    planner = a1.Algorithm1(MotionDatabase.load(), load_cell())
    ms = {name: [] for name in CASES}
    feasible = {name: 0 for name in CASES}
    for i, req in enumerate(requests(args.requests)):
        for name, dist in CASES.items():  # interleaved: the machine is shared
            inp = from_rest_input(planner, req, disturbance=dist)
            t0 = time.perf_counter()
            r = planner.plan(inp)
            ms[name].append((time.perf_counter() - t0) * 1e3)
            feasible[name] += bool(r.feasible)
        print(f"  request {i + 1}/{args.requests}", end="\r", flush=True)
    base = float(np.median(ms["zero error"]))
    out = {}
    print(f"\nAlgorithm 1, {args.requests} requests from rest (bare call, ms):")
    for name in CASES:
        s = out[name] = {**timing(ms[name], base), "feasible": feasible[name]}  # ratio: to zero error
        print(
            f"  {name:30s} median {s['median_ms']:6.1f}  p90 {s['p90_ms']:6.1f}  "
            f"x{s['ratio']:4.2f}  feasible {feasible[name]}/{args.requests}"
        )
    write_results("initial_error_cost", out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
