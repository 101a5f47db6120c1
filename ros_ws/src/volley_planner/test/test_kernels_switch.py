"""The compiled kernels: selected by one switch, compiled before the first request, and
giving the reference's verdicts on the hit requests of a recorded run."""

from pathlib import Path

import numpy as np
import pytest

from volley_common import kernels
from volley_planner.algorithm1.warm_up import compilations, compiled_kernels, warm_up_kernels

BAG = Path(__file__).resolve().parents[4] / "bags" / "human_rally"


def test_the_switch_selects_and_restores():
    before = kernels.backend()
    with kernels.use("numpy"):
        assert kernels.backend() == "numpy" and not kernels.compiled()
        with kernels.use("compiled"):
            assert kernels.compiled()
        assert kernels.backend() == "numpy"
    assert kernels.backend() == before
    with pytest.raises(ValueError, match="kernels must be one of compiled, numpy"):
        kernels.select("fortran")


def test_every_kernel_is_compiled_once_at_warm_up_and_never_on_the_request_path(cell):
    """No first-request penalty: after the warm-up each kernel holds exactly one signature,
    and planning adds none (a count of compilations, not a time)."""
    from volley_planner.algorithm1.algorithm1 import Algorithm1
    from volley_planner.database.motion_database import MotionDatabase, source_directory
    from volley_planner.online.config import OnlineConfig
    from volley_planner.online.online_planner import OnlinePlanner

    warmed = warm_up_kernels()
    dispatchers = compiled_kernels()
    # helpers called only from other kernels hold no signature of their own when the
    # callers come from numba's cache; none may hold two (a second type = a compilation)
    assert warmed > 0 and all(len(f.signatures) <= 1 for f in dispatchers), [
        (f.__name__, f.signatures) for f in dispatchers if len(f.signatures) > 1
    ]
    n = compilations()
    assert n >= warmed
    op = OnlinePlanner(Algorithm1(MotionDatabase.load(source_directory()), cell), "left", OnlineConfig())
    for req in recorded_requests()[:3]:
        op.active = op.last_stopped = None
        op.handle(req, req.t_request)
    assert compilations() == n


def recorded_requests():
    """The left robot's hit requests of bags/human_rally, as the planner decodes them."""
    from rosbags.highlevel import AnyReader

    from volley_common.hit_request import from_msg

    out = []
    with AnyReader([BAG]) as reader:
        conns = [c for c in reader.connections if c.topic == "/left/hit_request"]
        for conn, _, raw in reader.messages(connections=conns):
            out.append(from_msg(reader.deserialize(raw, conn.msgtype), "left"))
    return out


def test_the_reference_gives_the_same_verdicts_on_a_recorded_request_set(cell):
    """Each recorded request planned from rest with both backends: the same verdict, the
    same motion, or the same first reason (bound, interval, joint) of a stop."""
    from volley_planner.algorithm1.algorithm1 import Algorithm1, PlanningInput, TaskState
    from volley_planner.bounds.sampled_loop import SampledLoop
    from volley_planner.database.motion_database import MotionDatabase, source_directory

    planner = Algorithm1(MotionDatabase.load(source_directory()), cell, sampled_loop=SampledLoop(point_period=0.005))
    requests = recorded_requests()
    assert len(requests) >= 5
    outcomes, margins = {}, {}
    for name in ("numpy", "compiled"):
        with kernels.use(name):
            outcomes[name] = []
            for req in requests:
                inp = PlanningInput(
                    current_time=req.t_request,
                    start_time=req.t_hit - 0.4,
                    motion_start_time=req.t_hit - 0.4,
                    start_state=TaskState(planner.rest),
                    hit_state=TaskState(req.x, req.xd),
                    t_hit=req.t_hit,
                    compute_budget=10.0,
                )
                res = planner.plan(inp)
                first = res.reasons[0] if res.reasons else None
                outcomes[name].append(
                    (res.feasible, res.motion_id, None if first is None else (first.bound, first.interval, first.joint))
                )
                margins.setdefault(name, []).append(res.min_margin if res.feasible else np.zeros(3))
    assert outcomes["numpy"] == outcomes["compiled"]
    assert any(o[0] for o in outcomes["numpy"])
    np.testing.assert_allclose(margins["compiled"], margins["numpy"], rtol=1e-6, atol=1e-6)
