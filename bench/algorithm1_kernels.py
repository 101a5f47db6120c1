"""Algorithm 1 with the compiled kernels against the numpy reference, side by side.

    python bench/algorithm1_kernels.py [--requests 60] [--repeats 3]

The same seeded requests near the paper example as bench/planner_latency.py (each from rest,
as the node plans them: the 1 kHz loop's own error in the bounds, mixed torque bounds), the
bare ``Algorithm1.plan`` call, interleaved per request: numpy, compiled, numpy, ... so that
the machine's load hits both alike. Printed per backend: median and p99 (ms), the ratio
numpy / compiled, and whether the verdicts agree on every request (execute / stop, and for a
stop the first reason's bound, interval and joint). The kernels are warmed up first and the
start-up cost printed. Writes bench/results/algorithm1_kernels.json.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import planner_latency as pl  # noqa: E402  (the same requests and the node's planner)

from volley_common import kernels  # noqa: E402
from volley_planner.algorithm1.warm_up import compilations, warm_up_kernels  # noqa: E402


def verdict(res) -> tuple:
    """What must agree between the backends: execute, or the first reason of a stop."""
    if res.feasible:
        return ("execute", res.motion_id)
    r = res.reasons[0] if res.reasons else None
    return ("stop",) + ((r.bound, r.interval, r.joint) if r is not None else ())


def run(n: int, repeats: int) -> dict:
    t0 = time.perf_counter()
    warmed = warm_up_kernels()
    startup = time.perf_counter() - t0
    signatures = compilations()
    op = pl.online_planner()
    inputs = [pl.online_input(op, req) for req in pl.requests(n)]
    ms = {"numpy": [], "compiled": []}
    verdicts = {"numpy": [], "compiled": []}
    for inp in inputs:
        for _ in range(repeats):
            for name in ("numpy", "compiled"):
                with kernels.use(name):
                    t = time.perf_counter()
                    res = op.planner.plan(inp)
                    ms[name].append((time.perf_counter() - t) * 1e3)
                if len(ms[name]) % repeats == 0:
                    verdicts[name].append(verdict(res))
    out = {name: pl.stats(v) for name, v in ms.items()}
    same = [a == b for a, b in zip(verdicts["numpy"], verdicts["compiled"])]
    out.update(
        requests=n,
        repeats=repeats,
        kernels_warmed=warmed,
        startup_s=startup,
        signatures_after_warm_up=signatures,
        signatures_after_plans=compilations(),
        verdicts_agree=int(sum(same)),
        executed=int(sum(v[0] == "execute" for v in verdicts["numpy"])),
        ratio_median=out["numpy"]["median_ms"] / out["compiled"]["median_ms"],
        ratio_p99=out["numpy"]["p99_ms"] / out["compiled"]["p99_ms"],
    )
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--requests", type=int, default=60)
    ap.add_argument("--repeats", type=int, default=3, help="timed plans per request and backend")
    args = ap.parse_args()
    r = run(args.requests, args.repeats)
    print(
        f"kernels: {r['kernels_warmed']} warmed up, {r['signatures_after_warm_up']} signatures, "
        f"start-up {r['startup_s']:.2f} s; after the plans {r['signatures_after_plans']} signatures"
    )
    for name in ("numpy", "compiled"):
        s = r[name]
        print(f"{name:>9}: median {s['median_ms']:7.2f} ms  p99 {s['p99_ms']:7.2f} ms  max {s['max_ms']:7.2f} ms")
    print(
        f"numpy / compiled: median {r['ratio_median']:.1f}x, p99 {r['ratio_p99']:.1f}x; verdicts agree on "
        f"{r['verdicts_agree']}/{r['requests']} ({r['executed']} executed)"
    )
    print(f"wrote {pl.write_results('algorithm1_kernels', r)}")
    return 0 if r["verdicts_agree"] == r["requests"] else 1


if __name__ == "__main__":
    np.seterr(all="ignore")
    raise SystemExit(main())
