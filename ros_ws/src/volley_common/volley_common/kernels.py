"""Which implementation of the certificate's hot path runs: compiled kernels or numpy.

The per-interval work of Algorithm 1 (eqs. 13-39) exists twice: the vectorised numpy code in
``bounds/``, ``deformation/`` and ``algorithm1/``, which is the reference, and loops over the
intervals compiled to machine code with numba (``@njit(cache=True)``, no compiler needed on a
fresh machine). The compiled kernels round toward safety as the numpy code does, so both
are enclosures; the tests compare them on seeded and property-based inputs.

The default is ``compiled``; ``VOLLEY_KERNELS=numpy`` in the environment, the planner's
``kernels`` parameter or :func:`use` select the reference, e.g. to check a surprising
verdict:

    from volley_common import kernels
    with kernels.use("numpy"):
        result = planner.plan(inp)
"""

from __future__ import annotations

import contextlib
import os

BACKENDS = ("compiled", "numpy")
ENV = "VOLLEY_KERNELS"


def _from_environment() -> str:
    name = os.environ.get(ENV, "compiled") or "compiled"
    if name not in BACKENDS:
        raise ValueError(f"{ENV} must be one of {', '.join(BACKENDS)}, got {name!r}")
    return name


_backend = _from_environment()


def backend() -> str:
    """The implementation in use: 'compiled' or 'numpy'."""
    return _backend


def compiled() -> bool:
    """True while the compiled kernels are selected."""
    return _backend == "compiled"


def select(name: str) -> None:
    """Select 'compiled' or 'numpy' for this process."""
    global _backend
    if name not in BACKENDS:
        raise ValueError(f"kernels must be one of {', '.join(BACKENDS)}, got {name!r}")
    _backend = name


@contextlib.contextmanager
def use(name: str):
    """Select ``name`` inside a ``with`` block, then the previous one again."""
    previous = _backend
    select(name)
    try:
        yield
    finally:
        select(previous)
