"""``build_motion_database``: the offline generator of the motion database (Sec. V-B, Fig. 7).

    ros2 run volley_planner build_motion_database [--out DIR] [--seed 0] [--count 5] [--juggle]

Solves the paper's example motion (Sec. V-D, Fig. 13) and ``--count`` further two-phase
motions with varied hit states and durations (drawn with ``numpy.random.default_rng(seed)``
from :class:`volley_planner.database.motion_database.SpecRanges`; a spec whose solve fails a check is
reported and replaced by the next draw), for the default cell's left arm in its base frame
(the right arm is its mirror image), and writes ``index.json`` + ``motions.npz`` to ``--out``.
``--juggle`` adds the juggling motions (:func:`volley_planner.database.motion_database.juggle_specs`)
after those: the ``juggle`` database. Same seed, same cell: the same motions. One line of
progress per solve.
"""

from __future__ import annotations

import argparse
import itertools
import sys
import time
from pathlib import Path

import numpy as np


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="build_motion_database", description=__doc__.split("\n\n")[0])
    p.add_argument(
        "--out",
        type=Path,
        default=Path("motion_database"),
        help="output directory (default: ./motion_database; the package data lives in "
        "ros_ws/src/volley_planner/motion_database)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the varied specs (default 0)")
    p.add_argument("--count", type=int, default=5, help="varied motions besides the paper's example (default 5)")
    p.add_argument("--cell", type=Path, default=None, help="cell.yaml (default: volley_description's)")
    p.add_argument("--max-attempts", type=int, default=50, help="give up after this many solves")
    p.add_argument(
        "--juggle",
        action="store_true",
        help="also the juggling motions (motion_database.juggle_specs; the juggle database: "
        "--out ros_ws/src/volley_planner/motion_database_juggle --juggle)",
    )
    return p


def _progress_printer(total: int):
    """The ``progress`` callback of ``build_motion_database``: one line per solve, accepted
    motions counted against ``total``; a failed paper example stops the build."""
    accepted = [0]

    def progress(i, _total, m, problems):
        s, st = m.spec, m.stats
        if not problems:
            accepted[0] += 1
        tag = f"[{accepted[0]}/{total}]" if not problems else "[rejected]"
        print(
            f"{tag} {s.name:14s} hit ({s.hit[0]:.3f}, {s.hit[1]:.3f}, {s.hit[2]:.3f}) "
            f"v ({s.hit_velocity[0]:+.2f}, {s.hit_velocity[1]:+.2f}, {s.hit_velocity[2]:+.2f}) "
            f"t_h {s.t_hit:.3f} t_f {s.t_final:.3f} | solve {st.solve_time:.2f} s, {st.iterations} it, "
            f"J {st.cost:.3f} Nm^2 s, max|tau| {st.max_abs_tau:.2f} Nm, max|qd| {st.max_abs_qd:.2f} rad/s, "
            f"{st.status}"
            + (f", {st.refinements} refinement(s): point limit {st.tau_limit:.2f} Nm" if st.refinements else "")
            + (f" -- {'; '.join(problems)}" if problems else ""),
            flush=True,
        )
        if problems and s.name == "paper_example":
            raise RuntimeError("the paper's example motion failed: " + "; ".join(problems))

    return progress


def _report(db, out: Path, t0: float) -> None:
    """The closing line: how many motions, where, how large, how long, the range of J."""
    size = sum(f.stat().st_size for f in out.iterdir() if f.is_file())
    costs = np.array([m.stats.cost for m in db])
    print(
        f"wrote {len(db)} motions to {out} ({size / 1024:.0f} kB) in {time.perf_counter() - t0:.1f} s; "
        f"J from {costs.min():.2f} to {costs.max():.2f} Nm^2 s"
    )


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    if args.count < 0:
        print("build_motion_database: --count must be >= 0", file=sys.stderr)
        return 2
    from volley_description import load_cell

    from volley_planner.database.motion_database import (
        build_motion_database,
        juggle_specs,
        paper_example_spec,
        varied_specs,
    )
    from volley_planner.database.arm_model import ArmParameters

    cell = load_cell(args.cell)
    params = ArmParameters.from_cell(cell, "left")
    extra = juggle_specs() if args.juggle else []
    total = args.count + 1 + len(extra)
    specs = itertools.islice(
        itertools.chain([paper_example_spec()], varied_specs(args.seed, params)), args.max_attempts
    )
    progress = _progress_printer(total)
    t0 = time.perf_counter()
    try:
        db = build_motion_database(
            specs,
            params=params,
            count=args.count + 1,
            skip_failures=True,
            progress=progress,
            metadata={
                "generator": {
                    "seed": args.seed,
                    "count": args.count,
                    "juggle": bool(args.juggle),
                    "command": "build_motion_database",
                }
            },
        )
        if extra:  # after the varied ones, so the database starts like the default one
            db.motions += build_motion_database(extra, params=params, progress=progress).motions
    except RuntimeError as e:
        print(f"build_motion_database: {e}", file=sys.stderr)
        return 1
    if len(db) < total:
        print(
            f"build_motion_database: only {len(db)} of {total} motions after {args.max_attempts} attempts",
            file=sys.stderr,
        )
        return 1
    _report(db, db.save(args.out), t0)
    return 0


if __name__ == "__main__":
    sys.exit(main())
