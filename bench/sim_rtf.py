"""Real-time factor of air_table_sim in lockstep with two controller processes, beside the
bare MuJoCo step rate measured in the same run (issue #2, part 7).

    make bench            (or: python bench/sim_rtf.py [--sim-time 5] [--repeats 3])

Runs, each `--repeats` times, interleaved so machine drift hits all alike:
  bare        mujoco.mj_step on the cell model, in this process
  core        volley_sim.sim_core.AirTableSim.step (physics + the Python around it)
  free        the sim node in lockstep with no controller (publishing, no waiting)
  lockstep    the sim node in lockstep with two answering controller processes
              (bench/answering_controller.py: gravity compensation with Pinocchio)
  lockstep_st the same with the sim on rclpy's SingleThreadedExecutor (executor baseline)
  followers   lockstep, plus ``--followers`` idle nodes that only follow /clock (use_sim_time,
              spun like every node of the cell: bench/clock_cost.py's idle node). The juggle
              cell has 11 nodes besides the sim and the controllers, all on sim time
              (DESIGN.md §5); this run is the cell with none of their work, the ceiling of its
              lockstep RTF on this machine. ``--followers 0`` leaves it out.
Prints medians, ratios against `bare`, and where the sim's time goes per step (physics,
publishing, waiting for answers incl. callbacks); writes bench/results/sim_rtf.json.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import sys
import time
from pathlib import Path

import mujoco

from volley_bringup import cells
from volley_bringup.orchestration import ProcessGroup, allocate_domain_id, release_domain_id
from volley_description import load_cell
from volley_sim.sim_core import AirTableSim

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from clock_cost import IDLE_NODE  # noqa: E402  (the same idle node)

SUMMARY = re.compile(
    r"summary: (\d+) steps, ([\d.]+) s sim time in ([\d.]+) s wall \(RTF ([\d.]+)\).*"
    r"us/step physics=(\d+) publish=(\d+) wait\+callbacks=(\d+)"
)


def bare_rtf(seconds: float) -> float:
    cell = load_cell()
    data = cell.make_data()
    n = int(seconds / cell.model.opt.timestep)
    t = time.perf_counter()
    for _ in range(n):
        mujoco.mj_step(cell.model, data)
    return n * cell.model.opt.timestep / (time.perf_counter() - t)


def core_rtf(seconds: float) -> float:
    sim = AirTableSim()
    n = int(seconds / sim.dt)
    t = time.perf_counter()
    for _ in range(n):
        sim.step()
    return n * sim.dt / (time.perf_counter() - t)


def node_run(sim_time: float, controllers: bool, executor: str, followers: int = 0) -> dict:
    """One sim process (plus two controller processes, plus ``followers`` idle /clock
    followers); the sim's own summary line gives the RTF measured from its first step, after
    the controllers were found."""
    domain = allocate_domain_id()
    try:
        with ProcessGroup(domain, echo=False) as group:
            for i in range(followers):
                group.start_process(f"follower_{i}", [sys.executable, "-c", IDLE_NODE, "on"])
            for i in range(followers):
                if not group.wait_for_output(f"follower_{i}", "ready", timeout=60):
                    raise RuntimeError(f"idle follower {i} did not start: {group.output(f'follower_{i}')}")
            if controllers:
                for robot in ("left", "right"):
                    group.start_process(
                        f"controller_{robot}", [sys.executable, str(HERE / "answering_controller.py"), robot]
                    )
            sim = cells.sim_node()  # the sim alone: the bench's controllers answer
            sim.parameters.update(
                {
                    "max_sim_time": float(sim_time),
                    "executor": executor,
                    "wait_for_controllers": 30.0 if controllers else 0.0,
                }
            )
            group.start([sim])
            group.wait(duration=sim_time * 20 + 60)
        out = "\n".join(group.output("air_table_sim"))  # after stop(): every line read
        m = SUMMARY.search(out)
        if not m:
            raise RuntimeError(f"no summary from the sim:\n{out[-2000:]}")
        steps, simt, wall, rtf, phys, pub, wait = m.groups()
        missed = re.search(r"missed commands=(\{[^}]*\})", out).group(1)
        return {
            "rtf": float(rtf),
            "steps": int(steps),
            "wall_s": float(wall),
            "us_physics": int(phys),
            "us_publish": int(pub),
            "us_wait": int(wait),
            "missed": missed,
        }
    finally:
        release_domain_id(domain)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sim-time", type=float, default=5.0, help="sim seconds per node run")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument(
        "--followers",
        type=int,
        default=11,
        help="idle /clock followers in the 'followers' run (the juggle cell's other nodes: 11; 0: no such run)",
    )
    ap.add_argument("--out", default=str(HERE / "results" / "sim_rtf.json"))
    args = ap.parse_args()
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

    kinds = ("free", "lockstep", "lockstep_st") + (("followers",) if args.followers > 0 else ())
    runs: dict[str, list] = {k: [] for k in ("bare", "core") + kinds}
    for i in range(args.repeats):
        print(f"[{i + 1}/{args.repeats}] bare MuJoCo, sim core, free-running node, lockstep x2 ...", flush=True)
        runs["bare"].append(bare_rtf(2.0))
        runs["core"].append(core_rtf(2.0))
        runs["free"].append(node_run(args.sim_time, controllers=False, executor="events"))
        runs["lockstep"].append(node_run(args.sim_time, controllers=True, executor="events"))
        runs["lockstep_st"].append(node_run(args.sim_time, controllers=True, executor="single_threaded"))
        if args.followers > 0:
            runs["followers"].append(
                node_run(args.sim_time, controllers=True, executor="events", followers=args.followers)
            )

    def med(key, field=None):
        vals = [r[field] if field else r for r in runs[key]]
        return statistics.median(vals)

    bare = med("bare")
    print(f"\nreal-time factor, median of {args.repeats} (sim seconds per wall second):")
    print(f"  {'run':<13}{'RTF':>9}{'/ bare':>9}   per step: physics  publish  wait+callbacks   missed")
    print(f"  {'bare':<13}{bare:>9.1f}{1.0:>9.3f}")
    print(f"  {'core':<13}{med('core'):>9.1f}{med('core') / bare:>9.3f}")
    for key in kinds:
        r = med(key, "rtf")
        print(
            f"  {key:<13}{r:>9.2f}{r / bare:>9.4f}   {med(key, 'us_physics'):>12.0f} us {med(key, 'us_publish'):>5.0f} us "
            f"{med(key, 'us_wait'):>9.0f} us   {runs[key][-1]['missed']}"
        )
    ls, st = med("lockstep", "rtf"), med("lockstep_st", "rtf")
    print(
        f"\nlockstep with two controllers: RTF {ls:.2f} (target >= 1.5); "
        f"EventsExecutor / SingleThreadedExecutor = {ls / st:.2f}x"
    )
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(
        json.dumps({"sim_time": args.sim_time, "followers": args.followers, "runs": runs}, indent=2)
    )
    if args.followers > 0:
        fo = med("followers", "rtf")
        print(
            f"lockstep with two controllers and {args.followers} idle /clock followers: RTF {fo:.2f} "
            f"({fo / ls:.2f}x lockstep without them): the ceiling of the whole cell's lockstep RTF here"
        )
    print(f"raw numbers: {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
