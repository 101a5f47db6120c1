"""Tracking-error and feedback envelopes of the CT + PD loop (eq. 30 in its sound form).

Each joint's error is the output of the critically damped filter ``g(t) = t e^{-w t}``
(``1/(s + w)^2``, ``w = sqrt(k_p)``, ``K_v = 2 w``) driven by ``w_i(t) = [M_p^-1 tau_dist]_i``
(eqs. 27-29, see :mod:`torque_bounds`). For ``|w_i(t)| <= W_i(t)``, constant per grid interval,
the worst case of any output ``y = f * w`` is ``int_0^t |f(t - s)| W(s) ds``; Abel summation
gives ``sum_j (W_j - W_{j-1}) F(t - t_j)`` with the monotone ``F(x) = int_0^x |f|``, taken at
the interval end for increases and at its start for decreases (the maximum over each interval).
Three outputs are bounded that way:

* ``e``: ``f = g``, ``F(inf) = 1 / k_p`` (the steady state of a constant disturbance);
* ``ed``: ``f = g'``, ``F(inf) = 2 / (e w)``;
* the feedback acceleration ``u = -(K_p e + K_v ed)``: ``f = h = K_p g + K_v g' =
  w (2 - w t) e^{-w t}``, ``F(inf) = 1 + 2 e^{-2}`` (``U_GAIN``, about 1.27). Bounding ``u``
  as one filter output, not as ``K_p |e| + K_v |ed|`` (``1 + 4 / e``, about 2.47, times ``W``
  for a constant disturbance), keeps the cancellation between the two terms: the PD answers a
  persistent disturbance with about the disturbance itself, not twice it.

The paper's eq. 30 constants ``1/(4 k_p)`` and ``1/(e sqrt(k_p))`` are 4x and 2x smaller than
the L-inf gains above, and a constant disturbance already exceeds them; they are not used.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from volley_common import kernels
from volley_planner.bounds import intervals as ia
from volley_planner.bounds.intervals import EPS, _gamma, _up

#: ``int_0^inf |h|`` of the feedback filter ``h = w (2 - w t) e^{-w t}``
U_GAIN = 1.0 + 2.0 * float(np.exp(-2.0))


def _g_abs_integral(x: np.ndarray, w: np.ndarray) -> np.ndarray:
    """``int_0^x |s e^{-w s}| ds = (1 - (1 + w x) e^{-w x}) / w^2`` (x >= 0)."""
    u = w * x
    return (-np.expm1(-u) - u * np.exp(-u)) / (w * w)


def _gd_abs_integral(x: np.ndarray, w: np.ndarray) -> np.ndarray:
    """``int_0^x |(1 - w s) e^{-w s}| ds``: ``u e^{-u} / w`` for ``u = w x <= 1``, else
    ``(2/e - u e^{-u}) / w``."""
    u = w * x
    ue = u * np.exp(-u)
    return np.where(u <= 1.0, ue, 2.0 / np.e - ue) / w


def _h_abs_integral(x: np.ndarray, w: np.ndarray) -> np.ndarray:
    """``int_0^x |w (2 - w s) e^{-w s}| ds``: ``1 - e^{-u} + u e^{-u}`` for ``u = w x <= 2``,
    else ``1 + 2 e^{-2} - (u - 1) e^{-u}`` (dimensionless: ``u`` has the units of ``w``)."""
    u = w * x
    ex = np.exp(-u)
    return np.where(u <= 2.0, -np.expm1(-u) + u * ex, U_GAIN - (u - 1.0) * ex)


@lru_cache(maxsize=64)
def _envelope_matrices(times_bytes: bytes, omega_bytes: bytes):
    """``(Ghi_e, Glo_e, Ghi_ed, Glo_ed, Hhi, Hlo)``, each ``(3, K, K)``: for interval ``k`` and grid
    start ``j <= k``, ``G(t_{k+1} - t_j)`` (upper, rounded up) and ``G(t_k - t_j)`` (lower,
    rounded down); zero for ``j > k``."""
    t = np.frombuffer(times_bytes, float)
    w = np.frombuffer(omega_bytes, float)[:, None, None]
    k = t.size - 1
    start = t[:-1]
    hi_arg = np.maximum(t[1:, None] - start[None, :], 0.0)[None]  # (1, K, K)
    lo_arg = np.maximum(t[:-1, None] - start[None, :], 0.0)[None]
    mask = np.tril(np.ones((k, k), bool))[None]
    out = []
    pairs = ((_g_abs_integral, 1.0 / (w * w)), (_gd_abs_integral, 2.0 / (np.e * w)), (_h_abs_integral, U_GAIN))
    for fn, scale in pairs:
        margin = 64.0 * EPS * scale
        ghi = np.where(mask, fn(hi_arg, w) * (1 + 64 * EPS) + margin, 0.0)
        glo = np.where(mask, np.maximum(fn(lo_arg, w) * (1 - 64 * EPS) - margin, 0.0), 0.0)
        out += [ghi, glo]
    return tuple(out)


def _initial_error_envelope(times, omega, e0, ed0):
    """Bounds of the free response from ``|e(t_0)| <= e0``, ``|ed(t_0)| <= ed0`` on each
    interval, t_0 = ``times[0]`` (the grid may be in absolute sim time):
    ``e = e^{-wt}(e0 (1 + wt) + ed0' t)``, ``ed = e^{-wt}(ed0 (1 - wt) - w^2 e0 t)``, t = time - t_0."""
    rel = np.asarray(times, float) - float(times[0])
    a, b = rel[:-1, None], rel[1:, None]
    w = omega[None, :]
    e0 = np.asarray(e0, float)[None, :]
    ed0 = np.asarray(ed0, float)[None, :]
    decay = (1 + w * a) * np.exp(-w * a)  # (1 + wt) e^{-wt}: decreasing
    tpk = np.clip(1.0 / w, a, b)  # t e^{-wt}: max at 1/w
    te = tpk * np.exp(-w * tpk)
    e_b = e0 * decay + ed0 * te

    def c(t):  # |1 - wt| e^{-wt}
        return np.abs(1 - w * t) * np.exp(-w * t)

    t2 = np.clip(2.0 / w, a, b)
    c_max = np.maximum(np.maximum(c(a), c(b)), c(t2))
    ed_b = ed0 * c_max + w * w * e0 * te
    return e_b * (1 + 64 * EPS), ed_b * (1 + 64 * EPS)


def tracking_error_bounds(times, w_bound, gains, initial_error=None):
    """Sound per-interval bounds ``(ebar, edbar)`` (K, 3) of ``|e|`` and ``|ed|`` for
    ``edd + K_v ed + K_p e = w``, ``|w_i| <= w_bound[k, i]`` on interval ``k``, zero initial
    error unless ``initial_error = (|e(0)|, |ed(0)|)`` is given (see module docstring)."""
    if kernels.compiled():
        from volley_planner.bounds import torque_kernels

        return torque_kernels.tracking_error_bounds(times, w_bound, gains, initial_error)
    times = np.asarray(times, float)
    wb = np.asarray(w_bound, float)
    ghi_e, glo_e, ghi_d, glo_d, _, _ = _envelope_matrices(times.tobytes(), gains.omega.tobytes())
    dw = np.diff(wb, axis=0, prepend=0.0).T[:, :, None]  # (3, K, 1)
    pos, neg = np.maximum(dw, 0.0), np.minimum(dw, 0.0)
    k = wb.shape[0]
    fl = 1.0 + 2.0 * _gamma(k + 1)
    e = ((ghi_e @ pos + glo_e @ neg)[..., 0].T) * fl + k * ia._TINY
    ed = ((ghi_d @ pos + glo_d @ neg)[..., 0].T) * fl + k * ia._TINY
    # the Abel sum is bounded by the running maximum of W times G(inf) as well
    run_max = np.maximum.accumulate(wb, axis=0) * fl * (1 + 64 * EPS)
    e = np.minimum(e, run_max / gains.kp)
    ed = np.minimum(ed, run_max * (2.0 / np.e) / gains.omega * (1 + 8 * EPS))
    e = np.maximum(e, 0.0)
    ed = np.maximum(ed, 0.0)
    if initial_error is not None:
        e0, ed0 = _initial_error_envelope(times, gains.omega, *initial_error)
        e, ed = e + e0, ed + ed0
    return _up(e), _up(ed)


def feedback_bounds(times, w_bound, gains, initial_error=None, envelopes=None) -> np.ndarray:
    """Sound per-interval bound ``(K, 3)`` of the feedback acceleration ``|K_p e + K_v ed|``
    for ``|w_i| <= w_bound[k, i]`` on interval ``k`` (module docstring), never above
    ``K_p ebar + K_v edbar``'s constant-disturbance form; with ``initial_error``, plus
    ``K_p`` and ``K_v`` times the free response's envelopes. ``envelopes``: the compiled
    path's ``envelope_kernel`` values of ``times``, if already computed (numpy caches its own)."""
    if kernels.compiled():
        from volley_planner.bounds import torque_kernels

        return torque_kernels.feedback_bounds(times, w_bound, gains, initial_error, envelopes)
    times = np.asarray(times, float)
    k = times.size - 1
    wb = np.broadcast_to(np.asarray(w_bound, float), (k, 3))
    *_, hhi, hlo = _envelope_matrices(times.tobytes(), gains.omega.tobytes())
    dw = np.diff(wb, axis=0, prepend=0.0).T[:, :, None]
    fl = 1.0 + 2.0 * _gamma(k + 1)
    u = ((hhi @ np.maximum(dw, 0.0) + hlo @ np.minimum(dw, 0.0))[..., 0].T) * fl + k * ia._TINY
    u = np.maximum(np.minimum(u, np.maximum.accumulate(wb, axis=0) * U_GAIN * fl * (1 + 64 * EPS)), 0.0)
    if initial_error is not None:
        e0, ed0 = _initial_error_envelope(times, gains.omega, *initial_error)
        u = u + _up(gains.kp * e0 + gains.kv * ed0)
    return _up(u)
