"""Compiled rows of the eq. 40 hit search (``hit_search.HitStrategy.plan``, paper Sec. V-A/B).

What it compiles, per row (hit time × landing point × flight time) of the candidate grid:
the release velocity of the return (closed-form damped flight solved for v0), the net
crossing and the apex (``_flight_constraints``), the inverse impact (φ_h minimising
(ω' - ω_d)², ``impact_batch.hit_normal_batch`` / ``paddle_velocity_batch``), the base-frame
paddle pose and its elbow-branch IK, the arm's task-space inertia along the normal (μ =
m_eff / (m_eff + m_puck) with the closed-form M(q), ``HitStrategy._mass_ratio``), the paddle
speed (``_own_hit``), and for the rows left the eq. 40 terms: ω_max,opp by the manipulability
map along the return, the partner's hit ẋ_h,opp of the mirrored return, the R and K terms,
the eq. 41 database term and the own-speed tie-break (``_opponent_terms``).

Why numba: the numpy search makes some three hundred small array calls per plan (each of
tens to a few hundred rows) for a few tens of thousands of flops; one compiled loop over the
rows does the same arithmetic in the same order, so the chosen hit agrees with numpy to
rounding. The admissibility rules and the choice stay numpy (a dozen calls); the numpy steps
stay the reference (``volley_common.kernels`` selects them).

Packed parameters (float64 vectors, one signature per kernel): ``static_vector`` (the cell,
the robot, the map) and ``config_vector`` (the ``StrategyConfig`` of one plan).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from volley_perception.flight_kernels import ik, wrap

_JIT = {"cache": True, "fastmath": False, "error_model": "numpy"}

# static_vector layout
G, C, CW, R, HALF_W, LENGTH, NET_H, NET_T, E, MU, RAD, STICK, HALF_T, SIDE, BX, BY = range(16)
R00, R01, R10, R11, PUCK_MASS, LL, ALPHA, BETA, ARM, MAP_X0, MAP_Y0, MAP_CELL, K_C1, K_C2 = (
    16, 17, 18, 19, 20, 21, 24, 27, 30, 33, 34, 35, 36, 37
)  # fmt: skip
# config_vector layout
OMEGA_D, NET_CLEAR, TOP_CLEAR, BAND, BAND_LO, BAND_HI, MAX_SPEED, INERTIA, N_OPP, WR, WK, OWN_W, DB_W, USE_DB = (
    0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 12, 13, 14, 15
)  # fmt: skip
#: ``search_rows`` status: rows left, none reachable, none within the paddle speed limit
OK, NO_REACH, NO_SPEED = 0, 1, 2


def static_vector(s) -> np.ndarray:
    """A ``HitStrategy``'s constants (cell, robot, partner's map) in the layout above."""
    p, d, m = s.impact, s.dynamics, s.opp_map
    head = [s.g, s.c, s.c_w, s.r, s.half_w, s.length, s.net_h, s.net_t, p.e, p.mu, p.radius, p.stick]
    head += [p.half_thickness, s.side, *s.base, *np.asarray(s.R).ravel(), s.puck_mass, *s._link_lengths]
    tail = [*d.alpha, *d.beta, *d.armature, m.x0, m.y0, m.cell, s.k_c1, s.k_c2]
    return np.array([*head, *tail], float)


def config_vector(cfg, use_db: bool) -> np.ndarray:
    """One plan's ``StrategyConfig`` in the layout above."""
    band = cfg.apex_band
    w = cfg.resolved_weights()
    return np.array(
        [
            cfg.omega_max if cfg.mode == "competitive" else 0.0,
            cfg.net_clearance,
            cfg.top_clearance,
            float(band is not None),
            band[0] if band is not None else 0.0,
            band[1] if band is not None else 0.0,
            cfg.max_paddle_speed,
            float(cfg.arm_inertia),
            float(cfg.opponent_samples),
            *(float(v) for v in w.R),
            float(w.K),
            cfg.own_speed_weight,
            cfg.database_weight,
            float(use_db),
        ]
    )


@njit(**_JIT)
def damped(px, py, vx, vy, t, g, c):
    """``impact_batch.damped_flight`` of one row: position and velocity at ``t``."""
    if c <= 1e-9:
        return px + vx * t + 0.5 * 0.0 * t * t, py + vy * t + 0.5 * -g * t * t, vx + 0.0 * t, vy + -g * t
    e = math.exp(-c * t)
    ax, ay = 0.0 / c, -g / c
    x = px + (vx - ax) * (1.0 - e) / c + ax * t
    y = py + (vy - ay) * (1.0 - e) / c + ay * t
    return x, y, (vx - ax) * e + ax, (vy - ay) * e + ay


