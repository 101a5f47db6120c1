"""Start ROS 2 nodes as separate OS processes exactly as ``ros2 run`` would, and stop them.

Why this exists: ``launch`` is not installable in the pip environment (DESIGN.md §2), yet the
demo, the ``volley`` command and the integration tests must all start the same graph the
same way. So the pieces are small and explicit:

    spec = NodeSpec("volley_sim", "air_table_sim", "air_table_sim", required=True)
    with ProcessGroup(domain_id=allocate_domain_id()) as group:
        group.start([spec])                  # one OS process per node, own session
        group.wait(10.0)                     # duration, Ctrl-C, or a required node exits
    print(format_exit_table(group.reports))  # stop() ran on exit: SIGINT -> SIGTERM -> SIGKILL

Every child gets ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and the group's
``ROS_DOMAIN_ID`` so parallel cells and tests never hear each other.
"""

from __future__ import annotations

import collections
import contextlib
import ctypes
import enum
import functools
import hashlib
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Iterable, Mapping, Sequence

import yaml

from .domains import (  # noqa: F401  (public here: tests and benches import them from orchestration)
    DOMAIN_LOCK_DIR,
    HELD_ENV,
    MAX_DOMAIN_ID,
    allocate_domain_id,
    claim_domain_id,
    release_domain_id,
)

#: Highest ROS_DOMAIN_ID Fast DDS accepts with the LOCALHOST discovery range.
#: Where allocate_domain_id() keeps its lock files (shared by parallel pytest sessions).


class ExecutableNotFound(LookupError):
    """The package or the executable is not on the ament index; the message names both."""


# --------------------------------------------------------------------------- node specs


@dataclass
class NodeSpec:
    """One node of a graph as data, so the CLI, the tests and the launch file share it.

    ``params_files`` are passed in order, then ``parameters`` as a last params file keyed
    by the node's full name (so they beat the files), then ``ros_args`` verbatim inside
    the ``--ros-args`` block (e.g. ``["--log-level", "debug"]``). A ``required`` node ends
    the whole group when it exits, like ``on_exit=Shutdown()`` in launch.
    """

    package: str
    executable: str
    name: str
    namespace: str = ""
    params_files: list[str | os.PathLike] = field(default_factory=list)
    parameters: dict[str, object] = field(default_factory=dict)
    ros_args: list[str] = field(default_factory=list)
    required: bool = False
    arguments: list[str] = field(default_factory=list)  # before --ros-args (launch_ros's ``arguments``)

    @property
    def fully_qualified_name(self) -> str:
        ns = _absolute_namespace(self.namespace)
        return f"{ns.rstrip('/')}/{self.name}"

    @property
    def label(self) -> str:
        """Log prefix and key in a ProcessGroup: unique per node, e.g. ``left/ct_pd_controller``."""
        return self.fully_qualified_name.lstrip("/")

    def ros_arguments(self) -> list[str]:
        """The ``--ros-args ...`` part of the command line (what ros2 launch would pass)."""
        args = ["--ros-args", "-r", f"__node:={self.name}"]
        if self.namespace.strip("/"):
            args += ["-r", f"__ns:={_absolute_namespace(self.namespace)}"]
        for path in self.params_files:
            args += ["--params-file", str(path)]
        if self.parameters:
            args += ["--params-file", str(self.overrides_file())]
        args += [str(a) for a in self.ros_args]
        return args

    def overrides_file(self) -> Path:
        """``parameters`` as one more params file, keyed by the node's full name and passed
        last. Not ``-p``: rcl files ``-p`` values under ``/**``, and once an earlier file
        (cell_common.yaml) has opened ``/**`` they rank before the node's own
        ``/**/name`` section, so the file would win. This is also what launch_ros does with
        a dict in ``parameters=``. The path is a hash of the content: same spec, same file."""
        text = yaml.safe_dump(
            {self.fully_qualified_name: {"ros__parameters": dict(self.parameters)}},
            default_flow_style=False,
            sort_keys=True,
        )
        return content_file(text, ".yaml")


