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

import gc
import os
import sys
import time


def float_range(lo: float, hi: float) -> list:
    """``floating_point_range`` of a ParameterDescriptor: [lo, hi], any step."""
    from rcl_interfaces.msg import FloatingPointRange

    return [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]


STREAM_HISTORY = 1000


def stream_qos():
    """QoS of a publisher of a 1 kHz stream (/clock, joint states, ground truth, effort
    commands, references): reliable, keep-last ``STREAM_HISTORY`` (1 s of sim time).

    Why deep: a reliable keep-last writer drops its oldest sample, acknowledged or not, once
    its history is full. With depth 10 a subscriber that stalls for more than 10 ms (the bag
    recorder on a loaded machine) lost bursts of 10-50 ms of every stream. The writer's
    history only holds samples that are not yet acknowledged; live subscribers that keep up
    see no difference."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=STREAM_HISTORY, reliability=ReliabilityPolicy.RELIABLE)


#: s: the effort command writer's liveliness lease (command_qos)
COMMAND_LIVELINESS_LEASE = 2.0


def command_qos():
    """QoS of ``/<robot>/effort_command`` on both ends: :func:`stream_qos` plus AUTOMATIC
    liveliness with a ``COMMAND_LIVELINESS_LEASE`` lease. The controller's process renews it
    while it runs; the sim hears a killed or frozen controller lose it within the lease,
    where DDS would take its participant's 20 s lease to remove the writer from the graph.
    A reader asking for the default (infinite) lease still matches."""
    from rclpy.duration import Duration
    from rclpy.qos import LivelinessPolicy

    qos = stream_qos()
    qos.liveliness = LivelinessPolicy.AUTOMATIC
    qos.liveliness_lease_duration = Duration(seconds=COMMAND_LIVELINESS_LEASE)
    return qos


def declare_read_only(node, specs: dict) -> dict:
    """Declare ``specs`` (name -> (default, description, ParameterDescriptor extras such as
    ``floating_point_range``)) as read-only parameters of ``node``; returns name -> value."""
    from rcl_interfaces.msg import ParameterDescriptor

    return {
        name: node.declare_parameter(
            name, default, ParameterDescriptor(description=desc, read_only=True, **extra)
        ).value
        for name, (default, desc, extra) in specs.items()
    }


def apply_realtime_parameters(node, values: dict):
    """Apply the node's real-time parameters (``realtime.REALTIME_PARAMETERS``) to its process and
    log what was granted: INFO when all of it, WARN naming each refusal (the node goes on)."""
    from .realtime import RealtimeRequest, apply_realtime

    request = RealtimeRequest(
        int(values["realtime_priority"]),
        tuple(int(c) for c in (values["cpu_affinity"] or ())),
        bool(values["lock_memory"]),
    )
    grant = apply_realtime(request)
    if grant.refused:
        node.get_logger().warning(
            f"real-time scheduling only partly granted: {grant.describe()}; refused: "
            + "; ".join(grant.refused)
            + ". Going on without it"
        )
    elif request.wanted:
        node.get_logger().info(f"real-time scheduling granted: {grant.describe()}")
    return grant


class ThrottledWarnings:
    """``warn(key, text)``: a warning per ``key`` at most every ``period`` wall seconds; the
    next one that goes out says how many were held back meanwhile (DESIGN.md §7)."""

    def __init__(self, logger, period: float):
        from collections import Counter

        self.logger, self.period = logger, float(period)
        self._last: dict = {}
        self._held: Counter = Counter()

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


def stamp_ns(stamp) -> int:
    """A builtin_interfaces/Time or Duration (rclpy's or rosbags') as integer ns."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def cdr_stamp_ns(data: bytes) -> int:
    """``header.stamp`` (ns) of a serialized message whose first field is a std_msgs/Header
    (nav_msgs/Odometry, sensor_msgs/JointState): after the 4-byte CDR encapsulation header
    (byte 1: 0 big-endian, 1 little-endian), int32 sec and uint32 nanosec. Read from the raw
    bytes so a 1 kHz stream's time costs no deserialization; ValueError on anything else."""
    import struct

    if len(data) < 12 or data[0] != 0 or data[1] not in (0, 1):
        raise ValueError(f"not a CDR message with a header ({len(data)} bytes)")
    sec, nsec = struct.unpack_from("<iI" if data[1] == 1 else ">iI", data, 4)
    if nsec >= 1_000_000_000:
        raise ValueError(f"nanosec {nsec} out of range")
    return sec * 1_000_000_000 + nsec


