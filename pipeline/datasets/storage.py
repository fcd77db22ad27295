"""Output directory I/O: atomic Parquet parts, the manifest, and the run lock.

Layout of ``outputs/<robot>/``::

    manifest.json                       # fingerprint, versions, git commit, grid, timings, status
    capability/part-<set>-<chunk>.parquet
    dcc/part-<set>-<chunk>.parquet
    .lock                               # while a run is going on (pid, host, start time)

A part is written to a hidden temporary name in its own folder, flushed to disk, then renamed
(atomic on POSIX), the ``dcc`` part before the ``capability`` part: a capability part that exists
is complete, and so is its dcc part. Readers (Polars globbing ``part-*.parquet``) never see a
temporary file.

Failures of the file system (read-only, full, EFBIG, a path taken by a directory or a file) are
:class:`~pipeline.errors.OutputError` (one line, exit code 2); the temporary file is removed, so
no partial part is ever left behind. Temporary files of killed runs (``.part-*.tmp-PID``) are
removed by :func:`clean_temp_files` at the start and end of every run (under the lock).
"""

from __future__ import annotations

import errno
import fcntl
import json
import os
import socket
import time
from contextlib import contextmanager
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from pipeline import jsonio
from pipeline.errors import OutputError
from pipeline.model.robot import read_toml

DATASETS = ("capability", "dcc")

#: Where runs go unless ``--out`` says otherwise: ``outputs/<robot name>``.
OUTPUTS = Path("outputs")


def default_out(robot: str) -> Path:
    """``outputs/<name>`` of a built-in robot name or of a spec path (its ``[robot] name``, else
    the file's stem): the directory ``map`` writes by default and the other commands read."""
    p = Path(robot)
    if p.suffix == ".toml" and p.is_file():
        table = read_toml(p).get("robot")
        name = table.get("name", p.stem) if isinstance(table, dict) else p.stem
        return OUTPUTS / str(name)
    return OUTPUTS / robot


def part_name(actuator_set: str, chunk: int) -> str:
    return f"part-{actuator_set}-{chunk:06d}.parquet"


TEMP_GLOB = ".*.tmp-*"


def _fs_error(exc: OSError, path: Path) -> OutputError:
    what = exc.strerror or type(exc).__name__
    if isinstance(exc, (IsADirectoryError, NotADirectoryError, FileExistsError)) or exc.errno in (errno.EISDIR, errno.ENOTDIR, errno.EEXIST):
        what = f"{what}: a directory or file is in the way"
    return OutputError(f"cannot write ({what}); fix the output directory and re-run to resume", str(path))


def _unlink_quiet(p: Path) -> None:
    try:
        p.unlink(missing_ok=True)
    except OSError:
        pass


def _dictionary_columns(table: pa.Table) -> list[str]:
    """Dictionary-encode the string columns only: on float columns it costs time and bytes."""
    return [f.name for f in table.schema if pa.types.is_string(f.type)]


def write_atomic(table: pa.Table, path: Path) -> None:
    """Write ``table`` to ``path`` so that ``path`` either does not exist or is complete.

    Raises :class:`OutputError` (never a bare OSError) when the file system refuses the write."""
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(tmp, "wb") as fh:
            pq.write_table(table, fh, compression="zstd", use_dictionary=_dictionary_columns(table))
            fh.flush()
            os.fsync(fh.fileno())
        if path.is_dir():
            raise IsADirectoryError(errno.EISDIR, "Is a directory", str(path))
        os.replace(tmp, path)
    except OSError as exc:  # pyarrow's IO errors are OSError subclasses too
        _unlink_quiet(tmp)
        raise _fs_error(exc, path) from None
    except BaseException:
        _unlink_quiet(tmp)
        raise


