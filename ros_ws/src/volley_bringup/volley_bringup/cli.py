"""The ``volley`` command: what ``ros2 run`` / ``ros2 launch`` do on a real Jazzy install, for
the pip environment where ros2cli and launch are not installable (DESIGN.md §2).

    volley run volley_sim air_table_sim --ros-args -p sync_mode:=realtime
    volley launch cell --duration 10 --sync lockstep --domain-id 42
    volley demo
"""

from __future__ import annotations

import argparse
import os
import shlex
import signal
import sys
import time

from . import bag_cli, cells, container, kernels_cli, node_docs, render, report
from .orchestration import (
    ExecutableNotFound,
    NodeSpec,
    ProcessGroup,
    WaitReason,
    allocate_domain_id,
    format_exit_table,
    resolve_executable,
)
from .subcommand import add_domain_argument


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not hasattr(args, "func"):
        parser.print_help()
        return 2
    if args.command in ("launch", "demo"):
        # Ctrl-C stops the cell even when started from a shell that ignores SIGINT for
        # background jobs, and SIGTERM (CI, a parent ProcessGroup) stops it the same way.
        signal.signal(signal.SIGINT, signal.default_int_handler)
        signal.signal(signal.SIGTERM, _raise_keyboard_interrupt)
    try:
        return args.func(args)
    except KeyboardInterrupt:  # Ctrl-C outside the places that handle it: quiet exit
        print("volley: interrupted", file=sys.stderr)
        return 130
    except (ExecutableNotFound, ValueError, OSError) as err:  # OSError: files (missing, permissions)
        print(f"volley {args.command}: {err}", file=sys.stderr)
        return 1


def _raise_keyboard_interrupt(signum, frame):
    raise KeyboardInterrupt


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="volley",
        description="Run, launch and demo the volley cell without ros2cli/launch (DESIGN.md §2). "
        "Every node is a separate OS process resolved through the ament index.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    _add_run(sub)
    _add_launch(sub)
    _add_demo(sub)
    for module in (bag_cli, kernels_cli, node_docs, render, report):
        module.register(sub)
    return parser


def _add_run(sub) -> None:
    run = sub.add_parser(
        "run",
        help="run one executable of a package, like `ros2 run`",
        description="Resolve <prefix>/lib/PACKAGE/EXECUTABLE through the ament index, as `ros2 run` does, "
        "and exec it with the remaining arguments, e.g. "
        "`volley run volley_sim air_table_sim --ros-args -p sync_mode:=realtime`.",
    )
    run.add_argument(
        "--prefix",
        default="",
        help="command to put in front of the executable, split like a shell does "
        "(e.g. 'gdb -ex run --args'), as `ros2 run --prefix`",
    )
    run.add_argument("package", help="package name, e.g. volley_sim")
    run.add_argument("executable", help="executable of that package, e.g. air_table_sim")
    run.add_argument("argv", nargs=argparse.REMAINDER, help="arguments passed through, e.g. --ros-args -p k:=v")
    run.set_defaults(func=cmd_run)


def _add_launch(sub) -> None:
    launch = sub.add_parser(
        "launch",
        help="start the whole cell, like `ros2 launch volley_bringup cell.launch.py`",
        description="Start every node of the cell (volley_bringup.cells.cell_nodes) as its own process with "
        "ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, echo their logs prefixed with [node], and stop "
        "them (SIGINT, then SIGTERM, then SIGKILL) on Ctrl-C, after --duration, or when a required "
        "node exits. Exit code 0 only if every node ended cleanly.",
    )
    launch.add_argument("what", choices=["cell"], help="what to launch (only the cell so far)")
    launch.add_argument(
        "--duration",
        type=float,
        default=None,
        metavar="S",
        help="stop after S wall seconds (default: until Ctrl-C or the sim exits)",
    )
    _add_cell_arguments(launch)
    launch.add_argument("--log-file", default=None, metavar="PATH", help="also append every prefixed log line here")
    launch.add_argument(
        "--respawn",
        action="store_true",
        help="start a node again, with the same command line, 1 s after it dies (exit code != 0), "
        "as launch's respawn=True; a clean exit is an end",
    )
    _add_compose_argument(launch)
    launch.set_defaults(func=cmd_launch)


