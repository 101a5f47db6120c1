"""Measure and calibrate the puck's coefficients of restitution in MuJoCo.

MuJoCo has no restitution parameter. A contact behaves like a spring-damper on the
penetration, set by solref = (timeconst, dampratio) and solimp: with the impedance d
constant (solimp dmin = dmax) the normal motion is a linear oscillator of damping ratio
``dampratio`` and frequency ~1/(timeconst * dampratio), so the ratio of separation to
approach speed (the restitution e) depends on dampratio alone and not on the impact speed.
Discretisation (1 ms steps) shifts the relation, so instead of using the continuous-time
formula we *measure* e in the compiled cell and bisect dampratio until it matches the
value the planner's impact model uses (cell.yaml ``restitution.board`` / ``.paddle``).

What remains speed dependent is discretisation: the contact switches on at whatever
penetration the puck has reached at the first step inside, a fraction of speed * timestep,
and that spring energy comes back out. e therefore scatters with the arrival phase within
a time step, by roughly +-1/(steps in contact); timeconst sets the number of steps (about
pi * timeconst * dampratio / timestep) against the penetration depth. We calibrate the
mean over arrival phases (the expectation for a puck arriving at a random time) and check
the scatter over phases and over 0.5..3 m/s.

    calibrate_restitution                 # measure and print, change nothing
    calibrate_restitution --write         # also store the dampratios in cell.yaml

A measurement shoots the puck at a board or a paddle with gravity switched off and the
puck's air-cushion damping removed, so that the only velocity change is the impact's.
"""

from __future__ import annotations

import argparse
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .cell import Cell, default_cell_path, joint_names, load_cell, load_cell_params

KINDS = ("board", "paddle")
REFERENCE_SPEED = 1.5  # m/s, calibration impact speed
CHECK_SPEEDS = (0.5, 1.0, 1.5, 2.0, 3.0)
PUCK_JOINTS = ("puck_x", "puck_y", "puck_yaw")
PHASES = 8  # arrival phases per time step averaged in the calibration


@dataclass
class Impact:
    """Outcome of one simulated impact. Normal n points out of the hit surface, tangent
    t = z x n; velocities in m/s, spin in rad/s (about the table z axis)."""

    v_in_n: float
    v_in_t: float
    v_out_n: float
    v_out_t: float
    spin_out: float
    contact_steps: int
    max_penetration: float

    @property
    def restitution(self) -> float:
        return abs(self.v_out_n) / abs(self.v_in_n)


def _face(model, data, gid: int, normal: np.ndarray) -> np.ndarray:
    """Centre of the face of box geom ``gid`` whose outward normal is ``normal`` (world)."""
    rot = data.geom_xmat[gid].reshape(3, 3)
    half = float(np.abs(rot.T @ normal) @ model.geom_size[gid])
    return data.geom_xpos[gid] + half * normal


def impact_model(cell: Cell, kind: str, robot: str = "left"):
    """(model, data) for impact experiments: the cell rebuilt from ``cell.params`` with
    gravity off and the puck's dof damping zeroed, arms at rest (and, without gravity, staying
    there), so only the puck moves.

    For ``kind="paddle"`` the hit arm is welded at its rest pose: its three hinges (and
    their motors) are removed with MjSpec and the links are given the rest angles, so the
    paddle is exactly immovable while geometry, contact pairs and solver options stay as
    compiled from cell.yaml. Alternatives were rejected: resetting the arm's qpos/qvel
    before every step still lets the arm yield within each step (the puck then sees a
    softer contact); a huge armature degrades the solver's convergence scaling
    (stat.meaninertia) and produced spurious puck spin.
    """
    import mujoco

    from .mjcf import build_mjcf

    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    spec = mujoco.MjSpec.from_string(build_mjcf(cell.params))
    if kind == "paddle":
        for j, qj in enumerate(cell.rest_q(robot), start=1):
            spec.delete(spec.actuator(f"{robot}_motor_{j}"))
            spec.delete(spec.joint(f"{robot}_joint_{j}"))
            spec.body(f"{robot}_link_{j}").quat = [np.cos(qj / 2), 0.0, 0.0, np.sin(qj / 2)]
    model = spec.compile()
    model.opt.gravity[:] = 0.0
    data = mujoco.MjData(model)
    for other in cell.arms:
        if other == robot and kind == "paddle":
            continue
        for name, qj in zip(joint_names(other), cell.rest_q(other)):
            data.qpos[model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)]] = qj
    for name in PUCK_JOINTS:
        model.dof_damping[model.jnt_dofadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)]] = 0.0
    mujoco.mj_forward(model, data)
    return model, data


