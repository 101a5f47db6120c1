"""The paper's Fig. 12 measured here: one deformation step, spline vs LTE vs DMP (issue #3, part 7).

    python bench/deformation.py [--repeats 5] [--dmp-budget 40] [--sizes 100 1000 ...]

The motion is the paper's two-phase shape (Sec. V-D): rest -> hit with a velocity at t_h ->
rest, 3-D task space (x, y, φ), sampled at 1 ms; n_s samples means a motion of (n_s - 1) ms
with the hit in the middle. One "deformation step" moves the rest and hit states (positions
and velocities: n = 2, cubic spline part) and returns the n_s deformed samples:

  spline       deform_trajectory(...) + Deformation.apply(...): the general API, from boundary
               states to samples (volley_planner.deformation.deformation)
  spline_grid  GridDeformer.deform: the same with the per-sample Hermite/Vandermonde rows
               precomputed once per database motion (boundary times are those of the motion)
  lte_banded   Laplacian trajectory editing, eqs. 8-12: hard constraints eliminated, banded
               Cholesky (scipy.linalg.solveh_banded); the general sparse LTE solve
  lte_diff     the same least squares with the n-th differences as unknowns (O(n_s), exact)
  lte_kkt      the same least squares through the sparse KKT system (SuperLU)
  lte_dense    the same least squares solved densely (numpy.linalg.lstsq on the eliminated
               system), i.e. eq. 12's pseudo-inverse taken literally; only n_s <= --dense-max
  spline_coef  deform_trajectory alone: the deformed motion as a spline (coefficients), no
               sampling; independent of n_s
  dmp          movement-primitives DMPWithFinalVelocity, one per phase (the hit velocity is
               a final/start velocity): configure + open_loop. imitate() is learning, done
               once per motion beforehand and reported separately. DMP stops being run once
               its runs at one size took more than --dmp-budget seconds in total.

Methods are interleaved within each repeat so machine drift hits all alike; medians are
reported, ratios are against `spline` from the same run. Also times the deformation of a
1000-sample two-phase 3-D motion (coefficients + evaluation). Writes
bench/results/deformation.json and bench/results/deformation.png (log-log).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
try:
    import volley_planner  # noqa: F401  (workspace sourced, as `make bench` does)
except ImportError:  # plain checkout: use the sources
    sys.path.insert(0, str(HERE.parent / "ros_ws" / "src" / "volley_planner"))

from volley_planner.deformation.deformation import BoundaryConditions, GridDeformer, deform_trajectory  # noqa: E402
from volley_planner.deformation.lte import difference_operator, lte_deform, pinned_samples  # noqa: E402

DT = 1e-3
REST = np.array([1.3, 0.3, np.pi / 4])
HIT = np.array([1.1, 0.5, 0.64])


def original_motion(duration: float):
    """x_o(t, k): a smooth rest -> hit -> rest shape, time-scaled to `duration`."""
    amp = np.array([[-0.2, 0.2, -0.145]])  # rest + amp sin²(π τ) reaches the hit pose at τ = 1/2
    swing = np.array([[0.05, -0.04, 0.02]])  # adds a hit velocity through sin(2π τ)

    def x_o(t, k):
        tau = np.asarray(t, float)[:, None] / duration
        w = 2 * np.pi / duration
        # sin²(π τ) = (1 - cos(w t)) / 2
        c = np.cos(w * duration * tau + k * np.pi / 2) * w**k
        s = np.sin(w * duration * tau + k * np.pi / 2) * w**k
        base = (REST[None] if k == 0 else 0.0) + amp * (0.5 * (k == 0) - 0.5 * c)
        return base + swing * s

    return x_o


def problem(n_samples: int):
    """Samples, original, boundary conditions of the two-phase motion with n_samples at 1 ms."""
    t = np.arange(n_samples) * DT
    duration = t[-1]
    t_hit = t[(n_samples - 1) // 2]
    times = np.array([0.0, t_hit, duration])
    x_o = original_motion(duration)
    orig_states = np.stack([x_o(times, 0), x_o(times, 1)], axis=1)  # (3, 2, 3)
    rest_new = REST + np.array([0.05, -0.03, 0.1])
    hit_new = HIT + np.array([-0.08, 0.06, 0.05])
    v_hit = np.array([-1.0, 0.7, 0.0]) * min(1.0, 0.75 / max(duration, 1e-9))
    desired = np.stack(
        [np.stack([rest_new, hit_new, rest_new]), np.stack([np.zeros(3), v_hit, np.zeros(3)])], axis=1
    )  # (3, 2, 3)
    return t, times, x_o(t, 0), orig_states, BoundaryConditions(times, desired)


def lte_dense(t, x_o, cond, order=2):
    """Eq. 12 with a dense least-squares solve: min ||L Q|| over the free samples, Q pinned."""
    idx, val = pinned_samples(t, cond, order)
    lap = difference_operator(t.size, order, 1.0).toarray()
    free = np.setdiff1d(np.arange(t.size), idx)
    q = np.zeros_like(x_o)
    q[idx] = val - x_o[idx]
    q[free] = np.linalg.lstsq(lap[:, free], -lap[:, idx] @ q[idx], rcond=None)[0]
    return x_o + q


def make_methods(n_samples: int, with_dmp: bool, dense_max: int):
    t, times, x_o, orig_states, cond = problem(n_samples)
    grid = GridDeformer(times, t, 2)
    methods = {
        "spline": lambda: deform_trajectory(cond, orig_states, 2).apply(x_o, t),
        "spline_grid": lambda: grid.deform(x_o, cond.states, orig_states),
        "spline_coef": lambda: deform_trajectory(cond, orig_states, 2),
        "lte_banded": lambda: lte_deform(t, x_o, cond, 2, solver="banded"),
        "lte_diff": lambda: lte_deform(t, x_o, cond, 2, solver="differences"),
        "lte_kkt": lambda: lte_deform(t, x_o, cond, 2, solver="kkt"),
    }
    if n_samples <= dense_max:
        methods["lte_dense"] = lambda: lte_dense(t, x_o, cond)
    learn_s = None
    if with_dmp:
        from movement_primitives.dmp import DMPWithFinalVelocity

        i_hit = int(round(times[1] / DT))
        phases = [(slice(0, i_hit + 1), 0, 1), (slice(i_hit, n_samples), 1, 2)]
        dmps = []
        start = time.perf_counter()
        for sl, a, b in phases:
            tp = t[sl] - t[sl][0]
            dmp = DMPWithFinalVelocity(n_dims=3, execution_time=tp[-1], dt=DT, n_weights_per_dim=20)
            dmp.imitate(tp, x_o[sl])
            dmps.append((dmp, a, b))
        learn_s = time.perf_counter() - start
        lengths = [sl.stop - sl.start for sl, _, _ in phases]

        def run_dmp():
            out = []
            for k, (dmp, a, b) in enumerate(dmps):
                dmp.configure(
                    start_y=cond.states[a, 0],
                    start_yd=cond.states[a, 1],
                    start_ydd=np.zeros(3),
                    goal_y=cond.states[b, 0],
                    goal_yd=cond.states[b, 1],
                    goal_ydd=np.zeros(3),
                )
                _, y = dmp.open_loop()
                y = y[: lengths[k]]  # open_loop's float arange can add a sample past the goal
                out.append(y if k == 0 else y[1:])
            return np.concatenate(out)

        methods["dmp"] = run_dmp
    return methods, (t, times, x_o, cond), learn_s


def time_call(fn, min_batch_s: float = 2e-3) -> float:
    """Seconds per call: a batch of calls long enough to time reliably."""
    start = time.perf_counter()
    fn()
    once = time.perf_counter() - start
    number = max(1, int(min_batch_s / max(once, 1e-7)))
    if number == 1:
        return once
    start = time.perf_counter()
    for _ in range(number):
        fn()
    return (time.perf_counter() - start) / number


def boundary_error(samples, t, times, cond) -> float:
    """Max position error at the boundary samples (velocities by one-sided differences are too
    coarse to compare methods at 1e-3 level; positions are what a hit needs)."""
    idx = np.rint(times / DT).astype(int)
    return float(np.abs(samples[idx] - cond.states[:, 0]).max())


def bench_sizes(sizes, repeats, dmp_budget, dense_max):
    rows = {}
    dmp_on = True
    for n in sizes:
        methods, (t, times, x_o, cond), learn_s = make_methods(n, dmp_on, dense_max)
        results = {m: [] for m in methods}
        ref = methods["spline"]()
        accuracy = {}
        for m, fn in methods.items():
            if m not in ("dmp", "spline_coef"):
                y = fn()
                accuracy[m] = {
                    "boundary_pos_err": boundary_error(y, t, times, cond),
                    "max_dev_from_spline": float(np.abs(y - ref).max()),
                }
        dmp_spent = 0.0
        for rep in range(repeats):
            for m, fn in methods.items():
                if m == "dmp":
                    if rep > 0 and dmp_spent > dmp_budget:
                        continue
                    start = time.perf_counter()
                    y = fn()
                    results[m].append(time.perf_counter() - start)
                    dmp_spent += results[m][-1]
                    if rep == 0:
                        accuracy[m] = {
                            "boundary_pos_err": boundary_error(y, t, times, cond),
                            "max_dev_from_spline": float(np.abs(y - ref).max()),
                        }
                else:
                    results[m].append(time_call(fn))
        rows[n] = {
            "median_s": {m: statistics.median(v) for m, v in results.items() if v},
            "runs_s": results,
            "accuracy": accuracy,
            "dmp_imitate_s": learn_s,
        }
        med = rows[n]["median_s"]
        line = f"{n:>7d} " + " ".join(f"{med[m] * 1e3:>11.3f}" if m in med else f"{'-':>11s}" for m in COLUMNS)
        line += "   " + " ".join(
            f"{med[m] / med['spline']:>8.0f}x" if m in med else f"{'-':>9s}"
            for m in ("lte_banded", "lte_diff", "lte_dense", "dmp")
        )
        print(line, flush=True)
        if dmp_on and dmp_spent > dmp_budget:
            print(
                f"        (DMP took {dmp_spent:.1f} s at n_s={n} > budget {dmp_budget:.0f} s: not run at larger sizes)",
                flush=True,
            )
            dmp_on = False
    return rows


COLUMNS = ("spline", "spline_grid", "spline_coef", "lte_banded", "lte_diff", "lte_kkt", "lte_dense", "dmp")


def bench_1000(calls: int):
    """Deformation of a 1000-sample two-phase 3-D cubic motion: per-call medians (µs)."""
    t = np.arange(1000) * DT
    times = np.array([0.0, 0.375, t[-1]])
    x_o = original_motion(t[-1])(t, 0)
    orig = np.stack([original_motion(t[-1])(times, k) for k in range(2)], axis=1)
    _, _, _, _, cond = problem(1000)
    cond = BoundaryConditions(times, cond.states)
    grid = GridDeformer(times, t, 2)
    cases = {
        "grid_deform (coefficients + 1000 samples, precomputed grid)": lambda: grid.deform(x_o, cond.states, orig),
        "deform_trajectory + apply (general API)": lambda: deform_trajectory(cond, orig, 2).apply(x_o, t),
        "deform_trajectory only (coefficients)": lambda: deform_trajectory(cond, orig, 2),
    }
    out = {}
    for name, fn in cases.items():
        for _ in range(50):
            fn()  # warm up
        samples = []
        for _ in range(calls):
            start = time.perf_counter_ns()
            fn()
            samples.append(time.perf_counter_ns() - start)
        out[name] = {"median_us": statistics.median(samples) / 1e3, "p90_us": float(np.percentile(samples, 90)) / 1e3}
    return out


def plot(rows, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    labels = {
        "spline": "spline deformation (general API)",
        "spline_grid": "spline deformation (precomputed grid)",
        "lte_banded": "LTE, banded Cholesky",
        "lte_diff": "LTE, n-th differences",
        "lte_kkt": "LTE, sparse KKT (SuperLU)",
        "dmp": "DMP with final velocity",
        "spline_coef": "spline coefficients only (no sampling)",
        "lte_dense": "LTE, dense least squares (eq. 12 literally)",
    }
    for m in COLUMNS:
        pts = [(n, r["median_s"][m]) for n, r in rows.items() if m in r["median_s"]]
        if pts:
            x, y = zip(*pts)
            ax.loglog(x, y, marker="o", label=labels[m])
    ax.set_xlabel("number of samples n_s (1 ms)")
    ax.set_ylabel("time per deformation step [s] (median)")
    ax.set_title("Fig. 12 here: two-phase 3-D cubic deformation")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[100, 316, 1000, 3162, 10000, 31623, 100000])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument(
        "--dmp-budget",
        type=float,
        default=40.0,
        help="stop repeating DMP at a size after this many seconds; skip larger sizes",
    )
    ap.add_argument("--calls-1000", type=int, default=5000)
    ap.add_argument("--dense-max", type=int, default=1000, help="largest n_s for the dense LTE solve (O(n_s^3))")
    args = ap.parse_args(argv)

    print(f"medians of {args.repeats} repeats, ms per deformation step; ratios vs `spline`")
    print(
        f"{'n_s':>7s} "
        + " ".join(f"{m:>11s}" for m in COLUMNS)
        + "   "
        + " ".join(f"{m + '/spl':>9s}" for m in ("lte_bnd", "lte_dif", "lte_dns", "dmp"))
    )
    rows = bench_sizes(args.sizes, args.repeats, args.dmp_budget, args.dense_max)

    print("\naccuracy (m): max |position - desired| at the boundary samples; max |x - spline|")
    for n, r in rows.items():
        acc = r["accuracy"]
        print(
            f"{n:>7d} "
            + "  ".join(
                f"{m}: {a['boundary_pos_err']:.1e}/{a['max_dev_from_spline']:.1e}"
                for m, a in acc.items()
                if m != "spline"
            )
        )
    print(
        "(LTE's O(Δt) deviation is its one-sided derivative constraints; at large n_s the banded and"
        " KKT solves add the normal equations' conditioning ~ (n_s/π)^4 on top)"
    )

    one_k = bench_1000(args.calls_1000)
    print(f"\n1000-sample two-phase 3-D cubic deformation, median of {args.calls_1000} calls (goal < 50 µs):")
    for name, v in one_k.items():
        print(f"  {v['median_us']:8.1f} µs (p90 {v['p90_us']:.1f})  {name}")

    goals = {}
    if 10000 in rows:
        med = rows[10000]["median_s"]
        goals = {
            "lte_over_spline_at_1e4": {m: med[m] / med["spline"] for m in ("lte_banded", "lte_diff", "lte_kkt")},
            "lte_over_spline_coef_at_1e4": {
                m: med[m] / med["spline_coef"] for m in ("lte_banded", "lte_diff", "lte_kkt")
            },
            "dmp_over_spline_at_1e4": med["dmp"] / med["spline"] if "dmp" in med else None,
            "lte_over_spline_grid_at_1e4": {
                m: med[m] / med["spline_grid"] for m in ("lte_banded", "lte_diff", "lte_kkt")
            },
            "dmp_over_spline_grid_at_1e4": med["dmp"] / med["spline_grid"] if "dmp" in med else None,
        }
        lte = min(goals["lte_over_spline_at_1e4"].values())
        print(
            f"\nat n_s = 10^4: fastest LTE / spline = {lte:.0f}x (goal >= 100x), "
            f"DMP / spline = {goals['dmp_over_spline_at_1e4'] or float('nan'):.0f}x (goal >= 1000x)"
        )
        print(
            f"               fastest LTE / spline_grid = {min(goals['lte_over_spline_grid_at_1e4'].values()):.0f}x, "
            f"fastest LTE / spline_coef = {min(goals['lte_over_spline_coef_at_1e4'].values()):.0f}x"
        )

    (HERE / "results").mkdir(exist_ok=True)
    result = {
        "machine": {
            "python": platform.python_version(),
            "cpu_count": os.cpu_count(),
            "numpy": np.__version__,
            "platform": platform.platform(),
        },
        "config": vars(args),
        "dt_s": DT,
        "order": 2,
        "dim": 3,
        "phases": 2,
        "sizes": {str(n): r for n, r in rows.items()},
        "deformation_1000": one_k,
        "goals": goals,
        "notes": [
            "spline_grid excludes GridDeformer construction (once per database motion)",
            "spline_coef returns the spline (coefficients), not samples",
            f"lte_dense only for n_s <= {args.dense_max} (O(n_s^3))",
            "dmp excludes imitate() (learning, once per motion); see dmp_imitate_s",
            f"dmp is not run at sizes after one whose runs took > {args.dmp_budget} s",
        ],
    }
    (HERE / "results" / "deformation.json").write_text(json.dumps(result, indent=1))
    plot(rows, HERE / "results" / "deformation.png")
    print(f"wrote {HERE / 'results' / 'deformation.json'} and deformation.png")


if __name__ == "__main__":
    main()
