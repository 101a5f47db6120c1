"""rosbag2 bags of the cell: write, read and summarise them (DESIGN.md §2). No rclpy here.

A bag is a rosbag2 directory — ``metadata.yaml`` (version 9) plus one MCAP file whose chunks
are zstd-compressed — written by ``rosbags``' rosbag2 Writer from the serialized (CDR) bytes
exactly as they came off the wire. Nothing is re-serialized and no CDR or MCAP is written by
hand here, so ``ros2 bag play``/``ros2 bag info`` on a real Jazzy install and Foxglove open
the bags unchanged.

Compression: rosbags' ``CompressionMode.STORAGE`` makes its MCAP writer zstd-compress each
chunk (1 MiB uncompressed), which is what rosbag2's MCAP plugin does with a
``zstd_fast``/``zstd_small`` storage preset: the compression lives inside the MCAP file and
``metadata.yaml`` says ``compression_mode: ''`` (rosbag2's own file/message compression is
not used, as for any MCAP bag with chunk compression).

    with BagWriter("run1") as bag:
        conn = bag.add_topic("/clock", "rosgraph_msgs/msg/Clock", [qos])
        bag.write(conn, t_ns, raw_cdr_bytes)
    print(format_info(bag_info("run1")))
    for topic, t_ns, raw in read_messages("run1", topics=["/clock"]):
        ...
    with BagReader("run1") as bag:              # decoded: m.msg, or m.error
        for m in bag.messages(["/left/joint_states"]):
            ...

Message definitions (stored in the MCAP schema records, as rosbag2 does) come from the
rosbags Jazzy typestore; a type it does not know is loaded from the installed ``.msg`` file
of its package (``share/<pkg>/msg/<Type>.msg`` on the ament index), dependencies included.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import os
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Iterator, Mapping, NamedTuple, Sequence

#: rosbag2 bag format version the writer produces (Jazzy writes 9).
BAG_VERSION = 9
COMPRESSIONS = ("zstd", "none")
INFINITE_NS = 2**63 - 1  # rmw's infinite duration: {sec: 9223372036, nsec: 854775807}


class BagError(ValueError):
    """A bag cannot be written or read; the message says which path or field is wrong."""


# --------------------------------------------------------------------------- QoS


@dataclass(frozen=True)
class QosSpec:
    """One offered QoS profile as plain numbers (rmw enum values, durations in ns), so the
    node converts rclpy's QoSProfile without this module importing rclpy."""

    history: int = 1  # 0 system default, 1 keep last, 2 keep all, 3 unknown
    depth: int = 10
    reliability: int = 1  # 1 reliable, 2 best effort
    durability: int = 2  # 1 transient local, 2 volatile
    deadline_ns: int = INFINITE_NS
    lifespan_ns: int = INFINITE_NS
    liveliness: int = 1  # 1 automatic
    liveliness_lease_duration_ns: int = INFINITE_NS
    avoid_ros_namespace_conventions: bool = False

    def to_rosbags(self):
        from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

        def t(ns: int) -> QosTime:
            sec, nsec = divmod(int(ns), 1_000_000_000)
            return QosTime(sec, nsec)

        return Qos(
            QosHistory(self.history),
            int(self.depth),
            QosReliability(self.reliability),
            QosDurability(self.durability),
            t(self.deadline_ns),
            t(self.lifespan_ns),
            QosLiveliness(self.liveliness),
            t(self.liveliness_lease_duration_ns),
            bool(self.avoid_ros_namespace_conventions),
        )

    @classmethod
    def from_rosbags(cls, qos) -> "QosSpec":
        def ns(t) -> int:
            return int(t.sec) * 1_000_000_000 + int(t.nsec)

        return cls(
            qos.history.value,
            int(qos.depth),
            qos.reliability.value,
            qos.durability.value,
            ns(qos.deadline),
            ns(qos.lifespan),
            qos.liveliness.value,
            ns(qos.liveliness_lease_duration),
            bool(qos.avoid_ros_namespace_conventions),
        )

    def describe(self) -> str:
        rel = {0: "system_default", 1: "reliable", 2: "best_effort", 3: "unknown", 4: "best_available"}
        dur = {0: "system_default", 1: "transient_local", 2: "volatile", 3: "unknown", 4: "best_available"}
        hist = {0: "system_default", 1: "keep_last", 2: "keep_all", 3: "unknown"}
        depth = f"({self.depth})" if self.history == 1 else ""
        return (
            f"{rel.get(self.reliability, self.reliability)}/{dur.get(self.durability, self.durability)}/"
            f"{hist.get(self.history, self.history)}{depth}"
        )


