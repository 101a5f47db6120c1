"""Compiled tracking-error and torque bounds (eqs. 27-39): the per-interval work of
``torque_bounds.torque_bounds_mixed`` (eqs. 38-39) and ``torque_bounds_analytic``
(eqs. 31-33) as loops over the K intervals, compiled with numba.

What: the reference boxes shifted by the sampled loop's error (``torque_bounds._Setup``), [M]
on the hypothesis box, ``W = |M_p^-1 tau_dist|`` from the Rohn enclosure (eqs. 38-39) or
from adj/det (eq. 31), the tracking-error bounds (eq. 30 in its sound form: the Abel sum of the
disturbance steps against the monotone ``G_i``, as a loop over the intervals instead of the
``(3, K, K)`` envelope matrices times vectors) and the torque form of eq. 32 with eq. 33
(``[M]([qdd_d] + [u]) + [N]([q], [qd]) + [tau_ext_c]``). Without a disturbance (the node's
default: sampled loop on, zero disturbance, no contact) everything runs in one kernel call.

Why numba: the numpy path costs ~1.2 ms per call for ~100-350 intervals, nearly all of it
per-call overhead of a few hundred small numpy calls; the loops here do the same arithmetic on
scalars (``@njit(cache=True)``, machine code cached on disk).

Soundness: the same expressions and outward rounding as the numpy code (see
:mod:`dynamics_kernels`); the Abel sum adds the a-priori bound ``gamma_{n+4} sum |terms|``
of its ``n`` products. The numpy functions stay the reference (``kernels.use("numpy")``).
The certificate loop (``_certified_errors``) is mirrored step by step in Python around the
kernels; contact, persistent disturbance, mass uncertainty and initial error all run here
(their few small per-call pieces, e.g. ``_Setup``, ``d_total``, stay numpy).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from volley_planner.bounds import dynamics_kernels as dk
from volley_planner.bounds import torque_bounds as tb
from volley_planner.bounds.dynamics_kernels import EPS, inner, TINY, contiguous, iadd, imul, mag, mn, mx, row3, up
from volley_planner.bounds.error_envelopes import U_GAIN
from volley_planner.bounds.intervals import _new, _up

_JIT = dict(cache=True, fastmath=False, nogil=True, error_model="numpy")
SQRT3_UP = float(np.sqrt(3.0) * (1 + 2 * EPS))
TWO_OVER_E = 2.0 / math.e


# ---------------------------------------------------------------------- per interval
@inner
def reference_row(kin, loop, has_loop, refs, k):
    """Row ``k`` of the reference boxes (``_Setup``): ``refs`` (10, K, 3) = lo/hi of [q_d],
    [theta_d], [qd_d], [omega_d], [qdd_d] (``kin`` (10, K, 3), the same order), shifted by the
    loop's ``e``, ``ed``, ``u`` (``loop`` (6, K, 3), lo/hi each) when ``has_loop``; the
    absolute angles/velocities by the cumulative sums of ``e``, ``ed`` (``_CUM``)."""
    if not has_loop:
        for r in range(10):
            for i in range(3):
                refs[r, k, i] = kin[r, k, i]
        return
    for r, src in ((0, 0), (4, 2), (8, 4)):  # q + e, qd + ed, qdd + u
        for i in range(3):
            refs[r, k, i], refs[r + 1, k, i] = iadd(
                kin[r, k, i], kin[r + 1, k, i], loop[src, k, i], loop[src + 1, k, i]
            )
    for r, src in ((2, 0), (6, 2)):  # theta + cumsum(e), omega + cumsum(ed)
        e0 = (loop[src, k, 0], loop[src + 1, k, 0])
        e1 = (loop[src, k, 1], loop[src + 1, k, 1])
        e2 = (loop[src, k, 2], loop[src + 1, k, 2])
        c = (
            dk.lm1(e0[0], e0[1], dk.G5),
            dk.lm2(e0[0], e0[1], e1[0], e1[1], dk.G5),
            dk.lm3(1.0, 1.0, 1.0, e0[0], e0[1], e1[0], e1[1], e2[0], e2[1], dk.G5),
        )
        for i in range(3):
            refs[r, k, i], refs[r + 1, k, i] = iadd(kin[r, k, i], kin[r + 1, k, i], c[i][0], c[i][1])


@inner
def box_row(refs, r, k, e):
    """``[ref] + [-e, e]`` (``_Setup.q_box``/``qd_box``) of row ``k``: box ``r`` and box
    ``r + 2`` widened by ``cumsum(e) (1 + 4 eps)``; ``e`` three floats."""
    c0 = e[0] * (1 + 4 * EPS)
    c1 = (e[0] + e[1]) * (1 + 4 * EPS)
    c2 = ((e[0] + e[1]) + e[2]) * (1 + 4 * EPS)
    box = (
        iadd(refs[r, k, 0], refs[r + 1, k, 0], -e[0], e[0]),
        iadd(refs[r, k, 1], refs[r + 1, k, 1], -e[1], e[1]),
        iadd(refs[r, k, 2], refs[r + 1, k, 2], -e[2], e[2]),
    )
    wide = (
        iadd(refs[r + 2, k, 0], refs[r + 3, k, 0], -c0, c0),
        iadd(refs[r + 2, k, 1], refs[r + 3, k, 1], -c1, c1),
        iadd(refs[r + 2, k, 2], refs[r + 3, k, 2], -c2, c2),
    )
    return box, wide


@inner
def torque_row(refs, k, m_lo, m_hi, e, ed, u, ext, p):
    """Eq. 32 with eq. 33 on interval ``k``: ``[M]([qdd_d] + [u]) + [N]([q], [qd]) +
    [tau_ext_c]`` (``_torque_analytic_form``); ``e, ed, u``: three floats each (``u`` the
    feedback radius, ``torque_bounds.feedback_radius``), ``ext``: three (lo, hi) pairs;
    returns three (lo, hi) pairs."""
    q, theta = box_row(refs, 0, k, e)
    qd, omega = box_row(refs, 4, k, ed)
    n = dk.nonlinear_row(q, qd, omega, theta, p)
    u0, u1, u2 = u
    a = (
        iadd(refs[8, k, 0], refs[9, k, 0], -u0, u0),
        iadd(refs[8, k, 1], refs[9, k, 1], -u1, u1),
        iadd(refs[8, k, 2], refs[9, k, 2], -u2, u2),
    )
    return (
        matvec_row(m_lo, m_hi, k, a, n[0], ext[0], 0),
        matvec_row(m_lo, m_hi, k, a, n[1], ext[1], 1),
        matvec_row(m_lo, m_hi, k, a, n[2], ext[2], 2),
    )


@inner
def matvec_row(m_lo, m_hi, k, a, n, ext, i):
    """Row ``i`` of ``[M][a]`` (``ia.matvec``: term by term), ``+ n``, ``+ ext``."""
    vl, vh = imul(m_lo[k, i, 0], m_hi[k, i, 0], a[0][0], a[0][1])
    pl, ph = imul(m_lo[k, i, 1], m_hi[k, i, 1], a[1][0], a[1][1])
    vl, vh = iadd(vl, vh, pl, ph)
    pl, ph = imul(m_lo[k, i, 2], m_hi[k, i, 2], a[2][0], a[2][1])
    vl, vh = iadd(vl, vh, pl, ph)
    vl, vh = iadd(vl, vh, n[0], n[1])
    return iadd(vl, vh, ext[0], ext[1])


@inner
def store3(r, lo, hi, k):
    """Three (lo, hi) pairs into row ``k`` of ``lo, hi`` (K, 3)."""
    for i in range(3):
        lo[k, i], hi[k, i] = r[i]


@inner
def mixed_w_row(m_lo, m_hi, k, d, w, c, e, cand):
    """Eq. 38: ``W_i = sqrt(3) / lambda_min sum |tau_dist|`` of interval ``k`` into
    ``w[k]``; returns the Rohn enclosure ``(lo, hi)``; ``c, e, cand`` (3, 3) scratch."""
    ll, lh = dk.rohn_row(m_lo, m_hi, k, c, e, cand)
    inv = up(SQRT3_UP / ll) if ll > 0 else np.inf
    ds = up((d[k, 0] + d[k, 1] + d[k, 2]) * (1 + 4 * EPS))
    for i in range(3):
        w[k, i] = up(inv * ds)
    return ll, lh


# ---------------------------------------------------------------------- whole grid
@inner
def stacked(arrays):
    """A tuple of equally shaped (K, 3) arrays as one (len, K, 3) array."""
    n = arrays[0].shape[0]
    out = np.empty((len(arrays), n, 3))
    for r in range(len(arrays)):
        a = arrays[r]
        for k in range(n):
            for i in range(3):
                out[r, k, i] = a[k, i]
    return out


@njit(**_JIT)
def zero_kernel(kin_arrays, loop_arrays, has_loop, p, want_lam):
    """The whole torque bound without a disturbance (zero error, no contact): reference
    boxes, [M]([q_ref]), the Rohn enclosure (if ``want_lam``) and the torque of eq. 32.
    ``kin_arrays``: the 10 (K, 3) arrays of :func:`reference_row`'s ``kin``, ``loop_arrays``
    its 6 of ``loop``. Returns ``tau_lo, tau_hi`` (K, 3) and ``lam_lo, lam_hi`` (K,)."""
    kin = stacked(kin_arrays)
    loop = stacked(loop_arrays)
    n = kin.shape[1]
    refs = np.empty((10, n, 3))
    m_lo = np.empty((n, 3, 3))
    m_hi = np.empty((n, 3, 3))
    tau_lo = np.empty((n, 3))
    tau_hi = np.empty((n, 3))
    lam_lo = np.zeros(n)
    lam_hi = np.zeros(n)
    c, e, cand = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
    z = (0.0, 0.0, 0.0)
    ext = ((0.0, 0.0), (0.0, 0.0), (0.0, 0.0))
    for k in range(n):
        reference_row(kin, loop, has_loop, refs, k)
        dk.store_mass(dk.mass_row((refs[0, k, 1], refs[1, k, 1]), (refs[0, k, 2], refs[1, k, 2]), p), m_lo, m_hi, k)
        if want_lam:
            lam_lo[k], lam_hi[k] = dk.rohn_row(m_lo, m_hi, k, c, e, cand)
        store3(torque_row(refs, k, m_lo, m_hi, z, z, z, ext, p), tau_lo, tau_hi, k)
    return tau_lo, tau_hi, lam_lo, lam_hi


@njit(**_JIT)
def reference_kernel(kin, loop, has_loop):
    """``refs`` (10, K, 3) of :func:`reference_row` for every interval."""
    n = kin.shape[1]
    refs = np.empty((10, n, 3))
    for k in range(n):
        reference_row(kin, loop, has_loop, refs, k)
    return refs


@njit(**_JIT)
def mass_on_box_kernel(refs, e, p):
    """[M] ``(K, 3, 3)`` over the hypothesis boxes ``[q_ref] + [-e, e]``."""
    n = refs.shape[1]
    m_lo = np.empty((n, 3, 3))
    m_hi = np.empty((n, 3, 3))
    for k in range(n):
        q2 = iadd(refs[0, k, 1], refs[1, k, 1], -e[k, 1], e[k, 1])
        q3 = iadd(refs[0, k, 2], refs[1, k, 2], -e[k, 2], e[k, 2])
        dk.store_mass(dk.mass_row(q2, q3, p), m_lo, m_hi, k)
    return m_lo, m_hi


@njit(**_JIT)
def torque_kernel(refs, m_lo, m_hi, e, ed, u, ext_lo, ext_hi, p):
    """Eq. 32 with eq. 33 on every interval, for certified ``e``, ``ed`` and the feedback
    radius ``u`` (K, 3)."""
    n = refs.shape[1]
    tau_lo = np.empty((n, 3))
    tau_hi = np.empty((n, 3))
    for k in range(n):
        ek = (e[k, 0], e[k, 1], e[k, 2])
        edk = (ed[k, 0], ed[k, 1], ed[k, 2])
        uk = (u[k, 0], u[k, 1], u[k, 2])
        store3(torque_row(refs, k, m_lo, m_hi, ek, edk, uk, row3(ext_lo, ext_hi, k), p), tau_lo, tau_hi, k)
    return tau_lo, tau_hi


@njit(**_JIT)
def mixed_w_kernel(m_lo, m_hi, d):
    """Eq. 38 on every interval: ``w`` (K, 3) and the Rohn enclosure ``lo, hi`` (K,)."""
    n = m_lo.shape[0]
    w = np.empty((n, 3))
    lo = np.empty(n)
    hi = np.empty(n)
    c, e, cand = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
    for k in range(n):
        lo[k], hi[k] = mixed_w_row(m_lo, m_hi, k, d, w, c, e, cand)
    return w, lo, hi


@njit(**_JIT)
def analytic_w_kernel(m_lo, m_hi, d):
    """Eq. 31 on every interval: ``w_i = sum_j mag([M^-1]_ij) d_j`` (K, 3)."""
    n = m_lo.shape[0]
    w = np.empty((n, 3))
    il, ih = dk.inverse_kernel(m_lo, m_hi)
    for k in range(n):
        for i in range(3):
            acc = mag(il[k, i, 0], ih[k, i, 0]) * d[k, 0]
            acc += mag(il[k, i, 1], ih[k, i, 1]) * d[k, 1]
            acc += mag(il[k, i, 2], ih[k, i, 2]) * d[k, 2]
            w[k, i] = up(acc * (1 + 8 * EPS))
    return w


@inner
def g_triple(u, w):
    """``(G(x), Gd(x), H(x))`` for ``u = w x`` (``error_envelopes._g_abs_integral``,
    ``_gd_abs_integral``, ``_h_abs_integral``), up to a few eps absolute (the envelope margin
    ``64 eps F(inf)`` covers it): for ``u >= 1`` ``1 - e^{-u}`` without ``expm1`` (no
    cancellation there), for ``u >= 40`` the limits ``1/w^2``, ``2/(e w)``, ``1 + 2 e^{-2}``
    (``(1 + u) e^{-u} < 2e-16`` there)."""
    if u >= 40.0:
        return 1.0 / (w * w), TWO_OVER_E / w, U_GAIN
    ex = math.exp(-u)
    ue = u * ex
    one_minus = -math.expm1(-u) if u < 1.0 else 1.0 - ex
    h = one_minus + ue if u <= 2.0 else U_GAIN - ue + ex
    return (one_minus - ue) / (w * w), (ue if u <= 1.0 else TWO_OVER_E - ue) / w, h


@njit(**_JIT)
def envelope_kernel(times, omega):
    """``F_i(t_m - t_j)`` for ``j <= m`` (3, K + 1, K): ``int_0^x |f|`` of the error (``g``),
    of its derivative (``gd``) and of the feedback acceleration (``h``) for the critically
    damped filter ``1/(s + w_i)^2``, unrounded (:func:`g_triple`)."""
    n = times.size - 1
    g = np.zeros((3, n + 1, n))
    gd = np.zeros((3, n + 1, n))
    h = np.zeros((3, n + 1, n))
    for i in range(3):
        w = omega[i]
        for m in range(n + 1):
            for j in range(min(m, n)):
                g[i, m, j], gd[i, m, j], h[i, m, j] = g_triple(w * max(times[m] - times[j], 0.0), w)
    return g, gd, h


@inner
def disturbance_steps(wb, i, pos, neg):
    """The increases ``pos`` and decreases ``neg`` of joint ``i``'s W over the intervals."""
    prev = 0.0
    for j in range(wb.shape[0]):
        dw = wb[j, i] - prev
        prev = wb[j, i]
        pos[j] = mx(dw, 0.0)
        neg[j] = mn(dw, 0.0)


