"""The referee (volley_referee) on scripted runs of the real MuJoCo cell (AirTableSim):
contacts come from the simulated physics, the paddles are driven kinematically (joint
positions and velocities set every step), throws are set_state calls.

The strokes are designed with the planner's impact model: the puck is thrown from the far
side so it reaches a chosen hit point at t_h, ``solve_hit`` gives the paddle state that
sends it off with the chosen outgoing velocity, and the left paddle moves through that
state on a straight task-space line. Where the puck then goes (over the net, into it, out)
is up to MuJoCo.
"""

from __future__ import annotations

import json
import math
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

for _pkg in ("volley_planner", "volley_perception"):  # the impact model and the flight predictor
    _src = str(Path(__file__).resolve().parents[2] / _pkg)
    if _src not in sys.path:
        sys.path.insert(0, _src)

from volley_perception.flight_predictor import PuckState as FlightState  # noqa: E402
from volley_common.hit_request import HitRequest  # noqa: E402
from volley_planner.strategy.impact_model import ImpactParams, solve_hit, task_from_paddle  # noqa: E402
from volley_referee.contacts import PaddleSample  # noqa: E402
from volley_referee.hit_reports import _closest_approach  # noqa: E402
from volley_referee.referee import (  # noqa: E402
    Referee,
    RefereeConfig,
    RefereeInputError,
    hit_error_stats,
    parse_feasibility,
)
from volley_sim.sim_core import AirTableSim, PuckState  # noqa: E402
from volley_sim.throws import release_velocity  # noqa: E402

ROBOTS = ("left", "right")
# the window tests below are laid out for 50 ms guards after a contact or a held step
GUARDS_50MS = RefereeConfig(contact_guard_after=0.05, held_guard_after=0.05)


class Run:
    """AirTableSim + Referee, fed exactly as the node feeds it (joint states, then ground
    truth, of every step). Arms are held or driven kinematically by ``drive(t) -> (q, qd)``."""

    def __init__(self, sim: AirTableSim, config: RefereeConfig = RefereeConfig()):
        self.sim = sim
        sim.reset()
        self.cell = sim.cell
        self.kin = self.cell.kinematics()
        self.ref = Referee(self.cell, config)
        self.drive = {r: (lambda t, q=self.cell.rest_q(r): (q, np.zeros(3))) for r in ROBOTS}
        self.g = self.cell.gravity_in_plane
        self.c = self.cell.params["puck"]["linear_damping"]

    @property
    def t(self) -> float:
        return self.sim.time_ns / 1e9

    def throw(self, x, y, vx, vy, wz=0.0, tell_referee=True):
        self.sim.set_puck_state(PuckState(x, y, 0.0, vx, vy, wz))
        if tell_referee:
            self.ref.add_set_state(self.t, x, y, vx, vy, wz)

    def step(self, n=1):
        for _ in range(n):
            for r in ROBOTS:
                q, qd = self.drive[r](self.t)
                idx = self.cell.arms[r]
                self.sim.data.qpos[idx.qpos] = q
                self.sim.data.qvel[idx.dof] = qd
            self.sim.step()
            for r in ROBOTS:
                q, qd = self.sim.arm_state(r)
                self.ref.add_paddle(r, self.t, q, qd)
            s = self.sim.puck_state()
            self.ref.add_puck(self.t, s.x, s.y, s.vx, s.vy)

    def kinds(self, summary=None):
        summary = summary or self.ref.finish()
        return [e["kind"] for e in summary["events"]]


@pytest.fixture(scope="module")
def sim():
    return AirTableSim()


def _closed_form_velocity(v0, t, g, c):
    e = math.exp(-c * t)
    return np.array([v0[0] * e, (v0[1] + g / c) * e - g / c])


class Stroke:
    """A throw from (0.4, 0.45) reaching the hit point P_h at t_h, returned by the left
    paddle towards ``target`` (reached after ``t2`` s in free flight)."""

    P_H = np.array([-0.47, 0.53])

    def __init__(self, run: Run, target, t2, flight=0.6):
        self.run = run
        p0 = np.array([0.4, 0.45])
        self.v0 = release_velocity(p0, self.P_H, flight, run.g, run.c)
        v_in = _closed_form_velocity(self.v0, flight, run.g, run.c)
        v_out = release_velocity(self.P_H, np.asarray(target, float), t2, run.g, run.c)
        sol = solve_hit(FlightState(*self.P_H, *v_in), v_out, ImpactParams.from_cell(run.cell.params))
        self.x_h, self.xd_h, side = task_from_paddle(run.cell, "left", sol.paddle)
        assert side == 1.0
        self.t_throw = run.t + 0.05  # the module's sim keeps its time across tests
        self.p0, self.t_h = p0, self.t_throw + flight
        run.drive["left"] = self.paddle

    def task(self, t):
        """Straight task-space line through (x_h, xd_h) at t_h, from t_h - 80 ms to t_h + 40 ms."""
        a, b = self.t_h - 0.08, self.t_h + 0.04
        tt = min(max(t, a), b)
        return self.x_h + self.xd_h * (tt - self.t_h), (self.xd_h if a <= t <= b else np.zeros(3))

    def paddle(self, t):
        x, xd = self.task(t)
        q = self.run.kin.inverse(x)
        return q, np.linalg.solve(self.run.kin.jacobian(q), xd)

    def play(self, duration=2.5, request=None):
        run = self.run
        run.step(int(round((self.t_throw - run.t) * 1000)))
        run.throw(*self.p0, *self.v0)
        if request is not None:
            run.ref.add_hit_request(request)
        run.step(int(round(duration * 1000)))
        return run.ref.finish()


# --- hits ------------------------------------------------------------------------------------
@pytest.mark.parametrize("speed", [0.6, 1.5, 3.0])
def test_puck_driven_into_a_paddle_is_exactly_one_hit(sim, speed):
    """The left paddle at rest (face normal (1, 1)/√2 in the table frame); the puck is driven
    into its face. The soft contact lasts ~15 ms and the force is not one clean pulse: it
    must still count once, with the puck coming off along the normal."""
    run = Run(sim)
    run.step(5)
    centre = np.array([-0.7, 0.3])  # rest pose (1.3, 0.3, π/4) in the table frame
    n = np.array([1.0, 1.0]) / math.sqrt(2)
    start = centre + 0.2 * n
    run.throw(*start, *(-speed * n), tell_referee=False)
    run.step(int(0.2 / speed * 1000) + 150)
    summ = run.ref.finish()
    hits = [e for e in summ["events"] if e["kind"] == "hit"]
    assert len(hits) == 1, summ["events"]
    assert hits[0]["robot"] == "left"
    (report,) = summ["hits"]
    assert 0.005 <= report["contact_duration"] <= 0.03
    v_out = np.array(report["v_after"])
    assert v_out @ n > 0.5 * speed, "the puck comes off the face"
    assert report["request"] is None
    assert summ["score"]["hits/left"] == 1 and summ["score"]["hits/right"] == 0
    json.dumps(summ, allow_nan=False)  # the summary is plain JSON


