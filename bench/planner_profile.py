"""Where Algorithm 1 spends its time (issue #6: the p99 <= 3 ms goal).

    python bench/planner_profile.py [--requests 60] [--top 25]

Plans the seeded requests of ``bench/planner_latency.py`` (near the paper example, each from
rest) with the bare ``Algorithm1.plan`` call as the node runs it (the 1 kHz loop's own error
in the bounds, volley_planner.bounds.sampled_loop), times them, then plans them again under
cProfile and prints, per phase of ``plan``, the share of the profiled time and the calls per
plan, followed by the top functions by cumulative time. The phase shares are ratios within
one profiled run (cProfile slows every call alike), so they hold on a busy machine too; the
timed figures do not.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import planner_latency as pl  # noqa: E402  (the same requests)


#: phases of Algorithm1.plan: (label, module file, function name)
PHASES = [
    ("certify (bounds + refinement)", "algorithm1.py", "_certify"),
    ("  kinematic bounds (eqs. 19, 24-26)", "kinematic_bounds.py", "kinematic_bounds"),
    ("  torque bounds", "certify.py", "candidate_torque_bounds"),
    ("1 ms samples + necessary check", "algorithm1.py", "_samples"),
    ("deformation (Sec. III)", "motions.py", "deform"),
]


def inputs(n: int) -> tuple:
    op = pl.online_planner()
    return op.planner, [pl.online_input(op, req) for req in pl.requests(n)]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--requests", type=int, default=60)
    ap.add_argument("--top", type=int, default=25, help="functions listed by cumulative time")
    a = ap.parse_args()
    planner, inps = inputs(a.requests)
    ms = []
    for inp in inps:
        t0 = time.perf_counter()
        planner.plan(inp)
        ms.append((time.perf_counter() - t0) * 1e3)
    print(
        f"bare Algorithm1.plan, {len(ms)} requests: median {np.median(ms):.2f} ms, "
        f"p99 {np.percentile(ms, 99):.2f} ms (goal p99 <= 3 ms)"
    )
    prof = cProfile.Profile()
    prof.enable()
    for inp in inps:
        planner.plan(inp)
    prof.disable()
    st = pstats.Stats(prof)
    total = sum(v[3] for k, v in st.stats.items() if k[2] == "plan" and k[0].endswith("algorithm1.py"))
    calls = sum(v[1] for v in st.stats.values())
    print(f"profiled: {total * 1e3 / len(inps):.2f} ms per plan, {calls / len(inps):.0f} Python-level calls per plan")
    for label, fname, func in PHASES:
        hit = [(v[1], v[3]) for k, v in st.stats.items() if k[0].endswith(fname) and k[2] == func]
        n, cum = (sum(h[0] for h in hit), sum(h[1] for h in hit)) if hit else (0, 0.0)
        print(f"  {label:38s} {100 * cum / total:5.1f} %   {n / len(inps):.2f} calls per plan")
    buf = io.StringIO()
    pstats.Stats(prof, stream=buf).sort_stats("cumulative").print_stats(a.top)
    print(buf.getvalue())
    return 0


if __name__ == "__main__":
    sys.exit(main())
