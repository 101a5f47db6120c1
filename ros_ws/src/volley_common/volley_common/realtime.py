"""Real-time scheduling of a 1 kHz node's process, as ros2_control's controller manager does it.

The controller manager puts its update thread under SCHED_FIFO priority 50, pins it to
``cpu_affinity`` when given, locks memory (``lock_memory``), and when the OS refuses it logs
that and goes on with the default scheduler. The cell's 1 kHz path (air_table_sim,
ct_pd_controller) does the same, with one difference: every thread of the process gets the
policy, not just the loop's. A command's round trip crosses the DDS receive threads of both
processes (they hand each sample to the executor), and a receive thread waiting behind a
CFS task costs the cycle as much as a late loop thread (``chrt -a`` does the same).

No rclpy here: :func:`apply_realtime` takes what the node's parameters asked for and
returns what was granted; the node logs it (:meth:`RealtimeGrant.describe`).
"""

from __future__ import annotations

import ctypes
import errno
import os
from dataclasses import dataclass, field

from .params import Param, ParameterSpec

#: ros2_control's default ``thread_priority`` of the controller manager's update loop
DEFAULT_PRIORITY = 50
_MCL_CURRENT, _MCL_FUTURE = 1, 2

#: the real-time parameters of a 1 kHz node, as ros2_control's controller manager names them
REALTIME_PARAMETERS = ParameterSpec(
    Param(
        "realtime_priority",
        0,
        "SCHED_FIFO priority of every thread of this process (ros2_control uses 50); "
        "0 keeps the default scheduler. Refused: a warning, and the node goes on",
        range=(0, 99),
    ),
    # declared by type, without a value: rclpy types an empty list default as a byte array
    Param("cpu_affinity", None, "CPUs this process may run on, e.g. [1]; unset: any", unset_type="INTEGER_ARRAY"),
    Param("lock_memory", False, "mlockall(MCL_CURRENT | MCL_FUTURE): no page faults on the 1 kHz path"),
)


@dataclass(frozen=True)
class RealtimeRequest:
    """What a node asks for: SCHED_FIFO ``priority`` (1-99; 0 keeps the default scheduler),
    the CPUs to run on (empty: any), and whether to lock its memory (mlockall)."""

    priority: int = 0
    cpu_affinity: tuple[int, ...] = ()
    lock_memory: bool = False

    def __post_init__(self):
        if not 0 <= self.priority <= 99:
            raise ValueError(f"realtime_priority must be 0 (off) or 1-99, got {self.priority}")
        bad = [c for c in self.cpu_affinity if c < 0]
        if bad:
            raise ValueError(f"cpu_affinity must list CPU numbers >= 0, got {list(self.cpu_affinity)}")

    @property
    def wanted(self) -> bool:
        return bool(self.priority or self.cpu_affinity or self.lock_memory)


@dataclass
class RealtimeGrant:
    """What the OS granted: the FIFO priority (0: none) and on how many threads, the CPU set
    (None: unchanged), whether memory is locked, and one line per refusal."""

    priority: int = 0
    threads: int = 0
    cpu_affinity: tuple[int, ...] | None = None
    memory_locked: bool = False
    refused: list[str] = field(default_factory=list)

    def describe(self) -> str:
        parts = [
            f"SCHED_FIFO priority {self.priority} on {self.threads} threads" if self.priority else "default scheduler"
        ]
        if self.cpu_affinity is not None:
            parts.append(f"CPUs {list(self.cpu_affinity)}")
        parts.append("memory locked" if self.memory_locked else "memory not locked")
        return ", ".join(parts)


def process_threads() -> list[int]:
    """Thread ids of this process (``/proc/self/task``); just this thread where /proc is absent."""
    try:
        return sorted(int(t) for t in os.listdir("/proc/self/task"))
    except OSError:
        return [0]


def _why(err: OSError) -> str:
    if err.errno in (errno.EPERM, errno.EACCES):
        return f"{os.strerror(err.errno)} (needs CAP_SYS_NICE/CAP_IPC_LOCK or rtprio/memlock limits)"
    return os.strerror(err.errno) if err.errno else str(err)


def _set_fifo(priority: int, grant: RealtimeGrant) -> None:
    if not hasattr(os, "SCHED_FIFO"):
        grant.refused.append(f"SCHED_FIFO {priority}: not supported on this OS")
        return
    param = os.sched_param(priority)
    for tid in process_threads():
        try:
            os.sched_setscheduler(tid, os.SCHED_FIFO, param)
            grant.threads += 1
        except ProcessLookupError:  # the thread ended meanwhile
            continue
        except OSError as err:
            grant.refused.append(f"SCHED_FIFO {priority}: {_why(err)}")
            return
    grant.priority = priority if grant.threads else 0


def _set_affinity(cpus: tuple[int, ...], grant: RealtimeGrant) -> None:
    if not hasattr(os, "sched_setaffinity"):
        grant.refused.append(f"cpu_affinity {list(cpus)}: not supported on this OS")
        return
    try:
        for tid in process_threads():
            try:
                os.sched_setaffinity(tid, cpus)
            except ProcessLookupError:
                continue
        grant.cpu_affinity = tuple(sorted(os.sched_getaffinity(0)))
    except OSError as err:
        grant.refused.append(f"cpu_affinity {list(cpus)}: {_why(err)} (CPUs here: {sorted(os.sched_getaffinity(0))})")


def _lock_memory(grant: RealtimeGrant) -> None:
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.mlockall(_MCL_CURRENT | _MCL_FUTURE) != 0:
            raise OSError(ctypes.get_errno(), "mlockall")
        grant.memory_locked = True
    except (OSError, AttributeError) as err:
        grant.refused.append(f"mlockall: {_why(err) if isinstance(err, OSError) else err}")


def apply_realtime(request: RealtimeRequest) -> RealtimeGrant:
    """Apply ``request`` to every thread of this process (threads started later inherit it
    from their creator); each part that the OS refuses is listed in ``refused``, never raised."""
    grant = RealtimeGrant()
    if request.cpu_affinity:
        _set_affinity(tuple(request.cpu_affinity), grant)
    if request.lock_memory:
        _lock_memory(grant)
    if request.priority:
        _set_fifo(request.priority, grant)
    return grant
