"""What following /clock costs a node: CPU of an idle rclpy node with ``use_sim_time`` on,
beside the same node with it off, in the same run (#6 note: the cell's real-time factor).

    python bench/clock_cost.py [--rate 1000] [--seconds 10]

This script publishes /clock at ``--rate`` Hz (the sim publishes it every 1 ms step, DESIGN.md
§5) and starts two idle nodes as separate processes through the orchestration, spun the way
every node of the cell spins (volley_common.node_runtime: EventsExecutor, spin_once):
  off   use_sim_time false (the baseline: no /clock subscription)
  on    use_sim_time true  (rclpy's TimeSource takes and converts every /clock message)
Prints each node's CPU in percent of one core and the difference per 1000 /clock messages;
writes bench/results/clock_cost.json. The cell runs about 14 nodes with use_sim_time.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import rclpy
from rosgraph_msgs.msg import Clock

from volley_bringup.orchestration import ProcessGroup, allocate_domain_id, release_domain_id

HERE = Path(__file__).resolve().parent

IDLE_NODE = """
import sys
import rclpy
import rclpy.executors
from rclpy.node import Node
from rclpy.parameter import Parameter
from volley_common.node_runtime import make_executor, spin_once
rclpy.init()
node = Node("idle_" + sys.argv[1], parameter_overrides=[Parameter("use_sim_time", value=sys.argv[1] == "on")])
executor = make_executor(node)
print("ready", flush=True)
try:
    while rclpy.ok():
        spin_once(executor, node.context, 0.1)
except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
    pass
"""


def cpu_seconds(pid: int) -> float:
    with open(f"/proc/{pid}/stat", encoding="utf-8") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rate", type=float, default=1000.0, help="/clock messages per second (default 1000)")
    ap.add_argument("--seconds", type=float, default=10.0, help="how long to publish (default 10)")
    args = ap.parse_args()
    if not (1.0 <= args.rate <= 10000.0 and args.seconds > 0):
        ap.error("--rate must be in [1, 10000] Hz and --seconds positive")
    domain = allocate_domain_id()
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    node = None
    try:
        rclpy.init()
        node = rclpy.create_node("clock_cost_bench")
        pub = node.create_publisher(Clock, "/clock", 10)
        with ProcessGroup(domain, echo=False) as group:
            pids = {v: group.start_process(v, [sys.executable, "-c", IDLE_NODE, v]) for v in ("off", "on")}
            for v in pids:
                if not group.wait_for_output(v, "ready", timeout=30):
                    raise SystemExit(f"the idle node '{v}' did not start: {group.output(v)}")
            deadline = time.monotonic() + 30  # the "on" node's /clock reader matched
            while pub.get_subscription_count() < 1:
                if time.monotonic() > deadline:
                    raise SystemExit("the use_sim_time node never subscribed to /clock")
                time.sleep(0.1)
            time.sleep(1.0)
            before = {v: cpu_seconds(p) for v, p in pids.items()}
            msg, n, t0 = Clock(), 0, time.monotonic()
            print(f"publishing /clock at {args.rate:g} Hz for {args.seconds:g} s ...", flush=True)
            while time.monotonic() - t0 < args.seconds:
                n += 1
                msg.clock.sec, msg.clock.nanosec = divmod(n * int(1e9 / args.rate), 1_000_000_000)
                pub.publish(msg)
                time.sleep(max(0.0, t0 + n / args.rate - time.monotonic()))
            wall = time.monotonic() - t0
            cpu = {v: 100.0 * (cpu_seconds(p) - before[v]) / wall for v, p in pids.items()}
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        release_domain_id(domain)
    rate = n / wall
    extra = cpu["on"] - cpu["off"]
    print(
        f"/clock {rate:.0f} per s: idle node, use_sim_time off {cpu['off']:.1f} % of a core (baseline), "
        f"on {cpu['on']:.1f} % ({extra:+.1f} points, {extra * 1000.0 / rate:.1f} % of a core "
        f"per 1000 /clock per s)"
    )
    out = {
        "clock_rate": rate,
        "seconds": wall,
        "cpu_percent_off": cpu["off"],
        "cpu_percent_on": cpu["on"],
        "extra_percent": extra,
    }
    (HERE / "results").mkdir(exist_ok=True)
    (HERE / "results" / "clock_cost.json").write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
