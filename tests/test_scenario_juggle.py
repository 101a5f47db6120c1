"""The `juggle` scenario end to end (issue #6, the paper's Fig. 11): two pucks, both robots in
cooperative mode, the left one returning both on a low orbit, the right one on a high orbit;
every node a real process in lockstep (sim with two pucks, a tracker and a hit_strategy per
puck, one deformation_planner per robot that chains the hits, a thrower per puck, the
referee), judged by the referee's JSON summary."""

from __future__ import annotations

import pytest

pytestmark = pytest.mark.timeout(900)
SIM_TIME = 30.0


@pytest.mark.slow
def test_juggle_two_pucks_both_robots(ros_graph, tmp_path):
    s = ros_graph.run_scenario("juggle", SIM_TIME, tmp_path / "referee.json", wall_timeout=800)
    jug, pucks = s["juggle"], s["pucks"]
    hits = {p: {r: pucks[p]["score"][f"hits/{r}"] for r in ("left", "right")} for p in pucks}
    excess = {r: s["torque"][r]["max_excess"] for r in ("left", "right")}
    print(
        f"\njuggle {SIM_TIME:g} s: {jug['hits']} hits, max {jug['max_hits_in_a_row']} in a row, "
        f"{len(jug['faults'])} faults {[(f['puck'], f['reason'], f['hits_in_a_row']) for f in jug['faults']]}; "
        f"hits per puck and robot {hits}; torque max excess outside contacts {excess}; hit error medians "
        f"{s['hit_accuracy'].get('position_error_mm_median', float('nan')):.2f} mm, "
        f"|{s['hit_accuracy'].get('timing_error_ms_median_abs', float('nan')):.1f}| ms"
    )
    assert set(pucks) == {"puck", "puck2"}
    # both pucks were in the air together and both robots hit both of them
    assert all(hits[p][r] >= 1 for p in pucks for r in ("left", "right")), hits
    # the 20 in a row. With hit_spacing 1.0 s (cells.JUGGLE_HIT_SPACING, 2026-12-23)
    # two 30 s runs had 52 and 52 in a row, no fault (four 60 s runs: 96, 108, 45, 56); with 0.9 s
    # six had 40-54; with 0.8 s fifteen had 18-52 (median 24), 20 missed in one of them
    assert jug["max_hits_in_a_row"] >= 20, jug
    # Torques outside their certified bounds away from contacts: none in the 30 s run after the
    # fix of online_planner's chaining (an update of a chained plan started before the arm was
    # back at rest: the controller refused the jump and kept its motion, the referee compared it
    # with the refused plan's bounds -- 242 samples up to 5.8 Nm in the run that found it).
    # Asserted: rare -- under 1 % of the checked samples.
    for r in ("left", "right"):
        t = s["torque"][r]
        assert t["checked"] > 1000 and t["violations"] <= 0.01 * t["checked"], (r, t)
        # and the controller took every plan the planner published, but for one that reached
        # it after its start (the planner's /clock lags on a loaded machine; the planner then
        # goes on from the plan the arm follows: trajectory_status): any other refusal means
        # the two disagree about the arm's state
        out = ros_graph.group.output(f"{r}/ct_pd_controller")
        refused = [line for line in out if "rejected joint_trajectory" in line]
        assert all("header.stamp: starts" in line and "in the past" in line for line in refused), refused
        summary = [line for line in out if "summary:" in line]
        assert summary and "trajectories accepted" in summary[-1], summary
        n_refused = int(summary[-1].split("/ rejected ")[1].split(",")[0])
        assert n_refused <= 3, summary
