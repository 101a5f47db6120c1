"""``volley report BAG [--out DIR]``: PNG figures and an HTML page of a recorded run (issue #7).

    volley report run1                 # -> run1/report/index.html + *.png
    volley report run1 --out /tmp/r1   # anywhere else

Figures (the data come from ``report_data``, which documents the rules and the topics each
figure needs; every function here returns the series it plots):

- ``hits_<robot>_<plan>.png``: the task-space path (x, y, φ in the robot's base frame) of each
  executed plan: the database's original motion re-timed onto the plan's boundary times vs
  the deformed one (FK of the published joint_trajectory) and the executed one (FK of the
  joint states), with the requested hit (paper Fig. 8); at most ``--max-hits`` of them;
- ``torques_<robot>.png``: the commanded torques (effort_command) against the certified
  enclosure [lo, hi] per interval of the plan in force (Figs. 14-16), violations counted;
- ``tracking_<robot>.png``: e and ė (tracking_error) against the certified ±bounds (eq. 30);
- ``puck.png``: the actual path of every puck in the bag (``/sim/<puck>/ground_truth``; with
  several pucks each in its own colour, the MuJoCo model's, and named in the legend), the
  predicted paths (``puck_prediction``, ``<puck>/puck_prediction``: robot colour, a line style
  per puck) and their error, the requested vs the actual hit points (each hit on the puck it
  belongs to, named in its label when there are several);
- ``compute.png``: planner compute times, histogram and box plot per robot and verdict (Fig. 17);
- ``timeline.png``: throws and placements of every puck, hit requests, plans (execute spans,
  stops), and the referee's hits, returns, faults and rally ends (with several pucks the
  throws and the events of the pucks after the first are named by puck).

Missing topics: every figure whose topics are in the bag is made; the page and stderr name
the figures that are not and the topics they lack, and the command then exits with code 1
(no traceback). A bag from which no figure at all can be made is an error before anything is
written. Progress goes to stderr (``--quiet`` turns it off).
"""

from __future__ import annotations

import argparse
import html
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import report_data as rd
from .report_data import ReportError
from .subcommand import add_subcommand, run_standalone

ROBOT_COLORS = {"left": "#d9592f", "right": "#3373d9"}
JOINT_COLORS = ("#1f77b4", "#2ca02c", "#9467bd")
#: the first puck's colour in the puck figure (its line in the timeline: "0.2"); the pucks
#: after it have the colours the cell's MuJoCo model (and so ``volley render``) gives them
FIRST_PUCK_COLOR = "0.35"
#: prediction line style per puck (in the order of the bag's pucks)
PUCK_STYLES = ("--", "-.", ":", (0, (6, 2, 1, 2, 1, 2)))
#: the files a report writes (a re-run into the same folder removes only these)
FIGURE_FILES = ("hits_*_*.png", "torques_*.png", "tracking_*.png", "puck.png", "compute.png", "timeline.png")
TITLES = {
    "hits": "Task-space path of each hit: original vs deformed (Fig. 8)",
    "torques": "Commanded torques vs certified bounds per interval (Figs. 14-16)",
    "tracking": "Tracking errors vs certified bounds",
    "puck": "Predicted vs actual puck path and hit points",
    "compute": "Planner compute times (Fig. 17)",
    "timeline": "Rally timeline",
}


#: ``volley report --help``
HELP = "PNG figures + HTML page of a recorded bag"
DESCRIPTION = (
    "Read a rosbag2 bag of the cell and write figures (hits original vs deformed, torques and "
    "tracking errors vs their certified bounds, puck prediction, planner compute times, rally "
    "timeline) and an index.html that shows them. Exit code 1 if some figure's topics are "
    "missing (the others are still made)."
)


@dataclass
class FigureResult:
    name: str
    data: object = None
    images: list = field(default_factory=list)
    notes: list = field(default_factory=list)
    drawn: dict = field(default_factory=dict)  # what a figure drew (puck: "paths", "hit_labels", "legend")


