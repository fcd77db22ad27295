"""The compute code's part of the run fingerprint: what changes the numbers, not its comments.

:func:`code_hash` hashes the :data:`COMPUTE_SOURCES` as token streams (:func:`source_tokens`):
comments, docstrings, blank lines and the spacing within a line do not count; a changed constant, a
changed operator or a renamed variable does. ``pipeline.COMPUTE_VERSION`` (bumped by hand when the
numbers change on purpose) and the inputs complete the fingerprint; the package version is recorded
in the manifest, not hashed, so that a patch release keeps the runs it can resume.
"""

from __future__ import annotations

import functools
import hashlib
import io
import tokenize
from pathlib import Path

#: The compute code the fingerprint covers, relative to ``pipeline/``: the layers that change the
#: numbers or the columns of a map. The CLI, viz, jobs and the stats code are not covered.
COMPUTE_SOURCES = (
    "model",
    "dce",
    "datasets/schema.py",
    "datasets/tables.py",
    "datasets/plan.py",
    "datasets/taskspace.py",  # the task-space columns and voxel aggregates
)

_SKIP = {tokenize.COMMENT, tokenize.NL, tokenize.ENCODING, tokenize.ENDMARKER}
_LAYOUT = {tokenize.NEWLINE: "<newline>", tokenize.INDENT: "<indent>", tokenize.DEDENT: "<dedent>"}
#: Python >= 3.12 splits f-strings into tokens; earlier versions give one STRING token. The
#: stream keeps each outermost f-string as its source text, the same on every version.
_FSTRING_START = getattr(tokenize, "FSTRING_START", None)
_FSTRING_END = getattr(tokenize, "FSTRING_END", None)


def _offsets(text: str) -> list[int]:
    """Offset in ``text`` of the start of each (1-based) line."""
    out = [0, 0]
    for line in text.splitlines(keepends=True):
        out.append(out[-1] + len(line))
    return out


def source_tokens(text: str) -> list[str]:
    """The token stream of Python source ``text`` without comments, docstrings (a string that is a
    statement by itself) and non-semantic whitespace; indentation as ``<indent>``/``<dedent>``."""
    toks = [t for t in tokenize.generate_tokens(io.StringIO(text).readline) if t.type not in _SKIP]
    lines = _offsets(text)
    out: list[str] = []
    depth, start = 0, 0
    for k, t in enumerate(toks):
        if t.type == _FSTRING_START:
            if depth == 0:
                start = lines[t.start[0]] + t.start[1]
            depth += 1
            continue
        if depth:
            if t.type == _FSTRING_END:
                depth -= 1
                if depth == 0:
                    out.append(text[start : lines[t.end[0]] + t.end[1]])
            continue
        if t.type == tokenize.STRING and _statement_start(toks, k) and _next_type(toks, k) == tokenize.NEWLINE:
            continue  # a docstring (or another no-op string statement)
        out.append(_LAYOUT.get(t.type, t.string))
    return out


def _statement_start(toks: list[tokenize.TokenInfo], k: int) -> bool:
    return k == 0 or toks[k - 1].type in _LAYOUT


def _next_type(toks: list[tokenize.TokenInfo], k: int) -> int:
    return toks[k + 1].type if k + 1 < len(toks) else tokenize.NEWLINE


def compute_files(root: Path) -> list[Path]:
    """The :data:`COMPUTE_SOURCES` files under the package directory ``root``, in a fixed order."""
    files: list[Path] = []
    for src in COMPUTE_SOURCES:
        p = root / src
        files += sorted(p.rglob("*.py")) if p.is_dir() else [p]
    return files


def tokens_hash(root: Path) -> str:
    """sha256 of the file names and token streams of :func:`compute_files` under ``root``."""
    h = hashlib.sha256()
    for f in compute_files(root):
        h.update(f.relative_to(root).as_posix().encode())
        h.update("\0".join(source_tokens(f.read_text(encoding="utf-8"))).encode())
    return h.hexdigest()


@functools.lru_cache(maxsize=1)
def code_hash() -> str:
    """:func:`tokens_hash` of this package: a change to the maths without a ``COMPUTE_VERSION``
    bump still changes the run fingerprint; an edited comment or docstring does not."""
    return tokens_hash(Path(__file__).resolve().parents[1])
