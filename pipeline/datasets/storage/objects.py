"""Object stores: the :class:`ObjectPath` handle, one fsspec client per scheme and store
environment, the one-PUT upload and the download of an object.

Object-store outputs are :class:`ObjectPath`, a small pathlib-like handle (``/``, ``name``,
``exists``, ``glob``, ``read_text`` …) over fsspec, so readers treat them like local
:class:`pathlib.Path` outputs. ``s3://bucket/prefix`` is served by s3fs, ``gs://bucket/prefix`` by
gcsfs, ``abfs://container/prefix`` by adlfs (:data:`SCHEMES`). Credentials and endpoints come from
the backend's usual environment variables (for S3: ``AWS_ACCESS_KEY_ID``,
``AWS_SECRET_ACCESS_KEY``, ``AWS_SESSION_TOKEN``, ``AWS_ENDPOINT_URL``, ``AWS_PROFILE``; for GCS:
``GOOGLE_APPLICATION_CREDENTIALS``; for Azure: ``AZURE_STORAGE_*``).

Object stores have no rename: content is uploaded under its final name in **one PUT**
(:func:`_put`; atomic: a reader sees the old object, no object, or the whole new one; S3 allows
5 GiB per PUT, far above a part). A run killed mid-upload leaves nothing.
"""

from __future__ import annotations

import fnmatch
import os
from collections.abc import Iterator
from pathlib import Path, PurePosixPath
from typing import TYPE_CHECKING, BinaryIO

from pipeline.errors import OutputError

if TYPE_CHECKING:
    from fsspec import AbstractFileSystem

#: URL schemes of object stores -> the fsspec backend package that serves them.
SCHEMES = {"s3": "s3fs", "s3a": "s3fs", "gs": "gcsfs", "gcs": "gcsfs", "abfs": "adlfs", "abfss": "adlfs", "az": "adlfs"}


class ObjectPath:
    """A pathlib-like handle on an object-store key, ``<scheme>://<bucket>/<key>``, over fsspec.

    Object stores have no directories: ``is_dir`` is true when some key starts with the prefix,
    ``mkdir`` does nothing. Listings are never cached (other processes write the same prefix).
    """

    __slots__ = ("key", "scheme")

    def __init__(self, url: str) -> None:
        scheme, _, rest = url.partition("://")
        self.scheme = scheme.lower()
        self.key = "/".join(p for p in rest.split("/") if p)

    @property
    def fs(self) -> AbstractFileSystem:
        return _filesystem(self.scheme)

    def __str__(self) -> str:
        return f"{self.scheme}://{self.key}"

    def __repr__(self) -> str:
        return f"ObjectPath({str(self)!r})"

    def __eq__(self, other: object) -> bool:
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

    def open(self, mode: str = "rb") -> BinaryIO:
        return self.fs.open(self.key, mode)

    def unlink(self, missing_ok: bool = False) -> None:
        try:
            self.fs.rm_file(self.key)
        except FileNotFoundError:
            if not missing_ok:
                raise

    def mkdir(self, parents: bool = False, exist_ok: bool = False) -> None:
        """Nothing to do: object stores have no directories."""


#: The object stores' configuring environment (endpoint, credentials, project): a filesystem is
#: cached per scheme and per these variables, so that a change of them (another endpoint, other
#: credentials in a long-lived process) gets a new client instead of fsspec's cached one.
STORE_ENV_PREFIXES = ("AWS_", "GOOGLE_", "GCS", "AZURE_", "FSSPEC_")


_FILESYSTEMS: dict[tuple, object] = {}


def _filesystem(scheme: str) -> AbstractFileSystem:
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


def _put(p: ObjectPath, data: bytes, create: bool = False) -> None:
    """Upload ``data`` under ``p`` in one PUT (``create``: only if no object has that name)."""
    fs = p.fs
    kw: dict[str, object] = {"mode": "create"} if create else {}
    if p.scheme in ("s3", "s3a"):
        kw["chunksize"] = 1 << 32  # s3fs: a single PUT below 2 * chunksize (S3's PUT limit: 5 GiB)
    fs.pipe_file(p.key, data, **kw)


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
