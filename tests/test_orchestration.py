"""ProcessGroup and the `volley` command on plain python children: log prefixing, the
SIGINT -> SIGTERM -> SIGKILL escalation, exit-code reporting, nothing left alive after
stop(), domain allocation and `volley run` resolution errors. No ROS node needed."""

from __future__ import annotations

import io
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time

import pytest
import yaml

from volley_bringup.orchestration import (
    ExecutableNotFound,
    NodeSpec,
    ProcessGroup,
    WaitReason,
    allocate_domain_id,
    format_exit_table,
    release_domain_id,
    resolve_executable,
)

pytestmark = pytest.mark.timeout(60)

DOMAIN = 77  # plain children never open DDS; any valid id will do

SLEEP_FOREVER = "import time\nwhile True: time.sleep(0.05)\n"
CLEAN_ON_SIGINT = textwrap.dedent("""
    import sys, time
    print('ready', flush=True)
    try:
        while True:
            time.sleep(0.05)
    except KeyboardInterrupt:
        print('bye', flush=True)
        sys.exit(0)
""")
IGNORES_SIGINT = (
    "import signal\nsignal.signal(signal.SIGINT, signal.SIG_IGN)\nprint('ready', flush=True)\n" + SLEEP_FOREVER
)
IGNORES_BOTH = (
    "import signal\nsignal.signal(signal.SIGINT, signal.SIG_IGN)\n"
    "signal.signal(signal.SIGTERM, signal.SIG_IGN)\nprint('ready', flush=True)\n" + SLEEP_FOREVER
)


def py(code: str) -> list[str]:
    return [sys.executable, "-c", code]


def alive(pid: int) -> bool:
    """Running (zombies count as dead: nobody may be left that still executes)."""
    try:
        with open(f"/proc/{pid}/stat", encoding="utf-8") as f:
            stat = f.read()
    except OSError:
        return False
    return stat[stat.rfind(")") + 2] != "Z"


def start_ready(group: ProcessGroup, name: str, code: str) -> int:
    """Start a child and wait until it installed its signal handlers."""
    pid = group.start_process(name, py(code))
    assert group.wait_for_output(name, "ready", timeout=10), group.output(name)
    return pid


def report(reports, name):
    return next(r for r in reports if r.name == name)


# --------------------------------------------------------------------------- output


def test_output_is_prefixed_echoed_kept_and_logged(tmp_path):
    stream = io.StringIO()
    log = tmp_path / "cell.log"
    with ProcessGroup(DOMAIN, stream=stream, log_file=log) as group:
        group.start_process("talker", py("import sys\nprint('hello out')\nprint('oops err', file=sys.stderr)"))
        assert group.wait(10) is WaitReason.ALL_EXITED
    echoed = stream.getvalue().splitlines()
    assert "[talker] hello out" in echoed and "[talker] oops err" in echoed
    assert sorted(group.output("talker")) == ["hello out", "oops err"]
    assert "[talker] hello out" in log.read_text().splitlines()


def test_children_get_the_project_environment():
    with ProcessGroup(DOMAIN, echo=False, env={**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}) as group:
        group.start_process(
            "env",
            py(
                "import os\nfor k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE', "
                "'PYTHONUNBUFFERED', 'RCUTILS_COLORIZED_OUTPUT'): print(k, os.environ[k])\n"
                "print('sid', os.getsid(0) == os.getpid())"
            ),
        )
        group.wait(10)
    assert group.output("env") == [
        f"ROS_DOMAIN_ID {DOMAIN}",
        "ROS_AUTOMATIC_DISCOVERY_RANGE LOCALHOST",
        "PYTHONUNBUFFERED 1",
        "RCUTILS_COLORIZED_OUTPUT 0",
        "sid True",
    ]


def test_domain_id_comes_from_argument_or_environment(monkeypatch):
    monkeypatch.setenv("ROS_DOMAIN_ID", "12")
    assert ProcessGroup(echo=False).domain_id == 12
    assert ProcessGroup(5, echo=False).domain_id == 5
    monkeypatch.delenv("ROS_DOMAIN_ID")
    with pytest.raises(ValueError, match="ROS_DOMAIN_ID"):
        ProcessGroup(echo=False)
    with pytest.raises(ValueError, match="0..232"):
        ProcessGroup(233, echo=False)


# --------------------------------------------------------------------------- stopping