def _surface_normal(cell: Cell, model, data, gid: int, kind: str) -> np.ndarray:
    """The in-plane unit normal of the surface hit: the paddle's +y face, or the board's thin
    axis pointing towards the table centre."""
    rot = data.geom_xmat[gid].reshape(3, 3)
    if kind == "paddle":
        n = rot[:, 1].copy()  # the paddle hits with its +y face
    else:  # the board's thin axis, pointing towards the table centre
        axis = int(np.argmin(np.asarray(model.geom_size[gid][:2])))
        toward = np.array([0.0, cell.params["table"]["length"] / 2, 0.0]) - data.geom_xpos[gid]
        n = rot[:, axis] * np.sign(rot[:, axis] @ toward)
    n[2] = 0.0
    return n / np.linalg.norm(n)


def _run_until_rebound(model, data, puck_gid, gid, target, dadr, v0, n, t, max_time) -> Impact | None:
    """Step until the puck has left the surface for 3 steps moving away: the impact then, or
    None within ``max_time``. Any other geom touched is an error."""
    import mujoco

    steps, touched, after, max_pen = 0, False, 0, 0.0
    for _ in range(int(max_time / model.opt.timestep)):
        mujoco.mj_step(model, data)
        in_contact = False
        for c in data.contact[: data.ncon]:
            geoms = {int(c.geom[0]), int(c.geom[1])}
            if puck_gid in geoms:
                if geoms != {puck_gid, gid}:
                    raise RuntimeError(f"puck touched an unexpected geom {sorted(geoms)} while aiming at {target}")
                in_contact = True
                max_pen = max(max_pen, -float(c.dist))
        vel = np.array([data.qvel[dadr[0]], data.qvel[dadr[1]], 0.0])
        if in_contact:
            touched, after = True, 0
            steps += 1
        elif touched:
            after += 1
            if after >= 3 and vel @ n > 0:
                return Impact(
                    v_in_n=float(v0 @ n),
                    v_in_t=float(v0 @ t),
                    v_out_n=float(vel @ n),
                    v_out_t=float(vel @ t),
                    spin_out=float(data.qvel[dadr[2]]),
                    contact_steps=steps,
                    max_penetration=max_pen,
                )
    return None


