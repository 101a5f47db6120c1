"""The motion database of original motions (Sec. V-B, Fig. 7; Sec. IV-B, eqs. 19-20).

The paper keeps ``n_p = 5`` precomputed optimal two-phase motions with "variable hitting
states and time duration" (Fig. 7), selects one per hit request by eq. 41 and deforms it
(Algorithm 1). Each motion here carries what that online path needs, precomputed offline:

- the optimal time grid (the collocation grid, eq. 20) and the states on it: task
  ``x, xd, xdd`` (which define x_o as a C^2 spline) and joint ``q, qd, qdd, tau``;
- the dense motion every 1 ms: task ``x_o, xd_o, xdd_o`` and joint ``q, qd, qdd, tau``;
- eq. 19: the enclosures ``[x_o], [xd_o], [xdd_o]`` on every interval of the optimal grid
  (:class:`volley_planner.bounds.kinematic_bounds.OriginalBounds`, Bernstein hull of the spline
  pieces, sound by construction);
- the spec that produced it and the solver's statistics.

Task states are in the base frame of the left arm. The right arm is its mirror image
(cell.yaml: same joint angles give mirrored motions, and the in-plane gravity is the same
in both base frames), so one database serves both robots in their own base frames.

Storage (package data, ``share/volley_planner/motion_database/``): ``index.json`` (format
version, arm parameters, generator settings, per motion its spec and stats) and
``motions.npz`` (compressed float64 arrays, ``m<i>.<group>.<field>``).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Iterator

import numpy as np

from volley_planner.bounds.intervals import Interval
from volley_planner.bounds.kinematic_bounds import TaskBounds
from volley_planner.bounds.samples import Samples
from volley_planner.database.arm_model import (
    ArmParameters,
    forward_kinematics,
    inverse_kinematics,
    jacobian_inverse_times,
    jacobian_times,
)
from volley_planner.database.optimal_motion import (
    PAPER_HIT,
    PAPER_HIT_VELOCITY,
    PAPER_REST,
    PAPER_T_FINAL,
    PAPER_T_HIT,
    MotionSpec,
    OptimalMotion,
    SolverStats,
    solve_optimal_motion,
)

FORMAT = "volley_planner.database.motion_database"
VERSION = 1
INDEX_FILE = "index.json"
DATA_FILE = "motions.npz"
PACKAGE = "volley_planner"
# Joint speed limit of the database motions (a kinematic constraint of Sec. V-D). Without
# one, the minimum of J = int tau^2 dt whips the light paddle link around as a reaction mass
# (paper example: qd3 up to 17.5 rad/s, phi down to -1.6 rad); one turn per second keeps the
# wrist at the speeds the hits themselves need, for ~7 % more J.
DEFAULT_JOINT_VELOCITY_LIMIT = 2.0 * math.pi
FRAME = "left_base"


# ---------------------------------------------------------------------- specs
def paper_example_spec(**overrides) -> MotionSpec:
    """The example motion of Sec. V-D / Fig. 13: rest (1.3, 0.3, pi/4), hit (1.1, 0.5, 0.64)
    with velocity (-1, 0.7, 0) at t_h = 0.375 s, back to rest at t_f = 0.9 s (t_f is not
    given in the paper)."""
    kw = dict(
        hit=PAPER_HIT,
        hit_velocity=PAPER_HIT_VELOCITY,
        t_hit=PAPER_T_HIT,
        t_final=PAPER_T_FINAL,
        rest=PAPER_REST,
        joint_velocity_limit=DEFAULT_JOINT_VELOCITY_LIMIT,
        name="paper_example",
    )
    kw.update(overrides)
    return MotionSpec(**kw)


@dataclass(frozen=True)
class SpecRanges:
    """Where the varied hit states of :func:`varied_specs` are drawn from (uniformly): near
    the paper's example, up the slope (-x) and towards the net (+y) like its velocity."""

    x: tuple = (1.0, 1.25)
    y: tuple = (0.35, 0.65)
    phi: tuple = (0.4, 0.9)
    speed: tuple = (0.5, 1.5)  # m/s
    direction_deg: tuple = (125.0, 165.0)  # atan2(vy, vx); the example: 145 deg
    omega: tuple = (-0.5, 0.5)  # rad/s
    t_hit: tuple = (0.30, 0.45)
    t_final: tuple = (0.70, 1.00)
    min_return: float = 0.35  # t_final - t_hit at least (s)
    time_step: float = 0.005  # times are rounded to this (multiples of 1 ms)


