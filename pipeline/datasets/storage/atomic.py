"""Output locations and their I/O: atomic Parquet and JSON writes, the manifest, the run lock.

``--out`` is a local path (or ``file://`` URL) or an object-store URL handled by fsspec:
``s3://bucket/prefix`` (s3fs), ``gs://bucket/prefix`` (gcsfs), ``abfs://container/prefix``
(adlfs). Any other ``scheme://`` is refused (:func:`out_location`). Local outputs are
:class:`pathlib.Path`; object-store outputs are :class:`ObjectPath`, a small pathlib-like handle
(``/``, ``name``, ``exists``, ``glob``, ``read_text`` …), so readers treat both alike.
Credentials and endpoints come from the backend's usual environment variables (for S3:
``AWS_ACCESS_KEY_ID``, ``AWS_SECRET_ACCESS_KEY``, ``AWS_SESSION_TOKEN``, ``AWS_ENDPOINT_URL``,
``AWS_PROFILE``; for GCS: ``GOOGLE_APPLICATION_CREDENTIALS``; for Azure: ``AZURE_STORAGE_*``).

Layout of an output location::

    manifest.json                       # fingerprint, versions, git commit, grid, timings, status
    capability/part-<set>-<chunk>.parquet
    dcc/part-<set>-<chunk>.parquet
    .lock                               # while a run is going on (owner, pid, host, lease)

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

Failures of the storage (read-only, full, EFBIG, a path taken by a directory or a file, a
missing bucket, denied credentials) are :class:`~pipeline.errors.OutputError` (one line, exit
code 2); no partial part is ever left behind.
"""

from __future__ import annotations

import errno
import fcntl
import fnmatch
import json
import os
import re
import socket
import tempfile
import threading
import time
import uuid
import zlib
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path, PurePosixPath
from typing import BinaryIO, TypeVar, cast

import pyarrow as pa
import pyarrow.parquet as pq

from pipeline import faults, jsonio
from pipeline.errors import OutputError
from pipeline.model.robot import SIMPLE_NAME, read_toml, robot_name

DATASETS = ("capability", "dcc")

#: Where runs go unless ``--out`` says otherwise: ``outputs/<robot name>``.
OUTPUTS = Path("outputs")

#: URL schemes of object stores -> the fsspec backend package that serves them.
SCHEMES = {"s3": "s3fs", "s3a": "s3fs", "gs": "gcsfs", "gcs": "gcsfs", "abfs": "adlfs", "abfss": "adlfs", "az": "adlfs"}

#: Lease of an object-store run lock, s (renewed every third of it while the run lives);
#: environment variable ``DCMAP_LOCK_LEASE_S``.
LOCK_LEASE_S = 60.0

#: A scheme-like prefix ``name:`` (two letters or more: ``C:`` stays a drive letter), with or
#: without ``//``: ``s3:bucket/p`` is refused, never taken for a local folder named ``s3:bucket``.
_URL = re.compile(r"^([A-Za-z][A-Za-z0-9+.-]+):")