def content_file(text: str, suffix: str, prefix: str = "") -> Path:
    """``text`` in a file named by its hash under the temp folder's ``volley_params/`` (same
    text, same file; written atomically, so a process reading it never sees half of it)."""
    folder = Path(tempfile.gettempdir()) / "volley_params"
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{prefix}{hashlib.sha1(text.encode()).hexdigest()[:16]}{suffix}"
    if not path.exists():
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(text, encoding="utf-8")
        tmp.replace(path)
    return path


def _absolute_namespace(namespace: str) -> str:
    return "/" + namespace.strip("/") if namespace.strip("/") else "/"


def resolve_executable(package: str, executable: str) -> Path:
    """``<prefix>/lib/<package>/<executable>`` from the ament index, as ``ros2 run`` does."""
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix

    try:
        prefix = get_package_prefix(package)
    except (PackageNotFoundError, ValueError):
        raise ExecutableNotFound(
            f"package '{package}' not found on the ament index (AMENT_PREFIX_PATH); "
            f"build the workspace (make build) and source ros_ws/install/setup.bash"
        ) from None
    lib = Path(prefix) / "lib" / package
    path = lib / executable
    if path.is_file() and os.access(path, os.X_OK):
        return path
    available = sorted(p.name for p in lib.iterdir() if p.is_file() and os.access(p, os.X_OK)) if lib.is_dir() else []
    raise ExecutableNotFound(
        f"executable '{executable}' not found in package '{package}' (looked in {lib}); "
        f"available: {', '.join(available) or 'none'}"
    )


def node_command(spec: NodeSpec) -> list[str]:
    """Full argv of a node: ``exe --ros-args -r __node:=NAME ...``."""
    return [str(resolve_executable(spec.package, spec.executable)), *map(str, spec.arguments), *spec.ros_arguments()]


def node_environment(domain_id: int, base: Mapping[str, str] | None = None) -> dict[str, str]:
    """The inherited environment with the settings every process of the project gets (§2)."""
    env = dict(os.environ if base is None else base)
    env.update(
        ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
        ROS_DOMAIN_ID=str(domain_id),
        PYTHONUNBUFFERED="1",
        RCUTILS_COLORIZED_OUTPUT="0",
    )
    env[HELD_ENV] = str(domain_id)  # a cell it starts in that domain runs under our lock
    return env


def _resolve_domain_id(domain_id: int | None) -> int:
    if domain_id is None:
        text = os.environ.get("ROS_DOMAIN_ID", "").strip()
        if not text:
            raise ValueError("no ROS domain: pass a domain id or set ROS_DOMAIN_ID (each cell needs its own)")
        try:
            domain_id = int(text)
        except ValueError:
            raise ValueError(f"ROS_DOMAIN_ID={text!r} is not an integer") from None
    if not 0 <= int(domain_id) <= MAX_DOMAIN_ID:
        raise ValueError(f"ROS domain id {domain_id} outside 0..{MAX_DOMAIN_ID}")
    return int(domain_id)


# --------------------------------------------------------------------------- processes


class WaitReason(str, enum.Enum):
    """Why ProcessGroup.wait() returned."""

    DURATION = "duration"
    INTERRUPTED = "interrupted"  # Ctrl-C (KeyboardInterrupt) in the caller
    REQUIRED_EXIT = "required_exit"
    ALL_EXITED = "all_exited"


@dataclass
class ExitReport:
    """How one child ended: by itself (``ended='exited'``) or after which signal we sent."""

    name: str
    pid: int
    returncode: int | None
    ended: str
    clean: bool
    leftovers_killed: int = 0  # processes of its session still alive at the end, SIGKILLed


@dataclass
class _Child:
    name: str
    popen: subprocess.Popen
    required: bool
    lines: collections.deque
    reader: threading.Thread | None = None
    last_signal: int | None = None
    argv: tuple = ()
    respawn: bool = False  # started again when it dies (exit code != 0), as launch's respawn=True
    respawns: int = 0
    died_at: float | None = None  # monotonic time a respawning child was seen dead

    @property
    def pid(self) -> int:
        return self.popen.pid


#: wall s between a respawning child's death and its new start (launch's respawn_delay)
RESPAWN_DELAY = 1.0


def _ended(c: _Child) -> bool:
    """Exited, and not to be respawned."""
    code = c.popen.poll()
    return code is not None and not (c.respawn and code != 0)


def _exit_words(code: int) -> str:
    return f"signal {_signal_name(-code)}" if code < 0 else f"exit code {code}"


