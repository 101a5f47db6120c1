"""node_runtime.run_node on SIGINT/SIGTERM, in real child processes with a real rclpy node:
a spinning node stops at once with one summary line; a main thread that never comes back
is caught by the watchdog (stacks printed, summary given, exit 0) after the grace time or
at once on a second signal; a long summary (a bag being finalised) is never cut short; the
start-up objects are frozen out of the garbage collector unless VOLLEY_GC_FREEZE=0."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from volley_bringup.orchestration import allocate_domain_id, release_domain_id

pytestmark = pytest.mark.timeout(60)

NODE = textwrap.dedent("""
    import gc, sys, time
    from rclpy.node import Node
    from volley_common.node_runtime import run_node

    MODE = sys.argv[1]

    class Probe(Node):
        def __init__(self):
            super().__init__("probe")
            self.create_subscription(__import__("std_msgs.msg").msg.String, "chatter", lambda m: None, 10)
            print("ready", flush=True)

        if MODE == "stuck":
            def run(self, executor):
                while True:              # a main thread that never looks at the context again
                    time.sleep(0.05)

        def summary(self):
            if MODE == "slow_summary":
                time.sleep(4.5)          # e.g. a large bag being finalised
            if MODE == "gc":
                return f"summary: probe frozen={gc.get_freeze_count()}"
            return "summary: probe " + MODE

    sys.exit(run_node(Probe, "probe"))
""")


@pytest.fixture
def child_env():
    domain = allocate_domain_id()
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")
    yield env
    release_domain_id(domain)


def start(mode: str, env: dict) -> subprocess.Popen:
    proc = subprocess.Popen(
        [sys.executable, "-c", NODE, mode], env=env, text=True, stdout=subprocess.PIPE, stderr=subprocess.STDOUT
    )
    assert proc.stdout.readline().strip() == "ready"
    time.sleep(0.3)  # into the spin loop / run()
    return proc


def stop(proc: subprocess.Popen, signals, between: float = 0.0, timeout: float = 20.0):
    """Send ``signals`` (``between`` s apart); return (exit code, seconds after the first, output)."""
    t0 = time.monotonic()
    try:
        for i, sig in enumerate(signals):
            if i:
                time.sleep(between)
            proc.send_signal(sig)
        out, _ = proc.communicate(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    return proc.returncode, time.monotonic() - t0, out


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_spinning_node_stops_at_once_with_one_summary(child_env, sig):
    code, took, out = stop(start("spin", child_env), [sig])
    assert code == 0, out
    assert took < 2.5, (took, out)
    assert out.count("summary: probe spin") == 1, out
    assert "still running" not in out and "Traceback" not in out, out


def test_a_main_thread_that_never_returns_is_caught_by_the_watchdog(child_env):
    code, took, out = stop(start("stuck", child_env), [signal.SIGINT])
    assert code == 0, out
    assert 2.9 < took < 8.0, (took, out)
    assert "still running 3.0 s after SIGINT (stuck while spinning)" in out, out
    assert "in run" in out, out  # the stack says where it was stuck
    assert out.count("summary: probe stuck") == 1, out


def test_a_second_signal_does_not_wait_for_the_grace_time(child_env):
    code, took, out = stop(start("stuck", child_env), [signal.SIGINT, signal.SIGTERM], between=0.5)
    assert code == 0, out
    assert took < 2.5, (took, out)
    assert "after SIGINT (stuck while spinning)" in out, out
    assert out.count("summary: probe stuck") == 1, out


def test_a_long_summary_is_not_cut_short(child_env):
    code, took, out = stop(start("slow_summary", child_env), [signal.SIGINT, signal.SIGTERM], between=1.0)
    assert code == 0, out
    assert took > 4.4, (took, out)
    assert "still running" not in out, out
    assert out.count("summary: probe slow_summary") == 1, out


@pytest.mark.parametrize("setting, frozen", [(None, True), ("0", False)])
def test_the_start_up_objects_are_frozen_out_of_the_collector(child_env, setting, frozen):
    if setting is not None:
        child_env["VOLLEY_GC_FREEZE"] = setting
    code, _, out = stop(start("gc", child_env), [signal.SIGINT])
    assert code == 0, out
    line = next(v for v in out.splitlines() if "summary: probe frozen=" in v)
    count = int(line.rsplit("=", 1)[1])
    # an rclpy node's imports alone leave tens of thousands of tracked objects
    assert (count > 10_000) if frozen else (count == 0), line
