"""The other pucks' predicted flights (juggling): what a return keeps clear of (pure numpy)."""

from __future__ import annotations

import numpy as np

from volley_planner.strategy.impact_batch import damped_flight


class PuckTraffic:
    """The predicted flights of the other pucks on the table (juggling), for keeping a return
    clear of them.

    Each source (a hit_strategy's ``puck_prediction``: the incoming flight up to its hit, then
    the return it planned) gives sampled centres ``xy`` at increasing times ``t``, stamped with
    the time it was predicted. ``positions(times)`` interpolates, for each time, the newest
    prediction (by stamp) of each puck that covers it; times no prediction covers are NaN.
    A newer prediction of a puck replaces the older ones from its own start on: a prediction
    that ended with a hit that did not happen (a fault) is not followed past a newer one."""

    def __init__(self):
        self._paths: dict[str, dict[str, tuple[float, np.ndarray, np.ndarray]]] = {}

    def update(self, puck: str, source: str, stamp: float, t, xy) -> None:
        t, xy = np.asarray(t, float), np.asarray(xy, float)
        if t.ndim != 1 or xy.shape != (t.size, 2):
            raise ValueError(f"need times (N,) and centres (N, 2), got {t.shape} and {xy.shape}")
        if t.size and np.all(np.diff(t) >= 0):  # repeated stamps: the first sample of each
            keep = np.r_[True, np.diff(t) > 0]
            t, xy = t[keep], xy[keep]
        if t.size < 2 or np.any(np.diff(t) <= 0) or not (np.all(np.isfinite(t)) and np.all(np.isfinite(xy))):
            raise ValueError("need at least two finite samples at increasing times")
        self._paths.setdefault(puck, {})[source] = (float(stamp), t, xy)

    def forget_before(self, t: float) -> None:
        """Drop predictions that ended before ``t``."""
        for paths in self._paths.values():
            for src in [k for k, (_, ts, _) in paths.items() if ts[-1] < t]:
                del paths[src]

    def positions(self, times) -> np.ndarray:
        """``(P, N, 2)`` predicted centres of the P pucks at ``times`` (N,); NaN where unknown."""
        times = np.asarray(times, float).ravel()
        out = np.full((len(self._paths), times.size, 2), np.nan)
        for i, paths in enumerate(self._paths.values()):
            cut = np.inf  # newer predictions own the times from their start on
            for _, ts, xy in sorted(paths.values(), key=lambda v: -v[0]):
                m = (times >= ts[0]) & (times <= min(ts[-1], cut)) & np.isnan(out[i, :, 0])
                if m.any():
                    out[i, m, 0] = np.interp(times[m], ts, xy[:, 0])
                    out[i, m, 1] = np.interp(times[m], ts, xy[:, 1])
                cut = min(cut, ts[0])
        return out

    def clearance(self, t_hit, p0, v_out, flight_time, samples: int, g: float, c: float) -> np.ndarray:
        """Closest approach (m, centre to centre) of each return (released at ``p0`` with
        ``v_out`` at ``t_hit``, sampled ``samples`` times over its ``flight_time`` under gravity
        ``g`` and damping ``c``) to the other pucks' predicted flights; inf where nothing is
        known."""
        n = len(t_hit)
        if n == 0:
            return np.full(n, np.inf)
        frac = np.linspace(0.0, 1.0, samples + 1)[1:]
        tt = frac[None, :] * np.asarray(flight_time)[:, None]  # (M, K)
        pos, _ = damped_flight(p0[:, None, :], v_out[:, None, :], tt, g, c)
        others = self.positions(np.asarray(t_hit)[:, None] + tt)  # (P, M*K, 2)
        if others.shape[0] == 0:
            return np.full(n, np.inf)
        d = np.linalg.norm(others.reshape(others.shape[0], n, -1, 2) - pos[None], axis=-1)
        return np.min(np.where(np.isnan(d), np.inf, d), axis=(0, 2))

    def region_gap(self, t_opp, now: float, horizon: float, in_region, dt: float = 0.02) -> np.ndarray:
        """For each time ``t_opp`` (the partner's hit of a return): the smallest ``|t_opp - t|``
        over the times ``t`` (every ``dt`` from ``now`` to ``horizon`` past the last ``t_opp``)
        at which another puck is predicted where ``in_region`` (centres (M, 2) -> (M,) > 0)
        holds; inf where nothing is known."""
        t_opp = np.asarray(t_opp, float)
        if t_opp.size == 0:
            return np.full(t_opp.shape, np.inf)
        grid = np.arange(now, float(t_opp.max()) + horizon + dt, dt)
        pos = self.positions(grid)  # (P, N, 2)
        if pos.shape[0] == 0:
            return np.full(t_opp.shape, np.inf)
        known = ~np.isnan(pos[..., 0])
        inside = np.zeros(known.shape, bool)
        inside[known] = in_region(pos[known]) > 0
        busy = grid[inside.any(axis=0)]
        if busy.size == 0:
            return np.full(t_opp.shape, np.inf)
        return np.min(np.abs(t_opp[:, None] - busy[None, :]), axis=1)
