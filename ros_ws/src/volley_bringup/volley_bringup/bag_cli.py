"""``volley bag record|play|info|reindex``: what ``ros2 bag`` does, for the pip environment
(DESIGN.md §2).

    volley bag record -o run1                      # every topic, until Ctrl-C
    volley bag record -o run1 /clock /left/joint_states --use-sim-time
    volley bag info run1 [--check]                 # --check: every chunk's CRC
    volley bag reindex run1                        # a killed recording: metadata.yaml again
    volley bag play run1 --rate 2 --loop --topics /left/joint_states --start-offset 1.5 --clock

``record`` and ``play`` check their arguments here (a bad bag path or an unknown topic is an
error message and exit code 1, nothing started), then exec the bag_recorder / bag_player
node resolved through the ament index, as ``volley run`` does: the node is this process,
so Ctrl-C / SIGTERM reach it directly and it finalises the bag.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from . import bag_repair, bags, cells
from .orchestration import NodeSpec, node_command, node_environment
from .subcommand import add_domain_argument

PACKAGE = "volley_bringup"
DOMAIN_HELP = "ROS_DOMAIN_ID (default: $ROS_DOMAIN_ID); also sets ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST"


def register(subparsers) -> None:
    """Add ``bag`` with its record / play / info subcommands to the ``volley`` parser."""
    bag = subparsers.add_parser(
        "bag",
        help="record, play and inspect rosbag2 MCAP bags, like `ros2 bag`",
        description="rosbag2 bags (metadata.yaml version 9 + MCAP with zstd chunks) that `ros2 bag` "
        "and Foxglove open. Subcommands: record, play, info, reindex.",
    )
    sub = bag.add_subparsers(dest="bag_command", metavar="SUBCOMMAND")
    bag.set_defaults(func=lambda args: (bag.print_help(), 2)[1])
    rec = sub.add_parser(
        "record",
        help="record topics to a bag until Ctrl-C (runs the bag_recorder node)",
        description="Subscribe (raw, QoS adapted to the publishers) to every topic of the graph, polling "
        "for new ones, or to the TOPICs given, and write them to a new bag. Ctrl-C or SIGTERM "
        "finalises it.",
    )
    _add_record_arguments(rec)
    add_domain_argument(rec, DOMAIN_HELP)
    rec.set_defaults(func=cmd_record)
    play = sub.add_parser(
        "play",
        help="replay a bag with its recorded timing (runs the bag_player node)",
        description="Publish the recorded serialized messages with the recorded timing and QoS.",
    )
    _add_play_arguments(play)
    add_domain_argument(play, DOMAIN_HELP)
    play.set_defaults(func=cmd_play)
    info = sub.add_parser(
        "info",
        help="summarise a bag: duration, start/end, topics, counts, QoS, compression",
        description="Print what `ros2 bag info` prints.",
    )
    info.add_argument("bag", metavar="BAG", help="bag directory")
    info.add_argument(
        "--check", action="store_true", help="also open every chunk and check its CRC; exit 1 if one is bad"
    )
    info.set_defaults(func=cmd_info)
    reindex = sub.add_parser(
        "reindex",
        help="rebuild metadata.yaml and the MCAP summary of a killed or damaged recording",
        description="Like `ros2 bag reindex` / `mcap recover`: read every message that is still readable "
        "(bad chunks skipped and named, a truncated file read up to its end) and write the bag again, "
        "complete; the original MCAP file is kept as <name>.mcap.orig.",
    )
    reindex.add_argument("bag", metavar="BAG", help="bag directory")
    reindex.set_defaults(func=cmd_reindex)


def _add_record_arguments(rec: argparse.ArgumentParser) -> None:
    rec.add_argument("topics", nargs="*", metavar="TOPIC", help="topics to record (default: all)")
    rec.add_argument("-a", "--all", action="store_true", help="record every topic (the default without TOPICs)")
    rec.add_argument(
        "-o", "--output", metavar="DIR", help="bag directory to create (default: rosbag2_YYYY_MM_DD-HH_MM_SS)"
    )
    rec.add_argument(
        "-x",
        "--exclude",
        action="append",
        default=[],
        metavar="PATTERN",
        help="fnmatch pattern of topics to leave out (repeatable), e.g. '/rosout'",
    )
    rec.add_argument("--include-hidden-topics", action="store_true", help="also record hidden topics")
    rec.add_argument(
        "--use-sim-time", action="store_true", help="log time = sim time (/clock) at receipt instead of the system time"
    )
    rec.add_argument(
        "--compression", choices=bags.COMPRESSIONS, default="zstd", help="MCAP chunk compression (default zstd)"
    )
    rec.add_argument(
        "--queue-depth",
        type=int,
        default=None,
        metavar="N",
        help="subscription queue depth (default from config/bag_recorder.yaml)",
    )


def _add_play_arguments(play: argparse.ArgumentParser) -> None:
    play.add_argument("bag", metavar="BAG", help="bag directory")
    play.add_argument("-r", "--rate", type=float, default=1.0, help="speed factor (default 1)")
    play.add_argument("-l", "--loop", action="store_true", help="start over at the end, until Ctrl-C")
    play.add_argument("--topics", nargs="+", default=[], metavar="TOPIC", help="play only these topics")
    play.add_argument("--start-offset", type=float, default=0.0, metavar="S", help="start S seconds into the bag")
    play.add_argument(
        "--clock",
        nargs="?",
        type=float,
        const=0.0,
        default=None,
        metavar="HZ",
        help="publish /clock: the recorded /clock if the bag has one, else the bag time at HZ (default 100)",
    )
    play.add_argument("-d", "--delay", type=float, default=0.0, metavar="S", help="wall seconds to wait first")
    play.add_argument(
        "--wait-for-subscribers",
        type=float,
        default=0.0,
        metavar="S",
        help="wait up to S seconds until every played topic has a subscriber",
    )


def cmd_info(args: argparse.Namespace) -> int:
    if args.check:
        scans = bag_repair.check_bag_chunks(args.bag)
    text = bags.format_info(bags.bag_info(args.bag))
    if args.check:
        text += "\nchunks:\n" + bag_repair.format_check(scans)
    try:
        print(text, flush=True)
    except BrokenPipeError:  # `volley bag info BAG | head`
        sys.stdout = None
    return 0 if not args.check or all(s.intact for s in scans) else 1


def cmd_reindex(args: argparse.Namespace) -> int:
    out = bag_repair.reindex(args.bag, progress=lambda text: print(f"reindex: {text}", file=sys.stderr, flush=True))
    print(bag_repair.format_check(out.scans))
    print(f"reindexed {out.path}: {out.messages} messages on {out.topics} topics (originals kept as *.mcap.orig)")
    return 0


def cmd_record(args: argparse.Namespace) -> int:
    if args.all and args.topics:
        raise ValueError("give either --all or TOPICs, not both")
    output = Path(args.output or bags.default_bag_name()).absolute()
    if output.exists():
        raise ValueError(f"--output: {output} exists already; rosbag2 bags are never overwritten")
    if not output.parent.is_dir():
        raise ValueError(f"--output: folder {output.parent} does not exist")
    params: dict[str, object] = {
        "output": str(output),
        "compression": args.compression,
        "include_hidden_topics": bool(args.include_hidden_topics),
    }
    if args.topics:
        params["topics"] = [t if t.startswith("/") else "/" + t for t in args.topics]
    if args.exclude:
        params["exclude"] = list(args.exclude)
    if args.use_sim_time:
        params["use_sim_time"] = True
    if args.queue_depth is not None:
        if args.queue_depth < 1:
            raise ValueError(f"--queue-depth: {args.queue_depth} must be >= 1")
        params["queue_depth"] = args.queue_depth
    return _exec_node("bag_recorder", "bag_recorder.yaml", params, args.domain_id)


def cmd_play(args: argparse.Namespace) -> int:
    summary = bags.bag_info(args.bag)  # BagError names what is wrong with the path
    topics = bags.check_topics(summary, [t if t.startswith("/") else "/" + t for t in args.topics])
    if not args.rate > 0:
        raise ValueError(f"--rate: {args.rate} must be > 0")
    if not 0 <= args.start_offset <= summary.duration_s:
        raise ValueError(f"--start-offset: {args.start_offset} s outside the bag's 0..{summary.duration_s:.3f} s")
    if args.clock is not None and args.clock < 0:
        raise ValueError(f"--clock: {args.clock} Hz must be > 0")
    params: dict[str, object] = {
        "bag": str(Path(args.bag).absolute()),
        "rate": float(args.rate),
        "loop": bool(args.loop),
        "start_offset": float(args.start_offset),
        "clock": args.clock is not None,
        "delay": float(args.delay),
        "wait_for_subscribers": float(args.wait_for_subscribers),
    }
    if args.clock:
        params["clock_rate"] = float(args.clock)
    if topics:
        params["topics"] = topics
    return _exec_node("bag_player", "bag_player.yaml", params, args.domain_id)


def _exec_node(executable: str, config: str, params: dict, domain_id: int | None) -> int:
    spec = NodeSpec(PACKAGE, executable, executable, params_files=[cells.config_file(config)], parameters=params)
    argv = node_command(spec)
    env = node_environment(domain_id) if domain_id is not None else dict(os.environ)
    sys.stdout.flush()
    sys.stderr.flush()
    os.execve(argv[0], argv, env)  # the node is this process: signals and exit code are its own
    return 0  # pragma: no cover