def test_a_puck_passing_beside_the_paddle_is_no_hit(sim):
    """Flying past the paddle's end 15 mm clear of it: nothing touches, nothing counts."""
    run = Run(sim)
    run.step(5)
    centre, axis = np.array([-0.7, 0.3]), np.array([1.0, -1.0]) / math.sqrt(2)
    n = np.array([1.0, 1.0]) / math.sqrt(2)
    half = run.cell.params["arm"]["paddle_half_size"][0]
    r = run.cell.params["puck"]["radius"]
    pass_point = centre + axis * (half + r + 0.015)
    run.throw(*(pass_point + 0.3 * n), *(-1.5 * n), tell_referee=False)
    run.step(300)
    summ = run.ref.finish()
    assert summ["score"]["hits/left"] == 0, summ["events"]
    assert summ["counts"]["unexplained_impulses"] == 0


# --- rules -----------------------------------------------------------------------------------
def test_a_return_over_the_net_counts(sim):
    run = Run(sim)
    stroke = Stroke(run, target=(0.5, 0.3), t2=0.8)
    summ = stroke.play()
    ev = summ["events"]
    assert [e["kind"] for e in ev if e["kind"] != "hit_report"] == [
        "throw",
        "hit",
        "landed",
        "return_ok",
        "rally_end",
    ], ev
    throw, hit, landed, ok, end = [e for e in ev if e["kind"] != "hit_report"]
    assert throw["target"] == "left" and throw["t"] == pytest.approx(stroke.t_throw + 0.001)
    assert hit["robot"] == "left" and hit["t"] == pytest.approx(stroke.t_h, abs=0.005)
    assert landed["half"] == "right"
    assert ok["robot"] == "left" and ok["rally_length"] == 1
    assert end["reason"] == "landed" and end["winner"] == "left" and end["length"] == 1
    s = summ["score"]
    assert (s["throws"], s["returns/left"], s["net_faults/left"], s["outs/left"], s["max_rally_length"]) == (
        1,
        1,
        0,
        0,
        1,
    )


@pytest.mark.parametrize(
    "target, t2, fault, cause",
    [
        ((0.0, 0.2), 0.35, "net_fault", "net"),  # straight into the net
        ((0.3, 1.6), 0.6, "out", "top board"),  # over the net, onto the top board
        ((1.2, 1.0), 0.5, "out", "board_right"),  # over the net, onto the board behind the right robot
    ],
)
def test_faults_after_a_hit(sim, target, t2, fault, cause):
    run = Run(sim)
    summ = Stroke(run, target=target, t2=t2).play(duration=1.5)
    kinds = [e["kind"] for e in summ["events"] if e["kind"] not in ("hit_report", "hit")]
    assert kinds[:3] == ["throw", fault, "rally_end"], summ["events"]
    f = next(e for e in summ["events"] if e["kind"] == fault)
    assert f["robot"] == "left" and f["cause"].startswith(cause)
    end = next(e for e in summ["events"] if e["kind"] == "rally_end")
    assert end["loser"] == "left" and end["winner"] == "right" and end["length"] == 0
    assert "return_ok" not in kinds
    assert summ["score"]["hits/left"] >= 1


def test_a_throw_landing_unhit_ends_the_rally_against_the_target(sim):
    run = Run(sim)
    run.drive["left"] = lambda t: (np.array([-1.5, 0.0, 0.0]), np.zeros(3))  # paddle off the table
    run.step(5)
    p0 = np.array([0.4, 0.45])
    v0 = release_velocity(p0, np.array([-0.5, 0.036]), 0.7, run.g, run.c)
    run.throw(*p0, *v0)
    run.step(1200)
    summ = run.ref.finish()
    assert run.kinds(summ) == ["throw", "landed", "rally_end"], summ["events"]
    end = summ["events"][-1]
    assert end["reason"] == "not_returned" and end["loser"] == "left" and end["winner"] == "right"


def test_set_state_not_in_the_ground_truth_and_unexplained_teleports(sim):
    run = Run(sim)
    run.step(5)
    run.ref.add_set_state(run.t, 0.3, 0.8, -1.0, 0.5)  # announced, never applied (the sim rejected it)
    run.step(700)
    assert run.ref.counts["set_state_not_applied"] == 1 and run.ref.counts["throws"] == 0
    run.throw(0.4, 0.6, -1.5, 1.0)
    run.step(50)
    run.sim.set_puck_state(PuckState(0.5, 0.9, 0.0, 0.0, 0.0, 0.0))  # a reset nobody announced
    run.step(50)
    summ = run.ref.finish()
    assert run.kinds(summ) == ["throw", "rally_end", "reset"]
    assert summ["rallies"][0]["reason"] == "reset"


def test_a_set_state_heard_seconds_late_still_counts_as_its_throw(sim):
    """A reliable set_state lost on a loaded host reaches the referee at the writer's repair,
    seconds after the sim applied it (a clean-clone CI run counted 2 throws so as resets). The
    teleport holds the puck's processing until the late set_state, stamped before it, comes."""
    run = Run(sim)
    run.step(5)
    t_throw = run.t
    run.throw(0.4, 0.6, -1.5, 1.0, tell_referee=False)
    run.step(1500)  # 1.5 s of ground truth, no set_state yet
    assert run.ref.counts["set_state_holds"] == 1
    assert [e.kind for e in run.ref.poll_events()] == []  # neither a throw nor a reset yet
    assert run.ref.prev[0] < t_throw + 0.0015  # held at the teleport
    run.ref.add_set_state(t_throw, 0.4, 0.6, -1.5, 1.0)
    run.step(5)
    events = run.ref.poll_events()
    assert [e.kind for e in events][:1] == ["throw"] and abs(events[0].t - t_throw) < 2e-3, events
    assert run.ref.counts["throws"] == 1 and run.ref.counts["late_set_states"] == 1
    assert run.ref.prev[0] > t_throw + 1.4  # caught up at once
    summ = run.ref.finish()
    assert "reset" not in run.kinds(summ)


def test_the_torque_check_waits_while_a_puck_is_held(sim):
    """Its contact windows come from the pucks: effort commands after the held teleport are
    not checked until the puck's processing goes on (none of these is in a plan: each checked
    one counts as ``unplanned``)."""
    run = Run(sim)

    def step_with_efforts(n):
        for _ in range(n):
            run.step()
            run.ref.add_effort("left", run.t, (0.0, 0.0, 0.0))

    step_with_efforts(400)
    t_throw = run.t
    run.throw(0.4, 0.6, -1.5, 1.0, tell_referee=False)
    step_with_efforts(1000)
    checked = run.ref.torque["left"]["unplanned"]
    assert checked > 0 and run.ref.efforts["left"][0][0] < t_throw + 0.002  # none checked past the hold
    run.ref.add_set_state(t_throw, 0.4, 0.6, -1.5, 1.0)
    step_with_efforts(100)
    # caught up: everything older than torque_check_delay (0.2 s) is checked now
    assert run.ref.efforts["left"][0][0] > run.t - 0.2 - 0.002
    assert run.ref.torque["left"]["unplanned"] > checked + 800


def test_a_teleport_nobody_announces_is_a_reset_once_the_hold_is_over(sim):
    run = Run(sim, RefereeConfig(set_state_hold=0.5))
    run.step(5)
    run.throw(0.4, 0.6, -1.5, 1.0)
    run.step(50)
    t_teleport = run.t
    run.sim.set_puck_state(PuckState(0.5, 0.9, 0.0, 0.0, 0.0, 0.0))
    run.step(400)
    assert [e.kind for e in run.ref.poll_events()] == ["throw"]  # the reset waits
    run.step(150)
    events = run.ref.poll_events()
    assert [e.kind for e in events] == ["rally_end", "reset"], events
    assert abs(events[1].t - t_teleport) < 2e-3
    assert run.ref.counts["set_state_holds"] == 1 and run.ref.counts["late_set_states"] == 0