class ObjectPath:
    """A pathlib-like handle on an object-store key, ``<scheme>://<bucket>/<key>``, over fsspec.

    Object stores have no directories: ``is_dir`` is true when some key starts with the prefix,
    ``mkdir`` does nothing. Listings are never cached (other processes write the same prefix).
    """

    __slots__ = ("key", "scheme")

    def __init__(self, url: str):
        scheme, _, rest = url.partition("://")
        self.scheme = scheme.lower()
        self.key = "/".join(p for p in rest.split("/") if p)

    @property
    def fs(self):
        return _filesystem(self.scheme)

    def __str__(self) -> str:
        return f"{self.scheme}://{self.key}"

    def __repr__(self) -> str:
        return f"ObjectPath({str(self)!r})"

    def __eq__(self, other) -> bool:
        return isinstance(other, ObjectPath) and str(self) == str(other)

    def __hash__(self) -> int:
        return hash(str(self))

    def __truediv__(self, name: str) -> ObjectPath:
        return ObjectPath(f"{self}/{name}")

    @property
    def name(self) -> str:
        return PurePosixPath(self.key).name

    @property
    def stem(self) -> str:
        return PurePosixPath(self.key).stem

    @property
    def suffix(self) -> str:
        return PurePosixPath(self.key).suffix

    @property
    def parent(self) -> ObjectPath:
        return ObjectPath(f"{self.scheme}://{PurePosixPath(self.key).parent}")

    def with_name(self, name: str) -> ObjectPath:
        return self.parent / name

    def info(self) -> dict | None:
        try:
            return self.fs.info(self.key)
        except FileNotFoundError:
            return None

    def exists(self) -> bool:
        return self.info() is not None

    def is_file(self) -> bool:
        i = self.info()
        return i is not None and i.get("type") == "file"

    def is_dir(self) -> bool:
        i = self.info()
        return i is not None and i.get("type") == "directory"

    def iterdir(self) -> Iterator[ObjectPath]:
        try:
            names = self.fs.ls(self.key, detail=False)
        except FileNotFoundError:
            return iter(())
        return iter(sorted(ObjectPath(f"{self.scheme}://{n}") for n in names if n.rstrip("/") != self.key))

    def glob(self, pattern: str) -> Iterator[ObjectPath]:
        """Children whose name matches ``pattern`` (one level, like :meth:`Path.glob`)."""
        return iter([p for p in self.iterdir() if fnmatch.fnmatchcase(p.name, pattern)])

    def __lt__(self, other: ObjectPath) -> bool:
        return str(self) < str(other)

    def read_bytes(self) -> bytes:
        return self.fs.cat_file(self.key)

    def read_text(self) -> str:
        return self.read_bytes().decode()

    def write_bytes(self, data: bytes) -> None:
        """One PUT (see :func:`write_bytes_atomic`)."""
        _put(self, data)

    def open(self, mode: str = "rb"):
        return self.fs.open(self.key, mode)

    def unlink(self, missing_ok: bool = False) -> None:
        try:
            self.fs.rm_file(self.key)
        except FileNotFoundError:
            if not missing_ok:
                raise

    def mkdir(self, parents: bool = False, exist_ok: bool = False) -> None:
        """Nothing to do: object stores have no directories."""


Location = Path | ObjectPath


#: The object stores' configuring environment (endpoint, credentials, project): a filesystem is
#: cached per scheme and per these variables, so that a change of them (another endpoint, other
#: credentials in a long-lived process) gets a new client instead of fsspec's cached one.
STORE_ENV_PREFIXES = ("AWS_", "GOOGLE_", "GCS", "AZURE_", "FSSPEC_")
_FILESYSTEMS: dict[tuple, object] = {}


def _filesystem(scheme: str):
    """The fsspec filesystem of ``scheme`` (cached per :data:`STORE_ENV_PREFIXES` environment),
    listings cache off."""
    import fsspec

    key = (scheme, tuple(sorted((k, v) for k, v in os.environ.items() if k.startswith(STORE_ENV_PREFIXES))))
    try:
        fs = _FILESYSTEMS.get(key)
        if fs is None:
            fs = _FILESYSTEMS[key] = fsspec.filesystem(scheme, use_listings_cache=False, skip_instance_cache=True)
        return fs
    except ImportError:
        raise OutputError(
            f"{scheme}:// needs the {SCHEMES.get(scheme, 'fsspec backend')} package (pip install "
            f"{SCHEMES.get(scheme, '')})",
            "--out",
        ) from None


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


TEMP_GLOB = ".*.tmp-*"


def _fs_error(exc: OSError, path) -> OutputError:
    what = exc.strerror or " ".join(str(exc).split())[:200] or type(exc).__name__
    if isinstance(exc, (IsADirectoryError, NotADirectoryError, FileExistsError)) or exc.errno in (
        errno.EISDIR,
        errno.ENOTDIR,
        errno.EEXIST,
    ):
        what = f"{what}: a directory or file is in the way"
    return OutputError(f"cannot write ({what}); fix the output location and re-run to resume", str(path))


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


def _put(p: ObjectPath, data: bytes, create: bool = False) -> None:
    """Upload ``data`` under ``p`` in one PUT (``create``: only if no object has that name)."""
    fs = p.fs
    kw: dict[str, object] = {"mode": "create"} if create else {}
    if p.scheme in ("s3", "s3a"):
        kw["chunksize"] = 1 << 32  # s3fs: a single PUT below 2 * chunksize (S3's PUT limit: 5 GiB)
    fs.pipe_file(p.key, data, **kw)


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

    def __init__(self, fh: BinaryIO, md5: bool):
        import hashlib

        self.fh, self.crc = fh, 0
        self.md5 = hashlib.md5(usedforsecurity=False) if md5 else None

    def write(self, data) -> int:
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