def simulate_impact(
    cell: Cell,
    kind: str,
    speed: float,
    angle: float = 0.0,
    *,
    robot: str = "left",
    board: str = "board_left",
    gap: float = 0.01,
    phase: float = 0.0,
    max_time: float = 1.0,
) -> Impact:
    """Shoot the puck at ``speed`` m/s onto a board (``kind="board"``, geom ``board``) or
    onto ``robot``'s paddle (``kind="paddle"``, welded at rest, see ``impact_model``),
    ``angle`` rad from the surface normal (positive towards t = z x n), starting ``gap`` m
    (plus ``phase`` of one step's travel) from contact, and return the velocities before
    and after.

    Gravity and the air-cushion damping are off, so the only velocity change is the
    impact's. A fixed paddle is the reference the planner's impact model uses (e applied
    to the relative normal velocity, paddle velocity unchanged by the puck); the arm's
    finite effective mass is a separate, small effect (puck 0.03 kg): MuJoCo's solref acts
    on the relative contact motion, and a free unactuated arm gave a relative-velocity e of
    0.68..0.70 for the calibrated 0.7, i.e. within the arrival-phase scatter.
    """
    import mujoco

    model, data = impact_model(cell, kind, robot)
    qadr = [model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n)] for n in PUCK_JOINTS]
    dadr = [model.jnt_dofadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n)] for n in PUCK_JOINTS]
    puck_gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "puck_collision")
    target = f"{robot}_paddle" if kind == "paddle" else board
    gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, target)
    if gid < 0:
        raise ValueError(f"no geom named {target!r}")
    n = _surface_normal(cell, model, data, gid, kind)
    t = np.cross([0.0, 0.0, 1.0], n)
    radius = float(model.geom_size[puck_gid][0])
    face = _face(model, data, gid, n)
    gap = gap + phase * speed * np.cos(angle) * model.opt.timestep
    v0 = speed * (-np.cos(angle) * n + np.sin(angle) * t)
    p0 = face + (radius + gap) * n - gap * np.tan(angle) * t
    data.qpos[qadr] = [p0[0], p0[1], 0.0]
    data.qvel[dadr] = [v0[0], v0[1], 0.0]
    mujoco.mj_forward(model, data)

    impact = _run_until_rebound(model, data, puck_gid, gid, target, dadr, v0, n, t, max_time)
    if impact is not None:
        return impact
    raise RuntimeError(f"no completed impact on {target} within {max_time} s")


def measure_restitution(cell: Cell, kind: str, speed: float, angle: float = 0.0, **kw) -> float:
    """e = |v_out,n| / |v_in,n| of one impact (see ``simulate_impact`` for the set-up)."""
    return simulate_impact(cell, kind, speed, angle, **kw).restitution


def phase_restitutions(cell: Cell, kind: str, speed: float, phases: int = PHASES, **kw) -> np.ndarray:
    """e for ``phases`` arrival phases spread evenly over one time step."""
    return np.array([measure_restitution(cell, kind, speed, phase=k / phases, **kw) for k in range(phases)])


def calibrate_dampratio(
    path,
    kind: str,
    target: float,
    speed: float = REFERENCE_SPEED,
    lo: float = 0.01,
    hi: float = 0.6,
    tol: float = 1e-5,
    log=print,
) -> float:
    """Bisect ``contact.<kind>_dampratio`` so that the phase-averaged e at ``speed`` equals
    ``target``; e decreases monotonically with the damping ratio."""

    def e_of(zeta):
        cell = load_cell(path, {"contact": {f"{kind}_dampratio": zeta}})
        return float(phase_restitutions(cell, kind, speed).mean())

    e_lo, e_hi = e_of(lo), e_of(hi)
    if not e_hi < target < e_lo:
        raise RuntimeError(f"{kind}: target e={target} outside [{e_hi:.3f}, {e_lo:.3f}] for dampratio in [{lo}, {hi}]")
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        e_mid = e_of(mid)
        log(f"  {kind}: dampratio {mid:.6f} -> mean e {e_mid:.5f}")
        lo, hi = (mid, hi) if e_mid > target else (lo, mid)
    return round(0.5 * (lo + hi), 4)


def write_dampratios(path, values: dict) -> None:
    """Replace only the numbers on the ``<kind>_dampratio:`` lines of cell.yaml, keeping
    comments and layout."""
    text = Path(path).read_text(encoding="utf-8")
    for kind, value in values.items():
        text, n = re.subn(rf"^(\s*{kind}_dampratio:\s*)[-+0-9.eE]+", rf"\g<1>{value:g}", text, flags=re.M)
        if n != 1:
            raise RuntimeError(f"{path}: expected one '{kind}_dampratio:' line, found {n}")
    Path(path).write_text(text, encoding="utf-8")


