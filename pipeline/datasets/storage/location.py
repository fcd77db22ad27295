"""Where an output goes: ``--out`` parsed into a :data:`Location`, the default output folder
and the names of the files in it.

``--out`` is a local path (or ``file://`` URL), a :class:`pathlib.Path`, or an object-store URL
(``s3://``, ``gs://``, ``abfs://`` …: :class:`~pipeline.datasets.storage.objects.ObjectPath`). Any
other ``scheme://`` is refused (:func:`out_location`).

Layout of an output location::

    manifest.json                       # fingerprint, versions, git commit, grid, timings, status
    capability/part-<set>-<chunk>.parquet
    dcc/part-<set>-<chunk>.parquet
    .lock                               # while a run is going on (owner, pid, host, lease)
"""

from __future__ import annotations

import os
import re
from pathlib import Path

from pipeline.datasets.storage.objects import SCHEMES, ObjectPath, _filesystem
from pipeline.errors import OutputError
from pipeline.model.robot import SIMPLE_NAME, read_toml, robot_name

DATASETS = ("capability", "dcc")


#: Where runs go unless ``--out`` says otherwise: ``outputs/<robot name>``.
OUTPUTS = Path("outputs")


#: A scheme-like prefix ``name:`` (RFC 3986: a letter, then letters, digits, ``+``, ``-``, ``.``),
#: with or without ``//``: ``s3:bucket/p``, ``s:bucket/p`` and ``a:b/c`` are refused, never taken
#: for a local folder named ``s3:bucket`` (a drive letter ``C:\`` only on Windows).
_URL = re.compile(r"^([A-Za-z][A-Za-z0-9+.-]*):")

#: Characters no path or URL the user gives may hold: ASCII control characters (a newline, a
#: tab, NUL ...): they would be kept silently in a folder name, or cut a log line.
_CONTROL = re.compile(r"[\x00-\x1f\x7f]")


#: An output location: a local folder or file, or an object-store key.
Location = Path | ObjectPath


def out_location(out: str | Location, option: str = "--out") -> Location:
    """The output location of ``--out`` (or of ``option``, e.g. ``--output``, named in the errors):
    a local :class:`Path` (a path or ``file://`` URL) or an :class:`ObjectPath` (``s3://``,
    ``gs://``, ``abfs://`` …). Any other scheme is refused with a one-line :class:`OutputError`
    (exit 2): ``s3:/caps/run`` is never taken for a local folder."""
    if isinstance(out, ObjectPath):
        return out
    text = str(out)
    _plain(text, option)
    m = _URL.match(text)
    if not m or (os.name == "nt" and len(m.group(1)) == 1 and text[2:3] in ("\\", "/")):
        return Path(text)
    scheme = m.group(1).lower()
    if scheme == "file":
        if not text.lower().startswith("file://"):
            raise OutputError("expected file:///absolute/path", text, option)
        return Path(text[7:])
    if scheme not in SCHEMES:
        raise OutputError(
            f"unknown URL scheme {scheme!r}; expected a path, file://, or an object store: "
            f"{', '.join(s + '://' for s in sorted(SCHEMES))}",
            text,
            option,
        )
    if not text[len(scheme) :].startswith("://") or not ObjectPath(text).key:
        raise OutputError(f"expected {scheme}://BUCKET/PREFIX", text, option)
    _filesystem(scheme)  # the backend is installed
    return ObjectPath(text)


def local_out(out: str | Path | None, command: str, default: Path) -> Path:
    """The folder of a command that writes a local folder only (``check``, ``place``,
    ``retime``): ``out`` through :func:`out_location` (``s3://caps/chk`` is never a local
    ``./s3:/caps/chk``), an object-store URL refused with one line naming ``command``;
    ``default`` when ``out`` is None."""
    if out is None:
        return default
    loc = out_location(out)
    if not isinstance(loc, Path):
        raise OutputError(
            f"{command} writes a local folder; give a local --out (then copy it to the store)", str(loc), "--out"
        )
    return loc


def _plain(text: str, option: str) -> None:
    """Refuse (one line) what the gate would otherwise have to strip or keep silently: an empty
    location, leading or trailing white space (``" s3://b/p"`` is not a local folder named
    ``" s3:"``), control characters."""
    if not text:
        raise OutputError("expected a path or URL, got an empty string", repr(text), option)
    if text != text.strip():
        raise OutputError("expected a path or URL without leading or trailing spaces", repr(text), option)
    if _CONTROL.search(text):
        raise OutputError("expected a path or URL without control characters (newline, tab, NUL)", repr(text), option)


def inside_run(loc: Location, run: Location | None = None) -> Location | None:
    """The map run folder ``loc`` lies in (``run`` itself or below it, or below any folder holding a
    ``manifest.json``), None when it lies in none: a named output file (``query --output``) must
    never replace a run's manifest or part. Local paths are resolved (symlinks followed) first."""
    if isinstance(loc, Path):
        target = loc.resolve()
        base = run.resolve() if isinstance(run, Path) else None
        for d in target.parents:
            if d == base or (d / "manifest.json").is_file():
                return d
        return None
    if run is not None and (str(loc) + "/").startswith(str(run).rstrip("/") + "/"):
        return run
    key = loc.key
    while "/" in key:
        key = key.rsplit("/", 1)[0]
        folder = ObjectPath(f"{loc.scheme}://{key}")
        if (folder / "manifest.json").exists():
            return folder
    return None


def default_out(robot: str) -> Path:
    """``outputs/<name>`` of a built-in robot name or of a spec path (its ``[robot] name``, else
    the file's stem): the directory ``map`` writes by default and the other commands read."""
    p = Path(robot)
    if p.suffix == ".toml" and p.is_file():
        table = read_toml(p).get("robot")
        return OUTPUTS / robot_name(table if isinstance(table, dict) else {}, p)
    if not SIMPLE_NAME.fullmatch(robot):
        raise OutputError("expected a built-in robot name or a path to a .toml", robot, "ROBOT")
    return OUTPUTS / robot


def part_name(actuator_set: str, chunk: int) -> str:
    return f"part-{actuator_set}-{chunk:06d}.parquet"