def temp_owner_alive(p: Location) -> bool:
    """The process that writes the temporary file ``p`` (``.NAME.tmp-PID``) is alive on this
    host (object stores have no temporary files: False)."""
    if isinstance(p, ObjectPath):
        return False
    return _pid_alive(p.name.rsplit("-", 1)[-1]) if p.name.rsplit("-", 1)[-1].isdigit() else False


def clean_dead_temps(folder: Location, pattern: str = TEMP_GLOB) -> list[Location]:
    """Remove the temporary files (``pattern``) in ``folder`` whose writing process is dead: the
    leftovers of a killed ``stats``, ``plot``, ``record`` or ``select`` (run by the next run of
    that command; a live run's temporary file is left alone). Returns what was removed."""
    if isinstance(folder, ObjectPath) or not folder.is_dir():
        return []
    gone: list[Location] = []
    for p in folder.glob(pattern):
        if p.is_file() and not temp_owner_alive(p):
            _unlink_quiet(p)
            gone.append(p)
    return gone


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


def storage_error(exc: BaseException, path, doing: str = "write") -> OutputError:
    """One line for a failure of the storage, with the advice that fits its cause: endpoint
    unreachable, no or wrong credentials, permission denied, no space left (exit 2)."""
    text = " ".join(str(exc).split())[:200]
    low = f"{type(exc).__name__} {text} {type(exc.__cause__).__name__ if exc.__cause__ else ''}".lower()
    if isinstance(exc, OSError) and exc.errno in (errno.ENOSPC, errno.EDQUOT):
        advice = "no space left on the device; free some space and re-run"
    elif "could not connect" in low or "endpointconnectionerror" in low or "connect timeout" in low:
        advice = "cannot reach the storage endpoint; check AWS_ENDPOINT_URL (or the backend's endpoint) and the network"
    elif "nocredentials" in low or "unable to locate credentials" in low:
        advice = "no credentials; set AWS_ACCESS_KEY_ID and AWS_SECRET_ACCESS_KEY (or AWS_PROFILE)"
    elif any(
        k in low
        for k in (
            "invalidaccesskeyid",
            "signaturedoesnotmatch",
            "invalidtoken",
            "expiredtoken",
            "access key id you provided",
            "signature we calculated",
        )
    ):
        advice = "the storage refused the credentials (wrong or expired key); check AWS_ACCESS_KEY_ID/SECRET"
    elif "://" in str(path) and (isinstance(exc, PermissionError) or "accessdenied" in low or "forbidden" in low):
        advice = (
            "access denied: the credentials are wrong or lack rights on this location; check AWS_ACCESS_KEY_ID, "
            "AWS_SECRET_ACCESS_KEY and the bucket's policy"
        )
    elif isinstance(exc, PermissionError):
        advice = "permission denied; check the file permissions"
    elif isinstance(exc, OSError):
        return _fs_error(exc, path)
    else:
        advice = "storage error; fix the output location and re-run"
    return OutputError(f"cannot {doing} ({advice}: {text or type(exc).__name__})", str(path))


#: Top-level packages whose exceptions are failures of the storage (object-store clients).
STORAGE_PACKAGES = ("botocore", "aiobotocore", "aiohttp", "s3fs", "gcsfs", "adlfs", "azure", "google", "fsspec")


def is_storage_failure(exc: BaseException) -> bool:
    """An exception of an object-store client (:data:`STORAGE_PACKAGES`) or an OSError: a
    failure of the storage, not a bug of dcmap."""
    mod = type(exc).__module__.split(".")[0]
    return isinstance(exc, OSError) or mod in STORAGE_PACKAGES


F = TypeVar("F", bound=Callable)


def storage_errors(func: F) -> F:
    """Decorate an entry point (``run_map``, ``verify``, ``run_query``, ``run_stats``,
    ``run_record``, ``run_plot``): a failure of the storage anywhere below it (a client's error
    or an OSError, also re-raised from a Dask worker) becomes one :func:`storage_error` line
    about its ``out`` argument (exit 2), never a traceback."""
    import functools
    import inspect

    sig = inspect.signature(func)

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        try:
            return func(*args, **kwargs)
        except OutputError:
            raise
        except Exception as exc:
            if not is_storage_failure(exc):
                raise
            where = sig.bind_partial(*args, **kwargs).arguments.get("out") or "--out"
            raise storage_error(exc, where, "use the output location") from None

    return cast(F, wrapper)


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
def open_input(path: Location):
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


