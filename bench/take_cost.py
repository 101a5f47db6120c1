"""CPU per received message of a 1 kHz stream, by how a node reads it (why
node_runtime.fast_subscription and the on-demand reads exist).

    python bench/take_cost.py [--messages 20000] [--type odometry|joint_state]

A publisher process sends ``--messages`` messages; this process receives them each of these
ways, one after the other, and prints the CPU time of this process (user + system, DDS
threads included) per message, as a ratio of ``callback`` measured in the same run:

  callback        create_subscription, rclpy deserializes (the default)
  callback_raw    raw=True, the bytes only
  fast            node_runtime.fast_subscription: raw + rosbags' CDR deserializer
  take_raw        raw bytes drained from an unspun helper node's queue by a timer
Writes bench/results/take_cost.json.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
from pathlib import Path

import rclpy
from nav_msgs.msg import Odometry
from rclpy.experimental import EventsExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from volley_common.node_runtime import fast_subscription, take_newest, unspun_helper_node

HERE = Path(__file__).resolve().parent
TYPES = {"odometry": Odometry, "joint_state": JointState}
PUBLISHER = r"""
import sys, time
import rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState
cls = {"odometry": Odometry, "joint_state": JointState}[sys.argv[2]]
rclpy.init()
node = Node("take_cost_publisher")
pub = node.create_publisher(cls, "/take_cost", QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
while pub.get_subscription_count() == 0:
    time.sleep(0.01)
time.sleep(1.0)
msg = cls()
if cls is JointState:
    msg.name, msg.position, msg.velocity, msg.effort = ["a", "b", "c"], [1.0, 2.0, 3.0], [0.0] * 3, [0.0] * 3
for i in range(int(sys.argv[1])):
    msg.header.stamp.nanosec = i
    pub.publish(msg)
    if i % 10 == 0:
        time.sleep(0.0005)
time.sleep(2.0)
"""


def cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def measure(way: str, cls, n: int) -> float:
    """µs of CPU per message received ``way``."""
    rclpy.init()
    node = rclpy.create_node(f"take_cost_{way}")
    executor = EventsExecutor()
    executor.add_node(node)
    got = [0]
    count = lambda _msg: got.__setitem__(0, got[0] + 1)  # noqa: E731
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    helper = None
    if way == "callback":
        node.create_subscription(cls, "/take_cost", count, qos)
    elif way == "callback_raw":
        node.create_subscription(cls, "/take_cost", count, qos, raw=True)
    elif way == "fast":
        fast_subscription(node, cls, "/take_cost", count, qos)
    else:
        helper = unspun_helper_node(node, "helper")
        sub = helper.create_subscription(cls, "/take_cost", lambda _: None, qos, raw=True)

        def drain():
            while take_newest(sub, cls, True) is not None:
                got[0] += 1

        node.create_timer(0.02, drain)
    pub = subprocess.Popen([sys.executable, "-c", PUBLISHER, str(n), next(k for k, v in TYPES.items() if v is cls)])
    try:
        c0 = g0 = None
        deadline = time.monotonic() + 120
        while got[0] < n and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
            if c0 is None and got[0]:
                c0, g0 = cpu(), got[0]
        per = (cpu() - c0) / max(got[0] - g0, 1) * 1e6 if c0 is not None else float("nan")
    finally:
        pub.kill()
        pub.wait()
        executor.shutdown()
        if helper is not None:
            helper.destroy_node()
        node.destroy_node()
        rclpy.shutdown()
    return per


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--messages", type=int, default=20000)
    ap.add_argument("--type", choices=list(TYPES), default="odometry")
    args = ap.parse_args()
    ways = ("callback", "callback_raw", "fast", "take_raw")
    result = {w: measure(w, TYPES[args.type], args.messages) for w in ways}
    print(f"\nCPU per {args.type} message received ({args.messages} messages):")
    for w in ways:
        print(f"  {w:<13}{result[w]:>8.1f} us  {result[w] / result['callback']:>5.2f}x callback")
    out = HERE / "results" / "take_cost.json"
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps({"type": args.type, "messages": args.messages, "us_per_message": result}, indent=2))
    print(f"raw numbers: {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