def test_without_a_hold_a_teleport_is_a_reset_at_once(sim):
    run = Run(sim, RefereeConfig(set_state_hold=0.0))
    run.step(5)
    run.throw(0.4, 0.6, -1.5, 1.0)
    run.step(50)
    run.sim.set_puck_state(PuckState(0.5, 0.9, 0.0, 0.0, 0.0, 0.0))
    run.step(30)
    assert [e.kind for e in run.ref.poll_events()] == ["throw", "rally_end", "reset"]
    assert run.ref.counts["set_state_holds"] == 0


# --- hit accuracy ----------------------------------------------------------------------------
def test_the_closest_approach_is_found_between_the_samples():
    """A paddle moving at 1 m/s along x, sampled every ms; the requested position is where
    it is at t = 2.6 ms: the nearest sample alone (3 ms) would be 0.4 ms late and 0.4 mm
    off, refined on the segments it is exact."""
    samples = [
        PaddleSample(1e-3 * k, (1e-3 * k, 0.5, 0.1 * k), (1.0, 0.0, 100.0), (0.0, 0.0), (1.0, 0.0)) for k in range(7)
    ]
    c = _closest_approach(samples, (2.6e-3, 0.5001))
    assert c.t == pytest.approx(2.6e-3, abs=1e-9)
    assert c.x[0] == pytest.approx(2.6e-3) and c.x[2] == pytest.approx(0.26) and c.xd == (1.0, 0.0, 100.0)
    assert _closest_approach(samples, (-1.0, 0.5)).t == 0.0  # before the first sample: the first
    assert _closest_approach(samples[:1], (2.6e-3, 0.5)).t == 0.0  # one sample: that one
    assert _closest_approach([], (0.0, 0.0)) is None


def test_hit_error_stats_give_means_medians_and_the_signed_timing():
    def hit(pos, tim):
        return {"timing_error_ms": tim, "at_closest": {"position_error_mm": pos, "velocity_error": 0.1}}

    hits = [hit(1.0, 3.0), hit(2.0, -1.0), hit(9.0, 2.0), {"timing_error_ms": None, "at_closest": None}]
    st = hit_error_stats(hits)
    assert st["matched"] == 3  # the unmatched one is left out
    assert st["position_error_mm_median"] == 2.0 and st["position_error_mm_mean"] == pytest.approx(4.0)
    assert st["timing_error_ms_median"] == 2.0 and st["timing_error_ms_median_abs"] == 2.0
    assert st["timing_error_ms_mean_abs"] == pytest.approx(2.0) and st["timing_error_ms_max_abs"] == 3.0
    assert hit_error_stats([]) == {"matched": 0}


@pytest.mark.parametrize("shift", [0.0, 0.010])
def test_hit_errors_against_the_request(sim, shift):
    """The request asks for the paddle state the stroke has at t_h + shift, labelled
    t_h + 2·shift: the closest approach is at t_h + shift, so the timing error is -shift
    and the position error there is zero; at the contact (t_h) the paddle is |ẋ_h|·shift
    short of the requested position."""
    run = Run(sim)
    stroke = Stroke(run, target=(0.5, 0.3), t2=0.8)
    x_req, xd_req = stroke.task(stroke.t_h + shift)
    req = HitRequest("left", stroke.t_throw, stroke.t_h + 2 * shift, x_req, xd_req)
    summ = stroke.play(duration=0.8, request=req)
    (h,) = summ["hits"]
    assert h["request"]["t_hit"] == pytest.approx(stroke.t_h + 2 * shift)
    assert h["timing_error_ms"] == pytest.approx(-1e3 * shift, abs=1.0)
    assert h["at_closest"]["position_error_mm"] < 0.3
    # The joint velocities are set before each step; the puck's push during the step shows
    # in the measured ones (the arm is driven kinematically, nothing holds it to its line).
    assert h["at_closest"]["velocity_error"] < 0.05
    assert abs(h["at_closest"]["orientation_error"]) < 1e-3
    expected = 1e3 * np.linalg.norm(stroke.xd_h[:2]) * shift
    assert h["at_contact"]["position_error_mm"] == pytest.approx(expected, abs=0.3)
    assert h["contact_minus_t_hit_ms"] == pytest.approx(-2e3 * shift, abs=2.0)
    assert summ["hit_stats"]["left"]["matched"] == 1
    acc = summ["hit_accuracy"]  # every robot and puck: here the one hit
    assert acc["matched"] == 1 and acc["timing_error_ms_median"] == pytest.approx(h["timing_error_ms"])
    assert acc["timing_error_ms_median_abs"] == pytest.approx(abs(h["timing_error_ms"]))
    assert acc["position_error_mm_median"] == pytest.approx(h["at_closest"]["position_error_mm"])


def test_a_request_far_from_the_contact_does_not_match(sim):
    run = Run(sim)
    stroke = Stroke(run, target=(0.5, 0.3), t2=0.8)
    req = HitRequest("left", stroke.t_throw, stroke.t_h + 0.2, stroke.x_h, stroke.xd_h)
    summ = stroke.play(duration=0.8, request=req)
    assert summ["hits"][0]["request"] is None


# --- torque check ----------------------------------------------------------------------------
def _record(plan_id, t0, t1, edges, lo, hi, verdict="execute", **over):
    """KeyValues of a feasibility status (all strings, JSON where the contract says so)."""
    v = {
        "plan_id": plan_id,
        "verdict": verdict,
        "motion_id": "paper_example",
        "compute_time_ms": "3.2",
        "t_request": str(t0 - 0.01),
        "t_start": str(t0),
        "t_hit": str((t0 + t1) / 2),
        "t_final": str(t1),
        "min_margin": "[1.0, 2.0, 3.0]",
        "reasons": "[]",
        "bounds": json.dumps({"t": edges, "lo": lo, "hi": hi}),
    }
    v.update(over)
    return v


