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

import time
from dataclasses import asdict, dataclass, fields

import numpy as np

from volley_planner.bounds.bernstein import PiecewisePolynomial
from volley_planner.bounds.kinematic_bounds import OriginalBounds, TaskBounds

DT_DENSE = 1e-3  # the controller's 1 kHz sampling of the stored motion
PAPER_REST = (1.3, 0.3, float(np.pi / 4))
PAPER_HIT = (1.1, 0.5, 0.64)
PAPER_HIT_VELOCITY = (-1.0, 0.7, 0.0)
PAPER_T_HIT = 0.375
PAPER_T_FINAL = 0.9  # not given in the paper (Sec. V-D); the cell's choice
GAUSS_NODES = 3  # Gauss-Legendre nodes per interval (cost, path constraints)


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


@dataclass(frozen=True)
class ArmParameters:
    """The numbers of one arm the optimisation uses (cell.yaml ``arm``, gravity rotated into
    the robot base frame). Both arms are mirror images: the same numbers in their own frames."""

    link_lengths: np.ndarray
    link_masses: np.ndarray
    link_com: np.ndarray
    link_izz: np.ndarray
    armature: np.ndarray
    viscous_friction: np.ndarray
    gravity: np.ndarray  # in-plane (g_x, g_y) in the base frame
    joint_range: np.ndarray  # (3, 2)
    tau_nom: float
    elbow_sign: int

    @classmethod
    def from_cell(cls, cell, robot: str = "left") -> "ArmParameters":
        a = cell.params["arm"]
        _, rot = cell.base_pose(robot)
        g_table = np.asarray(cell.model.opt.gravity, float)
        g_base = rot.T @ g_table
        return cls(
            link_lengths=np.asarray(a["link_lengths"], float),
            link_masses=np.asarray(a["link_masses"], float),
            link_com=np.asarray(a["link_com"], float),
            link_izz=np.asarray(a["link_izz"], float),
            armature=np.asarray(a.get("armature", [0, 0, 0]), float),
            viscous_friction=np.asarray(a.get("viscous_friction", [0, 0, 0]), float),
            gravity=np.array([g_base[0], g_base[1]]),
            joint_range=np.asarray(a["joint_range"], float),
            tau_nom=float(a["tau_nom"]),
            elbow_sign=int(a["elbow_sign"]),
        )

    def to_dict(self) -> dict:
        return {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, d: dict) -> "ArmParameters":
        return cls(**{k: (np.asarray(v, float) if isinstance(v, list) else v) for k, v in d.items()})

    def q2_bounds(self, spec: MotionSpec) -> tuple[float, float]:
        lo, hi = self.joint_range[1] + np.array([spec.joint_margin, -spec.joint_margin])
        if self.elbow_sign > 0:
            return max(lo, spec.elbow_margin), hi
        return lo, min(hi, -spec.elbow_margin)

    def joint_bounds(self, spec: MotionSpec) -> np.ndarray:
        b = self.joint_range + np.array([spec.joint_margin, -spec.joint_margin])
        b[1] = self.q2_bounds(spec)
        return b


@dataclass
class Samples:
    """A two-phase motion sampled at times ``t (n,)``: task ``x, xd, xdd`` and joint
    ``q, qd, qdd, tau``, each ``(n, 3)``."""

    t: np.ndarray
    x: np.ndarray
    xd: np.ndarray
    xdd: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray

    FIELDS = ("t", "x", "xd", "xdd", "q", "qd", "qdd", "tau")

    def index_of(self, t: float) -> int:
        """Index of the sample at time ``t`` (raises if there is none within 1e-9 s)."""
        i = int(np.argmin(np.abs(self.t - t)))
        if abs(self.t[i] - t) > 1e-9:
            raise ValueError(f"no sample at t = {t}")
        return i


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


