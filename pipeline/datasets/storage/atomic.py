"""Atomic writes (Parquet, JSON, recordings), their checksums, and the cleaning of the temporary
files of killed runs.

**One atomic-write interface** (:func:`write_bytes_atomic`), used by every Parquet and JSON
writer: the name either does not exist or holds the complete content.

- Local: the bytes go to a hidden temporary name in the same folder, then are renamed (atomic on
  POSIX). JSON (manifest, provenance) and recordings are fsynced before the rename; map parts are
  not (``durable=False``), like the Parquet writers of Dask, Spark or Polars: flushing a 10⁶-row
  map's 1.1 GB cost 10 % of the job on this machine (whether part by part or by one ``sync``
  before ``complete``). A killed process never leaves a partial part under its final name; a
  power loss can lose the last parts the kernel had not written yet, which then fail the footer,
  row-count and fingerprint check of resume and ``verify``: re-running ``map`` computes them again
  (a manifest that says ``complete`` does not exempt them). Temporary files of killed runs
  (``.part-*.tmp-PID``) are removed by :func:`clean_temp_files` at the start and end of every run
  (under the lock).
- Object stores have no rename: the content is serialised in memory and uploaded under its
  final name in **one PUT** (atomic: a reader sees the old object, no object, or the whole new
  one; S3 allows 5 GiB per PUT, far above a part). A run killed mid-upload leaves nothing.

Parts are written ``dcc`` before ``capability``: a capability part that exists is complete, and
so is its dcc part. The manifest is written first with status ``running`` and rewritten as
``complete`` only after every part is written.
"""

from __future__ import annotations

import errno
import os
import re
import tempfile
import uuid
import zlib
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import BinaryIO, cast

import pyarrow as pa
import pyarrow.parquet as pq

from pipeline import faults, jsonio
from pipeline.datasets.storage.errors import _fs_error
from pipeline.datasets.storage.location import DATASETS, Location
from pipeline.datasets.storage.lock import _pid_alive
from pipeline.datasets.storage.objects import ObjectPath, _put
from pipeline.errors import OutputError

TEMP_GLOB = ".*.tmp-*"


def _unlink_quiet(p: Path) -> None:
    try:
        p.unlink(missing_ok=True)
    except OSError:
        pass


def _dictionary_columns(table: pa.Table) -> list[str]:
    """Dictionary-encode the string columns only: on float columns it costs time and bytes."""
    return [f.name for f in table.schema if pa.types.is_string(f.type)]


#: Bytes above which :func:`atomic_file` streams a file to an object store from disk (the
#: backend's ``put_file``; on S3 a multipart upload of :data:`UPLOAD_PART` parts, the object
#: appearing only when the upload completes) instead of one in-memory PUT.
STREAM_UPLOAD = 64 << 20


#: Part size of a streamed upload, bytes (S3: at least 5 MiB).
UPLOAD_PART = 32 << 20


@contextmanager
def atomic_file(path: Location, durable: bool = True) -> Iterator[Path]:
    """The one atomic write of every writer (Parquet, JSON, ``.rrd``): a local temporary file that
    becomes ``path`` only when the ``with`` block ends without an exception, so ``path`` is either
    absent (or keeps its old content) or complete.

    - Local: ``.NAME.tmp-PID`` beside ``path`` (:data:`TEMP_GLOB`: :func:`clean_temp_files` removes
      the leftovers of killed runs), fsync (unless ``durable=False``, see the module docstring),
      rename.
    - Object store (no rename): the temporary file is uploaded under the final name in one PUT
      (above :data:`STREAM_UPLOAD` bytes, e.g. a big recording: streamed from disk by a multipart
      upload, which is atomic too: the object appears only when it completes, and memory stays
      bounded by :data:`UPLOAD_PART`).

    Raises :class:`OutputError` (never a bare OSError)."""
    if isinstance(path, ObjectPath):
        fd, name = tempfile.mkstemp(prefix=".dcmap-upload-")
        os.close(fd)
        tmp = Path(name)
        try:
            yield tmp
            try:
                if tmp.stat().st_size > STREAM_UPLOAD:
                    kw: dict[str, object] = {"chunksize": UPLOAD_PART} if path.scheme in ("s3", "s3a") else {}
                    path.fs.put_file(str(tmp), path.key, **kw)
                else:
                    _put(path, tmp.read_bytes())
            except OSError as exc:
                raise _fs_error(exc, path) from None
            except Exception as exc:  # botocore/aiohttp errors that fsspec did not translate
                raise OutputError(
                    f"cannot write ({type(exc).__name__}: {' '.join(str(exc).split())[:200]}); fix the output "
                    "location and re-run to resume",
                    str(path),
                ) from None
        finally:
            _unlink_quiet(tmp)
        return
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        yield tmp
        if durable:
            with open(tmp, "rb+") as fh:
                os.fsync(fh.fileno())
        faults.at("atomic.before-rename")  # the new file whole beside the old one, not yet in place
        if path.is_dir():
            raise IsADirectoryError(errno.EISDIR, "Is a directory", str(path))
        os.replace(tmp, path)
        if durable:
            fsync_dir(path.parent)
    except OSError as exc:  # pyarrow's IO errors are OSError subclasses too
        _unlink_quiet(tmp)
        raise _fs_error(exc, path) from None
    except BaseException:
        _unlink_quiet(tmp)
        raise