def test_torque_check_counts_samples_outside_the_certified_bounds(sim):
    ref = Referee(sim.cell)
    # plan A on [1.0, 1.2] in two intervals; plan B replaces it from 1.1 on; a stop verdict
    # changes nothing.
    ref.add_feasibility(
        parse_feasibility(
            "left", _record("A", 1.0, 1.2, [1.0, 1.1, 1.2], [[-1, -1, -1], [-2, -2, -2]], [[1, 1, 1], [2, 2, 2]])
        )
    )
    ref.add_feasibility(parse_feasibility("left", _record("B", 1.1, 1.3, [1.1, 1.3], [[-5, -5, -5]], [[0.5, 5, 5]])))
    ref.add_feasibility(parse_feasibility("left", _record("C", 1.15, 1.3, [], [], [], verdict="stop")))
    samples = {
        0.95: (9.0, 0, 0),  # before any plan: unplanned
        1.00: (99, 99, 99),  # plan A's own t_start: a boundary sample, counted apart
        1.001: (1.0, -1.0, 0.0),  # on plan A's bounds exactly: inside
        1.05: (1.0 + 5e-7, 0, 0),  # within the 1e-6 tolerance
        1.06: (1.3, 0, 0),  # A interval 0: 0.3 above
        1.09: (0, 0, -1.5),  # A interval 0: 0.5 below
        1.101: (1.5, 0, 0),  # B from 1.1 on (not A's interval 1, [-2, 2]): 1.0 above 0.5
        1.20: (0.4, 4.9, -4.9),  # B: inside
        1.299: (0, 5.25, 0),  # B's last interval, 1 ms before its t_final: 0.25 above
        1.31: (99, 99, 99),  # after B's t_final: unplanned
    }
    for t, tau in samples.items():
        ref.add_effort("left", t, tau)
    ref.add_puck(1.4, 0.0, 0.8, 0.0, 0.0)
    summ = ref.finish()
    st = summ["torque"]["left"]
    assert (st["checked"], st["violations"], st["unplanned"], st["boundary"]) == (7, 4, 2, 1)
    assert st["max_excess"] == pytest.approx(1.0)
    assert st["worst"]["plan_id"] == "B" and st["worst"]["joint"] == 1 and st["worst"]["t"] == pytest.approx(1.101)
    assert (st["plans_execute"], st["plans_stop"]) == (2, 1)
    plans = {p["plan_id"]: p for p in summ["plans"]}
    assert (plans["A"]["checked"], plans["A"]["violations"]) == (4, 2)
    assert (plans["B"]["checked"], plans["B"]["violations"]) == (3, 2)
    assert plans["A"]["max_excess"] == pytest.approx(0.5)
    violations = [e for e in summ["events"] if e["kind"] == "torque_violation"]
    assert [e["plan_id"] for e in violations] == ["A", "B"]  # the first of each plan is an event
    assert summ["score"]["torque_violations/left"] == 4


def _feed_held_step_run(ref, held_at=None, gap_at=None, gap_applied=None, joint_states_lag=0) -> None:
    """Plan A (1.0-1.4 s, bounds +-1 Nm) and the left arm's commands of it: 2 Nm on joint 1
    at 1.205-1.230 s and 1.320 s, else 0; the sim's applied torque of each step (the next
    joint_states' effort) is the command, or 9 Nm at ``held_at`` (a held step). Steps in
    ``gap_at`` have no command, their applied torque ``gap_applied``; the joint states reach
    the referee ``joint_states_lag`` steps late. A puck sample at 1.5 s ends it."""
    ref.add_feasibility(parse_feasibility("left", _record("A", 1.0, 1.4, [1.0, 1.4], [[-1, -1, -1]], [[1, 1, 1]])))
    late = []  # joint states on their way (a stalled stream)

    def applied_at(t, tau):
        late.append((t, tau))
        while late and late[0][0] <= t - joint_states_lag * 1e-3 + 1e-9:
            ref.add_applied("left", *late.pop(0))

    for k in range(990, 1000):  # the sim ran before the controller's first command
        applied_at(round(k * 1e-3 + 1e-3, 9), (0.0, 0.0, 0.0))
    for k in range(1000, 1401):
        t = round(k * 1e-3, 9)
        tau = (2.0, 0.0, 0.0) if 1205 <= k <= 1230 or k == 1320 else (0.0, 0.0, 0.0)
        if gap_at is not None and gap_at[0] <= k < gap_at[1]:
            # no command for this step: the sim held the one before, or (lost on the way
            # to the referee only) applied one the referee never saw
            applied_at(round(t + 1e-3, 9), gap_applied)
            continue
        ref.add_effort("left", t, tau)
        # the sim applied this step's command, or held the one before (a miss)
        applied = (9.0, 9.0, 9.0) if k == held_at else tau
        applied_at(round(t + 1e-3, 9), applied)
    for t, tau in late:
        ref.add_applied("left", t, tau)
    ref.add_puck(1.5, 0.0, 0.8, 0.0, 0.0)


def test_a_plan_whose_bounds_go_on_past_t_final_certifies_its_hold(sim):
    """Bounds to 1.2 s for a plan ending at 1.1 s (the hold after it): the samples of the hold
    are checked like any other, the switch at t_final is no boundary, after 1.2 s nothing."""
    ref = Referee(sim.cell)
    edges, lo, hi = [1.0, 1.1, 1.2], [[-1, -1, -1], [-0.5, -0.5, -0.5]], [[1, 1, 1], [0.5, 0.5, 0.5]]
    ref.add_feasibility(parse_feasibility("left", _record("A", 1.0, 1.1, edges, lo, hi)))
    samples = {
        1.05: (0.9, 0, 0),  # the motion: inside
        1.1: (0.4, 0, 0),  # t_final, on the edge: the hold's interval, inside
        1.1004: (0.7, 0, 0),  # the hold: 0.2 above
        1.15: (0, -0.4, 0),  # the hold: inside
        1.21: (9.0, 0, 0),  # past the hold's bounds: unplanned
    }
    for t, tau in samples.items():
        ref.add_effort("left", t, tau)
    ref.add_puck(1.4, 0.0, 0.8, 0.0, 0.0)
    st = ref.finish()["torque"]["left"]
    assert (st["checked"], st["violations"], st["unplanned"], st["boundary"]) == (4, 1, 1, 0), st
    assert st["max_excess"] == pytest.approx(0.2)


def test_torques_after_a_step_the_sim_held_count_apart(sim):
    """A step whose command the sim did not apply as sent -- its applied torque (the next
    joint_states' effort) differs, or no command came for it -- and the held_guard_after
    (50 ms) after it count apart (after_held), with their own max excess: the certificate
    assumes every command applied for its own step. The same excursion with every command
    applied as sent is a violation; so is one after the guard."""

    def run(config=GUARDS_50MS, **feed):
        ref = Referee(sim.cell, config)
        _feed_held_step_run(ref, **feed)
        summ = ref.finish()
        assert summ["score"]["torque_after_held/left"] == summ["torque"]["left"]["after_held"]
        assert summ["score"]["held_steps/left"] == summ["torque"]["left"]["held_steps"]
        return summ["torque"]["left"]

    plain = run()
    assert (plain["violations"], plain["after_held"], plain["held_steps"]) == (27, 0, 0), plain
    held = run(held_at=1200)  # held at 1.200 s: samples 1.200 .. 1.250 count apart
    assert (held["held_steps"], held["after_held"], held["violations"]) == (1, 51, 1), held
    assert held["after_held_max_excess"] == pytest.approx(1.0) and held["worst"]["t"] == pytest.approx(1.32)
    assert held["checked"] + held["after_held"] + held["boundary"] == plain["checked"] + plain["boundary"]
    gap = run(gap_at=(1198, 1201), gap_applied=(0.0, 0.0, 0.0))  # held over 1.198 .. 1.200 s
    assert (gap["held_steps"], gap["violations"], gap["missed"]) == (3, 1, 3), gap
    assert gap["after_held"] == 50, gap  # 1.201 .. 1.250 s: within 50 ms of 1.200 s
    lost = run(gap_at=(1198, 1201), gap_applied=(0.5, 0.0, 0.0))  # applied, not heard by the referee
    assert (lost["held_steps"], lost["violations"], lost["after_held"]) == (0, 27, 0), lost

    # the joint states stalled 300 ms behind the commands (a reliable stream waiting for the
    # repair of a lost sample): the check waits for them and finds the held step as on time;
    # without the wait its applied torque came after the check and the step was missed
    # (27 violations)
    stalled = run(held_at=1200, joint_states_lag=300)
    assert (stalled["held_steps"], stalled["after_held"], stalled["violations"]) == (1, 51, 1), stalled
    assert stalled["waited_joint_states_max"] == pytest.approx(0.3, abs=2e-3), stalled
    assert stalled["checked_before_heard"] == 0
    # a stall longer than torque_check_max_wait: those commands are checked without them and
    # counted; their late applied torques are dropped, not taken for commandless (held) steps
    # -- at rest the torque repeats, so they would look held
    short = run(
        held_at=1200,
        joint_states_lag=300,
        config=replace(GUARDS_50MS, torque_check_delay=0.05, torque_check_max_wait=0.1),
    )
    assert (short["held_steps"], short["after_held"], short["violations"]) == (0, 0, 27), short
    assert short["checked_before_heard"] > 0