#: prctl(2) option: the signal a child gets when the thread that started it dies.
PR_SET_PDEATHSIG = 1


def _load_prctl():
    """libc's prctl, looked up here in the parent: the child must not run the dynamic loader
    between fork and exec (its lock may be held by another thread of the parent)."""
    if not sys.platform.startswith("linux"):
        return None
    fn = ctypes.CDLL(None, use_errno=True).prctl
    fn.argtypes = (ctypes.c_int, ctypes.c_ulong, ctypes.c_ulong, ctypes.c_ulong, ctypes.c_ulong)
    fn.restype = ctypes.c_int
    return fn


_PRCTL = _load_prctl()


def _child_setup(parent_pid: int) -> None:
    """Runs in the child before exec.

    - A shell without job control starts background jobs with SIGINT ignored, and an
      ignored disposition survives exec, so a node started from such a shell (CI,
      `make ... &`) would never see our SIGINT. Restore the defaults.
    - SIGTERM when the parent dies (Linux parent-death signal): a parent killed by a signal
      (a SIGTERMed or SIGKILLed pytest, whose fixture cleanup never runs) would otherwise
      leave its nodes running in their own sessions. SIGTERM, not SIGKILL, so a recorder
      still finalises its bag. The signal follows the *thread* that called Popen: start
      groups from a thread that lives as long as they do (the main thread does)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if _PRCTL is not None:
        _PRCTL(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
        if os.getppid() != parent_pid:  # the parent died before prctl took effect
            os._exit(1)


class ProcessGroup:
    """Children started like ``ros2 run``, echoed with a ``[name] `` prefix, always stopped.

    Each child runs in its own session (so a terminal Ctrl-C reaches only us and we stop the
    children in order) with stdout+stderr merged into one pipe read by a thread per child.
    The last ``keep_lines`` lines of each child stay in memory (``output(name)``) and, if
    ``log_file`` is given, every prefixed line is appended there too.
    """

    def __init__(
        self,
        domain_id: int | None = None,
        *,
        echo: bool = True,
        stream: IO[str] | None = None,
        log_file: str | os.PathLike | None = None,
        keep_lines: int = 10000,
        env: Mapping[str, str] | None = None,
    ):
        self.domain_id = _resolve_domain_id(domain_id)
        self._claimed = claim_domain_id(self.domain_id)  # one cell per domain (DESIGN.md §2)
        self._echo = echo
        self._stream = stream  # None: sys.stdout looked up per line (pytest swaps it)
        self._log = open(log_file, "a", encoding="utf-8") if log_file else None
        self._keep_lines = keep_lines
        self._env = node_environment(self.domain_id, env)
        self._children: list[_Child] = []
        self._emit_lock = threading.Lock()
        self.reports: list[ExitReport] = []
        self.required_exited: str | None = None

    # -- starting

    def start(self, specs: Iterable[NodeSpec], respawn: bool = False) -> None:
        """Start every node; all executables are resolved first so a typo starts nothing.
        ``respawn``: each one is started again when it dies (:meth:`wait`)."""
        specs = list(specs)
        commands = [(spec, node_command(spec)) for spec in specs]
        for spec, argv in commands:
            self.start_process(spec.label, argv, required=spec.required, respawn=respawn)

    def start_process(self, name: str, argv: Sequence[str], *, required: bool = False, respawn: bool = False) -> int:
        """Start any command as a child of the group (tests use plain python children)."""
        if any(c.name == name for c in self._children):
            raise ValueError(f"a process named '{name}' is already in this group")
        child = _Child(name, self._popen(argv), required, collections.deque(maxlen=self._keep_lines))
        child.argv, child.respawn = tuple(str(a) for a in argv), respawn
        self._read(child)
        self._children.append(child)
        return child.pid

    def _popen(self, argv: Sequence[str]) -> subprocess.Popen:
        return subprocess.Popen(
            [str(a) for a in argv],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            env=self._env,
            start_new_session=True,
            preexec_fn=functools.partial(_child_setup, os.getpid()),
        )

    def _read(self, child: _Child) -> None:
        child.reader = threading.Thread(target=self._pump, args=(child,), name=f"log:{child.name}", daemon=True)
        child.reader.start()

    def _respawn_dead(self) -> None:
        """Start again, ``RESPAWN_DELAY`` after it died, every respawning child that died
        (exit code != 0: a clean exit 0, e.g. the sim at max_sim_time, is an end)."""
        now = time.monotonic()
        for c in self._children:
            code = c.popen.poll()
            if not c.respawn or code in (None, 0):
                continue
            if c.died_at is None:
                c.died_at = now
                self._emit(f"[volley] {c.name} died ({_exit_words(code)}): respawning in {RESPAWN_DELAY:g} s")
            elif now - c.died_at >= RESPAWN_DELAY:
                if c.reader is not None:
                    c.reader.join(timeout=1.0)
                c.popen, c.died_at, c.last_signal = self._popen(c.argv), None, None
                c.respawns += 1
                self._read(c)
                self._emit(f"[volley] {c.name} respawned (pid {c.pid}, respawn {c.respawns})")

    def _pump(self, child: _Child) -> None:
        for raw in iter(child.popen.stdout.readline, b""):
            line = raw.decode("utf-8", "replace").rstrip("\r\n")
            child.lines.append(line)
            self._emit(f"[{child.name}] {line}")
        child.popen.stdout.close()

    def _emit(self, text: str) -> None:
        with self._emit_lock:
            try:
                if self._echo:
                    stream = self._stream or sys.stdout
                    stream.write(text + "\n")
                    stream.flush()
                if self._log:
                    self._log.write(text + "\n")
                    self._log.flush()
            except (ValueError, OSError):  # closed stream / broken pipe: keep the lines in memory
                pass

    # -- looking

    @property
    def names(self) -> list[str]:
        return [c.name for c in self._children]

    def pid(self, name: str) -> int:
        return self._child(name).pid

    def output(self, name: str) -> list[str]:
        """Lines the child printed so far (without prefix), the last ``keep_lines`` of them."""
        return list(self._child(name).lines)

    def wait_for_output(self, name: str, text: str, timeout: float) -> bool:
        """True as soon as a line of ``name`` contains ``text``; False after ``timeout``."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if any(text in line for line in self.output(name)):
                return True
            time.sleep(0.02)
        return any(text in line for line in self.output(name))

    def poll(self) -> dict[str, int | None]:
        """Exit code per child, None while running."""
        return {c.name: c.popen.poll() for c in self._children}

    def _child(self, name: str) -> _Child:
        for c in self._children:
            if c.name == name:
                return c
        raise KeyError(f"no process named '{name}' in this group (have: {', '.join(self.names) or 'none'})")

    # -- waiting and stopping

    def wait(self, duration: float | None = None, poll_interval: float = 0.05) -> WaitReason:
        """Return when ``duration`` (wall s, None = forever) passes, Ctrl-C arrives, a required
        node exits (its name in ``required_exited``) or every child has exited."""
        deadline = None if duration is None else time.monotonic() + duration
        try:
            while True:
                self._respawn_dead()
                for c in self._children:
                    if c.required and _ended(c):
                        self.required_exited = c.name
                        return WaitReason.REQUIRED_EXIT
                if self._children and all(_ended(c) for c in self._children):
                    return WaitReason.ALL_EXITED
                remaining = None if deadline is None else deadline - time.monotonic()
                if remaining is not None and remaining <= 0:
                    return WaitReason.DURATION
                time.sleep(poll_interval if remaining is None else min(poll_interval, remaining))
        except KeyboardInterrupt:
            return WaitReason.INTERRUPTED

    def stop(
        self, sigint_timeout: float = 5.0, sigterm_timeout: float = 3.0, sigkill_timeout: float = 2.0
    ) -> list[ExitReport]:
        """SIGINT every child's session, wait; SIGTERM the ones left, wait; then SIGKILL.

        A Ctrl-C (or SIGTERM) while stopping does not interrupt stop(): it skips to the next
        step, so an impatient user still leaves no process behind. Returns (and keeps in
        ``reports``) one ExitReport per child; afterwards no process of their sessions lives.
        """
        phases = ((signal.SIGINT, sigint_timeout), (signal.SIGTERM, sigterm_timeout), (signal.SIGKILL, sigkill_timeout))
        hurry = threading.Event()
        with _hurry_on_signals(hurry):
            for sig, timeout in phases:
                alive = [c for c in self._children if c.popen.poll() is None]
                if not alive:
                    break
                for c in alive:
                    c.last_signal = sig
                    _signal_session(c.pid, sig)
                _wait_exited(alive, timeout, hurry)
                hurry.clear()
            leftovers = {c.name: _kill_session_leftovers(c.pid) for c in self._children}
            for c in self._children:
                if c.popen.poll() is None:  # only after SIGKILL of a process in uninterruptible sleep
                    c.popen.wait()
                if c.reader is not None:
                    c.reader.join(timeout=2.0)
        if self._log:
            self._log.close()
            self._log = None
        if self._claimed:
            release_domain_id(self.domain_id)
            self._claimed = False
        self.reports = [_report(c, leftovers[c.name]) for c in self._children]
        return self.reports

    def __enter__(self) -> "ProcessGroup":
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


