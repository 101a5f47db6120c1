"""volley_common.realtime: what is asked, what the OS grants, what it refuses (the
refusals in a child process whose capabilities setpriv dropped, as on a machine without
CAP_SYS_NICE / CAP_IPC_LOCK; the grants only where this process may have them)."""

import json
import os
import shutil
import subprocess
import sys

import pytest

from volley_common.realtime import RealtimeRequest, apply_realtime

PACKAGE_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CHILD = """
import json, os, sys, threading
sys.path.insert(0, sys.argv[1])
from volley_common.realtime import RealtimeRequest, apply_realtime, process_threads
ev = threading.Event()
threading.Thread(target=ev.wait, daemon=True).start()          # a second thread, as DDS has
g = apply_realtime(RealtimeRequest(priority=int(sys.argv[2]), cpu_affinity=tuple(json.loads(sys.argv[3])),
                                   lock_memory=sys.argv[4] == "1"))
fifo = [os.sched_getscheduler(t) == os.SCHED_FIFO for t in process_threads()]
print(json.dumps({"priority": g.priority, "threads": g.threads, "cpus": g.cpu_affinity, "locked": g.memory_locked,
                  "refused": g.refused, "fifo": fifo, "describe": g.describe()}))
"""


def _child(priority, cpus, lock, prefix=()):
    out = subprocess.run(
        [*prefix, sys.executable, "-c", CHILD, PACKAGE_ROOT, str(priority), json.dumps(cpus), "1" if lock else "0"],
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    )
    return json.loads(out.stdout)


def test_nothing_asked_nothing_changed():
    g = apply_realtime(RealtimeRequest())
    assert (g.priority, g.threads, g.cpu_affinity, g.memory_locked, g.refused) == (0, 0, None, False, [])
    assert g.describe() == "default scheduler, memory not locked"


@pytest.mark.parametrize("bad", [dict(priority=-1), dict(priority=100), dict(cpu_affinity=(-1,))])
def test_bad_requests_are_refused_with_the_parameter_named(bad):
    with pytest.raises(ValueError, match="realtime_priority|cpu_affinity"):
        RealtimeRequest(**bad)


@pytest.mark.skipif(shutil.which("setpriv") is None, reason="setpriv (util-linux) missing")
def test_refused_scheduling_is_reported_and_not_raised():
    r = _child(50, [], True, prefix=("setpriv", "--bounding-set=-sys_nice,-ipc_lock", "--"))
    assert r["priority"] == 0 and not any(r["fifo"])
    assert any(x.startswith("SCHED_FIFO 50: Operation not permitted") for x in r["refused"]), r["refused"]
    assert any(x.startswith("mlockall") for x in r["refused"]), r["refused"]
    assert r["describe"] == "default scheduler, memory not locked"


def _may_use_fifo() -> bool:
    try:
        return os.sched_get_priority_max(os.SCHED_FIFO) > 0 and (
            os.geteuid() == 0 or os.getrlimit(os.RLIMIT_RTPRIO)[0] >= 10
        )
    except (AttributeError, OSError):
        return False


@pytest.mark.skipif(not _may_use_fifo(), reason="this process may not use SCHED_FIFO")
def test_granted_scheduling_covers_every_thread():
    cpu = sorted(os.sched_getaffinity(0))[-1]
    r = _child(10, [cpu], False)
    assert r["refused"] == []
    assert r["priority"] == 10 and r["threads"] >= 2 and all(r["fifo"]), r
    assert r["cpus"] == [cpu]
    assert r["describe"] == f"SCHED_FIFO priority 10 on {r['threads']} threads, CPUs [{cpu}], memory not locked"
