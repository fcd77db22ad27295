"""Domain exceptions, in one place.

Every error this package raises on purpose is a :class:`DcmapError` (one root, as qpsolvers'
``exceptions.py``: no abstraction leakage of NumPy's ``IndexError`` or a bare ``RuntimeError``).
Every error a user can cause by bad input is an :class:`InputError`: the CLI turns it into one
line on stderr (``error: <file>: <key>: <what was expected>``) and exit code 2, before anything is
written. Degenerate *physics* (a singular Jacobian, gravity beyond the actuators) is never an
exception: it is a flagged row in the results.
"""

from __future__ import annotations


class DcmapError(Exception):
    """Base class of every error this package raises on purpose."""


class InputError(DcmapError, ValueError):
    """Bad user input: a file, key or value that is not what was expected (also a
    :class:`ValueError`, so that code catching the standard error keeps working).

    Args:
        message: what was expected, in plain words.
        source: the file (or CLI option) the bad value came from.
        key: the key inside that file (dotted path), if any.
    """

    exit_code = 2

    def __init__(self, message: str, source: str | None = None, key: str | None = None) -> None:
        self.message = message
        self.source = source
        self.key = key
        super().__init__(self.one_line())

    def one_line(self) -> str:
        parts = [p for p in (self.source, self.key) if p]
        prefix = ": ".join(parts)
        text = f"{prefix}: {self.message}" if prefix else self.message
        return " ".join(text.split())


class RobotSpecError(InputError):
    """A robot spec (TOML/URDF) that cannot describe a non-redundant actuated arm."""


class CatalogError(InputError):
    """An actuator catalogue that is malformed, non-positive, duplicated or non-monotonic."""


class ConfigError(InputError):
    """A run configuration (grid, actuator sets, levels, points) that is malformed."""


class OutputError(InputError):
    """An output directory that cannot be written, is locked, or holds an incompatible run."""


class QueryError(InputError):
    """An SQL query that Polars cannot run on the datasets."""


class WorkerError(DcmapError, RuntimeError):
    """A Dask worker that cannot run a map task: its dcmap compute code differs from the client's."""


class SelectionError(DcmapError):
    """Actuator selection that cannot meet the performance points with the given catalogue."""


class RunFailed(DcmapError):
    """A map run that cannot go on (its Dask workers gone, a task that killed every worker it ran
    on): the manifest says ``failed`` with the reason; exit code 2. Complete parts are kept and
    the same command resumes."""

    exit_code = 2


class PathInfeasible(DcmapError):
    """A path the actuators cannot run at all (``dcmap retime``; a static overload, or no feasible
    speed at some stage): exit code 1. ``stage``, ``joint`` (0-based) and the input time ``t``
    [s] of the first such stage."""

    exit_code = 1

    def __init__(self, message: str, stage: int, joint: int, t: float) -> None:
        self.stage, self.joint, self.t = stage, joint, t
        super().__init__(message)