#: The juggle scenario's hit states in ``<robot>_base`` (x, y, φ), (ẋ, ẏ, ω): what eq. 40 asks
#: for on the orbits of ``volley_bringup.cells.JUGGLE_ORBITS`` (the left robot sends the pucks
#: right on the low orbit, the right robot back on the high one; measured with the strategy
#: library on ideal impacts). The varied motions above are drawn around the paper's example,
#: whose hit velocity points 125-165 deg; the orbits need 90 and 175 deg, and Algorithm 1
#: cannot deform that far within the torque limits -- hence motions made for them (Fig. 7:
#: the database covers the expected hit states).
JUGGLE_HITS = {
    "juggle_low": ((0.98, 0.36, 0.80), (-0.01, 0.60, 0.0)),
    "juggle_high": ((1.02, 0.63, 0.84), (-0.64, 0.05, 0.0)),
}
#: (dx, dy, dφ, speed factor, t_hit, t_final[, turn]) of the motions made per juggle hit state:
#: the hit state moved by (dx, dy, dφ), its velocity scaled by the factor and turned by
#: ``turn`` degrees. The first three of each are the original ones; the others cover what the
#: strategies asked for in a 30 s juggling run (right: x 0.82-1.29 m, φ 0.63-1.6 rad, ẋ -1.96
#: to -0.3 m/s) and give the return phase 0.45-0.5 s: stopping the arm from the hit velocity
#: is what needed the torque (juggle_high_1's hit state with t_h 0.44 s and t_final 0.90 s instead of
#: 0.40 and 0.80 s, juggle_high_6: max |τ| 16.6 -> 12.5 Nm).
JUGGLE_VARIANTS = {
    "juggle_low": (
        (0.0, 0.0, 0.0, 1.0, 0.40, 0.80),
        (-0.04, 0.03, -0.05, 0.9, 0.38, 0.75),
        (0.04, -0.02, 0.05, 1.15, 0.42, 0.82),
        (0.0, 0.0, 0.0, 1.0, 0.44, 0.90),
        (-0.06, -0.1, -0.2, 0.6, 0.40, 0.80),
        (0.0, 0.1, 0.15, 1.0, 0.42, 0.85, 40.0),
    ),
    "juggle_high": (
        (0.0, 0.0, 0.0, 1.0, 0.40, 0.80),
        (-0.04, 0.03, -0.05, 0.9, 0.38, 0.75),
        (0.04, -0.02, 0.05, 1.15, 0.42, 0.82),
        (0.12, -0.02, 0.10, 1.4, 0.42, 0.88),
        (-0.12, -0.03, -0.10, 1.2, 0.40, 0.85),
        (0.0, 0.0, 0.0, 1.0, 0.44, 0.90),
        (0.05, 0.08, 0.0, 0.8, 0.42, 0.85),
        (0.05, -0.1, 0.3, 1.3, 0.42, 0.88, -35.0),
        (0.1, 0.0, 0.0, 1.6, 0.44, 0.94),
        (-0.04, 0.03, -0.05, 0.9, 0.40, 0.85),
        (0.04, -0.02, 0.05, 1.15, 0.44, 0.90),
    ),
}


def juggle_specs(base: MotionSpec | None = None) -> list[MotionSpec]:
    """The specs of the juggling motions (:data:`JUGGLE_HITS` x :data:`JUGGLE_VARIANTS`), named
    ``juggle_low_1 ...``; other settings from ``base`` (default: the paper example's)."""
    import dataclasses

    base = base or paper_example_spec()
    out = []
    for name, (hit, vel) in JUGGLE_HITS.items():
        for k, (dx, dy, dphi, f, t_hit, t_final, *turn) in enumerate(JUGGLE_VARIANTS[name], 1):
            a = math.radians(turn[0]) if turn else 0.0
            vx, vy = vel[0] * f, vel[1] * f
            out.append(
                dataclasses.replace(
                    base,
                    hit=(hit[0] + dx, hit[1] + dy, hit[2] + dphi),
                    hit_velocity=(vx * math.cos(a) - vy * math.sin(a), vx * math.sin(a) + vy * math.cos(a), vel[2]),
                    t_hit=t_hit,
                    t_final=t_final,
                    name=f"{name}_{k}",
                )
            )
    return out


