"""The realtime cycle (DESIGN.md §6) with real-time scheduling requested, as
`volley launch --sync realtime --realtime-priority 50` starts it: the sim and both CT+PD
controllers run a few seconds paced to the wall clock, say what the OS granted, and the sim
reports each robot's command-age histogram and round-trip latency. Figures are printed, not
asserted (timings belong to bench/cell_rtf.py); what is asserted is that they are there and add up."""

from __future__ import annotations

import os
import re

import pytest

from volley_bringup import cells

pytestmark = pytest.mark.timeout(120)
# The sim and the controllers on different CPUs where there are two: at equal SCHED_FIFO priority
# on one CPU a sim that overruns its period never yields, and the controllers starve.
CPU = max(os.sched_getaffinity(0))
CONTROLLER_CPU = min(os.sched_getaffinity(0))
RT = {"realtime_priority": 50, "lock_memory": True}


def test_a_short_realtime_run_with_priorities_reports_its_cycle_and_its_scheduling(ros_graph):
    nodes = cells.cell_nodes(
        sync="realtime",
        overrides={
            "air_table_sim": {"max_sim_time": 3.0, "cpu_affinity": [CPU], **RT},
            "left/ct_pd_controller": {"cpu_affinity": [CONTROLLER_CPU], **RT},
            "right/ct_pd_controller": {"cpu_affinity": [CONTROLLER_CPU], **RT},
        },
    )
    ros_graph.start(nodes)
    assert ros_graph.group.wait_for_output("air_table_sim", "summary:", timeout=90)
    sim = "\n".join(ros_graph.group.output("air_table_sim"))
    granted = "real-time scheduling granted: SCHED_FIFO priority 50 on" in sim and f"CPUs [{CPU}]" in sim
    refused = "real-time scheduling only partly granted" in sim
    assert granted != refused, sim[-3000:]
    line = next(x for x in sim.splitlines() if "summary:" in x)
    assert "sync_mode=realtime" in line
    assert ("scheduling: SCHED_FIFO priority 50" in line) == granted, line
    steps = int(re.search(r"summary: (\d+) steps", line).group(1))
    assert steps == 3000
    for robot in ("left", "right"):
        m = re.search(rf"{robot}: age ([^;]*); latency (?:p50 (\d+) us p99 (\d+) us|n/a)", line)
        assert m, line
        ages = {k: float(v) for k, v in re.findall(r"(none|>=\d+|\d+): ([\d.e+-]+) %", m.group(1))}
        assert abs(sum(ages.values()) - 100.0) < 0.5, m.group(1)  # every step's command has an age
        missed = int(re.search(rf"'{robot}': (\d+)", line.split("missed commands=")[1]).group(1))
        # a miss is a step whose command was not the answer to that step's state (3 digits shown)
        assert abs(missed - steps * (100.0 - ages.get("0", 0.0)) / 100.0) <= 1.0 + 0.005 * steps, (missed, ages)
        print(f"{robot}: {missed} of {steps} steps missed; {m.group(0)}")
    for label in ("left/ct_pd_controller", "right/ct_pd_controller"):
        out = "\n".join(ros_graph.group.output(label))
        assert ("real-time scheduling granted: SCHED_FIFO priority 50" in out) == granted, out[-2000:]
    print("real-time scheduling", "granted" if granted else "refused", "|", line)