@inner
def abel_term(f, i, k, j, marg, pos, neg):
    """Step ``j``'s term of the Abel sum on interval ``k`` (envelope ``f`` at the interval
    end for an increase, at its start for a decrease, each rounded outward by ``marg``) and
    its magnitude for the a-priori rounding bound."""
    t1 = (f[i, k + 1, j] * (1 + 64 * EPS) + marg) * pos[j]
    t2 = mx(f[i, k, j] * (1 - 64 * EPS) - marg, 0.0) * neg[j]
    return t1 + t2, abs(t1) + abs(t2)


@njit(**_JIT)
def tracking_kernel(g, gd, wb, omega, kp, e0, ed0, has_init):
    """Eq. 30 in its sound form (``torque_bounds.tracking_error_bounds``): per joint the Abel
    sum ``sum_j (W_j - W_{j-1}) G(.)``, ``G`` at the interval end for increases and at its
    start for decreases, capped by the running maximum of W times ``G(inf)``; plus the free
    response ``e0, ed0`` if ``has_init``. Returns ``e, ed`` (K, 3). One loop nest: the two
    error bounds share the steps and the envelope values."""
    n = wb.shape[0]
    un = EPS / 2
    fl = 1.0 + 2.0 * ((n + 1) * un / (1 - (n + 1) * un))
    e = np.empty((n, 3))
    ed = np.empty((n, 3))
    pos = np.empty(n)
    neg = np.empty(n)
    for i in range(3):
        w = omega[i]
        marg_e = 64.0 * EPS * (1.0 / (w * w))
        marg_d = 64.0 * EPS * (2.0 / (math.e * w))
        disturbance_steps(wb, i, pos, neg)
        run = -np.inf
        for k in range(n):
            se = 0.0
            sa = 0.0
            sd = 0.0
            sda = 0.0
            for j in range(k + 1):
                t, a = abel_term(g, i, k, j, marg_e, pos, neg)
                se += t
                sa += a
                t, a = abel_term(gd, i, k, j, marg_d, pos, neg)
                sd += t
                sda += a
            nt = 2 * (k + 1) + 4
            gam = nt * un / (1 - nt * un)
            run = mx(run, wb[k, i])
            rm = run * fl * (1 + 64 * EPS)
            ek = mx(mn(up(se + gam * sa) + nt * TINY, rm / kp[i]), 0.0)
            edk = mx(mn(up(sd + gam * sda) + nt * TINY, rm * TWO_OVER_E / w * (1 + 8 * EPS)), 0.0)
            if has_init:
                ek = ek + e0[k, i]
                edk = edk + ed0[k, i]
            e[k, i] = up(ek)
            ed[k, i] = up(edk)
    return e, ed


