"""Time and tightness of the three torque-bound methods (issue #3 part 7; the paper's Fig. 17).

    python bench/bounds.py [--repeats 100] [--seed 0]

The paper-like two-phase motion (rest -> hit at t_h = 0.375 s -> rest at 1.0 s, deformed to
a new hit state; 68 intervals of the superimposed grid) with |tau_dist,i| <= 0.01 Nm.
Measured in one run, interleaved so machine drift hits all alike, ``--repeats`` times each:

  kinematic   eqs. 24-26: Bernstein bounds of x_s, sums with the precomputed x_o bounds,
              interval IK, [J^-1], [qd_d], [qdd_d] (the online part per deformation)
  analytic    eqs. 30-33 (adj/det [M^-1])             } torque bounds for the whole
  mixed       eqs. 38-39 (Rohn lambda_min)            } motion, given the kinematic
  inf_norm    eqs. 34-37                              } bounds
  sampled     baseline: IK + inverse dynamics at every 1 ms sample (a point check that
              certifies nothing between the samples)

Tightness: a batch of ``--repeats`` closed-loop runs (CT + PD on the exact model, disturbance
laws inside the assumed interval, bounds_validation.disturbance_laws) gives the true maximum
|tau_i| of each run; tightness = bound / true maximum per method and joint (median over runs),
and the deviation bound - true maximum in Nm (Fig. 17b). Prints medians and ratios; writes
bench/results/bounds.json.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
try:
    import volley_planner  # noqa: F401  (installed workspace)
except ImportError:  # plain source tree
    for pkg in ("volley_description", "volley_planner"):
        sys.path.insert(0, str(HERE.parent / "ros_ws" / "src" / pkg))

from volley_description import load_cell  # noqa: E402
from volley_planner.bounds.arm_dynamics import ArmDynamics  # noqa: E402
from volley_planner.bounds.bounds_validation import (
    disturbance_laws,
    paper_like_motion,
    sample_true_motion,  # noqa: E402
    simulate_ct_pd,
)
from volley_planner.bounds.kinematic_bounds import OriginalBounds, kinematic_bounds  # noqa: E402
from volley_planner.bounds.torque_bounds import TORQUE_BOUND_METHODS, Disturbance, PDGains  # noqa: E402

TAU_DIST = 0.01
GOAL_MIXED_S = 1e-3


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=str(HERE / "results" / "bounds.json"))
    args = ap.parse_args(argv)

    cell = load_cell()
    arm, dyn, gains = cell.kinematics(), ArmDynamics.from_cell(cell), PDGains()
    motion = paper_like_motion()
    original = OriginalBounds.precompute(motion.original, subdivisions=2)  # offline (eq. 19)
    dist = Disturbance(tau_dist=TAU_DIST)
    grids = [motion.deformation_grid]
    kin = kinematic_bounds(arm, original, motion.spline, extra_grids=grids)
    t_samples = np.arange(0.0, motion.t_final + 1e-9, 1e-3)

    def run_kinematic():
        return kinematic_bounds(arm, original, motion.spline, extra_grids=grids)

    def run_sampled():
        return sample_true_motion(arm, dyn, motion.deformed, t_samples).tau

    jobs = {"kinematic": run_kinematic, "sampled": run_sampled}
    for name, fn in TORQUE_BOUND_METHODS.items():
        jobs[name] = (lambda f: lambda: f(kin, dyn, gains, dist))(fn)
    for fn in jobs.values():  # warm-up (caches, first-call costs)
        fn()
    times = {name: [] for name in jobs}
    order = list(jobs)
    for _ in range(args.repeats):
        for name in order:
            t0 = time.perf_counter()
            jobs[name]()
            times[name].append(time.perf_counter() - t0)
        order = order[1:] + order[:1]

    med = {k: float(np.median(v)) for k, v in times.items()}
    q = {k: [float(np.percentile(v, 25)), float(np.percentile(v, 75))] for k, v in times.items()}
    print(
        f"bounds of the paper-like motion: {kin.grid.n_intervals} intervals, |tau_dist| <= {TAU_DIST} Nm, "
        f"{args.repeats} repetitions (median, [25 %, 75 %])"
    )
    for k in jobs:
        print(
            f"  {k:10s} {med[k] * 1e6:9.1f} us  [{q[k][0] * 1e6:8.1f}, {q[k][1] * 1e6:8.1f}]  "
            f"= {med[k] / med['mixed']:5.2f} x mixed"
        )
    ok = med["mixed"] < GOAL_MIXED_S
    print(
        f"  goal: mixed bounds for the whole motion < 1 ms median: {'met' if ok else 'NOT met'} "
        f"({med['mixed'] * 1e3:.3f} ms); kinematic + mixed = {(med['kinematic'] + med['mixed']) * 1e3:.3f} ms; "
        f"sampled point check / mixed = {med['sampled'] / med['mixed']:.2f}"
    )

    # tightness against closed-loop runs with disturbances inside the interval
    res = simulate_ct_pd(
        arm, dyn, motion.deformed, disturbance_laws(TAU_DIST, args.repeats, seed=args.seed), args.repeats, gains
    )
    true_max = np.abs(res.tau).max(axis=0)  # (runs, 3)
    k = kin.grid.interval_of(res.t)
    tight, dev, contained = {}, {}, {}
    for name, fn in TORQUE_BOUND_METHODS.items():
        tb = fn(kin, dyn, gains, dist)
        bound = tb.tau.mag.max(axis=0)  # (3,)
        tight[name] = np.median(bound[None, :] / true_max, axis=0).tolist()
        dev[name] = np.median(bound[None, :] - true_max, axis=0).tolist()
        contained[name] = bool(
            np.all((res.tau >= tb.tau.lo[k][:, None] - 1e-9) & (res.tau <= tb.tau.hi[k][:, None] + 1e-9))
            and np.all(np.abs(res.e) <= tb.e[k][:, None] * (1 + 1e-6) + 1e-12)
        )
    print(
        f"tightness over {args.repeats} closed-loop runs: bound / true max |tau_i| (median), "
        "deviation bound - true max [Nm]"
    )
    print("  method       j1     j2     j3      dev j1  dev j2  dev j3   contained")
    for name in TORQUE_BOUND_METHODS:
        print(
            f"  {name:9s} "
            + " ".join(f"{v:6.2f}" for v in tight[name])
            + "   "
            + " ".join(f"{v:7.2f}" for v in dev[name])
            + f"   {contained[name]}"
        )
    print(f"  true max |tau| (median over runs): {np.median(true_max, axis=0).round(3).tolist()} Nm")

    out = {
        "motion": {"n_intervals": int(kin.grid.n_intervals), "t_hit": motion.t_hit, "t_final": motion.t_final},
        "tau_dist": TAU_DIST,
        "repeats": args.repeats,
        "time_s": {"median": med, "iqr": q, "all": {k: list(map(float, v)) for k, v in times.items()}},
        "ratio_to_mixed": {k: med[k] / med["mixed"] for k in med},
        "goal_mixed_below_1ms": ok,
        "tightness_median": tight,
        "deviation_median_Nm": dev,
        "closed_loop_contained": contained,
        "true_max_tau_median": np.median(true_max, axis=0).tolist(),
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "machine": platform.machine(),
    }
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=1))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
