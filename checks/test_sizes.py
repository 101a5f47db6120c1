"""Functions of at most 60 lines, modules of at most 600 (the brief's "How we write code").

The code that is over today is listed with its size: it may shrink, not grow, and nothing
new may join the list. When an entry gets within the limit, delete it here."""

from __future__ import annotations

import ast
import json
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "ros_ws" / "src"
MAX_FUNCTION, MAX_MODULE = 60, 600
KNOWN = json.loads((Path(__file__).with_name("known_sizes.json")).read_text())


def sizes() -> tuple[dict, dict]:
    functions, modules = {}, {}
    for path in sorted(SRC.glob("*/volley_*/**/*.py")):
        rel, text = str(path.relative_to(SRC)), path.read_text()
        modules[rel] = text.count("\n")
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                functions[f"{rel}::{node.name}"] = max(
                    functions.get(f"{rel}::{node.name}", 0), node.end_lineno - node.lineno + 1
                )
    return functions, modules


def over(measured: dict, limit: int, known: dict) -> list[str]:
    return [
        f"{name}: {n} lines (limit {limit}{f', was {known[name]}' if name in known else ''})"
        for name, n in sorted(measured.items())
        if n > max(limit, known.get(name, 0))
    ]


def test_no_function_or_module_grows_past_its_limit():
    functions, modules = sizes()
    assert not over(functions, MAX_FUNCTION, KNOWN["functions"]), over(functions, MAX_FUNCTION, KNOWN["functions"])
    assert not over(modules, MAX_MODULE, KNOWN["modules"]), over(modules, MAX_MODULE, KNOWN["modules"])
