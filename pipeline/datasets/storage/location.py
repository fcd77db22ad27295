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

import re
from pathlib import Path

from pipeline.datasets.storage.objects import SCHEMES, ObjectPath, _filesystem
from pipeline.errors import OutputError
from pipeline.model.robot import SIMPLE_NAME, read_toml, robot_name

DATASETS = ("capability", "dcc")


#: Where runs go unless ``--out`` says otherwise: ``outputs/<robot name>``.
OUTPUTS = Path("outputs")


#: A scheme-like prefix ``name:`` (two letters or more: ``C:`` stays a drive letter), with or
#: without ``//``: ``s3:bucket/p`` is refused, never taken for a local folder named ``s3:bucket``.
_URL = re.compile(r"^([A-Za-z][A-Za-z0-9+.-]+):")


#: An output location: a local folder or file, or an object-store key.
Location = Path | ObjectPath


def out_location(out: str | Location, option: str = "--out") -> Location:
    """The output location of ``--out`` (or of ``option``, e.g. ``--output``, named in the errors):
    a local :class:`Path` (a path or ``file://`` URL) or an :class:`ObjectPath` (``s3://``,
    ``gs://``, ``abfs://`` …). Any other scheme is refused with a one-line :class:`OutputError`
    (exit 2): ``s3:/caps/run`` is never taken for a local folder."""
    if isinstance(out, (Path, ObjectPath)):
        text = str(out)
        if isinstance(out, ObjectPath):
            return out
    else:
        text = str(out)
    m = _URL.match(text)
    if not m:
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