@contextlib.contextmanager
def _hurry_on_signals(hurry: threading.Event):
    """While stopping, SIGINT/SIGTERM set ``hurry`` instead of raising (main thread only)."""
    previous = {}
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            try:
                previous[sig] = signal.signal(sig, lambda *_: hurry.set())
            except (ValueError, OSError):
                pass
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler if handler is not None else signal.SIG_DFL)


def _wait_exited(children: list[_Child], timeout: float, hurry: threading.Event) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and not hurry.is_set():
        if all(c.popen.poll() is not None and not _session_members(c.pid) for c in children):
            return
        time.sleep(0.02)


def _signal_session(pgid: int, sig: int) -> None:
    try:
        os.killpg(pgid, sig)
    except (ProcessLookupError, PermissionError):
        pass


def _session_members(pgid: int) -> list[int]:
    """Live (non-zombie) processes of process group ``pgid``: grandchildren of a child count."""
    members = []
    try:
        entries = os.listdir("/proc")
    except OSError:  # no procfs: ask the kernel whether the group still exists
        try:
            os.killpg(pgid, 0)
            return [pgid]
        except (ProcessLookupError, PermissionError):
            return []
    for entry in entries:
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat", encoding="utf-8", errors="replace") as f:
                stat = f.read()
        except OSError:
            continue
        fields = stat[stat.rfind(")") + 2 :].split()  # after "(comm)": state ppid pgrp ...
        if len(fields) >= 3 and fields[0] != "Z" and int(fields[2]) == pgid:
            members.append(int(entry))
    return members