def _add_demo(sub) -> None:
    demo = sub.add_parser(
        "demo",
        help="a recorded lockstep run of a scenario, then what happened and a report (make demo)",
        description="Run a scenario in lockstep until the simulator reaches --sim-time seconds of sim time, "
        "record every topic to a rosbag2 MCAP bag, print what happened (throws, returns, hits, "
        "rally length, hit errors, torque check, planner compute times, real-time factor) and write "
        "the report of the bag (volley report).",
    )
    demo.add_argument(
        "--scenario",
        choices=[k for k in cells.SCENARIOS if k != "default"],
        default="human",
        help="which scenario (default human)",
    )
    demo.add_argument("--sim-time", type=float, default=20.0, metavar="S", help="sim seconds to run (default 20)")
    demo.add_argument(
        "--bag",
        default=None,
        metavar="DIR",
        help="bag directory to write (default bags/demo_<scenario>; replaced if it exists)",
    )
    demo.add_argument("--no-record", action="store_true", help="do not record a bag (and so no report)")
    demo.add_argument(
        "-x",
        "--exclude",
        nargs="+",
        default=[],
        metavar="PATTERN",
        help="fnmatch patterns of topics not to record, e.g. '/*/reference' (keeps a bag small)",
    )
    _add_seed_argument(demo)
    _add_clock_period_argument(demo)
    _add_realtime_arguments(demo)
    _add_compose_argument(demo)
    demo.add_argument(
        "--timeout", type=float, default=900.0, metavar="S", help="give up after S wall seconds (default 900)"
    )
    add_domain_argument(demo, "ROS_DOMAIN_ID (default: $ROS_DOMAIN_ID, else a free one)")
    demo.set_defaults(func=cmd_demo)


def clock_period(text: str) -> float:
    """argparse type of ``--clock-period``: seconds, 0.001-0.1, a whole number of 1 ms steps."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number of seconds: {text!r}") from None
    if not 0.001 <= value <= 0.1 or abs(value * 1000 - round(value * 1000)) > 1e-6:
        raise argparse.ArgumentTypeError(f"{text} s: must be a whole number of 1 ms sim steps in 0.001-0.1 s")
    return value


def _cell_overrides(args: argparse.Namespace) -> dict:
    """Node label -> parameters the cell options set: ``--clock-period`` on the sim,
    ``--realtime-priority`` / ``--cpu-affinity`` on the 1 kHz path (the sim, the controllers),
    ``--seed`` on the seeded nodes (cells.seed_overrides)."""
    out = {"air_table_sim": {} if args.clock_period is None else {"clock_period": args.clock_period}}
    if args.seed is not None:
        out.update(cells.seed_overrides(args.scenario, args.seed))
    rt = {}
    if args.realtime_priority:
        rt.update(realtime_priority=args.realtime_priority, lock_memory=True)
    if args.cpu_affinity:
        rt["cpu_affinity"] = list(args.cpu_affinity)
    if rt:
        for label in ("air_table_sim", *(f"{r}/ct_pd_controller" for r in cells.ROBOTS)):
            out.setdefault(label, {}).update(rt)
    return {k: v for k, v in out.items() if v}


def _whole_numbers(text: str, what: str) -> list[int]:
    """``1`` or ``0,1``: whole numbers >= 0, else an argparse usage error naming ``what``."""
    try:
        values = [int(c) for c in text.split(",") if c.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a comma-separated list of {what}: {text!r}") from None
    if not values or min(values) < 0:
        raise argparse.ArgumentTypeError(f"not a list of {what} >= 0: {text!r}")
    return values


def cpu_list(text: str) -> list[int]:
    """argparse type of ``--cpu-affinity``: ``1`` or ``0,1``."""
    return _whole_numbers(text, "CPU numbers")


def _add_realtime_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--realtime-priority",
        type=int,
        default=0,
        choices=range(0, 100),
        metavar="N",
        help="SCHED_FIFO priority N (ros2_control uses 50) and locked memory for the sim and the "
        "controllers; 0 (default) leaves the scheduler alone. Refused: a warning, the cell runs",
    )
    parser.add_argument(
        "--cpu-affinity",
        type=cpu_list,
        default=None,
        metavar="CPUS",
        help="pin the sim and the controllers to these CPUs, e.g. 1 or 0,1",
    )


def _add_clock_period_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--clock-period",
        type=clock_period,
        default=None,
        metavar="S",
        help="publish /clock every S s of sim time (the sim's clock_period, default 0.01); "
        "nodes that need finer time read the stamps of the data they act on",
    )


def _node_output(group: ProcessGroup, spec: NodeSpec) -> list[str]:
    """The log lines of ``spec``'s node: its process's, or its own lines of its container's."""
    if spec.label in group.names:
        return group.output(spec.label)
    return [
        line
        for name in group.names
        if name.startswith(container.PREFIX)
        for line in group.output(name)
        if f"[{spec.fully_qualified_name}]" in line
    ]