def ros_type_name(msg_type) -> str:
    """``sensor_msgs/msg/JointState`` for rclpy's ``sensor_msgs.msg.JointState``."""
    package = msg_type.__module__.split(".")[0]
    return f"{package}/msg/{msg_type.__name__}"


def _typestore():
    from rosbags.typesys import Stores, get_typestore

    global _TYPESTORE
    if _TYPESTORE is None:
        _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
    return _TYPESTORE


_TYPESTORE = None


def fast_subscription(node, msg_type, topic: str, callback, qos):
    """``create_subscription`` for a 1 kHz stream that the callback only reads: the message
    arrives raw and is decoded by rosbags' CDR deserializer (the same library that writes
    the bags), which gives the same field names with float64 sequences as numpy arrays
    (test with ``len(...)``, not truthiness). Why not rclpy's: it builds the Python message
    field by field with type checks, 58 µs for a nav_msgs/Odometry and 17 µs for a
    JointState against rosbags' 13 and 10 µs; a raw callback also skips part of the
    executor's work (bench/take_cost.py). Only for reading: the objects are not rclpy messages."""
    name = ros_type_name(msg_type)
    deserialize = _typestore().deserialize_cdr
    return node.create_subscription(msg_type, topic, lambda data: callback(deserialize(data, name)), qos, raw=True)


def unspun_helper_node(node, suffix: str):
    """A node ``<name>_<suffix>`` beside ``node`` (its namespace and context) that no executor
    spins: the home of subscriptions read on demand with :func:`take_newest`, so a 1 kHz
    stream costs no Python callback. No parameter services, no /rosout; destroy it in the
    owner's ``destroy_node``."""
    from rclpy.node import Node

    return Node(
        f"{node.get_name()}_{suffix}",
        namespace=node.get_namespace(),
        context=node.context,
        start_parameter_services=False,
        enable_rosout=False,
    )


def take_newest(sub, msg_type, raw: bool):
    """The message waiting in a subscription's queue, taken out of it (for a keep-last-1
    subscription: the newest), or None. For queues read on demand instead of spun (a /clock
    peek while a callback runs, a 1 kHz stream on a helper node no executor spins)."""
    try:
        with sub.handle:
            taken = sub.handle.take_message(msg_type, raw)
    except Exception:  # noqa: BLE001 - destroyed at shutdown: nothing newer
        taken = None
    return None if taken is None else taken[0]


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


