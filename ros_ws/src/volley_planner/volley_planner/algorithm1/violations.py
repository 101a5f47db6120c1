"""Why a candidate fails: the limits its 1 ms samples exceed (a necessary check, certain
violations) and the limits its interval bounds exceed (kinematic bounds, eqs. 22-26; torque
bounds, eqs. 32-39), each as one :class:`Reason` per bound and joint at the worst sample or
interval.
"""

from __future__ import annotations

import numpy as np

from volley_planner.algorithm1.types import JointLimits, JointTrajectorySamples, Reason
from volley_planner.bounds.kinematic_bounds import KinematicBounds
from volley_planner.bounds.torque_bounds import TorqueBounds

#: the optional kinematic limits: (bound, field of the samples / bounds, JointLimits field, unit)
_RATE_LIMITS = (
    ("joint_velocity", "qd", "velocity", "rad/s"),
    ("joint_acceleration", "qdd", "acceleration", "rad/s^2"),
)


def _on_interval(times: np.ndarray, k: int) -> dict:
    """The fields of a :class:`Reason` that place it on interval ``k`` of the grid ``times``."""
    return {"interval": k, "t_start": float(times[k]), "t_end": float(times[k + 1])}


def _joint_reason(bound, message, name, times, k, j, value, limit, sampled=False) -> Reason:
    """A reason on interval ``k`` of ``times`` for joint index ``j`` (0..2)."""
    return Reason(
        bound,
        message,
        motion_id=name,
        **_on_interval(times, k),
        joint=j + 1,
        value=float(value),
        limit=float(limit),
        sampled=sampled,
    )


def _worst_samples(out, name, t, grid, bound, excess_tj, value_tj, limit_tj, unit, what) -> None:
    """One reason per joint with excess > 0: at the sample of the largest excess."""
    for j in range(3):
        ii = np.flatnonzero(excess_tj[:, j] > 0)
        if not ii.size:
            continue
        w = ii[np.argmax(excess_tj[ii, j])]
        k = int(grid.interval_of(t[w]))
        message = (
            f"{what} of joint {j + 1} = {value_tj[w, j]:.3f} {unit} beyond "
            f"{limit_tj[w, j]:.3f} at t = {t[w]:.3f} s (sampled; violated on "
            f"[{t[ii[0]]:.3f}, {t[ii[-1]]:.3f}] s, interval {k})"
        )
        out.append(_joint_reason(bound, message, name, grid.times, k, j, value_tj[w, j], limit_tj[w, j], True))


def _out_of_reach(name: str, t: np.ndarray, bad_reach: np.ndarray, grid) -> Reason:
    ii = np.flatnonzero(bad_reach)
    k = int(grid.interval_of(t[ii[0]]))
    return Reason(
        "reach",
        f"the deformed motion leaves the workspace of the elbow branch (or is "
        f"singular) on [{t[ii[0]]:.3f}, {t[ii[-1]]:.3f}] s (sampled; first in interval {k})",
        motion_id=name,
        **_on_interval(grid.times, k),
        sampled=True,
    )


def _samples_within(js: JointTrajectorySamples, limits: JointLimits, tau_nom: float) -> bool:
    """No finite sample exceeds a limit: exactly when :func:`sample_violations` finds no excess
    > 0 (``a - b > 0`` iff ``a > b`` for floats), without its per-joint search."""
    pos = limits.position
    if (js.q > pos[:, 1]).any() or (js.q < pos[:, 0]).any():
        return False
    for _, attr, limit, _ in _RATE_LIMITS:
        lim = getattr(limits, limit)
        if lim is not None and (np.abs(getattr(js, attr)) > lim).any():
            return False
    return not (np.abs(js.tau) > tau_nom).any()


def sample_violations(name: str, js: JointTrajectorySamples, grid, limits: JointLimits, tau_nom: float) -> list[Reason]:
    """The limits the 1 ms samples exceed (reach, joint range and rates, |tau| <= tau_nom);
    ``grid``: the candidate's superimposed grid, to name the interval."""
    out = []
    t = js.t
    bad_reach = ~np.all(np.isfinite(js.q), axis=1) | ~np.all(np.isfinite(js.tau), axis=1)
    if bad_reach.any():
        return [_out_of_reach(name, t, bad_reach, grid)]
    if _samples_within(js, limits, tau_nom):
        return out  # the common case, in a few whole-array comparisons

    def add(*args):
        _worst_samples(out, name, t, grid, *args)

    pos = limits.position
    q = js.q
    up, down = q - pos[:, 1], pos[:, 0] - q
    add("joint_position", np.maximum(up, down), q, np.where(up >= down, pos[:, 1], pos[:, 0]), "rad", "angle")
    for bound, attr, limit, unit in _RATE_LIMITS:
        lim = getattr(limits, limit)
        if lim is not None:
            a = np.abs(getattr(js, attr))
            add(bound, a - lim, a, np.broadcast_to(lim, a.shape), unit, "|" + bound.split("_")[1] + "|")
    a = np.abs(js.tau)
    add("torque", a - tau_nom, a, np.full(a.shape, tau_nom), "Nm", "|tau|")
    return out