def _add_compose_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--compose",
        action="store_true",
        help="run the light nodes (trackers, strategies, throwers, referee, markers) in "
        "component_container processes, one per puck with two pucks, instead of one "
        "process each (faster on few cores)",
    )


def seed_number(text: str) -> int:
    """argparse type of ``--seed``: one whole number >= 0 (numpy's generators take no other)."""
    values = _whole_numbers(text, "whole numbers")
    if len(values) != 1:
        raise argparse.ArgumentTypeError(f"one seed, not {text!r}")
    return values[0]


def _add_seed_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--seed",
        type=seed_number,
        default=None,
        metavar="N",
        help="seed of the run: puck i's thrower and mocap tracker get seed N + i "
        "(default: the seeds of the parameter files)",
    )


def _add_cell_arguments(parser: argparse.ArgumentParser) -> None:
    _add_seed_argument(parser)
    parser.add_argument(
        "--sync",
        choices=cells.SYNC_MODES,
        default="lockstep",
        help="sim sync_mode: lockstep (deterministic, as fast as possible) or realtime",
    )
    _add_clock_period_argument(parser)
    _add_realtime_arguments(parser)
    parser.add_argument(
        "--scenario",
        choices=list(cells.SCENARIOS),
        default="default",
        help="which cell graph: " + "; ".join(f"{k}: {v}" for k, v in cells.SCENARIOS.items()),
    )
    add_domain_argument(parser, "ROS_DOMAIN_ID of every node (default: $ROS_DOMAIN_ID; one must be given)")


# --------------------------------------------------------------------------- run


def cmd_run(args: argparse.Namespace) -> int:
    exe = str(resolve_executable(args.package, args.executable))
    argv = shlex.split(args.prefix) + [exe] + list(args.argv)
    sys.stdout.flush()
    sys.stderr.flush()
    os.execvp(argv[0], argv)  # replaces this process: signals and exit code are the node's own
    return 0  # pragma: no cover


# --------------------------------------------------------------------------- launch / demo


def cmd_launch(args: argparse.Namespace) -> int:
    nodes = cells.cell_nodes(args.scenario, args.sync, overrides=_cell_overrides(args))
    if args.compose:
        nodes = container.compose(nodes)
    with ProcessGroup(args.domain_id, log_file=args.log_file) as group:
        _say(f"cell '{args.scenario}' ({args.sync}) in ROS domain {group.domain_id}:")
        _print_nodes(nodes)
        group.start(nodes, respawn=args.respawn)
        reason = group.wait(args.duration)
        _say(_why_stopping(reason, group, args.duration))
    return _finish(group)