class ShutdownWatch:
    """SIGINT/SIGTERM handling that cannot be starved, and a watchdog on the teardown.

    A Python signal handler runs only when the main thread is back in the interpreter; a
    main thread stuck inside rclpy's C++ (an executor that does not wake, a teardown that
    deadlocks) would never see the signal, and the node would sit there until SIGKILL,
    taking its summary with it. CPython's C-level handler also writes the signal number
    to the ``signal.set_wakeup_fd`` pipe, from whichever thread the kernel picked and
    whatever the main thread is doing; a thread of ours reads that pipe and shuts the
    context down (that wakes the executor, and the spin loop ends on ``rclpy.ok()``). The
    Python-level handler does nothing, so no KeyboardInterrupt lands inside a callback.
    (Blocking the signals and ``sigwait`` would not do: numpy's BLAS threads exist before
    any node code runs and would take the signals with their default action.)

    If the process has not finished ``grace`` seconds after the signal (or at once on a
    second signal), the watchdog prints every thread's stack (so the hang can be found),
    makes sure the summary was given, and exits with 0: the node's work is done, only
    rclpy's teardown is stuck. It never cuts the summary stage short (a bag being
    finalised must be finished)."""

    def __init__(self, context, name: str, grace: float = 3.0):
        import os
        import signal
        import threading

        self.context, self.name, self.grace = context, name, float(grace)
        self.nodes: list = []  # their summaries, should the watchdog have to give them
        self.stage = "spinning"  # spinning -> summary -> teardown -> done
        self._cond = threading.Condition()
        self._signals = 0
        self._wanted = {int(signal.SIGINT), int(signal.SIGTERM)}
        read_end, self._write_end = os.pipe()
        os.set_blocking(self._write_end, False)  # the C handler must never block
        self._previous_fd = signal.set_wakeup_fd(self._write_end, warn_on_full_buffer=False)
        self._previous = {sig: signal.getsignal(sig) for sig in self._wanted}
        for sig in self._wanted:
            signal.signal(sig, lambda signum, frame: None)
        threading.Thread(target=self._wait_for_signals, args=(read_end,), name="signals", daemon=True).start()

    def enter(self, stage: str) -> bool:
        """Move to ``stage``; False (and no move) for 'summary' once the watchdog gave it."""
        with self._cond:
            if stage == "summary" and self.stage != "spinning":
                return False
            self.stage = stage
            self._cond.notify_all()
            return True

    def restore(self) -> None:
        """Give the process back the signal handling it had before (a library caller, e.g.
        a test running nodes in its own process, keeps its own Ctrl-C)."""
        import os
        import signal

        signal.set_wakeup_fd(self._previous_fd)
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        os.close(self._write_end)

    def _wait_for_signals(self, read_end: int) -> None:
        import os
        import signal
        import threading

        while True:
            data = os.read(read_end, 64)
            if not data:  # restore() closed the write end
                os.close(read_end)
                return
            for signum in data:
                if signum not in self._wanted:
                    continue
                with self._cond:
                    self._signals += 1
                    first = self._signals == 1
                    self._cond.notify_all()
                try:
                    self.context.try_shutdown()
                except Exception:  # noqa: BLE001 - already shut down
                    pass
                if first:
                    threading.Thread(
                        target=self._watchdog,
                        args=(signal.Signals(signum).name,),
                        name="shutdown-watchdog",
                        daemon=True,
                    ).start()

    def _watchdog(self, signame: str) -> None:
        with self._cond:
            deadline, seen = time.monotonic() + self.grace, self._signals
            while self.stage != "done":
                if self.stage == "summary":  # may take long (a bag is finalised): no limit
                    self._cond.wait()
                    deadline, seen = time.monotonic() + self.grace, self._signals
                    continue
                left = deadline - time.monotonic()
                if left <= 0 or self._signals > seen:  # no progress for `grace` s, or another signal
                    stage = self.stage
                    self.stage = "watchdog"  # the main thread's summary stage is ours now
                    break
                before = self.stage
                self._cond.wait(timeout=left)
                if self.stage != before:  # progress: a new grace time for the next stage
                    deadline, seen = time.monotonic() + self.grace, self._signals
            else:
                return
        self._give_up(signame, stage)

    def _give_up(self, signame: str, stage: str) -> None:
        import faulthandler
        import os

        print(
            f"[WARN] [{time.time():.9f}] [{self.name}]: still running {self.grace:.1f} s after "
            f"{signame} (stuck while {stage}); stacks of all threads follow, then exit",
            file=sys.stderr,
            flush=True,
        )
        faulthandler.dump_traceback(file=sys.stderr, all_threads=True)
        if stage == "spinning" and self.nodes:
            try:
                for node in self.nodes:
                    _log_summary(node)
            except Exception as err:  # noqa: BLE001 - we are leaving anyway; say why it failed
                print(f"[ERROR] [{time.time():.9f}] [{self.name}]: summary failed: {err}", file=sys.stderr, flush=True)
        sys.stderr.flush()
        sys.stdout.flush()
        os._exit(0)


#: s the rclpy teardown may take before faulthandler ends the process (stacks, exit 1): within
#: the orchestration's 5 s after SIGINT, before it sends SIGTERM and then SIGKILL
TEARDOWN_LIMIT = 4.0

#: environment variable: ``0`` keeps the start-up objects in the collector (bench/gc_pause.py)
GC_FREEZE_ENV = "VOLLEY_GC_FREEZE"


