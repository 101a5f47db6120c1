"""Where the torque bound's width comes from (issue "The certificate covers all the robot
does", part 0).

    python bench/bound_tightness.py [--requests 10] [--method mixed]

For the seeded requests of ``bench/planner_latency.py`` (near the paper example, from rest),
each plan Algorithm 1 certifies as the node runs it is bounded again on its own grid, adding
one term at a time (eqs. 27-39):

  nominal     the reference boxes alone ([q_d], [qd_d], [qdd_d]: the kinematic bounds)
  + loop      the 1 kHz loop's own error (sampled_loop, what the node certifies)
  + contact   a contact as tight as the paper's (Fig. 16c: deviation 0.065 of a 2 Nm
              centre): the shipped model's centre J^T F_c fed forward over its window, a
              radius of 3.25 % of that centre as the disturbance of eq. 27
  + d         a persistent |tau_d| <= 0.065 Nm on every joint (Fig. 16c's deviation)
  + dM        a +-1 % uncertainty of every link's mass and inertia (|Delta M_ij| from the
              magnitudes of the inertial constants, eq. 28)

and beside them ``shipped box``: the loop and the shipped contact model as it is
(deformation_planner.yaml, ``contact_box``: its centre fed forward, half its box, 0 to
contact_force, as the radius).

Per step: how many plans keep a tracking-error certificate and how many of those stay within
tau_nom (the plan would still be executed on that grid), and per joint the torque radius (half the width of
[tau]) at the worst interval, its median over the intervals and the largest in the contact
window, with each term's share of the final radius in the window (the increments of the
medians over the plans). Side by side, as the baseline, the same
disturbances with the analytic method (eq. 31, [M^-1] per element) instead of ``--method``,
which tells the [M^-1] enclosure's share apart. Writes bench/results/bound_tightness.json.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import planner_latency as pl  # noqa: E402  (the same requests and the node's planner)

from volley_planner.bounds.torque_bounds import (  # noqa: E402
    TORQUE_BOUND_METHODS,
    ContactDisturbance,
    Disturbance,
)
from volley_planner.bounds.contact_torque import contact_torque_from_force  # noqa: E402
from volley_planner.online.online_planner import contact_box  # noqa: E402

STEPS = ("nominal", "+ loop", "+ contact", "+ d", "+ dM")
SIDE = "shipped box"  # beside the chain: the loop and the shipped contact box alone
D_PAPER = 0.065  # Nm, Fig. 16c
PAPER_RATIO = 0.065 / 2.0  # Fig. 16c: deviation / centre of the contact torque
MASS_REL = 0.01


def mass_uncertainty(dyn, rel: float) -> np.ndarray:
    """(3, 3) bound of |Delta M_ij| when every alpha and beta of M (eq. 21) is off by ``rel``:
    ``rel`` times the sum of the magnitudes of the constants in each entry (armature exact)."""
    a1, a2, a3 = np.abs(np.asarray(dyn.alpha, float))
    b12, b23, b13 = np.abs(np.asarray(dyn.beta, float))
    m = np.array(
        [
            [a1 + a2 + a3 + 2 * (b12 + b23 + b13), a2 + a3 + b12 + 2 * b23 + b13, a3 + b23 + b13],
            [0.0, a2 + a3 + 2 * b23, a3 + b23],
            [0.0, 0.0, a3],
        ]
    )
    m = np.triu(m) + np.triu(m, 1).T
    return rel * m


def disturbances(res, inp, planner, cfg) -> tuple[dict, tuple]:
    """The steps' (Disturbance, loop) on the plan's grid, and the contact window."""
    kin = res.kinematics
    loop = res.loop_error.on_grid(kin.grid.times) if res.loop_error is not None else None
    box = contact_box(float(inp.hit_state.x[2]), cfg)
    centre, radius = contact_torque_from_force(kin, planner.arm.l, box.force_lo, box.force_hi, box.angle_margin)
    th = float(inp.t_hit)
    window = (th - box.before, th + box.after)
    shipped = ContactDisturbance(*window, centre, radius)
    tight = ContactDisturbance(*window, centre, PAPER_RATIO * np.abs(centre))
    dm = mass_uncertainty(planner.dyn, MASS_REL)
    steps = {
        "nominal": (Disturbance(), None),
        "+ loop": (Disturbance(), loop),
        "+ contact": (Disturbance(contact=tight), loop),
        "+ d": (Disturbance(np.full(3, D_PAPER), tight), loop),
        "+ dM": (Disturbance(np.full(3, D_PAPER), tight, dm), loop),
        SIDE: (Disturbance(contact=shipped), loop),
    }
    return steps, window


WHERE = ("worst", "median", "contact")


def radii(tb, kin, window) -> dict:
    """Per joint: the torque radius at the worst interval, its median over the intervals,
    and the largest inside the contact window."""
    rad = 0.5 * (tb.tau.hi - tb.tau.lo)
    a, b = kin.grid.times[:-1], kin.grid.times[1:]
    inside = (a <= window[1]) & (b >= window[0])
    return {"worst": rad.max(axis=0), "median": np.median(rad, axis=0), "contact": rad[inside].max(axis=0)}


def run(n: int, method: str) -> dict:
    op = pl.online_planner()
    planner, cfg = op.planner, op.config
    rows = {m: {s: [] for s in (*STEPS, SIDE)} for m in (method, "analytic")}
    certified = {m: {s: 0 for s in (*STEPS, SIDE)} for m in rows}
    within = {m: {s: 0 for s in (*STEPS, SIDE)} for m in rows}
    plans = 0
    for req in pl.requests(n):
        inp = pl.online_input(op, req)
        res = planner.plan(inp)
        if not res.feasible:
            continue
        plans += 1
        kin = res.kinematics
        steps, window = disturbances(res, inp, planner, cfg)
        for step, (dist, loop) in steps.items():
            for m in rows:
                tb = TORQUE_BOUND_METHODS[m](kin, planner.dyn, planner.gains, dist, loop=loop)
                certified[m][step] += int(tb.certified)
                within[m][step] += int(tb.certified and bool(tb.feasible(planner.tau_nom).all()))
                if tb.certified:
                    rows[m][step].append(radii(tb, kin, window))
        print(f"\r{plans} plans bounded", end="", file=sys.stderr, flush=True)
    print(file=sys.stderr)
    return {"plans": plans, "certified": certified, "within": within, "rows": rows}


def median(rows, where: str) -> np.ndarray:
    return np.median([r[where] for r in rows], axis=0) if rows else np.full(3, np.nan)


def report(out: dict, method: str) -> dict:
    summary = {"plans": out["plans"], "methods": {}}
    for m, steps in out["rows"].items():
        print(f"\n{m} bounds, {out['plans']} certified plans; torque radius per joint (Nm), median over plans:")
        print(
            f"  {'step':11s} {'certified':>9s} {'<= tau_nom':>10s}  {'worst interval':>23s}  {'median interval':>23s}  "
            f"{'contact window':>23s}"
        )
        table = {}
        for s in (*STEPS, SIDE):
            cols = [median(steps[s], w) for w in WHERE]
            cert, ok = out["certified"][m][s], out["within"][m][s]
            table[s] = {"certified": cert, "within_tau_nom": ok, **{w: c.tolist() for w, c in zip(WHERE, cols)}}
            txt = "  ".join(" ".join(f"{v:7.3f}" for v in c) for c in cols)
            print(f"  {s:11s} {cert:4d}/{out['plans']:<4d} {ok:5d}/{out['plans']:<4d}  {txt}")
        last = next((s for s in reversed(STEPS) if steps[s]), None)
        if last is not None:
            final = median(steps[last], "contact")
            prev = np.zeros(3)
            shares = {}
            for s in STEPS[: STEPS.index(last) + 1]:
                cur = median(steps[s], "contact")
                shares[s] = ((cur - prev) / np.where(final > 0, final, np.nan)).tolist()
                prev = cur
            print(f"  share of the final radius in the contact window ({last}) per step and joint:")
            for s, v in shares.items():
                print(f"    {s:10s} " + " ".join(f"{x:7.1%}" for x in v))
            table["shares"] = shares
        summary["methods"][m] = table
    return summary


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--requests", type=int, default=10)
    ap.add_argument("--method", default="mixed", choices=sorted(TORQUE_BOUND_METHODS))
    a = ap.parse_args()
    summary = report(run(a.requests, a.method), a.method)
    (HERE / "results").mkdir(exist_ok=True)
    (HERE / "results/bound_tightness.json").write_text(json.dumps(summary, indent=1))
    print("\nwrote bench/results/bound_tightness.json")
    return 0


if __name__ == "__main__":
    sys.exit(main())
