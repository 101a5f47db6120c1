"""The topic-level test the README shows, verbatim below the marker line (and
test_the_readme_shows_this_example keeps the two equal)."""

import pathlib


def test_the_readme_shows_this_example():
    example = pathlib.Path(__file__).read_text().split("# --- README example ---\n")[1]
    readme = (pathlib.Path(__file__).parents[1] / "README.md").read_text()
    assert f"```python\n{example}```" in readme


# --- README example ---
from rosgraph_msgs.msg import Clock
from volley_bringup import cells


def test_sim_time_goes_forward(ros_graph):
    ros_graph.start(cells.cell_nodes())  # the sim and both controllers, in a domain of its own
    ticks = []
    ros_graph.node.create_subscription(Clock, "/clock", ticks.append, 10)
    ros_graph.wait_until(lambda: len(ticks) >= 10, timeout=60, what="10 /clock messages")
    t = [c.clock.sec + c.clock.nanosec * 1e-9 for c in ticks]
    assert t == sorted(t) and t[-1] > t[0]