def write_json_atomic(obj: dict, path: Path) -> None:
    """Write ``obj`` as strict JSON (:mod:`pipeline.jsonio`) so that ``path`` is whole or absent."""
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(tmp, "w") as fh:
            fh.write(jsonio.dumps(obj, sort_keys=True) + "\n")
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        _unlink_quiet(tmp)
        raise _fs_error(exc, path) from None
    except BaseException:
        _unlink_quiet(tmp)
        raise


def clean_temp_files(out: Path) -> int:
    """Remove hidden temporary files (``.part-*.tmp-PID``, ``.manifest.json.tmp-PID``) left by
    killed runs or workers. Call only while holding :func:`run_lock`. Returns how many."""
    n = 0
    for folder in (out, *(out / ds for ds in DATASETS)):
        if not folder.is_dir():
            continue
        for p in folder.glob(TEMP_GLOB):
            try:
                if p.is_file():
                    p.unlink()
                    n += 1
            except OSError:
                pass
    return n


def read_manifest(out: Path) -> dict | None:
    p = out / "manifest.json"
    if not p.exists():
        return None
    try:
        return json.loads(p.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise OutputError(f"unreadable manifest ({exc}); remove the directory or use --overwrite", str(p)) from None


def part_problem(path: Path, rows: int | None, fingerprint: str | None = None) -> str | None:
    """Why the part at ``path`` is not a complete part of ``rows`` rows (None: it is).

    Checks: a regular file, readable Parquet footer, the row count (unless ``rows`` is None: a
    ``dcc`` part has as many rows as segments) and, when given, the ``dcmap.fingerprint`` of its
    schema metadata. Shared by resume (:mod:`pipeline.jobs.mapping`)
    and :mod:`pipeline.datasets.verify`."""
    if not path.exists():
        return "missing"
    if not path.is_file():
        return "not a regular file"
    try:
        md = pq.read_metadata(path)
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


def part_complete(path: Path, rows: int | None, fingerprint: str | None = None) -> bool:
    """A part counts as done when it is readable Parquet with the expected row count (and, when
    ``fingerprint`` is given, written by a run with that fingerprint)."""
    return part_problem(path, rows, fingerprint) is None


def _read_lock(lock: Path) -> dict:
    try:
        other = json.loads(lock.read_text() or "{}")
        return other if isinstance(other, dict) else {}
    except (OSError, ValueError):
        return {}


@contextmanager
def run_lock(out: Path):
    """Exclusive lock on an output directory: ``out/.lock`` holds a kernel ``flock`` for the
    run's lifetime plus its pid, host and start time (for the message). The kernel drops the
    lock when the process dies, however it dies (SIGKILL included), so a lock file left by a
    dead run is simply taken over; a live run's lock is refused with :class:`OutputError`."""
    lock = out / ".lock"
    me = {"pid": os.getpid(), "host": socket.gethostname(), "started": time.time()}
    for _ in range(20):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_RDWR, 0o644)
        except OSError as exc:
            raise _fs_error(exc, lock) from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            os.close(fd)
            if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise _fs_error(exc, lock) from None
            other = _read_lock(lock)
            pid, host = other.get("pid", "?"), other.get("host", "?")
            raise OutputError(f"another map run (pid {pid} on {host}) is writing here; wait for it or choose another --out", str(out), ".lock") from None
        try:  # the file we locked may have been unlinked by a finishing run meanwhile: retry
            same = os.fstat(fd).st_ino == os.stat(lock).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)
    else:
        raise OutputError("cannot take the run lock", str(out), ".lock")
    try:
        os.ftruncate(fd, 0)
        os.write(fd, json.dumps(me).encode())
    except OSError as exc:
        os.close(fd)
        raise _fs_error(exc, lock) from None
    try:
        yield
    finally:
        try:
            lock.unlink(missing_ok=True)
        except OSError:
            pass
        os.close(fd)


def check_writable(out: Path) -> None:
    """Refuse early (before any work) when ``out`` cannot be created or written."""
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / f".probe-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise OutputError(f"output directory is not writable ({exc.strerror})", str(out), "--out") from None
