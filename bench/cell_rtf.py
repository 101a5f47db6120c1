"""Where the cores go: the whole cell in lockstep and in realtime, each beside the previous
configuration in the same run (issue "Real time on two cores", part 6).

    python bench/cell_rtf.py [--scenario human] [--sim-time 10] [--repeats 3] [--modes lockstep realtime]
                             [--hog] [--record]

Configurations, run interleaved (``--repeats`` rounds, each configuration once per round, so
machine drift hits all alike):

  previous   /clock every 1 ms, default scheduler (the cell as it was)
  current    the cell's defaults (air_table_sim.yaml), default scheduler
  rt50       the defaults with ``--realtime-priority 50`` (sim + controllers SCHED_FIFO 50,
             memory locked), as ``volley launch --realtime-priority 50`` sets it
  rt50_cpu1  the same pinned to the last CPU (``--cpu-affinity``): the FIFO path can take
             one core only, the other nodes keep the rest
  composed   the defaults with each puck's light nodes in one component_container process
             and the referee with the markers in another (``volley launch cell --compose``)

Per run it reads the sim's summary (RTF, µs per step in physics / publish / wait, misses,
the command-age histogram and the round-trip latency), the referee's JSON summary (returns,
torque samples outside their certified bounds) and each node's CPU time from
``/proc/<pid>/stat`` (utime + stime over the run's wall time: the share of one core). Prints
medians, each configuration's RTF as a ratio of ``previous`` in the same mode, and the CPU
share per node; writes bench/results/cell_rtf.json. ``--hog``: a bounded busy loop at nice 0
on every core beside the cell (``hog.py``).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

from volley_bringup import cells, container
from volley_bringup.orchestration import ProcessGroup, allocate_domain_id, release_domain_id

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from hog import Hog  # noqa: E402

RT = {"realtime_priority": 50, "lock_memory": True}
LAST_CPU = max(os.sched_getaffinity(0))
CONFIGS = {
    "previous": {"air_table_sim": {"clock_period": 0.001}},
    "current": {},
    "rt50": {"air_table_sim": dict(RT), "left/ct_pd_controller": dict(RT), "right/ct_pd_controller": dict(RT)},
    "rt50_cpu1": {
        label: {**RT, "cpu_affinity": [LAST_CPU]}
        for label in ("air_table_sim", "left/ct_pd_controller", "right/ct_pd_controller")
    },
    "composed": {},
}
COMPOSED = {"composed"}
SUMMARY = re.compile(r"summary: (\d+) steps, ([\d.]+) s sim time in ([\d.]+) s wall \(RTF ([\d.]+)\)")
TICK = os.sysconf("SC_CLK_TCK")


def cpu_seconds(pid: int) -> float:
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return float("nan")
    return (int(fields[11]) + int(fields[12])) / TICK


def _overrides(config: str, sim_time: float, summary: Path) -> dict:
    out = {label: dict(params) for label, params in CONFIGS[config].items()}
    out.setdefault("air_table_sim", {})["max_sim_time"] = sim_time
    out["referee"] = {"summary_file": str(summary)}
    return out


def run(scenario: str, mode: str, config: str, sim_time: float, record: bool, timeout: float) -> dict:
    tmp = Path(tempfile.mkdtemp(prefix="cell_rtf_"))
    nodes = cells.cell_nodes(scenario, sync=mode, overrides=_overrides(config, sim_time, tmp / "referee.json"))
    if config in COMPOSED:
        nodes = container.compose(nodes)
    if record:
        nodes.append(
            cells.cell_node(
                "volley_bringup",
                "bag_recorder",
                "bag_recorder",
                params_file="bag_recorder.yaml",
                parameters={"output": str(tmp / "bag")},
            )
        )
    domain = allocate_domain_id()
    try:
        with ProcessGroup(domain, echo=False) as group:
            group.start(nodes)
            pids = {label: group.pid(label) for label in group.names}
            t0, cpu0 = time.monotonic(), {k: cpu_seconds(p) for k, p in pids.items()}
            deadline = t0 + timeout
            while group.poll()["air_table_sim"] is None:
                if time.monotonic() > deadline:
                    raise RuntimeError(f"the sim did not reach {sim_time} s within {timeout} s wall")
                time.sleep(0.2)
                cpu1, t1 = {k: cpu_seconds(p) for k, p in pids.items()}, time.monotonic()
            out = group.output("air_table_sim")
            group.stop()
    finally:
        release_domain_id(domain)
    line = next(line for line in reversed(out) if "summary:" in line)
    data = json.loads((tmp / "referee.json").read_text())
    shutil.rmtree(tmp, ignore_errors=True)
    return _parse(line, data, {k: (cpu1[k] - cpu0[k]) / (t1 - t0) for k in pids})


def _parse(line: str, referee: dict, cpu: dict) -> dict:
    m = SUMMARY.search(line)
    per_step = {k: int(v) for k, v in re.findall(r"(physics|publish|wait\+callbacks)=(\d+)", line)}
    missed = {r: int(n) for r, n in re.findall(r"'(left|right)': (\d+)", line.split("missed commands=")[1][:60])}
    lat = {
        r: (int(a), int(b))
        for r, a, b in re.findall(r"(left|right): age [^;]*; latency p50 (\d+) us p99 (\d+) us", line)
    }
    torque = referee["torque"]
    robots = [r for r in ("left", "right") if r in torque]
    return {
        "rtf": float(m.group(4)),
        "steps": int(m.group(1)),
        "us_per_step": per_step,
        "missed": missed,
        "latency_us": lat,
        "realtime": "SCHED_FIFO" in line,
        "returns": sum(int(referee["score"].get(f"returns/{r}", 0)) for r in robots),
        "throws": int(referee["score"]["throws"]),
        "torque_outside": sum(int(torque[r]["violations"]) for r in robots),
        "torque_checked": sum(int(torque[r]["checked"]) for r in robots),
        "cpu_share": cpu,
    }


def _report(runs: dict, modes, configs) -> None:
    med = statistics.median
    print(
        f"\n{'mode':<9}{'config':<10}{'RTF':>6}{'ratio':>7}{'physics':>9}{'publish':>9}{'wait':>7}"
        f"{'miss/steps':>12}{'lat p99 us':>11}{'returns':>9}{'tau out':>9}"
    )
    for mode in modes:
        base = med(r["rtf"] for r in runs[mode]["previous"]) if "previous" in configs else None
        for c in configs:
            rs = runs[mode][c]
            rtf = med(r["rtf"] for r in rs)
            ps = {k: med(r["us_per_step"].get(k, 0) for r in rs) for k in ("physics", "publish", "wait+callbacks")}
            miss = sum(sum(r["missed"].values()) for r in rs)
            steps = sum(r["steps"] for r in rs) * 2
            p99 = max((max(v[1] for v in r["latency_us"].values()) for r in rs if r["latency_us"]), default=0)
            print(
                f"{mode:<9}{c:<10}{rtf:>6.2f}{(rtf / base if base else float('nan')):>6.2f}x"
                f"{ps['physics']:>7.0f}us{ps['publish']:>7.0f}us{ps['wait+callbacks']:>5.0f}us"
                f"{miss:>6}/{steps:<6}{p99:>9}"
                f"{sum(r['returns'] for r in rs):>5}/{sum(r['throws'] for r in rs):<3}"
                f"{sum(r['torque_outside'] for r in rs):>9}"
            )
    print("\nCPU share per node (one core = 1.00), median over the runs:")
    for mode in modes:
        for c in configs:
            rs = runs[mode][c]
            shares = {k: med(r["cpu_share"][k] for r in rs) for k in rs[0]["cpu_share"]}
            top = sorted(shares.items(), key=lambda kv: -kv[1])
            print(f"  {mode}/{c}: total {sum(shares.values()):.2f}; " + ", ".join(f"{k} {v:.2f}" for k, v in top))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="human", choices=[k for k in cells.SCENARIOS if k != "default"])
    ap.add_argument("--sim-time", type=float, default=10.0, help="sim seconds per run (default 10)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--modes", nargs="+", default=["lockstep", "realtime"], choices=cells.SYNC_MODES)
    ap.add_argument(
        "--configs",
        nargs="+",
        default=["previous", "current", "rt50"],
        choices=list(CONFIGS),
        help="configurations to compare; 'previous' is the baseline of the ratios",
    )
    ap.add_argument("--record", action="store_true", help="also run the bag recorder (as make demo does)")
    ap.add_argument("--hog", action="store_true", help="a bounded busy loop on every core beside the cell")
    ap.add_argument("--timeout", type=float, default=900.0, help="wall seconds per run")
    args = ap.parse_args()
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    runs = {m: {c: [] for c in args.configs} for m in args.modes}
    total, k = args.repeats * len(args.modes) * len(args.configs), 0
    with Hog(enabled=args.hog, seconds=args.timeout * total):
        for _ in range(args.repeats):
            for mode in args.modes:
                for c in args.configs:
                    k += 1
                    print(f"[{k}/{total}] {args.scenario} {mode} {c}, {args.sim_time:g} s ...", end=" ", flush=True)
                    r = run(args.scenario, mode, c, args.sim_time, args.record, args.timeout)
                    runs[mode][c].append(r)
                    print(
                        f"RTF {r['rtf']:.2f}, misses {r['missed']}, latency {r['latency_us']}, "
                        f"{r['returns']}/{r['throws']} returns, {r['torque_outside']} torques outside",
                        flush=True,
                    )
    _report(runs, args.modes, args.configs)
    out = HERE / "results" / "cell_rtf.json"
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps({"args": vars(args), "runs": runs}, indent=2))
    print(f"raw numbers: {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