@njit(**_JIT)
def feedback_kernel(h, wb, u0, has_init):
    """``error_envelopes.feedback_bounds``: per joint the Abel sum of the disturbance steps
    against the feedback envelope ``h``, capped by the running maximum of W times
    ``U_GAIN``; plus ``u0`` (the free response's ``K_p e0 + K_v ed0``) if ``has_init``."""
    n = wb.shape[0]
    un = EPS / 2
    fl = 1.0 + 2.0 * ((n + 1) * un / (1 - (n + 1) * un))
    marg = 64.0 * EPS * U_GAIN
    u = np.empty((n, 3))
    pos = np.empty(n)
    neg = np.empty(n)
    for i in range(3):
        disturbance_steps(wb, i, pos, neg)
        run = -np.inf
        for k in range(n):
            su = 0.0
            sa = 0.0
            for j in range(k + 1):
                t, a = abel_term(h, i, k, j, marg, pos, neg)
                su += t
                sa += a
            nt = 2 * (k + 1) + 4
            gam = nt * un / (1 - nt * un)
            run = mx(run, wb[k, i])
            uk = mx(mn(up(su + gam * sa) + nt * TINY, run * U_GAIN * fl * (1 + 64 * EPS)), 0.0)
            u[k, i] = up(uk + u0[k, i]) if has_init else up(uk)
    return u


