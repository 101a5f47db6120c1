"""The compiled kernels of Algorithm 1's hot path, ready before the first request.

:class:`~volley_planner.algorithm1.algorithm1.Algorithm1` calls :func:`warm_up_kernels` when
it is built with the compiled kernels selected (volley_common.kernels): each kernel is then
compiled, or loaded from numba's on-disk cache, once per process, and a request never pays
for it (the first plan of a run is as fast as the hundredth).
"""

from __future__ import annotations

#: the subpackages whose ``*kernels`` modules the planner's start-up compiles
KERNEL_PACKAGES = ("volley_planner.bounds", "volley_planner.deformation", "volley_planner.algorithm1")


def kernel_modules() -> list:
    """The compiled-kernel modules of Algorithm 1's hot path (``*kernels.py`` in
    ``KERNEL_PACKAGES``), imported."""
    import importlib
    import pkgutil

    out = []
    for name in KERNEL_PACKAGES:
        package = importlib.import_module(name)
        for info in pkgutil.iter_modules(package.__path__):
            if info.name.endswith("kernels"):
                out.append(importlib.import_module(f"{name}.{info.name}"))
    return out


def compiled_kernels() -> list:
    """Every numba dispatcher of :func:`kernel_modules` (its ``signatures`` are what it has
    compiled or loaded from the cache)."""
    from numba.core.registry import CPUDispatcher

    return [f for m in kernel_modules() for f in vars(m).values() if isinstance(f, CPUDispatcher)]


_warmed: int | None = None


def warm_up_kernels() -> int:
    """Compile (or load from numba's cache) every kernel, once per process; returns how
    many kernels ran."""
    global _warmed
    if _warmed is None:
        _warmed = sum(m.warm_up() for m in kernel_modules() if hasattr(m, "warm_up"))
    return _warmed


def compilations() -> int:
    """How many signatures the kernels hold: after :func:`warm_up_kernels` a plan must not
    add any (a new one is a compilation on the request path)."""
    return sum(len(f.signatures) for f in compiled_kernels())
