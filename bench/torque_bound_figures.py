"""The paper's Figs. 14-16 for the cell's arm: torque bounds per interval of the superimposed
grid for the three methods, without and with disturbance, and with a short contact at the hit.

    python bench/torque_bound_figures.py [--out bench/results]

Writes (PNG, matplotlib Agg):
  torque_bounds_fig14_inf_norm.png   inf-norm bounds, per joint and for all joints at once
                                     (magenta), |tau_dist| = 0 and <= 0.01 Nm   (Fig. 14a, b)
  torque_bounds_fig15_analytic.png   analytic bounds, |tau_dist| <= 0.01 Nm and a larger
                                     disturbance (Fig. 15a, b; the paper's 1.3 Nm cannot be
                                     certified for this arm's light third link, see the title)
  torque_bounds_fig16_mixed.png      mixed bounds, 0, <= 0.01 Nm, and a 10 ms contact at the
                                     hit with mean torque 2 Nm fed forward and +-0.065 Nm
                                     deviation (Fig. 16a, b, c)
Each panel shows the nominal torque of the motion (thin lines), tau_nom (dashed) and the grids
(original: dashed, deformation: dotted).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
try:
    import volley_planner  # noqa: F401
except ImportError:
    for pkg in ("volley_description", "volley_planner"):
        sys.path.insert(0, str(HERE.parent / "ros_ws" / "src" / pkg))

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from volley_description import load_cell  # noqa: E402
from volley_planner.bounds.arm_dynamics import ArmDynamics  # noqa: E402
from volley_planner.bounds.bounds_validation import paper_like_motion, sample_true_motion  # noqa: E402
from volley_planner.bounds.kinematic_bounds import OriginalBounds, kinematic_bounds  # noqa: E402
from volley_planner.bounds.torque_bounds import (
    ContactDisturbance,
    Disturbance,
    PDGains,  # noqa: E402
    torque_bounds_analytic,
    torque_bounds_inf_norm,
    torque_bounds_mixed,
)

COLORS = ("tab:red", "tab:green", "tab:blue")


def _steps(times, values):
    return np.repeat(times, 2)[1:-1], np.repeat(values, 2)


def _decorate(ax, motion, true, tau_nom, title):
    for t in motion.original.breakpoints:
        ax.axvline(t, color="k", ls="--", lw=0.3, alpha=0.4)
    for t in motion.deformation_grid:
        ax.axvline(t, color="0.5", ls=":", lw=0.3, alpha=0.6)
    for i in range(3):
        ax.plot(true.t, true.tau[:, i], color=COLORS[i], lw=0.8, alpha=0.6)
    ax.axhline(tau_nom, color="k", ls="--", lw=0.8)
    ax.axhline(-tau_nom, color="k", ls="--", lw=0.8)
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("torque [Nm]")


def _band(ax, tb, label_prefix=""):
    for i in range(3):
        x, lo = _steps(tb.grid_times, tb.tau.lo[:, i])
        _, hi = _steps(tb.grid_times, tb.tau.hi[:, i])
        ax.fill_between(x, lo, hi, color=COLORS[i], alpha=0.25, lw=0)
        ax.plot(x, hi, color=COLORS[i], lw=1.2, label=f"{label_prefix}joint {i + 1}")
        ax.plot(x, lo, color=COLORS[i], lw=1.2)


def largest_certified(fn, kin, dyn, gains, hi=5.0, iters=14) -> float:
    """Largest |tau_dist| (same on all joints) for which ``fn`` certifies the error bounds."""
    lo = 0.0
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        if fn(kin, dyn, gains, Disturbance(tau_dist=mid)).certified:
            lo = mid
        else:
            hi = mid
    return lo


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(HERE / "results"))
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    cell = load_cell()
    arm, dyn, gains = cell.kinematics(), ArmDynamics.from_cell(cell), PDGains()
    tau_nom = cell.tau_nom
    motion = paper_like_motion()
    kin = kinematic_bounds(
        arm, OriginalBounds.precompute(motion.original, 2), motion.spline, extra_grids=[motion.deformation_grid]
    )
    true = sample_true_motion(arm, dyn, motion.deformed, np.linspace(0, motion.t_final, 2001))
    k = kin.grid.n_intervals

    # Fig. 14: inf-norm, upper bounds
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2), sharey=True)
    for ax, d in zip(axes, (0.0, 0.01)):
        tb = torque_bounds_inf_norm(kin, dyn, gains, Disturbance(tau_dist=d))
        for i in range(3):
            ax.plot(*_steps(tb.grid_times, tb.tau.hi[:, i]), color=COLORS[i], lw=1.2, label=f"joint {i + 1}")
        ax.plot(*_steps(tb.grid_times, tb.tau_norm), color="m", lw=1.4, label="all joints (matrix norm)")
        _decorate(ax, motion, true, tau_nom, f"inf-norm bounds, |tau_dist| <= {d} Nm ({k} intervals)")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "torque_bounds_fig14_inf_norm.png", dpi=130)
    plt.close(fig)

    # Fig. 15: analytic, two disturbance levels
    d_max = largest_certified(torque_bounds_analytic, kin, dyn, gains)
    big = round(0.8 * d_max, 2) if d_max > 0.02 else 0.01
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2), sharey=True)
    for ax, d in zip(axes, (0.01, big)):
        tb = torque_bounds_analytic(kin, dyn, gains, Disturbance(tau_dist=d))
        _band(ax, tb)
        _decorate(
            ax, motion, true, tau_nom, f"analytic bounds, |tau_dist,i| <= {d} Nm (certifiable up to {d_max:.3f} Nm)"
        )
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "torque_bounds_fig15_analytic.png", dpi=130)
    plt.close(fig)

    # Fig. 16: mixed, no / small disturbance / contact at the hit
    th = motion.t_hit
    contact = ContactDisturbance(th - 0.005, th + 0.005, [2.0, 2.0, 2.0], [0.065] * 3)
    cases = (
        (Disturbance(), "mixed bounds, tau_dist = 0"),
        (Disturbance(tau_dist=0.01), "mixed bounds, |tau_dist,i| <= 0.01 Nm"),
        (Disturbance(contact=contact), "mixed, contact at t_h: tau_ext,av = 2 Nm, +-0.065 Nm"),
    )
    fig, axes = plt.subplots(1, 3, figsize=(17, 4.2), sharey=True)
    for ax, (dist, title) in zip(axes, cases):
        tb = torque_bounds_mixed(kin, dyn, gains, dist)
        _band(ax, tb)
        if not tb.certified:
            title += " (not certified)"
        _decorate(ax, motion, true, tau_nom, title)
        if dist.contact is not None:
            ax.axvspan(dist.contact.t_start, dist.contact.t_end, color="orange", alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "torque_bounds_fig16_mixed.png", dpi=130)
    plt.close(fig)
    print(f"analytic bounds certifiable up to |tau_dist| = {d_max:.3f} Nm on all joints")
    for name in ("fig14_inf_norm", "fig15_analytic", "fig16_mixed"):
        print(f"wrote {out / f'torque_bounds_{name}.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