@njit(**_JIT)
def release(px, py, qx, qy, T, g, c):
    """``impact_batch.release_velocities`` of one row: v0 from (px, py) to (qx, qy) in T."""
    if c <= 1e-9:
        return (qx - px - 0.5 * 0.0 * T**2) / T, (qy - py - 0.5 * -g * T**2) / T
    f = (1.0 - math.exp(-c * T)) / c
    ax, ay = 0.0 / c, -g / c
    return ax + (qx - px - ax * T) / f, ay + (qy - py - ay * T) / f


@njit(**_JIT)
def hit_normal(vix, viy, win, vox, voy, omega_d, beta_max, radius):
    """``impact_batch.hit_normal_batch`` of one row: the face normal and ω' (NaN if Δv = 0)."""
    dvx, dvy = vox - vix, voy - viy
    mag = math.sqrt(dvx * dvx + dvy * dvy)
    if mag < 1e-9:
        return math.nan, math.nan, math.nan
    s = min(max((win - omega_d) * radius / (2.0 * mag), -1.0), 1.0)
    beta = min(max(math.asin(s), -beta_max), beta_max)
    theta = math.atan2(dvy, dvx) - beta
    n0, n1 = math.cos(theta), math.sin(theta)
    j_t = dvy * n0 - dvx * n1
    return n0, n1, win - 2.0 * j_t / radius


@njit(**_JIT)
def paddle_velocity(vix, viy, win, vox, voy, n0, n1, e, stick, radius, mu):
    """``impact_batch.paddle_velocity_batch`` of one row: the contact-point velocity u."""
    dvx, dvy = vox - vix, voy - viy
    t0, t1 = -n1, n0
    j_n, j_t = dvx * n0 + dvy * n1, dvx * t0 + dvy * t1
    u_n = (vix * n0 + viy * n1) + j_n / ((1.0 + e) * mu)
    u_t = (vix * t0 + viy * t1) - win * radius + 3.0 * j_t / (stick * mu)
    return u_n * n0 + u_t * t0, u_n * n1 + u_t * t1


@njit(**_JIT)
def solve3(A):
    """x with M x = b for the augmented 3×4 matrix ``A = [M | b]`` (overwritten): LU with
    partial pivoting, as LAPACK's dgesv. Returns x in ``A[:, 3]``."""
    for k in range(3):
        p = k
        for i in range(k + 1, 3):
            if abs(A[i, k]) > abs(A[p, k]):
                p = i
        if p != k:
            for j in range(4):
                A[k, j], A[p, j] = A[p, j], A[k, j]
        for i in range(k + 1, 3):
            f = A[i, k] / A[k, k]
            for j in range(k + 1, 4):
                A[i, j] -= f * A[k, j]
    for k in range(2, -1, -1):
        for j in range(k + 1, 3):
            A[k, 3] -= A[k, j] * A[j, 3]
        A[k, 3] /= A[k, k]


@njit(**_JIT)
def mass_ratio(q0, q1, q2, nb0, nb1, sv, A):
    """``HitStrategy._mass_ratio`` of one row: μ = m_eff / (m_eff + m_puck), m_eff = 1 /
    (nᵀ J_v M⁻¹ J_vᵀ n) with the closed-form M(q) of ``arm_dynamics``; ``A (3, 4)`` scratch."""
    a1, a2, a3 = sv[ALPHA], sv[ALPHA + 1], sv[ALPHA + 2]
    b12, b23, b13 = sv[BETA], sv[BETA + 1], sv[BETA + 2]
    c2, c3, c23 = math.cos(q1), math.cos(q2), math.cos(q1 + q2)
    A[2, 2] = a3 + sv[ARM + 2]
    A[1, 2] = A[2, 1] = a3 + b23 * c3
    A[1, 1] = a2 + a3 + 2 * b23 * c3 + sv[ARM + 1]
    A[0, 2] = A[2, 0] = a3 + b23 * c3 + b13 * c23
    A[0, 1] = A[1, 0] = a2 + a3 + b12 * c2 + 2 * b23 * c3 + b13 * c23
    A[0, 0] = a1 + a2 + a3 + 2 * b12 * c2 + 2 * b23 * c3 + 2 * b13 * c23 + sv[ARM]
    th0, th1 = q0, q0 + q1
    th2 = th1 + q2
    dx0, dx1, dx2 = -math.sin(th0) * sv[LL], -math.sin(th1) * sv[LL + 1], -math.sin(th2) * sv[LL + 2]
    dy0, dy1, dy2 = math.cos(th0) * sv[LL], math.cos(th1) * sv[LL + 1], math.cos(th2) * sv[LL + 2]
    a_0 = nb0 * (dx2 + dx1 + dx0) + nb1 * (dy2 + dy1 + dy0)  # nᵀ J_v, column j: sum over i >= j
    a_1 = nb0 * (dx2 + dx1) + nb1 * (dy2 + dy1)
    a_2 = nb0 * dx2 + nb1 * dy2
    A[0, 3], A[1, 3], A[2, 3] = a_0, a_1, a_2
    solve3(A)
    m_eff = 1.0 / (a_0 * A[0, 3] + a_1 * A[1, 3] + a_2 * A[2, 3])
    return m_eff / (m_eff + sv[PUCK_MASS])


