"""ct_pd_controller benchmark (issue #4).

    python bench/controller.py [--lockstep-time 10] [--realtime-time 60]

1. Compute time of the control law per step (Pinocchio crba + nonLinearEffects, in this
   process), median and p99, beside the bare Pinocchio calls it is built on.
2. End-to-end latency joint_states -> effort_command across processes, median and p99,
   measured by the sim (wall time from publishing the state of step k to accepting the
   command stamped k), in lockstep and in realtime, with the real controllers beside the
   minimal answering controller (bench/answering_controller.py) as the baseline.
3. Deadline misses over ``--realtime-time`` s of realtime running (steps whose command had
   not arrived when the sim stepped).
Goals: compute < 50 µs median, latency p99 < 0.5 ms, misses < 0.1 % in realtime.
Writes bench/results/controller.json.
"""

from __future__ import annotations

import argparse
import ast
import json
import os
import re
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

from volley_bringup import cells
from volley_bringup.orchestration import ProcessGroup, allocate_domain_id, release_domain_id
from volley_control.ct_pd import ComputedTorquePD
from volley_description import load_cell
from volley_description.arm_model import build_arm_model

HERE = Path(__file__).resolve().parent


def compute_times(n: int = 20000) -> dict:
    cell = load_cell()
    arm = build_arm_model(cell, "left")
    law = ComputedTorquePD(arm)
    rng = np.random.default_rng(0)
    states = rng.uniform(-1.5, 1.5, (n, 5, 3))
    law_ns, bare_ns = np.empty(n), np.empty(n)
    data = arm.model.createData()
    clock = time.perf_counter_ns
    for i, (q, qd, q_d, qd_d, qdd_d) in enumerate(states):
        t0 = clock()
        law.torque(q, qd, q_d, qd_d, qdd_d)
        t1 = clock()
        pin.crba(arm.model, data, q)
        pin.nonLinearEffects(arm.model, data, q, qd)
        t2 = clock()
        law_ns[i], bare_ns[i] = t1 - t0, t2 - t1
    return {
        "law_us_median": float(np.median(law_ns) / 1e3),
        "law_us_p99": float(np.percentile(law_ns, 99) / 1e3),
        "pinocchio_us_median": float(np.median(bare_ns) / 1e3),
    }


LATENCY = re.compile(r"command latency (\{.*\})")
MISSED = re.compile(r"missed commands=(\{[^}]*\})")
STEPS = re.compile(r"summary: (\d+) steps, ([\d.]+) s sim time in ([\d.]+) s wall \(RTF ([\d.]+)\)")


def graph_run(sync: str, sim_time: float, real_controllers: bool) -> dict:
    domain = allocate_domain_id()
    try:
        with ProcessGroup(domain, echo=False) as group:
            sim = cells.sim_node(sync)
            sim.parameters.update({"max_sim_time": float(sim_time), "lockstep_timeout": 1.0})
            if real_controllers:
                group.start(cells.controller_nodes())
            else:
                for robot in ("left", "right"):
                    group.start_process(
                        f"answering_{robot}", [sys.executable, str(HERE / "answering_controller.py"), robot]
                    )
            group.start([sim])
            group.wait(duration=sim_time * 20 + 120)
        out = "\n".join(group.output("air_table_sim"))  # after stop(): every line read
    finally:
        release_domain_id(domain)
    steps, simt, wall, rtf = STEPS.search(out).groups()
    lat = ast.literal_eval(LATENCY.search(out).group(1))
    missed = ast.literal_eval(MISSED.search(out).group(1))

    def num(text, key):
        return float(re.search(rf"{key}=(\d+)us", text).group(1))

    return {
        "sync": sync,
        "controllers": "ct_pd_controller" if real_controllers else "answering (baseline)",
        "steps": int(steps),
        "rtf": float(rtf),
        "latency_us_p50": {r: num(v, "p50") for r, v in lat.items()},
        "latency_us_p99": {r: num(v, "p99") for r, v in lat.items()},
        "missed": missed,
        "missed_fraction": {r: missed[r] / int(steps) for r in missed},
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--lockstep-time", type=float, default=10.0)
    ap.add_argument("--realtime-time", type=float, default=60.0)
    ap.add_argument("--out", default=str(HERE / "results" / "controller.json"))
    args = ap.parse_args()
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

    print("control law compute time (20000 random states) ...", flush=True)
    comp = compute_times()
    print(
        f"  CT+PD law: median {comp['law_us_median']:.1f} us, p99 {comp['law_us_p99']:.1f} us "
        f"(goal < 50 us median); bare crba+nonLinearEffects {comp['pinocchio_us_median']:.1f} us "
        f"-> law / bare = {comp['law_us_median'] / comp['pinocchio_us_median']:.1f}x"
    )
    runs = []
    plan = [
        ("lockstep", args.lockstep_time, False),
        ("lockstep", args.lockstep_time, True),
        ("realtime", args.realtime_time, False),
        ("realtime", args.realtime_time, True),
    ]
    for sync, t, real in plan:
        print(f"{sync}, {t:g} s sim time, {'ct_pd_controller' if real else 'answering baseline'} x2 ...", flush=True)
        runs.append(graph_run(sync, t, real))
    print(f"\n  {'sync':<9}{'controllers':<22}{'RTF':>6}{'lat p50 (L/R)':>18}{'lat p99 (L/R)':>18}{'missed':>16}")
    for r in runs:
        p50, p99 = r["latency_us_p50"], r["latency_us_p99"]
        miss = ", ".join(f"{100 * f:.3f}%" for f in r["missed_fraction"].values())
        print(
            f"  {r['sync']:<9}{r['controllers']:<22}{r['rtf']:>6.2f}{p50['left']:>9.0f}/{p50['right']:<6.0f}us"
            f"{p99['left']:>9.0f}/{p99['right']:<6.0f}us{miss:>16}"
        )
    for sync in ("lockstep", "realtime"):
        base, real = [r for r in runs if r["sync"] == sync]
        ratio = np.mean(list(real["latency_us_p99"].values())) / np.mean(list(base["latency_us_p99"].values()))
        print(f"  {sync}: ct_pd_controller / baseline latency p99 = {ratio:.2f}x")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps({"compute": comp, "runs": runs}, indent=2))
    print(f"raw numbers: {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