def test_a_restarted_time_line_checks_held_steps_and_plans_as_the_first(sim):
    """restart_time (a new sim process: time starts again): the same commands, applied
    torques and plan on the new time line give the same torque accounting as on the first."""
    keys = ("held_steps", "after_held", "violations", "plans_heard_after_check")
    once = Referee(sim.cell, GUARDS_50MS)
    _feed_held_step_run(once, held_at=1200)
    first = {k: once.finish()["torque"]["left"][k] for k in keys}
    assert first == {"held_steps": 1, "after_held": 51, "violations": 1, "plans_heard_after_check": 0}, first
    twice = Referee(sim.cell, GUARDS_50MS)
    _feed_held_step_run(twice, held_at=1200)
    twice.restart_time()
    _feed_held_step_run(twice, held_at=1200)
    both = {k: twice.finish()["torque"]["left"][k] for k in keys}
    assert both == {k: 2 * v for k, v in first.items()}, both


def test_torque_check_waits_for_the_record_of_a_plan(sim):
    """Effort commands that arrive before their plan's feasibility record are still checked
    (the check runs torque_check_delay behind)."""
    ref = Referee(sim.cell)
    for k in range(100):
        ref.add_effort("left", 2.0 + k * 1e-3, (3.0, 0.0, 0.0))
    ref.add_feasibility(parse_feasibility("left", _record("late", 2.0, 2.2, [2.0, 2.2], [[-1] * 3], [[1] * 3])))
    summ = ref.finish()
    st = summ["torque"]["left"]  # the sample at the plan's own t_start counts apart (boundary)
    assert (st["checked"], st["violations"], st["boundary"]) == (99, 99, 1)
    assert summ["torque"]["left"]["max_excess"] == pytest.approx(2.0)


def test_a_plan_record_heard_after_the_check_passed_its_start_is_counted(sim):
    """The check runs torque_check_delay (0.2 s) behind the commands; a record heard 0.3 s
    after its plan started came too late for its first samples (checked against no plan
    then): counted, and the samples from the check's frontier on are checked against it."""
    ref = Referee(sim.cell)
    for k in range(1000, 1401):
        ref.add_effort("left", round(k * 1e-3, 9), (3.0, 0.0, 0.0))
        if k == 1300:
            ref.add_feasibility(parse_feasibility("left", _record("B", 1.0, 1.4, [1.0, 1.4], [[-1] * 3], [[1] * 3])))
    st = ref.finish()["torque"]["left"]
    assert st["plans_heard_after_check"] == 1 and st["unplanned"] > 0 and st["violations"] > 0, st
    assert st["unplanned"] + st["violations"] + st["boundary"] == 401


@pytest.mark.parametrize("refusal_first", [False, True])
def test_a_plan_the_controller_refused_is_not_checked_the_one_before_stays(sim, refusal_first):
    """/<robot>/trajectory_status: the controller refused plan B (it kept following A), so the
    torques are A's, checked against A's bounds; B's narrow bounds would make them
    violations. The refusal may come before B's feasibility record or after it."""
    ref = Referee(sim.cell)
    a = parse_feasibility("left", _record("A", 1.0, 1.3, [1.0, 1.3], [[-1] * 3], [[1] * 3]))
    b = parse_feasibility("left", _record("B", 1.1, 1.3, [1.1, 1.3], [[0.9] * 3], [[1.0] * 3]))
    ref.add_feasibility(a)
    if refusal_first:
        ref.add_trajectory_status("left", 1.1, accepted=False)
        ref.add_feasibility(b)
    else:
        ref.add_feasibility(b)
        ref.add_trajectory_status("left", 1.1, accepted=False)
    ref.add_trajectory_status("left", 1.0, accepted=True)
    for k in range(1, 300):
        ref.add_effort("left", 1.0 + k * 1e-3, (0.5, 0.0, -0.5))  # inside A, outside B
    summ = ref.finish()
    st = summ["torque"]["left"]
    assert (st["checked"], st["violations"], st["plans_execute"], st["plans_refused"]) == (299, 0, 2, 1), st
    plans = {p["plan_id"]: p for p in summ["plans"]}
    assert plans["B"]["refused"] and plans["B"]["checked"] == 0 and not plans["A"]["refused"]
    with pytest.raises(RefereeInputError, match="status.name"):
        ref.add_trajectory_status("middle", 1.0, accepted=False)


@pytest.mark.parametrize("answer_first", [False, True])
def test_a_plan_that_reached_the_controller_late_is_in_force_from_its_arrival(sim, answer_first):
    """The controller accepted B (start 1.1 s) only at 1.105 s (within its max_start_lag):
    the commands up to 1.105 s still came from A and are checked against A's bounds, from
    1.106 s on against B's; the first of them is B's boundary sample."""
    ref = Referee(sim.cell)
    ref.add_feasibility(parse_feasibility("left", _record("A", 1.0, 1.3, [1.0, 1.3], [[-1] * 3], [[1] * 3])))
    b = parse_feasibility("left", _record("B", 1.1, 1.3, [1.1, 1.3], [[4] * 3], [[5] * 3]))
    if answer_first:
        ref.add_trajectory_status("left", 1.1, accepted=True, received_at=1.105)
        ref.add_feasibility(b)
    else:
        ref.add_feasibility(b)
        ref.add_trajectory_status("left", 1.1, accepted=True, received_at=1.105)
    for k in range(1, 300):
        t = 1.0 + k * 1e-3
        ref.add_effort("left", t, (0.5,) * 3 if t < 1.1055 else (4.5,) * 3)
    summ = ref.finish()
    st = summ["torque"]["left"]
    assert (st["violations"], st["boundary"], st["plans_late_at_controller"]) == (0, 1, 1), st
    plans = {p["plan_id"]: p for p in summ["plans"]}
    assert plans["A"]["checked"] == 105 and plans["B"]["checked"] == 299 - 105 - 1


@pytest.mark.parametrize(
    "change, field",
    [
        ({"verdict": "maybe"}, "verdict"),
        ({"t_start": "soon"}, "t_start"),
        ({"min_margin": "[1, 2"}, "min_margin"),
        ({"bounds": json.dumps({"t": [0, 1], "lo": [[0, 0]], "hi": [[1, 1, 1]]})}, "bounds.lo"),
        ({"bounds": json.dumps({"t": [1, 0], "lo": [[0, 0, 0]], "hi": [[1, 1, 1]]})}, "bounds.t"),
        ({"bounds": json.dumps({"t": [0, 1], "lo": [[2, 0, 0]], "hi": [[1, 1, 1]]})}, "bounds.lo"),
        ({"bounds": json.dumps({"t": [0, 1]})}, "bounds"),
    ],
)
def test_bad_feasibility_records_name_the_field(change, field):
    values = _record("X", 0.0, 1.0, [0.0, 1.0], [[0, 0, 0]], [[1, 1, 1]], **change)
    with pytest.raises(RefereeInputError) as err:
        parse_feasibility("left", values)
    assert err.value.field == field
    values = _record("X", 0.0, 1.0, [0.0, 1.0], [[0, 0, 0]], [[1, 1, 1]])
    del values["t_hit"]
    with pytest.raises(RefereeInputError) as err:
        parse_feasibility("left", values)
    assert err.value.field == "t_hit"


