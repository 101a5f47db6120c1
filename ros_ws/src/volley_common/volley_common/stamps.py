"""Time sanity of stamped inputs (DESIGN.md §7): one rule every node applies.

A stamp more than ``max_future`` ahead of the receiving node's clock is rejected before it
touches any state, so it never becomes the node's "latest" time: one message stamped
1e5 s ahead must not make every real message after it look stale. The receiver's clock is
its ROS clock (sim time from /clock with use_sim_time, which lags the newest stamps by up to
one clock period: ``max_future`` is far above that). Before the first /clock message the
clock reads 0 and nothing can be judged: stamps pass then.

    future = FutureStamps(node, p["max_future"])
    why = future.check(stamp_ns(msg.header.stamp))   # None, or why the stamp is refused
"""

from __future__ import annotations

from volley_common.params import Param, ParameterSpec

#: the parameter every node with stamped inputs declares
MAX_FUTURE_PARAMETERS = ParameterSpec(
    Param(
        "max_future",
        5.0,
        "sim s a stamped input may be ahead of this node's clock; further ahead it is rejected (counted, WARN) and never becomes the node's latest time. A joint_trajectory is stamped with its start, up to the strategy's max_lead (at most 5 s) ahead",
        range=(0.001, 1000.0),
    ),
)


class FutureStamps:
    """``check(t_ns)``: None, or a one-line reason when ``t_ns`` is more than ``max_future``
    seconds ahead of ``node``'s clock; ``rejected`` counts the refusals."""

    def __init__(self, node, max_future: float):
        self._clock = node.get_clock()
        self.max_future_ns = int(round(max_future * 1e9))
        self.rejected = 0

    def check(self, t_ns: int) -> str | None:
        now = self._clock.now().nanoseconds
        if now <= 0 or t_ns - now <= self.max_future_ns:
            return None
        self.rejected += 1
        return (
            f"stamp {t_ns / 1e9:.3f} s is {(t_ns - now) / 1e9:.3f} s ahead of this node's clock "
            f"({now / 1e9:.3f} s; max_future {self.max_future_ns / 1e9:g} s)"
        )
