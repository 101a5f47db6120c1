"""How every node of the cell starts, spins and stops (rclpy; no algorithm code here).

Shared by air_table_sim, ct_pd_controller and the nodes later issues add, so that they all
use the same executor choice and shut down the same way on Ctrl-C / SIGTERM: a summary
line, exit code 0, no traceback (DESIGN.md §7). Bad parameters (a ValueError raised while
constructing the node, or rclpy's ParameterException, e.g. a wrong type) give a FATAL line
and exit code 2.

    def main(args=None):
        return run_node(MyNode, "my_node", args)   # MyNode may define summary() -> str
"""
from __future__ import annotations

import sys
import time


def float_range(lo: float, hi: float) -> list:
    """``floating_point_range`` of a ParameterDescriptor: [lo, hi], any step."""
    from rcl_interfaces.msg import FloatingPointRange
    return [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]


def declare_read_only(node, specs: dict) -> dict:
    """Declare ``specs`` (name -> (default, description, ParameterDescriptor extras such as
    ``floating_point_range``)) as read-only parameters of ``node``; returns name -> value."""
    from rcl_interfaces.msg import ParameterDescriptor
    return {name: node.declare_parameter(name, default, ParameterDescriptor(
                description=desc, read_only=True, **extra)).value
            for name, (default, desc, extra) in specs.items()}


class ThrottledWarnings:
    """``warn(key, text)``: a warning per ``key`` at most every ``period`` wall seconds; the
    next one that goes out says how many were held back meanwhile (DESIGN.md §7)."""

    def __init__(self, logger, period: float):
        from collections import Counter
        self.logger, self.period = logger, float(period)
        self._last: dict = {}
        self._held = Counter()

    def __call__(self, key: str, text: str) -> None:
        now = time.monotonic()
        if now - self._last.get(key, -float("inf")) >= self.period:
            self._last[key] = now
            more = self._held.pop(key, 0)
            self.logger.warning(text + (f" ({more} more since last report)" if more else ""))
        else:
            self._held[key] += 1


def quiet_at_shutdown(callback):
    """Decorator for node callbacks. Ctrl-C can land inside a callback: rclpy raises
    KeyboardInterrupt there, or a publish fails on the context going down. Both are the
    shutdown (the spin loop ends on the context's state), not errors worth a stack trace."""
    def wrapper(self, *args):
        try:
            return callback(self, *args)
        except KeyboardInterrupt:
            try:
                self.context.try_shutdown()
            except Exception:  # noqa: BLE001 - rclpy's own handler got there first
                pass
        except Exception:
            if self.context.ok():
                raise
    wrapper.__doc__ = callback.__doc__
    return wrapper


def make_executor(node, kind: str = "events"):
    """rclpy's EventsExecutor unless ``kind`` is 'single_threaded': its spin_once costs
    about half of the SingleThreadedExecutor's (which rebuilds its wait set on every call),
    and the cell's nodes spin at 1 kHz."""
    from rclpy.executors import SingleThreadedExecutor
    executor = None
    if kind == "events":
        try:
            from rclpy.experimental import EventsExecutor
            executor = EventsExecutor(context=node.context)
        except ImportError:
            node.get_logger().warning("rclpy has no EventsExecutor: using SingleThreadedExecutor")
    if executor is None:
        executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    return executor


def spin_once(executor, context, timeout_sec: float) -> None:
    """executor.spin_once that turns the EventsExecutor's errors during shutdown (a message
    arriving while the context goes down raises a pybind11 RuntimeError) into the
    ExternalShutdownException every node handles."""
    from rclpy.executors import ExternalShutdownException
    try:
        executor.spin_once(timeout_sec=timeout_sec)
    except RuntimeError:
        if context.ok():
            raise
        raise ExternalShutdownException() from None


def run_node(node_class, name: str, args=None, executor_kind: str | None = None) -> int:
    """Create ``node_class()``, spin it until shutdown and stop it cleanly.

    If the node has ``run(executor)`` that is its loop (the sim owns time and steps
    itself); otherwise the executor spins. ``executor_kind`` defaults to the node's
    ``executor`` parameter when it declares one, else 'events'."""
    import signal

    import rclpy
    from rclpy.exceptions import ParameterException
    from rclpy.executors import ExternalShutdownException
    from rclpy.signals import SignalHandlerOptions

    # Our own SIGINT/SIGTERM handler only shuts the context down: the loops below end on
    # rclpy.ok(). rclpy's default handler also raises KeyboardInterrupt wherever the main
    # thread happens to be — inside an executor callback that is a stack trace in the log.
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    context = rclpy.get_default_context()

    def stop(signum, frame):
        try:
            context.try_shutdown()
        except Exception:  # noqa: BLE001 - already shut down
            pass
    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    node = executor = None
    try:
        node = node_class()
        kind = executor_kind or (node.get_parameter("executor").value if node.has_parameter("executor")
                                 else "events")
        executor = make_executor(node, kind)
        if hasattr(node, "run"):
            node.run(executor)
        else:
            while rclpy.ok(context=node.context):
                spin_once(executor, node.context, 0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, ParameterException) as err:  # bad parameters: say so, exit 2, no traceback
        (node.get_logger() if node else rclpy.logging.get_logger(name)).fatal(str(err))
        return 2
    finally:
        if executor is not None:
            executor.shutdown()  # before destroy_node: the EventsExecutor can deadlock otherwise
        if node is not None:
            _log_summary(node)
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


def _log_summary(node) -> None:
    import rclpy
    if not hasattr(node, "summary"):
        return
    summary = node.summary()
    if rclpy.ok(context=node.context):
        if hasattr(node, "final_diagnostics"):
            node.final_diagnostics()
        node.get_logger().info(summary)
    else:
        # After Ctrl-C the context is already shut down and the logger's /rosout
        # publisher would fail: write the console line ourselves.
        print(f"[INFO] [{time.time():.9f}] [{node.get_fully_qualified_name()}]: {summary}",
              file=sys.stderr, flush=True)
