"""The tracking error of the sampled control loop itself: CT + PD every ``dt`` with the torque
held in between, on a plant integrated by semi-implicit Euler (MuJoCo's ``implicitfast``).

The certificate of Sec. IV-C (``torque_bounds``) bounds the error of the continuous-time loop
``ë + K_v ė + K_p e = w``, which with an exact model and no disturbance is zero. The cell's
loop is not continuous: the controller samples the state and the reference every 1 ms and the
simulator steps

    v_{k+1} = v_k + dt (M_k + dt D)^-1 (tau_k - N_k),    q_{k+1} = q_k + dt v_{k+1},

(``D`` the joint damping, taken implicitly). With the exact model ``tau_k - N_k = M_k a_k``,
``a_k = qdd_d(t_k) - K_p e_k - K_v ė_k``, so per joint the error obeys the linear recursion

    ė_{k+1} = ė_k - dt (K_p e_k + K_v ė_k) + r^v_k,     e_{k+1} = e_k + dt ė_{k+1} + r^p_k,
    r^v_k = dt qdd_d(t_k) - (qd_d(t_{k+1}) - qd_d(t_k)) + dt delta_k,
    r^p_k = dt qd_d(t_{k+1}) - (q_d(t_{k+1}) - q_d(t_k)),
    delta_k = -dt (M_k + dt D)^-1 D qdd_d(t_k)            (the implicit damping),

driven by the sampled reference alone. ``r^p`` is about ``dt^2 qdd_d / 2`` a step: the arm
runs ahead of its reference, and the loop settles where the PD terms cancel,
``ė ~ -dt qdd_d / 2`` and ``e ~ K_v dt qdd_d / (2 K_p)`` (0.2-2 mrad in the cell's swings),
so ``u = -K_p e - K_v ė`` stays small while ``e`` and ``ė`` do not. That is why this part is
predicted, not bounded: an interval bound of ``|e|`` and ``|ė|`` alone would let
``|u| <= K_p |e| + K_v |ė|`` be ~``K_v dt |qdd_d|`` (up to 15 rad/s^2 here), several Nm of
torque margin; the prediction keeps ``u`` at what it is (a few hundredths of a Nm).

:func:`sampled_loop_error` runs the recursion on the planner's 1 ms samples (the same
samples the trajectory message is cut from) with ``scipy.signal.lfilter`` (the recursion as
a second-order difference equation in ``e``; a Python loop over 300-700 steps would cost
milliseconds). :meth:`LoopError.on_grid` takes, per interval of a bound grid, the hull of
the predicted ``e, ė, u`` over the samples from the last one at or before the interval's
start to the first one at or after its end, widened by ``relative_margin`` of its magnitude
plus ``absolute_margin``. The hull of two neighbouring samples covers the controller's sample
between them: a plan's start is on the 1 ms grid that ends at its hit time, not necessarily on
the simulator's, and the recursion shifted by a fraction of a step is the same recursion on
the shifted reference. The torque bounds add these offsets to ``[q] = [q_d] + [e]``,
``[qd]`` and ``[u]`` (superposition: the continuous certificate bounds what disturbances,
mass errors and the inherited initial error add to it).

Three more things the cell's loop does, all in the recursion: the controller tracks its
quintic interpolation of the trajectory points (``point_period``: :func:`hermite_reference`
gives the reference terms, and ``u`` becomes the whole acceleration it adds to ``qdd_d``); a
plan starts from the loop state the plan in force predicts at its start (``initial``,
:meth:`LoopError.state_at`, after a plan's end the held arm's free response); and the
controller takes a plan over at its next whole-millisecond step, so the old reference
acceleration acts that fraction of a step longer (``qdd_before``).

Against MuJoCo (the cell's arm, CT + PD on the Pinocchio model, a smooth 2 s joint motion,
``volley_planner/test/test_sampled_loop.py``) the prediction is within 3e-4 of the error's
own size; what is left is the ``u`` part of ``delta_k`` (dropped above, 0.1 % of ``u`` in
steady tracking, 2.4e-3 of ``ė`` after a large initial error) and rounding. The margins are
for that and for floating point; they are not a proof, as the continuous certificate is not
a proof for the sampled loop either: this module is the model of the loop the cell runs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.signal import lfilter, lfiltic

from volley_common import kernels
from volley_planner.bounds import loop_kernels
from volley_planner.bounds.intervals import Interval


@dataclass(frozen=True)
class SampledLoop:
    """The controller's period ``dt`` (s); ``point_period``: the trajectory message's point
    spacing (s; the controller tracks the quintic Hermite interpolant through the points,
    :func:`point_indices`), None when it gets every sample; ``sim_grid``: the controller
    steps at whole multiples of ``dt`` of sim time (the simulator's steps); whether the plant takes its joint
    damping implicitly (MuJoCo ``implicitfast``/``implicit``); the widening of the predicted
    offsets (``relative_margin`` of their magnitude plus ``absolute_margin``)."""

    dt: float = 1e-3
    point_period: float | None = None
    sim_grid: bool = True
    implicit_damping: bool = True
    relative_margin: float = 0.05
    absolute_margin: float = 1e-9

    def __post_init__(self):
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"the sampled loop's dt must be > 0 s, got {self.dt}")
        if self.point_period is not None and not (np.isfinite(self.point_period) and self.point_period >= self.dt):
            raise ValueError(f"the sampled loop's point_period must be >= dt ({self.dt} s), got {self.point_period}")
        if not (self.relative_margin >= 0 and self.absolute_margin >= 0):
            raise ValueError("the sampled loop's margins must be >= 0")


@dataclass(frozen=True)
class LoopOffsets:
    """Per interval of a bound grid: Interval (K, 3) hulls of the sampled loop's own
    ``e``, ``ė`` and PD acceleration ``u = -K_p e - K_v ė``."""

    e: Interval
    ed: Interval
    u: Interval


@dataclass(frozen=True)
class LoopError:
    """The sampled loop's predicted ``e, ed, u`` (N, 3) at the samples ``t`` (N,), from the
    given error at ``t[0]`` (default zero); ``kp, kv``: the gains it was run with;
    ``qdd_ref`` (N, 3): the acceleration the controller commands as reference there (its
    interpolation; 0 at the last sample, where it holds)."""

    t: np.ndarray
    e: np.ndarray
    ed: np.ndarray
    u: np.ndarray
    loop: SampledLoop
    kp: np.ndarray
    kv: np.ndarray
    qdd_ref: np.ndarray | None = None

    def _nearest(self, t: float) -> int | None:
        """Index of the sample nearest ``t``, or None after the last one (plus dt/2)."""
        if t > self.t[-1] + 0.5 * self.loop.dt:
            return None
        return int(np.clip(np.rint((t - self.t[0]) / self.loop.dt), 0, self.t.size - 1))

    def reference_acceleration_at(self, t: float) -> np.ndarray:
        """The reference acceleration the controller commands at ``t`` under this plan (the
        nearest sample; 0 after the end, holding)."""
        i = self._nearest(t)
        return np.zeros(3) if self.qdd_ref is None or i is None else self.qdd_ref[i].copy()

    def state_at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Predicted ``(e, ė)`` at ``t``: at the nearest sample within the plan; after its
        last sample the controller holds the last point (zero velocity and acceleration), so
        the discrete loop's free response from there; before the first, the first."""
        i = self._nearest(t)
        if i is not None:
            return self.e[i].copy(), self.ed[i].copy()
        dt = self.loop.dt
        steps = int(np.rint((t - self.t[-1]) / dt))
        e, ed = np.empty(3), np.empty(3)
        for j in range(3):
            kp, kv = self.kp[j], self.kv[j]
            a = np.array([[1.0 - dt * dt * kp, dt * (1.0 - dt * kv)], [-dt * kp, 1.0 - dt * kv]])
            e[j], ed[j] = np.linalg.matrix_power(a, steps) @ np.array([self.e[-1, j], self.ed[-1, j]])
        return e, ed

    def on_grid(self, grid_times) -> LoopOffsets:
        """The hulls per interval of ``grid_times`` (module docstring), widened."""
        t = self.t
        g = np.asarray(grid_times, float)
        # last sample at or before each grid time, and the first at or after it
        a = np.clip(np.searchsorted(t, g + 1e-12, side="right") - 1, 0, t.size - 1)
        b = np.clip(np.searchsorted(t, g - 1e-12, side="left"), 0, t.size - 1)
        if kernels.compiled():
            return self._on_grid_compiled(a, b)
        out = []
        for x in (self.e, self.ed, self.u):
            lo = _window_reduce(np.minimum, x, a, b)
            hi = _window_reduce(np.maximum, x, a, b)
            pad = self.loop.relative_margin * np.maximum(np.abs(lo), np.abs(hi)) + self.loop.absolute_margin
            out.append(Interval(lo - pad, hi + pad))
        return LoopOffsets(*out)

    def _on_grid_compiled(self, a: np.ndarray, b: np.ndarray) -> LoopOffsets:
        """:meth:`on_grid` by ``loop_kernels.window_hulls`` (the same hulls and widening)."""
        a, b = a.astype(np.int64), b.astype(np.int64)
        rel, absolute = float(self.loop.relative_margin), float(self.loop.absolute_margin)
        hulls = [loop_kernels.window_hulls(_f64(x), a, b, rel, absolute) for x in (self.e, self.ed, self.u)]
        return LoopOffsets(*(Interval(h[0], h[1]) for h in hulls))


def _f64(a) -> np.ndarray:
    """``a`` as the C-contiguous float64 array the kernels take (no copy if it is one)."""
    return np.ascontiguousarray(a, dtype=np.float64)


def _window_reduce(op, x: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``op`` over the rows ``a[i] .. b[i + 1]`` of ``x`` for every interval i (``a``, ``b``
    non-decreasing, ``a[i] <= b[i] <= a[i] + 1``): the segments ``[a[i], a[i+1])`` by
    ``reduceat``, then the rows ``a[i+1]`` and ``b[i+1]``."""
    starts, ends = a[:-1], a[1:]
    seg = op.reduceat(x, starts, axis=0)
    # reduceat gives x[starts[i]] where starts[i] >= starts[i+1]; the last segment runs to the
    # end of x, so it is recomputed on its own
    seg[-1] = op.reduce(x[starts[-1] : ends[-1] + 1], axis=0)
    return op(op(seg, x[ends]), x[b[1:]])


def point_indices(t: np.ndarray, t_hit: float, period: float, dt: float = 1e-3) -> np.ndarray:
    """Indices of the 1 ms samples ``t`` sent as trajectory points: every ``period`` from the
    start, the sample before the hit and the hit (the acceleration jumps at t_hit, Sec. III:
    the jump only spoils one 1 ms segment) and the final sample."""
    step = max(1, int(round(period / dt)))
    h = int(np.argmin(np.abs(t - t_hit)))
    extra = [len(t) - 1] + ([h, max(h - 1, 0)] if abs(t[h] - t_hit) < 1e-9 else [])
    return np.union1d(np.arange(0, len(t), step, dtype=np.int64), np.array(extra, dtype=np.int64))


#: power coefficients (u^0 .. u^5, u = s / h) of the quintic Hermite basis of
#: (p0, h v0, h^2 a0, p1, h v1, h^2 a1): the controller's quintic_hermite_coefficients
_HERMITE = np.array(
    [
        [1, 0, 0, -10, 15, -6],
        [0, 1, 0, -6, 8, -3],
        [0, 0, 0.5, -1.5, 1.5, -0.5],
        [0, 0, 0, 10, -15, 6],
        [0, 0, 0, -4, 7, -3],
        [0, 0, 0, 0.5, -1, 0.5],
    ]
)


_HERMITE_C = np.ascontiguousarray(_HERMITE, dtype=np.float64)


@lru_cache(maxsize=16)
def _hermite_weights(n: int):
    """Weights (n-1, 6) of the basis and of its first and second u-derivatives at the
    samples u = j / n, j = 1 .. n-1, strictly inside a segment of n steps."""
    u = np.arange(1, n)[:, None] / n
    k = np.arange(6)
    powers = u**k
    d1 = k * u ** np.maximum(k - 1, 0)
    d2 = k * (k - 1) * u ** np.maximum(k - 2, 0)
    return powers @ _HERMITE.T, d1 @ _HERMITE.T, d2 @ _HERMITE.T


def hermite_reference(t, q, qd, qdd, idx) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """What the controller tracks at the samples ``t`` (every dt): the quintic Hermite
    interpolant through the points ``idx`` (position, velocity, acceleration exact at the
    points; the controller's ``volley_control.reference``). The segments of one length are
    evaluated together, as fixed weights of their end points (a gather and Horner per sample
    cost more than the rest of the loop's prediction)."""
    t = np.asarray(t, float)
    if kernels.compiled():
        qi, qdi, qddi = loop_kernels.hermite_reference(
            _f64(t), _f64(q), _f64(qd), _f64(qdd), np.asarray(idx, np.int64), _HERMITE_C
        )
        return qi, qdi, qddi
    qi, qdi, qddi = q.copy(), qd.copy(), qdd.copy()
    idx = np.asarray(idx)
    steps = np.diff(idx)
    for n in np.unique(steps[steps > 1]):
        seg = np.flatnonzero(steps == n)
        i0, i1 = idx[seg], idx[seg + 1]
        h = (t[i1] - t[i0])[:, None]
        ends = np.stack([q[i0], h * qd[i0], h * h * qdd[i0], q[i1], h * qd[i1], h * h * qdd[i1]], axis=1)
        w0, w1, w2 = _hermite_weights(int(n))
        at = (i0[:, None] + np.arange(1, n)[None, :]).ravel()
        h = h[:, None]
        qi[at] = (w0 @ ends).reshape(-1, 3)
        qdi[at] = ((w1 @ ends) / h).reshape(-1, 3)
        qddi[at] = ((w2 @ ends) / (h * h)).reshape(-1, 3)
    return qi, qdi, qddi


def sampled_loop_error(
    t,
    q,
    qd,
    qdd,
    gains,
    dyn,
    loop: SampledLoop = SampledLoop(),
    t_hit: float | None = None,
    initial=None,
    qdd_before=None,
) -> LoopError:
    """The recursion of the module docstring on the certified samples ``t (N,)`` (every
    ``loop.dt``; a last sample off that spacing is dropped), ``q, qd, qdd (N, 3)``;
    ``gains``: :class:`torque_bounds.PDGains`; ``dyn``: :class:`arm_dynamics.ArmDynamics`
    (its mass matrix and viscous friction for the implicit damping). With
    ``loop.point_period`` the controller tracks :func:`hermite_reference` through the points
    of :func:`point_indices` (``t_hit`` needed): the error stays relative to the certified
    samples, and ``u`` is the whole acceleration offset the controller adds to ``qdd_d``,
    ``qdd_i - qdd_d + K_p (q_i - q_d) + K_v (qd_i - qd_d) - K_p e - K_v ė``. ``initial``:
    the loop's ``(e, ė)`` at ``t[0]`` (the current plan's prediction there,
    :meth:`LoopError.state_at`), default zero. ``qdd_before``: the reference acceleration
    the controller commanded just before ``t[0]`` (the plan in force; 0 at rest): the new
    plan starts on the 1 ms grid that ends at its hit, while the controller steps at whole
    multiples of ``dt`` of sim time (``loop.sim_grid``), so it takes the new plan over
    ``phi = ceil(t0 / dt) dt - t0`` later and the old acceleration acts that much longer:
    the loop starts ``(qdd_before - qdd_i(t0)) phi`` off in velocity (and ``phi^2 / 2`` of it
    in position) against the new reference, 15 mrad/s at a motion switch in a juggle run.
    The recursion then runs on the plan's samples, ``phi`` ahead of the controller's (the
    hull of neighbouring samples in :meth:`LoopError.on_grid` covers that shift)."""
    t = np.asarray(t, float)
    dt = loop.dt
    q, qd, qdd = (np.asarray(v, float) for v in (q, qd, qdd))
    kp, kv = np.asarray(gains.kp, float), np.asarray(gains.kv, float)
    qddi, ff = _interpolant_offset(t, q, qd, qdd, kp, kv, loop, t_hit)
    n = t.size
    if n >= 2 and abs((t[-1] - t[-2]) - dt) > 1e-9:
        n -= 1  # tf appended off the 1 ms grid: no controller sample
    q, qd, qdd, qddi, ff = q[:n], qd[:n], qdd[:n], qddi[:n], ff[:n]
    if kernels.compiled():
        return _loop_error_compiled(t[:n], q, qd, qdd, qddi, ff, kp, kv, dyn, loop, initial, qdd_before)
    e = np.zeros((n, 3))
    ed = np.zeros((n, 3))
    e0, ed0 = _initial_error(t, qddi, loop, initial, qdd_before)
    e[0], ed[0] = e0, ed0
    if n >= 2:
        rp, rv = _step_residuals(q, qd, qdd, qddi, ff, dyn, loop)
        e[1:], ed[1:] = _error_recursion(rp, rv, e0, ed0, kp, kv, dt)
    u = ff - (kp * e + kv * ed)
    qdd_ref = qddi.copy()
    qdd_ref[-1] = 0.0  # the controller holds the last point
    return LoopError(t[:n], e, ed, u, loop, kp, kv, qdd_ref)


def _loop_error_compiled(t, q, qd, qdd, qddi, ff, kp, kv, dyn, loop: SampledLoop, initial, qdd_before) -> LoopError:
    """:func:`sampled_loop_error` after the interpolant by ``loop_kernels.loop_error``."""
    e0, ed0 = _initial_error(t, qddi, loop, initial, qdd_before)
    damping = np.broadcast_to(np.asarray(dyn.viscous_friction, float), (3,))
    implicit = bool(loop.implicit_damping and np.any(damping))
    mass = np.stack([np.asarray(v, float) for v in (dyn.alpha, dyn.beta, dyn.armature)] + [damping])
    e, ed, u = loop_kernels.loop_error(
        *(_f64(v) for v in (q, qd, qdd, qddi, ff, kp, kv, e0, ed0)), float(loop.dt), mass, implicit
    )
    qdd_ref = qddi.copy()
    qdd_ref[-1] = 0.0  # the controller holds the last point
    return LoopError(t, e, ed, u, loop, kp, kv, qdd_ref)


def _interpolant_offset(t, q, qd, qdd, kp, kv, loop: SampledLoop, t_hit):
    """The reference acceleration the controller tracks and ``ff``, what its interpolant
    through the points adds to qdd_d (zero without ``loop.point_period``)."""
    if loop.point_period is not None and t.size >= 2:
        if t_hit is None:
            raise ValueError("the sampled loop with a point_period needs t_hit (the points around the hit)")
        qi, qdi, qddi = hermite_reference(t, q, qd, qdd, point_indices(t, t_hit, loop.point_period, loop.dt))
        ff = (qddi - qdd) + kp * (qi - q) + kv * (qdi - qd)  # what the interpolant adds to qdd_d
    else:
        qddi, ff = qdd, np.zeros_like(qdd)
    return qddi, ff


def _initial_error(t, qddi, loop: SampledLoop, initial, qdd_before):
    """``(e, ė)`` at ``t[0]``: ``initial`` (default zero) plus the late take-over of the
    new plan (``qdd_before``, see :func:`sampled_loop_error`)."""
    dt = loop.dt
    e0, ed0 = (
        (np.zeros(3), np.zeros(3))
        if initial is None
        else (np.asarray(initial[0], float), np.asarray(initial[1], float))
    )
    if qdd_before is not None and loop.sim_grid and t.size:
        phi = math.ceil(t[0] / dt - 1e-6) * dt - t[0]
        jump = np.asarray(qdd_before, float) - qddi[0]
        e0, ed0 = e0 + jump * (0.5 * phi * phi), ed0 + jump * phi
    return e0, ed0


def _step_residuals(q, qd, qdd, qddi, ff, dyn, loop: SampledLoop):
    """Per step k: what the sampled step misses of the samples in position (``rp``) and
    velocity (``rv``, with the simulator's implicit damping)."""
    dt = loop.dt
    n = q.shape[0]
    rp = dt * qd[1:] - (q[1:] - q[:-1])
    rv = dt * (qdd[:-1] + ff[:-1]) - (qd[1:] - qd[:-1])
    if loop.implicit_damping and np.any(dyn.viscous_friction):
        # delta_k = -dt (M_k + dt D)^-1 D qdd_k, with (M + dt D)^-1 D (smooth in q) from
        # every 5th sample, interpolated linearly (a 3x3 solve per sample costs ~0.25 ms)
        damping = np.asarray(dyn.viscous_friction, float)
        at = np.arange(0, n - 1, 5)
        at = at if at[-1] == n - 2 else np.append(at, n - 2)
        m = dyn.mass_matrix(q[at]) + dt * np.diag(damping)
        k = np.linalg.solve(m, np.broadcast_to(np.diag(damping), m.shape))  # (P, 3, 3)
        steps = np.arange(n - 1)
        kk = np.stack([np.interp(steps, at, k[:, i, j]) for i in range(3) for j in range(3)], -1)
        rv = rv - dt * dt * (kk.reshape(-1, 3, 3) @ qddi[:-1, :, None])[..., 0]
    return rp, rv


def _error_recursion(rp, rv, e0, ed0, kp, kv, dt):
    """The linear error recursion driven by the residuals, per joint as an IIR filter from
    ``(e_0, ė_0)``: ``(e, ė)`` at the samples 1..n-1."""
    c = 1.0 - dt * kv
    s = rp + dt * rv
    s[1:] -= c * rp[:-1]
    e = np.empty((rp.shape[0], 3))
    for j in range(3):
        den = [1.0, -(2.0 - dt * kv[j] - dt * dt * kp[j]), c[j]]
        # past outputs y[-1] = e_0, y[-2] = e_{-1} = e_0 - dt ė_0 (ė_0 = (e_0 - e_{-1}) / dt)
        zi = lfiltic([1.0], den, [e0[j], e0[j] - dt * ed0[j]])
        e[:, j] = lfilter([1.0], den, s[:, j], zi=zi)[0]
    e_prev = np.concatenate((e0[None, :], e[:-1]))
    return e, (e - e_prev - rp) / dt
