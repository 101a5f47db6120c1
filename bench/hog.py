"""A CPU hog beside the cell: one busy-loop process per core at nice 0, each bounded in time
(it ends by itself after ``seconds`` even if its parent dies), ended by PID on exit.

    with Hog(seconds=120):        # bench/cell_rtf.py --hog, tests/test_sim_lockstep.py
        ...
"""

from __future__ import annotations

import os
import subprocess
import sys

LOOP = "import time, sys\nend = time.monotonic() + float(sys.argv[1])\nwhile time.monotonic() < end:\n    pass\n"


class Hog:
    def __init__(self, seconds: float = 600.0, cores: int | None = None, enabled: bool = True):
        self.seconds, self.enabled = float(seconds), enabled
        self.cores = cores or os.cpu_count() or 1
        self.procs: list[subprocess.Popen] = []

    def __enter__(self) -> "Hog":
        if self.enabled:
            self.procs = [subprocess.Popen([sys.executable, "-c", LOOP, str(self.seconds)]) for _ in range(self.cores)]
        return self

    def __exit__(self, *exc) -> None:
        for p in self.procs:
            p.kill()
        for p in self.procs:
            p.wait()
        self.procs = []
