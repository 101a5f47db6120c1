"""volley_bringup.bags without ROS processes: rosbag2 v9 + MCAP (zstd chunks) written by
rosbags, read back by rosbags and by mcap, summaries, QoS and argument errors."""

from __future__ import annotations

import pytest
import yaml
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from volley_bringup import bag_repair, bags


def _js(i: int) -> bytes:
    return serialize_message(JointState(name=["a", "b"], position=[float(i), -1.5]))


def _write(path, n=3000, compression="zstd"):
    with bags.BagWriter(path, compression=compression) as w:
        js = w.add_topic("/js", "sensor_msgs/msg/JointState", [bags.QosSpec(reliability=2, durability=2)])
        clock = w.add_topic("/clock", "rosgraph_msgs/msg/Clock", [bags.QosSpec()])
        for i in range(n):
            w.write(js, 5_000_000 + i * 1_000_000, _js(i))
            if i % 10 == 0:
                w.write(clock, 5_000_000 + i * 1_000_000, serialize_message(Clock()))
    return path


def test_writes_a_rosbag2_v9_mcap_bag_with_zstd_chunks(tmp_path):
    bag = _write(tmp_path / "b")
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap"
    assert meta["relative_file_paths"] == ["b.mcap"]
    topics = {t["topic_metadata"]["name"]: t for t in meta["topics_with_message_count"]}
    assert topics["/js"]["message_count"] == 3000 and topics["/clock"]["message_count"] == 300
    assert topics["/js"]["topic_metadata"]["type_description_hash"].startswith("RIHS01_")
    assert topics["/js"]["topic_metadata"]["offered_qos_profiles"][0]["reliability"] == "best_effort"
    # chunk compression inside the MCAP (what rosbag2's mcap plugin does), not file/message compression
    assert (meta["compression_mode"], meta["compression_format"]) == ("", "")
    from mcap.reader import make_reader

    with open(bag / "b.mcap", "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary.chunk_indexes and {c.compression for c in summary.chunk_indexes} == {"zstd"}
    assert sum(c.compressed_size for c in summary.chunk_indexes) < sum(
        c.uncompressed_size for c in summary.chunk_indexes
    )
    assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
    assert {c.message_encoding for c in summary.channels.values()} == {"cdr"}


def test_uncompressed_option(tmp_path):
    bag = _write(tmp_path / "plain", n=100, compression="none")
    info = bags.bag_info(bag)
    assert info.compression == "none"
    with pytest.raises(bags.BagError, match="compression"):
        bags.BagWriter(tmp_path / "x", compression="lz4")


def test_rosbags_and_mcap_readers_give_back_the_bytes_in_order(tmp_path):
    bag = _write(tmp_path / "b")
    via_rosbags = list(bags.read_messages(bag))
    via_mcap = list(bag_repair.read_mcap_messages(bag))
    assert len(via_rosbags) == len(via_mcap) == 3300
    assert [(t, ts, raw) for t, ts, raw in via_rosbags] == [(t, ts, raw) for t, _, ts, raw in via_mcap]
    js = [raw for t, _, raw in via_rosbags if t == "/js"]
    # (CDR padding bytes are not deterministic across serializations: compare the content)
    assert [deserialize_message(raw, JointState).position[0] for raw in js] == [float(i) for i in range(3000)]
    assert [s for t, s, _, _ in via_mcap if t == "/clock"][:1] == ["rosgraph_msgs/msg/Clock"]
    # topic filter and time window (stop exclusive, like rosbags)
    window = list(bags.read_messages(bag, ["/js"], start_ns=6_000_000, stop_ns=9_000_000))
    assert [ts for _, ts, _ in window] == [6_000_000, 7_000_000, 8_000_000]


def test_info_summarises_duration_counts_qos_and_compression(tmp_path):
    bag = _write(tmp_path / "b")
    s = bags.bag_info(bag)
    assert (s.start_ns, s.end_ns) == (5_000_000, 5_000_000 + 2999 * 1_000_000)
    assert s.duration_s == pytest.approx(2.999)
    assert s.message_count == 3300 and s.version == 9 and s.storage == "mcap"
    assert s.compression == "zstd (mcap chunks)" and s.chunks >= 1
    assert s.topic("/js").msgtype == "sensor_msgs/msg/JointState" and s.topic("/js").count == 3000
    assert s.topic("/js").offered_qos == [bags.QosSpec(reliability=2, durability=2)]
    text = bags.format_info(s)
    for piece in ("Duration:", "2.999000000 s", "Start:", "End:", "/js", "3000 msgs", "best_effort", "zstd"):
        assert piece in text, piece


def test_bad_paths_and_topics_are_named(tmp_path):
    with pytest.raises(bags.BagError, match="no such file or directory"):
        bags.bag_info(tmp_path / "missing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(bags.BagError, match="no metadata.yaml"):
        bags.bag_info(tmp_path / "empty")
    (tmp_path / "file").write_text("x")
    with pytest.raises(bags.BagError, match="not a directory"):
        list(bags.read_messages(tmp_path / "file"))
    bag = _write(tmp_path / "b", n=10)
    with pytest.raises(bags.BagError, match="exists already"):
        bags.BagWriter(bag)
    with pytest.raises(bags.BagError, match="/nope not in bag"):
        bags.check_topics(bags.bag_info(bag), ["/js", "/nope"])
    assert bags.check_topics(bags.bag_info(bag), ["/js"]) == ["/js"]
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "metadata.yaml").write_text("rosbag2_bagfile_information: {version: 9}\n")
    with pytest.raises(bags.BagError, match="cannot be read"):
        bags.bag_info(broken)


def test_a_bag_left_by_an_error_is_still_finalised(tmp_path):
    with pytest.raises(RuntimeError):
        with bags.BagWriter(tmp_path / "b") as w:
            c = w.add_topic("/js", "sensor_msgs/msg/JointState")
            w.write(c, 1, _js(1))
            raise RuntimeError("boom")
    assert bags.bag_info(tmp_path / "b").topic("/js").count == 1


def test_definitions_from_installed_msg_files_match_the_typestore():
    from rosbags.typesys import Stores, get_typestore

    empty = get_typestore(Stores.EMPTY)  # knows nothing: every nested type comes from share/<pkg>/msg
    msgdef, rihs = bags.message_definition(empty, "nav_msgs/msg/Odometry")
    jazzy = get_typestore(Stores.ROS2_JAZZY)
    assert rihs == jazzy.hash_rihs01("nav_msgs/msg/Odometry")
    assert msgdef == jazzy.generate_msgdef("nav_msgs/msg/Odometry", ros_version=2)[0]
    with pytest.raises(bags.BagError, match="no_such_pkg"):
        bags.message_definition(empty, "no_such_pkg/msg/Thing")
    with pytest.raises(bags.BagError, match="pkg/msg/Type"):
        bags.message_definition(empty, "Thing")


def test_graph_hash_must_match_the_stored_definition(tmp_path):
    with bags.BagWriter(tmp_path / "b") as w:
        with pytest.raises(bags.BagError, match="type hash"):
            w.add_topic("/js", "sensor_msgs/msg/JointState", type_hash="RIHS01_" + "0" * 64)
        w.add_topic(
            "/js",
            "sensor_msgs/msg/JointState",
            type_hash="RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e",
        )
        with pytest.raises(bags.BagError, match="already"):
            w.add_topic("/js", "sensor_msgs/msg/JointState")


def test_qos_round_trip_and_adaptation():
    q = bags.QosSpec(history=3, depth=0, reliability=2, durability=1, deadline_ns=1_500_000_000)
    assert bags.QosSpec.from_rosbags(q.to_rosbags()) == q
    assert bags.QosSpec().to_rosbags().deadline.sec == 9223372036  # rmw's infinite duration
    reliable, best_effort, latched = bags.QosSpec(), bags.QosSpec(reliability=2), bags.QosSpec(durability=1)
    assert bags.playback_qos([reliable, reliable], depth=77) == bags.QosSpec(depth=77)
    assert bags.playback_qos([reliable, best_effort]).reliability == 2  # any best effort: best effort
    assert bags.playback_qos([latched]).durability == 1
    assert bags.playback_qos([latched, reliable]).durability == 2


def test_playback_timing():
    assert bags.playback_due(3_000_000_000, 1_000_000_000, 1.0) == pytest.approx(2.0)
    assert bags.playback_due(3_000_000_000, 1_000_000_000, 2.0) == pytest.approx(1.0)
    assert bags.playback_due(500, 1_000, 1.0) == 0.0
    with pytest.raises(bags.BagError, match="rate"):
        bags.playback_due(1, 0, 0.0)


def test_playback_qos_of_a_recorded_topic(tmp_path):
    bag = tmp_path / "b"
    remote = bags.QosSpec(history=3, depth=0, reliability=2)  # what rmw reports for a remote publisher
    with bags.BagWriter(bag) as w:
        c = w.add_topic("/js", "sensor_msgs/msg/JointState", [remote])
        w.write(c, 1, _js(0))
    ((msgtype, qos),) = bags.topic_playback(bags.bag_info(bag)).values()
    assert msgtype == "sensor_msgs/msg/JointState"
    assert (qos.history, qos.depth, qos.reliability) == (1, 1000, 2)


def test_default_bag_name_is_rosbag2_style():
    import datetime

    assert bags.default_bag_name(datetime.datetime(2025, 1, 2, 3, 4, 5)) == "rosbag2_2025_01_02-03_04_05"


def test_flush_puts_every_message_so_far_on_disk_and_reindex_rebuilds_the_bag(tmp_path):
    """What a SIGKILL leaves: the file as it is after ``flush`` (the writer never closed).
    The stream scan reads every flushed message; reindex writes the complete bag from it."""
    import shutil

    w = bags.BagWriter(tmp_path / "live").open()
    js = w.add_topic("/js", "sensor_msgs/msg/JointState", [bags.QosSpec(reliability=2)])
    for i in range(500):
        w.write(js, 1_000_000 + i * 1_000_000, _js(i))
    w.flush()
    for i in range(500, 600):  # after the last flush: lost with the process
        w.write(js, 1_000_000 + i * 1_000_000, _js(i))
    killed = tmp_path / "killed"
    killed.mkdir()
    shutil.copy(tmp_path / "live" / "live.mcap", killed / "killed.mcap")  # no metadata.yaml, no summary
    w.close()
    scan = bag_repair.scan_mcap(killed / "killed.mcap")
    assert scan.messages == 500 and scan.ended_early and not scan.bad_chunks
    with pytest.raises(bags.BagError, match="no metadata.yaml"):
        bags.bag_info(killed)
    out = bag_repair.reindex(killed)
    assert out.messages == 500 and bags.bag_info(killed).topic("/js").offered_qos[0].reliability == 2
    xs = [deserialize_message(raw, JointState).position[0] for _, _, raw in bags.read_messages(killed)]
    assert xs == [float(i) for i in range(500)]
    assert bag_repair.check_bag_chunks(killed)[0].intact
