"""Throws of the emulated human opponent, flown in MuJoCo."""

import numpy as np
import pytest

from volley_sim.sim_core import AirTableSim
from volley_sim.sim_core import PuckState
from volley_sim.throws import RallyWatch, Thrower, closest_approach, in_turn, release_velocity


def test_release_velocity_reaches_the_target_in_the_damped_flight():
    g, c = 2.539, 0.05
    p0, p1, t = np.array([0.6, 0.3]), np.array([-0.6, 0.5]), 0.8
    v = release_velocity(p0, p1, t, g, c)
    dt, p, vel = 1e-5, p0.copy(), v.copy()
    for _ in range(int(round(t / dt))):
        vel += dt * (np.array([0.0, -g]) - c * vel)
        p += dt * vel
    np.testing.assert_allclose(p, p1, atol=2e-4)


@pytest.mark.parametrize("robot", ["left", "right"])
def test_throws_clear_the_net_and_reach_the_robots_field(robot):
    sim = AirTableSim()
    thrower = Thrower(sim.cell.gravity_in_plane, sim.cell.params["puck"]["linear_damping"], seed=3)
    net = sim.cell.params["table"]["net_height"] + sim.cell.params["puck"]["radius"]
    sign = -1.0 if robot == "left" else 1.0
    rest = {r: sim.cell.rest_q(r) for r in ("left", "right")}
    ok, speeds = 0, []
    for _ in range(60):
        s = thrower.throw(robot)
        speeds.append(np.hypot(s.vx, s.vy))
        sim.reset()
        sim.set_puck_state(s)
        crossed_above_net = reached = False
        prev_x = s.x
        for _ in range(1500):
            for r in ("left", "right"):  # a stiff joint PD keeps the arms at rest, out of the way
                q, qd = sim.arm_state(r)
                sim.apply_effort(r, 300.0 * (rest[r] - q) - 20.0 * qd)
            sim.step()
            p = sim.puck_state()
            if np.sign(prev_x) != np.sign(p.x) and p.y > net:
                crossed_above_net = True
            if sign * p.x > 0.35:
                reached = True
                break
            prev_x = p.x
        ok += crossed_above_net and reached
    print(
        f"\n{robot}: {ok}/60 throws over the net into the field; release speed "
        f"{np.min(speeds):.2f}-{np.max(speeds):.2f} m/s (median {np.median(speeds):.2f})"
    )
    assert ok >= 57
    assert 1.0 < np.median(speeds) < 4.0  # a speed a person slides a puck with


MS = 1_000_000


def _feed(watch, samples):
    """samples: (t_ms, speed, y); the first t_ms at which the watch says the rally is over."""
    return next((t for t, v, y in samples if watch.over(t * MS, v, y)), None)


def test_rally_watch_ignores_the_old_puck_before_the_throw_lands():
    """The sim applies a set_state a few steps after its stamp: the samples in between still
    show the old puck resting on the bottom board. They neither end the rally as 'lost' nor
    as 'resting'; the touch of the bottom board after the flight does, settle_time later."""
    w = RallyWatch(settle_time=0.3, rest_speed=0.3, lost_below_y=0.04, rally_timeout=60.0)
    assert _feed(w, [(t, 0.0, 0.03) for t in range(0, 2000)]) is None  # before any throw
    w.thrown(2000 * MS)
    stale = [(t, 0.0, 0.03) for t in range(2001, 2400)]  # 400 ms of the old puck
    flight = [(t, 1.5, 0.3) for t in range(2400, 3000)]
    landed = [(t, 0.8, 0.03) for t in range(3000, 4000)]
    assert _feed(w, stale + flight + landed) == 3300