def cmd_demo(args: argparse.Namespace) -> int:
    import json
    import tempfile
    from pathlib import Path

    domain_id = args.domain_id if args.domain_id is not None else _env_domain_or_free()
    sim = "air_table_sim"
    summary_file = Path(tempfile.mkdtemp(prefix="volley_demo_")) / "referee.json"
    nodes, cell, bag = _demo_nodes(args, summary_file)
    started = time.monotonic()
    with ProcessGroup(domain_id) as group:
        _say(
            f"demo: scenario '{args.scenario}', {args.sim_time:g} s of sim time in lockstep, ROS domain "
            f"{group.domain_id}" + (f", recording to {bag}" if bag else "") + ":"
        )
        _print_nodes(nodes)
        group.start(nodes)
        reason = group.wait(args.timeout)
        wall = time.monotonic() - started
        _say(_why_stopping(reason, group, args.timeout))
    code = _finish(group)
    sim_ok = reason is WaitReason.REQUIRED_EXIT and group.required_exited == sim and group.poll()[sim] == 0
    _say("what happened:")
    print(
        f"  sim time {args.sim_time:g} s, wall time {wall:.1f} s incl. start-up"
        + (f" ({args.sim_time / wall:.2f}x real time)" if sim_ok and wall > 0 else "")
    )
    for line in _summary_lines(group.output(sim))[:1]:
        print(f"  sim: {line.split('summary: ', 1)[-1]}")
    if not sim_ok:
        print(f"  the sim did not finish its {args.sim_time:g} s cleanly ({reason.value})")
    if summary_file.is_file():
        for line in _referee_lines(json.loads(summary_file.read_text())):
            print(f"  {line}")
    else:
        print("  (no referee summary)")
    for spec in cell + [n for n in nodes if n.executable == "bag_recorder"]:
        if spec.executable in ("deformation_planner", "hit_strategy", "bag_recorder"):
            for line in _summary_lines(_node_output(group, spec))[:1]:
                print(f"  {spec.label}: {line.split('summary: ', 1)[-1]}")
    if bag is not None and (bag / "metadata.yaml").is_file() and not _report_demo_bag(bag):
        code = 1
    return code if sim_ok else 1


def _demo_nodes(args: argparse.Namespace, summary_file) -> tuple[list, list, object]:
    """(the nodes to start, the cell's nodes among them, the bag to record or None)."""
    import shutil
    from pathlib import Path

    sim = "air_table_sim"
    overrides = _cell_overrides(args)
    overrides.setdefault(sim, {})["max_sim_time"] = float(args.sim_time)
    overrides["referee"] = {"summary_file": str(summary_file)}
    nodes = cells.cell_nodes(args.scenario, sync="lockstep", overrides=overrides)
    nodes.append(cells.markers_node(args.scenario))
    cell = list(nodes)
    if args.compose:
        nodes = container.compose(nodes)
    if args.no_record:
        return nodes, cell, None
    bag = Path(args.bag or Path("bags") / f"demo_{args.scenario}").resolve()
    if bag.exists():
        shutil.rmtree(bag)
    bag.parent.mkdir(parents=True, exist_ok=True)
    # sim time as the bag's log time: a lockstep run replays at sim speed
    nodes.append(
        cells.cell_node(
            "volley_bringup",
            "bag_recorder",
            "bag_recorder",
            params_file="bag_recorder.yaml",
            parameters={"output": str(bag), **({"exclude": list(args.exclude)} if args.exclude else {})},
        )
    )
    return nodes, cell, bag


def _report_demo_bag(bag) -> bool:
    """Write the report of the demo's bag and say where; False if it failed."""
    from .report import ReportError, make_report

    try:
        res = make_report(bag, progress=False)
    except ReportError as err:
        print(f"  report failed: {err}")
        return False
    print(f"  bag: {bag} ({sum(f.stat().st_size for f in bag.iterdir()) / 1e6:.1f} MB); replay: volley bag play {bag}")
    print(f"  report: {res.out / 'index.html'} ({len(res.images)} figures, {res.wall:.1f} s)")
    return True


