"""The shortcuts of the candidate checks (``violations._samples_within``,
``_bounds_within``): a few whole-array comparisons that skip the per-joint search when nothing
is exceeded. With them and without them the checks give the same intervals and reasons, on
limits from generous to tight enough that every bound fails."""

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from volley_planner.algorithm1 import algorithm1 as a1
from volley_planner.algorithm1 import violations
from volley_planner.algorithm1.types import JointLimits, PlanningInput, ReturnToRest, TaskState
from volley_planner.bounds import sampled_loop as sl
from volley_planner.database.motion_database import MotionDatabase, source_directory
from volley_planner.database.optimal_motion import (
    PAPER_HIT,
    PAPER_HIT_VELOCITY,
    PAPER_REST,
    PAPER_T_FINAL,
    PAPER_T_HIT,
)


@pytest.fixture(scope="module")
def plan(cell):
    planner = a1.Algorithm1(
        MotionDatabase.load(source_directory()), cell, sampled_loop=sl.SampledLoop(point_period=0.005)
    )
    inp = PlanningInput(
        current_time=0.0,
        start_state=TaskState(PAPER_REST),
        hit_state=TaskState(np.asarray(PAPER_HIT), np.asarray(PAPER_HIT_VELOCITY)),
        t_hit=PAPER_T_HIT,
        return_to_rest=ReturnToRest(t_final=PAPER_T_FINAL),
        compute_budget=10.0,
    )
    res = planner.plan(inp)
    assert res.feasible
    return planner, res


def limits_from(planner, shrink, vel, acc) -> JointLimits:
    pos = planner.limits.position
    mid, half = pos.mean(axis=1), 0.5 * np.diff(pos, axis=1)[:, 0] * shrink
    return JointLimits(np.stack([mid - half, mid + half], -1), vel, acc)


def fields(reasons):
    return [dataclasses.astuple(r) for r in reasons]


limit_cases = dict(
    shrink=st.floats(0.05, 1.0),
    vel=st.one_of(st.none(), st.floats(0.5, 30.0)),
    acc=st.one_of(st.none(), st.floats(5.0, 600.0)),
    tau=st.floats(0.5, 40.0),
)


@settings(max_examples=60, deadline=None)
@given(**limit_cases)
def test_sample_shortcut_changes_no_reason(plan, monkeypatch_module, shrink, vel, acc, tau):
    planner, res = plan
    limits = limits_from(planner, shrink, vel, acc)
    grid = res.kinematics.grid
    fast = violations.sample_violations("m", res.trajectory, grid, limits, tau)
    with monkeypatch_module.context() as mp:
        mp.setattr(violations, "_samples_within", lambda *a: False)
        full = violations.sample_violations("m", res.trajectory, grid, limits, tau)
    assert fields(fast) == fields(full)
    assert violations._samples_within(res.trajectory, limits, tau) == (not full)


@settings(max_examples=60, deadline=None)
@given(**limit_cases)
def test_bound_shortcut_changes_no_interval_or_reason(plan, monkeypatch_module, shrink, vel, acc, tau):
    planner, res = plan
    limits = limits_from(planner, shrink, vel, acc)
    bad, reasons = violations.bound_violations("m", res.kinematics, res.bounds, limits, tau)
    with monkeypatch_module.context() as mp:
        mp.setattr(violations, "_bounds_within", lambda *a: False)
        bad_full, reasons_full = violations.bound_violations("m", res.kinematics, res.bounds, limits, tau)
    assert np.array_equal(bad, bad_full) and fields(reasons) == fields(reasons_full)


@pytest.fixture(scope="module")
def monkeypatch_module():
    with pytest.MonkeyPatch.context() as mp:
        yield mp