@njit(**_JIT)
def to_base(x, y, sv):
    """Row vector (x, y) @ R (the table → base rotation of ``HitStrategy.R``)."""
    return x * sv[R00] + y * sv[R10], x * sv[R01] + y * sv[R11]


@njit(**_JIT)
def lookup(values, x, y, x0, y0, cell):
    """``ManipulabilityMap.__call__`` at one point (0 off the map)."""
    if not (math.isfinite(x) and math.isfinite(y)):
        return 0.0
    i = int(math.floor((x - x0) / cell))
    j = int(math.floor((y - y0) / cell))
    if 0 <= i < values.shape[0] and 0 <= j < values.shape[1]:
        return values[i, j]
    return 0.0


@njit(**_JIT)
def map_values(values, xy, x0, y0, cell):
    """``ManipulabilityMap.__call__`` at the points ``xy (N, 2)``."""
    out = np.empty(xy.shape[0])
    for i in range(xy.shape[0]):
        out[i] = lookup(values, xy[i, 0], xy[i, 1], x0, y0, cell)
    return out


@njit(**_JIT)
def flight_ok(px, py, vx, vy, T, sv, cv):
    """``_flight_constraints`` of one row: (ok, t_net, apex)."""
    g, c, r = sv[G], sv[C], sv[R]
    frac = -px / vx
    tc = -math.log1p(-c * frac) / c if c > 1e-9 else frac
    ok = math.isfinite(tc) and tc > 0 and tc < T
    _, yc, _, _ = damped(px, py, vx, vy, tc if ok else 0.0, g, c)
    ok = ok and yc - r >= sv[NET_H] + cv[NET_CLEAR]
    vy0 = max(vy, 0.0)
    ta = math.log1p(c * vy0 / g) / c if c > 1e-9 else vy0 / g
    _, ya, _, _ = damped(px, py, vx, vy, ta, g, c)
    apex = ya if vy > 0 else py
    ok = ok and apex + r <= sv[LENGTH] - cv[TOP_CLEAR]
    if cv[BAND] > 0:
        ok = ok and apex >= cv[BAND_LO] and apex <= cv[BAND_HI]
    return ok, tc, apex


@njit(**_JIT)
def own_hit(i, px, py, vin, vo, sv, cv, rp, out_x, out_q, out_xd, A):
    """``_own_hit`` of row ``i``: fills the paddle pose, joint angles and velocity; returns
    (finite normal, reachable, ω', speed). An unreachable row's velocity and speed are NaN
    (numpy computes them; nothing reads them)."""
    vix, viy, win = vin[2], vin[3], vin[4]
    n0, n1, w_out = hit_normal(vix, viy, win, vo[0], vo[1], cv[OMEGA_D], math.atan(sv[MU]), sv[RAD])
    finite = math.isfinite(n0) and math.isfinite(n1)
    phi = math.atan2(n1, n0) - sv[SIDE] * math.pi / 2
    k = sv[R] + sv[HALF_T]
    out_x[i, 0], out_x[i, 1] = to_base(px - k * n0 - sv[BX], py - k * n1 - sv[BY], sv)
    ab0, ab1 = to_base(math.cos(phi), math.sin(phi), sv)
    out_x[i, 2] = math.atan2(ab1, ab0)
    out_q[i, 0], out_q[i, 1], out_q[i, 2], reach = ik(out_x[i, 0], out_x[i, 1], out_x[i, 2], rp)
    if not (finite and reach):
        out_xd[i] = math.nan
        return finite, reach, w_out, math.nan
    mu = 1.0
    if cv[INERTIA] > 0:
        nb0, nb1 = to_base(n0, n1, sv)
        mu = mass_ratio(out_q[i, 0], out_q[i, 1], out_q[i, 2], nb0, nb1, sv, A)
    ux, uy = paddle_velocity(vix, viy, win, vo[0], vo[1], n0, n1, sv[E], sv[STICK], sv[RAD], mu)
    out_xd[i, 0], out_xd[i, 1] = to_base(ux, uy, sv)
    out_xd[i, 2] = 0.0
    return finite, reach, w_out, math.sqrt(ux * ux + uy * uy)