# ---------------------------------------------------------------------- Python side
def _kin_arrays(kin) -> tuple:
    """The 10 end-point arrays of [q], [theta], [qd], [omega], [qdd] (no copy if possible:
    a tuple of arrays is cheaper to pass than one stacked array is to build)."""
    return tuple(contiguous(x) for v in (kin.q, kin.theta, kin.qd, kin.omega, kin.qdd) for x in (v.lo, v.hi))


def _loop_arrays(loop, kin_arrays) -> tuple[tuple, bool]:
    if loop is None:
        return kin_arrays[:6], False
    return tuple(contiguous(x) for v in (loop.e, loop.ed, loop.u) for x in (v.lo, v.hi)), True


def _no_disturbance(dist) -> bool:
    """The configuration :func:`zero_kernel` computes whole (the numpy ``_Setup.zero`` case
    without a contact window and without a mass-matrix error)."""
    return (
        dist.contact is None
        and dist.delta_m is None
        and not np.any(dist.tau_dist)
        and (dist.initial_error is None or not np.any(dist.initial_error))
    )


def _zero(method, kin, dyn, gains, dist, loop):
    ks = _kin_arrays(kin)
    ls, has_loop = _loop_arrays(loop, ks)
    want_lam = method != "analytic"
    tau_lo, tau_hi, lam_lo, lam_hi = zero_kernel(ks, ls, has_loop, dyn.kernel_parameters, want_lam)
    z = np.zeros(tau_lo.shape)
    lam = _new(lam_lo, lam_hi) if want_lam else None
    return tb.TorqueBounds(method, kin.grid.times, _new(tau_lo, tau_hi), z, z, z, lambda_m=lam, loop=loop)