def test_time_reversed_ground_truth_is_rejected(sim):
    ref = Referee(sim.cell)
    ref.add_puck(1.0, 0.0, 0.8, 0.0, 0.0)
    with pytest.raises(RefereeInputError) as err:
        ref.add_puck(1.0, 0.0, 0.8, 0.0, 0.0)
    assert err.value.field == "header.stamp"
    ref.add_effort("left", 1.0, (0, 0, 0))
    with pytest.raises(RefereeInputError):
        ref.add_effort("left", 0.5, (0, 0, 0))
    assert ref.torque["left"]["received"] == 1


def test_a_repeated_answer_to_one_joint_state_is_one_command_the_last_counting(sim):
    ref = Referee(sim.cell)
    ref.add_effort("left", 1.0, (1, 0, 0))
    ref.add_effort("left", 1.0, (2, 0, 0))  # the sim resent the state; the controller answered again
    ref.add_effort("left", 1.001, (3, 0, 0))
    st = ref.torque["left"]
    assert (st["received"], st["repeated"], st["missed"]) == (2, 1, 0)
    assert ref.efforts["left"] == [(1.0, (2.0, 0.0, 0.0)), (1.001, (3.0, 0.0, 0.0))]


# --- several pucks (juggling) ----------------------------------------------------------------
# Scripted ground truth in the referee's own free-flight model (juggle_script): the arms rest,
# every contact is one velocity change at a point touching a paddle face or the net.
import juggle_script as J  # noqa: E402

TWO = ("puck", "puck2")


@pytest.fixture(scope="module")
def cell(sim):
    return sim.cell


def _juggle_run(cell, pucks=TWO, t_end=4.4, each_step=None, scripts=None, config=RefereeConfig()):
    scripts = scripts or J.juggle(cell)
    ref = Referee(cell, config, pucks=pucks)
    J.feed(ref, cell, scripts, t_end, each_step=each_step(ref) if each_step else None)
    return ref, scripts


def _puck_thrown_from_rest_and_puck2_into_the_net(cell):
    """puck rests on the bottom board until its throw at 1.00 s (a teleport then); left hits
    it at 1.60, right at 2.40. puck2 is thrown at 1.45, left hits it at 2.05 into the net
    (2.30, left's fault)."""
    fl, fr = J.face_point(cell, "left"), J.face_point(cell, "right")
    a, b = J.PuckScript(cell, "puck"), J.PuckScript(cell, "puck2")
    a.throw(1.0, (0.5, 0.9), fl, 0.6)
    a.hit_to(fr, 0.8)
    a.hit_to(fl, 1.1)
    b.throw(1.45, (0.6, 1.0), fl, 0.6)
    b.hit_to(J.net_point(cell, 0.2), 0.25)
    v = b.samples[-1][3:5]
    b.bounce((-0.6 * v[0], v[1]), 0.05)
    r = float(cell.params["puck"]["radius"])
    a.samples[:0] = [(J._t(k), 0.3, r, 0.0, 0.0) for k in range(500, 1001)]
    return a, b


def test_a_late_set_state_of_one_puck_changes_nothing_of_the_juggle(cell):
    """puck's set_state arrives 1.5 s after its throw, so puck is held at its teleport. puck2
    is held with it: puck2's hit at 2.05 s and its net fault at 2.30 s must enter the shared
    juggling count after puck's hit at 1.60 s, not before it. Events, counts and the fault's
    streak are those of the on-time run."""
    a, b = _puck_thrown_from_rest_and_puck2_into_the_net(cell)
    on_time = Referee(cell, pucks=TWO)
    J.feed(on_time, cell, (a, b), 3.0)
    late = Referee(cell, pucks=TWO)
    J.feed(late, cell, (a, b), 3.0, set_state_delay={"puck": 1.5})
    want, got = on_time.finish(), late.finish()
    assert got["pucks"]["puck"]["counts"]["late_set_states"] == 1

    def events(summ):  # hit reports come out when their hit is settled: in another order
        return sorted((e["t"], e["kind"], e.get("puck")) for e in summ["events"])

    assert events(got) == events(want)
    assert [f["hits_in_a_row"] for f in want["juggle"]["faults"]] == [2]  # puck 1.60, puck2 2.05
    assert got["juggle"] == want["juggle"] and got["score"] == want["score"]


def test_a_held_puck_whose_ground_truth_stops_is_let_go_on_the_others_time(cell):
    """puck teleports, no set_state comes and its ground truth stops: puck2's time releases
    the hold (set_state_hold 1 s), so puck2's net fault is refereed before finish()."""
    a, b = _puck_thrown_from_rest_and_puck2_into_the_net(cell)
    a.samples = [sm for sm in a.samples if sm[0] < 1.2]  # puck's stream stops at 1.2 s
    ref = Referee(cell, RefereeConfig(set_state_hold=1.0), pucks=TWO)
    J.feed(ref, cell, (a, b), 2.4, set_state_delay={"puck": 100.0})  # its set_state never comes
    kinds = [(e.kind, e.data.get("puck")) for e in ref.poll_events()]
    assert ("reset", "puck") in kinds and ("net_fault", "puck2") in kinds, kinds


