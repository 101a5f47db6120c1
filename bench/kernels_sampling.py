"""numpy vs compiled: the 1 ms sampling, its necessary check, the deformation, the loop error.

    python bench/kernels_sampling.py [--requests 20] [--repeat 5]

The seeded requests of ``bench/planner_latency.py`` (near the paper example, from rest) on
the planner as the node builds it (the 1 kHz loop's own error with the trajectory's point
period). Per request the database's first motion is re-timed once; then, side by side in
this process, each function is called under ``kernels.use("numpy")`` and
``kernels.use("compiled")`` (after the kernels' warm-up): ``motions.deform`` (eqs. 13-14),
``motions.sample`` (x_d, IK, J^-1, eq. 21 every 1 ms), ``violations.sample_violations``,
``sampled_loop.sampled_loop_error`` and ``LoopError.on_grid``. Prints per-call median and p99
(us) of both and the median ratio (the machine may be shared: read the ratios).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "ros_ws" / "src" / "volley_planner"))  # the source tree, not the install
import planner_latency as pl  # noqa: E402  (the same requests)

from volley_description import load_cell  # noqa: E402
from volley_common import kernels  # noqa: E402
from volley_planner.algorithm1 import algorithm1 as a1  # noqa: E402
from volley_planner.algorithm1 import motions, sample_kernels  # noqa: E402
from volley_planner.algorithm1.violations import sample_violations  # noqa: E402
from volley_planner.bounds import loop_kernels  # noqa: E402
from volley_planner.bounds.kinematic_bounds import superimposed_grid  # noqa: E402
from volley_planner.bounds.sampled_loop import SampledLoop, sampled_loop_error  # noqa: E402
from volley_planner.database.motion_database import MotionDatabase  # noqa: E402
from volley_planner.deformation import kernels as deformation_kernels  # noqa: E402
from volley_planner.online.config import OnlineConfig  # noqa: E402


def planner() -> a1.Algorithm1:
    """Algorithm 1 with the sampled loop as ``online.build.planner_from_parameters`` makes it."""
    cfg = OnlineConfig()
    return a1.Algorithm1(
        MotionDatabase.load(), load_cell(), sampled_loop=SampledLoop(point_period=cfg.trajectory_point_period)
    )


def calls(p: a1.Algorithm1, inp) -> dict:
    """name -> zero-argument call of the function on the database's first motion."""
    m = p.motions[0]
    pp, _, scale = motions.retime(m, inp)
    rest = p._rest_pose(inp)
    with kernels.use("numpy"):
        motion, _ = motions.deform(m, inp, pp, scale, rest)
        _, joints = motions.sample(motion, p.params, p.dyn, p.dt)
        loop = sampled_loop_error(
            joints.t, joints.q, joints.qd, joints.qdd, p.gains, p.dyn, p.sampled_loop, t_hit=float(inp.t_hit)
        )
    grid = superimposed_grid(motion.original.breakpoints, motion.times)
    return {
        "deform (eqs. 13-14)": lambda: motions.deform(m, inp, pp, scale, rest),
        "sample (1 ms: x_d, IK, J^-1, tau)": lambda: motions.sample(motion, p.params, p.dyn, p.dt),
        "sample_violations": lambda: sample_violations(m.name, joints, grid, p.limits, p.tau_nom),
        "sampled_loop_error": lambda: sampled_loop_error(
            joints.t, joints.q, joints.qd, joints.qdd, p.gains, p.dyn, p.sampled_loop, t_hit=float(inp.t_hit)
        ),
        "LoopError.on_grid": lambda: loop.on_grid(grid.times),
    }


def timed(fn, repeat: int) -> list[float]:
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        out.append((time.perf_counter() - t0) * 1e6)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--requests", type=int, default=20)
    ap.add_argument("--repeat", type=int, default=5, help="calls per request and backend")
    a = ap.parse_args()
    n_kernels = sum(mod.warm_up() for mod in (sample_kernels, deformation_kernels, loop_kernels))
    p = planner()
    us: dict = {}
    for req in pl.requests(a.requests):
        for name, fn in calls(p, pl.from_rest_input(p, req)).items():
            for backend in ("numpy", "compiled"):
                with kernels.use(backend):
                    fn()  # first call outside the timing
                    us.setdefault(name, {}).setdefault(backend, []).extend(timed(fn, a.repeat))
    print(f"{n_kernels} kernels warmed up; {a.requests} requests x {a.repeat} calls per backend (us per call)")
    print(f"{'function':36s} {'numpy med':>10s} {'p99':>8s} {'compiled med':>13s} {'p99':>8s} {'ratio':>7s}")
    total = {"numpy": 0.0, "compiled": 0.0}
    for name, by in us.items():
        med = {b: float(np.median(v)) for b, v in by.items()}
        p99 = {b: float(np.percentile(v, 99)) for b, v in by.items()}
        for b in total:
            total[b] += med[b]
        print(
            f"{name:36s} {med['numpy']:10.1f} {p99['numpy']:8.1f} {med['compiled']:13.1f} "
            f"{p99['compiled']:8.1f} {med['numpy'] / med['compiled']:6.1f}x"
        )
    print(
        f"{'sum of medians':36s} {total['numpy']:10.1f} {'':8s} {total['compiled']:13.1f} {'':8s} "
        f"{total['numpy'] / total['compiled']:6.1f}x"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