def tracking_error_bounds(times, w_bound, gains, initial_error=None, envelopes=None):
    """``torque_bounds.tracking_error_bounds`` compiled; ``envelopes``: the
    :func:`envelope_kernel` values of ``times`` if already computed."""
    times = contiguous(times)
    omega = contiguous(gains.omega)
    g, gd, _ = envelope_kernel(times, omega) if envelopes is None else envelopes
    k = times.size - 1
    wb = np.asarray(w_bound, float)
    wb = contiguous(np.broadcast_to(wb, (k, 3)) if wb.shape != (k, 3) else wb)
    if initial_error is None:
        e0 = ed0 = wb
    else:
        e0, ed0 = (contiguous(x) for x in tb._initial_error_envelope(times, gains.omega, *initial_error))
    return tracking_kernel(g, gd, wb, omega, contiguous(gains.kp), e0, ed0, initial_error is not None)


def feedback_bounds(times, w_bound, gains, initial_error=None, envelopes=None):
    """``error_envelopes.feedback_bounds`` compiled; ``envelopes`` as in
    :func:`tracking_error_bounds`."""
    times = contiguous(times)
    _, _, h = envelope_kernel(times, contiguous(gains.omega)) if envelopes is None else envelopes
    k = times.size - 1
    wb = contiguous(np.broadcast_to(np.asarray(w_bound, float), (k, 3)))
    if initial_error is None:
        u0 = wb
    else:
        e0, ed0 = tb._initial_error_envelope(times, gains.omega, *initial_error)
        u0 = contiguous(_up(gains.kp * e0 + gains.kv * ed0))
    return feedback_kernel(h, wb, u0, initial_error is not None)


