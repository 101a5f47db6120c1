"""The /<robot>/feasibility contract: what the planner encodes the others decode unchanged,
bad records name their key, and one rule says which plan is in force."""

import json
import math
from types import SimpleNamespace

import numpy as np
import pytest

from volley_common import feasibility as F


def executed(plan_id="7", t0=1.0, t1=1.4):
    edges = np.array([t0, (t0 + t1) / 2, t1])
    return F.FeasibilityRecord(
        plan_id,
        F.Verdict.EXECUTE,
        motion_id="paper_example",
        return_scale=1.25,
        bound_method="mixed",
        compute_time_ms=3.25,
        t_request=t0 - 0.05,
        t_start=t0,
        t_hit=t0 + 0.2,
        t_final=t1,
        min_margin=[1.0, 2.0, 3.0],
        initial_error={"e": [0.001] * 3, "ed": [0.01] * 3},
        bounds=F.CertifiedBounds(
            edges, -np.ones((2, 3)), np.ones((2, 3)), np.full((2, 3), 1e-3), np.full((2, 3), 1e-2)
        ),
    )


def test_an_executed_plan_round_trips():
    rec = executed()
    back = F.decode(dict(F.encode(rec)))
    assert back.verdict is F.Verdict.EXECUTE and back.stop_kind is None
    assert (back.plan_id, back.motion_id, back.return_scale, back.bound_method) == ("7", "paper_example", 1.25, "mixed")
    assert (back.t_start, back.t_hit, back.t_final, back.compute_time_ms) == (1.0, 1.2, 1.4, 3.25)
    assert back.initial_error == rec.initial_error and back.min_margin == [1.0, 2.0, 3.0]
    for k in ("t", "lo", "hi", "e", "ed"):
        np.testing.assert_array_equal(getattr(back.bounds, k), getattr(rec.bounds, k))


@pytest.mark.parametrize("kind", list(F.StopKind))
def test_a_stop_round_trips_with_its_kind_and_no_times(kind):
    rec = F.FeasibilityRecord("3", F.Verdict.STOP, kind, reasons=["|tau| of joint 1 beyond 18.4"])
    values = dict(F.encode(rec))
    assert values["stop_kind"] == kind.value and values["t_start"] == "nan" and "bounds" not in values
    back = F.decode(values)
    assert back.stop_kind is kind and back.reasons == rec.reasons and math.isnan(back.t_start)
    assert f"{back.stop_kind}" == kind.value  # formats as the wire string


@pytest.mark.parametrize(
    "change, field",
    [
        ({"verdict": "maybe"}, "verdict"),
        ({"t_start": "soon"}, "t_start"),
        ({"t_final": "1.1"}, "t_final"),  # before t_hit
        ({"reasons": "{}"}, "reasons"),
        ({"min_margin": "[1, 2"}, "min_margin"),
        ({"bounds": json.dumps({"t": [1.0, 1.4], "lo": [[0, 0]], "hi": [[1, 1, 1]]})}, "bounds.lo"),
        ({"bounds": json.dumps({"t": [1.4, 1.0], "lo": [[0, 0, 0]], "hi": [[1, 1, 1]]})}, "bounds.t"),
        ({"bounds": json.dumps({"t": [1.0, 1.4], "lo": [[2, 0, 0]], "hi": [[1, 1, 1]]})}, "bounds.lo"),
        ({"bounds": json.dumps({"t": [1.0, 1.4], "lo": [[0] * 3], "hi": [[1] * 3], "e": [[0] * 2]})}, "bounds.e"),
        ({"bounds": "[1,"}, "bounds"),
    ],
)
def test_a_bad_record_names_its_key(change, field):
    values = {**dict(F.encode(executed())), **change}
    with pytest.raises(F.FeasibilityError) as err:
        F.decode(values)
    assert err.value.field == field
    values = dict(F.encode(executed()))
    del values["t_hit"]
    with pytest.raises(F.FeasibilityError, match="t_hit: missing"):
        F.decode(values)
    stop = {**dict(F.encode(F.FeasibilityRecord("1", F.Verdict.STOP, F.StopKind.LATE))), "stop_kind": "tired"}
    with pytest.raises(F.FeasibilityError) as err:
        F.decode(stop)
    assert err.value.field == "stop_kind"


def test_the_plan_in_force_is_the_last_one_started_in_arrival_order():
    a, b, c = (SimpleNamespace(name=n, t_start=t) for n, t in (("a", 1.0), ("b", 1.2), ("c", 1.1)))
    plans = [a, b, c]  # c arrived last but starts before b
    at = {t: F.plan_in_force(plans, t) for t in (0.9, 1.0, 1.15, 1.2, 5.0)}
    assert {t: p and p.name for t, p in at.items()} == {0.9: None, 1.0: "a", 1.15: "c", 1.2: "c", 5.0: "c"}
    t = np.array(list(at))
    idx = F.plans_in_force(t, np.array([p.t_start for p in plans]))
    assert [plans[i].name if i >= 0 else None for i in idx] == [p and p.name for p in at.values()]
    late = F.plan_in_force(plans, 1.15, start=lambda p: p.t_start + 0.1)  # in force from its arrival
    assert late.name == "a"
