"""Kill each node mid-rally and time the recovery (issue "Faults and bad input", restart).

    python bench/fault_recovery.py [--nodes left/ct_pd_controller ...] [--kill-at 7.5] [--after 6]

For each node of the ``human`` cell (lockstep, every node started with ``respawn``, as
``volley launch cell --scenario human --respawn``): the cell runs until ``--kill-at`` s of
sim time (the puck then flies towards the left robot), the node gets SIGKILL, the group
starts it again 1 s (wall) later with the same command line, and the run goes on for
``--after`` s of sim time. Printed per node, in sim time: when it was killed, how long until
the respawned process said it was ready, how long from then until the left robot's next hit
(the referee's ``hit left`` events; the issue's goal: within 1 s), and the referee's torque
samples outside their certified bounds for the left arm (must stay 0). Writes
bench/results/fault_recovery.json.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import sys
import threading
import time
from pathlib import Path

from volley_bringup import cells
from volley_bringup.orchestration import ProcessGroup, allocate_domain_id, release_domain_id

HERE = Path(__file__).resolve().parent
#: the line each node logs once it is ready (its first line would be too early for some)
READY = {
    "left/ct_pd_controller": "waiting for",
    "left/deformation_planner": "waiting for",
    "left/hit_strategy": "hit strategy for",
    "mocap_tracker": "",
    "puck_thrower": "throwing",
    "referee": "referee for",
}


class SimClock:
    """The newest /clock of ``domain``, from an rclpy probe in its own context."""

    def __init__(self, domain: int):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rosgraph_msgs.msg import Clock

        self.now = 0.0
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node("fault_recovery_probe", context=self.context)
        self.node.create_subscription(Clock, "/clock", self._on, 10)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        threading.Thread(target=self._spin, daemon=True).start()

    def _on(self, msg) -> None:
        self.now = max(self.now, msg.clock.sec + msg.clock.nanosec * 1e-9)

    def _spin(self) -> None:
        while self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.1)
            except Exception:  # noqa: BLE001 - the context went down while spinning
                return

    def wait(self, t: float, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while self.now < t:
            if time.monotonic() > deadline:
                raise TimeoutError(f"sim time {self.now:.2f} s, waited for {t:.2f} s")
            time.sleep(0.05)

    def close(self) -> None:
        import rclpy

        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def _wait_ready(group: ProcessGroup, label: str, old_pid: int, lines_before: int, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    marker = READY.get(label, "")
    while time.monotonic() < deadline:
        new = group.output(label)[lines_before:]
        if group.pid(label) != old_pid and any(marker in x for x in new):
            return
        group.wait(0.05)
    raise TimeoutError(f"{label} not back within {timeout:g} s")


def _hits_after(group: ProcessGroup, t: float) -> list[float]:
    found = (re.search(r"hit left t=([\d.]+) s", x) for x in group.output("referee"))
    return sorted(float(m.group(1)) for m in found if m and float(m.group(1)) > t)


def _outside(group: ProcessGroup) -> str:
    lines = [x for x in group.output("referee") if "summary:" in x]
    m = re.search(r"left: .*?torque (\d+)/(\d+) outside bounds", lines[-1]) if lines else None
    return f"{m.group(1)}/{m.group(2)}" if m else "n/a"


def run(label: str, kill_at: float, after: float) -> dict:
    domain = allocate_domain_id()
    nodes = cells.cell_nodes("human", overrides={"air_table_sim": {"max_sim_time": kill_at + after + 4.0}})
    clock = SimClock(domain)
    try:
        with ProcessGroup(domain, echo=False) as group:
            group.start(nodes, respawn=True)
            clock.wait(kill_at, timeout=300)
            old, before, t_kill = group.pid(label), len(group.output(label)), clock.now
            os.kill(old, signal.SIGKILL)
            _wait_ready(group, label, old, before, timeout=120)
            t_back = clock.now
            clock.wait(t_back + after, timeout=300)
            group.stop()
            hits = _hits_after(group, t_back)
            return {
                "node": label,
                "t_kill": t_kill,
                "back_after": t_back - t_kill,
                "next_hit_after_back": hits[0] - t_back if hits else None,
                "hits_after": len(hits),
                "left_torque_outside": _outside(group),
            }
    finally:
        clock.close()
        release_domain_id(domain)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--nodes", nargs="+", default=list(READY), help="node labels to kill, one run each")
    ap.add_argument("--kill-at", type=float, default=7.5, help="sim s at which the node is killed")
    ap.add_argument("--after", type=float, default=6.0, help="sim s to run on once it is back")
    a = ap.parse_args()
    rows = []
    for label in a.nodes:
        print(f"killing {label} at t={a.kill_at:g} s ...", file=sys.stderr, flush=True)
        rows.append(run(label, a.kill_at, a.after))
    print(
        f"\n{'node':26s} {'killed at':>9s} {'back after':>10s} {'next hit after back':>20s} {'hits':>5s}  torque outside"
    )
    for r in rows:
        nxt = "none" if r["next_hit_after_back"] is None else f"{r['next_hit_after_back']:.2f} s"
        print(
            f"{r['node']:26s} {r['t_kill']:8.2f}s {r['back_after']:9.2f}s {nxt:>20s} {r['hits_after']:5d}  "
            f"{r['left_torque_outside']}"
        )
    (HERE / "results").mkdir(exist_ok=True)
    (HERE / "results/fault_recovery.json").write_text(json.dumps(rows, indent=1))
    print("\nwrote bench/results/fault_recovery.json")
    return 0


if __name__ == "__main__":
    sys.exit(main())
