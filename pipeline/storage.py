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
"""

from __future__ import annotations

import json
import os
import socket
import time
from contextlib import contextmanager
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from .errors import OutputError

DATASETS = ("capability", "dcc")


def part_name(actuator_set: str, chunk: int) -> str:
    return f"part-{actuator_set}-{chunk:06d}.parquet"


def write_atomic(table: pa.Table, path: Path) -> None:
    """Write ``table`` to ``path`` so that ``path`` either does not exist or is complete."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        with open(tmp, "wb") as fh:
            pq.write_table(table, fh, compression="zstd")
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_json_atomic(obj: dict, path: Path) -> None:
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    tmp.write_text(json.dumps(obj, indent=2, sort_keys=True, default=str) + "\n")
    os.replace(tmp, path)


def read_manifest(out: Path) -> dict | None:
    p = out / "manifest.json"
    if not p.exists():
        return None
    try:
        return json.loads(p.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise OutputError(f"unreadable manifest ({exc}); remove the directory or use --overwrite", str(p)) from None


def part_complete(path: Path, rows: int) -> bool:
    """A part counts as done when it is readable Parquet with the expected row count."""
    if not path.is_file():
        return False
    try:
        return pq.read_metadata(path).num_rows == rows
    except Exception:
        return False


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


@contextmanager
def run_lock(out: Path):
    """Exclusive lock on an output directory. A lock left by a dead process on this host is
    taken over (a crashed run never blocks the next one); a live one is refused."""
    lock = out / ".lock"
    me = {"pid": os.getpid(), "host": socket.gethostname(), "started": time.time()}
    for _ in range(2):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            with os.fdopen(fd, "w") as fh:
                json.dump(me, fh)
            break
        except FileExistsError:
            try:
                other = json.loads(lock.read_text())
            except (OSError, json.JSONDecodeError):
                other = {}
            pid, host = other.get("pid"), other.get("host")
            if host == me["host"] and isinstance(pid, int) and not _pid_alive(pid):
                lock.unlink(missing_ok=True)
                continue
            raise OutputError(f"another map run (pid {pid} on {host}) is writing here; wait for it or choose another --out", str(out), ".lock") from None
    else:
        raise OutputError("cannot take the run lock", str(out), ".lock")
    try:
        yield
    finally:
        lock.unlink(missing_ok=True)


def check_writable(out: Path) -> None:
    """Refuse early (before any work) when ``out`` cannot be created or written."""
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / f".probe-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise OutputError(f"output directory is not writable ({exc.strerror})", str(out), "--out") from None
