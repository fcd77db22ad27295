"""The command and query code blocks of the docs (README.md, docs/*.md) and of the configs'
comments, parsed: what ``tests/docs/test_examples.py`` runs."""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
#: The pages whose blocks are run (the generated reference pages are the CLI's own output).
PAGES = [ROOT / "README.md", *sorted(p for p in (ROOT / "docs").glob("*.md"))]
CONFIGS = sorted((ROOT / "configs").glob("*.toml"))
#: What a command starts with (anything else in a block is not a command).
PROGRAMS = ("python -m pipeline", "dcmap", "make", "rerun", "dask", "echo", "pip")
FENCE = re.compile(r"^```([A-Za-z]*)[^\n]*\n(.*?)^```", re.M | re.S)


@dataclass
class Example:
    """One command, where it is written, and the output the page shows (None: none shown)."""

    where: str
    command: str
    output: str | None


def _is_command(line: str) -> bool:
    return line.startswith(PROGRAMS)


def _join(lines: list[str]) -> list[str]:
    """Lines with trailing backslash continuations joined."""
    out: list[str] = []
    buf = ""
    for ln in lines:
        if ln.rstrip().endswith("\\"):
            buf += ln.rstrip()[:-1].rstrip() + " "
            continue
        out.append((buf + ln.strip()).strip())
        buf = ""
    if buf:
        out.append(buf.strip())
    return out


def _strip_comment(cmd: str) -> str:
    """``cmd   # comment`` -> ``cmd`` (a ``#`` inside quotes is kept)."""
    q = None
    for i, ch in enumerate(cmd):
        if ch in "\"'" and q in (None, ch):
            q = None if q == ch else ch
        elif ch == "#" and q is None and (i == 0 or cmd[i - 1] == " "):
            return cmd[:i].rstrip()
    return cmd


def page_examples(path: Path) -> list[Example]:
    text = path.read_text(encoding="utf-8")
    out: list[Example] = []
    for m in FENCE.finditer(text):
        lang, body = m.group(1), m.group(2)
        line_no = text[: m.start()].count("\n") + 1
        where = f"{path.relative_to(ROOT)}:{line_no}"
        lines = body.rstrip("\n").split("\n")
        if any(ln.startswith("$ ") for ln in lines):
            cmd, shown = None, []
            for ln in lines + ["$ "]:
                if ln.startswith("$ "):
                    if cmd is not None:
                        out.append(Example(where, cmd, "\n".join(shown)))
                    cmd, shown = ln[2:].strip(), []
                else:
                    shown.append(ln)
            continue
        if lang in ("sh", "bash", "console", ""):
            for ln in _join(lines):
                if _is_command(ln):
                    out.append(Example(where, _strip_comment(ln), None))
    return out


def config_examples(path: Path) -> list[Example]:
    """Commands in the comments of a config file (``# ... python -m pipeline ...``)."""
    out = []
    for i, ln in enumerate(path.read_text().splitlines(), 1):
        if "#" not in ln:
            continue
        comment = ln.split("#", 1)[1]
        for m in re.finditer(r"(python -m pipeline[\w.]*(?: [^;)`]+)?)", comment):
            out.append(Example(f"{path.relative_to(ROOT)}:{i}", m.group(1).strip().rstrip("."), None))
    return out


def all_examples() -> list[Example]:
    return [e for p in PAGES for e in page_examples(p)] + [e for c in CONFIGS for e in config_examples(c)]


if __name__ == "__main__":
    for e in all_examples():
        print(f"{e.where}: {e.command}" + ("   [output]" if e.output is not None else ""))