@pytest.mark.timeout(30)
def test_stop_escalates_sigint_sigterm_sigkill_and_reports_exit_codes():
    with ProcessGroup(DOMAIN, echo=False) as group:
        pids = {
            name: start_ready(group, name, code)
            for name, code in [("polite", CLEAN_ON_SIGINT), ("deaf_int", IGNORES_SIGINT), ("deaf_both", IGNORES_BOTH)]
        }
        group.start_process("done", py("import sys; sys.exit(3)"))
        group.start_process("fine", py("pass"))
        while any(group.poll()[n] is None for n in ("done", "fine")):
            time.sleep(0.02)
        started = time.monotonic()
        reports = group.stop(sigint_timeout=1.0, sigterm_timeout=1.0)
    assert 2.0 <= time.monotonic() - started < 15.0  # waited both grace periods, then killed
    rows = {r.name: (r.returncode, r.ended, r.clean) for r in reports}
    assert rows == {
        "polite": (0, "SIGINT", True),
        "deaf_int": (-signal.SIGTERM, "SIGTERM", False),
        "deaf_both": (-signal.SIGKILL, "SIGKILL", False),
        "done": (3, "exited", False),
        "fine": (0, "exited", True),
    }
    assert "bye" in group.output("polite")
    assert not any(alive(pid) for pid in pids.values())
    assert group.reports == reports
    table = format_exit_table(reports)
    assert "deaf_both" in table and "-9 (SIGKILL)" in table and "after SIGTERM" in table


def test_grandchildren_do_not_survive_stop():
    grandchild = IGNORES_BOTH.replace(
        "print('ready', flush=True)", "import os; print('grandchild', os.getpid(), flush=True)"
    )
    parent = textwrap.dedent(f"""
        import subprocess, sys, time
        subprocess.Popen([sys.executable, '-c', {grandchild!r}])
        print('ready', flush=True)
        try:
            while True:
                time.sleep(0.05)
        except KeyboardInterrupt:
            sys.exit(0)  # leaves its child behind
    """)
    with ProcessGroup(DOMAIN, echo=False) as group:
        start_ready(group, "parent", parent)
        assert group.wait_for_output("parent", "grandchild", timeout=10)
        grandchild_pid = int(next(line for line in group.output("parent") if line.startswith("grandchild")).split()[1])
        (r,) = group.stop(sigint_timeout=0.5, sigterm_timeout=0.5)
    assert not alive(grandchild_pid)
    # The parent shut down cleanly, but left a process behind: killed, and reported as unclean.
    assert (r.returncode, r.ended, r.leftovers_killed, r.clean) == (0, "SIGINT", 1, False)
    assert "1 leftover(s) SIGKILLed" in format_exit_table([r])


def test_children_get_sigterm_when_the_group_owner_is_killed(tmp_path):
    """A SIGKILLed owner (say a pytest killed by CI) runs no cleanup: its children must not
    run on in their own sessions. They get SIGTERM (the parent-death signal), so they can
    still shut down cleanly."""
    marker = tmp_path / "terminated"
    child = textwrap.dedent(f"""
        import signal, sys, time
        def on_term(*_):
            open({str(marker)!r}, "w").write("SIGTERM")
            sys.exit(0)
        signal.signal(signal.SIGTERM, on_term)
        print("ready", flush=True)
        while True:
            time.sleep(0.05)
    """)
    owner = textwrap.dedent(f"""
        import sys, time
        from volley_bringup.orchestration import ProcessGroup
        group = ProcessGroup({DOMAIN}, echo=False)
        pid = group.start_process("child", [sys.executable, "-c", {child!r}])
        assert group.wait_for_output("child", "ready", timeout=10)
        print("child", pid, flush=True)
        time.sleep(60)
    """)
    proc = subprocess.Popen([sys.executable, "-c", owner], stdout=subprocess.PIPE, text=True)
    pid = None
    try:
        line = proc.stdout.readline()
        assert line.startswith("child "), line
        pid = int(line.split()[1])
        assert alive(pid)
        proc.kill()
        proc.wait(10)
        deadline = time.monotonic() + 10
        while alive(pid) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not alive(pid)
        assert marker.read_text() == "SIGTERM"
    finally:
        proc.kill()
        proc.wait(10)
        if pid is not None and alive(pid):
            os.kill(pid, signal.SIGKILL)


def test_context_manager_stops_everything_when_the_body_raises():
    with pytest.raises(RuntimeError):
        with ProcessGroup(DOMAIN, echo=False) as group:
            pid = start_ready(group, "deaf_int", IGNORES_SIGINT)
            raise RuntimeError("test body failed")
    assert not alive(pid)
    assert report(group.reports, "deaf_int").ended == "SIGTERM"


