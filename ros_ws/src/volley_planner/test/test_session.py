"""StrategySession: what the hit_strategy node does with a pose, a planner verdict or another
puck's prediction, without ROS (a throw -> a hit request; a refused request -> another hit;
bad input rejected with its field; the parameters as configs)."""

import math

import numpy as np
import pytest

from volley_common import feasibility as F
from volley_perception.flight_predictor import FlightPredictor, PuckState
from volley_planner.strategy.config import STRATEGY_PARAMETERS
from volley_planner.strategy.session import SessionConfig, StrategySession, configs_from_parameters
from volley_sim.throws import Thrower

FRAME_NS = 4_000_000  # 250 Hz mocap
T0_NS = 1_000_000_000


@pytest.fixture(scope="module")
def flight(cell):
    """A throw towards the left robot (no spin), predicted as the puck flies it."""
    th = Thrower(cell.gravity_in_plane, cell.params["puck"]["linear_damping"], seed=5)
    s = th.throw("left")
    return FlightPredictor(cell).predict(PuckState(s.x, s.y, s.vx, s.vy, 0.0), 2.0, T0_NS * 1e-9)


def frames(flight, start: int = 0, stop: int = 400):
    """(k, t_ns, x, y) of the noise-free poses of ``flight``, one per mocap frame."""
    for k in range(start, stop):
        t_ns = T0_NS + k * FRAME_NS
        x, y = flight.state_at(t_ns * 1e-9).as_array()[:2]
        yield k, t_ns, float(x), float(y)


def first_request(session, flight, start=0):
    for k, t_ns, x, y in frames(flight, start):
        up = session.on_pose(t_ns, x, y, 0.0)
        assert up.rejected is None
        if up.request is not None:
            return k, up
    raise AssertionError(f"no hit request; no plan by reason {dict(session.plan_failures)}")


def stop_verdict(t_hit: float, kind: str = "infeasible") -> dict:
    """The planner's /feasibility status refusing the request for ``t_hit`` (its key -> value)."""
    rec = F.FeasibilityRecord("1", F.Verdict.STOP, F.StopKind(kind), t_request=t_hit - 0.5, t_hit=t_hit)
    rec.reasons = ["|tau| of joint 1 beyond its limit"]
    return dict(F.encode(rec))


def execute_verdict(plan_id: str, t_hit: float) -> dict:
    rec = F.FeasibilityRecord(plan_id, F.Verdict.EXECUTE, None, "paper_example", compute_time_ms=1.0)
    rec.t_request, rec.t_start, rec.t_hit, rec.t_final = t_hit - 0.5, t_hit - 0.4, t_hit, t_hit + 0.4
    rec.bounds = F.CertifiedBounds(np.array([t_hit - 0.4, t_hit + 0.4]), -np.ones((1, 3)), np.ones((1, 3)))
    return dict(F.encode(rec))


def test_a_throw_leads_to_a_hit_request(cell, flight):
    session = StrategySession(cell, SessionConfig("left"))
    k, up = first_request(session, flight)
    req = up.request
    assert req.robot == "left" and req.puck == "puck"
    assert req.t_hit > req.t_request >= T0_NS * 1e-9 + k * FRAME_NS * 1e-9 - 1e-9
    assert req.t_hit - req.t_request >= session.strategy.config.min_lead
    assert up.info and up.info[0].startswith("new hit: hit at t=")
    # the published path: the incoming flight up to t_h, then the return, in time order
    assert up.path is not None and np.all(np.diff(up.path.times) > 0)
    assert up.path.times[0] == pytest.approx(req.t_request, abs=1e-3)
    assert session.counter_values()["requests_published"] == 1
    assert session.filter.counters["issued"] == 1


def test_a_request_the_planner_stopped_is_replaced_by_another_hit(cell, flight):
    session = StrategySession(cell, SessionConfig("left"))
    k, up = first_request(session, flight)
    refused = session.filter.committed
    answer = session.on_feasibility(stop_verdict(up.request.t_hit))
    assert any("could not certify the hit at t=" in line and "infeasible" in line for line in answer.info)
    assert session.filter.committed is None and session.filter.counters["refused"] == 1
    k, again = first_request(session, flight, start=k + 1)
    assert "could not certify 1 before" in again.info[0]
    new = session.filter.committed
    assert np.linalg.norm(new.x_base[:2] - refused.x_base[:2]) >= session.strategy.config.avoid_position or (
        np.linalg.norm(new.xd_base[:2] - refused.xd_base[:2]) >= session.strategy.config.avoid_velocity
    )
    # a stop kind the planner serves otherwise ('stale') drops nothing
    assert not session.on_feasibility(stop_verdict(again.request.t_hit, "stale")).info
    assert session.filter.committed is new


