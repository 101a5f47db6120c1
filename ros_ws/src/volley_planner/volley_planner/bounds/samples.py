"""Sampled motions: the one container of a motion's task and joint samples at given times.

The database stores its motions as :class:`Samples` (knots and 1 ms samples), the bound checks
compare against them (:mod:`bounds_validation`), and Algorithm 1's results share
:class:`TimeSamples` (the times and the lookup of one sample).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class TimeSamples:
    """Samples at the times ``t (n,)``; subclasses add the sampled quantities ``(n, 3)``."""

    t: np.ndarray

    def index_of(self, t: float) -> int:
        """Index of the sample at time ``t`` (raises if there is none within 1e-9 s)."""
        i = int(np.argmin(np.abs(self.t - t)))
        if abs(self.t[i] - t) > 1e-9:
            raise ValueError(f"no sample at t = {t}")
        return i


@dataclass
class Samples(TimeSamples):
    """A motion sampled at times ``t (n,)``: task ``x, xd, xdd`` and joint ``q, qd, qdd, tau``
    (tau: nominal inverse dynamics, zero tracking error, no disturbance), each ``(n, 3)``."""

    x: np.ndarray
    xd: np.ndarray
    xdd: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray

    FIELDS = ("t", "x", "xd", "xdd", "q", "qd", "qdd", "tau")