class _Checksummed:
    """A binary file wrapper that computes the checksums of what is written through it: CRC-32
    always, MD5 too when ``md5`` (an object store's ETag of a single PUT is the MD5 of the object)."""

    def __init__(self, fh: BinaryIO, md5: bool) -> None:
        import hashlib

        self.fh, self.crc = fh, 0
        self.md5 = hashlib.md5(usedforsecurity=False) if md5 else None

    def write(self, data: bytes) -> int:
        self.crc = zlib.crc32(data, self.crc)
        if self.md5 is not None:
            self.md5.update(data)
        return self.fh.write(data)

    def flush(self) -> None:
        self.fh.flush()

    def tell(self) -> int:
        return self.fh.tell()

    @property
    def closed(self) -> bool:
        return self.fh.closed

    def close(self) -> None:
        """The ``with`` of :func:`write_bytes_atomic` closes the file."""

    def record(self) -> dict[str, str]:
        rec = {"crc32": f"{self.crc:08x}"}
        if self.md5 is not None:
            rec["md5"] = self.md5.hexdigest()
        return rec


def write_bytes_atomic(path: Location, write: Callable[[BinaryIO], object], durable: bool = True) -> dict[str, str]:
    """Write what ``write(fh)`` writes to ``path`` atomically (:func:`atomic_file`); returns the
    checksums of the bytes written (``{"crc32": hex}``, plus ``"md5"`` on an object store),
    computed while writing: no second read."""
    with atomic_file(path, durable) as tmp, open(tmp, "wb") as fh:
        sums = _Checksummed(fh, isinstance(path, ObjectPath))
        write(cast(BinaryIO, sums))
    return sums.record()


def write_atomic(table: pa.Table, path: Location, durable: bool = True) -> dict[str, str]:
    """Write ``table`` as Parquet (:data:`COMPRESSION`) to ``path`` atomically (:func:`write_bytes_atomic`;
    ``durable=False``: no fsync, for map parts); returns the checksums of its bytes."""
    return write_bytes_atomic(
        path,
        lambda fh: pq.write_table(table, fh, compression=COMPRESSION, use_dictionary=_dictionary_columns(table)),
        durable,
    )


def file_crc32(path: Location) -> str:
    """CRC-32 (8 hex digits) of the bytes of ``path`` (an object is downloaded, streamed)."""
    crc = 0
    with path.open("rb") if isinstance(path, ObjectPath) else open(path, "rb") as fh:
        while block := fh.read(1 << 22):
            crc = zlib.crc32(block, crc)
    return f"{crc:08x}"


def checksum_problem(path: Location, want: dict | None, etag: str | None = None) -> str | None:
    """Why the bytes of the part ``path`` are not those recorded when it was written (``want``,
    from the manifest's ``checksums``); None when they are. No record: the part cannot be
    vouched for (written by a run killed before it recorded it). On an object store the MD5 is
    compared with the object's ETag (``etag``, from a listing, else one HEAD request): nothing is
    downloaded; an ETag that is not an MD5 (multipart upload) falls back to the CRC-32."""
    if not isinstance(want, dict) or not want.get("crc32"):
        return "no checksum recorded for it"
    if isinstance(path, ObjectPath) and want.get("md5"):
        if etag is None:
            etag = str((path.info() or {}).get("ETag") or "")
        etag = etag.strip('"')
        if re.fullmatch(r"[0-9a-f]{32}", etag):
            return None if etag == want["md5"] else "bytes differ from those written (checksum mismatch)"
    try:
        got = file_crc32(path)
    except OSError as exc:
        return f"unreadable ({type(exc).__name__})"
    return None if got == want["crc32"] else "bytes differ from those written (checksum mismatch)"


