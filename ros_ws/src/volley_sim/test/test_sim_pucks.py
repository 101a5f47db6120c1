"""AirTableSim with two pucks (juggling), without ROS: each puck is placed, validated, read
and reset on its own; the default sim is the single-puck one."""

import math

import numpy as np
import pytest

from volley_sim.sim_core import AirTableSim, CommandError, PuckState

TWO = ("puck", "puck2")


@pytest.fixture
def sim():
    return AirTableSim(pucks=TWO)


def _state(s: PuckState) -> tuple:
    return (s.x, s.y, s.yaw, s.vx, s.vy, s.wz)


def test_default_sim_has_the_single_puck():
    sim = AirTableSim()
    assert sim.pucks == ("puck",) and sim.model.nq == 9
    assert _state(sim.puck_state()) == _state(sim.puck_state("puck"))
    with pytest.raises(ValueError, match="puck2"):
        sim.puck_state("puck2")
    with pytest.raises(ValueError, match="puck2"):
        sim.set_puck_state(PuckState(0.3, 0.8, 0, 0, 0, 0), "puck2")


def test_both_pucks_start_at_their_rest_positions(sim):
    rest = {n: sim.cell.puck_index(n).rest for n in TWO}
    assert rest["puck"] == tuple(sim.cell.params["puck"]["initial_position"])
    assert rest["puck2"] == (-rest["puck"][0], rest["puck"][1])
    for n in TWO:
        s = sim.puck_state(n)
        assert (s.x, s.y) == rest[n] and (s.vx, s.vy, s.wz) == (0.0, 0.0, 0.0)


def test_set_state_on_puck2_moves_only_puck2(sim):
    twin = AirTableSim(pucks=TWO)  # the same cell without the throw
    for s in (sim, twin):
        for _ in range(20):
            s.step()
    before = _state(sim.puck_state("puck"))
    sim.set_puck_state(PuckState(0.5, 1.0, 0.3, -1.0, 1.5, 4.0), "puck2")
    assert _state(sim.puck_state("puck2")) == pytest.approx((0.5, 1.0, 0.3, -1.0, 1.5, 4.0))
    assert _state(sim.puck_state("puck")) == before  # not touched at all
    for _ in range(300):
        assert sim.step() is None
        twin.step()
    assert _state(sim.puck_state("puck")) == pytest.approx(_state(twin.puck_state("puck")), abs=1e-9)
    p2 = sim.puck_state("puck2")
    assert math.hypot(p2.x - 0.5, p2.y - 1.0) > 0.2, "puck2 should have flown"
    assert math.hypot(p2.x - twin.puck_state("puck2").x, p2.y - twin.puck_state("puck2").y) > 0.2


def test_bad_states_are_rejected_per_puck(sim):
    sim.set_puck_state(PuckState(-0.5, 1.0, 0.0, 0.0, 0.0, 0.0), "puck")
    before = {n: _state(sim.puck_state(n)) for n in TWO}
    for bad, field in [
        (PuckState(5.0, 0.8, 0, 0, 0, 0), "pose.position"),
        (PuckState(0.0, math.nan, 0, 0, 0, 0), "pose/twist"),
        (PuckState(0.0, 0.8, 0, 50.0, 0, 0), "twist"),
        (PuckState(-0.46, 1.01, 0, 0, 0, 0), "pose.position"),
    ]:  # on top of puck
        with pytest.raises(CommandError) as err:
            sim.set_puck_state(bad, "puck2")
        assert err.value.field == field
    with pytest.raises(CommandError, match="overlaps puck 'puck'"):
        sim.set_puck_state(PuckState(-0.46, 1.01, 0, 0, 0, 0), "puck2")
    assert {n: _state(sim.puck_state(n)) for n in TWO} == before  # rejected input changed nothing
    # Moving a puck to where it already is is no overlap with itself.
    sim.set_puck_state(PuckState(-0.5, 1.0, 0.0, 0.0, 0.0, 0.0), "puck")
    sim.reject("/sim/puck2/set_state", CommandError("pose.position", "test"))
    assert sim.counters.rejected["/sim/puck2/set_state: pose.position"] == 1
    assert sim.counters.rejected["/sim/puck/set_state: pose.position"] == 0


def test_reset_puts_every_puck_back(sim):
    sim.set_puck_state(PuckState(0.5, 1.0, 0.3, -1.0, 1.5, 4.0), "puck2")
    sim.set_puck_state(PuckState(-0.5, 1.2, 0.0, 1.0, 0.5, 0.0), "puck")
    for _ in range(50):
        sim.step()
    sim.reset()
    for n in TWO:
        s = sim.puck_state(n)
        assert (s.x, s.y) == sim.cell.puck_index(n).rest and (s.vx, s.vy, s.wz) == (0.0, 0.0, 0.0)


def test_nan_state_resets_both_pucks_and_stepping_goes_on(sim):
    sim.set_puck_state(PuckState(0.5, 1.0, 0.3, -1.0, 1.5, 4.0), "puck2")
    sim.data.qvel[sim.cell.puck_index("puck2").dof[0]] = math.nan
    problem = sim.step()
    assert problem is not None and sim.counters.instabilities == 1 and sim.counters.resets == 1
    assert np.all(np.isfinite(sim.data.qpos))
    for n in TWO:
        assert (sim.puck_state(n).x, sim.puck_state(n).y) == pytest.approx(sim.cell.puck_index(n).rest, abs=1e-3)
    assert sim.step() is None


def test_thrown_pucks_collide_and_stay_on_the_table(sim):
    """Two fast pucks for 3 s: they meet head-on, bounce, and boards and net contain both."""
    sim.set_puck_state(PuckState(-0.6, 1.0, 0.0, 2.0, 0.0, 0.0), "puck")
    sim.set_puck_state(PuckState(0.6, 1.0, 0.0, -2.0, 0.0, 0.0), "puck2")
    w, length = sim.cell.params["table"]["width"] / 2, sim.cell.params["table"]["length"]
    r = sim.cell.params["puck"]["radius"]
    closest = math.inf
    for k in range(3000):
        assert sim.step() is None
        a, b = sim.puck_state("puck"), sim.puck_state("puck2")
        closest = min(closest, math.hypot(a.x - b.x, a.y - b.y))
        for s in (a, b):
            assert abs(s.x) < w and -0.01 < s.y < length + 0.01
        if k == 400:  # just after the bounce (~0.3 s): they move apart
            assert a.vx < 0 < b.vx
    # Soft contact: at 4 m/s closing speed they overlap by ~1 cm (the boards' 3.9 mm at 1.5 m/s).
    assert 2 * r - 0.015 < closest < 2 * r, f"closest approach {closest:.4f} m: no contact, or passing through"