def test_two_pucks_juggled_count_hits_in_a_row_and_a_fault_of_either_resets_it(cell):
    """Both robots hit both pucks in turn: the count runs over the hits of both; puck2's net
    fault ends its rally and resets the count, puck's rally goes on and counts again."""
    a, b = J.juggle(cell)
    assert J.min_distance(a, b) > 0.1  # the two pucks never touch
    ref, _ = _juggle_run(cell, scripts=(a, b))
    summ = ref.finish()
    kinds = [
        (e["kind"], e.get("puck"), e["robot"]) for e in summ["events"] if e["kind"] in ("hit", "net_fault", "rally_end")
    ]
    assert kinds == [
        ("hit", "puck", "left"),
        ("hit", "puck2", "left"),
        ("hit", "puck", "right"),
        ("hit", "puck2", "right"),
        ("hit", "puck", "left"),
        ("hit", "puck2", "left"),
        ("net_fault", "puck2", "left"),
        ("rally_end", "puck2", "left"),
        ("hit", "puck", "right"),
    ]
    hit_times = [e["t"] for e in summ["events"] if e["kind"] == "hit"]
    assert hit_times == pytest.approx(sorted(a.contacts + b.contacts[:-1]))  # at the scripted contacts
    assert all("puck" in e for e in summ["events"])  # every event of a two-puck cell names its puck

    j = summ["juggle"]
    assert (j["hits"], j["max_hits_in_a_row"], j["hits_in_a_row"]) == (7, 6, 1)
    (fault,) = j["faults"]
    assert (fault["puck"], fault["reason"], fault["loser"], fault["hits_in_a_row"]) == ("puck2", "net_fault", "left", 6)
    assert fault["t"] == pytest.approx(b.contacts[-1])

    s = summ["score"]
    assert (s["juggle/hits"], s["juggle/max_hits_in_a_row"], s["juggle/hits_in_a_row"]) == (7, 6, 1)
    # the first puck's keys as with one puck, puck2's prefixed
    assert (s["throws"], s["hits/left"], s["hits/right"], s["returns/left"], s["returns/right"]) == (1, 2, 2, 2, 1)
    assert (s["rally_active"], s["rally_length"], s["rallies_ended"]) == (True, 3, 0)
    assert (s["puck2/throws"], s["puck2/hits/left"], s["puck2/hits/right"], s["puck2/net_faults/left"]) == (1, 2, 1, 1)
    assert (s["puck2/rally_active"], s["puck2/rallies_ended"], s["puck2/last_rally_length"]) == (False, 1, 2)
    assert not any(k.startswith("puck/") for k in s)
    assert s["efforts/left"] == 0 and "puck2/efforts/left" not in s  # the torque check is one

    # the summary: top-level = the first puck, "pucks" = each
    assert set(summ["pucks"]) == set(TWO)
    p2 = summ["pucks"]["puck2"]
    assert p2["rallies"][0]["reason"] == "net_fault" and p2["rallies"][0]["length"] == 2
    assert summ["rally_open"]["length"] == 3 and p2["rally_open"] is None
    assert [h["puck"] for h in p2["hits"]] == ["puck2"] * 3 and len(summ["hits"]) == 4
    assert summ["pucks"]["puck"]["hits"] == summ["hits"]
    for p in summ["pucks"].values():
        assert p["counts"]["unexplained_impulses"] == 0 and p["counts"]["puck_contacts"] == 0
    json.dumps(summ, allow_nan=False)

    # The first puck's keys are what a single-puck referee says about that puck alone.
    alone = Referee(cell)
    J.feed(alone, cell, [a], 4.4)
    one = alone.finish()
    assert {k: v for k, v in s.items() if not k.startswith(("puck2/", "juggle/"))} == {
        k: v for k, v in one["score"].items() if not k.startswith("juggle/")
    }
    assert one["juggle"]["max_hits_in_a_row"] == 4 and one["juggle"]["hits_in_a_row"] == 4  # its rally's hits


def test_hits_in_a_row_with_one_puck_is_the_hits_of_the_rally(cell):
    """One puck: the count is the robot hits of the running rally, reset at every rally end
    (here a net fault, then a rethrow during play)."""
    a = J.PuckScript(cell, "puck")
    fl, fr = J.face_point(cell, "left"), J.face_point(cell, "right")
    a.throw(1.0, (0.5, 0.9), fl, 0.6)
    a.hit_to(fr, 0.8)
    a.hit_to(fl, 1.1)
    a.hit_to(J.net_point(cell, 0.2), 0.25)  # left into the net
    v = a.samples[-1][3:5]
    a.bounce((-0.6 * v[0], v[1]), 0.05)
    a.throw(3.9, (0.5, 0.9), fl, 0.6)  # next rally: one hit, then rethrown
    a.hit_to(fr, 0.8)
    a.throw(4.8, (0.5, 0.9), fl, 0.6)
    ref = Referee(cell)
    J.feed(ref, cell, [a], 5.0)
    summ = ref.finish()
    assert [r["reason"] for r in summ["rallies"]] == ["net_fault", "rethrown"]
    j = summ["juggle"]
    assert [(f["reason"], f["hits_in_a_row"]) for f in j["faults"]] == [("net_fault", 3), ("rethrown", 1)]
    assert (j["hits"], j["max_hits_in_a_row"], j["hits_in_a_row"]) == (4, 3, 0)
    assert "puck" not in summ["events"][0]  # one puck: events as before
    assert summ["pucks"]["puck"]["score"]["throws"] == 3 == summ["score"]["throws"]


def test_contact_windows_of_puck2_excuse_torques_at_its_hits(cell):
    """One torque check over both robots: around puck2's hit by the right paddle (2.85 s)
    the right arm's commands count apart (during_contact); the same excursion elsewhere, or
    with a referee that knows only the first puck, is a violation."""
    t0, t1 = 2.7, 3.0
    rec = _record("R", t0, t1, [t0, 2.85, t1], [[-1.0] * 3] * 2, [[1.0] * 3] * 2)
    t_c = 2.85

    def efforts(ref):
        ref.add_feasibility(parse_feasibility("right", rec))

        def each(t):
            k = round(t * 1000)
            if 2650 <= k <= 3050:
                tau = 5.0 if 2849 <= k <= 2890 else 3.0 if k == 2750 else 0.0
                ref.add_effort("right", t, (tau, 0.0, 0.0))

        return each

    ref, (a, b) = _juggle_run(cell, each_step=efforts, config=GUARDS_50MS)
    assert t_c in b.contacts and not any(t0 <= t <= t1 for t in a.contacts)
    summ = ref.finish()
    st = summ["torque"]["right"]
    (h,) = [h for h in summ["pucks"]["puck2"]["hits"] if h["robot"] == "right"]
    assert h["t_contact"] == pytest.approx(t_c)
    lo, hi = h["t_contact"] - 0.002, h["t_contact"] + h["contact_duration"] + 0.05  # the guard window
    window = [t for t in (round(k * 1e-3, 9) for k in range(2700, 3001)) if lo <= t <= hi]
    assert 50 <= len(window) <= 55
    assert (st["violations"], st["boundary"], st["during_contact"]) == (1, 2, len(window)), st
    assert st["worst"]["t"] == pytest.approx(2.75) and st["max_excess"] == pytest.approx(2.0)
    assert st["during_contact_max_excess"] == pytest.approx(4.0)
    assert st["checked"] == 301 - 2 - len(window)

    only_first, _ = _juggle_run(cell, pucks=("puck",), each_step=efforts, config=GUARDS_50MS)
    st1 = only_first.finish()["torque"]["right"]
    assert st1["during_contact"] == 0 and st1["violations"] == 1 + 42, st1  # 2.849 .. 2.890 outside too


def test_torque_check_waits_for_the_ground_truth_of_a_contact(cell):
    """The ground truth of both pucks reaches the referee 0.5 s after the effort commands (a
    stalled reliable stream): the check waits for it, so the torques around puck2's hit by
    the right paddle count apart as with the streams in step; checked 0.2 s behind the
    commands alone they were 42 more violations."""
    t0, t1 = 2.7, 3.0
    rec = _record("R", t0, t1, [t0, 2.85, t1], [[-1.0] * 3] * 2, [[1.0] * 3] * 2)

    def efforts_ahead(ref):
        ref.add_feasibility(parse_feasibility("right", rec))

        def each(t):
            k = round(t * 1000) + 500  # the commands of 0.5 s later
            if 2650 <= k <= 3400:  # after 3.0 s in force of no plan
                tau = 5.0 if 2849 <= k <= 2890 else 3.0 if k == 2750 else 0.0
                ref.add_effort("right", round(k * 1e-3, 9), (tau, 0.0, 0.0))

        return each

    ref, _ = _juggle_run(cell, each_step=efforts_ahead, config=GUARDS_50MS)
    st = ref.finish()["torque"]["right"]
    assert (st["violations"], st["boundary"]) == (1, 2), st
    assert 50 <= st["during_contact"] <= 55 and st["during_contact_max_excess"] == pytest.approx(4.0)
    assert st["waited_ground_truth_max"] == pytest.approx(0.5, abs=2e-3) and st["checked_before_heard"] == 0
    assert st["waited_joint_states_max"] == 0.0  # no efforts in these joint states