def reachable(spec: MotionSpec, params: ArmParameters) -> str | None:
    """Why the spec's boundary states are not admissible (None if they are): IK on the elbow
    branch, joint range with margins, joint speed at the hit within 80 % of the limit."""
    for label, x in (("rest", spec.rest), ("hit", spec.hit)):
        q = inverse_kinematics(params, x)[0]
        if not np.all(np.isfinite(q)):
            return f"{label} pose out of reach"
        jb = params.joint_bounds(spec)
        if np.any(q < jb[:, 0]) or np.any(q > jb[:, 1]):
            return f"{label} pose outside the joint range / elbow branch (q = {np.round(q, 3).tolist()})"
    if spec.joint_velocity_limit is not None:
        q = inverse_kinematics(params, spec.hit)[0]
        qd = np.array(jacobian_inverse_times(params.link_lengths, q, spec.hit_velocity))
        if np.any(np.abs(qd) > 0.8 * np.asarray(spec.joint_velocity_limit)):
            return f"hit joint speed {np.round(qd, 2).tolist()} too close to the limit"
    return None


def varied_specs(
    seed: int, params: ArmParameters, ranges: SpecRanges = SpecRanges(), base: MotionSpec | None = None
) -> Iterator[MotionSpec]:
    """Endless deterministic stream of admissible varied specs (``numpy.random.default_rng(
    seed)``), named ``varied_01, varied_02, ...``; other settings (rest, grid sizes, margins,
    speed limit) from ``base`` (default: the paper example's)."""
    base = base or paper_example_spec()
    rng = np.random.default_rng(seed)
    r = ranges
    k = 0
    while True:
        u = rng.uniform(size=8)
        lerp = lambda rg, v: rg[0] + (rg[1] - rg[0]) * v  # noqa: E731
        step = r.time_step
        t_hit = round(lerp(r.t_hit, u[6]) / step) * step
        t_final = round(max(lerp(r.t_final, u[7]), t_hit + r.min_return) / step) * step
        speed, ang = lerp(r.speed, u[3]), math.radians(lerp(r.direction_deg, u[4]))
        spec = MotionSpec(
            hit=(lerp(r.x, u[0]), lerp(r.y, u[1]), lerp(r.phi, u[2])),
            hit_velocity=(speed * math.cos(ang), speed * math.sin(ang), lerp(r.omega, u[5])),
            t_hit=round(t_hit, 6),
            t_final=round(t_final, 6),
            rest=base.rest,
            n_intervals=base.n_intervals,
            tau_margin=base.tau_margin,
            joint_margin=base.joint_margin,
            elbow_margin=base.elbow_margin,
            zero_rest_acceleration=base.zero_rest_acceleration,
            joint_velocity_limit=base.joint_velocity_limit,
            name=f"varied_{k + 1:02d}",
        )
        if reachable(spec, params) is None:
            k += 1
            yield spec


# ---------------------------------------------------------------------- verification
def motion_problems(motion: OptimalMotion, params: ArmParameters, tol: float = 1e-6) -> list[str]:
    """What is wrong with a solved motion, checked on its dense 1 ms samples: IPOPT's verdict,
    the boundary states (FK of the joint motion at 0, t_h, t_f), joint range, |tau| <= tau_nom."""
    out = []
    s, d = motion.spec, motion.dense
    if not motion.stats.success:
        out.append(f"solver: {motion.stats.status}")
    l = params.link_lengths
    for t, x, xd in ((0.0, s.rest, (0, 0, 0)), (s.t_hit, s.hit, s.hit_velocity), (s.t_final, s.rest, (0, 0, 0))):
        i = d.index_of(t)
        q, qd = d.q[i], d.qd[i]
        ex = np.abs(np.array(forward_kinematics(l, q)) - x).max()
        ev = np.abs(np.array(jacobian_times(l, q, qd)) - np.asarray(xd)).max()
        if not (ex <= tol and ev <= tol):
            out.append(f"boundary state at t = {t}: |dx| = {ex:.2e}, |dxd| = {ev:.2e}")
    jr = params.joint_range
    if np.any(d.q < jr[:, 0]) or np.any(d.q > jr[:, 1]) or not np.all(np.isfinite(d.q)):
        out.append("joint range violated")
    if not np.all(params.elbow_sign * d.q[:, 1] > 0):
        out.append("left the elbow branch")
    if motion.stats.max_abs_tau > params.tau_nom:
        out.append(f"max |tau| = {motion.stats.max_abs_tau:.3f} > tau_nom = {params.tau_nom}")
    return out