@dataclass
class ReportResult:
    out: Path
    bag: rd.BagData
    figures: dict  # name -> FigureResult (made figures only)
    missing: dict  # name -> [topics it lacks]
    images: list  # PNG file names, in page order
    read_seconds: float = 0.0
    plot_seconds: float = 0.0
    wall: float = 0.0


def default_out(bag) -> Path:
    """``<bag>/report`` (the bag's folder keeps its report; rosbag2 ignores extra folders)."""
    return Path(bag) / "report"


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def puck_colors(names, first=FIRST_PUCK_COLOR) -> dict:
    """Puck name -> colour: ``first`` for the first puck, the MJCF's ``puck_rgba`` for the others."""
    from volley_description.mjcf import puck_rgba

    return {n: first if i == 0 else tuple(puck_rgba(i)[:3]) for i, n in enumerate(names)}


def _save(fig, out: Path, name: str, images: list) -> None:
    fig.savefig(out / name, dpi=100)
    _plt().close(fig)
    images.append(name)


def _save_titled(fig, title: str, out: Path, name: str, images: list) -> None:
    fig.suptitle(title)
    fig.tight_layout()
    _save(fig, out, name, images)


# ------------------------------------------------------------------------------ figures
def plot_hits(data: rd.BagData, robots: list, out: Path, max_hits: int = 12) -> FigureResult:
    from volley_description import load_cell
    from volley_planner.database.motion_database import MotionDatabase

    plt = _plt()
    res = FigureResult("hits", data=[])
    db = MotionDatabase.load()
    kin = load_cell().kinematics()
    for r in robots:
        res.data.extend(rd.hits_data(data, r, db, kin))
    for h in res.data[:max_hits]:
        fig = plt.figure(figsize=(12, 5.5))
        gs = fig.add_gridspec(3, 2, width_ratios=(1.1, 1.0))
        ax = fig.add_subplot(gs[:, 0])
        if "original" in h:
            ax.plot(h["original"]["x"][:, 0], h["original"]["x"][:, 1], "--", color="0.45", label="original (database)")
        ax.plot(
            h["deformed"]["x"][:, 0],
            h["deformed"]["x"][:, 1],
            "-",
            color=ROBOT_COLORS[h["robot"]],
            lw=2,
            label="deformed (joint_trajectory)",
        )
        if "actual" in h and len(h["actual"]["t"]):
            ax.plot(h["actual"]["x"][:, 0], h["actual"]["x"][:, 1], ":", color="k", label="executed (joint_states)")
        ax.plot(*h["requested"][:2], "*", ms=14, color="gold", mec="k", label="requested hit")
        ax.plot(*h["deformed"]["x"][0, :2], "o", color=ROBOT_COLORS[h["robot"]], label="plan start")
        ax.set_xlabel(f"x in {h['robot']}_base (m)")
        ax.set_ylabel(f"y in {h['robot']}_base (m)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="best")
        sup = " (superseded before its hit)" if h["superseded"] else ""
        ax.set_title(f"{h['robot']} plan {h['plan_id']}: {h['motion_id']}{sup}")
        for k, lab in enumerate(("x (m)", "y (m)", "φ (rad)")):
            a = fig.add_subplot(gs[k, 1])
            if "original" in h:
                a.plot(h["original"]["t"], h["original"]["x"][:, k], "--", color="0.45")
            a.plot(h["deformed"]["t"], h["deformed"]["x"][:, k], "-", color=ROBOT_COLORS[h["robot"]], lw=2)
            if "actual" in h and len(h["actual"]["t"]):
                a.plot(h["actual"]["t"], h["actual"]["x"][:, k], ":", color="k")
            a.plot(h["t_hit"], h["requested"][k], "*", ms=10, color="gold", mec="k")
            for tt in (h["motion_start"], h["t_start"], h["t_hit"], h["t_final"]):
                a.axvline(tt, color="0.8", lw=0.8)
            a.set_ylabel(lab)
            a.grid(alpha=0.3)
            if k == 2:
                a.set_xlabel("sim time (s)")
        fig.tight_layout()
        _save(fig, out, f"hits_{h['robot']}_{h['plan_id']}.png", res.images)
    if len(res.data) > max_hits:
        res.notes.append(f"{len(res.data)} executed plans; figures for the first {max_hits} (--max-hits)")
    if not res.data:
        res.notes.append("no executed plan with its joint_trajectory in the bag")
    return res


def _step_band(ax, edges, lo, hi, color, label=None):
    """lo/hi per interval as a shaded step band."""
    x = np.repeat(edges, 2)[1:-1]
    ax.fill_between(x, np.repeat(lo, 2), np.repeat(hi, 2), color=color, alpha=0.18, lw=0, label=label)
    ax.plot(x, np.repeat(lo, 2), color=color, lw=0.6, alpha=0.7)
    ax.plot(x, np.repeat(hi, 2), color=color, lw=0.6, alpha=0.7)


def _plan_bands(ax, plans: list, band, label: str) -> None:
    """Each plan's certified band per interval: ``band(plan)`` is (lo, hi) per interval, or None
    where the plan has no such bound; the first plan's band carries ``label``."""
    for k, p in enumerate(plans):
        lo_hi = band(p)
        if lo_hi is not None:
            _step_band(ax, p["edges"], *lo_hi, "tab:green", label if k == 0 else None)


def plot_torques(data: rd.BagData, robots: list, out: Path, tau_nom: float) -> FigureResult:
    res = FigureResult("torques", data={r: rd.torque_data(data, r) for r in robots})
    for r, d in res.data.items():
        fig, axes = _plt().subplots(3, 1, figsize=(12, 8), sharex=True)
        for j, ax in enumerate(axes):
            _plan_bands(ax, d["plans"], lambda p: (p["lo"][:, j], p["hi"][:, j]), "certified [τ] per interval")
            ax.plot(d["t"], d["tau"][:, j], color=JOINT_COLORS[j], lw=0.9, label="effort_command")
            bad = (d["tau"][:, j] < d["lo"][:, j] - 1e-9) | (d["tau"][:, j] > d["hi"][:, j] + 1e-9)
            if bad.any():
                ax.plot(d["t"][bad], d["tau"][bad, j], "x", color="red", ms=4, label="outside its bound")
            ax.axhline(tau_nom, color="k", ls="--", lw=0.7)
            ax.axhline(-tau_nom, color="k", ls="--", lw=0.7, label="±τ_nom")
            ax.set_ylabel(f"{d['labels'][j]} (Nm)")
            ax.set_title(
                f"violations {d['violations'][j]} of {d['checked']} checked, max excess {d['max_excess'][j]:.3g} Nm",
                fontsize=9,
                loc="right",
            )
            ax.grid(alpha=0.3)
            if j == 0:
                ax.legend(fontsize=8, loc="upper left", ncol=4)
        axes[-1].set_xlabel("sim time (s)")
        title = f"{r}: commanded torque vs the certified enclosure of the plan in force"
        _save_titled(fig, title, out, f"torques_{r}.png", res.images)
    return res


def plot_tracking(data: rd.BagData, robots: list, out: Path) -> FigureResult:
    res = FigureResult("tracking", data={r: rd.tracking_data(data, r) for r in robots})
    for r, d in res.data.items():
        fig, axes = _plt().subplots(3, 2, figsize=(13, 8), sharex=True)
        for j in range(3):
            for c, (key, unit, vkey) in enumerate((("e", "rad", "violations_e"), ("ed", "rad/s", "violations_ed"))):
                ax = axes[j, c]
                bound = lambda p: (-p[key][:, j], p[key][:, j]) if key in p else None  # noqa: E731
                _plan_bands(ax, d["plans"], bound, "certified bound")
                ax.plot(d["t"], d[key][:, j], color=JOINT_COLORS[j], lw=0.9, label=f"{key} (tracking_error)")
                ax.set_ylabel(f"{'e' if c == 0 else 'ė'}{j + 1} ({unit})")
                ax.set_title(f"outside {d[vkey][j]} of {d['checked']}", fontsize=9, loc="right")
                ax.grid(alpha=0.3)
                if j == 0:
                    ax.legend(fontsize=8, loc="upper left")
        for ax in axes[-1]:
            ax.set_xlabel("sim time (s)")
        title = f"{r}: tracking error e = q - q_d and ė vs the certified bounds per interval"
        _save_titled(fig, title, out, f"tracking_{r}.png", res.images)
    return res


def plot_puck(data: rd.BagData, robots: list, out: Path) -> FigureResult:
    from volley_description import load_cell

    plt = _plt()
    cell = load_cell()
    d = rd.puck_data(data, robots, cell)
    res = FigureResult("puck", data=d, drawn={"paths": {}, "hit_labels": []})
    names = list(d["pucks"])
    several = len(names) > 1
    colors = puck_colors(names)
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(14, 5.5), gridspec_kw={"width_ratios": (1.6, 1.0)})
    t = cell.params["table"]
    w, length, net = float(t["width"]), float(t["length"]), float(t["net_height"])
    ax.plot([-w / 2, w / 2, w / 2, -w / 2, -w / 2], [0, 0, length, length, 0], color="0.3", lw=1.5)
    ax.plot([0, 0], [0, net], color="0.1", lw=3, label="net")
    for n, path in d["pucks"].items():
        xy = path["xy"].copy()
        if len(xy) > 1:  # no line across a teleport (throw, reset)
            jump = np.flatnonzero(np.linalg.norm(np.diff(xy, axis=0), axis=1) > 0.05) + 1
            xy = np.insert(xy, jump, np.nan, axis=0)
        label = f"{n} actual (ground truth)" if several else "actual (ground truth)"
        (line,) = ax.plot(xy[:, 0], xy[:, 1], color=colors[n], lw=1, label=label)
        res.drawn["paths"][n] = np.asarray(line.get_xydata())  # (N + breaks, 2), NaN at the breaks
    _draw_predictions(ax, ax2, d["predictions"], names)
    res.drawn["hit_labels"] = _draw_hits(ax, d["hits"], colors, several)
    ax.set_aspect("equal")
    ax.set_xlabel("x, table (m)")
    ax.set_ylabel("y, table (m)")
    leg = ax.legend(fontsize=8, loc="upper center", ncol=3)
    res.drawn["legend"] = [tx.get_text() for tx in leg.get_texts()]
    ax.grid(alpha=0.3)
    ax2.set_xlabel("prediction lead (s after the prediction's stamp)")
    ax2.set_ylabel("|predicted - actual| (mm)")
    per_puck = ", ".join(f"{n} {sum(p['puck'] == n for p in d['predictions'])}" for n in names)
    ax2.set_title(
        f"{len(d['predictions'])} predictions" + (f" ({per_puck}; line style per puck)" if several else ""), fontsize=9
    )
    ax2.grid(alpha=0.3)
    fig.tight_layout()
    _save(fig, out, "puck.png", res.images)
    if not d["predictions"]:
        res.notes.append("no puck_prediction messages")
    return res


