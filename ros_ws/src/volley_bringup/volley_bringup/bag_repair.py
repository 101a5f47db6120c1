"""Bags that survive (DESIGN.md §7): check every chunk of a bag, and rebuild the bag a killed
recorder left behind. No rclpy here.

``scan_mcap`` reads an MCAP file record by record with ``mcap``'s stream reader, the chunks
handed over compressed (``emit_chunks``) and opened one at a time (``breakup_chunk`` with its
CRC checked): a chunk that does not decompress or whose CRC does not match is named (its
number and log-time range) and skipped, and a file that ends in the middle of a record (a
SIGKILL) is read up to there. The indexed readers (rosbags, ``mcap``'s ``make_reader``) need
the summary a killed recorder never wrote, and stop at the first bad chunk.

``reindex`` is ``ros2 bag reindex`` / ``mcap recover`` for our bags: from what is on disk
it writes a complete bag again (BagWriter: zstd chunks, the MCAP summary, metadata.yaml), the
topics with their recorded types and offered QoS, every message that could be read in its
log-time order. The original MCAP file is kept beside it as ``<name>.mcap.orig``.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterator

from .bags import BagError, BagWriter, QosSpec, check_bag


@dataclass
class ChunkProblem:
    """A chunk that cannot be used: its number in the file (from 0), log-time range, why."""

    index: int
    start_ns: int
    end_ns: int
    error: str

    def describe(self) -> str:
        return f"chunk {self.index} (log time {self.start_ns / 1e9:.3f}-{self.end_ns / 1e9:.3f} s): {self.error}"


@dataclass
class McapScan:
    """What one pass over an MCAP file found."""

    path: Path
    chunks: int = 0
    messages: int = 0
    bad_chunks: list[ChunkProblem] = field(default_factory=list)
    ended_early: str | None = None  # why the file ends before its footer (truncated), or None
    schemas: dict = field(default_factory=dict)  # id -> mcap Schema
    channels: dict = field(default_factory=dict)  # id -> mcap Channel

    @property
    def intact(self) -> bool:
        return not self.bad_chunks and self.ended_early is None


def scan_mcap(path: str | os.PathLike, on_message: Callable | None = None) -> McapScan:
    """One pass over ``path`` (module docstring); ``on_message(scan, message)`` gets every
    readable message record in file order."""
    from mcap.records import Channel, Chunk, Footer, Message, Schema
    from mcap.stream_reader import StreamReader, breakup_chunk

    scan = McapScan(Path(path))

    def take(record) -> None:
        if isinstance(record, Schema):
            scan.schemas[record.id] = record
        elif isinstance(record, Channel):
            scan.channels[record.id] = record
        elif isinstance(record, Message):
            scan.messages += 1
            if on_message is not None:
                on_message(scan, record)

    footer = False
    with open(path, "rb") as f:
        try:
            for record in StreamReader(f, emit_chunks=True).records:
                if isinstance(record, Chunk):
                    _open_chunk(scan, record, breakup_chunk, take)
                else:
                    footer = footer or isinstance(record, Footer)
                    take(record)
        except Exception as err:  # noqa: BLE001 - a truncated or garbled record: read up to it
            scan.ended_early = f"{type(err).__name__}: {err}" if str(err) else type(err).__name__
    if scan.ended_early is None and not footer:
        scan.ended_early = "no footer"
    return scan


def _open_chunk(scan: McapScan, chunk, breakup_chunk, take) -> None:
    index = scan.chunks
    scan.chunks += 1
    try:
        records = breakup_chunk(chunk, validate_crc=True)
    except Exception as err:  # noqa: BLE001 - zstd, CRC or record errors inside one chunk
        problem = f"{type(err).__name__}: {err}" if str(err) else type(err).__name__
        scan.bad_chunks.append(ChunkProblem(index, chunk.message_start_time, chunk.message_end_time, problem))
        return
    for record in records:
        take(record)


def bag_files(path: str | os.PathLike) -> list[Path]:
    """The MCAP files of bag directory ``path`` (those metadata.yaml lists, else every
    ``*.mcap``); BagError when there is none."""
    p = Path(path)
    if not p.is_dir():
        raise BagError(f"bag {p}: not a directory")
    listed = []
    meta = p / "metadata.yaml"
    if meta.is_file():
        import yaml

        try:
            info = yaml.safe_load(meta.read_text(encoding="utf-8"))["rosbag2_bagfile_information"]
            listed = [p / name for name in info.get("relative_file_paths", [])]
        except Exception:  # noqa: BLE001 - a broken metadata.yaml: fall back to the files
            listed = []
    files = [f for f in listed if f.is_file()] or sorted(p.glob("*.mcap"))
    if not files:
        raise BagError(f"bag {p}: no MCAP file")
    return files


def check_bag_chunks(path: str | os.PathLike) -> list[McapScan]:
    """Every MCAP file of the bag scanned, chunk by chunk (``volley bag info --check``)."""
    return [scan_mcap(f) for f in bag_files(path)]


@dataclass
class ReindexResult:
    path: Path
    messages: int
    topics: int
    scans: list[McapScan]


def reindex(path: str | os.PathLike, progress: Callable[[str], None] = lambda _: None) -> ReindexResult:
    """Rebuild bag ``path`` from its MCAP file(s) (module docstring); BagError when nothing
    in it can be read."""
    p = Path(path)
    files = bag_files(p)
    records: list[tuple[int, str, int, bytes]] = []  # (log ns, topic, order, data)
    topics: dict[str, tuple[str, list[QosSpec]]] = {}
    scans = []
    for f in files:
        progress(f"reading {f.name} ...")
        scans.append(scan_mcap(f, lambda scan, m: records.append(_message_row(scan, m, topics, len(records)))))
    if not topics:
        raise BagError(f"bag {p}: no readable message in {', '.join(f.name for f in files)}")
    records.sort()
    with tempfile.TemporaryDirectory(prefix=f".{p.name}-reindex-", dir=p.parent) as tmp:
        out = Path(tmp) / p.name
        progress(f"writing {len(records)} messages on {len(topics)} topics ...")
        with BagWriter(out) as bag:
            conns = {t: bag.add_topic(t, msgtype, qos) for t, (msgtype, qos) in sorted(topics.items())}
            for t_ns, topic, _, data in records:
                bag.write(conns[topic], t_ns, data)
        for f in files:
            f.rename(f.with_name(f.name + ".orig"))
        for new in out.iterdir():
            shutil.move(str(new), str(p / new.name))
    return ReindexResult(p, len(records), len(topics), scans)


def _message_row(scan: McapScan, message, topics: dict, order: int) -> tuple[int, str, int, bytes]:
    """A message record as a sortable row; its channel's topic, type and QoS registered."""
    channel = scan.channels.get(message.channel_id)
    if channel is None:
        raise BagError(f"{scan.path.name}: message on unknown channel {message.channel_id}")
    if channel.topic not in topics:
        schema = scan.schemas.get(channel.schema_id)
        topics[channel.topic] = (schema.name if schema else "", _offered_qos(channel))
    return int(message.log_time), channel.topic, order, bytes(message.data)