# ---------------------------------------------------------------------- closed-form model
# The same formulas serve numpy (vectorised over leading axes) and CasADi SX (scalars):
# ``m`` is the math namespace (numpy or casadi) providing cos/sin.
def _constants(p: ArmParameters):
    l, ms, r, i = p.link_lengths, p.link_masses, p.link_com, p.link_izz
    alpha = (
        i[0] + ms[0] * r[0] ** 2 + (ms[1] + ms[2]) * l[0] ** 2,
        i[1] + ms[1] * r[1] ** 2 + ms[2] * l[1] ** 2,
        i[2] + ms[2] * r[2] ** 2,
    )
    beta = ((ms[1] * r[1] + ms[2] * l[1]) * l[0], ms[2] * r[2] * l[1], ms[2] * r[2] * l[0])
    gamma = (ms[0] * r[0] + (ms[1] + ms[2]) * l[0], ms[1] * r[1] + ms[2] * l[1], ms[2] * r[2])
    return [float(v) for v in alpha], [float(v) for v in beta], [float(v) for v in gamma]


def forward_kinematics(l, q, m=np):
    """(x, y, phi) of the paddle centre; ``q`` a sequence of the three joint angles."""
    a1, a12 = q[0], q[0] + q[1]
    a123 = a12 + q[2]
    return (
        l[0] * m.cos(a1) + l[1] * m.cos(a12) + l[2] * m.cos(a123),
        l[0] * m.sin(a1) + l[1] * m.sin(a12) + l[2] * m.sin(a123),
        a123,
    )


def jacobian_inverse_times(l, q, v, m=np):
    """``J(q)^-1 v`` in closed form (rows as in ``kinematic_bounds.jacobian_inverse_interval``):

    row 1 = [c12, s12, l3 s3] / (l1 s2)
    row 2 = -[l1 c1 + l2 c12, l1 s1 + l2 s12, l3 (l1 s23 + l2 s3)] / (l1 l2 s2)
    row 3 = [c1, s1, l2 s2 + l3 s23] / (l2 s2)"""
    l1, l2, l3 = l
    c1, s1 = m.cos(q[0]), m.sin(q[0])
    c12, s12 = m.cos(q[0] + q[1]), m.sin(q[0] + q[1])
    s2, s3, s23 = m.sin(q[1]), m.sin(q[2]), m.sin(q[1] + q[2])
    r1 = (c12 * v[0] + s12 * v[1] + l3 * s3 * v[2]) / (l1 * s2)
    r2 = -((l1 * c1 + l2 * c12) * v[0] + (l1 * s1 + l2 * s12) * v[1] + l3 * (l1 * s23 + l2 * s3) * v[2]) / (
        l1 * l2 * s2
    )
    r3 = (c1 * v[0] + s1 * v[1] + (l2 * s2 + l3 * s23) * v[2]) / (l2 * s2)
    return r1, r2, r3


def jdot_qd(l, q, qd, m=np):
    """``Jdot(q, qd) qd`` = (-sum l_i cos(theta_i) w_i^2, -sum l_i sin(theta_i) w_i^2, 0),
    theta_i / w_i the absolute link angles / angular velocities."""
    th = (q[0], q[0] + q[1], q[0] + q[1] + q[2])
    w = (qd[0], qd[0] + qd[1], qd[0] + qd[1] + qd[2])
    ax = -(l[0] * m.cos(th[0]) * w[0] ** 2 + l[1] * m.cos(th[1]) * w[1] ** 2 + l[2] * m.cos(th[2]) * w[2] ** 2)
    ay = -(l[0] * m.sin(th[0]) * w[0] ** 2 + l[1] * m.sin(th[1]) * w[1] ** 2 + l[2] * m.sin(th[2]) * w[2] ** 2)
    return ax, ay, 0.0 * w[0]


def task_to_joint(l, q, xd, xdd, m=np):
    """(qd, qdd) of the joint motion through ``q`` with task velocity/acceleration xd, xdd:
    ``qd = J^-1 xd``, ``qdd = J^-1 (xdd - Jdot qd)`` (the arm is square, eq. 26)."""
    qd = jacobian_inverse_times(l, q, xd, m)
    a = jdot_qd(l, q, qd, m)
    qdd = jacobian_inverse_times(l, q, (xdd[0] - a[0], xdd[1] - a[1], xdd[2] - a[2]), m)
    return qd, qdd