# ---------------------------------------------------------------------- the database
def source_directory() -> Path:
    """``motion_database/`` of the source tree (next to the ``volley_planner`` package)."""
    return Path(__file__).resolve().parents[2] / "motion_database"


#: the databases this package ships: name -> directory (in the sources and in share/)
PACKAGED = {"default": "motion_database", "juggle": "motion_database_juggle"}


def default_directory(name: str = "default") -> Path:
    """A database this package ships (:data:`PACKAGED`): the source tree's when running from
    the sources (or a symlink install), else ``share/volley_planner/<dir>`` from the ament index."""
    src = source_directory().parent / PACKAGED[name]
    if (src / INDEX_FILE).is_file():
        return src
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory(PACKAGE)) / PACKAGED[name]
    except Exception:  # not installed either: report the source path
        return src


def resolve_directory(where=None) -> Path:
    """None or '' -> the default database; a name of :data:`PACKAGED` ('juggle') -> that
    shipped database; anything else is a directory."""
    if where is None or str(where) == "":
        return default_directory()
    if str(where) in PACKAGED:
        return default_directory(str(where))
    return Path(where)


_GROUPS = ("knots", "dense")


@dataclass
class MotionDatabase:
    """The precomputed original motions (Sec. V-B) and what produced them.

    ``motions``: list of :class:`OptimalMotion`; ``metadata``: format, frame, arm parameters
    (:class:`ArmParameters` as a dict), generator settings."""

    motions: list = field(default_factory=list)
    metadata: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.motions)

    def __iter__(self):
        return iter(self.motions)

    def __getitem__(self, key) -> OptimalMotion:
        if isinstance(key, str):
            for m in self.motions:
                if m.name == key:
                    return m
            raise KeyError(f"no motion named {key!r} (have {self.names})")
        return self.motions[key]

    @property
    def names(self) -> list[str]:
        return [m.name for m in self.motions]

    @property
    def arm(self) -> ArmParameters:
        return ArmParameters.from_dict(self.metadata["arm"])

    def check_arm(self, params: ArmParameters, rtol: float = 1e-12) -> None:
        """Raise ValueError if the database was made for different arm parameters (e.g.
        cell.yaml changed since it was built: then rebuild it)."""
        mine = self.metadata.get("arm", {})
        theirs = params.to_dict()
        bad = [
            k
            for k, v in theirs.items()
            if k not in mine or not np.allclose(np.asarray(mine[k], float), np.asarray(v, float), rtol=rtol, atol=0)
        ]
        if bad:
            raise ValueError(
                f"motion database was built for other arm parameters ({', '.join(bad)}); "
                "rebuild it with build_motion_database"
            )

    # ------------------------------------------------------------------ persistence
    def save(self, directory) -> Path:
        """Write ``index.json`` and ``motions.npz`` into ``directory`` (created if needed)."""
        out = Path(directory)
        out.mkdir(parents=True, exist_ok=True)
        arrays, entries = {}, []
        for i, m in enumerate(self.motions):
            key = f"m{i:02d}"
            for g in _GROUPS:
                smp = getattr(m, g)
                for f in Samples.FIELDS:
                    arrays[f"{key}.{g}.{f}"] = np.asarray(getattr(smp, f), float)
            for f in ("x", "xd", "xdd"):
                iv = getattr(m.bounds, f)
                arrays[f"{key}.bounds.{f}.lo"] = iv.lo
                arrays[f"{key}.bounds.{f}.hi"] = iv.hi
            entries.append(
                {
                    "key": key,
                    "name": m.name,
                    "spec": m.spec.to_dict(),
                    "stats": m.stats.to_dict(),
                    "bounds_subdivisions": m.bounds_subdivisions,
                    "n_intervals": int(m.grid.size - 1),
                    "n_dense": int(m.dense.t.size),
                }
            )
        index = {
            "format": FORMAT,
            "version": VERSION,
            **{k: v for k, v in self.metadata.items() if k not in ("format", "version", "motions")},
            "motions": entries,
        }
        np.savez_compressed(out / DATA_FILE, **arrays)
        (out / INDEX_FILE).write_text(json.dumps(index, indent=1) + "\n", encoding="utf-8")
        return out

    @classmethod
    def load(cls, directory=None) -> "MotionDatabase":
        """Read a database written by :meth:`save`: ``directory`` as :func:`resolve_directory`
        takes it (default: the package's default database)."""
        d = resolve_directory(directory)
        index = json.loads((d / INDEX_FILE).read_text(encoding="utf-8"))
        if index.get("format") != FORMAT or index.get("version") != VERSION:
            raise ValueError(f"{d / INDEX_FILE}: not a {FORMAT} v{VERSION} index")
        motions = []
        with np.load(d / DATA_FILE) as z:
            for e in index["motions"]:
                key = e["key"]
                groups = {g: Samples(*(z[f"{key}.{g}.{f}"] for f in Samples.FIELDS)) for g in _GROUPS}
                bounds = TaskBounds(
                    *(Interval(z[f"{key}.bounds.{f}.lo"], z[f"{key}.bounds.{f}.hi"]) for f in ("x", "xd", "xdd"))
                )
                motions.append(
                    OptimalMotion(
                        spec=MotionSpec.from_dict(e["spec"]),
                        knots=groups["knots"],
                        dense=groups["dense"],
                        bounds=bounds,
                        bounds_subdivisions=int(e["bounds_subdivisions"]),
                        stats=SolverStats(**e["stats"]),
                    )
                )
        meta = {k: v for k, v in index.items() if k != "motions"}
        return cls(motions, meta)


