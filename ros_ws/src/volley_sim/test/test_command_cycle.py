"""volley_sim.command_cycle: the age of the command applied at each step and the round trip."""

import pytest

from volley_sim.command_cycle import AGE_CAP, NO_COMMAND, CommandAges

MS = 1_000_000


def test_ages_count_steps_back_to_the_state_the_command_answers():
    c = CommandAges(["left"], MS)
    assert c.applied("left", 0, None) == NO_COMMAND
    assert c.applied("left", 5 * MS, 5 * MS) == 0
    assert c.applied("left", 6 * MS, 5 * MS) == 1
    assert c.applied("left", 60 * MS, 5 * MS) == AGE_CAP
    assert c.misses("left") == 3
    assert dict(c.ages["left"]) == {NO_COMMAND: 1, 0: 1, 1: 1, AGE_CAP: 1}
    text = c.describe("left")
    assert text.startswith("age none: 25 %, 0: 25 %, 1: 25 %, >=10: 25 %"), text
    values = c.values("left")
    assert values["command_age/left/0"] == "1" and values["command_age/left/none"] == "1"


def test_latency_is_from_the_answered_state_going_out():
    c = CommandAges(["left", "right"], MS, history=8)
    c.published(3 * MS, 10.0)
    c.published(4 * MS, 10.001)
    c.accepted("left", 3 * MS, 4 * MS, 10.0012)  # answered state 3, arrived after state 4 went out
    c.accepted("right", 4 * MS, 4 * MS, 10.0013)
    c.accepted("right", 4 * MS - 20 * MS, 4 * MS, 10.0014)  # older than the history: not timed
    # percentiles to the upper edge of a 10 us bin, never above the largest latency seen
    assert c.latency_percentile_us("left", 50) == pytest.approx(1200.0)
    assert c.latency_percentile_us("right", 99) == pytest.approx(300.0)
    for _ in range(99):
        c.accepted("right", 4 * MS, 4 * MS, 10.00105)  # 50 us
    assert c.latency_percentile_us("right", 50) == pytest.approx(50.0)
    assert c.latency_percentile_us("right", 99) == pytest.approx(50.0)
    assert c.latency_percentile_us("right", 99.9) == pytest.approx(300.0)
    assert c.describe("left") == "no steps"
    c.applied("left", 4 * MS, 3 * MS)
    assert c.describe("left") == "age 1: 100 %; latency p50 1200 us p99 1200 us max 1200 us"
    assert c.values("right")["command_latency_us/right/p50"] == "50"
