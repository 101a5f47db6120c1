"""node_runtime.run_nodes: a stop while a node is still starting is a clean stop."""

from volley_common.node_runtime import run_nodes


def _interrupted_while_starting():
    """What Ctrl-C does to a node still in its constructor: the context is shut down, and
    the node's next create_* call fails."""
    import rclpy
    from rclpy.node import Node

    rclpy.try_shutdown()
    return Node("too_late")


def _bad_parameter():
    raise ValueError("compute_budget must be in [0.001, 1], got 5")


def test_a_stop_during_start_up_exits_0():
    assert run_nodes([_interrupted_while_starting], "probe", args=[]) == 0


def test_a_bad_parameter_still_exits_2():
    assert run_nodes([_bad_parameter], "probe", args=[]) == 2
