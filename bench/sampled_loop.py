"""The 1 kHz loop's own tracking error in the torque bounds (volley_planner.bounds.sampled_loop).

    python bench/sampled_loop.py [--requests 30]

For the seeded requests of ``bench/planner_latency.py`` (near the paper example, from rest),
and for each a re-deformation 0.1 s into it (hit moved 1 cm, from the first plan's desired
state), plans side by side with the continuous-time loop alone (the baseline) and with the
sampled loop, as the node runs it (5 ms points). Each certified plan is then tracked on the
cell's MuJoCo model by CT + PD on the Pinocchio model, every 1 ms with the torque held,
through the controller's own interpolation of the points (volley_control.reference), and
every commanded torque (but the plan's last sample, where the controller already holds
rest) is compared with its interval's certified bound. Prints, per variant: plans certified,
torque samples outside their bound and the worst excess, the smallest slack to a bound,
the PD torque (command minus nominal inverse dynamics), the torque margin to tau_nom and the
bare plan time, as ratios against the baseline.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import planner_profile as pp  # noqa: E402  (the same requests)

from volley_description import load_cell  # noqa: E402
from volley_description.arm_model import build_arm_model  # noqa: E402
from volley_planner.algorithm1 import algorithm1 as a1
from volley_planner.database.motion_database import MotionDatabase  # noqa: E402
from volley_planner.online.config import OnlineConfig
from volley_planner.bounds.sampled_loop import SampledLoop, point_indices  # noqa: E402
from volley_planner.bounds.torque_bounds import PDGains  # noqa: E402

PERIOD = OnlineConfig().trajectory_point_period


def track(cell, arm, res, t_hit, gains=PDGains()):
    """MuJoCo closed loop on one plan (the controller's interpolation of its points): the
    commanded torques and the nominal ones at the samples but the last."""
    import mujoco
    import pinocchio as pin
    from volley_control.reference import JointTrajectory

    tr = res.trajectory
    idx = point_indices(tr.t, t_hit, PERIOD, tr.dt)
    ns = np.round(tr.t * 1e9).astype(np.int64)
    ref = JointTrajectory(ns[idx], tr.q[idx], tr.qd[idx], tr.qdd[idx])
    arm_idx = cell.arms["left"]
    d = cell.make_data()
    d.qpos[arm_idx.qpos], d.qvel[arm_idx.dof] = tr.q[0], tr.qd[0]
    mujoco.mj_forward(cell.model, d)
    data = arm.data()
    tau = np.zeros((len(tr.t) - 1, 3))
    for k in range(len(tr.t) - 1):
        q, qd = d.qpos[arm_idx.qpos].copy(), d.qvel[arm_idx.dof].copy()
        s = ref.sample(int(ns[k]))
        u = -gains.kp * (q - s.q) - gains.kv * (qd - s.qd)
        tau[k] = pin.rnea(arm.model, data, q, qd, s.qdd + u) + arm.viscous_friction * qd
        d.ctrl[arm_idx.ctrl] = tau[k]
        mujoco.mj_step(cell.model, d)
    return tau, tr.tau[:-1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--requests", type=int, default=30)
    a = ap.parse_args()
    _, inputs = pp.inputs(a.requests)
    cell, db = load_cell(), MotionDatabase.load()
    arm = build_arm_model(cell, "left")
    planners = {
        "continuous loop (baseline)": a1.Algorithm1(db, cell),
        "sampled loop": a1.Algorithm1(db, cell, sampled_loop=SampledLoop(point_period=PERIOD)),
    }
    # the re-deformations: 0.1 s into the baseline's plan of each request, the hit 1 cm further
    base = planners["continuous loop (baseline)"]
    cases = []
    for inp in inputs:
        first = base.plan(inp)
        cases.append(inp)
        if first.feasible:
            t1 = round(inp.t_start + 0.1, 3)
            cases.append(
                a1.PlanningInput(
                    current_time=t1,
                    start_time=t1,
                    motion_start_time=inp.t_motion_start,
                    start_state=first.motion.state(t1),
                    hit_state=a1.TaskState(inp.hit_state.x + np.array([0.01, 0.0, 0.0]), inp.hit_state.xd),
                    t_hit=inp.t_hit,
                    compute_budget=inp.compute_budget,
                )
            )
    rows = {}
    for name, planner in planners.items():
        r = {
            "certified": 0,
            "samples": 0,
            "outside": 0,
            "worst": 0.0,
            "slack": np.inf,
            "pd": 0.0,
            "margin": [],
            "ms": [],
        }
        for i, inp in enumerate(cases):
            t0 = time.perf_counter()
            res = planner.plan(inp)
            r["ms"].append((time.perf_counter() - t0) * 1e3)
            if not res.feasible:
                continue
            r["certified"] += 1
            tau, nominal = track(cell, arm, res, float(inp.t_hit))
            b = res.bounds
            k = res.kinematics.grid.interval_of(res.trajectory.t[:-1])
            excess = np.maximum(b.tau.lo[k] - tau, tau - b.tau.hi[k])
            r["samples"] += tau.size
            r["outside"] += int((excess > 0).sum())
            r["worst"] = max(r["worst"], float(excess.max()))
            r["slack"] = min(r["slack"], float(-excess.max()))
            r["pd"] = max(r["pd"], float(np.abs(tau - nominal).max()))
            r["margin"].append(float(b.margin(planner.tau_nom).min()))
            print(f"\r{name}: {i + 1}/{len(cases)} plans", end="", file=sys.stderr, flush=True)
        print(file=sys.stderr)
        rows[name] = r
    b0 = rows["continuous loop (baseline)"]
    for name, r in rows.items():
        print(
            f"{name}: {r['certified']}/{len(cases)} certified ({len(inputs)} from rest + their re-deformations); "
            f"torque samples outside their bound {r['outside']} of {r['samples']} (worst {r['worst']:.4f} Nm), "
            f"smallest slack {r['slack']:.4f} Nm; largest PD torque {r['pd']:.4f} Nm; "
            f"min margin to tau_nom median {np.median(r['margin']):.3f} Nm; "
            f"bare plan median {np.median(r['ms']):.2f} ms "
            f"({np.median(r['ms']) / np.median(b0['ms']):.2f}x baseline), "
            f"p99 {np.percentile(r['ms'], 99):.2f} ms ({np.percentile(r['ms'], 99) / np.percentile(b0['ms'], 99):.2f}x)"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