#: Parquet codec of every dataset: Snappy writes a map part in ~0.7 x zstd's time for ~1.1 x its
#: bytes (the DCE's float columns hardly compress), as fast as LZ4, and every Parquet reader has it.
COMPRESSION = "snappy"


def write_json_atomic(obj: dict, path: Location) -> None:
    """Write ``obj`` as strict JSON (:mod:`pipeline.jsonio`) to ``path`` atomically (:func:`write_bytes_atomic`)."""
    data = (jsonio.dumps(obj, sort_keys=True) + "\n").encode()
    write_bytes_atomic(path, lambda fh: fh.write(data))


def clean_temp_files(out: Location) -> int:
    """Remove hidden temporary files (``.part-*.tmp-PID``, ``.manifest.json.tmp-PID``) left by
    killed runs or workers. Call only while holding :func:`run_lock`. Returns how many (object
    stores have none: nothing is uploaded before it is complete)."""
    if isinstance(out, ObjectPath):
        return 0
    n = 0
    for folder in (out, *(out / ds for ds in DATASETS)):
        if not folder.is_dir():
            continue
        for p in folder.glob(TEMP_GLOB):
            if folder == out and temp_owner_alive(p):
                continue  # e.g. a live `record`'s .ROBOT.rrd.tmp-PID: not the map's to remove
            try:
                if p.is_file():
                    p.unlink()
                    n += 1
            except OSError:
                pass
    return n


def temp_pid(p: Location) -> int | None:
    """The process id in the name of the temporary file ``p``: ``.NAME.tmp-PID`` (:func:`atomic_file`)
    or ``.STEM.tmp-PID.SUFFIX`` (``init``'s staged config or URDF); None when it has none."""
    m = re.search(r"\.tmp-(\d+)(?:\.[A-Za-z0-9]+)?$", p.name)
    return int(m.group(1)) if m else None


def temp_owner_alive(p: Location) -> bool:
    """The process that writes the temporary file ``p`` (:func:`temp_pid`) is alive on this
    host (object stores have no temporary files: False)."""
    if isinstance(p, ObjectPath):
        return False
    pid = temp_pid(p)
    return pid is not None and _pid_alive(pid)


def clean_dead_temps(folder: Location, pattern: str = TEMP_GLOB) -> list[Location]:
    """Remove the temporary files (``pattern``) in ``folder`` whose writing process is dead: the
    leftovers of a killed ``stats``, ``plot``, ``record`` or ``select`` (run by the next run of
    that command, or ``init``; a live run's temporary file, and a file without a process id in
    its name (:func:`temp_pid`: not a temporary file of dcmap's), are left alone). Returns what was
    removed."""
    if isinstance(folder, ObjectPath) or not folder.is_dir():
        return []
    gone: list[Location] = []
    for p in folder.glob(pattern):
        if p.is_file() and temp_pid(p) is not None and not temp_owner_alive(p):
            _unlink_quiet(p)
            gone.append(p)
    return gone


def fsync_dir(folder: Location) -> None:
    """fsync a local directory (a rename in it is durable); nothing on an object store."""
    if isinstance(folder, ObjectPath):
        return
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def check_writable(out: Location) -> None:
    """Refuse early (before any work) when ``out`` cannot be created or written."""
    if isinstance(out, ObjectPath):
        probe = out / f".probe-{uuid.uuid4().hex}"
        try:
            _put(probe, b"")
            probe.unlink(missing_ok=True)
        except Exception as exc:
            what = exc.strerror if isinstance(exc, OSError) and exc.strerror else " ".join(str(exc).split())[:200]
            raise OutputError(
                f"output location is not writable ({type(exc).__name__}: {what})", str(out), "--out"
            ) from None
        return
    try:
        out.mkdir(parents=True, exist_ok=True)
        local_probe = out / f".probe-{os.getpid()}"
        local_probe.write_bytes(b"")
        local_probe.unlink()
    except OSError as exc:
        raise OutputError(f"output directory is not writable ({exc.strerror})", str(out), "--out") from None
