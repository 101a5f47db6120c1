"""The /<robot>/trajectory_status contract: what the controller writes is what the planner
and the referee read back; a malformed answer names its key."""

import pytest

from volley_common.trajectory_status import TrajectoryStatusError, parse_status, status_values


def test_answers_round_trip():
    ok = parse_status(dict(status_values(2_955_000_000, 152, 2_978_000_000)))
    assert (ok.accepted, ok.start_ns, ok.points, ok.received_at_ns, ok.field, ok.reason) == (
        True,
        2_955_000_000,
        152,
        2_978_000_000,
        "",
        "",
    )
    no = parse_status(dict(status_values(10, 3, None, "header.stamp", "header.stamp: starts 23.4 ms in the past")))
    assert (no.accepted, no.received_at_ns, no.field) == (False, None, "header.stamp")
    assert no.reason.endswith("in the past")
    # points and received_at_ns may be missing (older controllers)
    bare = parse_status({"accepted": "false", "start_ns": "7"})
    assert (bare.accepted, bare.start_ns, bare.points, bare.received_at_ns) == (False, 7, None, None)


@pytest.mark.parametrize(
    "values, field",
    [
        ({"start_ns": "7"}, "accepted"),
        ({"accepted": "yes", "start_ns": "7"}, "accepted"),
        ({"accepted": "true"}, "start_ns"),
        ({"accepted": "true", "start_ns": "soon"}, "start_ns"),
        ({"accepted": "true", "start_ns": "7", "points": "many"}, "points"),
        ({"accepted": "true", "start_ns": "7", "received_at_ns": "1.5"}, "received_at_ns"),
    ],
)
def test_malformed_answers_name_their_key(values, field):
    with pytest.raises(TrajectoryStatusError) as err:
        parse_status(values)
    assert err.value.field == field
