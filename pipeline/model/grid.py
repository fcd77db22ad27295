"""Configuration grids, streamed in chunks (memory stays flat in the grid size).

Kinds (``[grid]`` of ``configs/<robot>.toml``; angles in ``unit`` = "deg" or "rad"):

- ``sets``: one value set per joint, all combinations (seed 001 Table 1), joint 1 slowest;
- ``ranges``: per joint ``[start, stop, count]`` (inclusive, like numpy.linspace), all combinations;
- ``random``: ``count`` samples uniform within the joint limits, ``seed`` for reproducibility
  (chunk k draws from ``default_rng([seed, k])``, so a chunk is reproducible on its own);
- ``file``: an explicit list from CSV or Parquet with columns ``q1..qn`` in radians;
- ``task``: target poses in task space, solved by inverse kinematics (:mod:`pipeline.model.taskgrid`).

Configuration ids are the 0-based row numbers of the grid in this order.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pipeline.errors import ConfigError
from pipeline.model.fields import integer

if TYPE_CHECKING:
    import polars as pl

#: Stated range of a ``random`` grid's ``count`` (the map's estimate asks before a large one).
MAX_COUNT = 10**12
#: Largest value count of one joint in a ``ranges`` grid (its values are held in memory).
MAX_PER_JOINT = 10**6


@dataclass(frozen=True)
class Grid:
    """A configuration grid of ``size`` rows over n joints (values in rad)."""

    kind: str
    n: int
    values: tuple[tuple[float, ...], ...] = ()  # sets/ranges: per-joint values, rad
    count: int = 0  # random: samples; file: rows, counted when the config was read (0: not known)
    seed: int = 0
    lower: tuple[float, ...] = ()
    upper: tuple[float, ...] = ()
    path: str = ""

    @property
    def size(self) -> int:
        if self.kind in ("sets", "ranges"):
            return math.prod(len(v) for v in self.values)
        if self.kind == "random" or (self.kind == "file" and self.count):
            return self.count
        return len(self.file_rows())

    def chunk(self, start: int, stop: int, index: int = 0) -> np.ndarray:
        """Rows ``start:stop`` of the grid, (stop − start, n) [rad]."""
        if self.kind in ("sets", "ranges"):
            shape = tuple(len(v) for v in self.values)
            idx = np.unravel_index(np.arange(start, stop), shape)
            return np.stack([np.asarray(v)[i] for v, i in zip(self.values, idx)], axis=1)
        if self.kind == "random":
            rng = np.random.default_rng([self.seed, index])
            lo, hi = np.asarray(self.lower), np.asarray(self.upper)
            return lo + (hi - lo) * rng.random((stop - start, self.n))
        return self.file_rows()[start:stop]

    def chunks(self, chunk: int) -> Iterator[tuple[int, int, int]]:
        """(index, start, stop) of each chunk of at most ``chunk`` rows."""
        for k, s in enumerate(range(0, self.size, chunk)):
            yield k, s, min(s + chunk, self.size)

    def file_rows(self) -> np.ndarray:
        """Every row of a ``file`` grid, (size, n) [rad] (read from ``path`` on each call: the client
        reads it once per run, and the rows travel with the tasks, :func:`pipeline.jobs.maps.run_map`)."""
        return _read_q_file(Path(self.path), self.n)


def read_table_file(path: Path, what: str, key: str) -> pl.DataFrame:
    """The Polars frame of a CSV or (``.parquet``) Parquet file that a config names at ``key``;
    ConfigError ("{what} file not found", "cannot read {what} file") otherwise."""
    import polars as pl

    src = str(path)
    if not path.is_file():
        raise ConfigError(f"{what} file not found", src, key)
    try:
        return pl.read_parquet(path) if path.suffix == ".parquet" else pl.read_csv(path)
    except Exception as exc:  # polars raises many kinds
        raise ConfigError(f"cannot read {what} file ({type(exc).__name__})", src, key) from None


def _read_q_file(path: Path, n: int) -> np.ndarray:
    src = str(path)
    df = read_table_file(path, "grid", "grid.path")
    cols = [f"q{i}" for i in range(1, n + 1)]
    missing = [c for c in cols if c not in df.columns]
    if missing:
        raise ConfigError(
            f"grid file needs columns {', '.join(cols)} (rad); missing {', '.join(missing)}", src, "grid.path"
        )
    try:
        q = df.select(cols).to_numpy().astype(float)
    except Exception:
        raise ConfigError("grid columns must be numbers (rad)", src, "grid.path") from None
    if not np.all(np.isfinite(q)):
        raise ConfigError("grid values must be finite numbers (rad)", src, "grid.path")
    return q


def _numbers(v: Any, src: str, key: str) -> list[float]:
    if not isinstance(v, list) or not v or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
        raise ConfigError("expected a non-empty list of numbers", src, key)
    out = [float(x) for x in v]
    if not all(math.isfinite(x) for x in out):
        raise ConfigError("values must be finite", src, key)
    return out


#: The keys of each joint-space grid kind (``task``: :mod:`pipeline.model.taskgrid`).
GRID_KEYS = {
    "sets": ("kind", "unit", "values"),
    "ranges": ("kind", "unit", "ranges"),
    "random": ("kind", "count", "seed"),
    "file": ("kind", "path"),
}


@dataclass(frozen=True)
class _GridTable:
    """What a grid kind's parser reads: the table, the joint count and limits [rad], the config
    file (``src``) and its folder (``base``, for a relative grid file)."""

    t: dict
    n: int
    lower: np.ndarray
    upper: np.ndarray
    src: str
    base: Path

    @property
    def scale(self) -> float:
        """rad per unit of the table's ``unit`` (deg or rad)."""
        unit = self.t.get("unit", "rad")
        if unit not in ("deg", "rad"):
            raise ConfigError(f"expected unit = 'deg' or 'rad', got {unit!r}", self.src, "grid.unit")
        return math.pi / 180.0 if unit == "deg" else 1.0


