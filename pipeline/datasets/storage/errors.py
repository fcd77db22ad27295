"""Failures of the storage as one-line :class:`~pipeline.errors.OutputError` (exit 2).

Failures of the storage (read-only, full, EFBIG, a path taken by a directory or a file, a
missing bucket, denied credentials) are :class:`~pipeline.errors.OutputError` (one line, exit
code 2) with the advice that fits their cause (:func:`storage_error`); the entry points are
decorated with :func:`storage_errors` so that none reaches the user as a traceback.
"""

from __future__ import annotations

import errno
from collections.abc import Callable
from typing import Any, TypeVar, cast

from pipeline.errors import OutputError


def _fs_error(exc: OSError, path: object) -> OutputError:
    what = exc.strerror or " ".join(str(exc).split())[:200] or type(exc).__name__
    if isinstance(exc, (IsADirectoryError, NotADirectoryError, FileExistsError)) or exc.errno in (
        errno.EISDIR,
        errno.ENOTDIR,
        errno.EEXIST,
    ):
        what = f"{what}: a directory or file is in the way"
    return OutputError(f"cannot write ({what}); fix the output location and re-run to resume", str(path))


def storage_error(exc: BaseException, path: object, doing: str = "write") -> OutputError:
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
    def wrapper(*args: Any, **kwargs: Any) -> Any:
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
