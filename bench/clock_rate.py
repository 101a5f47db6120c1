"""Whole-cell lockstep real-time factor against the rate of /clock (issue #6, RTF goal).

    python bench/clock_rate.py [--scenario human] [--sim-time 12] [--repeats 2] [--periods 0.001 0.01]

Every node of the cell runs with ``use_sim_time`` and so handles every /clock message, and
the sim publishes each one to all of them on its lockstep critical path
(bench/clock_cost.py: an idle node pays ~12 % of a core for a 1 kHz /clock). This runs the
scenario in lockstep with the sim's ``clock_period`` (s of sim time between /clock messages;
the default, 1 ms, is DESIGN.md §5's "every sim step") at each of ``--periods``, interleaved
``--repeats`` times so machine drift hits all alike, and prints per period the median RTF,
the sim's publish and wait time per step, and the returns, with ratios against the first
period (the baseline). Writes bench/results/clock_rate.json.
"""

from __future__ import annotations

import argparse
import json
import re
import statistics
import sys
import tempfile
import time
from pathlib import Path

from volley_bringup import cells
from volley_bringup.orchestration import ProcessGroup, allocate_domain_id, release_domain_id

HERE = Path(__file__).resolve().parent


def run(scenario: str, sim_time: float, clock_period: float, timeout: float) -> dict:
    summary = Path(tempfile.mkdtemp(prefix="clock_rate_")) / "referee.json"
    nodes = cells.cell_nodes(
        scenario,
        sync="lockstep",
        overrides={
            "air_table_sim": {"max_sim_time": sim_time, "clock_period": clock_period},
            "referee": {"summary_file": str(summary)},
        },
    )
    domain = allocate_domain_id()
    try:
        with ProcessGroup(domain, echo=False) as group:
            group.start(nodes)
            deadline = time.monotonic() + timeout
            while group.poll()["air_table_sim"] is None:
                if time.monotonic() > deadline:
                    raise RuntimeError(f"the sim did not reach {sim_time} s within {timeout} s wall")
                time.sleep(0.5)
            out = group.output("air_table_sim")
            group.stop()
    finally:
        release_domain_id(domain)
    line = next(line for line in reversed(out) if "summary:" in line)
    per_step = {k: int(v) for k, v in re.findall(r"(physics|publish|wait\+callbacks)=(\d+)", line)}
    data = json.loads(summary.read_text())
    score = data["score"]
    robots = ("left", "right")
    return {
        "rtf": float(re.search(r"RTF ([0-9.]+)", line).group(1)),
        "us_per_step": per_step,
        "throws": int(score["throws"]),
        "returns": sum(int(score[f"returns/{r}"]) for r in robots),
        "hits": int(data["juggle"]["hits"]),  # every puck's
        "max_hits_in_a_row": int(data["juggle"]["max_hits_in_a_row"]),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="human", choices=[k for k in cells.SCENARIOS if k != "default"])
    ap.add_argument("--sim-time", type=float, default=12.0, help="sim seconds per run (default 12)")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument(
        "--periods",
        type=float,
        nargs="+",
        default=[0.001, 0.01],
        help="clock_period values in s; the first is the baseline (default 0.001 0.01)",
    )
    ap.add_argument("--timeout", type=float, default=600.0, help="wall seconds per run")
    args = ap.parse_args()
    runs: dict[float, list[dict]] = {p: [] for p in args.periods}
    total = args.repeats * len(args.periods)
    k = 0
    for rep in range(args.repeats):
        for p in args.periods:
            k += 1
            print(
                f"[{k}/{total}] {args.scenario}, {args.sim_time:g} s sim time, /clock every {p * 1e3:g} ms ...",
                end=" ",
                flush=True,
            )
            r = run(args.scenario, args.sim_time, p, args.timeout)
            runs[p].append(r)
            print(
                f"RTF {r['rtf']:.2f}, publish {r['us_per_step'].get('publish', 0)} us/step, "
                f"{r['returns']} returns of {r['throws']} throws, {r['hits']} hits, max "
                f"{r['max_hits_in_a_row']} in a row",
                flush=True,
            )
    base = statistics.median(r["rtf"] for r in runs[args.periods[0]])
    result = {"scenario": args.scenario, "sim_time": args.sim_time, "repeats": args.repeats, "periods": {}}
    print(
        f"\n{'clock_period':>12} {'RTF median':>10} {'ratio':>6} {'publish us/step':>15} {'wait us/step':>12} "
        f"{'returns/throws':>14} {'max in a row':>12}"
    )
    for p, rs in runs.items():
        rtf = statistics.median(r["rtf"] for r in rs)
        pub = statistics.median(r["us_per_step"].get("publish", 0) for r in rs)
        wait = statistics.median(r["us_per_step"].get("wait+callbacks", 0) for r in rs)
        ret = f"{sum(r['returns'] for r in rs)}/{sum(r['throws'] for r in rs)}"
        rows = ", ".join(str(r["max_hits_in_a_row"]) for r in rs)
        print(f"{p * 1e3:>10g} ms {rtf:>10.2f} {rtf / base:>5.2f}x {pub:>15.0f} {wait:>12.0f} {ret:>14} {rows:>12}")
        result["periods"][f"{p:g}"] = {
            "rtf_median": rtf,
            "rtf_ratio": rtf / base,
            "publish_us_median": pub,
            "wait_us_median": wait,
            "runs": rs,
        }
    out = HERE / "results" / "clock_rate.json"
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps(result, indent=2))
    print(f"written to {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