def playback_qos(offered: Sequence[QosSpec], depth: int = 1000) -> QosSpec:
    """The QoS a player (or recorder) uses towards publishers offering ``offered``, as rosbag2
    adapts it: reliable only if every publisher offers reliable, transient local only if every
    one does; keep last with a deep queue so a burst is not lost."""
    offered = list(offered)
    reliable = bool(offered) and all(q.reliability == 1 for q in offered)
    latched = bool(offered) and all(q.durability == 1 for q in offered)
    return QosSpec(history=1, depth=int(depth), reliability=1 if reliable else 2, durability=1 if latched else 2)


# --------------------------------------------------------------------------- message definitions

_UNKNOWN_TYPE = re.compile(r"Type '([^']+)' is unknown")


def _typestore():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def decode_cdr(store, raw, msgtype: str, rclpy_types: dict | None = None):
    """A message from its CDR bytes: rosbags' deserializer of ``store``, or, where rosbags
    rejects the bytes, rclpy's own (the type support that serialized them; imported lazily).

    rmw_fastrtps aligns the position after an *empty* sequence of 8-byte elements (a
    JointState without efforts, a JointTrajectoryPoint without efforts); rosbags does not,
    so its strict size check fails on such messages (a trailing pad) or it reads the rest of
    the message shifted. ``rclpy_types`` (msgtype -> rclpy class), when given, remembers the
    types rosbags rejected so later messages of that type go to rclpy directly."""
    cls = rclpy_types.get(msgtype) if rclpy_types is not None else None
    if cls is None:
        from rosbags.serde import SerdeError

        try:
            return store.deserialize_cdr(raw, msgtype)
        except SerdeError as err:
            try:
                import importlib

                pkg, _, name = msgtype.split("/")
                cls = getattr(importlib.import_module(f"{pkg}.msg"), name)
            except (ImportError, AttributeError, ValueError):
                raise err from None
        if rclpy_types is not None:
            rclpy_types[msgtype] = cls
    from rclpy.serialization import deserialize_message

    return deserialize_message(bytes(raw), cls)


class CdrDecoder:
    """``decoder(raw, msgtype)``: :func:`decode_cdr` with the Jazzy typestore, remembering the
    types rosbags rejects (the report reads hundreds of thousands of messages)."""

    def __init__(self):
        self.store = _typestore()
        self.rclpy_types: dict = {}

    def __call__(self, raw, msgtype: str):
        return decode_cdr(self.store, raw, msgtype, self.rclpy_types)


def installed_msg_file(msgtype: str) -> Path:
    """``share/<pkg>/msg/<Type>.msg`` of an installed interface package (ament index)."""
    parts = msgtype.split("/")
    if len(parts) != 3 or not all(parts):
        raise BagError(f"message type {msgtype!r} is not of the form pkg/msg/Type")
    pkg, kind, name = parts
    shares = []
    try:
        from ament_index_python.packages import get_package_share_directory

        shares.append(Path(get_package_share_directory(pkg)))
    except (ImportError, LookupError, ValueError):  # PackageNotFoundError is a KeyError
        pass
    # The pip wheels of ros-jazzy-* install share/<pkg> under the environment's prefix,
    # which need not be on AMENT_PREFIX_PATH.
    shares.append(Path(sys.prefix) / "share" / pkg)
    for share in shares:
        path = share / kind / f"{name}.msg"
        if path.is_file():
            return path
    raise BagError(
        f"message type {msgtype!r}: no {kind}/{name}.msg of package {pkg!r} on the ament index "
        f"or in {Path(sys.prefix) / 'share'}"
    )