def inverse_dynamics(p: ArmParameters, q, qd, qdd, m=np):
    """``tau = M(q) qdd + C(q, qd) qd + G(q) + B qd`` (eq. 21) of the planar 3R arm in closed
    form -- the formulas of :mod:`volley_planner.bounds.arm_dynamics` (see its docstring), written
    once more for CasADi symbols; armature on the diagonal of M, viscous friction B."""
    (a1, a2, a3), (b12, b23, b13), gam = _constants(p)
    ar, bv = p.armature, p.viscous_friction
    gx, gy = float(p.gravity[0]), float(p.gravity[1])
    c2, c3, c23 = m.cos(q[1]), m.cos(q[2]), m.cos(q[1] + q[2])
    s2, s3, s23 = m.sin(q[1]), m.sin(q[2]), m.sin(q[1] + q[2])
    m33 = a3 + ar[2]
    m23 = a3 + b23 * c3
    m22 = a2 + a3 + 2 * b23 * c3 + ar[1]
    m13 = a3 + b23 * c3 + b13 * c23
    m12 = a2 + a3 + b12 * c2 + 2 * b23 * c3 + b13 * c23
    m11 = a1 + a2 + a3 + 2 * b12 * c2 + 2 * b23 * c3 + 2 * b13 * c23 + ar[0]
    w1 = qd[0]
    w2 = w1 + qd[1]
    w3 = w2 + qd[2]
    t3 = b23 * s3 * qd[2] * (w2 + w3)
    h1 = -b12 * s2 * qd[1] * (w1 + w2) - t3 - b13 * s23 * (qd[1] + qd[2]) * (w1 + w3)
    h2 = (b12 * s2 + b13 * s23) * w1 * w1 - t3
    h3 = b13 * s23 * w1 * w1 + b23 * s3 * w2 * w2
    th1, th2, th3 = q[0], q[0] + q[1], q[0] + q[1] + q[2]
    p3 = gam[2] * (gx * m.sin(th3) - gy * m.cos(th3))
    p2 = gam[1] * (gx * m.sin(th2) - gy * m.cos(th2))
    p1 = gam[0] * (gx * m.sin(th1) - gy * m.cos(th1))
    g3 = p3
    g2 = p2 + g3
    g1 = p1 + g2
    return (
        m11 * qdd[0] + m12 * qdd[1] + m13 * qdd[2] + h1 + g1 + bv[0] * qd[0],
        m12 * qdd[0] + m22 * qdd[1] + m23 * qdd[2] + h2 + g2 + bv[1] * qd[1],
        m13 * qdd[0] + m23 * qdd[1] + m33 * qdd[2] + h3 + g3 + bv[2] * qd[2],
    )


def _cols(a):
    a = np.asarray(a, float)
    return a[..., 0], a[..., 1], a[..., 2]


def inverse_kinematics(p: ArmParameters, x) -> np.ndarray:
    """Vectorised closed-form IK (``PlanarArm.inverse``) on the configured elbow branch,
    ``(n, 3)`` task samples -> ``(n, 3)`` joint angles. NaN where out of reach."""
    l1, l2, l3 = p.link_lengths
    x = np.atleast_2d(np.asarray(x, float))
    wx, wy = x[:, 0] - l3 * np.cos(x[:, 2]), x[:, 1] - l3 * np.sin(x[:, 2])
    c2 = (wx * wx + wy * wy - l1 * l1 - l2 * l2) / (2 * l1 * l2)
    with np.errstate(invalid="ignore"):
        q2 = p.elbow_sign * np.arccos(np.where(np.abs(c2) <= 1.0, c2, np.nan))
    q1 = np.arctan2(wy, wx) - np.arctan2(l2 * np.sin(q2), l1 + l2 * np.cos(q2))
    return np.stack([q1, q2, x[:, 2] - q1 - q2], -1)