def _referee_lines(s: dict) -> list[str]:
    """What the referee's JSON summary says, in a few lines."""
    sc = s["score"]
    robots = s["robots"]
    rallies = s["rallies"] + ([s["rally_open"]] if s.get("rally_open") and s["rally_open"]["length"] else [])
    longest = max((r["length"] for r in rallies), default=0)
    lines = [f"throws {sc['throws']}, rallies {len(rallies)}, longest rally {longest} returns"]
    acc = s.get("hit_accuracy", {})
    if acc.get("matched"):
        ok = acc["position_error_mm_median"] <= 5.0 and acc["timing_error_ms_median_abs"] <= 2.0
        lines.append(
            f"hit accuracy, all {acc['matched']} matched hits (goal: medians <= 5 mm, <= 2 ms: "
            f"{'met' if ok else 'not met'}): {_hit_errors(acc)}"
        )
    jug = s.get("juggle")
    if jug and len(s.get("pucks", {})) > 1:
        lines.append(
            f"juggling {', '.join(s['pucks'])}: {jug['hits']} hits, at most {jug['max_hits_in_a_row']} "
            f"in a row, {len(jug.get('faults', []))} faults"
        )
    # per puck when there are several (the top-level score is the first puck's)
    games = s["pucks"] if len(s.get("pucks", {})) > 1 else {"": {"score": sc, "hit_stats": s["hit_stats"]}}
    for r in robots:
        t = s["torque"][r]
        if not any(g["score"].get(f"hits/{r}") for g in games.values()) and not t["plans_execute"]:
            continue
        for name, g in games.items():
            gs, h, who = g["score"], g["hit_stats"][r], f"{r} ({name})" if name else r
            lines.append(
                f"{who}: hits {gs[f'hits/{r}']}, returns {gs[f'returns/{r}']}, net faults "
                f"{gs[f'net_faults/{r}']}, outs {gs[f'outs/{r}']}"
            )
            if h.get("matched"):
                lines.append(f"{who}: {h['matched']} hits matched a request: {_hit_errors(h)}")
        lines.append(
            f"{r}: plans executed {t['plans_execute']} (refused by the controller "
            f"{t.get('plans_refused', 0)}), stopped {t['plans_stop']}; torques checked "
            f"against their certified bounds {t['checked']}: outside {t['violations']} (max excess "
            f"{t['max_excess']:.3f} Nm); around contacts {t.get('during_contact', 0)} (max excess "
            f"{t.get('during_contact_max_excess', 0.0):.3f} Nm, not certified); after "
            f"{t.get('held_steps', 0)} held steps {t.get('after_held', 0)} (max excess "
            f"{t.get('after_held_max_excess', 0.0):.3f} Nm, outside the model)"
        )
    return lines


def _hit_errors(h: dict) -> str:
    """Position and timing errors of referee.hit_error_stats (median first: the goals are medians)."""
    return (
        f"position error median {h['position_error_mm_median']:.2f} mm (mean {h['position_error_mm_mean']:.2f}, "
        f"max {h['position_error_mm_max']:.2f}), timing error median |{h['timing_error_ms_median_abs']:.1f}| ms "
        f"(signed {h['timing_error_ms_median']:+.1f}, + late; mean |{h['timing_error_ms_mean_abs']:.1f}|, "
        f"max |{h['timing_error_ms_max_abs']:.1f}|)"
    )


def _env_domain_or_free() -> int:
    text = os.environ.get("ROS_DOMAIN_ID", "").strip()
    return int(text) if text else allocate_domain_id()


def _summary_lines(lines: list[str], tail: int = 12) -> list[str]:
    """The sim's closing summary: from its last line mentioning 'summary', else its last lines."""
    for i in range(len(lines) - 1, -1, -1):
        if "summary" in lines[i].lower():
            return lines[i:]
    return lines[-tail:] or ["(no output)"]


def _print_nodes(nodes: list[NodeSpec]) -> None:
    for spec in nodes:
        flags = ", required" if spec.required else ""
        print(f"  {spec.fully_qualified_name:28s} {spec.package}/{spec.executable}{flags}", flush=True)


def _why_stopping(reason: WaitReason, group: ProcessGroup, duration: float | None) -> str:
    if reason is WaitReason.REQUIRED_EXIT:
        return (
            f"required node {group.required_exited} exited ({group.poll()[group.required_exited]}); stopping the rest"
        )
    if reason is WaitReason.DURATION:
        return f"{duration:g} s passed; stopping"
    if reason is WaitReason.INTERRUPTED:
        return "interrupted; stopping (Ctrl-C again to hurry)"
    return "every node exited"


def _finish(group: ProcessGroup) -> int:
    print(format_exit_table(group.reports), flush=True)
    return 0 if group.reports and all(r.clean for r in group.reports) else 1


def _say(text: str) -> None:
    print(f"volley: {text}", flush=True)


if __name__ == "__main__":
    sys.exit(main())
