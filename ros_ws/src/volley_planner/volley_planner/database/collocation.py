"""The NLP of :func:`optimal_motion.solve_optimal_motion`: the direct collocation transcription
described in :mod:`optimal_motion`'s module docstring, in CasADi SX, solved by IPOPT.

Decision vector: the knot states ``x_k, xd_k, xdd_k`` of the C^2 cubic task spline and the
joint angles q_j at every evaluation point (the knots, then the Gauss-Legendre nodes of every
interval). Constraints: FK(q_j) = x_o(t_j), the spline defects, |tau_i| and optionally |qd_i|
at the evaluation points (eq. 21 by :func:`arm_model.inverse_dynamics`); the boundary states and
the joint range are variable bounds.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from volley_planner.database.arm_model import ArmParameters, forward_kinematics, inverse_dynamics, task_to_joint

if TYPE_CHECKING:
    from volley_planner.bounds.samples import Samples
    from volley_planner.database.optimal_motion import MotionSpec

GAUSS_NODES = 3  # Gauss-Legendre nodes per interval (cost, path constraints)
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


@dataclass
class Collocation:
    """The transcribed NLP of one :class:`optimal_motion.MotionSpec`: its grid, layout and
    evaluation points, the IPOPT solver and the bounds of variables and constraints (the
    torque rows ``lbg[n_eq : n_eq + n_tau]`` are set per solve)."""

    grid: np.ndarray
    layout: _Layout
    t_points: np.ndarray
    n_eq: int
    solver: object
    lbx: np.ndarray
    ubx: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray

    @property
    def n_tau(self) -> int:
        return 3 * self.layout.n_points

    def initial_point(self, guess: Samples) -> np.ndarray:
        """The decision vector of ``guess`` sampled at :attr:`t_points`, within the variable bounds."""
        lay, k1 = self.layout, self.grid.size
        w0 = np.empty(lay.size)
        w0[lay.x] = guess.x[:k1].ravel()
        w0[lay.xd] = guess.xd[:k1].ravel()
        w0[lay.xdd] = guess.xdd[:k1].ravel()
        w0[lay.q] = guess.q.ravel()
        return np.clip(w0, self.lbx, self.ubx)

    def solve(self, w0: np.ndarray, tau_max: float):
        """IPOPT from ``w0`` with |tau_i| <= tau_max at the evaluation points: (solution, stats,
        seconds)."""
        self.lbg[self.n_eq : self.n_eq + self.n_tau], self.ubg[self.n_eq : self.n_eq + self.n_tau] = -tau_max, tau_max
        t0 = time.perf_counter()
        sol = self.solver(x0=w0, lbx=self.lbx, ubx=self.ubx, lbg=self.lbg, ubg=self.ubg)
        seconds = time.perf_counter() - t0
        return sol, self.solver.stats(), seconds

    def knot_states(self, sol) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``x_k, xd_k, xdd_k`` (each ``(K + 1, 3)``) of a solution."""
        lay, k1 = self.layout, self.grid.size
        wopt = np.asarray(sol["x"], float).ravel()
        return wopt[lay.x].reshape(k1, 3), wopt[lay.xd].reshape(k1, 3), wopt[lay.xdd].reshape(k1, 3)

    def kinematic_residual(self, sol) -> float:
        """Max violation of the equality constraints (FK of the q_j, spline defects)."""
        return float(np.abs(np.asarray(sol["g"], float).ravel()[: self.n_eq]).max())


def _point_function(ca, l, p: ArmParameters):
    """One evaluation point: FK residual, inverse-dynamics torque (eq. 21) and joint velocity."""
    qs, xs, xds, xdds = (ca.SX.sym(n, 3) for n in ("q", "x", "xd", "xdd"))
    fk = forward_kinematics(l, [qs[i] for i in range(3)], ca)
    qd, qdd = task_to_joint(l, [qs[i] for i in range(3)], [xds[i] for i in range(3)], [xdds[i] for i in range(3)], ca)
    tau = inverse_dynamics(p, [qs[i] for i in range(3)], qd, qdd, ca)
    return ca.Function("point", [qs, xs, xds, xdds], [ca.vertcat(*fk) - xs, ca.vertcat(*tau), ca.vertcat(*qd)])