def _draw_predictions(ax, ax2, predictions: list, names: list) -> None:
    """Each predicted path (robot colour, a line style per puck) and its error over its lead."""
    several = len(names) > 1
    style = {n: PUCK_STYLES[i % len(PUCK_STYLES)] for i, n in enumerate(names)}
    labelled = set()
    for p in predictions:
        label = None
        if p["puck"] not in labelled:
            labelled.add(p["puck"])
            topic = rd.prediction_topic("<r>", p["puck"]).removeprefix("/<r>/")
            label = f"{p['puck']} predicted ({topic})" if several else "predicted (puck_prediction)"
        color = ROBOT_COLORS[p["robot"]]
        ax.plot(p["xy"][:, 0], p["xy"][:, 1], linestyle=style[p["puck"]], color=color, lw=1.6, alpha=0.8, label=label)
        if len(p["t"]):
            lead_style = style[p["puck"]] if several else "-"
            ax2.plot(p["t"] - p["stamp"], p["error_mm"], linestyle=lead_style, color=color, lw=0.8, alpha=0.6)


def _draw_hits(ax, hits: list, colors: dict, several: bool) -> list:
    """Requested and actual hit points, the actual ones labelled; returns the labels."""
    labels = []
    for k, h in enumerate(hits):
        ax.plot(*h["requested_puck_xy"], "*", ms=14, color="gold", mec="k", label="requested hit" if k == 0 else None)
        if "actual_puck_xy" not in h:
            continue
        label = "actual hit (closest approach)" if k == 0 else None
        ax.plot(*h["actual_puck_xy"], "o", ms=8, mfc="none", mec="red", mew=2, label=label)
        text = (f"{h['puck']}: " if several else "") + (
            f"{h['robot']} {h['plan_id']}: {h['distance_mm']:.0f} mm, {(h['actual_t'] - h['t_hit']) * 1e3:+.0f} ms"
        )
        color = colors[h["puck"]] if several else "k"
        ax.annotate(text, h["actual_puck_xy"], fontsize=8, xytext=(6, 6), textcoords="offset points", color=color)
        labels.append(text)
    return labels


