"""What every part of the referee shares: the error for input it cannot use and the events it
reports (``Referee.poll_events``, the summary's ``events``).

Event kinds: throw, hit, return_ok, net_fault, out, reach_over, landed, rally_end, reset
(a teleport or placement that is no throw), hit_report (the per-hit comparison,
``hit_reports``), torque_violation (the first violating sample of each plan,
``torque_audit``; all are counted) and, with several pucks, puck_contact.
"""

from __future__ import annotations

from dataclasses import dataclass, field

EVENT_KINDS = (
    "throw",
    "hit",
    "return_ok",
    "net_fault",
    "out",
    "reach_over",
    "landed",
    "rally_end",
    "reset",
    "hit_report",
    "torque_violation",
    "puck_contact",
)


class RefereeInputError(ValueError):
    """Input the referee cannot use; ``field`` names the offending field."""

    def __init__(self, field: str, problem: str):
        super().__init__(f"{field}: {problem}")
        self.field = field
        self.problem = problem


@dataclass
class Event:
    kind: str
    t: float
    robot: str | None = None  # the robot (or "thrower") the event is about
    data: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"kind": self.kind, "t": round(self.t, 6), "robot": self.robot, **self.data}

    def __str__(self) -> str:
        extra = " ".join(f"{k}={_fmt(v)}" for k, v in self.data.items() if not isinstance(v, (dict, list)))
        who = f" {self.robot}" if self.robot else ""
        return f"{self.kind}{who} t={self.t:.3f} s" + (f": {extra}" if extra else "")


def _fmt(v):
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)
