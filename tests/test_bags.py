"""Recording and replay (issue #6): `volley bag record|play|info` and the bag_recorder /
bag_player nodes as real processes.

record -> bag: the counts per topic equal what a test publisher published (it knows exactly),
the bag opens with rosbags' Reader and with mcap's indexed reader and holds the published
bytes; SIGINT/SIGTERM finalise it; replay republishes exactly those bytes; --rate 2 halves
the replay; bad input is one clear line and exit code 1 (CLI) or 2 (node), no traceback.
The lockstep cell (sim + 2 controllers) recorded: every step of the sim's topics is in the
bag, the controllers' topics from their first recorded step on without a gap.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from volley_bringup import bag_repair, bags, cells
from volley_bringup.orchestration import NodeSpec

pytestmark = pytest.mark.timeout(90)

VOLLEY = [sys.executable, "-m", "volley_bringup.cli"]

# A publisher that knows exactly what it sent: N JointStates at 1 kHz (reliable) and N/4
# PoseStamped at 250 Hz (sensor-data QoS, best effort) after the recorder has subscribed,
# message i carrying i; then it prints DONE and exits (n = -1: keeps publishing).
PUBLISHER = r"""
import sys, time
import rclpy
from geometry_msgs.msg import PoseStamped
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import JointState
n = int(sys.argv[1]); forever = n < 0
rclpy.init()
node = rclpy.create_node("bag_test_publisher")
js = node.create_publisher(JointState, "/test/joint_states", QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
pose = node.create_publisher(PoseStamped, "/test/pose", qos_profile_sensor_data)
deadline = time.monotonic() + 30
while (js.get_subscription_count() < 1 or pose.get_subscription_count() < 1) and time.monotonic() < deadline:
    time.sleep(0.02)
time.sleep(0.3)  # both sides matched
print("PUBLISHING", flush=True)
i, t0 = 0, time.monotonic()
try:
  while i < n or forever:
    m = JointState(name=["a", "b", "c"], position=[float(i), 2.0, 3.0])
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(i * 1_000_000, 1_000_000_000)
    js.publish(m)
    if i % 4 == 0:
        p = PoseStamped()
        p.header.frame_id = "table"
        p.pose.position.x = float(i)
        pose.publish(p)
    i += 1
    delay = t0 + i * 1e-3 - time.monotonic()
    if delay > 0:
        time.sleep(delay)
except KeyboardInterrupt:  # the test stops a publish-forever publisher with SIGINT
    sys.exit(0)
js.wait_for_all_acked()
print(f"DONE {i}", flush=True)
"""


def _record(ros_graph, out: Path, *topics: str, name: str = "record") -> int:
    pid = ros_graph.group.start_process(name, [*VOLLEY, "bag", "record", "-o", str(out), *topics])
    assert ros_graph.group.wait_for_output(name, "recording ", 20), ros_graph.group.output(name)
    return pid


def _wait_exit(ros_graph, name: str, timeout: float) -> int:
    deadline = time.monotonic() + timeout
    while ros_graph.group.poll()[name] is None:
        assert time.monotonic() < deadline, f"{name} still running: {ros_graph.group.output(name)[-10:]}"
        time.sleep(0.05)
    return ros_graph.group.poll()[name]


def _stop(ros_graph, name: str, sig=signal.SIGINT, timeout: float = 20) -> int:
    os.kill(ros_graph.group.pid(name), sig)
    return _wait_exit(ros_graph, name, timeout)


def _no_traceback(lines):
    assert not any("Traceback" in line for line in lines), "\n".join(lines[-30:])


def _published_bag(ros_graph, tmp_path, n=1000) -> Path:
    """A bag recorded by `volley bag record` from the test publisher (n JointStates, n/4 poses)."""
    out = tmp_path / "run"
    _record(ros_graph, out, "/test/joint_states", "/test/pose")
    ros_graph.group.start_process("publisher", [sys.executable, "-c", PUBLISHER, str(n)])
    assert _wait_exit(ros_graph, "publisher", 40) == 0, ros_graph.group.output("publisher")
    assert ros_graph.group.wait_for_output("publisher", f"DONE {n}", 1)
    time.sleep(0.5)
    assert _stop(ros_graph, "record") == 0
    _no_traceback(ros_graph.group.output("record"))
    return out


@pytest.mark.slow
def test_record_then_replay_gives_back_exactly_the_published_messages(ros_graph, tmp_path):
    n = 1000
    bag = _published_bag(ros_graph, tmp_path, n)

    # What the publisher sent, counted and checked message by message.
    info = bags.bag_info(bag)
    assert (info.version, info.storage) == (9, "mcap")
    assert info.compression.startswith("zstd") and info.chunks >= 1
    assert {t.name: t.count for t in info.topics} == {"/test/joint_states": n, "/test/pose": n // 4}
    assert {q.reliability for q in info.topic("/test/joint_states").offered_qos} == {1}  # reliable
    assert {q.reliability for q in info.topic("/test/pose").offered_qos} == {2}  # best effort
    recorded = {"/test/joint_states": [], "/test/pose": []}
    for topic, _, raw in bags.read_messages(bag):
        recorded[topic].append(raw)
    assert [deserialize_message(r, JointState).position[0] for r in recorded["/test/joint_states"]] == [
        float(i) for i in range(n)
    ]
    assert [deserialize_message(r, PoseStamped).pose.position.x for r in recorded["/test/pose"]] == [
        float(i) for i in range(0, n, 4)
    ]
    # Independent reader: the MCAP file itself, through mcap's indexed reader.
    via_mcap = {"/test/joint_states": [], "/test/pose": []}
    for topic, schema, _, data in bag_repair.read_mcap_messages(bag):
        via_mcap[topic].append(data)
        assert schema in ("sensor_msgs/msg/JointState", "geometry_msgs/msg/PoseStamped")
    assert via_mcap == recorded
    info_out = subprocess.run([*VOLLEY, "bag", "info", str(bag)], capture_output=True, text=True, timeout=30)
    assert info_out.returncode == 0 and "/test/joint_states" in info_out.stdout and "zstd" in info_out.stdout

    # Replay to the probe: the same bytes in the same order.
    got = {"/test/joint_states": [], "/test/pose": []}
    lock = threading.Lock()

    def keep(topic):
        def cb(raw):
            with lock:
                got[topic].append(raw)

        return cb

    deep = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)
    ros_graph.node.create_subscription(JointState, "/test/joint_states", keep("/test/joint_states"), deep, raw=True)
    ros_graph.node.create_subscription(
        PoseStamped,
        "/test/pose",
        keep("/test/pose"),
        QoSProfile(depth=5000, reliability=ReliabilityPolicy.BEST_EFFORT),
        raw=True,
    )
    ros_graph.group.start_process("play", [*VOLLEY, "bag", "play", str(bag), "--wait-for-subscribers", "20"])
    assert _wait_exit(ros_graph, "play", 40) == 0, ros_graph.group.output("play")
    _no_traceback(ros_graph.group.output("play"))
    time.sleep(0.3)
    with lock:
        assert got["/test/joint_states"] == recorded["/test/joint_states"]
        assert got["/test/pose"] == recorded["/test/pose"]


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_finalises_the_bag(ros_graph, tmp_path, sig):
    out = tmp_path / "stopped"
    _record(ros_graph, out)  # every topic
    # the publisher keeps publishing while the recorder is stopped
    ros_graph.group.start_process("publisher", [sys.executable, "-c", PUBLISHER, "-1"])
    assert ros_graph.group.wait_for_output("publisher", "PUBLISHING", 30)
    assert ros_graph.group.wait_for_output("record", "recording /test/joint_states", 10)
    time.sleep(1.0)
    assert _stop(ros_graph, "record", sig) == 0
    lines = ros_graph.group.output("record")
    _no_traceback(lines)
    assert any("finalised" in line for line in lines), lines[-5:]
    assert (out / "metadata.yaml").is_file()
    info = bags.bag_info(out)
    js = info.topic("/test/joint_states").count
    assert js > 100  # ~1 kHz for ~1 s
    assert sum(1 for t, _, _ in bags.read_messages(out) if t == "/test/joint_states") == js
    assert sum(1 for t, _, _, _ in bag_repair.read_mcap_messages(out) if t == "/test/joint_states") == js
    # consecutive: the recorder lost nothing in between
    xs = [
        deserialize_message(raw, JointState).position[0]
        for _, _, raw in bags.read_messages(out, ["/test/joint_states"])
    ]
    assert xs == [xs[0] + k for k in range(len(xs))]


def _timed_bag(path: Path, n: int = 101, span_s: float = 2.0) -> Path:
    """n JointStates evenly over span_s s of log time plus a /clock per message."""
    with bags.BagWriter(path) as w:
        js = w.add_topic("/timed", "sensor_msgs/msg/JointState", [bags.QosSpec()])
        clock = w.add_topic("/clock", "rosgraph_msgs/msg/Clock", [bags.QosSpec()])
        for i in range(n):
            t = 1_000_000_000 + int(i * span_s / (n - 1) * 1e9)
            w.write(js, t, serialize_message(JointState(name=["a"], position=[float(i)])))
            c = Clock()
            c.clock.sec, c.clock.nanosec = divmod(t, 1_000_000_000)
            w.write(clock, t, serialize_message(c))
    return path


@pytest.mark.slow
def test_rate_offset_topics_and_clock(ros_graph, tmp_path):
    bag = _timed_bag(tmp_path / "timed")
    arrivals, clocks, lock = [], [], threading.Lock()

    def on_js(m):
        with lock:
            arrivals.append((time.monotonic(), m.position[0]))

    def on_clock(m):
        with lock:
            clocks.append(m.clock.sec * 1_000_000_000 + m.clock.nanosec)

    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    ros_graph.node.create_subscription(JointState, "/timed", on_js, qos)
    ros_graph.node.create_subscription(Clock, "/clock", on_clock, qos)

    def play(name, *extra):
        with lock:
            arrivals.clear()
            clocks.clear()
        ros_graph.group.start_process(name, [*VOLLEY, "bag", "play", str(bag), "--wait-for-subscribers", "20", *extra])
        assert _wait_exit(ros_graph, name, 40) == 0, ros_graph.group.output(name)
        time.sleep(0.3)
        with lock:
            return list(arrivals), list(clocks)

    normal, clock1 = play("play1")
    fast, clock2 = play("play2", "--rate", "2", "--clock")
    assert [x for _, x in normal] == [x for _, x in fast] == [float(i) for i in range(101)]
    # From the 11th message on: a probe busy when the replay starts hears the first ones late
    # and all at once (a loaded clean-clone run measured 1.67 s from the first)
    span1, span2 = normal[-1][0] - normal[10][0], fast[-1][0] - fast[10][0]
    assert 1.5 < span1 < 2.4, span1  # recorded 1.8 s from the 11th message
    assert 1.6 < span1 / span2 < 2.4, (span1, span2)  # --rate 2 halves it
    assert clock1 == []  # no /clock unless asked
    assert clock2 == sorted(clock2) and len(clock2) == 101  # the recorded /clock

    later, _ = play("play3", "--topics", "/timed", "--start-offset", "1.0")
    assert [x for _, x in later] == [float(i) for i in range(50, 101)]  # log time >= start + 1 s


def test_bad_input_is_a_clear_error_without_traceback(ros_graph, tmp_path):
    bag = _timed_bag(tmp_path / "good", n=3)
    empty = tmp_path / "not_a_bag"
    empty.mkdir()
    cases = [
        (["bag", "play", str(tmp_path / "nope")], "no such file or directory"),
        (["bag", "info", str(tmp_path / "nope")], "no such file or directory"),
        (["bag", "play", str(empty)], "no metadata.yaml"),
        (["bag", "info", str(empty)], "no metadata.yaml"),
        (["bag", "play", str(bag), "--topics", "/no_such_topic"], "/no_such_topic not in bag"),
        (["bag", "play", str(bag), "--rate", "0"], "--rate"),
        (["bag", "play", str(bag), "--start-offset", "100"], "--start-offset"),
        (["bag", "record", "-o", str(bag)], "exists already"),
        (["bag", "record", "-o", str(tmp_path / "no_dir" / "x")], "does not exist"),
    ]
    for argv, text in cases:
        r = subprocess.run([*VOLLEY, *argv], capture_output=True, text=True, timeout=30)
        assert r.returncode == 1, (argv, r.stdout, r.stderr)
        assert text in r.stderr, (argv, r.stderr)
        assert "Traceback" not in r.stdout + r.stderr, (argv, r.stderr)
    # The nodes themselves (as `ros2 run` would start them): FATAL line, exit code 2.
    player = NodeSpec("volley_bringup", "bag_player", "bag_player", parameters={"bag": str(empty)})
    ros_graph.start([player])
    assert _wait_exit(ros_graph, "bag_player", 30) == 2
    lines = ros_graph.group.output("bag_player")
    assert any("FATAL" in line and "no metadata.yaml" in line for line in lines), lines
    _no_traceback(lines)
    recorder = NodeSpec("volley_bringup", "bag_recorder", "bag_recorder", parameters={"output": str(bag)})
    ros_graph.start([recorder])
    assert _wait_exit(ros_graph, "bag_recorder", 30) == 2
    lines = ros_graph.group.output("bag_recorder")
    assert any("FATAL" in line and "exists already" in line for line in lines), lines
    _no_traceback(lines)


def test_recording_the_lockstep_cell_loses_no_step(ros_graph, tmp_path):
    """The sim starts first and holds (waiting for its controllers) until the recorder has
    subscribed to its topics; then the controllers start and it steps in lockstep."""
    out = tmp_path / "cell"
    steps = 1000
    _record(ros_graph, out)
    sim, *controllers = cells.cell_nodes(
        overrides={"air_table_sim": {"max_sim_time": steps / 1000, "wait_for_controllers": 60.0}}
    )
    ros_graph.start([sim])
    for topic in ("/clock", "/left/joint_states", "/right/joint_states", "/sim/puck/ground_truth"):
        assert ros_graph.group.wait_for_output("record", f"recording {topic} ", 30), topic
    time.sleep(0.5)
    ros_graph.start(controllers)
    assert _wait_exit(ros_graph, "air_table_sim", 60) == 0
    time.sleep(1.0)
    assert _stop(ros_graph, "record") == 0
    _no_traceback(ros_graph.group.output("record"))

    last = None
    for _, _, raw in bags.read_messages(out, ["/diagnostics"]):
        for st in deserialize_message(raw, DiagnosticArray).status:
            if st.name == "air_table_sim":
                last = {kv.key: kv.value for kv in st.values}
    assert last is not None and int(last["steps"]) == steps  # the sim's own count of published steps
    counts = {t.name: t.count for t in bags.bag_info(out).topics}
    for topic in ("/left/joint_states", "/right/joint_states", "/sim/puck/ground_truth"):
        assert counts[topic] == steps, (topic, counts[topic])
    assert counts["/clock"] == steps // 10, counts["/clock"]  # clock_period 10 ms (air_table_sim.yaml)
    report = {}
    for robot in ("left", "right"):
        for kind in ("effort_command", "reference", "tracking_error"):
            topic = f"/{robot}/{kind}"
            ms = [deserialize_message(raw, JointState).header.stamp for _, _, raw in bags.read_messages(out, [topic])]
            k = [s.sec * 1000 + s.nanosec // 1_000_000 for s in ms]
            assert k and k[-1] == steps - 1 and k == list(range(k[0], steps)), topic  # no gap once subscribed
            report[topic] = k[0]  # steps published before the recorder had discovered the controller
    print(f"controller topics: steps missed at start-up (discovery) per topic: {report}")


def test_a_sigkilled_recording_is_rebuilt_by_reindex(ros_graph, tmp_path):
    """SIGKILL leaves no metadata.yaml and no MCAP summary: the indexed readers cannot open the
    bag. The recorder flushes a chunk every flush_period (1 s), so `volley bag reindex` gets
    back every message up to the last flush: consecutive, read by rosbags and by mcap alike."""
    out = tmp_path / "killed"
    _record(ros_graph, out, "/test/joint_states", "/test/pose")
    ros_graph.group.start_process("publisher", [sys.executable, "-c", PUBLISHER, "-1"])
    assert ros_graph.group.wait_for_output("publisher", "PUBLISHING", 30)
    assert ros_graph.group.wait_for_output("record", "recording /test/joint_states", 10)
    time.sleep(3.5)
    assert _stop(ros_graph, "record", signal.SIGKILL) == -signal.SIGKILL
    assert not (out / "metadata.yaml").exists()
    (mcap,) = out.glob("*.mcap")
    scan = bag_repair.scan_mcap(mcap)
    assert scan.ended_early and scan.messages > 1500, (scan.ended_early, scan.messages)  # >= 2 flushes
    result = subprocess.run([*VOLLEY, "bag", "reindex", str(out)], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0 and "Traceback" not in result.stderr, result.stderr
    js = bags.bag_info(out).topic("/test/joint_states").count
    assert bags.bag_info(out).message_count == scan.messages  # every message of the flushed chunks
    xs = [
        deserialize_message(raw, JointState).position[0]
        for _, _, raw in bags.read_messages(out, ["/test/joint_states"])
    ]
    assert xs == [xs[0] + k for k in range(len(xs))] and len(xs) == js
    assert sum(1 for t, _, _, _ in bag_repair.read_mcap_messages(out) if t == "/test/joint_states") == js
    assert (out / (mcap.name + ".orig")).is_file()
    print(f"SIGKILL after ~3.5 s: {js} joint states back after reindex ({scan.ended_early})")


def _chunk_starts(mcap: Path) -> list[int]:
    from mcap.records import Chunk
    from mcap.stream_reader import StreamReader

    starts = []
    with open(mcap, "rb") as f:
        records = iter(StreamReader(f, emit_chunks=True).records)
        while True:
            pos = f.tell()
            try:
                record = next(records)
            except StopIteration:
                return starts
            if isinstance(record, Chunk):
                starts.append(pos)


def _flip_chunk(mcap: Path, index: int) -> None:
    """Flip 64 bytes at the start of chunk ``index``'s zstd data (the bag must have more)."""
    starts = _chunk_starts(mcap)
    assert len(starts) > index + 1, starts
    with open(mcap, "r+b") as f:  # chunk record: opcode, length, 3 u64, crc, "zstd", records length
        f.seek(starts[index] + 1 + 8 + 24 + 4 + 8 + 8)
        data = f.read(64)
        f.seek(-64, os.SEEK_CUR)
        f.write(bytes(b ^ 0xFF for b in data))


def test_a_corrupt_chunk_is_one_line_for_every_reader_and_reindex_skips_it(tmp_path):
    """64 bytes flipped at the start of a chunk's zstd data (DESIGN.md §7): `volley bag info
    --check` names the chunk and exits 1; report reads up to it and ends with one line, as
    does render (this bag has no puck ground truth: render refuses it first), no traceback;
    none of them modifies the bag; reindex keeps every other chunk's messages."""
    src = Path(__file__).resolve().parents[1] / "bags" / "contacts"  # a recorded rally, 5 chunks
    bad = tmp_path / "bad"
    shutil.copytree(src, bad)
    (mcap,) = bad.glob("*.mcap")
    _flip_chunk(mcap, 1)
    before = {p.name: p.read_bytes() for p in bad.iterdir()}
    check = subprocess.run([*VOLLEY, "bag", "info", "--check", str(bad)], capture_output=True, text=True, timeout=60)
    assert check.returncode == 1 and "bad chunk 1 (log time" in check.stdout, check.stdout[-2000:]
    for argv in (
        ["report", str(bad), "--out", str(tmp_path / "rep")],
        ["render", str(bad), "--out", str(tmp_path / "v.mp4")],
    ):
        r = subprocess.run([*VOLLEY, *argv], capture_output=True, text=True, timeout=120)
        lines = [x for x in r.stderr.splitlines() if x.startswith("volley ")]
        assert r.returncode == 1 and "Traceback" not in r.stderr and lines, (argv, r.stderr[-2000:])
        assert argv[0] == "render" or "damaged after" in lines[-1], lines
    assert {p.name: p.read_bytes() for p in bad.iterdir()} == before  # readers never modify
    out = bag_repair.reindex(bad)
    total = bags.bag_info(src).message_count
    lost = total - bags.bag_info(bad).message_count
    assert 0 < lost < total / 2 and out.scans[0].bad_chunks[0].index == 1, (lost, total)


def test_render_stops_at_a_corrupt_chunk_with_one_line(tmp_path):
    """Render of a bag that has the puck's ground truth (`bags/human_rally`), 64 bytes flipped
    in its sixth chunk: it reads up to the chunk and ends with one line naming the bag and how
    far it got, exit 1, no traceback, no video, the bag unchanged."""
    src = Path(__file__).resolve().parents[1] / "bags" / "human_rally"
    bad = tmp_path / "bad"
    shutil.copytree(src, bad)
    (mcap,) = bad.glob("*.mcap")
    _flip_chunk(mcap, 5)
    before = mcap.read_bytes()
    video = tmp_path / "v.mp4"
    r = subprocess.run([*VOLLEY, "render", str(bad), "--out", str(video)], capture_output=True, text=True, timeout=120)
    lines = [x for x in r.stderr.splitlines() if x.startswith("volley render:")]
    assert r.returncode == 1 and "Traceback" not in r.stderr and len(lines) == 1, r.stderr[-2000:]
    assert f"bag {bad}: damaged after" in lines[0] and "volley bag info --check" in lines[0], lines
    assert not video.exists() and mcap.read_bytes() == before