def plot_compute(data: rd.BagData, robots: list, out: Path) -> FigureResult:
    plt = _plt()
    res = FigureResult("compute", data={r: rd.compute_data(data, r) for r in robots})
    series = [
        (f"{r} {v}", np.asarray(ms, float), ROBOT_COLORS[r])
        for r, dd in res.data.items()
        for v, ms in sorted(dd.items())
        if len(ms)
    ]
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(12, 4.5))
    if series:
        allv = np.concatenate([s for _, s, _ in series])
        bins = np.linspace(0, max(allv.max(), 1e-3) * 1.05, 30)
        for lab, s, c in series:
            ax.hist(
                s,
                bins=bins,
                alpha=0.5,
                color=c,
                hatch="//" if "stop" in lab else None,
                label=f"{lab} (n={len(s)}, median {np.median(s):.2f} ms)",
            )
        ax2.boxplot([s for _, s, _ in series], tick_labels=[lab for lab, _, _ in series], orientation="vertical")
        ax.legend(fontsize=8)
    else:
        res.notes.append("no feasibility records with a compute time")
    ax.set_xlabel("compute time (ms, wall clock)")
    ax.set_ylabel("plans")
    ax2.set_ylabel("compute time (ms)")
    for a in (ax, ax2):
        a.grid(alpha=0.3)
    _save_titled(fig, "deformation planner: receipt of the request to the verdict", out, "compute.png", res.images)
    return res