def test_rally_watch_rest_and_timeout():
    w = RallyWatch(settle_time=0.3, rest_speed=0.05, lost_below_y=0.0, rally_timeout=6.0)
    w.thrown(0)
    # flies, comes to rest at y = 0.5 at 1 s: over 0.3 s later; below y = 0.04 does not count (off)
    assert _feed(w, [(t, 1.0, 0.02) for t in range(1, 1000)] + [(t, 0.0, 0.5) for t in range(1000, 2000)]) == 1300
    w.thrown(10_000 * MS)
    # a moving puck is not resting; the rally times out 6 s after the throw
    assert _feed(w, [(t, 1.0, 0.5) for t in range(10_001, 17_000)]) == 16_000
    # a throw the sim never applies: the old puck rests on, only the timeout ends the rally
    w.thrown(20_000 * MS)
    assert _feed(w, [(t, 0.0, 0.5) for t in range(20_001, 27_000)]) == 26_000


def test_closest_approach_of_a_throw_to_the_other_pucks():
    g, c, table = 2.5, 0.0, (1.2, 1.6, 0.035)
    throw = PuckState(0.4, 0.3, 0.0, -1.0, 1.0, 0.0)
    assert closest_approach(throw, [], g, c, *table, horizon=1.0) == float("inf")
    assert closest_approach(throw, [throw], g, c, *table, horizon=1.0) == 0.0
    # a mirrored throw from the other side meets it at x = 0 after 0.4 s, not within 0.2 s
    mirror = PuckState(-0.4, 0.3, 0.0, 1.0, 1.0, 0.0)
    assert closest_approach(throw, [mirror], g, c, *table, horizon=1.0) < 1e-9
    assert closest_approach(throw, [mirror], g, c, *table, horizon=0.2) == pytest.approx(0.4)
    # a puck lying on the bottom board stays there: one dropped from 0.3 m above lands on it
    lying = PuckState(-0.1, 0.035, 0.0, 0.0, 0.0, 0.0)
    dropped = PuckState(-0.1, 0.3, 0.0, 0.0, 0.0, 0.0)
    assert closest_approach(dropped, [lying], g, c, *table, horizon=0.3) > 0.1
    assert closest_approach(dropped, [lying], g, c, *table, horizon=1.0) == 0.0
    # damping slows both alike: the same meeting point (x = 0) a little later, between two
    # 10 ms samples (closing at 2 m/s: within 2 cm)
    assert closest_approach(throw, [mirror], g, 0.2, *table, horizon=1.0) < 0.02


def test_a_throw_is_in_turn_once_the_other_puck_crossed_the_net_away_from_the_target():
    """in_turn: the other puck just past the net (within the band) moving away from the
    target robot; before the net, beyond the band, or coming back: not in turn; a puck out of
    play (resting, or on the bottom board) does not count."""

    def puck(x, vx, y=0.8, vy=0.5):
        return PuckState(x, y, 0.0, vx, vy, 0.0)

    args = dict(net_band=0.35, rest_speed=0.3, lost_below_y=0.04)
    assert in_turn([], "left", **args)
    assert in_turn([puck(0.2, 1.0)], "left", **args)  # the left robot just returned it
    assert not in_turn([puck(-0.2, 1.0)], "left", **args)  # still in the left field
    assert not in_turn([puck(0.5, 1.0)], "left", **args)  # beyond the band
    assert not in_turn([puck(0.2, -1.0)], "left", **args)  # coming at the left robot
    assert in_turn([puck(-0.2, -1.0)], "right", **args)  # mirrored for the right robot
    assert not in_turn([puck(0.2, 1.0)], "right", **args)
    assert in_turn([puck(-0.6, 0.0, vy=0.1)], "left", **args)  # resting: out of play
    assert in_turn([puck(-0.6, 1.0, y=0.03)], "left", **args)  # on the bottom board: lost
    assert not in_turn([puck(0.2, 1.0), puck(-0.6, 1.0)], "left", **args)  # every one must be
    # a band that starts in the target's field: just after the target robot's hit
    early = dict(args, band_start=-0.4)
    assert in_turn([puck(-0.2, 1.0)], "left", **early)
    assert not in_turn([puck(0.2, 1.0)], "left", **early)  # past the band's end (-0.05 m)
    assert not in_turn([puck(-0.5, 1.0)], "left", **early)  # not yet in it
    assert not in_turn([puck(-0.2, -1.0)], "left", **early)  # coming at the left robot
    assert in_turn([puck(0.2, -1.0)], "right", **early)  # mirrored
