"""The ``ros_graph`` pytest fixture: topic-level tests of the cell (DESIGN.md §8), the role
ROS 2's launch_testing plays. Installed as a pytest plugin (the ``pytest11`` entry point of
volley_bringup), so a test in any folder gets it once the workspace is sourced:

    from volley_bringup import cells

    def test_the_sim_publishes_the_clock(ros_graph):
        ros_graph.start(cells.cell_nodes())
        ros_graph.wait_for_topics(["/clock"], timeout=30)

``ros_graph`` starts real node processes through the orchestration the demo uses
(volley_bringup.orchestration.ProcessGroup) in a ROS domain of their own and gives the test
an rclpy probe node in that domain. Teardown always stops every process and shuts the
probe's context down, also when the test or the start failed.
"""

from __future__ import annotations

import json
import os
import signal
import threading
import time
from typing import Iterable

import pytest

# Before anything creates a DDS participant: traffic of tests stays on loopback (§2).
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

import rclpy  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.signals import SignalHandlerOptions  # noqa: E402

from volley_bringup.orchestration import (
    NodeSpec,
    ProcessGroup,
    allocate_domain_id,  # noqa: E402
    format_exit_table,
    release_domain_id,
)


class RosGraph:
    """Processes of one test plus an rclpy probe node, all in one fresh ROS domain.

    ``group`` is the ProcessGroup (``group.output(name)``, ``group.start_process(...)``);
    ``node`` spins in a SingleThreadedExecutor on a background thread owned by this object,
    so callbacks run while the test waits.
    """

    def __init__(self, name: str = "volley_test_probe"):
        self.domain_id = allocate_domain_id()
        self.group: ProcessGroup | None = None
        self.context: Context | None = None
        self.node = None
        self.executor: SingleThreadedExecutor | None = None
        self._spin_thread: threading.Thread | None = None
        self.reports = []
        try:
            self.group = ProcessGroup(self.domain_id)
            self.context = Context()
            # No rclpy signal handlers: Ctrl-C must stay pytest's.
            rclpy.init(context=self.context, domain_id=self.domain_id, signal_handler_options=SignalHandlerOptions.NO)
            self.node = rclpy.create_node(name, context=self.context)
            self.executor = SingleThreadedExecutor(context=self.context)
            self.executor.add_node(self.node)
            self._spin_thread = threading.Thread(target=self._spin, name="ros_graph_spin", daemon=True)
            self._spin_thread.start()
        except BaseException:
            self.close()
            raise

    def _spin(self) -> None:
        try:
            self.executor.spin()
        except Exception:  # context shut down under us at teardown
            pass

    def start(self, specs: Iterable[NodeSpec]) -> None:
        """Start the nodes (each its own process) in this graph's domain."""
        self.group.start(specs)

    def wait_for_topics(self, topics: Iterable[str], timeout: float = 30.0) -> None:
        """Until every topic is in the graph with at least one publisher; fails naming the
        missing ones (and the exit codes of processes that died meanwhile)."""
        wanted = list(topics)
        self._wait_until_none_missing(
            lambda: [t for t in wanted if self.node.count_publishers(t) == 0], "no publisher on", timeout, 0.05
        )

    def wait_for_subscribers(self, publishers, timeout: float = 30.0) -> None:
        """Until every publisher of the probe has a matched subscription (a volatile message
        published before that is lost); fails naming the unmatched topics."""
        wanted = list(publishers)
        self._wait_until_none_missing(
            lambda: [p.topic_name for p in wanted if p.get_subscription_count() == 0], "no subscriber on", timeout, 0.01
        )

    def _wait_until_none_missing(self, missing, what: str, timeout: float, period: float) -> None:
        deadline = time.monotonic() + timeout
        while True:
            left = missing()
            if not left:
                return
            if time.monotonic() > deadline:
                dead = {n: rc for n, rc in self.group.poll().items() if rc is not None}
                pytest.fail(
                    f"{what} {left} after {timeout:g} s (domain {self.domain_id}); exited processes: {dead or 'none'}"
                )
            time.sleep(period)

    def wait_until(self, predicate, timeout: float = 30.0, what: str = "the condition") -> None:
        """Until ``predicate()`` is true (the probe's callbacks run meanwhile); fails the test
        after ``timeout`` wall seconds, naming ``what`` and the processes that exited."""
        self._wait_until_none_missing(lambda: [] if predicate() else [what], "still waiting for", timeout, 0.02)

    def wait_for_service(self, service_type, name: str, timeout: float = 30.0):
        """A ready client of ``name`` (fails the test after ``timeout``)."""
        client = self.node.create_client(service_type, name)
        if not client.wait_for_service(timeout_sec=timeout):
            pytest.fail(f"service {name} not available after {timeout:g} s (domain {self.domain_id})")
        return client

    def call(self, client, request, timeout: float = 10.0, resend_every: float | None = None):
        """Call a service and wait for the answer (the background executor serves it).

        ``resend_every`` (s) is for idempotent queries (list/get parameters): Fast DDS drops a
        response when the client's response reader has not matched the server's writer within
        100 ms of the answer ("failed to send response (timeout): client will not receive
        response", ros2/rmw_fastrtps#467, #704), and says the caller should send the request
        again. A busy server (the realtime sim on two cores) can take longer than that, so such
        a query is sent again every ``resend_every`` s until ``timeout``.
        """
        deadline = time.monotonic() + timeout
        sent = 0
        while True:
            future = client.call_async(request)
            sent += 1
            done = threading.Event()
            future.add_done_callback(lambda _: done.set())
            left = deadline - time.monotonic()
            if done.wait(min(left, resend_every) if resend_every else left):
                return future.result()
            client.remove_pending_request(future)
            if time.monotonic() >= deadline:
                pytest.fail(
                    f"no answer from {client.srv_name} within {timeout:g} s "
                    f"({sent} request{'s' if sent > 1 else ''} sent)"
                )

    def stop_node(self, label: str, sig: int = signal.SIGTERM, timeout: float = 15.0) -> None:
        """Send ``sig`` to the process ``label`` and wait until it exited; it must exit 0
        within ``timeout`` wall seconds (DESIGN.md §7: a clean shutdown on SIGINT/SIGTERM)."""
        os.kill(self.group.pid(label), sig)
        deadline = time.monotonic() + timeout
        while self.group.poll()[label] is None:
            assert time.monotonic() < deadline, f"{label} did not stop within {timeout:g} s of signal {sig}"
            time.sleep(0.05)
        assert self.group.poll()[label] == 0, f"{label} exited {self.group.poll()[label]} on signal {sig}"

    def run_scenario(self, scenario: str, sim_time: float, summary_file, wall_timeout: float) -> dict:
        """Run the cell of ``scenario`` in lockstep until the sim reaches ``sim_time`` (it exits 0
        then), stop the graph (SIGINT: the referee writes its summary) and return the referee's
        JSON summary, written to ``summary_file``."""
        from volley_bringup import cells

        self.start(
            cells.cell_nodes(
                scenario,
                overrides={
                    "air_table_sim": {"max_sim_time": float(sim_time)},
                    "referee": {"summary_file": str(summary_file)},
                },
            )
        )
        deadline = time.monotonic() + wall_timeout
        while self.group.poll()["air_table_sim"] is None:
            assert time.monotonic() < deadline, (
                f"the sim did not reach its max_sim_time of {sim_time:g} s within {wall_timeout:g} s wall"
            )
            time.sleep(0.5)
        assert self.group.poll()["air_table_sim"] == 0
        self.group.stop()
        return json.loads(summary_file.read_text())

    def close(self) -> None:
        """Stop every process, then the probe; each step runs even if an earlier one failed."""
        try:
            if self.group is not None:
                self.reports = self.group.stop()
                if self.reports:
                    print(format_exit_table(self.reports))
        finally:
            try:
                if self.executor is not None:
                    self.executor.shutdown(timeout_sec=5.0)
                if self.node is not None:
                    self.node.destroy_node()
                if self.context is not None and self.context.ok():
                    rclpy.shutdown(context=self.context)
                if self._spin_thread is not None:
                    self._spin_thread.join(timeout=5.0)
            finally:
                release_domain_id(self.domain_id)


@pytest.fixture
def ros_graph():
    """A RosGraph in a fresh domain; every process it started is stopped at teardown."""
    graph = RosGraph()
    try:
        yield graph
    finally:
        graph.close()
