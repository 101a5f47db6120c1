"""``/<robot>/trajectory_status``: the controller's answer to each joint_trajectory (pure Python).

One DiagnosticStatus per received trajectory, in arrival order, stamped with the trajectory's
stamp (its start). Its KeyValues (all strings):

  accepted        "true" | "false"
  start_ns        the trajectory's header.stamp, integer ns of sim time
  points          how many points it had
  received_at_ns  the controller's newest joint-state stamp when it arrived (-1: none yet)
  field, reason   on a refusal: the offending field and why
  event           "synchronised" on the status the controller sends when it (re)synchronises
                  (its first joint state, a restart, time going back): every trajectory before
                  ``start_ns`` is gone and the arm returns to rest from there (``points`` 0),
                  at rest from ``until_ns`` on;
                  absent on the answers to trajectories

The controller builds them (``status_values``); the deformation planner and the referee read
them (``parse_status``), so the three agree on one contract.
"""

from __future__ import annotations

from dataclasses import dataclass

from .contract import ContractError


class TrajectoryStatusError(ContractError):
    """A trajectory_status that cannot be used; ``field`` names the offending key."""


@dataclass(frozen=True)
class TrajectoryAnswer:
    accepted: bool
    start_ns: int
    points: int | None = None  # None: not given
    received_at_ns: int | None = None  # None: not given or -1
    field: str = ""
    reason: str = ""
    synchronised: bool = False  # the controller dropped every plan at start_ns (module docstring)
    until_ns: int | None = None  # synchronised: the arm is back at rest from then on


def status_values(
    start_ns: int, points: int, received_at_ns: int | None, error_field: str = "", error: str = ""
) -> list[tuple[str, str]]:
    """The KeyValues (key, value) of one answer; ``error_field``/``error`` set: a refusal."""
    values = [
        ("accepted", "false" if error_field else "true"),
        ("start_ns", str(int(start_ns))),
        ("points", str(int(points))),
        ("received_at_ns", str(-1 if received_at_ns is None else int(received_at_ns))),
    ]
    if error_field:
        values += [("field", error_field), ("reason", error)]
    return values


def status_qos():
    """QoS of ``trajectory_status`` on both ends: reliable, transient local, 100 deep. A
    restarted controller sends its ``synchronised`` status at its first joint state, before a
    volatile reader of the planner or the referee has matched it (DDS drops such a sample for
    that reader); transient local hands it over at matching."""
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def synchronised_values(t_ns: int, received_at_ns: int | None, until_ns: int) -> list[tuple[str, str]]:
    """The KeyValues of the status a controller sends when it synchronises at ``t_ns``; its
    return to rest ends at ``until_ns``."""
    return status_values(t_ns, 0, received_at_ns) + [("event", SYNCHRONISED), ("until_ns", str(int(until_ns)))]


#: the ``event`` of a synchronisation status
SYNCHRONISED = "synchronised"


def _int(values: dict, key: str, required: bool) -> int | None:
    if key not in values:
        if required:
            raise TrajectoryStatusError(key, f"missing (keys present: {sorted(values)})")
        return None
    try:
        return int(values[key])
    except (TypeError, ValueError):
        raise TrajectoryStatusError(key, f"not an integer: {values[key]!r}") from None


def parse_status(values: dict) -> TrajectoryAnswer:
    """One status's KeyValues (key -> string) as a :class:`TrajectoryAnswer`; raises
    :class:`TrajectoryStatusError` naming the key for anything missing or malformed
    (``points`` and ``received_at_ns`` may be missing)."""
    accepted = values.get("accepted")
    if accepted not in ("true", "false"):
        raise TrajectoryStatusError("accepted", f"{accepted!r}, expected true or false")
    received = _int(values, "received_at_ns", required=False)
    start_ns = _int(values, "start_ns", required=True)
    assert start_ns is not None  # required: _int raised otherwise
    return TrajectoryAnswer(
        accepted == "true",
        start_ns,
        _int(values, "points", required=False),
        received if received is not None and received >= 0 else None,
        values.get("field", ""),
        values.get("reason", ""),
        _event(values) == SYNCHRONISED,
        _int(values, "until_ns", required=False),
    )


def _event(values: dict) -> str:
    event = values.get("event", "")
    if event not in ("", SYNCHRONISED):
        raise TrajectoryStatusError("event", f"{event!r}, expected {SYNCHRONISED!r} or none")
    return event