def collect_columns(paths: list[Location], columns: list[str] | None = None, where=None):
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


def download(path: ObjectPath, dest: Path) -> Path:
    """A local copy of the object ``path`` at ``dest`` (streamed to disk), for tools that open
    local files only (the Rerun viewer). Raises :class:`OutputError`."""
    try:
        dest.parent.mkdir(parents=True, exist_ok=True)
        path.fs.get_file(path.key, str(dest))
    except OSError as exc:
        what = exc.strerror or " ".join(str(exc).split())[:200] or type(exc).__name__
        raise OutputError(f"cannot copy to {dest} ({what})", str(path)) from None
    return dest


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


def scan_parts(paths: list[Location]):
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
    schema metadata. Shared by resume (:mod:`pipeline.jobs.mapping`)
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


def _read_lock(lock: Location) -> dict:
    try:
        other = json.loads(lock.read_text() or "{}")
        return other if isinstance(other, dict) else {}
    except (OSError, ValueError):
        return {}


class RunLock:
    """A held run lock. :meth:`check` raises :class:`OutputError` if it was lost (an object-store
    lease that another run took over after this one failed to renew it)."""

    def __init__(self, path: Location):
        self.path, self.lost = path, threading.Event()

    def check(self) -> None:
        if self.lost.is_set():
            raise OutputError(
                "lost the run lock (its lease expired and another run took it over); stop and re-run to resume",
                str(self.path),
            )


@contextmanager
def run_lock(out: Location):
    """Exclusive lock on an output location for a run's lifetime; yields a :class:`RunLock`.

    Local: ``out/.lock`` holds a kernel ``flock`` plus the run's pid, host and start time. The
    kernel drops the lock when the process dies, however it dies (SIGKILL included), so a lock
    file left by a dead run is simply taken over; a live run's lock is refused with
    :class:`OutputError`. Object store: :func:`_object_lock`."""
    if isinstance(out, ObjectPath):
        with _object_lock(out / ".lock") as held:
            yield held
        return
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
            raise OutputError(
                f"another map run (pid {pid} on {host}) is writing here; wait for it or choose another --out",
                str(out),
                ".lock",
            ) from None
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
        yield RunLock(lock)
    finally:
        try:
            lock.unlink(missing_ok=True)
        except OSError:
            pass
        os.close(fd)