def message_definition(store, msgtype: str) -> tuple[str, str]:
    """(rosbag2 concatenated .msg definition, RIHS01 hash) of ``msgtype``; types missing from
    ``store`` are registered from their installed ``.msg`` files first."""
    from rosbags.typesys import get_types_from_msg
    from rosbags.typesys.base import TypesysError

    wanted = msgtype
    for _ in range(200):  # one round per missing (nested) type
        try:
            msgdef, _ = store.generate_msgdef(msgtype, ros_version=2)
            return msgdef, store.hash_rihs01(msgtype)
        except (TypesysError, KeyError) as err:
            m = _UNKNOWN_TYPE.search(str(err))
            missing = m.group(1) if m else (err.args[0] if isinstance(err, KeyError) else None)
            if not missing or missing == wanted and wanted in store.fielddefs:
                raise BagError(f"message type {msgtype!r}: cannot build its definition ({err})") from None
            path = installed_msg_file(missing)
            store.register(get_types_from_msg(path.read_text(encoding="utf-8"), missing))
            wanted = missing
    raise BagError(f"message type {msgtype!r}: definition nests too deeply")


# --------------------------------------------------------------------------- writing


def default_bag_name(now: _dt.datetime | None = None) -> str:
    """``rosbag2_YYYY_MM_DD-HH_MM_SS`` like ``ros2 bag record`` without ``-o``."""
    return (now or _dt.datetime.now()).strftime("rosbag2_%Y_%m_%d-%H_%M_%S")


