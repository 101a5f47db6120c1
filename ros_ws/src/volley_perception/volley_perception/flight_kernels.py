"""Compiled flight prediction of the puck (``flight_predictor``, paper Sec. V-A).

What it compiles: ``FlightPredictor.predict`` (the damped parabola p(t), v(t), ω(t) between
contacts, the board/net contact found by sampling the signed distances every ``sample_dt``
and bisecting the first crossing, the disc-wall impulse and the dwell at the wall),
``FlightPrediction.states_at`` / ``in_contact`` (the piecewise closed form at sample times)
and ``HittingRegion.contains`` (the elbow-branch IK over the sampled paddle angles and both
faces).

Why numba: the hit strategy predicts a flight on every evaluated mocap frame; the numpy code
makes a few hundred small array calls per prediction (one ``propagate`` + ``distances`` per
bisection step) for a few thousand flops. Loops compiled with ``@njit(cache=True)`` do the
same arithmetic in the same order (same sampling grid, same bisection, same tie-breaks), so
they agree with numpy to rounding. The numpy code stays the reference
(``volley_common.kernels`` selects it).

Packed parameters (float64 vectors, one signature per kernel): the flight model
``model_vector`` and the hitting region ``region_vector``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_JIT = {"cache": True, "fastmath": False, "error_model": "numpy"}

# model_vector layout
G, C, CW, R, HALF_W, LENGTH, NET_H, NET_T, E, MU, DWELL, STICK = range(12)
# region_vector layout
X_LO, X_HI, Y_LO, Y_HI, BX, BY, R00, R01, R10, R11, STANDOFF, L1, L2, L3, ELBOW, Q_LO, Q_HI, MIN_SIN = (
    0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 18, 21
)  # fmt: skip
FLIGHT, CONTACT = 0, 1


def model_vector(m) -> np.ndarray:
    """A ``FlightModel``'s constants in the layout above."""
    return np.array([m.g, m.c, m.c_w, m.r, m.half_w, m.length, m.net_h, m.net_t, m.e, m.mu, m.dwell, m.stick])


def region_vector(reg) -> np.ndarray:
    """A ``HittingRegion``'s constants in the layout above."""
    l1, l2, l3 = (float(v) for v in reg.arm.l)
    head = [*reg.x_range, *reg.y_range, *reg.base, *np.asarray(reg.rot).ravel(), reg.standoff, l1, l2, l3]
    return np.array([*head, float(reg.arm.elbow_sign), *reg.q_lo, *reg.q_hi, reg.min_sin_q2], float)


@njit(**_JIT)
def propagate(s, dt, m):
    """``FlightModel.propagate`` of state ``s (5,)`` by ``dt``: (x, y, vx, vy, ω)."""
    c, g = m[C], m[G]
    w = s[4] * math.exp(-m[CW] * dt)
    if c > 1e-9:
        ect = math.exp(-c * dt)
        vinf_y = -g / c
        vx = (s[2] - 0.0) * ect + 0.0
        vy = (s[3] - vinf_y) * ect + vinf_y
        x = s[0] + (s[2] - 0.0) * (1.0 - ect) / c + 0.0 * dt
        y = s[1] + (s[3] - vinf_y) * (1.0 - ect) / c + vinf_y * dt
        return x, y, vx, vy, w
    return s[0] + s[2] * dt + 0.0, s[1] + s[3] * dt + 0.5 * -g * dt * dt, s[2] + 0.0, s[3] + -g * dt, w


@njit(**_JIT)
def position(s, dt, m):
    """The position part of :func:`propagate` (the contact search needs no spin)."""
    c = m[C]
    if c > 1e-9:
        ect = math.exp(-c * dt)
        vinf_y = -m[G] / c
        x = s[0] + (s[2] - 0.0) * (1.0 - ect) / c + 0.0 * dt
        return x, s[1] + (s[3] - vinf_y) * (1.0 - ect) / c + vinf_y * dt
    return s[0] + s[2] * dt + 0.0, s[1] + s[3] * dt + 0.5 * -m[G] * dt * dt


