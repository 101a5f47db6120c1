"""How much of a juggling run's hit requests a motion database can certify (issue #6).

    python bench/juggle_database.py [--bag bags/juggle] [--database juggle] [--baseline-ref HEAD~1]
                                    [--return-scales 1 1.25 1.5]

Reads every ``/<robot>/[<puck>/]hit_request`` of the recorded bag(s) and plans each one with a
fresh ``OnlinePlanner`` from rest (the swing starts ``max_swing_duration`` or the time left
after Δt_comp before the hit), once per database, side by side in one process: the share
certified (Algorithm 1's verdict 'execute'), the share among hits at least 0.5 s ahead (a
request that late is a robot's first one for a flight; later ones are updates that the
running cell re-deforms mid-motion, which this bench does not replay) and among those by the request's distance to the nearest
stored hit state (|Δx|² + |Δẋ|², SI units, φ wrapped) and by the distance of the wrist (the
joint-3 axis) from the base, and the compute time.
``--baseline-ref`` adds the juggle database of that git revision first (the baseline).
``--return-scales`` plans every database a second time with that ladder of returns
(``OnlineConfig.return_duration_scales``, Algorithm1 "Slower returns"), beside the stored
returns alone, and reports the certified shares and the plan times of the requests that
stop (a request nothing certifies tries every rung before it stops).
The compute budget is not the limit here (wall budget 8 s): the verdicts are about torque.
Writes bench/results/juggle_database.json.
"""

from __future__ import annotations

import argparse
import collections
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
DB_PATH = "ros_ws/src/volley_planner/motion_database_juggle"
#: bins of a request's distance to the nearest stored hit state
BINS = ((0.0, 0.03), (0.03, 0.06), (0.06, 0.1), (0.1, 0.2), (0.2, float("inf")))
#: bins of the distance of a request's wrist (the joint-3 axis) from the base, m (l1 + l2 = 1.3 m;
#: the juggling strategies' max_wrist_distance is 1.16 m)
WRIST_BINS = ((0.0, 1.0), (1.0, 1.1), (1.1, 1.16), (1.16, 1.2), (1.2, float("inf")))


def hit_requests(bags: list[Path]) -> list:
    """(robot, HitRequest) of every hit_request in the bags, in log-time order."""
    from rclpy.serialization import deserialize_message
    from trajectory_msgs.msg import MultiDOFJointTrajectory

    from volley_bringup.bags import bag_info, read_messages
    from volley_common import hit_request

    out = []
    for bag in bags:
        topics = [t.name for t in bag_info(bag).topics if t.name.endswith("/hit_request")]
        for topic, _t, raw in read_messages(bag, topics):
            robot = topic.strip("/").split("/")[0]
            out.append((robot, hit_request.from_msg(deserialize_message(raw, MultiDOFJointTrajectory), robot)))
    return out


def baseline_database(ref: str, into: Path) -> Path:
    """``DB_PATH`` at git revision ``ref``, written to ``into``."""
    into.mkdir(parents=True, exist_ok=True)
    for name in ("index.json", "motions.npz"):
        data = subprocess.run(
            ["git", "-C", str(REPO), "show", f"{ref}:{DB_PATH}/{name}"], check=True, capture_output=True
        ).stdout
        (into / name).write_bytes(data)
    return into