def test_bad_poses_are_rejected_with_their_field(cell, flight):
    session = StrategySession(cell, SessionConfig("left"))
    up = session.on_pose(T0_NS, math.nan, 0.5, 0.0)
    assert up.rejected is not None and up.request is None
    field = up.rejected.key
    assert up.rejected.message.startswith(f"/mocap/puck/pose: {field}: ")
    assert session.estimator.state is None  # untouched
    _, t_ns, x, y = next(frames(flight))
    assert session.on_pose(t_ns, x, y, 0.0).rejected is None
    reversed_ = session.on_pose(t_ns - FRAME_NS, x, y, 0.0).rejected
    off_table = session.on_pose(t_ns + FRAME_NS, 5.0, y, 0.0).rejected
    assert reversed_.key != field and off_table.key == "pose.position"
    assert session.rejected == {field: 1, reversed_.key: 1, "pose.position": 1}
    assert session.frames == 1
    decoded = session.reject_pose("header.frame_id", "'map', expected 'table'")
    assert decoded.rejected.message == "/mocap/puck/pose: header.frame_id: 'map', expected 'table'"
    assert session.counter_values()["rejected/header.frame_id"] == 1


def test_verdicts_for_other_requests_are_the_robots_other_hits(cell, flight):
    p = {**STRATEGY_PARAMETERS.defaults(), "robot": "left", "hit_spacing": 0.8, "use_motion_database": False}
    session = StrategySession.from_parameters(p)
    _, up = first_request(session, flight)
    assert not session.on_feasibility(execute_verdict("101", up.request.t_hit)).info  # its own
    assert session.filter.served and not session.rejected
    other = session.on_feasibility(execute_verdict("9", 1.9))
    assert other.info == [
        "the robot's plan 9 for another puck hits at t=1.900 s: new hits keep 0.80 s from it while they can"
    ]
    assert session.strategy.other_hits == [1.9]
    bad = execute_verdict("7", 2.0)
    bad["t_hit"] = "nan"
    session.on_feasibility(bad)
    bad["t_hit"] = "soon"
    session.on_feasibility(bad)
    assert session.rejected["feasibility: t_hit"] == 2
    session.tick(1.9 + 0.8 + 1e-6)  # the other hit is more than hit_spacing ago
    assert session.strategy.other_hits == []


def test_other_pucks_predictions(cell):
    p = {**STRATEGY_PARAMETERS.defaults(), "robot": "left", "avoid_pucks": ["puck2"], "use_motion_database": False}
    session = StrategySession.from_parameters(p)
    assert session.strategy.config.puck_clearance == p["puck_clearance"]
    bad = session.on_other_traffic("puck2", "right", 0.0, [5.0, 1.0], [[0.5, 1.0], [0.5, 1.0]])
    assert bad.rejected.key == "/right/puck2/puck_prediction: poses"
    assert session.on_other_traffic("puck2", "right", 0.0, [0.0, 1.0], [[0.5, 1.0], [0.5, 1.0]]).rejected is None
    assert session.strategy.traffic.positions([0.5])[0, 0] == pytest.approx([0.5, 1.0])
    session.tick(2.0)
    assert np.isnan(session.strategy.traffic.positions([0.5])).all()


def test_parameters_become_the_configs():
    p = {**STRATEGY_PARAMETERS.defaults(), "apex_min": 0.6, "apex_max": 1.1, "t_window": 0.02}
    session, search, hysteresis = configs_from_parameters(p, "/right")
    assert session.robot == "right" and session.pose_topic == "/mocap/puck/pose"
    assert search.apex_band == (0.6, 1.1) and search.puck_clearance == 0.0  # no avoid_pucks
    assert hysteresis.t_window == 0.02 and search.min_lead == STRATEGY_PARAMETERS.default("min_lead")
    for bad, match in (
        ({"robot": "middle"}, "robot"),
        ({"apex_min": 1.2, "apex_max": 1.1}, "apex_min"),
        ({"flight_time": [1.0, 0.5]}, "flight_time"),
        ({"mode": "friendly"}, "mode"),
        ({"avoid_pucks": ["puck"]}, "avoid_pucks"),
    ):
        with pytest.raises(ValueError, match=match):
            configs_from_parameters({**p, **bad}, "/right")
