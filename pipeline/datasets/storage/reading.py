"""Reading an output: the listing of its parts, its manifest, Parquet footers, columns and
whole parts, and the check that a part is complete.

Every reader works on a local :class:`pathlib.Path` or an
:class:`~pipeline.datasets.storage.objects.ObjectPath` alike; on an object store a listing carries
the sizes and ETags (no request per part), a footer is one ranged GET and a column read fetches
only its column chunks.
"""

from __future__ import annotations

import fnmatch
import json
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, BinaryIO, cast

import pyarrow as pa
import pyarrow.parquet as pq

from pipeline.datasets.storage.errors import storage_error
from pipeline.datasets.storage.location import Location
from pipeline.datasets.storage.objects import ObjectPath
from pipeline.errors import OutputError

if TYPE_CHECKING:
    import polars as pl


def part_names(folder: Location) -> set[str]:
    """Names of the ``part-*.parquet`` files in ``folder`` (one listing; empty if absent)."""
    return set(part_sizes(folder))


def part_sizes(folder: Location) -> dict[str, int]:
    """``{name: size in bytes}`` of the ``part-*.parquet`` files in ``folder`` (one listing)."""
    return {name: size for name, (size, _) in part_listing(folder).items()}


def part_listing(folder: Location) -> dict[str, tuple[int, str | None]]:
    """``{name: (size in bytes, ETag or None)}`` of the ``part-*.parquet`` files in ``folder``
    (one listing; an object store's ETag lets :func:`checksum_problem` check a part's MD5 without
    another request)."""
    try:
        if isinstance(folder, ObjectPath):
            entries = folder.fs.ls(folder.key, detail=True)
            return {
                e["name"].rsplit("/", 1)[-1]: (int(e.get("size") or 0), e.get("ETag"))
                for e in entries
                if e.get("type") == "file" and fnmatch.fnmatchcase(e["name"].rsplit("/", 1)[-1], "part-*.parquet")
            }
        return {p.name: (p.stat().st_size, None) for p in folder.glob("part-*.parquet")} if folder.is_dir() else {}
    except OSError:
        return {}


#: Keys every map manifest has: a ``manifest.json`` without them is not dcmap's.
MANIFEST_KEYS = ("fingerprint", "schema_version", "options", "status")


def is_map_manifest(doc: object) -> bool:
    """``doc`` (parsed JSON) is a dcmap map manifest: an object with :data:`MANIFEST_KEYS`."""
    return isinstance(doc, dict) and all(k in doc for k in MANIFEST_KEYS)


