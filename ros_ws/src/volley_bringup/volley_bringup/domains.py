"""ROS domain ids of the cells on this machine: one cell (or test) per domain (DESIGN.md §2).

A domain is held by an exclusive ``flock`` on ``DOMAIN_LOCK_DIR/<id>.lock``: the tests take a
free one (``allocate_domain_id``), ``volley launch``/``demo`` take the one they are given
(``claim_domain_id``); the kernel drops a lock when its process dies, even after a crash.
A process that holds a domain passes it on to the processes it starts in it
(``HELD_ENV`` in their environment, ``orchestration.node_environment``): a test's
``volley launch --domain-id <its domain>`` runs under the test's lock.
"""

from __future__ import annotations

import fcntl
import os
import random
from pathlib import Path

MAX_DOMAIN_ID = 232
DOMAIN_LOCK_DIR = Path("/tmp/volley_domain_locks")

_held_domains: dict[int, int] = {}  # domain id -> fd holding its flock
#: set to the domain id in the environment of the processes a holder starts in that domain
HELD_ENV = "VOLLEY_DOMAIN_HELD"


def allocate_domain_id(low: int = 1, high: int = 100, lock_dir: str | os.PathLike = DOMAIN_LOCK_DIR) -> int:
    """A domain id no other process using this helper holds right now.

    Random order plus an exclusive ``flock`` on ``lock_dir/<id>.lock`` held until
    release_domain_id() or process exit (the kernel drops it even after a crash), so
    parallel pytest sessions on one machine never share a domain.
    """
    if not 0 <= low <= high <= MAX_DOMAIN_ID:
        raise ValueError(f"domain range {low}..{high} outside 0..{MAX_DOMAIN_ID}")
    lock_dir = Path(lock_dir)
    lock_dir.mkdir(parents=True, exist_ok=True)
    candidates = [d for d in range(low, high + 1) if d not in _held_domains]
    random.shuffle(candidates)
    for domain in candidates:
        fd = os.open(lock_dir / f"{domain}.lock", os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            continue
        _held_domains[domain] = fd
        return domain
    raise RuntimeError(f"every ROS domain in {low}..{high} is held by another process ({lock_dir})")


def claim_domain_id(domain: int, lock_dir: str | os.PathLike = DOMAIN_LOCK_DIR) -> bool:
    """Hold ``domain``'s lock (the one allocate_domain_id() takes) for this process, so that a
    second cell or a test on this machine cannot start in it. True if this call took it,
    False if this process (or the parent that started it in that domain, ``HELD_ENV``) held it
    already; ValueError when another process holds it."""
    if domain in _held_domains or os.environ.get(HELD_ENV) == str(domain):
        return False
    path = Path(lock_dir) / f"{domain}.lock"
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise ValueError(
            f"ROS domain {domain} is in use by another cell or test on this machine (lock {path}): "
            "pick another --domain-id, or leave ROS_DOMAIN_ID unset for a free one"
        ) from None
    _held_domains[domain] = fd
    return True


def release_domain_id(domain: int) -> None:
    """Give a domain from allocate_domain_id() back (no-op if not held by this process)."""
    fd = _held_domains.pop(domain, None)
    if fd is not None:
        os.close(fd)
