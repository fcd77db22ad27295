"""The run lock (one writer per output location) and the readers' lock (``map --overwrite``
against the readers).

Local: a kernel ``flock`` on ``out/.lock`` (:func:`run_lock`), dropped by the kernel however the
run dies; readers hold a shared ``flock`` on the output directory (:func:`reads_output`), which
``map --overwrite`` takes exclusively (:func:`overwrite_lock`). Object store: a lock object
created with a conditional PUT and kept alive by a lease (:func:`_object_lock`,
:data:`LOCK_LEASE_S`).
"""

from __future__ import annotations

import errno
import fcntl
import json
import os
import socket
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, cast

from pipeline import faults
from pipeline.datasets.storage.errors import F, _fs_error
from pipeline.datasets.storage.location import Location, default_out, out_location
from pipeline.datasets.storage.objects import ObjectPath, _put
from pipeline.errors import OutputError
from pipeline.model.robot import SIMPLE_NAME

#: Lease of an object-store run lock, s (renewed every third of it while the run lives);
#: environment variable ``DCMAP_LOCK_LEASE_S``.
LOCK_LEASE_S = 60.0


def _read_lock(lock: Location) -> dict:
    try:
        other = json.loads(lock.read_text() or "{}")
        return other if isinstance(other, dict) else {}
    except (OSError, ValueError):
        return {}


class RunLock:
    """A held run lock. :meth:`check` raises :class:`OutputError` if it was lost (an object-store
    lease that another run took over after this one failed to renew it)."""

    def __init__(self, path: Location) -> None:
        self.path, self.lost = path, threading.Event()

    def check(self) -> None:
        if self.lost.is_set():
            raise OutputError(
                "lost the run lock (its lease expired and another run took it over); stop and re-run to resume",
                str(self.path),
            )


@contextmanager
def run_lock(out: Location, name: str = ".lock", holder: str = "map run") -> Iterator[RunLock]:
    """Exclusive lock on an output location for a run's lifetime; yields a :class:`RunLock`.
    ``name``: the lock file in ``out`` (a derived output's writer: ``.stats.lock`` …,
    :func:`pipeline.datasets.derived.writes_output`); ``holder``: what the refusal calls the
    other writer.

    Local: ``out/.lock`` holds a kernel ``flock`` plus the run's pid, host and start time. The
    kernel drops the lock when the process dies, however it dies (SIGKILL included), so a lock
    file left by a dead run is simply taken over; a live run's lock is refused with
    :class:`OutputError`. Object store: :func:`_object_lock`."""
    if isinstance(out, ObjectPath):
        with _object_lock(out / name, holder) as held:
            yield held
        return
    lock = out / name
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
                f"another {holder} (pid {pid} on {host}) is writing here; wait for it or choose another --out",
                str(out),
                name,
            ) from None
        try:  # the file we locked may have been unlinked by a finishing run meanwhile: retry
            same = os.fstat(fd).st_ino == os.stat(lock).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)
    else:
        raise OutputError("cannot take the run lock", str(out), name)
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


def target_of(where: object) -> Location | None:
    """The output location an entry point's ``out`` argument names: a path, a URL, or a robot
    name (``outputs/<name>``, when no such folder exists); None when it names none."""
    if not isinstance(where, (str, Path, ObjectPath)):
        return None
    loc = out_location(where) if isinstance(where, (str, Path)) else where
    if isinstance(loc, Path) and not loc.is_dir() and SIMPLE_NAME.fullmatch(str(where)):
        loc = default_out(str(where))  # query ROBOT
    return loc


def reads_output(func: F) -> F:
    """Decorate a reader (``run_stats``, ``run_query``, ``run_record``, ``run_plot``): while it
    runs it holds a shared ``flock`` on its local ``out`` directory (:func:`overwrite_lock`); a
    ``map --overwrite`` replacing ``out`` makes it refuse with one line instead of failing
    halfway with a missing file."""
    import functools
    import inspect

    sig = inspect.signature(func)

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        loc = target_of(sig.bind_partial(*args, **kwargs).arguments.get("out"))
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


def _pid_alive(pid: Any) -> bool:  # a lock file's JSON value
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


def _create_lock(lock: ObjectPath, body: Callable[[], bytes], holder: str = "map run") -> None:
    """Create the lock object ``lock`` (conditional PUT of ``body()``); a stale one is deleted and
    the create retried once; a live one is an OutputError naming its pid, host and lease."""
    for attempt in range(2):
        try:
            _put(lock, body(), create=True)
            return
        except FileExistsError:
            other = _read_lock(lock)
            if attempt == 0 and _stale(other, time.time()):
                lock.unlink(missing_ok=True)
                continue
            pid, host = other.get("pid", "?"), other.get("host", "?")
            raise OutputError(
                f"another {holder} (pid {pid} on {host}) is writing here (lock lease until "
                f"{time.strftime('%H:%M:%S', time.localtime(float(other.get('expires', 0) or 0)))}); "
                "wait for it or choose another --out",
                str(lock.parent),
                lock.name,
            ) from None
        except OSError as exc:
            raise _fs_error(exc, lock) from None


@contextmanager
def _object_lock(lock: ObjectPath, holder: str = "map run") -> Iterator[RunLock]:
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

    _create_lock(lock, body, holder)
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