def read_manifest(out: Location) -> dict | None:
    """The map manifest of ``out`` (None when there is none). A ``manifest.json`` that is not
    JSON, not an object, or not a dcmap manifest is an :class:`OutputError` (one line, exit 2)
    saying so: ``map --overwrite`` replaces it only when every other file there is dcmap's
    (:func:`pipeline.datasets.derived.overwrite_plan`)."""
    p = out / "manifest.json"
    try:
        if not p.exists():
            return None
        doc = json.loads(p.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise OutputError(
            f"unreadable manifest ({' '.join(str(exc).split())[:120]}); if this is a dcmap output, map it again "
            "with --overwrite",
            str(p),
        ) from None
    except OSError as exc:
        raise storage_error(exc, p, "read") from None
    if not is_map_manifest(doc):
        what = "a JSON object" if not isinstance(doc, dict) else f"a dcmap manifest (keys {', '.join(MANIFEST_KEYS)})"
        raise OutputError(f"not a dcmap manifest: expected {what}; choose another --out", str(p))
    return cast(dict, doc)


def walk_files(root: Location) -> list[Location]:
    """Every file under ``root``, recursively (object store: one listing), sorted."""
    if isinstance(root, ObjectPath):
        try:
            keys = root.fs.find(root.key)
        except FileNotFoundError:
            return []
        return sorted(ObjectPath(f"{root.scheme}://{k}") for k in keys)
    found: list[Location] = []
    for d, _, names in os.walk(root):
        found += [Path(d) / n for n in names]
    return sorted(found)


@contextmanager
def open_input(path: Location) -> Iterator[BinaryIO | str]:
    """Something pyarrow and polars read: the path string (local) or an open fsspec file."""
    if isinstance(path, ObjectPath):
        with path.fs.open(path.key, "rb") as fh:
            yield fh
    else:
        yield str(path)


def read_columns(path: Location, columns: list[str] | None) -> pa.Table:
    """Only ``columns`` (None: all) of one Parquet part. On an object store only their column
    chunks are fetched (ranged GETs, no read-ahead), not the whole object."""
    if isinstance(path, ObjectPath):
        with path.fs.open(path.key, "rb", cache_type="none") as fh:
            return pq.read_table(fh, columns=columns)
    return pq.read_table(str(path), columns=columns)


def collect_columns(
    paths: list[Location], columns: list[str] | None = None, where: pl.Expr | None = None
) -> pl.DataFrame:
    """A polars frame of ``columns`` (None: all) of the parts ``paths``, concatenated in order,
    each part filtered by the polars expression ``where`` as soon as it is read: memory holds the
    result and one part, never the whole dataset (:func:`read_columns`: on an object store only
    those column chunks are fetched)."""
    import polars as pl

    frames = []
    for p in paths:
        f = pl.from_arrow(read_columns(p, columns))
        assert isinstance(f, pl.DataFrame)
        frames.append(f.filter(where) if where is not None else f)
    return pl.concat(frames) if frames else pl.DataFrame()


def read_schema(path: Location) -> pa.Schema:
    """The Arrow schema (with its metadata) of one Parquet part, from its footer."""
    with open_input(path) as src:
        return pq.read_schema(src)


#: Bytes fetched from the end of an object to read a Parquet footer in one request.
FOOTER_SAMPLE = 1 << 16


def read_parquet_metadata(path: Location, size: int | None = None) -> pq.FileMetaData:
    """The Parquet footer of ``path``. On an object store: one ranged GET of the last
    :data:`FOOTER_SAMPLE` bytes (a second one if the footer is larger), never the whole part."""
    if not isinstance(path, ObjectPath):
        return pq.read_metadata(str(path))
    fs = path.fs
    if size is None:
        size = fs.info(path.key)["size"]
    tail = fs.cat_file(path.key, start=max(0, size - FOOTER_SAMPLE), end=size)
    if len(tail) < 8 or tail[-4:] != b"PAR1":
        raise ValueError("not a Parquet file (no footer magic)")
    need = int.from_bytes(tail[-8:-4], "little") + 8
    if need > len(tail):
        if need > size:
            raise ValueError("truncated Parquet footer")
        tail = fs.cat_file(path.key, start=size - need, end=size)
    return pq.read_metadata(pa.BufferReader(tail[-need:]))


def read_parquet(path: Location, columns: list[str] | None = None) -> pa.Table:
    """A whole part as a table (object store: one GET)."""
    if isinstance(path, ObjectPath):
        return pq.read_table(pa.BufferReader(path.read_bytes()), columns=columns)
    return pq.read_table(str(path), columns=columns)


def scan_parts(paths: list[Location]) -> pl.LazyFrame:
    """A Polars LazyFrame over Parquet parts (local paths or object-store keys of one store)."""
    import polars as pl

    if paths and isinstance(paths[0], ObjectPath):
        import pyarrow.dataset as pads

        keys = [p.key for p in cast("list[ObjectPath]", paths)]  # parts of one store: all like the first
        return pl.scan_pyarrow_dataset(pads.dataset(keys, format="parquet", filesystem=paths[0].fs))
    return pl.scan_parquet([str(p) for p in paths])


def part_problem(
    path: Location, rows: int | None, fingerprint: str | None = None, size: int | None = None
) -> str | None:
    """Why the part at ``path`` is not a complete part of ``rows`` rows (None: it is).

    Checks: a regular file, readable Parquet footer, the row count (unless ``rows`` is None: a
    ``dcc`` part has as many rows as segments) and, when given, the ``dcmap.fingerprint`` of its
    schema metadata. Shared by resume (:mod:`pipeline.jobs.protocol`)
    and :mod:`pipeline.datasets.verify`. ``size`` (bytes, from a listing) saves an object
    store one request per part."""
    if isinstance(path, ObjectPath) and size is None:
        info = path.info()
        if info is None:
            return "missing"
        if info.get("type") != "file":
            return "not a regular file"
        size = info.get("size")
    else:
        if not path.exists():
            return "missing"
        if not path.is_file():
            return "not a regular file"
    try:
        md = read_parquet_metadata(path, size)
    except Exception as exc:
        return f"unreadable Parquet ({type(exc).__name__})"
    if rows is not None and md.num_rows != rows:
        return f"{md.num_rows} rows, expected {rows}"
    if fingerprint is not None:
        meta = md.metadata or {}
        got = meta.get(b"dcmap.fingerprint", b"").decode(errors="replace")
        if got != fingerprint:
            return "written by a run with another fingerprint"
    return None


def load_part(path: Location, rows: int | None, fingerprint: str | None = None) -> tuple[str | None, pa.Table | None]:
    """``(problem, table)``: :func:`part_problem` and, when there is none, the whole part (on an
    object store, one GET serves both)."""
    if not isinstance(path, ObjectPath):
        why = part_problem(path, rows, fingerprint)
        if why is not None:
            return why, None
        try:
            return None, pq.read_table(str(path))
        except Exception as exc:
            return f"unreadable ({type(exc).__name__})", None
    try:
        data = pa.BufferReader(path.read_bytes())
    except FileNotFoundError:
        return "missing", None
    except IsADirectoryError:
        return "not a regular file", None
    try:
        md = pq.read_metadata(data)
        table = pq.read_table(data)
    except Exception as exc:
        return f"unreadable Parquet ({type(exc).__name__})", None
    if rows is not None and md.num_rows != rows:
        return f"{md.num_rows} rows, expected {rows}", None
    if (
        fingerprint is not None
        and (md.metadata or {}).get(b"dcmap.fingerprint", b"").decode(errors="replace") != fingerprint
    ):
        return "written by a run with another fingerprint", None
    return None, table


def part_complete(path: Location, rows: int | None, fingerprint: str | None = None, size: int | None = None) -> bool:
    """A part counts as done when it is readable Parquet with the expected row count (and, when
    ``fingerprint`` is given, written by a run with that fingerprint)."""
    return part_problem(path, rows, fingerprint, size) is None
