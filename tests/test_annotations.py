"""Every function of pipeline/ is fully annotated: each argument and the return (read with ast, so
the rule holds without mypy's flags; pyproject.toml's [tool.mypy] checks the same per module)."""

from __future__ import annotations

import ast
from pathlib import Path

import pipeline

ROOT = Path(pipeline.__file__).resolve().parent


def missing_annotations(source: str) -> list[tuple[int, str, list[str]]]:
    """(line, function name, what is missing: argument names and/or "return") of every function of
    ``source`` (nested ones and methods included) without a full annotation. ``self`` and ``cls``
    of a method need none."""
    out = []
    for node in ast.walk(ast.parse(source)):
        if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            continue
        a = node.args
        args = [*a.posonlyargs, *a.args, *a.kwonlyargs, *(x for x in (a.vararg, a.kwarg) if x is not None)]
        first = (a.posonlyargs + a.args)[:1]
        missing = [x.arg for x in args if x.annotation is None and not (x in first and x.arg in ("self", "cls"))]
        if node.returns is None:
            missing.append("return")
        if missing:
            out.append((node.lineno, node.name, missing))
    return out


def test_every_function_is_fully_annotated():
    bad = []
    for path in sorted(ROOT.rglob("*.py")):
        rel = path.relative_to(ROOT).as_posix()
        for line, name, missing in missing_annotations(path.read_text(encoding="utf-8")):
            bad.append(f"pipeline/{rel}:{line}: {name} lacks annotations of {', '.join(missing)}")
    assert not bad, "\n".join(bad)


def test_missing_annotations_finds_each_gap():
    src = (
        "def ok(a: int, *b: str, c: float = 1.0, **d: object) -> None: ...\n"
        "def no_return(a: int): ...\n"
        "def no_arg(a, b: int) -> int: ...\n"
        "async def no_kw(*, k=1) -> None: ...\n"
        "def var(*args, **kwargs) -> None: ...\n"
        "class C:\n"
        "    def m(self, x: int) -> int: ...\n"
        "    @classmethod\n"
        "    def k(cls) -> None: ...\n"
        "    def n(self, y): ...\n"
        "def outer() -> None:\n"
        "    def inner(z) -> None: ...\n"
        "def self_is_an_argument(x: int, self) -> None: ...\n"
    )
    assert sorted(missing_annotations(src)) == [
        (2, "no_return", ["return"]),
        (3, "no_arg", ["a"]),
        (4, "no_kw", ["k"]),
        (5, "var", ["args", "kwargs"]),
        (10, "n", ["y", "return"]),
        (12, "inner", ["z"]),
        (13, "self_is_an_argument", ["self"]),
    ]
