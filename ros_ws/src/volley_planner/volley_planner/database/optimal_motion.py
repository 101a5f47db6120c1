"""Offline optimal original motions for the motion database (Sec. V-B, V-D; Figs. 7 and 13).

The paper obtains its original motions x_o with the direct collocation method DirCol [1]
(Sec. V-B) and shows one of them, the two-phase example of Sec. V-D, in Fig. 13:

    minimise   J = int_0^{t_f} sum_i tau_i(t)^2 dt
    subject to x_o(0) = x_o(t_f) = x_rest,  xd_o(0) = xd_o(t_f) = 0        (rest, Sec. V-D)
               x_o(t_h) = x_h,  xd_o(t_h) = xd_h                           (end of phase 1)
               tau = M(q) qdd + N(q, qd)  (eq. 21),  |tau_i| <= tau_nom     (motor torques)
               q in the joint range, elbow on the configured branch         (kinematics)

with the 3R arm's task coordinates x = (x, y, phi) in the robot base frame.

Transcription (what this module solves, with CasADi + IPOPT)
------------------------------------------------------------
x_o is a C^2 cubic spline in task space on the collocation grid (uniform within each phase,
the hit time t_h the phase boundary): the decision variables are the knot states
``x_k, xd_k, xdd_k``, the acceleration is linear on each interval and the "defects"
``x_{k+1} = x_k + h xd_k + h^2 (2 xdd_k + xdd_{k+1}) / 6``, ``xd_{k+1} = xd_k + h (xdd_k +
xdd_{k+1}) / 2`` make position and velocity continuous -- DirCol's structure [1] (cubic
states, piecewise linear inputs) for the double integrator xdd = u of task space. Sec. IV-B
needs x_o to be C^2; the paper's originals are "piece-wise spline trajectories" (Sec. V-B).
Task space rather than joint space because everything downstream consumes x_o as exactly
this object: the deformation of Sec. III runs in task space, and eq. 19 bounds x_o per
interval of its original grid (eq. 20) -- for a polynomial x_o these are the Bernstein
enclosures of :class:`volley_planner.bounds.kinematic_bounds.OriginalBounds`, sound by
construction. The joint motion is q(t) = IK(x_o(t)) on the configured elbow branch, exactly
what the planner executes when it does not deform. (A quintic spline with free knot
accelerations was tried first: 3 Gauss nodes cannot see its within-interval freedom and the
optimum aliased into a zig-zag with 2.5x the torques between the nodes.)

The dynamics enter by inverse dynamics (the arm is fully actuated): at every evaluation
point -- each knot and the 3 Gauss-Legendre nodes of each interval -- the joint angles q_j
are decision variables tied to the spline by ``FK(q_j) = x_o(t_j)`` (this avoids the arccos
of closed-form IK, whose derivative blows up at the workspace boundary; IPOPT keeps q_j
strictly inside its bounds, so ``sin q2`` never vanishes on the elbow branch), and

    qd  = J(q)^-1 xd_o,   qdd = J(q)^-1 (xdd_o - Jdot qd),   tau = M(q) qdd + C qd + G + B qd

in closed form (:func:`inverse_dynamics`: Pinocchio 4.1 in this environment has no
``pinocchio.casadi``; the closed form is tested against Pinocchio's RNEA). J is the
Gauss-Legendre quadrature of ``sum tau_i^2`` on each interval. The inequality constraints
(Sec. V-D: "a range of motor torques and kinematic constraints") hold at all evaluation
points (5 per interval), which is what a collocation method guarantees: ``|tau_i| <=
tau_nom - tau_margin``, the joint range shrunk by ``joint_margin``, ``|q2| >= elbow_margin``
on the configured branch, and optionally ``|qd_i| <= joint_velocity_limit``. The database
builder checks the dense 1 ms torques against tau_nom itself.

Boundary conditions are the paper's: position and velocity at 0, t_h, t_f; the acceleration
is continuous at t_h and free at 0 and t_f (``zero_rest_acceleration=True`` pins it to zero, a
torque-continuous start and stop from the holding torque).

Determinism: the initial guess is a fixed joint-space quintic through the IK states
(:func:`quintic_joint_motion`, q̈ = 0 at all three boundary times), IPOPT runs with fixed
options (:data:`IPOPT_OPTIONS`: MUMPS, exact Hessian, ``tol`` 1e-10) and prints nothing; the
same spec gives the same motion bit for bit on one machine.

[1] O. von Stryk, "Numerical solution of optimal control problems by direct collocation",
    1993 (DIRCOL), as cited by the paper.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields

import numpy as np

from volley_planner.bounds.bernstein import PiecewisePolynomial
from volley_planner.bounds.kinematic_bounds import OriginalBounds, TaskBounds
from volley_planner.bounds.samples import Samples
from volley_planner.database.arm_model import (
    ArmParameters,
    columns,
    forward_kinematics,
    inverse_dynamics,
    inverse_kinematics,
    jacobian_inverse_times,
    jacobian_times,
    jdot_qd,
    joint_samples,
    task_to_joint,
)
from volley_planner.database.collocation import IPOPT_OPTIONS, transcribe

DT_DENSE = 1e-3  # the controller's 1 kHz sampling of the stored motion
PAPER_REST = (1.3, 0.3, float(np.pi / 4))
PAPER_HIT = (1.1, 0.5, 0.64)
PAPER_HIT_VELOCITY = (-1.0, 0.7, 0.0)
PAPER_T_HIT = 0.375
PAPER_T_FINAL = 0.9  # not given in the paper (Sec. V-D); the cell's choice


# ---------------------------------------------------------------------- input / result types
def _vec3(v, name) -> tuple[float, float, float]:
    a = np.asarray(v, float).reshape(-1)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be 3 finite numbers (x, y, phi), got {v!r}")
    return tuple(float(c) for c in a)


@dataclass(frozen=True)
class MotionSpec:
    """Input of :func:`solve_optimal_motion`: one two-phase motion rest -> hit -> rest.

    Task states in the robot base frame (x, y, phi), SI units. ``n_intervals``: collocation
    intervals of phase 1 (0 -> t_hit) and phase 2 (t_hit -> t_final), uniform within a phase;
    together they form the optimal time grid (eq. 20) the bounds of eq. 19 are stored on.
    ``tau_margin`` (Nm) is kept below tau_nom at the collocation points, ``joint_margin``
    (rad) inside the joint range, ``elbow_margin`` (rad) is the smallest |q2| on the
    configured elbow branch (distance from the stretched-arm singularity).
    ``zero_rest_acceleration``: also pin the acceleration at 0 and t_final to zero (the
    paper fixes position and velocity only); ``joint_velocity_limit`` (rad/s, one number or
    one per joint): optional kinematic constraint ``|qd_i| <= limit``."""

    hit: tuple
    hit_velocity: tuple
    t_hit: float
    t_final: float
    rest: tuple = PAPER_REST
    n_intervals: tuple = (17, 17)
    tau_margin: float = 0.1
    joint_margin: float = 0.02
    elbow_margin: float = 0.15
    zero_rest_acceleration: bool = False
    joint_velocity_limit: tuple | None = None
    name: str = ""

    def __post_init__(self):
        object.__setattr__(self, "hit", _vec3(self.hit, "hit"))
        object.__setattr__(self, "hit_velocity", _vec3(self.hit_velocity, "hit_velocity"))
        object.__setattr__(self, "rest", _vec3(self.rest, "rest"))
        n = tuple(int(v) for v in np.asarray(self.n_intervals).reshape(-1))
        if len(n) != 2 or min(n) < 1:
            raise ValueError(f"n_intervals must be two positive counts (phase 1, phase 2), got {self.n_intervals!r}")
        object.__setattr__(self, "n_intervals", n)
        th, tf = float(self.t_hit), float(self.t_final)
        if not (np.isfinite(th) and np.isfinite(tf) and 0.0 < th < tf):
            raise ValueError(f"need 0 < t_hit < t_final, got t_hit={self.t_hit!r}, t_final={self.t_final!r}")
        object.__setattr__(self, "t_hit", th)
        object.__setattr__(self, "t_final", tf)
        for k in ("tau_margin", "joint_margin", "elbow_margin"):
            v = float(getattr(self, k))
            if not (np.isfinite(v) and v >= 0.0):
                raise ValueError(f"{k} must be a non-negative number")
            object.__setattr__(self, k, v)
        if self.joint_velocity_limit is not None:
            v = np.broadcast_to(np.asarray(self.joint_velocity_limit, float), (3,))
            if not np.all(np.isfinite(v) & (v > 0)):
                raise ValueError("joint_velocity_limit must be positive (one number or one per joint)")
            object.__setattr__(self, "joint_velocity_limit", tuple(float(c) for c in v))
        object.__setattr__(self, "name", str(self.name))

    def grid(self) -> np.ndarray:
        """The collocation (optimal) time grid, ``(n1 + n2 + 1,)``; contains t_hit exactly."""
        n1, n2 = self.n_intervals
        return np.r_[np.linspace(0.0, self.t_hit, n1 + 1), np.linspace(self.t_hit, self.t_final, n2 + 1)[1:]]

    @property
    def hit_index(self) -> int:
        """Index of t_hit in :meth:`grid`."""
        return self.n_intervals[0]

    def to_dict(self) -> dict:
        d = asdict(self)
        return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}

    @classmethod
    def from_dict(cls, d: dict) -> "MotionSpec":
        names = {f.name for f in fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise ValueError(f"unknown MotionSpec fields {sorted(unknown)}")
        return cls(**d)


@dataclass
class SolverStats:
    """How the solve went. ``cost``: the NLP objective (Gauss-Legendre quadrature of J on the
    grid); ``cost_dense``: J by the trapezoidal rule on the 1 ms samples; ``max_abs_tau``:
    max over the 1 ms samples and joints, ``max_abs_qd`` likewise; ``kinematic_residual``:
    max violation of the equality constraints (FK of the q_j, spline defects) at the NLP
    solution; ``solve_time``: IPOPT's wall time (s, without building the NLP; summed over
    refinements); ``iterations`` likewise; ``tau_limit``: the torque limit finally imposed at
    the collocation points (tau_nom - tau_margin, lower after ``refinements``)."""

    status: str
    success: bool
    iterations: int
    cost: float
    cost_dense: float
    max_abs_tau: float
    max_abs_qd: float
    solve_time: float
    kinematic_residual: float
    tau_limit: float = float("nan")
    refinements: int = 0

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class OptimalMotion:
    """Result of :func:`solve_optimal_motion`: one database motion (Sec. V-B).

    ``knots``: the states on the optimal time grid ``knots.t`` (eq. 20), which define x_o as
    a C^2 cubic spline (:meth:`trajectory`; as Hermite data, so evaluated as quintics whose
    top coefficients vanish up to rounding); ``dense``: the same motion every 1 ms,
    joint motion by IK on the elbow branch, tau by inverse dynamics (eq. 21, with viscous
    friction); ``bounds``: eq. 19, the enclosures of x_o, xd_o, xdd_o on every interval of the
    optimal grid (Bernstein hull, ``bounds_subdivisions`` de Casteljau halvings)."""

    spec: MotionSpec
    knots: Samples
    dense: Samples
    bounds: TaskBounds
    bounds_subdivisions: int
    stats: SolverStats

    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def grid(self) -> np.ndarray:
        return self.knots.t

    @property
    def t_hit(self) -> float:
        return self.spec.t_hit

    @property
    def t_final(self) -> float:
        return self.spec.t_final

    def trajectory(self) -> PiecewisePolynomial:
        """x_o on the optimal grid (the object of eqs. 19-20), from the knot states."""
        k = self.knots
        return PiecewisePolynomial.hermite(k.t, k.x, k.xd, k.xdd)

    def original_bounds(self) -> OriginalBounds:
        """The stored eq. 19 bounds in the form :mod:`kinematic_bounds` consumes."""
        return OriginalBounds(self.trajectory(), self.bounds, self.bounds_subdivisions)


def dense_times(t_final: float, dt: float = DT_DENSE) -> np.ndarray:
    """``0, dt, 2 dt, ...`` up to ``t_final`` (appended if it is not a multiple of dt).
    Computed as ``k / rate`` so that multiples of 1 ms are exact to the last bit."""
    rate = round(1.0 / dt)
    n = int(np.floor(t_final * rate + 1e-9))
    t = np.arange(n + 1) / rate
    if t_final - t[-1] > 1e-12:
        t = np.r_[t, t_final]
    return t


def integrate_cost(t, tau) -> float:
    """J = int sum_i tau_i^2 dt by the trapezoidal rule on samples."""
    return float(np.trapezoid(np.sum(np.asarray(tau) ** 2, axis=-1), t))


# ---------------------------------------------------------------------- initial guess / baseline
def _quintic(c0, c1, h, s):
    """Quintic Hermite on [0, 1] from end states c0 = (x, v, a), c1 = (x, v, a) (real time,
    duration h); returns value and first two time derivatives at ``s (n,)``."""
    x0, v0, a0 = (np.asarray(v, float) for v in c0)
    x1, v1, a1 = (np.asarray(v, float) for v in c1)
    pp = PiecewisePolynomial.hermite([0.0, h], [x0, x1], [v0, v1], [a0, a1])
    t = np.asarray(s, float) * h
    return pp(t, 0), pp(t, 1), pp(t, 2)


def quintic_joint_motion(spec: MotionSpec, p: ArmParameters, t) -> Samples:
    """The baseline and initial guess: one joint-space quintic per phase through the IK
    states (rest, q̇ = 0) -> (hit, q̇_h = J^-1 ẋ_h) -> (rest, q̇ = 0), q̈ = 0 at all three
    boundary times (the same states as the controller's example motion), sampled at ``t``."""
    q_rest = inverse_kinematics(p, spec.rest)[0]
    q_hit = inverse_kinematics(p, spec.hit)[0]
    qd_hit = np.array(jacobian_inverse_times(p.link_lengths, q_hit, spec.hit_velocity))
    z = np.zeros(3)
    t = np.asarray(t, float)
    q, qd, qdd = (np.zeros((t.size, 3)) for _ in range(3))
    first = t <= spec.t_hit
    for mask, t0, h, a, b in (
        (first, 0.0, spec.t_hit, (q_rest, z, z), (q_hit, qd_hit, z)),
        (~first, spec.t_hit, spec.t_final - spec.t_hit, (q_hit, qd_hit, z), (q_rest, z, z)),
    ):
        q[mask], qd[mask], qdd[mask] = _quintic(a, b, h, (t[mask] - t0) / h)
    l = p.link_lengths
    x = np.stack(forward_kinematics(l, columns(q)), -1)
    jqd = np.stack(jacobian_times(l, columns(q), columns(qd)), -1)
    jqdd = np.stack(jacobian_times(l, columns(q), columns(qdd)), -1)
    xdd = jqdd + np.stack(jdot_qd(l, columns(q), columns(qd)), -1)
    tau = np.stack(inverse_dynamics(p, columns(q), columns(qd), columns(qdd)), -1)
    return Samples(t, x, jqd, xdd, q, qd, qdd, tau)


# ---------------------------------------------------------------------- the solve
def _arm(params: ArmParameters | None, cell, robot: str) -> ArmParameters:
    if params is not None:
        return params
    if cell is None:
        from volley_description import load_cell

        cell = load_cell()
    return ArmParameters.from_cell(cell, robot)


def solve_optimal_motion(
    spec: MotionSpec,
    cell=None,
    robot: str = "left",
    params: ArmParameters | None = None,
    bounds_subdivisions: int = 2,
    ipopt_options: dict | None = None,
    max_refinements: int = 3,
) -> OptimalMotion:
    """Solve the two-phase optimal control problem of Sec. V-D for ``spec`` (module docstring;
    the NLP: :mod:`collocation`).

    ``params`` (or ``cell`` + ``robot``; default: the default cell's left arm) give the arm.
    Returns an :class:`OptimalMotion`; check ``stats.success`` (IPOPT's verdict) -- a failed
    solve still returns the last iterate, for diagnosis.

    The torque limit is a collocation constraint (knots and Gauss nodes); when the 1 ms
    samples still exceed tau_nom in between, the point limit is tightened by the excess and
    the NLP solved again, at most ``max_refinements`` times (DirCol's refinement of the
    constraint grid, done here on the limit instead of the grid so the grid stays fixed)."""
    p = _arm(params, cell, robot)
    nlp = transcribe(spec, p, ipopt_options)
    # initial guess: the joint-space quintic, evaluated at the knots and the Gauss nodes
    w0 = nlp.initial_point(quintic_joint_motion(spec, p, nlp.t_points))
    tau_max = p.tau_nom - spec.tau_margin
    solve_time, iterations = 0.0, 0
    for refinement in range(max_refinements + 1):
        sol, st, seconds = nlp.solve(w0, tau_max)
        solve_time += seconds
        iterations += int(st.get("iter_count", -1))
        xk, xdk, xddk = nlp.knot_states(sol)
        pp = PiecewisePolynomial.hermite(nlp.grid, xk, xdk, xddk)
        td = dense_times(spec.t_final)
        dense = joint_samples(p, td, pp(td, 0), pp(td, 1), pp(td, 2))
        excess = float(np.abs(dense.tau).max()) - p.tau_nom
        if excess <= 0.0 or not st.get("success", False) or refinement == max_refinements:
            break
        # the limit holds at the collocation points only: tighten it by what the 1 ms
        # samples exceed tau_nom (plus 0.05 Nm) and solve again from the same initial guess
        tau_max -= excess + 0.05
    stats = SolverStats(
        status=str(st.get("return_status", "")),
        success=bool(st.get("success", False)),
        iterations=iterations,
        cost=float(sol["f"]),
        cost_dense=integrate_cost(td, dense.tau),
        max_abs_tau=float(np.abs(dense.tau).max()),
        max_abs_qd=float(np.abs(dense.qd).max()),
        solve_time=solve_time,
        kinematic_residual=nlp.kinematic_residual(sol),
        tau_limit=float(tau_max),
        refinements=refinement,
    )
    knots = joint_samples(p, nlp.grid, xk, xdk, xddk)
    ob = OriginalBounds.precompute(pp, bounds_subdivisions)
    return OptimalMotion(
        spec=spec, knots=knots, dense=dense, bounds=ob.bounds, bounds_subdivisions=bounds_subdivisions, stats=stats
    )


__all__ = [
    "ArmParameters",
    "DT_DENSE",
    "IPOPT_OPTIONS",
    "MotionSpec",
    "OptimalMotion",
    "PAPER_HIT",
    "PAPER_HIT_VELOCITY",
    "PAPER_REST",
    "PAPER_T_FINAL",
    "PAPER_T_HIT",
    "Samples",
    "SolverStats",
    "dense_times",
    "forward_kinematics",
    "integrate_cost",
    "inverse_dynamics",
    "inverse_kinematics",
    "jacobian_inverse_times",
    "jacobian_times",
    "jdot_qd",
    "joint_samples",
    "quintic_joint_motion",
    "solve_optimal_motion",
    "task_to_joint",
]
