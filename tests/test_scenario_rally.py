"""The `rally` scenario end to end (issue #6): both robots play one puck cooperatively (eq. 40
with R, K > 0: gentle returns to a well-conditioned hit point of the partner), every node a
real process in lockstep, judged by the referee's JSON summary."""

from __future__ import annotations

import pytest

pytestmark = pytest.mark.timeout(600)
SIM_TIME = 30.0


@pytest.mark.slow
def test_rally_both_robots_keep_the_puck_going(ros_graph, tmp_path):
    s = ros_graph.run_scenario("rally", SIM_TIME, tmp_path / "referee.json", wall_timeout=540)
    score = s["score"]
    rallies = s["rallies"] + ([s["rally_open"]] if s["rally_open"] else [])
    longest = max(r["length"] for r in rallies)
    excess = {r: s["torque"][r]["max_excess"] for r in ("left", "right")}
    print(
        f"\n{score['throws']} throws, rallies {[(r['length'], r.get('reason', 'open')) for r in rallies]}, "
        f"returns left {score['returns/left']} right {score['returns/right']}, torque max excess outside "
        f"contacts {excess}, hit stats {s['hit_stats']}"
    )
    # measured: longest rallies of 7, 8 and 29 returns in 30-40 s runs, 2 in one CI run (3
    # throws: the next throw waited for the puck to rest), 11 with the next throw 0.3 s after
    # the landing (6 throws); the floor leaves room for a compute-budget overrun under load
    assert longest >= 4 and score["returns/left"] + score["returns/right"] >= 8
    assert score["returns/left"] >= 2 and score["returns/right"] >= 2
    # With the referee's former 50 ms guard after a hit, joint 3 went up to 0.024 Nm (0.136 Nm
    # in one CI run) outside its bounds in the ~10 samples right after the guard of most hits:
    # the CT+PD loop's answer to the push, 57 % of it left after 50 ms. With 0.2 s (2 % left)
    # one run gave 29 violations of 19008 samples, up to 0.005 Nm, all 1-3 ms before a plan's
    # t_final (interpolation and the 1 ms hold, outside the certified model). One CI run had
    # 0.357 Nm at the first command of a re-deformation certified with 0.006 Nm of margin:
    # the PD answer to the error the arm inherited from the plan before (the 1 kHz loop keeps
    # it 0.2-2 mrad off mid-swing); plans are now certified from the measured tracking error
    assert max(excess.values()) <= 0.2, {r: s["torque"][r] for r in ("left", "right")}