def _sets_grid(g: _GridTable) -> Grid:
    vals, scale = g.t.get("values"), g.scale
    if not isinstance(vals, list) or len(vals) != g.n:
        raise ConfigError(
            f"expected {g.n} value sets (one per joint), got {len(vals) if isinstance(vals, list) else vals!r}",
            g.src,
            "grid.values",
        )
    values = tuple(tuple(x * scale for x in _numbers(v, g.src, f"grid.values[{i}]")) for i, v in enumerate(vals))
    return Grid("sets", g.n, values)


def _ranges_grid(g: _GridTable) -> Grid:
    rs, scale = g.t.get("ranges"), g.scale
    if not isinstance(rs, list) or len(rs) != g.n:
        raise ConfigError(f"expected {g.n} ranges [start, stop, count]", g.src, "grid.ranges")
    per_joint: list[tuple[float, ...]] = []
    for i, r in enumerate(rs):
        r = _numbers(r, g.src, f"grid.ranges[{i}]")
        if len(r) != 3 or r[2] < 1 or r[2] != int(r[2]) or r[2] > MAX_PER_JOINT:
            raise ConfigError(
                f"expected [start, stop, count] with an integer count from 1 to {MAX_PER_JOINT}",
                g.src,
                f"grid.ranges[{i}]",
            )
        per_joint.append(tuple(np.linspace(r[0] * scale, r[1] * scale, int(r[2])).tolist()))
    return Grid("ranges", g.n, tuple(per_joint))


def _random_grid(g: _GridTable) -> Grid:
    count = integer(g.t, "count", g.src, "grid", default=0, low=1, high=MAX_COUNT)  # required: 0 is refused
    seed = integer(g.t, "seed", g.src, "grid", default=0, low=0)
    if not (np.all(np.isfinite(g.lower)) and np.all(np.isfinite(g.upper))):
        raise ConfigError("a random grid needs finite joint limits in the URDF", g.src, "grid.kind")
    return Grid("random", g.n, count=count, seed=seed, lower=tuple(g.lower), upper=tuple(g.upper))


def _file_grid(g: _GridTable) -> Grid:
    p = g.t.get("path")
    if not isinstance(p, str):
        raise ConfigError("expected a path to a CSV or Parquet file", g.src, "grid.path")
    path = (g.base / p).resolve()
    return Grid("file", g.n, path=str(path), count=len(_read_q_file(path, g.n)))  # validated now


_GRID_KINDS = {"sets": _sets_grid, "ranges": _ranges_grid, "random": _random_grid, "file": _file_grid}


def grid_from_table(t: Any, n: int, lower: np.ndarray, upper: np.ndarray, src: str, base: Path) -> Grid:
    """Parse and validate a ``[grid]`` table for an n-joint robot (kinds: :data:`GRID_KEYS`)."""
    if not isinstance(t, dict):
        raise ConfigError("missing [grid] table", src, "grid")
    kind = t.get("kind")
    if not isinstance(kind, str) or kind not in GRID_KEYS:
        raise ConfigError(f"expected kind = one of {', '.join(GRID_KEYS)}, task, got {kind!r}", src, "grid.kind")
    for k in t:
        if k not in GRID_KEYS[kind]:
            raise ConfigError(
                f"unknown key for a {kind} grid; expected {', '.join(sorted(GRID_KEYS[kind]))}",
                src,
                f"grid.{k}",
            )
    return _GRID_KINDS[kind](_GridTable(t, n, lower, upper, src, base))