def joint_samples(p: ArmParameters, t, x, xd, xdd) -> Samples:
    """The joint motion and torques of the task motion (x, xd, xdd) sampled at ``t``."""
    q = inverse_kinematics(p, x)
    qd, qdd = task_to_joint(p.link_lengths, _cols(q), _cols(xd), _cols(xdd))
    qd, qdd = np.stack(qd, -1), np.stack(qdd, -1)
    tau = np.stack(inverse_dynamics(p, _cols(q), _cols(qd), _cols(qdd)), -1)
    return Samples(
        np.asarray(t, float), np.asarray(x, float), np.asarray(xd, float), np.asarray(xdd, float), q, qd, qdd, tau
    )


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
    x = np.stack(forward_kinematics(l, _cols(q)), -1)
    jqd = np.stack(jacobian_times(l, _cols(q), _cols(qd)), -1)
    jqdd = np.stack(jacobian_times(l, _cols(q), _cols(qdd)), -1)
    xdd = jqdd + np.stack(jdot_qd(l, _cols(q), _cols(qd)), -1)
    tau = np.stack(inverse_dynamics(p, _cols(q), _cols(qd), _cols(qdd)), -1)
    return Samples(t, x, jqd, xdd, q, qd, qdd, tau)


def jacobian_times(l, q, v, m=np):
    """``J(q) v``: task velocity of the joint velocity ``v``."""
    a1, a12 = q[0], q[0] + q[1]
    a123 = a12 + q[2]
    s1, s12, s123 = l[0] * m.sin(a1), l[1] * m.sin(a12), l[2] * m.sin(a123)
    c1, c12, c123 = l[0] * m.cos(a1), l[1] * m.cos(a12), l[2] * m.cos(a123)
    return (
        -(s1 + s12 + s123) * v[0] - (s12 + s123) * v[1] - s123 * v[2],
        (c1 + c12 + c123) * v[0] + (c12 + c123) * v[1] + c123 * v[2],
        v[0] + v[1] + v[2],
    )


# ---------------------------------------------------------------------- the NLP
IPOPT_OPTIONS = {
    "ipopt.print_level": 0,
    "ipopt.sb": "yes",
    "print_time": False,
    "ipopt.tol": 1e-10,
    "ipopt.acceptable_tol": 1e-8,
    "ipopt.max_iter": 1000,
    "ipopt.linear_solver": "mumps",
    "ipopt.hessian_approximation": "exact",
}


def _gauss_legendre(n: int):
    s, w = np.polynomial.legendre.leggauss(n)
    return 0.5 * (s + 1.0), 0.5 * w


@dataclass
class _Layout:
    n_knots: int
    n_points: int

    def __post_init__(self):
        k = self.n_knots
        self.x = slice(0, 3 * k)
        self.xd = slice(3 * k, 6 * k)
        self.xdd = slice(6 * k, 9 * k)
        self.q = slice(9 * k, 9 * k + 3 * self.n_points)
        self.size = 9 * k + 3 * self.n_points


def _point_times(grid: np.ndarray, nodes: np.ndarray) -> np.ndarray:
    """Evaluation points: the knots, then the Gauss nodes of every interval (row-major)."""
    h = np.diff(grid)
    inner = (grid[:-1, None] + h[:, None] * nodes[None, :]).ravel()
    return np.r_[grid, inner]