#: The readers' lock of a local output is a ``flock`` on the output directory itself (it outlives
#: every file in it, and readers create nothing): readers (stats, query, record, plot) hold it
#: shared while they read; ``map --overwrite`` takes it exclusively before it removes anything and
#: holds it for its run. Each side refuses the other with one line.
def _flock(path: Path, mode: int) -> int | None:
    """An fd of the directory ``path`` holding ``flock(mode | LOCK_NB)``, or None if another holds it."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError as exc:
        raise _fs_error(exc, path) from None
    try:
        fcntl.flock(fd, mode | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        return None
    return fd


@contextmanager
def overwrite_lock(out: Location) -> Iterator[None]:
    """Exclusive readers' lock (a ``flock`` on the directory ``out``) for ``map --overwrite``:
    refused with one line while a reader reads ``out``. Object stores: nothing (no lock; see the
    README)."""
    if isinstance(out, ObjectPath) or not out.is_dir():
        yield
        return
    fd = _flock(out, fcntl.LOCK_EX)
    if fd is None:
        raise OutputError(
            "a reader (stats, query, record or plot) is reading this output; wait for it to finish, then re-run "
            "map --overwrite",
            str(out),
        )
    try:
        yield
    finally:
        os.close(fd)


def reads_output(func: F) -> F:
    """Decorate a reader (``run_stats``, ``run_query``, ``run_record``, ``run_plot``): while it
    runs it holds a shared ``flock`` on its local ``out`` directory (:func:`overwrite_lock`); a
    ``map --overwrite`` replacing ``out`` makes it refuse with one line instead of failing
    halfway with a missing file."""
    import functools
    import inspect

    sig = inspect.signature(func)

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        where = sig.bind_partial(*args, **kwargs).arguments.get("out")
        loc = out_location(where) if isinstance(where, (str, Path)) else where
        if isinstance(loc, Path) and not loc.is_dir() and SIMPLE_NAME.fullmatch(str(where)):
            loc = default_out(str(where))  # query ROBOT
        if not isinstance(loc, Path) or not (loc / "manifest.json").is_file():
            return func(*args, **kwargs)
        fd = _flock(loc, fcntl.LOCK_SH)
        if fd is None:
            raise OutputError("a `map --overwrite` is replacing this output; wait for it to finish", str(loc))
        try:
            faults.at("reader.locked")
            return func(*args, **kwargs)
        finally:
            os.close(fd)

    return cast(F, wrapper)


def _pid_alive(pid) -> bool:
    try:
        os.kill(int(pid), 0)
    except (ProcessLookupError, ValueError, TypeError):
        return False
    except PermissionError:
        return True
    return True


def _stale(other: dict, now: float) -> bool:
    """A lock object is stale when its lease has expired, or when it names a dead process on this
    host (a run killed here is taken over at once, without waiting for its lease)."""
    if other.get("host") == socket.gethostname() and not _pid_alive(other.get("pid")):
        return True
    try:
        return float(other.get("expires", 0)) < now
    except (TypeError, ValueError):
        return True


@contextmanager
def _object_lock(lock: ObjectPath):
    """The run lock on an object store: a lock object created with a conditional PUT
    (``If-None-Match: *``, exclusive create) holding an owner token, pid, host and a lease
    (``expires``, Unix time). A thread renews the lease every third of
    ``DCMAP_LOCK_LEASE_S`` (default :data:`LOCK_LEASE_S`) while the run lives; the run deletes
    the object when it ends. A lock whose lease has expired, or that names a dead pid on this
    host, is stale: it is deleted and the conditional create retried once.

    Limits: exclusion between live runs is exact where the store honours conditional creates
    (AWS S3 and S3-compatible servers that implement ``If-None-Match``, GCS; on others fsspec's
    create mode may be check-then-put). Taking over a stale lock (delete, then create) and
    renewing the lease (read, then overwrite) are not atomic: two runs racing to take over the
    same stale lock within a request's latency may both proceed. Leases compare wall clocks
    across hosts: keep them NTP-synchronised (skew ≪ the lease). A run paused longer than its
    lease (suspended host, network partition) can lose the lock; it notices at the next renewal
    and stops (:meth:`RunLock.check`)."""
    lease = float(os.environ.get("DCMAP_LOCK_LEASE_S", LOCK_LEASE_S))
    me = {"owner": uuid.uuid4().hex, "pid": os.getpid(), "host": socket.gethostname(), "started": time.time()}

    def body() -> bytes:
        return json.dumps({**me, "lease_s": lease, "expires": time.time() + lease}).encode()

    for attempt in range(2):
        try:
            _put(lock, body(), create=True)
            break
        except FileExistsError:
            other = _read_lock(lock)
            if attempt == 0 and _stale(other, time.time()):
                lock.unlink(missing_ok=True)
                continue
            pid, host = other.get("pid", "?"), other.get("host", "?")
            raise OutputError(
                f"another map run (pid {pid} on {host}) is writing here (lock lease until "
                f"{time.strftime('%H:%M:%S', time.localtime(float(other.get('expires', 0) or 0)))}); "
                "wait for it or choose another --out",
                str(lock.parent),
                ".lock",
            ) from None
        except OSError as exc:
            raise _fs_error(exc, lock) from None
    held = RunLock(lock)
    stop = threading.Event()

    def renew() -> None:
        while not stop.wait(lease / 3):
            try:
                if _read_lock(lock).get("owner") != me["owner"]:
                    held.lost.set()
                    return
                _put(lock, body())
            except Exception:  # a transient store error: retry at the next renewal
                pass

    thread = threading.Thread(target=renew, name="dcmap-lock-lease", daemon=True)
    thread.start()
    try:
        yield held
    finally:
        stop.set()
        thread.join(timeout=5)
        try:
            if _read_lock(lock).get("owner") == me["owner"]:
                lock.unlink(missing_ok=True)
        except Exception:
            pass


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
