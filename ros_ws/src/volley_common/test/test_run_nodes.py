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


def test_the_callers_signal_handling_is_given_back():
    """run_nodes in a process of someone else's (a test, a script): its SIGINT handler and
    wake-up fd are what they were before."""
    import signal

    handler = signal.getsignal(signal.SIGINT)
    run_nodes([_interrupted_while_starting], "probe", args=[])
    assert signal.getsignal(signal.SIGINT) is handler
    assert signal.set_wakeup_fd(-1) == -1