def test_a_hit_takes_the_request_meant_for_its_puck(cell):
    """Two pucks reach the left paddle 40 ms apart, at -5 cm and +5 cm along it. Requests are
    not labelled: each hit takes the latest request whose hit position is nearest to its puck
    at t_hit (the latest by arrival alone would give puck's hit puck2's request)."""
    a, b = J.PuckScript(cell, "puck"), J.PuckScript(cell, "puck2")
    a.throw(1.0, (0.5, 0.9), J.face_point(cell, "left", -0.05), 0.6)
    a.hit_to(J.face_point(cell, "right", -0.05), 0.8)
    b.throw(1.04, (0.6, 1.0), J.face_point(cell, "left", 0.05), 0.6)
    b.hit_to(J.face_point(cell, "right", 0.05), 0.8)
    assert J.min_distance(a, b) > 0.08  # they never touch
    x, y, phi = cell.params["arm"]["rest_task"]
    along = np.array([math.cos(phi), math.sin(phi)])

    def req(t_request, t_hit, s):
        p = np.array([x, y]) + s * along
        return HitRequest("left", t_request, t_hit, (p[0], p[1], phi), (0.0, 0.0, 0.0))

    requests = {
        0.9: req(0.9, 1.61, -0.05),  # an earlier estimate of puck's hit ...
        1.0: req(1.0, 1.60, -0.05),  # ... refined: this one is in force
        1.1: req(1.1, 1.64, 0.05),
    }  # puck2's, arriving last

    def each_step(ref):
        def each(t):
            if t in requests:
                ref.add_hit_request(requests[t])

        return each

    ref, _ = _juggle_run(cell, t_end=1.9, each_step=each_step, scripts=(a, b))
    summ = ref.finish()
    (ha,), (hb,) = summ["hits"], summ["pucks"]["puck2"]["hits"]
    assert ha["t_contact"] == pytest.approx(1.60) and hb["t_contact"] == pytest.approx(1.64)
    assert ha["request"]["t_hit"] == pytest.approx(1.60) and ha["request"]["t_request"] == pytest.approx(1.0)
    assert hb["request"]["t_hit"] == pytest.approx(1.64) and hb["request"]["t_request"] == pytest.approx(1.1)
    for h in (ha, hb):  # the paddle rests at the centre: 5 cm from either request
        assert h["at_contact"]["position_error_mm"] == pytest.approx(50.0, abs=1e-6)
    s = summ["score"]
    assert s["hits_matched/left"] == 1 and s["puck2/hits_matched/left"] == 1
    assert s["hit_position_error_mm_mean/left"] == pytest.approx(50.0, abs=1e-6)

    # one puck, same requests: the latest within the window (puck2's) as before
    alone = Referee(cell)
    J.feed(alone, cell, [a], 1.9, each_step=each_step(alone))
    assert alone.finish()["hits"][0]["request"]["t_request"] == pytest.approx(1.1)


def test_two_pucks_colliding_in_mujoco_is_a_puck_contact(sim):
    """The real two-puck cell (AirTableSim(pucks=...)): puck thrown into puck2, both falling
    alike, so they meet head-on in the air. A puck_contact for each, no hit, no
    unexplained impulse; a referee that knows only one puck cannot explain the impulse."""
    try:
        two = AirTableSim(pucks=TWO)
    except TypeError:
        pytest.skip("AirTableSim has no pucks yet")
    two.reset()
    refs = {"two": Referee(two.cell, pucks=TWO), "one": Referee(two.cell)}
    for _ in range(5):
        two.step()
    t = two.time_ns / 1e9
    for name, st in (
        ("puck", PuckState(-0.3, 0.8, 0.0, 1.5, 0.0, 0.0)),
        ("puck2", PuckState(0.3, 0.8, 0.0, 0.0, 0.0, 0.0)),
    ):
        two.set_puck_state(st, name)
        for ref in refs.values():
            if name in ref.pucks:
                ref.add_set_state(t, st.x, st.y, st.vx, st.vy, puck=name)
    for _ in range(500):
        two.step()
        t = two.time_ns / 1e9
        for ref in refs.values():
            for r in ROBOTS:
                q, qd = two.arm_state(r)
                ref.add_paddle(r, t, q, qd)
            for name in ref.pucks:
                s = two.puck_state(name)
                ref.add_puck(t, s.x, s.y, s.vx, s.vy, puck=name)
    summ = refs["two"].finish()
    contacts = [e for e in summ["events"] if e["kind"] == "puck_contact"]
    assert sorted((e["puck"], e["other"]) for e in contacts) == [("puck", "puck2"), ("puck2", "puck")], summ["events"]
    assert abs(contacts[0]["t"] - contacts[1]["t"]) <= 0.002
    gap = math.hypot(contacts[0]["x"] - contacts[1]["x"], contacts[0]["y"] - contacts[1]["y"])
    assert gap == pytest.approx(2 * two.cell.params["puck"]["radius"], abs=0.005)  # rim to rim
    for p in summ["pucks"].values():
        assert p["counts"]["puck_contacts"] == 1 and p["counts"]["unexplained_impulses"] == 0
        assert p["score"]["hits/left"] == p["score"]["hits/right"] == 0
    assert summ["score"]["throws"] == 1 and summ["score"]["puck2/resets"] == 1  # puck2 was placed at rest
    assert summ["rally_open"] is not None  # the collision is no fault
    assert refs["one"].finish()["counts"]["unexplained_impulses"] > 0


def test_puck_names_are_validated(cell):
    for bad in ([], ["puck", "puck"], ["Puck"], "puck", ["puck", "2nd"]):
        with pytest.raises(ValueError, match="pucks"):
            Referee(cell, pucks=bad)
    ref = Referee(cell, pucks=TWO)
    with pytest.raises(RefereeInputError) as err:
        ref.add_puck(1.0, 0.0, 0.8, 0.0, 0.0, puck="puck3")
    assert err.value.field == "puck"
    ref.add_puck(1.0, 0.0, 0.8, 0.0, 0.0, puck="puck2")  # each puck's stamps on their own
    ref.add_puck(1.0, 0.5, 0.8, 0.0, 0.0)
    with pytest.raises(RefereeInputError) as err:
        ref.add_puck(1.0, 0.0, 0.8, 0.0, 0.0, puck="puck2")
    assert err.value.field == "header.stamp"


def test_an_unexplained_impulse_in_a_robots_half_guards_its_torque_check(sim):
    """A push of the puck that no touch explains (a paddle contact the referee did not see)
    counts as a contact of the robot in whose half it happened: its torques there are
    counted apart (during_contact), not as violations; the other robot's are not excused."""
    run = Run(sim)
    run.throw(-0.5, 0.8, -0.2, 0.0)
    run.step(100)
    s = run.sim.puck_state()
    t_k = run.t
    assert not run.ref._near_contact("left", t_k + 0.01)
    run.sim.set_puck_state(PuckState(s.x, s.y, 0.0, s.vx + 1.0, s.vy + 0.5, 0.0))  # nobody touched it
    run.step(30)
    assert run.ref.counts["unexplained_impulses"] >= 1
    assert run.ref._near_contact("left", t_k + 0.01)
    assert not run.ref._near_contact("right", t_k + 0.01)
    assert not run.ref._near_contact("left", t_k - 0.1)
