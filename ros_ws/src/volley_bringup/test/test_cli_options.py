"""`volley launch cell` / `volley demo` options that set node parameters (issue #6)."""

from __future__ import annotations

import pytest

from volley_bringup import cells, cli


@pytest.mark.parametrize("argv", [["launch", "cell", "--scenario", "juggle"], ["demo", "--scenario", "juggle"]])
def test_clock_period_reaches_the_sim_and_only_when_given(argv):
    parser = cli.build_parser()
    args = parser.parse_args(argv + ["--clock-period", "0.02"])
    assert args.clock_period == 0.02 and cli._cell_overrides(args) == {"air_table_sim": {"clock_period": 0.02}}
    nodes = cells.cell_nodes("juggle", overrides=cli._cell_overrides(args))
    (sim,) = [n for n in nodes if n.label == "air_table_sim"]
    assert sim.parameters["clock_period"] == 0.02
    assert all("clock_period" not in n.parameters for n in nodes if n is not sim)
    plain = parser.parse_args(argv)
    assert plain.clock_period is None and cli._cell_overrides(plain) == {}


@pytest.mark.parametrize("argv", [["launch", "cell", "--scenario", "human"], ["demo", "--scenario", "human"]])
def test_realtime_priority_and_affinity_reach_the_1khz_path_only(argv):
    args = cli.build_parser().parse_args(argv + ["--realtime-priority", "50", "--cpu-affinity", "1"])
    nodes = cells.cell_nodes("human", overrides=cli._cell_overrides(args))
    rt = {"realtime_priority": 50, "lock_memory": True, "cpu_affinity": [1]}
    for n in nodes:
        got = {k: n.parameters[k] for k in rt if k in n.parameters}
        assert got == (rt if n.label in ("air_table_sim", "left/ct_pd_controller", "right/ct_pd_controller") else {}), (
            n.label
        )


@pytest.mark.parametrize(
    "bad",
    [["--realtime-priority", "100"], ["--realtime-priority", "-1"], ["--cpu-affinity", "a"], ["--cpu-affinity", "-1"]],
)
def test_bad_realtime_options_are_usage_errors(bad, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.build_parser().parse_args(["demo"] + bad)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert bad[0] in err and "Traceback" not in err


@pytest.mark.parametrize("bad", ["0.0005", "0.0015", "0.2", "fast", "nan"])
def test_a_clock_period_off_the_1_ms_grid_or_out_of_range_is_a_usage_error(bad, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.build_parser().parse_args(["demo", "--clock-period", bad])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "--clock-period" in err and bad in err and "Traceback" not in err
    assert "not a number of seconds" in err or "whole number of 1 ms sim steps" in err, err


@pytest.mark.parametrize("argv", [["launch", "cell"], ["demo"]])
def test_seed_reaches_each_pucks_thrower_and_tracker_only(argv):
    parser = cli.build_parser()
    args = parser.parse_args(argv + ["--scenario", "juggle", "--seed", "7"])
    nodes = cells.cell_nodes("juggle", overrides=cli._cell_overrides(args))
    want = {"puck_thrower": 7, "mocap_tracker": 7, "puck2/puck_thrower": 8, "puck2/mocap_tracker": 8}
    assert {n.label: n.parameters["seed"] for n in nodes if "seed" in n.parameters} == want
    plain = cells.cell_nodes(
        "juggle", overrides=cli._cell_overrides(parser.parse_args(argv + ["--scenario", "juggle"]))
    )
    assert {n.label: n.parameters["seed"] for n in plain if "seed" in n.parameters} == {
        "puck_thrower": 0,
        "puck2/puck_thrower": 1,
    }  # the shipped seeds: the thrower's per puck, the trackers' from mocap_tracker.yaml
    assert cells.seed_overrides("default", 7) == {}  # no thrower, no tracker


@pytest.mark.parametrize("bad", ["-1", "1.5", "x"])
def test_a_bad_seed_is_a_usage_error(bad, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.build_parser().parse_args(["demo", "--seed", bad])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "--seed" in err and bad in err and "Traceback" not in err
