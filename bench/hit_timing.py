"""Where the hit timing error comes from (issue "The certificate covers all the robot does").

    python bench/hit_timing.py [--scenario human] [--sim-time 60] [--bag DIR] [--keep DIR]

The referee's timing error is when the paddle centre passes closest to the requested hit
position, minus t_hit. That is the paddle's lag along its path divided by its speed. This
bench records a lockstep run (``volley demo``, seeded as shipped; or reads ``--bag``) and,
for every planned hit (a paddle contact that answers a hit request,
``volley_bringup.contact_wrench``), takes the paddle's error along the requested hit
velocity (actual minus desired, from ``/<robot>/joint_states`` and ``/<robot>/reference``
through the arm's forward kinematics) at 10, 7 and 3 ms before t_hit and at t_hit. It also
prints when the contact began against t_hit.

Baseline beside it: the lag 10 ms before t_hit, before the puck touches. The ratio of the
lag at t_hit to it says how much the puck's push adds. Hits whose implied timing is more
than ``--outlier-ms`` off are counted apart (a re-deformed or mistimed hit, not the loop).
Writes bench/results/hit_timing.json.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from volley_bringup.bags import BagReader
from volley_bringup.contact_wrench import read_contacts
from volley_common import hit_request
from volley_description import load_cell

HERE = Path(__file__).resolve().parent
OFFSETS_MS = (-10, -7, -3, 0)
TOPICS = ("/sim/*/paddle_wrench", "/*/hit_request", "/*/joint_states", "/*/reference")


def record(scenario: str, sim_time: float, out: Path) -> Path:
    bag = out / scenario
    cmd = ["volley", "demo", "--scenario", scenario, "--sim-time", str(sim_time), "--bag", str(bag)]
    cmd += ["-x", "/cell/markers", "/mocap/*", "/*/puck_prediction", "/*/effort_command", "/diagnostics"]
    print(f"recording {scenario}, {sim_time:g} s of sim time: {' '.join(cmd)}", flush=True)
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return bag


def read_states(bag_path: Path) -> tuple[dict, dict]:
    """Per robot: ``{ms: (q, qd)}`` of the joint states and of the controller's reference, and
    the hit requests (``hit_request.HitRequest``) in the order they came."""
    states: dict = {}
    requests: dict = {}
    with BagReader(bag_path) as bag:
        for m in bag.messages([t for t in bag.topics if t.endswith(("/joint_states", "/reference", "/hit_request"))]):
            robot, kind = m.topic.split("/")[1], m.topic.rsplit("/", 1)[1]
            if m.msg is None:
                continue
            if kind == "hit_request":
                requests.setdefault(robot, []).append(hit_request.from_msg(m.msg, robot))
                continue
            ms = round((m.msg.header.stamp.sec * 10**9 + m.msg.header.stamp.nanosec) / 1e6)
            states.setdefault((robot, kind), {})[ms] = (np.array(m.msg.position), np.array(m.msg.velocity))
    return states, requests


def along_track(arm, states: dict, robot: str, req, offsets_ms) -> tuple[list, list] | None:
    """The paddle's error along ``req``'s hit velocity (m) and its velocity error along it
    (m/s) at ``t_hit + offset``; None where a state is missing."""
    js, ref = states.get((robot, "joint_states"), {}), states.get((robot, "reference"), {})
    u = req.xd[:2] / np.linalg.norm(req.xd[:2])
    pos, vel = [], []
    for off in offsets_ms:
        k = round(req.t_hit * 1e3) + off
        if k not in js or k not in ref:
            return None
        (q, qd), (qr, qdr) = js[k], ref[k]
        pos.append(float((arm.forward(q) - arm.forward(qr))[:2] @ u))
        vel.append(float((arm.jacobian(q) @ qd - arm.jacobian(qr) @ qdr)[:2] @ u))
    return pos, vel


def hit_rows(bag_path: Path) -> list[dict]:
    arm = load_cell().kinematics()
    states, requests = read_states(bag_path)
    rows = []
    for c in read_contacts(bag_path):
        # the hit the contact answers: as the referee takes it, the newest request before
        # the contact with t_hit near it (the strategy updates a hit several times)
        near = [r for r in requests.get(c.robot, []) if abs(r.t_hit - c.t[0]) <= 0.05 and r.t_request < c.t[0]]
        if not near:
            continue
        req = max(near, key=lambda r: r.t_request)
        got = along_track(arm, states, c.robot, req, OFFSETS_MS)
        if got is None:
            continue
        speed = float(np.linalg.norm(req.xd[:2]))
        rows.append(
            {
                "robot": c.robot,
                "t_hit": req.t_hit,
                "speed": speed,
                "onset_ms": 1e3 * (c.t[0] - req.t_hit),
                "along_mm": [1e3 * v for v in got[0]],
                "velocity_error": got[1],
                "implied_timing_ms": -1e3 * got[0][-1] / speed,
            }
        )
    return rows


def summarise(rows: list[dict], outlier_ms: float) -> dict:
    ok = [r for r in rows if abs(r["implied_timing_ms"]) <= outlier_ms]
    if not ok:
        raise SystemExit(f"no planned hit with |implied timing| <= {outlier_ms} ms")
    onset = np.array([r["onset_ms"] for r in rows])
    along = np.median([r["along_mm"] for r in ok], axis=0)
    res = {
        "hits": len(rows),
        "ordinary": len(ok),
        "onset_ms_median": float(np.median(onset)),
        "onset_within_2ms": int(np.sum(np.abs(onset - np.median(onset)) <= 2.0 + 1e-6)),
        "along_mm_median": dict(zip(map(str, OFFSETS_MS), along.tolist())),
        "velocity_error_median": float(np.median([r["velocity_error"][-1] for r in ok])),
        "speed_range": [min(r["speed"] for r in ok), max(r["speed"] for r in ok)],
        "implied_timing_ms_median": float(np.median([r["implied_timing_ms"] for r in ok])),
        "lag_ratio_at_hit_vs_before_contact": float(along[-1] / along[0]) if along[0] else float("nan"),
    }
    return res


def report(res: dict) -> None:
    print(f"\n{res['hits']} planned hits, {res['ordinary']} with |implied timing| within the outlier limit")
    print(
        f"contact onset: median {res['onset_ms_median']:+.1f} ms from t_hit, "
        f"{res['onset_within_2ms']} of {res['hits']} within 2 ms of it"
    )
    print("paddle error along the hit velocity (median, mm; - = behind):")
    print("  " + "  ".join(f"{k:>6s} ms" for k in res["along_mm_median"]))
    print("  " + "  ".join(f"{v:9.3f}" for v in res["along_mm_median"].values()))
    lo, hi = res["speed_range"]
    print(
        f"velocity error along the track at t_hit: {res['velocity_error_median']:+.3f} m/s; hit speeds "
        f"{lo:.2f}-{hi:.2f} m/s; implied timing (lag / speed) median {res['implied_timing_ms_median']:+.2f} ms"
    )
    print(
        f"lag at t_hit / lag 10 ms before (baseline, before the contact): "
        f"{res['lag_ratio_at_hit_vs_before_contact']:.2f}x"
    )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="human", choices=["human", "rally", "juggle"])
    ap.add_argument("--sim-time", type=float, default=60.0)
    ap.add_argument("--bag", help="read this bag (with the topics of TOPICS) instead of recording")
    ap.add_argument("--keep", help="record into this directory (default: a temporary one)")
    ap.add_argument("--outlier-ms", type=float, default=5.0, help="|implied timing| beyond this is counted apart")
    a = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="hit_timing_") as tmp:
        bag = Path(a.bag) if a.bag else record(a.scenario, a.sim_time, Path(a.keep or tmp))
        rows = hit_rows(bag)
    res = summarise(rows, a.outlier_ms)
    report(res)
    (HERE / "results").mkdir(exist_ok=True)
    (HERE / "results/hit_timing.json").write_text(json.dumps({"summary": res, "hits": rows}, indent=1))
    print("\nwrote bench/results/hit_timing.json")
    return 0


if __name__ == "__main__":
    sys.exit(main())
