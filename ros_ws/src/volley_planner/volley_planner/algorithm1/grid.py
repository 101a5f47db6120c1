"""The certificate's time grid of one candidate: the points added to the superimposed grid
(contact window, equitemporal grid), the warm-start hint re-timed onto a request, and the
split of failing intervals (adaptive refinement, :mod:`algorithm1` module docstring).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from volley_planner.algorithm1.types import DeformedMotion, PlanningInput
from volley_planner.bounds.kinematic_bounds import equitemporal_grid


@dataclass(frozen=True)
class Refinement:
    """At most ``levels`` refinements, each splitting a failing interval into ``split`` equal
    parts, while the grid stays within ``max_intervals``."""

    levels: int
    split: int
    max_intervals: int

    def too_many(self, n_intervals: int, n_failing: int) -> bool:
        """Would splitting ``n_failing`` of ``n_intervals`` intervals exceed ``max_intervals``?"""
        return n_intervals + n_failing * (self.split - 1) > self.max_intervals

    def points(self, times: np.ndarray, failing: np.ndarray) -> np.ndarray:
        """The inner split points of the intervals ``failing`` of the grid ``times``."""
        t, idx = times, failing
        return t[idx, None] + (t[idx + 1] - t[idx])[:, None] * (np.arange(1, self.split) / self.split)[None, :]


def extra_grids(inp: PlanningInput, motion: DeformedMotion, initial_intervals: int) -> list:
    """Points every certificate of the candidate has on its grid: the ends of the hit contact's
    window and, with ``initial_intervals`` > 0, an equitemporal grid (eq. 2)."""
    extra = []
    th = float(inp.t_hit)
    if inp.hit_contact is not None:
        c = inp.hit_contact
        extra.append(np.clip([th - c.before, th + c.after], motion.times[0], motion.times[-1]))
    if initial_intervals > 0:
        extra.append(equitemporal_grid(motion.times[0], motion.times[-1], initial_intervals))
    return extra


def phase_normalised(t: np.ndarray, t_hit: float, t_final: float) -> np.ndarray:
    """Times of a motion from 0 as u (phase 1: u = t / t_h in [0, 1], phase 2: 1 + (t - t_h) /
    (t_f - t_h)): the form in which the warm start keeps its refinement points."""
    return np.where(t <= t_hit, t / t_hit, 1.0 + (t - t_hit) / (t_final - t_hit))


def hint_times(u: np.ndarray, motion: DeformedMotion, t_motion_start: float) -> np.ndarray:
    """The phase-normalised points ``u`` re-timed onto the candidate's phases (inverse of
    :func:`phase_normalised`), those strictly inside its time span."""
    t0, th, tf = motion.times
    ts = t_motion_start
    hint = np.where(u <= 1.0, ts + u * (th - ts), th + (u - 1.0) * (tf - th))
    return hint[(hint > t0) & (hint < tf)]
