"""``volley kernels``: compile the cell's numba kernels into their on-disk cache.

Every kernel is compiled on first use in a fresh install and loaded from numba's cache
(``__pycache__`` beside its module) afterwards. ``make build`` runs this once, so that no node
of a fresh clone compiles at start-up (tens of seconds on two cores) and the first hit
request of a run costs what the hundredth does. Prints what it did and how long it took.
"""

from __future__ import annotations

import argparse
import time


def warm_up_all() -> list[tuple[str, int, float]]:
    """(what, kernels run, seconds) for Algorithm 1's hot path, the hit strategy (with the
    flight prediction and the puck estimator) and the feasibility record's JSON writer."""
    from volley_common import float_json
    from volley_planner.algorithm1.warm_up import warm_up_kernels
    from volley_planner.strategy.hit_search import warm_up as warm_up_strategy

    out = []
    for what, fn in (
        ("Algorithm 1 (bounds, deformation, sampling)", warm_up_kernels),
        ("hit strategy, flight prediction, estimator", warm_up_strategy),
        ("feasibility JSON", lambda: float_json.warm_up() or 1),
    ):
        t0 = time.perf_counter()
        n = fn()
        out.append((what, int(n), time.perf_counter() - t0))
    return out


def register(subparsers) -> None:
    p = subparsers.add_parser("kernels", help="compile the numba kernels into their cache (make build runs it)")
    p.set_defaults(func=cmd_kernels)


def cmd_kernels(args: argparse.Namespace) -> int:
    for what, n, seconds in warm_up_all():
        print(f"kernels: {what}: {n} ready in {seconds:.1f} s", flush=True)
    return 0
