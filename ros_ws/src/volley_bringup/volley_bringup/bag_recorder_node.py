"""bag_recorder: record every topic of the graph (or a list) to a rosbag2 MCAP bag (issue #6).

  in   every topic (or ``topics``), found by polling the graph every ``discovery_period``
  out  /diagnostics  counters: received per topic, messages lost per topic (DDS sample-lost
                     events), topics skipped and why
  out  the bag: ``output``/metadata.yaml (rosbag2 version 9) + ``output``/<name>.mcap
       (zstd-compressed chunks), written by volley_bringup.bags (rosbags)

Like ``ros2 bag record``: each subscription is ``raw=True``, so the bag holds the serialized
bytes exactly as published (nothing re-serialized). The subscription's QoS adapts to the
publishers (reliable only if every publisher offers reliable, e.g. best effort for the
sensor-data /mocap/puck/pose; transient local only if all offer it) with a deep keep-last
queue (``queue_depth``) that rides out a stall of this process; the publishers' offered
profiles go into the bag. Each message is logged with its receive time on the node clock:
the system clock by default (rosbag2's default), sim time with ``use_sim_time:=true``. With
sim time the log time is the newer of the clock and the newest stamp recorded on the sim's
own state topics and the controllers' answers (``SIM_TIME_TOPICS``: stamped with the sim time
of their 1 ms step), so log times keep the step's resolution while /clock comes every 10 ms.
A sample on those topics stamped like the one before it on the same topic (the sim sending a
joint state again to a controller that had not matched it, and the controller's answer to
it) is not recorded twice.

SIGINT/SIGTERM finalise the bag (MCAP summary + metadata.yaml) before exit code 0.
"""

from __future__ import annotations

import fnmatch
import importlib
import time
from collections import Counter

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.event_handler import SubscriptionEventCallbacks

from volley_common.node_runtime import (
    ThrottledWarnings,
    cdr_stamp_ns,
    quiet_at_shutdown,
    run_node,
)

from volley_common.params import Param, ParameterSpec

from . import bags

#: topics whose header stamp is the sim time of a step: the sim's states and the controllers'
#: answers to them (a state sent again is answered again: the repeat is not recorded)
SIM_TIME_TOPICS = ("/sim/*/ground_truth", "/*/joint_states", "/*/effort_command")
#: ns: a stamp further ahead of the node clock than this is not taken as the time
MAX_STAMP_LEAD_NS = 1_000_000_000
#: rosbag2 leaves these out unless asked (--include-hidden-topics); so do we.
HIDDEN_PREFIX = "_"
SPEC = ParameterSpec(
    Param("output", "", "bag directory to create (must not exist); empty: rosbag2_YYYY_MM_DD-HH_MM_SS"),
    Param("topics", [""], "topics to record; empty (['']): every topic of the graph"),
    Param("exclude", [""], "fnmatch patterns of topics not to record, e.g. '/rosout'"),
    Param("include_hidden_topics", False, "also record hidden topics (a name part starting with '_')"),
    Param("compression", "zstd", "zstd (MCAP chunk compression) or none", choices=("zstd", "none")),
    Param(
        "queue_depth",
        10000,
        "keep-last depth of every subscription (messages buffered while this process is busy)",
        range=(1, 10**6),
    ),
    Param("discovery_period", 0.05, "wall seconds between polls of the graph for new topics", range=(0.01, 60.0)),
    Param("diagnostics_period", 1.0, "seconds (node clock) between /diagnostics reports", range=(0.01, 60.0)),
    Param(
        "flush_period",
        1.0,
        "seconds (node clock) between chunk flushes to disk: a killed recording loses at most about this much (`volley bag reindex` rebuilds it)",
        range=(0.05, 60.0),
    ),
    Param("warn_throttle", 5.0, "wall seconds between repeated warnings about the same topic", range=(0.0, 600.0)),
)


def qos_spec(profile) -> bags.QosSpec:
    """rclpy QoSProfile -> the plain numbers volley_bringup.bags stores."""
    return bags.QosSpec(
        int(profile.history),
        int(profile.depth),
        int(profile.reliability),
        int(profile.durability),
        profile.deadline.nanoseconds,
        profile.lifespan.nanoseconds,
        int(profile.liveliness),
        profile.liveliness_lease_duration.nanoseconds,
        bool(profile.avoid_ros_namespace_conventions),
    )


def message_class(msgtype: str):
    """``pkg/msg/Type`` -> the generated Python class (rosidl_runtime_py.get_message does the same)."""
    pkg, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def is_hidden(topic: str) -> bool:
    return any(part.startswith(HIDDEN_PREFIX) for part in topic.split("/") if part)