def coulomb_impact(v_n: float, v_t: float, e: float, mu: float, radius: float) -> tuple[float, float]:
    """(v_t out, spin out) of a rigid disc (I = m r^2 / 2, no initial spin) hitting a fixed
    wall with restitution e and Coulomb friction mu: the friction impulse stops the slip of
    the contact point if it can (v_t' = 2/3 v_t), else it slides, |J_t| = mu |J_n|."""
    j_n = (1.0 + e) * abs(v_n)  # per unit mass
    j_t = -np.sign(v_t) * min(mu * j_n, abs(v_t) / 3.0)
    return v_t + j_t, -2.0 * j_t / radius


def report(cell: Cell, speeds=CHECK_SPEEDS, log=print) -> dict:
    """Phase-averaged restitution and its scatter per speed, and a 45 deg impact per kind."""
    out = {}
    for kind in KINDS:
        target = float(cell.params["restitution"][kind])
        rows = {s: phase_restitutions(cell, kind, s) for s in speeds}
        allv = np.concatenate(list(rows.values()))
        log(f"{kind}: target e={target}; mean e [min, max over {PHASES} arrival phases]:")
        for s, es in rows.items():
            log(f"  {s:.1f} m/s: {es.mean():.4f} [{es.min():.4f}, {es.max():.4f}]")
        log(
            f"  all: {allv.min():.4f}..{allv.max():.4f} ({100 * (allv.min() / target - 1):+.1f}% / "
            f"{100 * (allv.max() / target - 1):+.1f}%)"
        )
        imp = simulate_impact(cell, kind, REFERENCE_SPEED)
        log(
            f"  normal {REFERENCE_SPEED} m/s: {imp.contact_steps} steps in contact, max penetration "
            f"{1e3 * imp.max_penetration:.1f} mm (3 m/s: "
            f"{1e3 * simulate_impact(cell, kind, 3.0).max_penetration:.1f} mm)"
        )
        mu = float(cell.params["friction"][kind])
        for deg in (20.0, 45.0, 70.0):
            imp = simulate_impact(cell, kind, REFERENCE_SPEED, np.radians(deg))
            vt, w = coulomb_impact(imp.v_in_n, imp.v_in_t, target, mu, float(cell.params["puck"]["radius"]))
            log(
                f"  {deg:.0f} deg: e_n {imp.restitution:.3f}, v_t {imp.v_in_t:.3f} -> {imp.v_out_t:.3f} m/s, "
                f"spin {imp.spin_out:.1f} rad/s (rigid Coulomb mu={mu}: {vt:.3f} m/s, {w:.1f} rad/s)"
            )
        out[kind] = rows
    return out


def main(argv=None) -> int:
    """``calibrate_restitution [--cell PATH] [--write]``: bisect the board and paddle
    dampratios so MuJoCo reproduces cell.yaml's restitution at the reference speed."""
    ap = argparse.ArgumentParser(description=main.__doc__)
    ap.add_argument("--cell", default=None, help="cell.yaml (default: the package's)")
    ap.add_argument("--speed", type=float, default=REFERENCE_SPEED, help="reference impact speed, m/s")
    ap.add_argument("--write", action="store_true", help="store the calibrated dampratios in the cell file")
    args = ap.parse_args(argv)
    path = Path(args.cell) if args.cell else default_cell_path()
    c = load_cell(path).params["contact"]
    print(f"cell {path}: timeconst {c['timeconst']}, solimp {c['solimp']}")
    values = {}
    for kind in KINDS:
        target = float(load_cell_params(path)["restitution"][kind])
        values[kind] = calibrate_dampratio(path, kind, target, args.speed)
        print(f"{kind}: dampratio {values[kind]} gives mean e={target} at {args.speed} m/s")
    report(load_cell(path, {"contact": {f"{k}_dampratio": v for k, v in values.items()}}))
    if args.write:
        write_dampratios(path, values)
        print(f"wrote {values} to {path}; regenerate mjcf/cell.xml (write_mjcf mjcf/cell.xml)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
