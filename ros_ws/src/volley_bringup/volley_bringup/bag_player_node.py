"""bag_player: replay a rosbag2 bag with its recorded timing (issue #6), like ``ros2 bag play``.

  in   the bag ``bag`` (read with rosbags: metadata.yaml + MCAP)
  out  every recorded topic (or ``topics``) with the recorded type and offered QoS, the
       serialized bytes published as they are (``publisher.publish(bytes)``: nothing is
       deserialized or re-serialized)
  out  /clock (rosgraph_msgs/Clock) only with ``clock:=true``: the recorded /clock messages
       when the bag has them (the cell's sim time, exactly), else the playback position in
       bag time every 1/``clock_rate`` s, as ``ros2 bag play --clock`` does

A message logged at t is published ``(t - t0) / rate`` wall seconds after playback starts,
t0 = bag start + ``start_offset``. ``loop`` starts over at the end. A recorded /clock is not
replayed unless ``clock`` is set (two clocks would fight a running sim). The node exits 0
when playback ends (after reliable publishers' messages are acknowledged), and on Ctrl-C.
"""

from __future__ import annotations

import time

import rclpy
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from volley_common.params import Param, ParameterSpec

from . import bags
from .bag_recorder_node import message_class

CLOCK_TOPIC = "/clock"
SPEC = ParameterSpec(
    Param("bag", "", "rosbag2 bag directory to play"),
    Param("rate", 1.0, "playback speed factor (2: twice as fast)", range=(1e-3, 1000.0)),
    Param("loop", False, "start over when the bag ends"),
    Param("topics", [""], "topics to play; empty (['']): every recorded topic"),
    Param("start_offset", 0.0, "seconds into the bag to start from", range=(0.0, 1e9)),
    Param("clock", False, "publish /clock: the recorded one, or the bag time at clock_rate"),
    Param("clock_rate", 100.0, "Hz of the synthesised /clock when the bag has none", range=(0.1, 10000.0)),
    Param("delay", 0.0, "wall seconds to wait before playing (discovery)", range=(0.0, 3600.0)),
    Param(
        "wait_for_subscribers",
        0.0,
        "wait up to this many wall seconds until every played topic has a subscriber",
        range=(0.0, 3600.0),
    ),
)


def rclpy_qos(spec: bags.QosSpec) -> QoSProfile:
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=max(1, spec.depth),
        reliability=ReliabilityPolicy(spec.reliability if spec.reliability in (1, 2) else 1),
        durability=DurabilityPolicy(spec.durability if spec.durability in (1, 2) else 2),
    )