def _kill_session_leftovers(pgid: int) -> int:
    members = _session_members(pgid)
    if members:
        _signal_session(pgid, signal.SIGKILL)
        deadline = time.monotonic() + 2.0
        while _session_members(pgid) and time.monotonic() < deadline:
            time.sleep(0.02)
    return len(members)


def _report(c: _Child, leftovers: int) -> ExitReport:
    rc = c.popen.returncode
    if c.last_signal is None:
        ended, clean = "exited", rc == 0
    else:
        ended = _signal_name(c.last_signal)
        # "SIGINT-clean": shut down after our SIGINT with 0, or died of that SIGINT itself.
        clean = c.last_signal == signal.SIGINT and rc in (0, -signal.SIGINT, 128 + signal.SIGINT)
    return ExitReport(c.name, c.pid, rc, ended, clean and leftovers == 0, leftovers)


def _signal_name(number: int) -> str:
    try:
        return signal.Signals(number).name
    except ValueError:
        return f"signal {number}"


def format_exit_table(reports: Sequence[ExitReport]) -> str:
    """A small table: node, pid, exit code, how it ended, clean or not."""
    rows = [("node", "pid", "exit code", "ended", "clean")]
    for r in reports:
        if r.returncode is not None and r.returncode < 0:
            code = f"{r.returncode} ({_signal_name(-r.returncode)})"
        else:
            code = str(r.returncode)
        ended = {"exited": "by itself"}.get(r.ended, f"after {r.ended}")
        if r.leftovers_killed:
            ended += f", {r.leftovers_killed} leftover(s) SIGKILLed"
        rows.append((r.name, str(r.pid), code, ended, "yes" if r.clean else "NO"))
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    return "\n".join("  ".join(cell.ljust(w) for cell, w in zip(row, widths)).rstrip() for row in rows)