@pytest.mark.timeout(30)
def test_ctrl_c_during_stop_hurries_to_the_next_step():
    with ProcessGroup(DOMAIN, echo=False) as group:
        start_ready(group, "deaf_int", IGNORES_SIGINT)
        threading.Timer(0.5, os.kill, (os.getpid(), signal.SIGINT)).start()
        started = time.monotonic()
        (r,) = group.stop(sigint_timeout=20.0, sigterm_timeout=20.0)
    assert time.monotonic() - started < 10.0
    assert (r.ended, r.returncode) == ("SIGTERM", -signal.SIGTERM)


# --------------------------------------------------------------------------- waiting


def test_wait_returns_after_duration_while_children_run():
    with ProcessGroup(DOMAIN, echo=False) as group:
        group.start_process("sleeper", py(SLEEP_FOREVER))
        started = time.monotonic()
        assert group.wait(0.3) is WaitReason.DURATION
        assert 0.25 <= time.monotonic() - started < 5.0


def test_wait_returns_when_a_required_node_exits():
    with ProcessGroup(DOMAIN, echo=False) as group:
        group.start_process("sleeper", py(SLEEP_FOREVER))
        group.start_process("sim", py("import time; time.sleep(0.3)"), required=True)
        assert group.wait(30) is WaitReason.REQUIRED_EXIT
        assert group.required_exited == "sim"
        assert group.poll()["sleeper"] is None


def test_wait_returns_on_ctrl_c():
    with ProcessGroup(DOMAIN, echo=False) as group:
        group.start_process("sleeper", py(SLEEP_FOREVER))
        threading.Timer(0.3, os.kill, (os.getpid(), signal.SIGINT)).start()
        assert group.wait(20) is WaitReason.INTERRUPTED


# --------------------------------------------------------------------------- node specs


def test_node_spec_command_line_is_the_ros2_run_one():
    spec = NodeSpec(
        "pkg",
        "exe",
        "planner",
        namespace="left",
        params_files=["/a.yaml", "/b.yaml"],
        parameters={"mode": "fast", "rate": 1.0, "on": True, "n": 3, "robots": ["left", "right"], "tag": "1.0"},
        ros_args=["--log-level", "debug"],
    )
    assert spec.fully_qualified_name == "/left/planner" and spec.label == "left/planner"
    args = spec.ros_arguments()
    overrides = spec.overrides_file()
    assert args == [
        "--ros-args",
        "-r",
        "__node:=planner",
        "-r",
        "__ns:=/left",
        "--params-file",
        "/a.yaml",
        "--params-file",
        "/b.yaml",
        "--params-file",
        str(overrides),
        "--log-level",
        "debug",
    ]
    # parameters go last, under the node's full name, typed as given (a string stays a string)
    assert yaml.safe_load(overrides.read_text()) == {
        "/left/planner": {
            "ros__parameters": {
                "mode": "fast",
                "rate": 1.0,
                "on": True,
                "n": 3,
                "robots": ["left", "right"],
                "tag": "1.0",
            }
        }
    }
    assert NodeSpec("pkg", "exe", "sim").ros_arguments() == ["--ros-args", "-r", "__node:=sim"]


def test_resolve_executable_like_ros2_run():
    path = resolve_executable("volley_bringup", "volley")
    assert path.parts[-3:] == ("lib", "volley_bringup", "volley") and os.access(path, os.X_OK)
    with pytest.raises(ExecutableNotFound, match="package 'no_such_package' not found"):
        resolve_executable("no_such_package", "x")
    with pytest.raises(
        ExecutableNotFound, match="executable 'no_such_exe' not found in package 'volley_bringup'.*volley"
    ):
        resolve_executable("volley_bringup", "no_such_exe")


def test_start_resolves_every_node_before_starting_any():
    group = ProcessGroup(DOMAIN, echo=False)
    with pytest.raises(ExecutableNotFound, match="no_such_package"):
        group.start([NodeSpec("volley_bringup", "volley", "a"), NodeSpec("no_such_package", "x", "b")])
    assert group.names == []
    assert group.stop() == []


# --------------------------------------------------------------------------- volley run


def volley(*args: str, timeout: float = 30.0) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "volley_bringup.cli", *args], capture_output=True, text=True, timeout=timeout
    )


@pytest.mark.parametrize(
    "package, executable, message",
    [
        ("no_such_package", "air_table_sim", "package 'no_such_package' not found on the ament index"),
        ("volley_bringup", "no_such_exe", "executable 'no_such_exe' not found in package 'volley_bringup'"),
    ],
)
def test_volley_run_unknown_names_fail_clearly(package, executable, message):
    result = volley("run", package, executable)
    assert result.returncode != 0
    assert message in result.stderr
    assert "Traceback" not in result.stderr + result.stdout