def plot_timeline(data: rd.BagData, out: Path) -> FigureResult:
    plt = _plt()
    d = rd.timeline_data(data)
    res = FigureResult("timeline", data=d)
    lanes = [ln for ln in rd.LANES if ln == "plans" or any(e["lane"] == ln for e in d["events"])]
    y = {ln: i for i, ln in enumerate(reversed(lanes))}
    fig, ax = plt.subplots(figsize=(13, 1.0 + 0.55 * len(lanes)))
    for p in d["plans"]:
        c = ROBOT_COLORS.get(p["robot"], "0.5")
        ax.barh(y["plans"], p["t_final"] - p["t_start"], left=p["t_start"], height=0.5, color=c, alpha=0.5)
        ax.plot(p["t_hit"], y["plans"], "|", color="k", ms=12)
    for s in d["stops"]:
        ax.plot(s["t"], y["plans"], "x", color="red", ms=8)
    _draw_events(ax, d["events"], y, data.puck_names)
    ax.set_yticks(list(y.values()), list(y.keys()))
    t0, t1 = rd.sim_span(data)
    if math.isfinite(t0):
        ax.set_xlim(t0, t1)
    ax.set_xlabel("sim time (s)")
    ax.grid(axis="x", alpha=0.3)
    several = len(data.puck_names) > 1
    ax.set_title(
        "plans: bars = execute (| the hit), x = stop; colours: left orange, right blue"
        + ("; throws and the events of the pucks after the first named (edge: the puck's colour)" if several else ""),
        fontsize=9,
    )
    fig.tight_layout()
    _save(fig, out, "timeline.png", res.images)
    if d["counters_not_drawn"]:
        res.notes.append(
            "referee counters that rose but are not timeline events: " + ", ".join(d["counters_not_drawn"])
        )
    return res