def freeze_startup_objects() -> bool:
    """Collect once, then move every surviving object into the collector's permanent
    generation (``gc.freeze``); False when ``VOLLEY_GC_FREEZE=0`` turned it off.

    Why: what a node builds at start-up (modules, the MuJoCo/Pinocchio models, the motion
    database and its warm start: 58k-101k tracked objects) lives as long as the process, yet
    every full collection walks it again while holding the GIL. In a 10 s juggle run each
    node's full collection took 23-58 ms of CPU (a gc callback's ``thread_time``), 120-290 ms
    of wall time on the loaded machine; the planners, the referee and the markers had one
    more after start-up.
    Frozen objects are skipped, so a later full collection only walks what the run itself
    keeps (bench/gc_pause.py measures both). Cycles among frozen objects are never freed;
    those objects were meant to live until exit anyway."""
    if os.environ.get(GC_FREEZE_ENV, "1") == "0":
        return False
    gc.collect()
    gc.freeze()
    return True


def run_node(node_class, name: str, args=None, executor_kind: str | None = None) -> int:
    """Create ``node_class()``, spin it until shutdown and stop it cleanly.

    If the node has ``run(executor)`` that is its loop (the sim owns time and steps
    itself); otherwise the executor spins. ``executor_kind`` defaults to the node's
    ``executor`` parameter when it declares one, else 'events'. SIGINT/SIGTERM shut the
    context down (``ShutdownWatch``); the summary comes before rclpy's teardown."""
    return run_nodes([node_class], name, args, executor_kind)


def run_nodes(factories, name: str, args=None, executor_kind: str | None = None) -> int:
    """:func:`run_node` for several nodes in one process and one executor (a component
    container, volley_bringup.container): each factory builds one node; every node's summary
    is given at the end. A node with its own ``run`` loop must be alone."""
    import rclpy
    from rclpy.exceptions import ParameterException
    from rclpy.executors import ExternalShutdownException
    from rclpy.signals import SignalHandlerOptions

    # Our own signal handling only shuts the context down: the loops below end on
    # rclpy.ok(). rclpy's default handler also raises KeyboardInterrupt wherever the main
    # thread happens to be — inside an executor callback that is a stack trace in the log.
    context = rclpy.get_default_context()
    watch = ShutdownWatch(context, name)
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    nodes, executor = watch.nodes, None
    try:
        for factory in factories:
            node = _construct(factory, context)
            if node is None:  # Ctrl-C / SIGTERM while the node was starting: a clean stop
                return 0
            nodes.append(node)
        freeze_startup_objects()
        executor = _executor_for(nodes, executor_kind)
        if len(nodes) == 1 and hasattr(nodes[0], "run"):
            nodes[0].run(executor)
        else:
            while rclpy.ok(context=context):
                spin_once(executor, context, 0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, ParameterException) as err:  # bad parameters: say so, exit 2, no traceback
        (nodes[-1].get_logger() if nodes else rclpy.logging.get_logger(name)).fatal(str(err))
        watch.enter("done")
        return 2
    finally:
        if nodes and watch.enter("summary"):
            for node in nodes:
                _log_summary(node)
        watch.enter("teardown")
        # The watchdog above is a Python thread: a teardown stuck in rclpy's C++ while holding
        # the GIL starves it (a hit_strategy was SIGKILLed after its summary in one CI run).
        # faulthandler's timer is a C thread: it prints every thread's stack and exits 1.
        import faulthandler

        faulthandler.dump_traceback_later(TEARDOWN_LIMIT, exit=True)
        if executor is not None:
            executor.shutdown()  # before destroy_node: the EventsExecutor can deadlock otherwise
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
        faulthandler.cancel_dump_traceback_later()
        watch.enter("done")
        watch.restore()
    return 0


def _construct(factory, context):
    """``factory()``, or None when a shutdown signal invalidated the context while it ran
    (rclpy then fails the node's next create_* call; that is an interrupted start, not an
    error)."""
    import rclpy

    try:
        return factory()
    except Exception:
        if not rclpy.ok(context=context):
            rclpy.logging.get_logger("node_runtime").info("shut down while starting")
            return None
        raise


def _executor_for(nodes, executor_kind: str | None):
    first = nodes[0]
    kind = executor_kind or (first.get_parameter("executor").value if first.has_parameter("executor") else "events")
    executor = make_executor(first, kind)
    for node in nodes[1:]:
        executor.add_node(node)
    return executor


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
        print(f"[INFO] [{time.time():.9f}] [{node.get_fully_qualified_name()}]: {summary}", file=sys.stderr, flush=True)
