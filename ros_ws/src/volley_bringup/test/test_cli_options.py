"""`volley launch cell` / `volley demo` options that set node parameters (issue #6)."""
from __future__ import annotations

import pytest

from volley_bringup import cells, cli


@pytest.mark.parametrize("argv", [["launch", "cell", "--scenario", "juggle"], ["demo", "--scenario", "juggle"]])
def test_clock_period_reaches_the_sim_and_only_when_given(argv):
    parser = cli.build_parser()
    args = parser.parse_args(argv + ["--clock-period", "0.01"])
    assert args.clock_period == 0.01 and cli._sim_overrides(args) == {"clock_period": 0.01}
    nodes = cells.cell_nodes("juggle", overrides={"air_table_sim": cli._sim_overrides(args)})
    (sim,) = [n for n in nodes if n.label == "air_table_sim"]
    assert sim.parameters["clock_period"] == 0.01
    assert all("clock_period" not in n.parameters for n in nodes if n is not sim)
    plain = parser.parse_args(argv)
    assert plain.clock_period is None and cli._sim_overrides(plain) == {}


@pytest.mark.parametrize("bad", ["0.0005", "0.0015", "0.2", "fast", "nan"])
def test_a_clock_period_off_the_1_ms_grid_or_out_of_range_is_a_usage_error(bad, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.build_parser().parse_args(["demo", "--clock-period", bad])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "--clock-period" in err and bad in err and "Traceback" not in err
    assert "not a number of seconds" in err or "whole number of 1 ms sim steps" in err, err