class BagWriter:
    """A rosbag2 (version 9, MCAP, zstd chunks) writer for serialized messages.

    ``close()`` (also on leaving the ``with`` block, even after an exception) writes the
    MCAP summary and ``metadata.yaml``: the bag is complete as soon as it returns. Message
    counts per topic are kept in ``counts``.
    """

    def __init__(
        self, path: str | os.PathLike, compression: str = "zstd", custom_data: Mapping[str, str] | None = None
    ):
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.rosbag2.enums import CompressionFormat, CompressionMode

        if compression not in COMPRESSIONS:
            raise BagError(f"compression: {compression!r} unknown; expected one of {', '.join(COMPRESSIONS)}")
        self.path = Path(path)
        if self.path.exists():
            raise BagError(f"output: {self.path} exists already; rosbag2 bags are never overwritten")
        if not self.path.parent.is_dir():
            raise BagError(f"output: folder {self.path.parent} does not exist")
        self.compression = compression
        self._writer = Writer(self.path, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
        if compression == "zstd":
            self._writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        for key, value in (custom_data or {}).items():
            self._writer.set_custom_data(str(key), str(value))
        self._store = _typestore()
        self.connections: dict[str, object] = {}
        self.counts: dict[str, int] = {}
        self._open = False
        self.closed = False

    def open(self) -> "BagWriter":
        self._writer.open()
        self._open = True
        return self

    def add_topic(self, topic: str, msgtype: str, offered_qos: Sequence[QosSpec] = (), type_hash: str | None = None):
        """Register a topic (once); returns the connection ``write`` takes. ``type_hash`` is the
        RIHS01 hash the graph reports; it must match the definition that gets stored."""
        if topic in self.connections:
            raise BagError(f"topic {topic}: already in the bag")
        msgdef, rihs01 = message_definition(self._store, msgtype)
        if type_hash and type_hash.startswith("RIHS01_") and type_hash != rihs01:
            raise BagError(
                f"topic {topic}: the graph's type hash {type_hash} of {msgtype} differs from "
                f"the installed definition's {rihs01}"
            )
        conn = self._writer.add_connection(
            topic, msgtype, msgdef=msgdef, rihs01=rihs01, offered_qos_profiles=[q.to_rosbags() for q in offered_qos]
        )
        self.connections[topic] = conn
        self.counts[topic] = 0
        return conn

    def write(self, connection, timestamp_ns: int, data: bytes) -> None:
        self._writer.write(connection, int(timestamp_ns), data)
        self.counts[connection.topic] += 1

    def set_custom_data(self, key: str, value: str) -> None:
        self._writer.set_custom_data(str(key), str(value))

    def flush(self) -> None:
        """Close the pending chunk and hand it to the OS: a recording killed after this keeps
        every message written so far (``bag_repair.reindex``). rosbags has no public call for
        it; its MCAP writer's ``close_chunk`` is used (test_bags_lib checks it)."""
        storage = getattr(self._writer, "storage", None)
        if self._open and not self.closed and storage is not None and storage.chunk.bio.tell():
            storage.close_chunk()
            storage.bio.flush()

    def close(self) -> None:
        if self._open and not self.closed:
            self.closed = True
            self._writer.close()

    def __enter__(self) -> "BagWriter":
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()  # a bag half written before an error is still a readable bag


# --------------------------------------------------------------------------- reading


def check_bag(path: str | os.PathLike) -> Path:
    """The bag directory, or a BagError saying what is wrong with ``path``."""
    p = Path(path)
    if not p.exists():
        raise BagError(f"bag {p}: no such file or directory")
    if not p.is_dir():
        raise BagError(f"bag {p}: not a directory (a rosbag2 bag is a folder with metadata.yaml)")
    if not (p / "metadata.yaml").is_file():
        raise BagError(
            f"bag {p}: no metadata.yaml (not a rosbag2 bag, or a recording that was killed before it was finalised)"
        )
    return p


def _open_reader(path: str | os.PathLike):
    from rosbags.rosbag2 import Reader

    p = check_bag(path)
    reader = Reader(p)
    try:
        reader.open()
    except Exception as err:  # noqa: BLE001 - rosbags raises several kinds for a broken bag
        raise BagError(f"bag {p}: cannot be read ({type(err).__name__}: {err})") from None
    return reader


@dataclass
class TopicSummary:
    name: str
    msgtype: str
    count: int
    offered_qos: list[QosSpec] = field(default_factory=list)


@dataclass
class BagSummary:
    path: Path
    version: int
    storage: str
    files: list[str]
    start_ns: int
    end_ns: int
    message_count: int
    compression: str  # e.g. "zstd (mcap chunks)" or "none"
    chunks: int
    topics: list[TopicSummary]
    size_bytes: int
    custom_data: dict

    @property
    def duration_s(self) -> float:
        return max(0, self.end_ns - self.start_ns) / 1e9

    def topic(self, name: str) -> TopicSummary:
        for t in self.topics:
            if t.name == name:
                return t
        raise KeyError(name)


def bag_info(path: str | os.PathLike) -> BagSummary:
    """What ``ros2 bag info`` prints, from metadata.yaml (rosbags) and the MCAP summary."""
    import yaml

    reader = _open_reader(path)
    try:
        topics = [
            TopicSummary(
                name,
                info.msgtype or "?",
                int(info.msgcount),
                [QosSpec.from_rosbags(q) for c in info.connections for q in getattr(c.ext, "offered_qos_profiles", [])],
            )
            for name, info in sorted(reader.topics.items())
        ]
        count = int(reader.message_count)
        start = int(reader.start_time) if count else 0
        end = int(reader.end_time) - 1 if count else 0  # rosbags' end_time is one past the last message
        mode, fmt = reader.compression_mode or "", reader.compression_format or ""
    finally:
        reader.close()
    p = check_bag(path)
    meta = yaml.safe_load((p / "metadata.yaml").read_text(encoding="utf-8"))["rosbag2_bagfile_information"]
    files = [str(f) for f in meta.get("relative_file_paths", [])]
    chunk_compressions: set[str] = set()
    chunks = 0
    for name in files:
        if name.endswith(".mcap"):
            summary = _mcap_summary(p / name)
            if summary is not None:
                chunks += len(summary.chunk_indexes)
                chunk_compressions |= {c.compression or "none" for c in summary.chunk_indexes}
    if mode:
        compression = f"{fmt} ({mode})"
    elif chunk_compressions - {"none"}:
        compression = "/".join(sorted(chunk_compressions)) + " (mcap chunks)"
    else:
        compression = "none"
    size = sum(f.stat().st_size for f in p.iterdir() if f.is_file())
    return BagSummary(
        p,
        int(meta.get("version", 0)),
        str(meta.get("storage_identifier", "")),
        files,
        start,
        end,
        count,
        compression,
        chunks,
        topics,
        size,
        dict(meta.get("custom_data") or {}),
    )


def _mcap_summary(path: Path):
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        return make_reader(f).get_summary()


def _fmt_time(ns: int) -> str:
    t = _dt.datetime.fromtimestamp(ns / 1e9, tz=_dt.timezone.utc)
    return f"{t:%Y-%m-%d %H:%M:%S}.{ns % 1_000_000_000:09d} UTC ({ns / 1e9:.9f})"


def format_info(s: BagSummary) -> str:
    """``volley bag info`` output, laid out like ``ros2 bag info``."""
    lines = [
        f"Files:             {', '.join(s.files)}",
        f"Bag size:          {s.size_bytes / 1024:.1f} KiB",
        f"Storage id:        {s.storage} (rosbag2 version {s.version})",
        f"Duration:          {s.duration_s:.9f} s",
        f"Start:             {_fmt_time(s.start_ns)}",
        f"End:               {_fmt_time(s.end_ns)}",
        f"Messages:          {s.message_count}",
        f"Compression:       {s.compression}" + (f", {s.chunks} chunks" if s.chunks else ""),
        "Topic information:",
    ]
    width = max((len(t.name) for t in s.topics), default=0)
    for t in s.topics:
        qos = ", ".join(sorted({q.describe() for q in t.offered_qos})) or "none recorded"
        rate = f"{t.count / s.duration_s:8.1f} Hz" if s.duration_s > 0 else ""
        lines.append(f"  {t.name:{width}s}  {t.msgtype:40s} {t.count:8d} msgs {rate}  QoS {qos}")
    for key, value in sorted(s.custom_data.items()):
        lines.append(f"custom_data {key}: {value}")
    return "\n".join(lines)


def check_topics(summary: BagSummary, topics: Iterable[str]) -> list[str]:
    """``topics`` if every one is in the bag, else a BagError naming the unknown ones."""
    topics = list(topics)
    have = {t.name for t in summary.topics}
    unknown = [t for t in topics if t not in have]
    if unknown:
        raise BagError(
            f"topics: {', '.join(unknown)} not in bag {summary.path}; it has {', '.join(sorted(have)) or 'no topics'}"
        )
    return topics


class BagMessage(NamedTuple):
    """One message of :meth:`BagReader.messages`: ``msg`` is the decoded message, None when
    not decoding or when its CDR cannot be decoded (``error`` then says why)."""

    topic: str
    msgtype: str
    log_ns: int  # receive time; the cell's readers use the header stamps instead
    raw: bytes
    msg: object = None
    error: Exception | None = None


class BagReader:
    """A bag open for reading, the one reader of report, render and replay (``with`` closes
    it): ``topics`` (topic -> (type, message count)) and :meth:`messages`, decoded with one
    Jazzy typestore for the whole bag (:class:`CdrDecoder`)."""

    def __init__(self, path: str | os.PathLike):
        self.path = check_bag(path)
        self._reader = _open_reader(self.path)
        self.topics: dict[str, tuple[str, int]] = {}
        for c in self._reader.connections:
            msgtype, count = self.topics.get(c.topic, (c.msgtype, 0))
            self.topics[c.topic] = (msgtype, count + int(c.msgcount))
        self._decode: CdrDecoder | None = None

    def count(self, topics: Iterable[str]) -> int:
        """Messages on ``topics`` in the bag."""
        return sum(self.topics[t][1] for t in set(topics) if t in self.topics)

    def messages(
        self, topics: Iterable[str] | None = None, *, start_ns=None, stop_ns=None, decode: bool = True
    ) -> Iterator[BagMessage]:
        """The messages of ``topics`` (default every one) in log-time order, logged in
        [``start_ns``, ``stop_ns``); decoded unless ``decode`` is False (replay publishes the
        serialized bytes as they are). A message that cannot be decoded comes with its error."""
        wanted = None if topics is None else set(topics)
        conns = [c for c in self._reader.connections if wanted is None or c.topic in wanted]
        if not conns:
            return  # rosbags reads every connection when given none
        if decode and self._decode is None:
            self._decode = CdrDecoder()
        for conn, t, raw in self._guarded(self._reader.messages(connections=conns, start=start_ns, stop=stop_ns)):
            msg = err = None
            if decode:
                try:
                    msg = self._decode(raw, conn.msgtype)
                except Exception as e:  # noqa: BLE001 - a corrupt message: the caller counts it
                    err = e
            yield BagMessage(conn.topic, conn.msgtype, int(t), raw, msg, err)

    def _guarded(self, it):
        """rosbags' messages; an error on damaged data (zstd, CRC, a bad record) as one BagError."""
        n = 0
        try:
            for n, item in enumerate(it, 1):
                yield item
        except Exception as err:  # noqa: BLE001 - rosbags raises several kinds for a damaged chunk
            why = f"{type(err).__name__}: {err}"
            raise BagError(
                f"bag {self.path}: damaged after {n} messages ({why}); see `volley bag info --check`"
            ) from None

    def close(self) -> None:
        self._reader.close()

    def __enter__(self) -> "BagReader":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def read_messages(
    path: str | os.PathLike,
    topics: Iterable[str] | None = None,
    start_ns: int | None = None,
    stop_ns: int | None = None,
) -> Iterator[tuple[str, int, bytes]]:
    """(topic, log time ns, serialized bytes) in log-time order (:class:`BagReader`)."""
    with BagReader(path) as bag:
        for m in bag.messages(topics, start_ns=start_ns, stop_ns=stop_ns, decode=False):
            yield m.topic, m.log_ns, bytes(m.raw)


def topic_playback(summary: BagSummary, depth: int = 1000) -> dict[str, tuple[str, QosSpec]]:
    """topic -> (type, QoS to publish it with): the recorded offered profile when every
    publisher offered the same one, else rosbag2's adapted choice."""
    out = {}
    for t in summary.topics:
        offered = set(t.offered_qos)
        if len(offered) == 1:
            (qos,) = offered
            # Remote endpoints report history 'unknown' and depth 0 (rmw does not send them):
            # keep last with a deep queue so a subscriber that lags a burst loses nothing.
            if qos.history != 1 or qos.depth <= 0:
                qos = dataclasses.replace(qos, history=1, depth=depth)
        else:
            qos = playback_qos(t.offered_qos, depth=depth)
        out[t.name] = (t.msgtype, qos)
    return out


def playback_due(t_ns: int, bag_start_ns: int, rate: float) -> float:
    """Seconds after playback start at which a message logged at ``t_ns`` is due, played at
    ``rate`` times the recorded speed from ``bag_start_ns`` (the start offset included)."""
    if not rate > 0:
        raise BagError(f"rate: {rate} must be > 0")
    return max(0, t_ns - bag_start_ns) / 1e9 / rate
