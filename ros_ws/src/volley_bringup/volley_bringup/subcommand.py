"""Both ends of a ``volley`` subcommand that also runs on its own (``volley render`` and
``python -m volley_bringup.render``; likewise report): its parser under the ``volley``
command, and its standalone entry point with the same one-line errors."""

from __future__ import annotations

import argparse
import sys
from typing import Callable


def add_subcommand(
    subparsers, name: str, add_arguments: Callable, func: Callable, **texts: str
) -> argparse.ArgumentParser:
    """Add subcommand ``name`` (``texts``: its ``help`` and ``description``) with the options
    ``add_arguments`` adds, run by ``func(args)``."""
    p = subparsers.add_parser(name, **texts)
    add_arguments(p)
    p.set_defaults(func=func)
    return p


def run_standalone(name: str, register: Callable, argv: list[str] | None, errors=(ValueError,)) -> int:
    """Parse ``argv`` (default the command line) as ``volley <name> ...`` and run it: an error
    of ``errors`` is one line on stderr and exit code 1, Ctrl-C exit code 130; no traceback."""
    parser = argparse.ArgumentParser(prog=f"volley {name}")
    register(parser.add_subparsers(dest="command"))
    args = parser.parse_args([name, *(sys.argv[1:] if argv is None else argv)])
    try:
        return args.func(args)
    except errors as err:
        print(f"volley {name}: {err}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"volley {name}: interrupted", file=sys.stderr)
        return 130


def add_domain_argument(parser: argparse.ArgumentParser, help: str) -> None:
    """``--domain-id N`` (default None: the command's own rule, said in ``help``)."""
    parser.add_argument("--domain-id", type=int, default=None, metavar="N", help=help)