@njit(**_JIT)
def grid_rows(states, land_x, T, sv, cv, rp):
    """The grid of ``_return_grid`` with ``_flight_constraints`` and ``_own_hit``: row
    (h · len(land_x) + l) · len(T) + t. Returns the row arrays and a status. The rows that
    fail a constraint keep NaN in what the numpy steps compute after it (no choice reads it)."""
    H, Lx, Nt = states.shape[0], land_x.size, T.size
    N = H * Lx * Nt
    hi, ft = np.empty(N, np.int64), np.empty(N)
    p0, land, v_out = np.empty((N, 2)), np.empty((N, 2)), np.empty((N, 2))
    ok, t_net, apex, w_out, speed = np.empty(N, np.bool_), np.empty(N), np.empty(N), np.empty(N), np.empty(N)
    x_base, q, xd_base = np.empty((N, 3)), np.empty((N, 3)), np.empty((N, 3))
    any_reach = any_ok = False
    A = np.empty((3, 4))
    for h in range(H):
        for li in range(Lx):
            for ti in range(Nt):
                i = (h * Lx + li) * Nt + ti
                px, py = states[h, 0], states[h, 1]
                hi[i], ft[i], p0[i, 0], p0[i, 1], land[i, 0], land[i, 1] = h, T[ti], px, py, land_x[li], sv[R]
                v_out[i, 0], v_out[i, 1] = release(px, py, land_x[li], sv[R], T[ti], sv[G], sv[C])
                fl, t_net[i], apex[i] = flight_ok(px, py, v_out[i, 0], v_out[i, 1], T[ti], sv, cv)
                if not fl:  # its own hit is never read (numpy computes it): NaN
                    ok[i], w_out[i], speed[i] = False, math.nan, math.nan
                    x_base[i], q[i], xd_base[i] = math.nan, math.nan, math.nan
                    continue
                finite, reach, w_out[i], speed[i] = own_hit(
                    i, px, py, states[h], v_out[i], sv, cv, rp, x_base, q, xd_base, A
                )
                ok[i] = finite and reach
                any_reach = any_reach or ok[i]
                ok[i] = ok[i] and speed[i] <= cv[MAX_SPEED]
                any_ok = any_ok or ok[i]
    status = OK if any_ok else (NO_SPEED if any_reach else NO_REACH)
    return hi, p0, land, ft, v_out, ok, t_net, apex, w_out, x_base, q, speed, xd_base, status


@njit(**_JIT)
def opponent_row(i, p0, v_out, t_net, ft, w_out, sv, cv, opp):
    """``_opponent_terms`` of grid row ``i``: ω_max,opp, the partner's hit (u_x, u_y, ω_in)
    of the mirrored return and the time from the hit to it."""
    g, c, n_opp = sv[G], sv[C], int(cv[N_OPP])
    step = 1.0 / (n_opp + 1)
    m_best, t_best = -math.inf, 0.0
    for k in range(1, n_opp + 1):
        tt = t_net[i] + k * step * (ft[i] - t_net[i])
        x, y, _, _ = damped(p0[i, 0], p0[i, 1], v_out[i, 0], v_out[i, 1], tt, g, c)
        m = lookup(opp, x, y, sv[MAP_X0], sv[MAP_Y0], sv[MAP_CELL])
        if m > m_best:  # the first best (argmax)
            m_best, t_best = m, tt
    _, _, vx_best, vy_best = damped(p0[i, 0], p0[i, 1], v_out[i, 0], v_out[i, 1], t_best, g, c)
    w_in = w_out[i] * math.exp(-sv[CW] * t_best)
    mx, my = v_out[i, 0] * -1.0, v_out[i, 1] * 1.0
    n0, n1, _ = hit_normal(vx_best, vy_best, w_in, mx, my, 0.0, math.atan(sv[MU]), sv[RAD])
    ux, uy = paddle_velocity(vx_best, vy_best, w_in, mx, my, n0, n1, sv[E], sv[STICK], sv[RAD], 1.0)
    return m_best, ux, uy, w_in, t_best