@njit(**_JIT)
def distance(x, y, m, k):
    """Signed distance of the puck centre (x, y) to obstacle ``k`` (``FlightModel.distances``)."""
    r = m[R]
    if k == 0:
        return x + m[HALF_W] - r
    if k == 1:
        return m[HALF_W] - r - x
    if k == 2:
        return y - r
    if k == 3:
        return m[LENGTH] - r - y
    qx = abs(x) - m[NET_T] / 2
    qy = abs(y - m[NET_H] / 2) - m[NET_H] / 2
    outside = math.hypot(max(qx, 0.0), max(qy, 0.0))
    return outside + min(max(qx, qy), 0.0) - r


@njit(**_JIT)
def _distance_at(s, t, m, k):
    x, y = position(s, t, m)
    return distance(x, y, m, k)


@njit(**_JIT)
def _bisect(s, lo, hi, m, k):
    """The first touch of obstacle ``k`` in [lo, hi] to 1e-7 s (``_first_contact``)."""
    while hi - lo > 1e-7:
        mid = 0.5 * (lo + hi)
        if _distance_at(s, mid, m, k) < 0.0:
            hi = mid
        else:
            lo = mid
    return hi


@njit(**_JIT)
def first_contact(s, horizon, skip, m, h):
    """``FlightPredictor._first_contact``: (dt, obstacle) of the first wall contact within
    ``horizon``, obstacle -1 for none. The samples of ``np.linspace(0, horizon, n)``, scanned
    in time order; an obstacle the puck starts inside counts once it is out."""
    n = max(2, int(math.ceil(horizon / h)) + 1)
    step = horizon / (n - 1)
    inside = np.zeros(5, np.bool_)
    for k in range(5):
        d0 = _distance_at(s, 0.0, m, k)
        if d0 < 0.0:
            if k != skip and _distance_at(s, 1e-6, m, k) < d0:
                return 0.0, k
            inside[k] = True
    for j in range(1, n):
        tj = horizon if j == n - 1 else j * step
        x, y = position(s, tj, m)
        best_t, best_k = math.inf, -1
        for k in range(5):
            d = distance(x, y, m, k)
            if inside[k]:
                if d >= 0.0:
                    inside[k] = False
            elif d < 0.0:
                t_prev = (j - 1) * step
                hit = _bisect(s, t_prev, tj, m, k)
                if best_k < 0 or hit < best_t:
                    best_t, best_k = hit, k
        if best_k >= 0:
            return best_t, best_k
    return 0.0, -1


@njit(**_JIT)
def wall_normal(k, x, y, m):
    """``FlightModel.normal``: the outward normal of obstacle ``k`` at (x, y)."""
    if k == 0:
        return 1.0, 0.0
    if k == 1:
        return -1.0, 0.0
    if k == 2:
        return 0.0, 1.0
    if k == 3:
        return 0.0, -1.0
    qx, qy = abs(x) - m[NET_T] / 2, abs(y - m[NET_H] / 2) - m[NET_H] / 2
    if qx > 0 and qy > 0:
        nx = math.copysign(qx, x)
        norm = math.sqrt(nx * nx + qy * qy)
        return nx / norm, qy / norm
    if qx >= qy:
        return math.copysign(1.0, x), 0.0
    return 0.0, 1.0


@njit(**_JIT)
def wall_impulse(vx, vy, w, nx, ny, m):
    """``disc_wall_impulse`` with the model's restitution, friction and κ: (v'x, v'y, ω')."""
    tx, ty = -ny, nx
    vn, vt = vx * nx + vy * ny, vx * tx + vy * ty
    if vn >= 0.0:
        return vx, vy, w
    jn = -(1.0 + m[E]) * vn
    slip = vt - w * m[R]
    jt = -math.copysign(min(m[MU] * jn, m[STICK] * abs(slip) / 3.0), slip) if m[MU] > 0 else 0.0
    return vx + jn * nx + jt * tx, vy + jn * ny + jt * ty, w - 2.0 * jt / m[R]