def _refs(setup) -> np.ndarray:
    """The reference boxes of a ``_Setup`` as :func:`reference_row` lays them out."""
    boxes = (setup.q_ref, setup.theta_ref, setup.qd_ref, setup.omega_ref, setup.acc_ref)
    return np.stack([x for v in boxes for x in (v.lo, v.hi)])


def _plant(setup, m):
    """``setup.plant_mass_matrix`` on ``(lo, hi)`` arrays."""
    if setup.dist.delta_m is None:
        return m
    mp = _new(m[0], m[1]) + tb.Interval.symmetric(setup.dist.delta_m)
    return contiguous(mp.lo), contiguous(mp.hi)


def _guess(setup, estimate):
    """The certificate's first hypothesis ``(e_g, ed_g)`` (as ``_certified_errors``)."""
    gains, init, k = setup.gains, setup.dist.initial_error, setup.times.size - 1
    d0 = setup.d_total(np.zeros((k, 3)), np.zeros((k, 3)))
    w_run = np.maximum.accumulate(estimate(d0), axis=0)
    e_g = 1.25 * w_run / gains.kp + 1e-12
    ed_g = 1.25 * w_run * (2.0 / np.e) / gains.omega + 1e-12
    if init is not None:
        e0, ed0 = tb._initial_error_envelope(setup.times, gains.omega, *init)
        e_g, ed_g = e_g + 1.25 * e0, ed_g + 1.25 * ed0
    return e_g, ed_g


def _certified_errors(setup, refs, p, w_from_mass, estimate):
    """``torque_bounds._certified_errors`` on the kernels: ``(e, ed, w, (m_lo, m_hi),
    certified, envelopes)``; ``w_from_mass((lo, hi), d)`` -> (K, 3)."""
    times, gains, init = setup.times, setup.gains, setup.dist.initial_error
    k = times.size - 1
    if setup.zero:
        z = np.zeros((k, 3))
        return z, z, z, dk.mass_kernel(refs[0], refs[1], p), True, None
    if init is not None and not np.any(setup.d_ext) and setup.dist.delta_m is None:
        e0, ed0 = tb._initial_error_envelope(times, gains.omega, *init)
        e, ed = _up(e0), _up(ed0)
        return e, ed, np.zeros((k, 3)), mass_on_box_kernel(refs, contiguous(e), p), True, None
    e_g, ed_g = _guess(setup, estimate)
    envelopes = envelope_kernel(contiguous(times), contiguous(gains.omega))
    for _ in range(8):
        m = mass_on_box_kernel(refs, contiguous(e_g), p)
        w = w_from_mass(_plant(setup, m), contiguous(setup.d_total(e_g, ed_g)))
        e, ed = tracking_error_bounds(times, w, gains, init, envelopes)
        if np.all(e < e_g) and np.all(ed < ed_g):
            return e, ed, w, m, True, envelopes
        if not (np.all(np.isfinite(e)) and np.all(np.isfinite(ed))):
            break
        e_g = np.maximum(1.5 * e, e_g) + 1e-12
        ed_g = np.maximum(1.5 * ed, ed_g) + 1e-12
    inf = np.full((k, 3), np.inf)
    return inf, inf, inf, dk.mass_kernel(refs[0], refs[1], p), False, None


