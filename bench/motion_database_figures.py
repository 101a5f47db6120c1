"""The paper's Fig. 7 and Fig. 13 drawn from the stored motion database (issue #3, part 5).

    python bench/motion_database_figures.py [--db DIR] [--out bench/results]

Fig. 7  (motion_database_fig7.png): the original motions of the database as paddle paths on
        the left half of the table (table frame), rest pose and hit points (red circles,
        arrows: hit velocities), with the left arm drawn at rest and at the example's hit.
Fig. 13 (motion_database_fig13.png): the paper's example motion (Sec. V-D): (a) the optimal
        task trajectory x, y, phi with the optimal time grid (dashed) and its eq. 19
        per-interval bounds (shaded), (b) the optimal joint torques with +-tau_nom.
Also writes motion_database.json (per motion: spec and solver stats, as stored).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
try:
    import volley_planner  # noqa: F401  (workspace sourced)
except ImportError:  # plain checkout: use the sources
    for pkg in ("volley_planner", "volley_description"):
        sys.path.insert(0, str(HERE.parent / "ros_ws" / "src" / pkg))

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from volley_description import load_cell  # noqa: E402
from volley_planner.database.motion_database import MotionDatabase, default_directory  # noqa: E402


def to_table(cell, robot, xy):
    pos, rot = cell.base_pose(robot)
    return pos[:2] + np.asarray(xy)[..., :2] @ rot[:2, :2].T


def arm_points(cell, q):
    l = cell.params["arm"]["link_lengths"]
    a = np.cumsum(q)
    return np.vstack([[0.0, 0.0], np.cumsum(np.c_[np.multiply(l, np.cos(a)), np.multiply(l, np.sin(a))], axis=0)])


def draw_table(ax, cell):
    t = cell.params["table"]
    w, L = t["width"], t["length"]
    ax.plot([-w / 2, w / 2, w / 2, -w / 2, -w / 2], [0, 0, L, L, 0], color="0.3", lw=2)
    ax.plot([0, 0], [0, t["net_height"]], color="tab:orange", lw=3, label="net")


def fig7(db, cell, path):
    fig, axes = plt.subplots(1, 2, figsize=(12, 5.5), gridspec_kw={"width_ratios": [1, 1.3]})
    colors = plt.cm.viridis(np.linspace(0, 0.9, len(db)))
    ex = db["paper_example"]
    rot = cell.base_pose("left")[1][:2, :2]
    for ax, zoom in zip(axes, (False, True)):
        draw_table(ax, cell)
        for m, c in zip(db, colors):
            xy = to_table(cell, "left", m.dense.x)
            ax.plot(
                xy[:, 0], xy[:, 1], "--", color=c, lw=1.5, label=f"{m.name}: t_h {m.t_hit:.3f} s, t_f {m.t_final:.3f} s"
            )
            h = to_table(cell, "left", m.spec.hit)
            v = np.asarray(m.spec.hit_velocity[:2]) @ rot.T
            ax.plot(*h, "o", ms=9, mfc="none", mec="red", mew=2)
            ax.arrow(
                h[0], h[1], 0.05 * v[0], 0.05 * v[1], width=0.002 if zoom else 0.004, color=c, length_includes_head=True
            )
        rest = to_table(cell, "left", ex.spec.rest)
        ax.plot(*rest, "o", ms=12, mfc="gold", mec="k", label="rest", zorder=5)
        for q, shade in ((ex.dense.q[0], "0.6"), (ex.dense.q[ex.dense.index_of(ex.t_hit)], "0.2")):
            pts = to_table(cell, "left", arm_points(cell, q))
            ax.plot(pts[:, 0], pts[:, 1], "-o", color=shade, lw=3, ms=4, alpha=0.5 if zoom else 1.0)
        ax.set_aspect("equal")
        ax.set_xlabel("table x [m] (towards the net)")
        ax.set_ylabel("table y [m] (up the slope)")
        if zoom:
            ax.set_xlim(-0.80, -0.25)
            ax.set_ylim(0.22, 0.68)
            ax.set_title("paths of the paddle centre (arrows: 0.05 s of hit velocity)")
            ax.legend(fontsize=7, loc="lower right", framealpha=0.9)
        else:
            ax.set_xlim(-1.25, 0.1)
            ax.set_ylim(-0.05, 1.65)
            ax.set_title("left half of the table, arm at rest / at the example's hit")
    fig.suptitle("Fig. 7: original motions of the motion database (hit points: red circles)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def fig13(db, cell, path):
    m = db["paper_example"]
    d, grid = m.dense, m.grid
    fig, axes = plt.subplots(2, 1, figsize=(8.5, 7.5), sharex=True)
    ax = axes[0]
    labels = ("x [m]", "y [m]", "φ [rad]")
    for i, (lab, c) in enumerate(zip(labels, ("tab:red", "tab:green", "tab:blue"))):
        ax.plot(d.t, d.x[:, i], color=c, label=lab)
        lo, hi = m.bounds.x.lo[:, i], m.bounds.x.hi[:, i]
        ax.fill_between(np.repeat(grid, 2)[1:-1], np.repeat(lo, 2), np.repeat(hi, 2), color=c, alpha=0.2, lw=0)
    ax.set_ylabel("task state")
    ax.set_title("Fig. 13a: optimal end-effector trajectory (shaded: eq. 19 bounds per interval)")
    ax = axes[1]
    for i, c in enumerate(("tab:red", "tab:green", "tab:blue")):
        ax.plot(d.t, d.tau[:, i], color=c, label=f"τ{i + 1}")
        ax.plot(m.knots.t, m.knots.tau[:, i], ".", color=c, ms=4)
    tn = cell.tau_nom
    ax.axhline(tn, color="k", lw=0.8)
    ax.axhline(-tn, color="k", lw=0.8, label=f"±τ_nom = {tn} Nm")
    ax.set_ylabel("joint torque [Nm]")
    ax.set_xlabel("t [s]")
    ax.set_title(
        f"Fig. 13b: optimal joint torques (J = {m.stats.cost:.2f} N²m²s, max |τ| = {m.stats.max_abs_tau:.2f} Nm)"
    )
    for ax in axes:
        for t in grid:
            ax.axvline(t, color="k", ls="--", lw=0.5, alpha=0.5)
        ax.axvline(m.t_hit, color="magenta", lw=1.2, label=f"t_h = {m.t_hit} s")
        ax.legend(fontsize=8, loc="best", ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--db", type=Path, default=None, help="database directory (default: the package's)")
    p.add_argument("--out", type=Path, default=HERE / "results")
    a = p.parse_args(argv)
    db = MotionDatabase.load(a.db or default_directory())
    cell = load_cell()
    a.out.mkdir(parents=True, exist_ok=True)
    fig7(db, cell, a.out / "motion_database_fig7.png")
    fig13(db, cell, a.out / "motion_database_fig13.png")
    summary = [
        {"name": m.name, "spec": m.spec.to_dict(), "stats": m.stats.to_dict(), "n_intervals": int(m.grid.size - 1)}
        for m in db
    ]
    (a.out / "motion_database.json").write_text(json.dumps(summary, indent=1) + "\n")
    for m in db:
        s = m.stats
        print(
            f"{m.name:14s} J {s.cost:8.3f} Nm^2 s  max|tau| {s.max_abs_tau:6.2f} Nm  "
            f"{s.iterations:3d} it  {s.solve_time:.2f} s"
        )
    print(
        f"wrote {a.out / 'motion_database_fig7.png'}, {a.out / 'motion_database_fig13.png'}, "
        f"{a.out / 'motion_database.json'}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