@njit(**_JIT)
def predict_flight(s0, t0, horizon, m, h, max_bounces):
    """``FlightPredictor.predict``: the segments (t0, t1, s0 (5,), kind, normal (2,), v_t
    mean) and bounces (t, obstacle, normal, before (5,), after (5,)) of the flight from
    ``s0`` at ``t0``, their counts, whether the puck settled, and the end time.
    ``segs (S, 10)`` rows: t0, t1, s0 x 5, kind, nx, ny, then v_t mean in column 10."""
    segs = np.zeros((2 * max_bounces + 2, 11))
    bnc = np.zeros((max_bounces + 1, 15))  # t, k, nx, ny, before x 5, after x 5, (pad)
    s = s0.copy()
    t, t_end, last, ns, nb, settled = t0, t0 + horizon, -1, 0, 0, False
    while t < t_end:
        dt_c, k = first_contact(s, t_end - t, last, m, h)
        if k < 0:
            ns = _segment(segs, ns, t, t_end, s, FLIGHT, 0.0, 0.0, 0.0)
            break
        before = np.array(propagate(s, dt_c, m))
        tc = t + dt_c
        ns = _segment(segs, ns, t, tc, s, FLIGHT, 0.0, 0.0, 0.0)
        nx, ny = wall_normal(k, before[0], before[1], m)
        vx, vy, w = wall_impulse(before[2], before[3], before[4], nx, ny, m)
        after = np.array([before[0], before[1], vx, vy, w])
        tx, ty = -ny, nx
        bnc[nb, 0], bnc[nb, 1], bnc[nb, 2], bnc[nb, 3] = tc, k, nx, ny
        bnc[nb, 4:9], bnc[nb, 9:14] = before, after
        nb += 1
        if nb >= max_bounces or (vx * nx + vy * ny) < 0.02:
            settled = True
            ns = _segment(segs, ns, tc, t_end, after, CONTACT, nx, ny, 0.0)
            t_end = max(tc, t_end)
            break
        if m[DWELL] > 0:
            v_t_mean = 0.5 * ((before[2] * tx + before[3] * ty) + (vx * tx + vy * ty))
            t1 = min(tc + m[DWELL], t_end)
            ns = _segment(segs, ns, tc, t1, after, CONTACT, nx, ny, v_t_mean)
            after[0] += tx * v_t_mean * (t1 - tc)
            after[1] += ty * v_t_mean * (t1 - tc)
            tc = t1
        s, t, last = after, tc, k
    return segs[:ns].copy(), bnc[:nb].copy(), settled, t_end


@njit(**_JIT)
def _segment(segs, i, t0, t1, s, kind, nx, ny, v_t_mean):
    segs[i, 0], segs[i, 1] = t0, t1
    segs[i, 2:7] = s
    segs[i, 7], segs[i, 8], segs[i, 9], segs[i, 10] = kind, nx, ny, v_t_mean
    return i + 1


@njit(**_JIT)
def states_at(segs, t_lo, t_hi, times, m):
    """``FlightPrediction.states_at``: (N, 5) states at ``times`` clipped to [t_lo, t_hi]; the
    segment of a time is the last one starting at or before it (searchsorted right - 1)."""
    out = np.empty((times.size, 5))
    n_seg = segs.shape[0]
    for i in range(times.size):
        t = min(max(times[i], t_lo), t_hi)
        j = 0
        while j + 1 < n_seg and segs[j + 1, 0] <= t:
            j += 1
        dt = t - segs[j, 0]
        s = segs[j, 2:7]
        if segs[j, 7] == FLIGHT:
            out[i, 0], out[i, 1], out[i, 2], out[i, 3], out[i, 4] = propagate(s, dt, m)
        else:  # dwell at the wall: tangential drift only
            tx, ty = -segs[j, 9], segs[j, 8]
            out[i, 0] = s[0] + dt * tx * segs[j, 10]
            out[i, 1] = s[1] + dt * ty * segs[j, 10]
            out[i, 2:] = s[2:]
    return out