ProgressCallback = Callable[[int, "int | None", OptimalMotion, list], None]


def build_motion_database(
    specs: Iterable[MotionSpec],
    *,
    cell=None,
    robot: str = "left",
    params: ArmParameters | None = None,
    count: int | None = None,
    skip_failures: bool = False,
    progress: ProgressCallback | None = None,
    bounds_subdivisions: int = 2,
    metadata: dict | None = None,
) -> MotionDatabase:
    """Solve every spec (:func:`solve_optimal_motion`) and collect the motions.

    ``count``: stop after that many accepted motions (``specs`` may then be endless, e.g.
    ``itertools.chain([paper_example_spec()], varied_specs(seed, params))``). A motion is
    accepted when :func:`motion_problems` finds nothing; otherwise the build raises, or with
    ``skip_failures`` goes on with the next spec. ``progress(i, total, motion, problems)`` is
    called after every solve (``i`` counts solves from 0, ``total`` is ``count`` or
    ``len(specs)`` when known)."""
    if params is None:
        if cell is None:
            from volley_description import load_cell

            cell = load_cell()
        params = ArmParameters.from_cell(cell, robot)
    total = count if count is not None else (len(specs) if hasattr(specs, "__len__") else None)
    motions = []
    for i, spec in enumerate(specs):
        if count is not None and len(motions) >= count:
            break
        m = solve_optimal_motion(spec, params=params, bounds_subdivisions=bounds_subdivisions)
        problems = motion_problems(m, params)
        if progress is not None:
            progress(i, total, m, problems)
        if problems:
            if not skip_failures:
                raise RuntimeError(f"motion {spec.name or i}: {'; '.join(problems)}")
            continue
        motions.append(m)
    names = [m.name for m in motions]
    if len(set(names)) != len(names):
        raise ValueError(f"motion names must be unique, got {names}")
    meta = {
        "frame": FRAME,
        "mirror": "right arm: the same motions in right_base (mirror image)",
        "robot": robot,
        "dt": 1e-3,
        "arm": params.to_dict(),
        "transcription": "task-space C^2 cubic spline on the collocation grid, inverse dynamics at knots and "
        "3 Gauss-Legendre nodes per interval, IPOPT (volley_planner.database.optimal_motion)",
        "bounds": "eq. 19 per interval of the optimal grid: kinematic_bounds.OriginalBounds.precompute",
    }
    meta.update(metadata or {})
    return MotionDatabase(motions, meta)


__all__ = [
    "DEFAULT_JOINT_VELOCITY_LIMIT",
    "MotionDatabase",
    "SpecRanges",
    "build_motion_database",
    "default_directory",
    "motion_problems",
    "paper_example_spec",
    "reachable",
    "source_directory",
    "varied_specs",
]