def _worst_intervals(reasons, name, times, bound, mask_kj, excess_kj, value_kj, limit, unit, what) -> None:
    """One reason per joint with a masked interval: at the interval of the largest excess."""
    k = times.size - 1
    limit_kj = np.broadcast_to(limit, mask_kj.shape)
    for j in range(3):
        mk = mask_kj[:, j]
        if not mk.any():
            continue
        ii = np.flatnonzero(mk)
        w = int(ii[np.argmax(excess_kj[ii, j])])
        message = (
            f"{what} bound of joint {j + 1} = {value_kj[w, j]:.3f} {unit} > "
            f"{limit_kj[w, j]:.3f} on interval {w} [{times[w]:.4f}, {times[w + 1]:.4f}] s "
            f"({ii.size} of {k} intervals)"
        )
        reasons.append(_joint_reason(bound, message, name, times, w, j, value_kj[w, j], limit_kj[w, j]))


def _undefined(name: str, valid: np.ndarray, times: np.ndarray) -> Reason:
    ii = np.flatnonzero(~valid)
    return Reason(
        "reach",
        f"interval inverse kinematics / J^-1 undefined (out of reach or "
        f"singular) on {ii.size} of {times.size - 1} intervals, first {ii[0]} "
        f"[{times[ii[0]]:.4f}, {times[ii[0] + 1]:.4f}] s",
        motion_id=name,
        **_on_interval(times, int(ii[0])),
    )


def _uncertified(name: str) -> Reason:
    return Reason(
        "tracking_certificate",
        "the tracking-error bounds could not be certified "
        "(disturbance too large for the gains / mass-matrix enclosure)",
        motion_id=name,
    )


def _bounds_within(kin: KinematicBounds, tb: TorqueBounds, limits: JointLimits, tau_limit: float, valid) -> bool:
    """Every interval is valid and within every limit: exactly when :func:`bound_violations`
    masks no interval, without its per-joint search."""
    if not (tb.certified and valid.all()):
        return False
    pos, q = limits.position, kin.q
    if (q.hi > pos[:, 1]).any() or (q.lo < pos[:, 0]).any():
        return False
    for _, attr, limit, _ in _RATE_LIMITS:
        lim = getattr(limits, limit)
        if lim is not None and (getattr(kin, attr).mag > lim).any():
            return False
    return bool(tb.feasible(tau_limit).all())


def bound_violations(
    name: str, kin: KinematicBounds, tb: TorqueBounds, limits: JointLimits, tau_limit: float
) -> tuple[np.ndarray, list]:
    """Per interval: does any bound exceed its limit (kinematic bounds of eqs. 22-26 against
    ``limits``, torque bounds of eqs. 32-39 against ``tau_limit``); reasons: the worst interval
    per bound and joint."""
    times = kin.grid.times
    reasons = []
    valid = kin.valid
    bad = ~valid
    if _bounds_within(kin, tb, limits, tau_limit, valid):
        return bad, reasons  # the common case, in a few whole-array comparisons

    def worst(*args):
        _worst_intervals(reasons, name, times, *args)

    if not valid.all():
        reasons.append(_undefined(name, valid, times))
    with np.errstate(invalid="ignore"):
        pos = limits.position
        q = kin.q
        up, down = q.hi - pos[:, 1], pos[:, 0] - q.lo
        m = ((up > 0) | (down > 0)) & valid[:, None]
        at_hi = up >= down
        worst(
            "joint_position",
            m,
            np.maximum(up, down),
            np.where(at_hi, q.hi, q.lo),
            np.where(at_hi, pos[:, 1], pos[:, 0]),
            "rad",
            "angle",
        )
        bad |= m.any(axis=1)
        for bound, attr, limit, unit in _RATE_LIMITS:
            lim = getattr(limits, limit)
            if lim is None:
                continue
            mag = getattr(kin, attr).mag
            m = (mag > lim) & valid[:, None]
            worst(bound, m, mag - lim, mag, lim, unit, "|" + bound.split("_")[1] + "|")
            bad |= m.any(axis=1)
        if not tb.certified:
            reasons.append(_uncertified(name))
            bad |= True
        else:
            mag = tb.tau_abs_max
            lim = np.full(3, tau_limit)
            m = ~tb.feasible(tau_limit) & valid[:, None]
            worst("torque", m, mag - lim, mag, lim, "Nm", f"|tau| ({tb.method})")
            bad |= m.any(axis=1)
    return bad, reasons
