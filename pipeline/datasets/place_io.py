"""The files of ``dcmap place``: the task file it reads and the ``place/`` dataset it writes.

**Task file** (CSV or Parquet), one row per task pose in the world frame: ``x, y, z`` [m] and,
for tasks with angular rows, the unit quaternion ``qx, qy, qz, qw`` (scalar last; ignored for
position-only tasks). Optional requirements, per row, either

- the keys of a performance point as ``[[points]]`` spells them, ``acc_lin`` [m/s²], ``acc_ang``
  [rad/s²], ``force`` [N], ``moment`` [N·m], ``vel_lin`` [m/s], ``vel_ang`` [rad/s], with
  ``payload`` [kg] (carried while meeting it); a row whose point values are all 0 but has a
  payload is a payload-only row (margin m_max / m_req); an empty cell is 0;
- or a ``point`` column naming a point of the config (with its payload; a ``payload`` cell, when
  given, replaces it).

A row without any requirement is reach only. Bad input: one line naming the file, the column and
what was expected (exit 2), before anything is computed.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from pipeline.datasets.schema import arrow_schema, place_columns
from pipeline.datasets.storage import Location, write_atomic
from pipeline.dce.place import Placement, TaskPoses
from pipeline.errors import InputError
from pipeline.model.levels import POINT_FIELDS, PerformancePoint
from pipeline.model.taskgrid import quat_to_matrix

if TYPE_CHECKING:
    import polars as pl
    import pyarrow as pa

QUAT = ("qx", "qy", "qz", "qw")


def _column(df: pl.DataFrame, name: str, src: str, default: float | None = None) -> np.ndarray:
    import polars as pl

    if name not in df.columns:
        if default is None:
            raise InputError("expected this column (m, or a unit quaternion component)", src, name)
        return np.full(df.height, default)
    s = df[name]
    if not s.dtype.is_numeric():
        raise InputError(f"expected numbers, got {s.dtype}", src, name)
    v = s.cast(pl.Float64).to_numpy()
    if default is not None:
        v = np.where(np.isnan(v), default, v)
    bad = np.flatnonzero(~np.isfinite(v) | ((v < 0) if default is not None else False))
    if bad.size:
        what = "a finite number >= 0" if default is not None else "a finite number"
        raise InputError(f"row {bad[0]}: expected {what}, got {v[bad[0]]!r}", src, name)
    return v


def _rotations(df: pl.DataFrame, src: str) -> np.ndarray:
    q = np.stack([_column(df, c, src) for c in QUAT], axis=1)
    norm = np.linalg.norm(q, axis=1)
    bad = np.flatnonzero(np.abs(norm - 1.0) > 1e-6)
    if bad.size:
        raise InputError(f"row {bad[0]}: quaternion norm {norm[bad[0]]:.6g}, expected 1 (±1e-6)", src, "qx")
    return quat_to_matrix(q / norm[:, None])


def _named_points(df: pl.DataFrame, src: str, config_points: tuple[PerformancePoint, ...],
                  payload: np.ndarray | None) -> list[PerformancePoint | None]:  # fmt: skip
    from dataclasses import replace

    by_name = {p.name: p for p in config_points}
    out: list[PerformancePoint | None] = []
    for i, name in enumerate(df["point"].cast(str).to_list()):
        if name is None or name == "":
            out.append(None)
            continue
        if name not in by_name:
            known = ", ".join(by_name) or "none"
            raise InputError(f"row {i}: no point {name!r} in the config (its points: {known})", src, "point")
        p = by_name[name]
        out.append(p if payload is None or np.isnan(payload[i]) else replace(p, payload=float(payload[i])))
    return out


def _row_points(df: pl.DataFrame, src: str, config_points: tuple[PerformancePoint, ...]) -> tuple[
        list[PerformancePoint | None], np.ndarray]:  # fmt: skip
    """Per row its point (None: no point) and its payload-only requirement [kg] (0: none)."""
    keys = [k for k in POINT_FIELDS if k in df.columns]
    has_payload = "payload" in df.columns
    payload = _column(df, "payload", src, 0.0) if has_payload else np.zeros(df.height)
    if "point" in df.columns:
        if keys:
            raise InputError(f"a point column or point values ({', '.join(keys)}), not both", src, "point")
        raw = df["payload"].cast(float).fill_null(float("nan")).to_numpy() if has_payload else None
        return _named_points(df, src, config_points, raw), np.zeros(df.height)
    vals = np.stack([_column(df, k, src, 0.0) if k in keys else np.zeros(df.height) for k in POINT_FIELDS], axis=1)
    pts: list[PerformancePoint | None] = []
    req = np.zeros(df.height)
    for i in range(df.height):
        if vals[i].any():
            kw = {k: float(v) for k, v in zip(POINT_FIELDS, vals[i])}
            pts.append(PerformancePoint(**kw, payload=float(payload[i]), name=f"row{i}"))
        else:
            pts.append(None)
            req[i] = payload[i]
    return pts, req


def read_task(path: str | Path, position_only: bool, config_points: tuple[PerformancePoint, ...]) -> TaskPoses:
    """The task poses and requirements of a task file (module docstring)."""
    from pipeline.model.grid import read_table_file

    path = Path(path)
    src = str(path)
    df = read_table_file(path, "task", "TASK")
    if df.height == 0:
        raise InputError("expected at least one task pose (columns x, y, z in m)", src, "x")
    pos = np.stack([_column(df, c, src) for c in ("x", "y", "z")], axis=1)
    R = None if position_only else _rotations(df, src)
    pts, req = _row_points(df, src, config_points)
    distinct: dict[tuple, int] = {}
    index = np.full(df.height, -1, dtype=np.int64)
    for i, p in enumerate(pts):
        if p is not None:
            key = (tuple(p.values.tolist()), p.payload)
            index[i] = distinct.setdefault(key, len(distinct))
    chosen: dict[int, PerformancePoint] = {}
    for i, p in enumerate(pts):
        if p is not None:
            chosen.setdefault(int(index[i]), p)
    return TaskPoses(pos, R, index, tuple(chosen[k] for k in range(len(chosen))), req)


def place_table(res: Placement, metadata: dict[str, str]) -> pa.Table:
    """The ``place/`` table of a search (one row per candidate; columns :func:`place_columns`)."""
    import pyarrow as pa

    b = res.bases
    reach_all = res.reached >= 1
    values = {
        "Placement.candidate": np.arange(len(b), dtype=np.int64),
        "Placement.bases:x": b[:, 0],
        "Placement.bases:y": b[:, 1],
        "Placement.bases:z": b[:, 2],
        "Placement.bases:yaw": b[:, 3],
        "Placement.reached": res.reached,
        "Placement.margin": pa.array(res.margin, mask=~reach_all),
        "Placement.limiting_pose": pa.array(res.limiting_pose, mask=res.limiting_pose < 0),
        "Placement.limiting_actuator": pa.array(
            res.limiting_actuator.astype(np.int32), mask=res.limiting_actuator <= 0
        ),  # fmt: skip
        "Placement.verified": res.verified,
    }
    cols = place_columns()
    schema = arrow_schema(cols, metadata)
    arrays = [v.cast(c.type) if isinstance(v := values[c.source], pa.Array) else pa.array(v, type=c.type) for c in cols]
    return pa.Table.from_arrays(arrays, schema=schema)


def write_place(res: Placement, out: Location, metadata: dict[str, str]) -> list[Location]:
    """Write ``out/place/part-000000.parquet`` atomically; the caller runs the derived-output
    protocol around it (:func:`pipeline.datasets.derived.rewrite_output`). Returns the files."""
    path = out / "place" / "part-000000.parquet"  # place/ exists: the protocol journalled it there
    write_atomic(place_table(res, metadata), path)
    return [path]
