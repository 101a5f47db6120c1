"""What a full garbage collection costs a node, with and without the start-up objects frozen.

    python bench/gc_pause.py [--nodes deformation_planner ct_pd_controller air_table_sim] [--repeats 5]

Every node of the cell runs ``node_runtime.freeze_startup_objects`` once it is built:
``gc.collect()`` then ``gc.freeze()``, so later full collections skip what start-up built.
For each node class this bench, in a fresh process per node (its own ROS domain, default
parameters, nothing spinning), builds the node as ``run_node`` does, then times
``gc.collect()`` ``--repeats`` times before freezing (the baseline: what a full collection
cost the nodes before) and ``--repeats`` times after, in the same process. CPU time of the
collecting thread (``time.thread_time``), so a busy machine stretches neither; the ratio is
the figure to read. Writes bench/results/gc_pause.json.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent

#: node -> (module, class, ROS arguments)
NODES = {
    "deformation_planner": ("volley_planner.deformation_planner_node", "DeformationPlannerNode", ["-r", "__ns:=/left"]),
    "ct_pd_controller": ("volley_control.ct_pd_controller_node", "CtPdControllerNode", ["-r", "__ns:=/left"]),
    "air_table_sim": ("volley_sim.air_table_sim_node", "AirTableSimNode", []),
    "hit_strategy": ("volley_planner.hit_strategy_node", "HitStrategyNode", ["-r", "__ns:=/left"]),
    "referee": ("volley_referee.referee_node", "RefereeNode", []),
}


def collect_ms(repeats: int) -> list[float]:
    out = []
    for _ in range(repeats):
        t0 = time.thread_time()
        gc.collect()
        out.append((time.thread_time() - t0) * 1e3)
    return out


def child(name: str, repeats: int) -> dict:
    import importlib

    import rclpy

    from volley_common.node_runtime import freeze_startup_objects

    module, cls, ros_args = NODES[name]
    rclpy.init(args=["gc_pause", "--ros-args", *ros_args])
    node = getattr(importlib.import_module(module), cls)()
    tracked = len(gc.get_objects())
    before = collect_ms(repeats)
    os.environ.pop("VOLLEY_GC_FREEZE", None)
    freeze_startup_objects()
    after = collect_ms(repeats)
    res = {
        "node": name,
        "tracked_objects": tracked,
        "frozen": gc.get_freeze_count(),
        "full_collection_ms_before": float(np.median(before)),
        "full_collection_ms_after": float(np.median(after)),
    }
    node.destroy_node()
    rclpy.try_shutdown()
    return res


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument(
        "--nodes",
        nargs="+",
        default=["deformation_planner", "ct_pd_controller", "air_table_sim"],
        choices=sorted(NODES),
    )
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--child", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        print(json.dumps(child(a.child, a.repeats)))
        return 0
    from volley_bringup.orchestration import allocate_domain_id, release_domain_id

    rows = []
    for name in a.nodes:
        domain = allocate_domain_id()
        try:
            env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
            print(f"building {name} ...", flush=True)
            out = subprocess.run(
                [sys.executable, __file__, "--child", name, "--repeats", str(a.repeats)],
                env=env,
                capture_output=True,
                text=True,
                timeout=300,
            )
        finally:
            release_domain_id(domain)
        if out.returncode != 0:
            print(out.stderr[-2000:], file=sys.stderr)
            return 1
        rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
    print(f"{'node':22s} {'tracked':>8s} {'full gc before':>15s} {'after freeze':>13s} {'ratio':>9s}")
    for r in rows:
        r["ratio"] = r["full_collection_ms_after"] / r["full_collection_ms_before"]
        print(
            f"{r['node']:22s} {r['tracked_objects']:8d} {r['full_collection_ms_before']:12.2f} ms "
            f"{r['full_collection_ms_after']:10.3f} ms {r['ratio']:9.5f}"
        )
    path = HERE / "results" / "gc_pause.json"
    path.parent.mkdir(exist_ok=True)
    path.write_text(json.dumps({"repeats": a.repeats, "nodes": rows}, indent=2) + "\n")
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