def _spline_at_nodes(ca, X, XD, XDD, hr, nodes):
    """x_o, xd_o, xdd_o at the knots and the Gauss nodes: cubic with linear acceleration on
    each interval; lists [knots, node 1, node 2, ...] of ``(3, K)`` expressions."""
    K = X.shape[1] - 1
    x0, v0, a0, a1 = X[:, :K], XD[:, :K], XDD[:, :K], XDD[:, 1:]
    jerk = (a1 - a0) / hr
    px, pxd, pxdd = [X], [XD], [XDD]
    for s in nodes:
        tt = hr * float(s)
        px.append(x0 + v0 * tt + a0 * tt**2 / 2 + jerk * tt**3 / 6)
        pxd.append(v0 + a0 * tt + jerk * tt**2 / 2)
        pxdd.append(a0 + jerk * tt)
    return px, pxd, pxdd


def _variable_bounds(spec: MotionSpec, p: ArmParameters, lay: _Layout, K: int):
    """Fixed boundary states (rest, hit, rest; optionally zero rest accelerations), joint
    range + elbow branch on every q_j."""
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
    return lbx, ubx


def transcribe(spec: MotionSpec, p: ArmParameters, ipopt_options: dict | None = None) -> Collocation:
    """The NLP of ``spec`` on the arm ``p`` (module docstring), with IPOPT's options
    :data:`IPOPT_OPTIONS` updated by ``ipopt_options``."""
    import casadi as ca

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
    point = _point_function(ca, l, p)
    hr = ca.repmat(ca.DM(h).T, 3, 1)
    px, pxd, pxdd = _spline_at_nodes(ca, X, XD, XDD, hr, nodes)

    # column order of Q: the knots, then interval-major Gauss nodes (see _point_times)
    def order(parts):
        return ca.horzcat(parts[0], *[ca.horzcat(*[parts[1 + g][:, k] for g in range(GAUSS_NODES)]) for k in range(K)])

    res, taus, qds = point.map(lay.n_points)(Q, order(px), order(pxd), order(pxdd))
    # defects: the cubic of interval k ends in knot k+1 (position and velocity; the
    # acceleration is continuous by construction) -> x_o is a C^2 cubic spline
    x0, v0, a0, a1 = X[:, :K], XD[:, :K], XDD[:, :K], XDD[:, 1:]
    defect_x = X[:, 1:] - (x0 + v0 * hr + (2 * a0 + a1) * hr**2 / 6)
    defect_v = XD[:, 1:] - (v0 + (a0 + a1) * hr / 2)
    wq = (h[:, None] * weights[None, :]).ravel()  # quadrature weights, interval-major
    cost = ca.sum2(ca.sum1(taus[:, K + 1 :] ** 2) * ca.DM(wq).T)

    n_eq = 3 * lay.n_points + 6 * K
    tau_max = p.tau_nom - spec.tau_margin
    parts = [ca.vec(res), ca.vec(defect_x), ca.vec(defect_v), ca.vec(taus)]
    lbg = [np.zeros(n_eq), np.full(3 * lay.n_points, -tau_max)]
    ubg = [np.zeros(n_eq), np.full(3 * lay.n_points, tau_max)]
    if spec.joint_velocity_limit is not None:
        vmax = np.tile(np.asarray(spec.joint_velocity_limit), lay.n_points)
        parts.append(ca.vec(qds))
        lbg.append(-vmax)
        ubg.append(vmax)
    lbx, ubx = _variable_bounds(spec, p, lay, K)
    opts = dict(IPOPT_OPTIONS)
    opts.update(ipopt_options or {})
    solver = ca.nlpsol("optimal_motion", "ipopt", {"x": w, "f": cost, "g": ca.vertcat(*parts)}, opts)
    return Collocation(grid, lay, t_pts, n_eq, solver, lbx, ubx, np.concatenate(lbg), np.concatenate(ubg))
