"""No function in pipeline/ is longer than MAX_LINES (the anchors: pink's longest is 96 lines, mink's
56), except the listed ones, each with the reason it is not split yet."""

from __future__ import annotations

import ast
from pathlib import Path

import pipeline

MAX_LINES = 80

#: "path:function" -> why it is still longer (remove the entry when the function is split).
ALLOWED: dict[str, str] = {}


def _long_functions() -> dict[str, int]:
    root = Path(pipeline.__file__).resolve().parent
    out = {}
    for p in sorted(root.rglob("*.py")):
        rel = p.relative_to(root).as_posix()
        for node in ast.walk(ast.parse(p.read_text(encoding="utf-8"))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = (node.end_lineno or node.lineno) - node.lineno + 1
                if n > MAX_LINES:
                    out[f"{rel}:{node.name}"] = n
    return out


def test_no_function_is_longer_than_the_limit():
    long = _long_functions()
    new = {k: v for k, v in long.items() if k not in ALLOWED}
    assert not new, f"functions over {MAX_LINES} lines (split them, or list them with a reason): {new}"


def test_the_allow_list_has_no_stale_entry():
    stale = sorted(set(ALLOWED) - set(_long_functions()))
    assert not stale, f"these are {MAX_LINES} lines or shorter now: remove them from ALLOWED: {stale}"