def _torque(setup, refs, p, m, e, ed, w, envelopes):
    """Eq. 32 on the certified errors, with ``torque_bounds.feedback_radius``'s ``u``."""
    ext = setup.tau_ext_c
    u = tb.feedback_radius(setup, e, ed, w, envelopes)
    lo, hi = torque_kernel(refs, m[0], m[1], e, ed, contiguous(u), contiguous(ext.lo), contiguous(ext.hi), p)
    return _new(lo, hi)


def _general(method, setup):
    """Mixed or analytic bounds with a disturbance (``_certified_errors``, then eq. 32)."""
    refs, p = _refs(setup), setup.dyn.kernel_parameters
    store = {}
    if method == "mixed":
        lam_typ = setup.dyn.typical_inverse_mass[0]

        def w_from_mass(mp, d):
            w, lo, hi = mixed_w_kernel(mp[0], mp[1], d)
            store["lam"] = (lo, hi)
            return w[:, :1].copy()  # the same for every joint: (K, 1) as numpy's

        def estimate(d):
            return np.repeat(np.sqrt(3.0) / lam_typ * d.sum(axis=-1, keepdims=True), 3, axis=1)
    else:
        minv_typ = setup.dyn.typical_inverse_mass[1]

        def w_from_mass(mp, d):
            return analytic_w_kernel(mp[0], mp[1], d)

        def estimate(d):
            return d @ minv_typ.T

    e, ed, w, m, ok, envelopes = _certified_errors(setup, refs, p, w_from_mass, estimate)
    tau = _torque(setup, refs, p, m, e, ed, w, envelopes) if ok else tb._unbounded(e.shape)
    lam = None
    if method == "mixed":
        lam = _new(*(store["lam"] if "lam" in store else dk.rohn_kernel(*_plant(setup, m))))
    return tb.TorqueBounds(method, setup.times, tau, e, ed, w, lambda_m=lam, certified=ok, loop=setup.loop)


def bounds(method: str, kin, dyn, gains, disturbance, loop) -> "tb.TorqueBounds":
    """The compiled ``torque_bounds_<method>`` (``mixed`` or ``analytic``)."""
    if _no_disturbance(disturbance):
        return _zero(method, kin, dyn, gains, disturbance, loop)
    with np.errstate(all="ignore"):
        return _general(method, tb._Setup(kin, dyn, gains, disturbance, loop))


#: the bound methods with a compiled path (``torque_bounds`` dispatches these)
METHODS = ("mixed", "analytic")


def warm_up() -> int:
    """Compile (or load from numba's cache) every kernel of this module on tiny inputs;
    returns how many kernels ran (:mod:`dynamics_kernels` has its own ``warm_up``)."""
    p = np.zeros(27)
    p[21:27] = (3.0, 2.0, 1.0, 2.0, 1.0, 1.0)
    kin = np.zeros((10, 1, 3))
    loop = np.zeros((6, 1, 3))
    q = np.zeros((1, 3))
    g3 = np.ones(3)
    zero_kernel(tuple(kin), tuple(loop), True, p, True)
    refs = reference_kernel(kin, loop, True)
    m_lo, m_hi = mass_on_box_kernel(refs, q, p)
    torque_kernel(refs, m_lo, m_hi, q, q, q, q, q, p)
    mixed_w_kernel(m_lo, m_hi, q)
    analytic_w_kernel(m_lo, m_hi, q)
    g, gd, h = envelope_kernel(np.array([0.0, 0.01]), g3)
    tracking_kernel(g, gd, q, g3, g3, q, q, False)
    feedback_kernel(h, q, q, False)
    return 9