def _draw_events(ax, events: list, y: dict, names: list) -> None:
    """The timeline's events on their lanes: robot colours; throws, and with several pucks the
    events of the pucks after the first, marked with the puck's colour and named."""
    markers = {"throws": "v", "requests": ".", "hits": "o", "returns": "^", "faults": "X", "rally ends": "s"}
    several = len(names) > 1
    pcolor = puck_colors(names, first="0.2")
    for e in events:
        if e["lane"] == "throws":  # a throw has no robot: the puck's colour, named with several
            c = pcolor.get(e["puck"], "0.2")
        else:
            c = ROBOT_COLORS.get(e["who"], "0.2")
        other = several and e["puck"] not in ("", names[0])
        edge = {"mec": pcolor[e["puck"]], "mew": 1.5} if other and e["lane"] != "throws" else {}
        ax.plot(e["t"], y[e["lane"]], markers.get(e["lane"], "d"), color=c, ms=7, **edge)
        at = (e["t"], y[e["lane"]])
        if e["lane"] in ("faults", "rally ends"):
            ax.annotate(e["detail"], at, fontsize=7, rotation=20, xytext=(3, 5), textcoords="offset points")
        elif several and (e["lane"] == "throws" or other):
            ax.annotate(e["puck"], at, fontsize=7, xytext=(3, 5), textcoords="offset points", color=pcolor[e["puck"]])


# ------------------------------------------------------------------------------ the report
def _fmt_missing(name: str, topics: list) -> str:
    return f"{name} (needs {', '.join(topics)})"


def make_report(
    bag, out=None, *, robots=None, progress: bool = True, max_hits: int = 12, stream=sys.stderr
) -> ReportResult:
    """Read ``bag``, write every figure it has the topics for and ``index.html`` into ``out``
    (default :func:`default_out`). Raises ReportError if no figure can be made."""
    t_begin = time.perf_counter()

    def say(text):
        if progress:
            print(f"volley report: {text}", file=stream, flush=True)

    def reading(done, total):
        if progress:
            pct = 100.0 * done / total if total else 100.0
            print(f"volley report: reading {done}/{total} messages ({pct:.0f} %)", file=stream, flush=True)

    data = rd.read_bag(bag, robots=robots, progress=reading)
    missing = {name: m for name in rd.FIGURES if (m := data.missing_for(name)) is not None}
    if len(missing) == len(rd.FIGURES):
        have = ", ".join(f"{t} ({n})" for t, (_, n) in sorted(data.topics.items())) or "none"
        raise ReportError(
            f"bag {data.path}: no figure can be made; missing topics: "
            + "; ".join(_fmt_missing(k, v) for k, v in missing.items())
            + f". Topics in the bag (messages): {have}"
        )
    out = default_out(bag) if out is None else Path(out)
    out.mkdir(parents=True, exist_ok=True)
    for pattern in FIGURE_FILES:  # a re-run must not leave figures of an older run (only ours)
        for old in out.glob(pattern):
            old.unlink()
    from volley_description import load_cell

    tau_nom = float(load_cell().tau_nom)
    figures: dict = {}
    t_plot = time.perf_counter()
    for name in rd.FIGURES:
        if name in missing:
            continue
        ok, lacking, _ = data.figure_topics(name)
        say(f"figure {name} ...")
        if name == "hits":
            f = plot_hits(data, ok, out, max_hits)
        elif name == "torques":
            f = plot_torques(data, ok, out, tau_nom)
        elif name == "tracking":
            f = plot_tracking(data, ok, out)
        elif name == "puck":
            f = plot_puck(data, ok, out)
        elif name == "compute":
            f = plot_compute(data, ok, out)
        else:
            f = plot_timeline(data, out)
        f.notes += [f"{r}: not shown, the bag has no {', '.join(m)}" for r, m in lacking.items()]
        figures[name] = f
    images = [i for f in figures.values() for i in f.images]
    res = ReportResult(out, data, figures, missing, images, data.read_seconds, time.perf_counter() - t_plot)
    (out / "index.html").write_text(render_html(res), encoding="utf-8")
    res.wall = time.perf_counter() - t_begin
    return res