class BagRecorderNode(Node):
    def __init__(self):
        super().__init__("bag_recorder")
        p = SPEC.declare(self)
        self.topics = [t if t.startswith("/") else "/" + t for t in p["topics"] if t]
        self.exclude = [x for x in p["exclude"] if x]
        self.include_hidden = p["include_hidden_topics"]
        self.queue_depth = p["queue_depth"]
        self.warn_period = p["warn_throttle"]
        output = p["output"] or bags.default_bag_name()
        self.writer = bags.BagWriter(output, compression=p["compression"])  # BagError (ValueError): exit 2
        self.writer.open()
        self.path = self.writer.path
        self.subscriptions_by_topic: dict[str, object] = {}
        self.connections: dict[str, object] = {}
        self.received: Counter = Counter()
        self.drained = 0
        self.lost: Counter = Counter()
        self.repeats: Counter = Counter()
        self.skipped: dict[str, str] = {}
        self._warn = ThrottledWarnings(self.get_logger(), p["warn_throttle"])
        self._clock = self.get_clock()
        self._sim_time = self.get_parameter("use_sim_time").value
        self._stamp_topics: set = set()  # recorded topics whose header stamps are a step's sim time
        self._stamp_ns = 0
        self._last_stamp: dict[str, int] = {}  # per stamp topic: the last stamp recorded
        self.started_wall = time.monotonic()
        self.pub_diag = self.create_publisher(
            DiagnosticArray, "/diagnostics", QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        )
        self.create_timer(p["discovery_period"], self._discover)
        self.create_timer(p["diagnostics_period"], self._publish_diagnostics)
        self.create_timer(p["flush_period"], self.writer.flush)
        self._discover()
        what = (
            ", ".join(self.topics)
            if self.topics
            else "every topic" + ("" if self.include_hidden else " (hidden ones excluded)")
        )
        self.get_logger().info(
            f"recording {what} to {self.path} (rosbag2 v{bags.BAG_VERSION}, mcap, "
            f"compression {p['compression']}), log time = "
            f"{'sim time' if self.get_parameter('use_sim_time').value else 'system time'} at receipt, "
            f"queue depth {self.queue_depth}"
        )

    # --- discovery -----------------------------------------------------------------------
    def _wanted(self, topic: str) -> bool:
        if self.topics:
            return topic in self.topics
        if not self.include_hidden and is_hidden(topic):
            return False
        return not any(fnmatch.fnmatchcase(topic, pattern) for pattern in self.exclude)

    @quiet_at_shutdown
    def _discover(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if topic in self.subscriptions_by_topic or topic in self.skipped or not self._wanted(topic):
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue  # only subscribers so far: its type and QoS come with the first publisher
            if len(types) != 1:
                self._skip(topic, f"{len(types)} types on the graph ({', '.join(types)}); rosbag2 records one")
                continue
            msgtype = types[0]
            try:
                cls = message_class(msgtype)
            except (ImportError, AttributeError, ValueError) as err:
                self._skip(topic, f"type {msgtype} is not importable here ({err})")
                continue
            offered = [qos_spec(info.qos_profile) for info in publishers]
            hashes = {str(info.topic_type_hash) for info in publishers}
            try:
                conn = self.writer.add_topic(
                    topic, msgtype, offered, type_hash=hashes.pop() if len(hashes) == 1 else None
                )
            except bags.BagError as err:
                self._skip(topic, str(err))
                continue
            adapted = bags.playback_qos(offered, depth=self.queue_depth)
            qos = QoSProfile(
                history=HistoryPolicy.KEEP_LAST,
                depth=adapted.depth,
                reliability=ReliabilityPolicy(adapted.reliability),
                durability=DurabilityPolicy(adapted.durability),
            )
            self.connections[topic] = conn
            if any(fnmatch.fnmatchcase(topic, pat) for pat in SIM_TIME_TOPICS):
                self._stamp_topics.add(topic)
            events = SubscriptionEventCallbacks(message_lost=lambda info, t=topic: self._on_lost(t, info))
            self.subscriptions_by_topic[topic] = self.create_subscription(
                cls, topic, lambda data, c=conn: self._on_message(c, data), qos, raw=True, event_callbacks=events
            )
            self.get_logger().info(f"recording {topic} [{msgtype}] {adapted.describe()}")
        for topic in self.topics:
            if topic not in self.subscriptions_by_topic and topic not in self.skipped:
                self._warn(f"wait:{topic}", f"topics: {topic} has no publisher yet; waiting for it")

    def _skip(self, topic: str, why: str) -> None:
        self.skipped[topic] = why
        self.get_logger().warning(f"not recording {topic}: {why}")

    # --- recording -----------------------------------------------------------------------
    def _on_message(self, conn, data: bytes) -> None:
        # Hot path (about 10^4 calls/s in the cell): no decorator, no logging.
        now = self._clock.now().nanoseconds
        if conn.topic in self._stamp_topics:
            try:
                stamp = cdr_stamp_ns(data)
            except ValueError:
                stamp = None  # recorded as it came; its log time is the clock's
            if stamp is not None:
                if self._last_stamp.get(conn.topic) == stamp:
                    self.repeats[conn.topic] += 1
                    return
                self._last_stamp[conn.topic] = stamp
                if self._sim_time and stamp <= now + MAX_STAMP_LEAD_NS:  # one stamp far ahead must not
                    self._stamp_ns = max(self._stamp_ns, stamp)  # move all later log times
            now = max(now, self._stamp_ns)
        try:
            self.writer.write(conn, now, data)
        except Exception:
            if self.writer.closed or not self.context.ok():
                return  # a message delivered while the bag is being finalised
            raise
        self.received[conn.topic] += 1

    def _on_lost(self, topic: str, info) -> None:
        n = int(info.total_count_change)
        self.lost[topic] += n
        self._warn(
            f"lost:{topic}", f"{topic}: {n} message(s) lost before reaching the recorder ({self.lost[topic]} so far)"
        )

    # --- reporting -----------------------------------------------------------------------
    def counter_values(self) -> dict:
        v = {
            "bag": str(self.path),
            "topics_recorded": len(self.connections),
            "messages_received": sum(self.received.values()),
            "messages_lost": sum(self.lost.values()),
        }
        v.update({f"received{t}": n for t, n in sorted(self.received.items())})
        v.update({f"lost{t}": n for t, n in sorted(self.lost.items())})
        v.update({f"repeated{t}": n for t, n in sorted(self.repeats.items())})
        v.update({f"skipped{t}": why for t, why in sorted(self.skipped.items())})
        return v

    @quiet_at_shutdown
    def _publish_diagnostics(self) -> None:
        self.pub_diag.publish(self.diagnostics())

    def diagnostics(self) -> DiagnosticArray:
        v = self.counter_values()
        trouble = bool(self.lost) or bool(self.skipped)
        st = DiagnosticStatus(
            level=DiagnosticStatus.WARN if trouble else DiagnosticStatus.OK,
            name="bag_recorder",
            hardware_id="volley_cell",
            message="counters since start" + (" (lost messages or skipped topics)" if trouble else ""),
            values=[KeyValue(key=k, value=str(n)) for k, n in v.items()],
        )
        arr = DiagnosticArray(status=[st])
        arr.header.stamp = self._clock.now().to_msg()
        return arr

    def summary(self) -> str:
        self.finalise()
        per_topic = ", ".join(f"{t}={n}" for t, n in sorted(self.received.items()))
        return (
            f"summary: bag {self.path} finalised: {sum(self.received.values())} messages on "
            f"{len(self.connections)} topics in {time.monotonic() - self.started_wall:.1f} s wall "
            f"({per_topic or 'none'}; {self.drained} taken from the queues at stop); lost={dict(self.lost) or 0}; "
            f"skipped={self.skipped or 0}"
        )

    def finalise(self) -> None:
        """Write the MCAP summary and metadata.yaml (once). Subscriptions go first so no
        callback writes into a closing bag."""
        if self.writer.closed:
            return
        for topic, sub in list(self.subscriptions_by_topic.items()):
            self._drain(sub, self.connections[topic])
            self.destroy_subscription(sub)
        self.writer.set_custom_data("volley/recorder_lost", ",".join(f"{t}={n}" for t, n in sorted(self.lost.items())))
        self.writer.close()

    def _drain(self, sub, conn) -> None:
        """Write what DDS already delivered to ``sub`` but the executor has not run yet (a
        stop right after a burst), so SIGINT/SIGTERM lose nothing that reached us."""
        try:
            with sub.handle:
                while True:
                    taken = sub.handle.take_message(sub.msg_type, True)
                    if taken is None:
                        return
                    self.writer.write(conn, self._clock.now().nanoseconds, taken[0])
                    self.received[conn.topic] += 1
                    self.drained += 1
        except Exception as err:  # noqa: BLE001 - e.g. the context already invalid: nothing more to take
            self.get_logger().debug(f"{conn.topic}: drain stopped ({err})")

    def destroy_node(self):
        try:
            self.finalise()
        finally:
            super().destroy_node()


def main(args=None) -> int:
    return run_node(BagRecorderNode, "bag_recorder", args)


if __name__ == "__main__":
    raise SystemExit(main())