def _offered_qos(channel) -> list[QosSpec]:
    from rosbags.rosbag2.metadata import parse_qos

    text = channel.metadata.get("offered_qos_profiles", "")
    try:
        return [QosSpec.from_rosbags(q) for q in parse_qos(text)] if text else []
    except Exception:  # noqa: BLE001 - unreadable QoS: the bag still plays with the adapted one
        return []


def format_check(scans: list[McapScan]) -> str:
    """The report of ``volley bag info --check``: one line per file, one per bad chunk."""
    lines = []
    for s in scans:
        state = "ok" if s.intact else "DAMAGED"
        lines.append(f"{s.path.name}: {state}: {s.chunks} chunks, {s.messages} messages readable")
        lines += [f"  bad {c.describe()}" for c in s.bad_chunks]
        if s.ended_early:
            lines.append(f"  ends early ({s.ended_early}): `volley bag reindex` rebuilds the bag from what is there")
    return "\n".join(lines)


def read_mcap_messages(path: str | os.PathLike) -> Iterator[tuple[str, str, int, bytes]]:
    """(topic, schema name, log time ns, data) straight from the MCAP file(s) with ``mcap``'s
    indexed reader: an independent check that the bag is a valid MCAP."""
    import yaml
    from mcap.reader import make_reader

    p = check_bag(path)
    meta = yaml.safe_load((p / "metadata.yaml").read_text(encoding="utf-8"))["rosbag2_bagfile_information"]
    for name in meta.get("relative_file_paths", []):
        with open(p / name, "rb") as f:
            for schema, channel, message in make_reader(f).iter_messages(log_time_order=True):
                yield channel.topic, schema.name if schema else "", int(message.log_time), bytes(message.data)