def test_volley_run_execs_with_prefix_and_passes_arguments_through():
    show = f"{sys.executable} -c 'import sys; print(sys.argv[1:])'"
    result = volley("run", "--prefix", show, "volley_bringup", "volley", "--ros-args", "-p", "a:=1")
    assert result.returncode == 0, result.stderr
    argv = eval(result.stdout)  # the printed list
    assert argv[0].endswith("lib/volley_bringup/volley") and argv[1:] == ["--ros-args", "-p", "a:=1"]


def test_volley_launch_without_a_domain_fails_clearly():
    env = {k: v for k, v in os.environ.items() if k != "ROS_DOMAIN_ID"}
    result = subprocess.run(
        [sys.executable, "-m", "volley_bringup.cli", "launch", "cell"],
        capture_output=True,
        text=True,
        timeout=30,
        env=env,
    )
    assert result.returncode != 0 and "ROS_DOMAIN_ID" in result.stderr and "Traceback" not in result.stderr


# --------------------------------------------------------------------------- domains


def test_allocate_domain_id_gives_distinct_locked_ids():
    a, b = allocate_domain_id(), allocate_domain_id()
    try:
        assert a != b and 1 <= a <= 100 and 1 <= b <= 100
    finally:
        release_domain_id(a)
        release_domain_id(b)


def test_allocate_domain_id_respects_other_processes(tmp_path):
    holder = subprocess.Popen(
        py(
            f"from volley_bringup.orchestration import allocate_domain_id\n"
            f"print(allocate_domain_id(7, 7, {str(tmp_path)!r}), flush=True)\nimport time; time.sleep(60)"
        ),
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "7"
        with pytest.raises(RuntimeError, match="every ROS domain in 7..7"):
            allocate_domain_id(7, 7, tmp_path)
    finally:
        holder.kill()
        holder.wait()
    assert allocate_domain_id(7, 7, tmp_path) == 7  # the kernel dropped the dead holder's lock
    release_domain_id(7)


def test_a_domain_another_process_holds_is_refused_by_a_group_and_by_volley_launch():
    """One cell per domain: ProcessGroup (and so `volley launch --domain-id`) takes the lock the
    tests take, and refuses a domain another process holds with one clear line."""
    domain = allocate_domain_id()
    release_domain_id(domain)
    holder = subprocess.Popen(
        py(
            f"from volley_bringup.orchestration import allocate_domain_id\n"
            f"print(allocate_domain_id({domain}, {domain}), flush=True)\nimport time; time.sleep(60)"
        ),
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == str(domain)
        with pytest.raises(ValueError, match=f"ROS domain {domain} is in use"):
            ProcessGroup(domain, echo=False)
        result = subprocess.run(
            [
                sys.executable,
                "-m",
                "volley_bringup.cli",
                "launch",
                "cell",
                "--duration",
                "1",
                "--domain-id",
                str(domain),
            ],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert result.returncode != 0 and f"ROS domain {domain} is in use" in result.stderr, result.stderr
        assert "Traceback" not in result.stderr
    finally:
        holder.kill()
        holder.wait()
    with ProcessGroup(domain, echo=False) as group:  # free again: taken, and given back at stop
        assert group.domain_id == domain
    assert allocate_domain_id(domain, domain) == domain
    release_domain_id(domain)


@pytest.mark.timeout(60)
def test_a_respawning_child_is_started_again_after_it_dies_but_not_after_a_clean_exit():
    """launch's respawn=True: a child that dies (SIGKILL, exit code != 0) is started again with
    its command line after RESPAWN_DELAY; one that exits 0 is an end; stop() ends them all."""
    with ProcessGroup(DOMAIN, echo=False) as group:
        group.start_process("dies", py("import time; print('up', flush=True); time.sleep(60)"), respawn=True)
        group.start_process("done", py("print('bye')"), respawn=True)
        assert group.wait_for_output("dies", "up", 10)
        first = group.pid("dies")
        os.kill(first, signal.SIGKILL)
        deadline = time.monotonic() + 20
        while group.pid("dies") == first:
            assert time.monotonic() < deadline, "not respawned"
            group.wait(0.1)
        while group.output("dies").count("up") < 2:  # the new process's first line
            assert time.monotonic() < deadline, group.output("dies")
            group.wait(0.1)
        group.wait(1.5)
        assert group.poll()["done"] == 0 and group.output("done") == ["bye"]  # not started again
    assert group.poll()["dies"] is not None