@njit(**_JIT)
def in_contact(segs, times):
    """``FlightPrediction.in_contact``: whether each time lies in a dwell segment."""
    out = np.zeros(times.size, np.bool_)
    for i in range(times.size):
        for j in range(segs.shape[0]):
            if segs[j, 7] == CONTACT and segs[j, 0] <= times[i] < segs[j, 1]:
                out[i] = True
    return out


@njit(**_JIT)
def wrap(a):
    """``wrap_angle`` of a float: into [-π, π)."""
    return (a + math.pi) % (2 * math.pi) - math.pi


@njit(**_JIT)
def ik(x, y, phi, rp):
    """``HittingRegion.ik`` of one base-frame task pose: (q1, q2, q3, ok)."""
    l1, l2, l3 = rp[L1], rp[L2], rp[L3]
    wx, wy = x - l3 * math.cos(phi), y - l3 * math.sin(phi)
    c2 = (wx * wx + wy * wy - l1 * l1 - l2 * l2) / (2 * l1 * l2)
    reach = abs(c2) <= 1.0
    q2 = rp[ELBOW] * math.acos(min(max(c2, -1.0), 1.0))
    q1 = math.atan2(wy, wx) - math.atan2(l2 * math.sin(q2), l1 + l2 * math.cos(q2))
    q3 = wrap(phi - q1 - q2)
    ok = reach and rp[Q_LO] <= q1 <= rp[Q_HI] and rp[Q_LO + 1] <= q2 <= rp[Q_HI + 1]
    ok = ok and rp[Q_LO + 2] <= q3 <= rp[Q_HI + 2] and abs(math.sin(q2)) >= rp[MIN_SIN]
    return q1, q2, q3, ok


@njit(**_JIT)
def _reaches(bx, by, side, phi, rp):
    """Whether the paddle at angle ``phi`` with face ``side`` touches the puck at base-frame
    (bx, by) within the IK's limits."""
    k = rp[STANDOFF] * side
    return ik(bx - k * -math.sin(phi), by - k * math.cos(phi), phi, rp)[3]


@njit(**_JIT)
def contains(xy, rp, phis):
    """``HittingRegion.contains`` of centres ``xy (N, 2)``: inside the ranges and some paddle
    angle of ``phis`` with either face reachable. "Some" does not depend on the order tried,
    so each point tries first the (face, angle) that reached the point before."""
    out = np.zeros(xy.shape[0], np.bool_)
    last_side, last_j = 1.0, -1
    for i in range(xy.shape[0]):
        x, y = xy[i, 0], xy[i, 1]
        if not (rp[X_LO] <= x <= rp[X_HI] and rp[Y_LO] <= y <= rp[Y_HI]):
            continue
        dx, dy = x - rp[BX], y - rp[BY]
        bx, by = dx * rp[R00] + dy * rp[R10], dx * rp[R01] + dy * rp[R11]
        if last_j >= 0 and _reaches(bx, by, last_side, phis[last_j], rp):
            out[i] = True
            continue
        for side in (1.0, -1.0):
            for j in range(phis.size):
                if _reaches(bx, by, side, phis[j], rp):
                    out[i], last_side, last_j = True, side, j
                    break
            if out[i]:
                break
    return out


def warm_up() -> int:
    """Runs each kernel once on tiny inputs (compiles, or loads numba's cache); their count."""
    m = np.array([1.0, 0.05, 0.05, 0.035, 1.2, 1.6, 0.35, 0.02, 0.8, 0.2, 0.009, 0.5])
    segs, _, _, _ = predict_flight(np.array([0.5, 0.5, 1.0, 0.5, 0.0]), 0.0, 0.5, m, 0.002, 30)
    states_at(segs, 0.0, 0.5, np.array([0.1, 0.2]), m)
    in_contact(segs, np.array([0.1, 0.2]))
    rp = np.array([-1.0, -0.1, 0.1, 1.5, -1.4, 0.8, 1, 0, 0, 1, 0.04, 0.5, 0.5, 0.3, 1, -3, -3, -3, 3, 3, 3, 0.2])
    contains(np.array([[-0.5, 0.5]]), rp, np.linspace(-np.pi, np.pi, 4, endpoint=False))
    return 4


KERNELS = (predict_flight, states_at, in_contact, contains)
