"""The 1 kHz cycle as the sim runs it (DESIGN.md §6): which command acts at each step, how
old it may be, and what counts as a miss. No ROS here.

A real robot's cycle (ros2_control: read -> update -> write) reads the state at ``t_k``,
computes, and writes the command that acts over ``[t_k, t_k+1]``. The sim runs the same
cycle across processes: it publishes the state of step k and integrates k -> k+1 with the
command that answers it (``header.stamp = t_k``), once that has arrived by the step's
deadline:

- lockstep: the sim waits for it; the only deadline is the controller being gone (its writer
  unmatched or its liveliness lost), so a live controller never misses;
- realtime: the deadline is the wall-clock tick of step k+1, one period after the state
  went out (physics and publishing come out of it).

Otherwise the newest accepted command is held, and its *age* -- how many steps before k the
state it answers was -- is above 0: a miss. The planner's sampled-loop model
(``volley_planner.bounds.sampled_loop``) is this cycle with age 0 at every step, in both modes; a
miss is a step outside that model, and is counted and reported.
"""

from __future__ import annotations

from collections import Counter

import numpy as np

#: ages of this many steps and more are reported together
AGE_CAP = 10
#: the histogram key of a step at which no command had been accepted yet
NO_COMMAND = -1
#: µs per bin of the latency histogram, and its bins (the last one holds everything above)
LATENCY_BIN_US = 10
LATENCY_BINS = 5000


class CommandAges:
    """Per robot: a histogram of the applied command's age per step (steps; ``NO_COMMAND``),
    and one of the round-trip latency of each accepted command (state published -> command
    accepted, wall µs, ``LATENCY_BIN_US`` bins: percentiles to a bin, at a constant cost per
    command and per report), for the summary and ``/diagnostics``."""

    def __init__(self, robots, dt_ns: int, history: int = 256):
        self.dt_ns = int(dt_ns)
        self.ages = {r: Counter() for r in robots}
        self._published = np.full(history, np.nan)  # wall s per step index modulo history
        self._latency = {r: np.zeros(LATENCY_BINS, dtype=np.int64) for r in robots}
        self._max_us = dict.fromkeys(robots, 0.0)

    def published(self, step_ns: int, wall: float) -> None:
        self._published[(step_ns // self.dt_ns) % self._published.size] = wall

    def accepted(self, robot: str, stamp_ns: int, now_ns: int, wall: float) -> None:
        """A command answering ``stamp_ns`` was accepted at ``wall`` while the sim is at ``now_ns``."""
        back = (now_ns - stamp_ns) // self.dt_ns
        if not 0 <= back < self._published.size:
            return
        sent = self._published[(stamp_ns // self.dt_ns) % self._published.size]
        if np.isfinite(sent):
            us = (wall - sent) * 1e6
            self._latency[robot][min(max(int(us // LATENCY_BIN_US), 0), LATENCY_BINS - 1)] += 1
            self._max_us[robot] = max(self._max_us[robot], us)

    def applied(self, robot: str, step_ns: int, command_ns: int | None) -> int:
        """Record the command (the stamp it answers; None: none yet) applied at ``step_ns``;
        returns its age in steps (``NO_COMMAND`` for none)."""
        age = NO_COMMAND if command_ns is None or command_ns < 0 else min((step_ns - command_ns) // self.dt_ns, AGE_CAP)
        self.ages[robot][age] += 1
        return age

    def misses(self, robot: str) -> int:
        """Steps at which the applied command was not the answer to that step's state."""
        return sum(n for age, n in self.ages[robot].items() if age != 0)

    def latency_percentile_us(self, robot: str, p: float) -> float | None:
        """The upper edge of the bin holding the ``p``-th percentile (µs); None before any command."""
        h = self._latency[robot]
        n = int(h.sum())
        if not n:
            return None
        i = int(np.searchsorted(np.cumsum(h), p / 100.0 * n, side="left"))
        return float(min((i + 1) * LATENCY_BIN_US, max(self._max_us[robot], LATENCY_BIN_US)))

    def describe(self, robot: str) -> str:
        """``age 0: 99.95 %, 1: 0.05 %; latency p50 310 us p99 720 us`` (the summary's words)."""
        h = self.ages[robot]
        total = sum(h.values())
        if not total:
            return "no steps"
        parts = [
            f"{'none' if a == NO_COMMAND else (f'>={a}' if a == AGE_CAP else a)}: {100.0 * h[a] / total:.3g} %"
            for a in sorted(h)
        ]
        p50, p99 = (self.latency_percentile_us(robot, p) for p in (50, 99))
        tail = (
            f"; latency p50 {p50:.0f} us p99 {p99:.0f} us max {self._max_us[robot]:.0f} us"
            if p50 is not None
            else "; latency n/a"
        )
        return "age " + ", ".join(parts) + tail

    def values(self, robot: str) -> dict[str, str]:
        """Diagnostics key/values: ``command_age/<robot>/<age>`` counts, latency percentiles."""
        out = {
            f"command_age/{robot}/{'none' if a == NO_COMMAND else a}": str(n)
            for a, n in sorted(self.ages[robot].items())
        }
        for p in (50, 99, 99.9):
            v = self.latency_percentile_us(robot, p)
            if v is not None:
                out[f"command_latency_us/{robot}/p{p:g}"] = f"{v:.0f}"
        return out
