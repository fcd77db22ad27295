"""Trajectory files in, ``check/`` Parquet out (``dcmap check``).

A trajectory is a CSV or Parquet file with columns ``t`` [s] and ``q1..qn`` [rad or m];
``qd1..qdn`` [rad/s or m/s] and ``qdd1..qddn`` [rad/s² or m/s²] are optional (all n of a kind, or
none). Other columns are ignored. Rows are samples, in time order.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from pipeline import faults
from pipeline.datasets.storage import Location, part_name, write_atomic, write_json_atomic
from pipeline.datasets.tables import check_table
from pipeline.errors import InputError

if TYPE_CHECKING:
    import polars as pl

    from pipeline.dce.trajectory import TrajectoryCheck

SUFFIXES = (".csv", ".parquet", ".pq")


def read_trajectory(path: str | Path, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
    """(t, q, qd or None, qdd or None) of a trajectory file for an arm of n joints, as float arrays
    (validated further by :func:`pipeline.dce.trajectory.prepare`). Raises :class:`InputError`
    naming the file and the column."""
    import polars as pl

    p = Path(path)
    src = str(p)
    if not p.is_file():
        raise InputError("trajectory file not found", src)
    if p.suffix.lower() not in SUFFIXES:
        raise InputError(f"expected a .csv or .parquet file, got {p.suffix or 'no suffix'!r}", src)
    try:
        df = pl.read_csv(p, infer_schema_length=None) if p.suffix.lower() == ".csv" else pl.read_parquet(p)
    except Exception as exc:  # polars raises several error types for a malformed file
        raise InputError(f"cannot read ({' '.join(str(exc).split())[:200]})", src) from None

    _refuse_duplicates(df.columns, src)

    def block(prefix: str, required: bool) -> np.ndarray | None:
        names = [f"{prefix}{i}" for i in range(1, n + 1)]
        have = [c for c in names if c in df.columns]
        if not have and not required:
            return None
        missing = [c for c in names if c not in df.columns]
        if missing:
            what = f"all of {names[0]}..{names[-1]}" if not required else f"columns {names[0]}..{names[-1]}"
            raise InputError(f"missing column (expected {what} for {n} joints)", src, missing[0])
        return np.column_stack([_floats(df, c, src) for c in names])

    if "t" not in df.columns:
        raise InputError("missing column (expected t [s], q1..qn and optionally qd1..qdn, qdd1..qddn)", src, "t")
    q = block("q", True)
    assert q is not None
    return _floats(df, "t", src), q, block("qd", False), block("qdd", False)


def _refuse_duplicates(columns: list[str], src: str) -> None:
    """A column named twice (Polars reads the second ``q1`` of a CSV header as
    ``q1_duplicated_0``) is refused: which one is meant is not for dcmap to guess."""
    import re

    for c in columns:
        m = re.fullmatch(r"(.+)_duplicated_\d+", c)
        if m and m.group(1) in columns:
            raise InputError("the column appears more than once in the header; keep one", src, m.group(1))


def _floats(df: pl.DataFrame, column: str, src: str) -> np.ndarray:
    import polars as pl

    s = df[column]
    if not s.dtype.is_numeric():
        raise InputError(f"expected numbers, got {s.dtype}", src, column)
    if s.null_count():
        k = int(s.is_null().arg_max() or 0)
        raise InputError(f"sample {k}: expected a number, got an empty cell", src, column)
    return s.cast(pl.Float64).to_numpy()


def check_files(res: TrajectoryCheck, out: Location) -> list[Location]:
    """The Parquet parts and the summary :func:`write_check` writes under ``out``."""
    folder = out / "check"
    return [*(folder / part_name(c.actuators.name, 0) for c in res.sets), folder / "summary.json"]


def write_check(res: TrajectoryCheck, out: Location, metadata: dict[str, str]) -> list[Location]:
    """Write ``check/part-<set>-000000.parquet`` (one per actuator set, atomically) and
    ``check/summary.json`` under ``out``; the caller runs the derived-output protocol around it
    (:func:`pipeline.datasets.derived.rewrite_output`: the old check's files removed, the manifest
    written last). Returns the files."""
    *parts, summary = check_files(res, out)  # check/ exists: the protocol journalled them there
    for i, path in enumerate(parts):
        write_atomic(check_table(res, i, metadata), path)
    faults.at("check.after-parts")
    write_json_atomic(res.summary(), summary)
    return [*parts, summary]
