"""Fixtures of the topic-level integration tests (DESIGN.md §8).

``ros_graph`` starts real node processes through the same orchestration code the demo uses
(volley_bringup.orchestration.ProcessGroup) in a ROS domain of their own, and gives the
test an rclpy probe node in that domain:

    def test_clock(ros_graph):
        ros_graph.start(cells.cell_nodes())
        ros_graph.wait_for_topics(["/clock"], timeout=30)
        ros_graph.node.create_subscription(...)

Teardown always stops every process and shuts the probe's context down, also when the test
or the start failed.
"""
from __future__ import annotations

import os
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

from volley_bringup.orchestration import (NodeSpec, ProcessGroup, allocate_domain_id,  # noqa: E402
                                          format_exit_table, release_domain_id)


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
            rclpy.init(context=self.context, domain_id=self.domain_id,
                       signal_handler_options=SignalHandlerOptions.NO)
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
        deadline = time.monotonic() + timeout
        while True:
            missing = [t for t in wanted if self.node.count_publishers(t) == 0]
            if not missing:
                return
            if time.monotonic() > deadline:
                dead = {n: rc for n, rc in self.group.poll().items() if rc is not None}
                pytest.fail(f"no publisher on {missing} after {timeout:g} s (domain {self.domain_id}); "
                            f"exited processes: {dead or 'none'}")
            time.sleep(0.05)

    def wait_for_service(self, service_type, name: str, timeout: float = 30.0):
        """A ready client of ``name`` (fails the test after ``timeout``)."""
        client = self.node.create_client(service_type, name)
        if not client.wait_for_service(timeout_sec=timeout):
            pytest.fail(f"service {name} not available after {timeout:g} s (domain {self.domain_id})")
        return client

    def call(self, client, request, timeout: float = 10.0):
        """Call a service and wait for the answer (the background executor serves it)."""
        future = client.call_async(request)
        done = threading.Event()
        future.add_done_callback(lambda _: done.set())
        if not done.wait(timeout):
            pytest.fail(f"no answer from {client.srv_name} within {timeout:g} s")
        return future.result()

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