@njit(**_JIT)
def database_row(x, xd, db_x, db_xd, sv):
    """The eq. 41 metric of one hit state (x_h, ẋ_h) to the nearest stored one, and the
    distance to the nearest stored hit position."""
    best_d, best_m = math.inf, math.inf
    for j in range(db_x.shape[0]):
        d0, d1, d2 = x[0] - db_x[j, 0], x[1] - db_x[j, 1], wrap(x[2] - db_x[j, 2])
        e0, e1, e2 = xd[0] - db_xd[j, 0], xd[1] - db_xd[j, 1], xd[2] - db_xd[j, 2]
        best_d = min(best_d, math.sqrt(d0 * d0 + d1 * d1))
        metric = sv[K_C1] * (e0 * e0 + e1 * e1 + e2 * e2) + sv[K_C2] * (d0 * d0 + d1 * d1 + d2 * d2)
        best_m = min(best_m, metric)
    return best_m, best_d


@njit(**_JIT)
def row_terms(sel, th_rows, p0, v_out, t_net, ft, w_out, speed, x_base, xd_base, sv, cv, opp, db_x, db_xd):
    """The eq. 40 terms of the grid rows ``sel`` (``RowTerms``): m_best, ẋ_h,opp (M, 3),
    t_partner, R, K, database, own_speed, db_distance."""
    M = sel.size
    m_best, xdot, t_partner = np.empty(M), np.empty((M, 3)), np.empty(M)
    Rt, Kt, db, own, db_d = np.empty(M), np.empty(M), np.zeros(M), np.empty(M), np.empty(M)
    for r in range(M):
        i = sel[r]
        m_best[r], xdot[r, 0], xdot[r, 1], xdot[r, 2], tt = opponent_row(i, p0, v_out, t_net, ft, w_out, sv, cv, opp)
        t_partner[r] = th_rows[r] + tt
        Rt[r] = cv[WR] * xdot[r, 0] ** 2 + cv[WR + 1] * xdot[r, 1] ** 2 + cv[WR + 2] * xdot[r, 2] ** 2
        Kt[r] = -cv[WK] * m_best[r]
        own[r] = cv[OWN_W] * speed[i] ** 2
        if cv[USE_DB] > 0:
            metric, db_d[r] = database_row(x_base[i], xd_base[i], db_x, db_xd, sv)
            db[r] = cv[DB_W] * metric
    return m_best, xdot, t_partner, Rt, Kt, db, own, db_d


def warm_up() -> int:
    """Runs each kernel once on tiny inputs (compiles, or loads numba's cache); their count."""
    sv = np.zeros(38)
    sv[[G, C, CW, R, HALF_W, LENGTH, E, MU, RAD, STICK, SIDE, R00, R11, PUCK_MASS, MAP_CELL]] = 1.0
    sv[LL : LL + 3] = sv[ALPHA : ALPHA + 3] = 0.5
    cv = np.zeros(16)
    cv[[MAX_SPEED, N_OPP, INERTIA, USE_DB]] = 5.0, 2.0, 1.0, 1.0
    rp = np.array([-1.0, -0.1, 0.1, 1.5, -1.4, 0.8, 1, 0, 0, 1, 0.04, 0.5, 0.5, 0.3, 1, -3, -3, -3, 3, 3, 3, 0.2])
    g = grid_rows(np.array([[-0.5, 0.5, 1.0, 0.0, 0.0]]), np.array([0.5]), np.array([0.8]), sv, cv, rp)
    sel = np.arange(g[0].size)
    db = np.zeros((1, 3))
    row_terms(
        sel, np.zeros(sel.size), g[1], g[4], g[6], g[3], g[8], g[11], g[9], g[12], sv, cv, np.ones((2, 2)), db, db
    )
    map_values(np.ones((2, 2)), np.zeros((1, 2)), 0.0, 0.0, 1.0)
    return 3


KERNELS = (grid_rows, row_terms, map_values)