def render_html(res: ReportResult) -> str:
    d = res.bag
    t0, t1 = rd.sim_span(d)
    esc = html.escape
    rows = "".join(
        f"<tr><td>{esc(t)}</td><td>{esc(mt)}</td><td>{n}</td></tr>" for t, (mt, n) in sorted(d.topics.items())
    )
    parts = [
        "<!DOCTYPE html>",
        "<html><head><meta charset='utf-8'>",
        f"<title>volley report: {esc(d.path.name)}</title>",
        "<style>body{font-family:sans-serif;max-width:1400px;margin:auto}img{max-width:100%;border:1px solid #ccc}"
        "td{padding:0 8px}.missing{color:#a00}.note{color:#555}</style></head><body>",
        f"<h1>volley report: {esc(str(d.path))}</h1>",
        f"<p>Robots: {esc(', '.join(d.robots) or 'none')}. Sim time {t0:.3f}-{t1:.3f} s. "
        f"{d.messages} messages read in {res.read_seconds:.1f} s.</p>",
    ]
    if res.missing:
        parts.append("<h2 class='missing'>Figures not made</h2><ul class='missing'>")
        parts += [f"<li>{esc(TITLES[k])}: missing {esc(', '.join(v))}</li>" for k, v in res.missing.items()]
        parts.append("</ul>")
    for name, f in res.figures.items():
        parts.append(f"<h2 id='{name}'>{esc(TITLES[name])}</h2>")
        parts += [f"<p class='note'>{esc(n)}</p>" for n in f.notes]
        parts += [f'<p><img src="{esc(img)}" alt="{esc(img)}"></p>' for img in f.images]
    if d.skipped or d.wrong_type:
        parts.append("<h2>Messages not used</h2><ul>")
        parts += [f"<li>{esc(k)}: {n}</li>" for k, n in sorted(d.skipped.items())]
        parts += [f"<li>{esc(t)}: type {esc(mt)} is not the expected one</li>" for t, mt in d.wrong_type.items()]
        parts.append("</ul>")
    parts.append(f"<h2>Topics</h2><table><tr><th>topic</th><th>type</th><th>messages</th></tr>{rows}</table>")
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"


# ------------------------------------------------------------------------------ command line
def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("bag", help="rosbag2 bag directory (metadata.yaml + MCAP), e.g. from volley bag record")
    p.add_argument("--out", default=None, metavar="DIR", help="output folder (default: BAG/report)")
    p.add_argument(
        "--robots",
        nargs="+",
        default=None,
        choices=rd.ROBOTS,
        help="robots to report on (default: every robot with topics in the bag)",
    )
    p.add_argument("--max-hits", type=int, default=12, metavar="N", help="Fig. 8 figures for at most N plans (12)")
    p.add_argument("--quiet", action="store_true", help="no progress output")


def cmd_report(args: argparse.Namespace) -> int:
    res = make_report(args.bag, args.out, robots=args.robots, progress=not args.quiet, max_hits=args.max_hits)
    print(
        f"wrote {len(res.images)} figures and {res.out / 'index.html'} in {res.wall:.1f} s "
        f"(reading {res.read_seconds:.1f} s, figures {res.plot_seconds:.1f} s)"
    )
    if res.missing:
        print(
            "volley report: figures not made, topics missing from the bag: "
            + "; ".join(_fmt_missing(k, v) for k, v in res.missing.items()),
            file=sys.stderr,
        )
        return 1
    for name, f in res.figures.items():
        for n in f.notes:
            print(f"volley report: note ({name}): {n}", file=sys.stderr)
    return 0


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``report`` subcommand to the ``volley`` command's subparsers."""
    return add_subcommand(subparsers, "report", add_arguments, cmd_report, help=HELP, description=DESCRIPTION)


def main(argv: list[str] | None = None) -> int:
    # ReportError, unusable bags and output folders: one line, exit 1
    return run_standalone("report", register, argv, errors=(ValueError, OSError))


if __name__ == "__main__":
    raise SystemExit(main())
