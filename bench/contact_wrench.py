"""The puck's push on the paddle at every hit, measured in MuJoCo, against the planner's
contact model (issue "The certificate covers all the robot does", part 1).

    python bench/contact_wrench.py [--scenarios human rally juggle] [--sim-time 20]
                                   [--bags DIR ...] [--keep DIR]

Runs each scenario in lockstep (``volley demo``, seeded as shipped) recording the sim's
``/sim/<robot>/paddle_wrench`` (``volley_sim.paddle_contact``: MuJoCo's contact forces on the
paddle-puck pairs, base frame, torque about the paddle centre), the hit requests and the joint
states, or reads the given ``--bags``; then per contact (``volley_bringup.contact_wrench``):
peak force, duration, impulse, lever arm |M_z| / |F|, friction ratio and timing against the
requested t_hit. Prints the distribution per scenario (median, p95, max) and how the shipped
contact model (deformation_planner.yaml: contact_force, contact_friction, contact_offset,
contact_before, contact_after) encloses it: samples outside the force box and outside the
window, and the margin left. Writes bench/results/contact_wrench.json and
bench/results/contact_wrench.png (every contact's |F| against time from t_hit, the model's
peak and window drawn in).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from volley_bringup.contact_wrench import PaddleContact, contact_model, model_excess, percentiles, read_contacts
from volley_planner.online.config import OnlineConfig

HERE = Path(__file__).resolve().parent
KEEP_TOPICS = ("/sim/*/paddle_wrench", "/*/hit_request", "/*/*/hit_request", "/*/joint_states")
#: everything else the cell publishes (volley demo records all but these)
EXCLUDE = (
    "/*/reference",
    "/cell/markers",
    "/*/effort_command",
    "/*/tracking_error",
    "/mocap/*",
    "/sim/*/ground_truth",
    "/*/puck_prediction",
    "/*/*/puck_prediction",
    "/*/joint_trajectory",
    "/*/feasibility",
    "/*/trajectory_status",
    "/diagnostics",
    "/rosout",
    "/parameter_events",
    "/clock",
)
STATS = ("peak_force", "duration", "impulse", "lever", "friction", "start_minus_t_hit", "end_minus_t_hit")


def record(scenario: str, sim_time: float, out: Path) -> Path:
    bag = out / scenario
    cmd = ["volley", "demo", "--scenario", scenario, "--sim-time", str(sim_time), "--bag", str(bag), "-x", *EXCLUDE]
    print(f"recording {scenario}, {sim_time:g} s of sim time: {' '.join(cmd)}", flush=True)
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, env=dict(os.environ))
    return bag


def check(contacts: list[PaddleContact], cfg: OnlineConfig) -> dict:
    """Samples of the planned hits (a contact that answers a hit request) outside the model's
    force box and outside its window around t_hit. A contact no request explains (a puck
    landing on a paddle at rest, or on its back) is no hit of the model: counted apart."""
    timed = [c for c in contacts if c.t_hit is not None]
    excess = model_excess(timed, cfg)
    early = [c.t_hit - cfg.contact_before - c.t[0] for c in timed]
    late = [c.t[-1] + 1e-3 - (c.t_hit + cfg.contact_after) for c in timed]
    return {
        "samples": int(excess.size),
        "outside_box": int(np.count_nonzero(excess > 0)),
        "max_excess": float(excess.max()) if excess.size else 0.0,
        "outside_window": int(sum(e > 1e-9 for e in early) + sum(x > 1e-9 for x in late)),
        "window_margin_before_s": float(-max(early)) if early else None,
        "window_margin_after_s": float(-max(late)) if late else None,
        "unplanned": len(contacts) - len(timed),
        "unplanned_peak_force": max(
            (float(np.hypot(*c.force.T).max()) for c in contacts if c.t_hit is None), default=0.0
        ),
    }


def describe(name: str, contacts: list[PaddleContact], cfg: OnlineConfig) -> dict:
    rows = [c.summary() for c in contacts if c.t_hit is not None]
    out = {"planned_hits": len(rows), "check": check(contacts, cfg)}
    print(f"\n{name}: {len(rows)} planned hits (paddle contacts that answer a hit request)")
    print(f"  {'':22s} {'median':>9s} {'p95':>9s} {'max':>9s}")
    for key in STATS:
        q = percentiles(r.get(key) for r in rows)
        out[key] = q
        print(f"  {key:22s} " + " ".join(f"{v:9.4f}" for v in q))
    c = out["check"]
    print(
        f"  shipped model (contact_force {cfg.contact_force:g} N, friction {cfg.contact_friction:g}, offset "
        f"{cfg.contact_offset:g} m, window -{cfg.contact_before * 1e3:g}/+{cfg.contact_after * 1e3:g} ms): "
        f"{c['outside_box']} of {c['samples']} samples outside the box (max excess {c['max_excess']:.3f}), "
        f"{c['outside_window']} contacts outside the window (margin {_ms(c['window_margin_before_s'])} before, "
        f"{_ms(c['window_margin_after_s'])} after); {c['unplanned']} contacts without a request (not hits of the "
        f"model, peak {c['unplanned_peak_force']:.1f} N)"
    )
    return out


def _ms(v) -> str:
    return "n/a" if v is None else f"{v * 1e3:.1f} ms"


def plot(all_contacts: dict[str, list[PaddleContact]], cfg: OnlineConfig, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.5))
    for (name, contacts), color in zip(all_contacts.items(), ("C0", "C1", "C2", "C3")):
        for i, c in enumerate(x for x in contacts if x.t_hit is not None):
            mag = np.hypot(c.force[:, 0], c.force[:, 1])
            ax.step((c.t - c.t_hit) * 1e3, mag, where="post", color=color, alpha=0.5, label=name if i == 0 else None)
    ax.axhline(cfg.contact_force, color="k", ls="--", label="contact_force")
    ax.axvspan(-cfg.contact_before * 1e3, cfg.contact_after * 1e3, color="0.9", zorder=0, label="contact window")
    ax.set(xlabel="time from the requested t_hit (ms)", ylabel="|F| on the paddle (N)", title="paddle contacts")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenarios", nargs="+", default=["human", "rally", "juggle"])
    ap.add_argument("--sim-time", type=float, default=20.0)
    ap.add_argument("--bags", nargs="+", help="read these bags instead of recording")
    ap.add_argument("--keep", help="record into this directory (default: a temporary one)")
    a = ap.parse_args()
    cfg = contact_model()
    with tempfile.TemporaryDirectory(prefix="contact_wrench_") as tmp:
        out = Path(a.keep or tmp)
        bags = [Path(b) for b in a.bags] if a.bags else [record(s, a.sim_time, out) for s in a.scenarios]
        contacts = {b.name: read_contacts(b) for b in bags}
    res = {name: describe(name, cs, cfg) for name, cs in contacts.items()}
    everything = [c for cs in contacts.values() for c in cs]
    res["all"] = describe("all", everything, cfg)
    (HERE / "results").mkdir(exist_ok=True)
    (HERE / "results/contact_wrench.json").write_text(json.dumps(res, indent=1))
    plot(contacts, cfg, HERE / "results/contact_wrench.png")
    print("\nwrote bench/results/contact_wrench.json, bench/results/contact_wrench.png")
    return 0 if res["all"]["check"]["outside_box"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