def solve_optimal_motion(
    spec: MotionSpec,
    cell=None,
    robot: str = "left",
    params: ArmParameters | None = None,
    bounds_subdivisions: int = 2,
    ipopt_options: dict | None = None,
    max_refinements: int = 3,
) -> OptimalMotion:
    """Solve the two-phase optimal control problem of Sec. V-D for ``spec`` (module docstring).

    ``params`` (or ``cell`` + ``robot``; default: the default cell's left arm) give the arm.
    Returns an :class:`OptimalMotion`; check ``stats.success`` (IPOPT's verdict) -- a failed
    solve still returns the last iterate, for diagnosis.

    The torque limit is a collocation constraint (knots and Gauss nodes); when the 1 ms
    samples still exceed tau_nom in between, the point limit is tightened by the excess and
    the NLP solved again, at most ``max_refinements`` times (DirCol's refinement of the
    constraint grid, done here on the limit instead of the grid so the grid stays fixed)."""
    import casadi as ca

    if params is None:
        if cell is None:
            from volley_description import load_cell

            cell = load_cell()
        params = ArmParameters.from_cell(cell, robot)
    p = params
    l = [float(v) for v in p.link_lengths]
    grid = spec.grid()
    K = grid.size - 1
    h = np.diff(grid)
    nodes, weights = _gauss_legendre(GAUSS_NODES)
    t_pts = _point_times(grid, nodes)
    lay = _Layout(K + 1, t_pts.size)

    w = ca.SX.sym("w", lay.size)
    X = ca.reshape(w[lay.x], 3, K + 1)  # column k = knot k
    XD = ca.reshape(w[lay.xd], 3, K + 1)
    XDD = ca.reshape(w[lay.xdd], 3, K + 1)
    Q = ca.reshape(w[lay.q], 3, lay.n_points)

    # one evaluation point: FK residual and inverse-dynamics torque (eq. 21)
    qs, xs, xds, xdds = (ca.SX.sym(n, 3) for n in ("q", "x", "xd", "xdd"))
    fk = forward_kinematics(l, [qs[i] for i in range(3)], ca)
    qd, qdd = task_to_joint(l, [qs[i] for i in range(3)], [xds[i] for i in range(3)], [xdds[i] for i in range(3)], ca)
    tau = inverse_dynamics(p, [qs[i] for i in range(3)], qd, qdd, ca)
    point = ca.Function("point", [qs, xs, xds, xdds], [ca.vertcat(*fk) - xs, ca.vertcat(*tau), ca.vertcat(*qd)])

    # x_o at the Gauss nodes: cubic with linear acceleration on each interval
    x0, v0, a0, a1 = X[:, :K], XD[:, :K], XDD[:, :K], XDD[:, 1:]
    hr = ca.repmat(ca.DM(h).T, 3, 1)
    jerk = (a1 - a0) / hr
    px, pxd, pxdd = [X], [XD], [XDD]
    for s in nodes:
        tt = hr * float(s)
        px.append(x0 + v0 * tt + a0 * tt**2 / 2 + jerk * tt**3 / 6)
        pxd.append(v0 + a0 * tt + jerk * tt**2 / 2)
        pxdd.append(a0 + jerk * tt)

    # column order of Q: the knots, then interval-major Gauss nodes (see _point_times)
    def order(parts):
        return ca.horzcat(parts[0], *[ca.horzcat(*[parts[1 + g][:, k] for g in range(GAUSS_NODES)]) for k in range(K)])

    res, taus, qds = point.map(lay.n_points)(Q, order(px), order(pxd), order(pxdd))
    # defects: the cubic of interval k ends in knot k+1 (position and velocity; the
    # acceleration is continuous by construction) -> x_o is a C^2 cubic spline
    defect_x = X[:, 1:] - (x0 + v0 * hr + (2 * a0 + a1) * hr**2 / 6)
    defect_v = XD[:, 1:] - (v0 + (a0 + a1) * hr / 2)
    wq = (h[:, None] * weights[None, :]).ravel()  # quadrature weights, interval-major
    tau_nodes = taus[:, K + 1 :]
    cost = ca.sum2(ca.sum1(tau_nodes**2) * ca.DM(wq).T)

    n_res = 3 * lay.n_points
    n_eq = n_res + 6 * K
    tau_max = p.tau_nom - spec.tau_margin
    parts = [ca.vec(res), ca.vec(defect_x), ca.vec(defect_v), ca.vec(taus)]
    lbg = [np.zeros(n_eq), np.full(3 * lay.n_points, -tau_max)]
    ubg = [np.zeros(n_eq), np.full(3 * lay.n_points, tau_max)]
    if spec.joint_velocity_limit is not None:
        vmax = np.tile(np.asarray(spec.joint_velocity_limit), lay.n_points)
        parts.append(ca.vec(qds))
        lbg.append(-vmax)
        ubg.append(vmax)
    g = ca.vertcat(*parts)
    lbg, ubg = np.concatenate(lbg), np.concatenate(ubg)

    # variable bounds: fixed boundary states, joint range + elbow branch on every q_j
    lbx, ubx = np.full(lay.size, -np.inf), np.full(lay.size, np.inf)
    jb = p.joint_bounds(spec)
    lbx[lay.q] = np.tile(jb[:, 0], lay.n_points)
    ubx[lay.q] = np.tile(jb[:, 1], lay.n_points)
    z = np.zeros(3)
    for k, xv, vv in ((0, spec.rest, z), (spec.hit_index, spec.hit, spec.hit_velocity), (K, spec.rest, z)):
        for sl, val in ((lay.x, xv), (lay.xd, vv)):
            idx = np.arange(sl.start + 3 * k, sl.start + 3 * k + 3)
            lbx[idx] = ubx[idx] = np.asarray(val, float)
    if spec.zero_rest_acceleration:
        for k in (0, K):
            idx = np.arange(lay.xdd.start + 3 * k, lay.xdd.start + 3 * k + 3)
            lbx[idx] = ubx[idx] = 0.0

    # initial guess: the joint-space quintic, evaluated at the knots and the Gauss nodes
    guess = quintic_joint_motion(spec, p, t_pts)
    w0 = np.empty(lay.size)
    w0[lay.x] = guess.x[: K + 1].ravel()
    w0[lay.xd] = guess.xd[: K + 1].ravel()
    w0[lay.xdd] = guess.xdd[: K + 1].ravel()
    w0[lay.q] = guess.q.ravel()
    w0 = np.clip(w0, lbx, ubx)

    opts = dict(IPOPT_OPTIONS)
    opts.update(ipopt_options or {})
    solver = ca.nlpsol("optimal_motion", "ipopt", {"x": w, "f": cost, "g": g}, opts)
    n_tau = 3 * lay.n_points
    solve_time, iterations = 0.0, 0
    for refinement in range(max_refinements + 1):
        lbg[n_eq : n_eq + n_tau], ubg[n_eq : n_eq + n_tau] = -tau_max, tau_max
        t0 = time.perf_counter()
        sol = solver(x0=w0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        solve_time += time.perf_counter() - t0
        st = solver.stats()
        iterations += int(st.get("iter_count", -1))
        wopt = np.asarray(sol["x"], float).ravel()
        xk = wopt[lay.x].reshape(K + 1, 3)
        xdk = wopt[lay.xd].reshape(K + 1, 3)
        xddk = wopt[lay.xdd].reshape(K + 1, 3)
        pp = PiecewisePolynomial.hermite(grid, xk, xdk, xddk)
        td = dense_times(spec.t_final)
        dense = joint_samples(p, td, pp(td, 0), pp(td, 1), pp(td, 2))
        excess = float(np.abs(dense.tau).max()) - p.tau_nom
        if excess <= 0.0 or not st.get("success", False) or refinement == max_refinements:
            break
        # the limit holds at the collocation points only: tighten it by what the 1 ms
        # samples exceed tau_nom (plus 0.05 Nm) and solve again from the same initial guess
        tau_max -= excess + 0.05
    gopt = np.asarray(sol["g"], float).ravel()
    knots = joint_samples(p, grid, xk, xdk, xddk)
    ob = OriginalBounds.precompute(pp, bounds_subdivisions)
    stats = SolverStats(
        status=str(st.get("return_status", "")),
        success=bool(st.get("success", False)),
        iterations=iterations,
        cost=float(sol["f"]),
        cost_dense=integrate_cost(td, dense.tau),
        max_abs_tau=float(np.abs(dense.tau).max()),
        max_abs_qd=float(np.abs(dense.qd).max()),
        solve_time=solve_time,
        kinematic_residual=float(np.abs(gopt[:n_eq]).max()),
        tau_limit=float(tau_max),
        refinements=refinement,
    )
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