class BagPlayerNode(Node):
    def __init__(self):
        super().__init__("bag_player")
        p = SPEC.declare(self)
        if not p["bag"]:
            raise ValueError("bag: no bag given (parameter 'bag', a rosbag2 directory)")
        self.summary_info = bags.bag_info(p["bag"])  # BagError (a ValueError): FATAL, exit 2
        self.rate = p["rate"]
        self.loop = p["loop"]
        self.clock = p["clock"]
        self.clock_period = 1.0 / p["clock_rate"]
        self.delay = p["delay"]
        self.wait_for_subscribers = p["wait_for_subscribers"]
        requested = [t if t.startswith("/") else "/" + t for t in p["topics"] if t]
        topics = (
            bags.check_topics(self.summary_info, requested) if requested else [t.name for t in self.summary_info.topics]
        )
        self.bag_has_clock = any(t.name == CLOCK_TOPIC for t in self.summary_info.topics)
        if not self.clock:
            topics = [t for t in topics if t != CLOCK_TOPIC]
        elif self.bag_has_clock and CLOCK_TOPIC not in topics:
            topics.append(CLOCK_TOPIC)
        if not topics:
            raise ValueError(
                f"topics: nothing to play from {self.summary_info.path} (only /clock, which needs clock:=true)"
            )
        self.topics = topics
        offset_ns = int(round(p["start_offset"] * 1e9))
        if offset_ns > self.summary_info.end_ns - self.summary_info.start_ns:
            raise ValueError(
                f"start_offset: {p['start_offset']} s is beyond the bag's {self.summary_info.duration_s:.3f} s"
            )
        self.t0_ns = self.summary_info.start_ns + offset_ns
        playback = bags.topic_playback(self.summary_info)
        self.publishers_by_topic = {}
        for topic in topics:
            msgtype, qos = playback[topic]
            self.publishers_by_topic[topic] = self.create_publisher(message_class(msgtype), topic, rclpy_qos(qos))
        self.clock_pub = (
            self.create_publisher(Clock, CLOCK_TOPIC, 10) if self.clock and not self.bag_has_clock else None
        )
        self.published = 0
        self.passes = 0
        self.late_max_s = 0.0
        self.get_logger().info(
            f"playing {self.summary_info.path} ({self.summary_info.duration_s:.3f} s, "
            f"{self.summary_info.message_count} messages) from +{offset_ns / 1e9:.3f} s at rate {self.rate:g}"
            f"{', looping' if self.loop else ''}; topics {', '.join(topics)}"
            + (
                f"; /clock {'from the bag' if self.bag_has_clock else 'at %g Hz' % p['clock_rate']}"
                if self.clock
                else ""
            )
        )

    # --- the loop ------------------------------------------------------------------------
    def _ok(self) -> bool:
        return rclpy.ok(context=self.context)

    def _sleep_until(self, wall: float) -> bool:
        """Sleep in short slices so Ctrl-C is served; False once shut down."""
        while self._ok():
            left = wall - time.monotonic()
            if left <= 0:
                return True
            time.sleep(min(left, 0.05))
        return False

    def run(self, executor) -> None:
        if self.wait_for_subscribers > 0:
            deadline = time.monotonic() + self.wait_for_subscribers
            while (
                self._ok()
                and time.monotonic() < deadline
                and any(p.get_subscription_count() == 0 for p in self.publishers_by_topic.values())
            ):
                executor.spin_once(timeout_sec=0.02)
        if not self._sleep_until(time.monotonic() + self.delay):
            return
        try:
            while self._ok():
                self._play_once()
                self.passes += 1
                if not self.loop:
                    break
            self._wait_acked()
        except Exception:
            if self._ok():
                raise  # a real error; after Ctrl-C a failing publish is just the shutdown

    def _play_once(self) -> None:
        pubs = self.publishers_by_topic
        start = time.monotonic()
        next_clock = 0.0
        clock_msg = Clock()
        for topic, t_ns, raw in bags.read_messages(self.summary_info.path, self.topics, start_ns=self.t0_ns):
            due = start + bags.playback_due(t_ns, self.t0_ns, self.rate)
            if self.clock_pub is not None:
                while next_clock <= due - start:  # the playback position between messages
                    if not self._sleep_until(start + next_clock):
                        return
                    pos = self.t0_ns + int((time.monotonic() - start) * self.rate * 1e9)
                    clock_msg.clock.sec, clock_msg.clock.nanosec = divmod(min(pos, t_ns), 1_000_000_000)
                    self.clock_pub.publish(clock_msg)
                    next_clock += self.clock_period
            if not self._sleep_until(due):
                return
            self.late_max_s = max(self.late_max_s, time.monotonic() - due)
            pubs[topic].publish(raw)
            self.published += 1

    def _wait_acked(self) -> None:
        for pub in self.publishers_by_topic.values():
            if self._ok() and pub.qos_profile.reliability == ReliabilityPolicy.RELIABLE:
                pub.wait_for_all_acked(Duration(seconds=2.0))

    def summary(self) -> str:
        return (
            f"summary: published {self.published} messages from {self.summary_info.path} in "
            f"{self.passes} pass(es) at rate {self.rate:g}; latest publish {self.late_max_s * 1e3:.1f} ms "
            f"after its due time"
        )


def main(args=None) -> int:
    from volley_common.node_runtime import run_node

    return run_node(BagPlayerNode, "bag_player", args)


if __name__ == "__main__":
    raise SystemExit(main())