def certify(database: str, requests: list, return_scales=(1.0,)) -> dict:
    from volley_description import load_cell
    from volley_planner.algorithm1.algorithm1 import Algorithm1
    from volley_planner.database.motion_database import MotionDatabase
    from volley_planner.online.config import OnlineConfig
    from volley_planner.online.online_planner import OnlinePlanner

    from volley_planner.bounds.sampled_loop import SampledLoop

    db = MotionDatabase.load(database)
    # as the node certifies (the 1 kHz loop's own error in the bounds, 5 ms points)
    planner = Algorithm1(db, load_cell(), sampled_loop=SampledLoop(point_period=OnlineConfig().trajectory_point_period))
    stored_x = np.array([m.spec.hit for m in db])
    stored_xd = np.array([m.spec.hit_velocity for m in db])
    l3 = float(planner.params.link_lengths[2])
    # Δt_comp as in the juggle cell (80 ms); a wall budget of 8 s so that only torque decides
    cfg = OnlineConfig(compute_budget=0.08, max_real_time_factor=0.01, return_duration_scales=tuple(return_scales))
    per_robot: dict = collections.defaultdict(
        lambda: {
            "requests": 0,
            "certified": 0,
            "far": 0,
            "far_certified": 0,
            "times_ms": [],
            "stop_ms": [],
            "kinds": collections.Counter(),
            "return_scales": collections.Counter(),
            "by_distance": {f"{lo}-{hi}": [0, 0] for lo, hi in BINS},
            "by_wrist": {f"{lo}-{hi}": [0, 0] for lo, hi in WRIST_BINS},
        }
    )
    for i, (robot, req) in enumerate(requests):
        op = OnlinePlanner(planner, robot, cfg)
        ahead = req.t_hit - req.t_request
        now = 100.0 + 5.0 * i  # each from rest, far from the others
        r = type(req)(robot, now, now + ahead, req.x, req.xd)
        t0 = time.perf_counter()
        d = op.decide(r, now)
        s = per_robot[robot]
        s["times_ms"].append((time.perf_counter() - t0) * 1e3)
        ok = d.verdict == "execute"
        s["requests"] += 1
        s["certified"] += ok
        if ok:
            s["return_scales"][f"{d.result.return_scale:g}"] += 1
        elif ahead >= 0.5:
            s["stop_ms"].append(s["times_ms"][-1])
        s["kinds"][d.kind] += 1
        dx = req.x - stored_x
        dx[:, 2] = (dx[:, 2] + np.pi) % (2 * np.pi) - np.pi
        dist = float(np.min(np.sum(dx**2, 1) + np.sum((req.xd - stored_xd) ** 2, 1)))
        wrist = float(np.hypot(req.x[0] - l3 * np.cos(req.x[2]), req.x[1] - l3 * np.sin(req.x[2])))
        if ahead >= 0.5:
            for key, value, bins in (("by_distance", dist, BINS), ("by_wrist", wrist, WRIST_BINS)):
                for lo, hi in bins:
                    if lo <= value < hi:
                        s[key][f"{lo}-{hi}"][0] += ok
                        s[key][f"{lo}-{hi}"][1] += 1
            s["far"] += 1
            s["far_certified"] += ok
    out = {}
    for robot, s in sorted(per_robot.items()):
        t = np.asarray(s["times_ms"])
        out[robot] = {
            "requests": s["requests"],
            "certified": s["certified"],
            "far": s["far"],
            "far_certified": s["far_certified"],
            "kinds": dict(s["kinds"]),
            "by_distance": {k: v for k, v in s["by_distance"].items() if v[1]},
            "by_wrist": {k: v for k, v in s["by_wrist"].items() if v[1]},
            "median_ms": float(np.median(t)),
            "p90_ms": float(np.percentile(t, 90)),
            "stop_median_ms": float(np.median(s["stop_ms"])) if s["stop_ms"] else None,
            "return_scales": dict(s["return_scales"]),
        }
    return {"database": str(database), "motions": len(db), "return_scales": list(return_scales), "robots": out}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--bag", action="append", type=Path, help="bag(s) with hit_request topics (default bags/juggle)")
    ap.add_argument("--database", action="append", help="database name or directory (default: juggle)")
    ap.add_argument("--baseline-ref", help="git revision whose juggle database is the baseline (first column)")
    ap.add_argument(
        "--return-scales",
        type=float,
        nargs="+",
        metavar="S",
        help="also plan with this ladder of return durations (e.g. 1 1.25 1.5)",
    )
    args = ap.parse_args(argv)
    bags = args.bag or [REPO / "bags" / "juggle"]
    requests = hit_requests(bags)
    if not requests:
        print(f"no hit_request messages in {', '.join(map(str, bags))}", file=sys.stderr)
        return 2
    print(f"{len(requests)} hit requests from {', '.join(map(str, bags))}", flush=True)
    databases = list(args.database or ["juggle"])
    with tempfile.TemporaryDirectory() as tmp:
        if args.baseline_ref:
            databases.insert(0, str(baseline_database(args.baseline_ref, Path(tmp) / "baseline")))
        runs = [(name, (1.0,)) for name in databases]
        if args.return_scales:
            runs += [(name, tuple(args.return_scales)) for name in databases]
        results = [certify(name, requests, scales) for name, scales in runs]
    for (name, scales), r in zip(runs, results):
        label = f"{args.baseline_ref} (baseline)" if args.baseline_ref and name == databases[0] else name
        if args.return_scales:
            label += f" returns {'/'.join(f'{v:g}' for v in scales)}"
        for robot, s in r["robots"].items():
            print(
                f"{label:>24s} ({r['motions']:2d} motions) {robot:5s}: certified {s['certified']:3d}/{s['requests']:3d} "
                f"({100 * s['certified'] / s['requests']:3.0f} %), >= 0.5 s ahead {s['far_certified']}/{s['far']}, "
                f"plan median {s['median_ms']:.1f} ms p90 {s['p90_ms']:.1f} ms"
                + (
                    f", the stops' median >= 0.5 s ahead {s['stop_median_ms']:.1f} ms"
                    if s["stop_median_ms"] is not None
                    else ""
                )
                + (f", certified by return {s['return_scales']}" if len(scales) > 1 else ""),
                flush=True,
            )
            print(
                " " * 26
                + ">= 0.5 s ahead, by distance to the nearest stored hit state: "
                + ", ".join(f"[{k}) {c}/{n}" for k, (c, n) in s["by_distance"].items()),
                flush=True,
            )
            print(
                " " * 26
                + ">= 0.5 s ahead, by the wrist's distance from the base (m): "
                + ", ".join(f"[{k}) {c}/{n}" for k, (c, n) in s["by_wrist"].items()),
                flush=True,
            )
    if len(results) > 1:
        base = results[0]["robots"]
        for r in results[1:]:
            for robot, s in r["robots"].items():
                b = base[robot]
                print(
                    f"ratio {r['database']} returns {r['return_scales']} / baseline, {robot}: certified x{s['certified'] / max(b['certified'], 1):.2f}, "
                    f"plan median x{s['median_ms'] / b['median_ms']:.2f}"
                )
    (HERE / "results").mkdir(exist_ok=True)
    (HERE / "results" / "juggle_database.json").write_text(
        json.dumps({"bags": [str(b) for b in bags], "requests": len(requests), "results": results}, indent=2)
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
