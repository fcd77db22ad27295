"""Task-space grids: target poses of the operational frame, in the robot's base frame.

``[grid] kind = "task"`` (``configs/<robot>_task.toml``); lengths in m, quaternions unit
``[qx, qy, qz, qw]`` (scalar last)::

    [grid]
    kind = "task"
    box = { x = [0.2, 0.6], y = [-0.3, 0.3], z = [0.0, 0.5], step = 0.05 }   # m, voxel centres
    # or: poses = "targets.csv"   (columns x, y, z [m]; optionally qx, qy, qz, qw per row)
    orientations = "any"          # K orientations covering SO(3) (super-Fibonacci spiral)
    orientation_count = 24        # K, with "any"
    # or: orientations = [[0, 1, 0, 0], [1, 0, 0, 0]]             (a list of unit quaternions)
    # or: orientations = { axis = [0, 0, -1], spin_samples = 12 } (tool z along the axis, the
    #     spin about it sampled every 360°/12 = 30°; an axis alone is not an orientation)
    seeds = 16                    # IK seeds per target (and per continuum sample), random
    seed = 0                      # their random seed
    continuum_joints = [7]        # redundant tasks only: joints held on a grid (1-based; default: the last n − m)
    continuum_samples = 8         # values per held joint, midpoints of equal bins of its limits
    ik = "auto"                   # "auto": a closed form for 6-joint Pieper arms (PUMA 560) and UR
                                  #   arms (axes 2-4 parallel, 5 and 6 meeting), else numeric;
                                  #   "numeric": damped least squares for every arm

**Voxels.** A box's voxel centres are ``lo + i·step`` (i = 0, 1, … while ≤ hi + 1e-9 m) per
axis; ``voxel_id = (ix·ny + iy)·nz + iz`` (x slowest). A ``poses`` file's rows are its voxels
(``voxel_id`` = row, 0-based). Each voxel has K orientations (``orientation_id`` 0…K−1); a pose
file with quaternion columns has one per row (K = 1); the target pose index is
``voxel_id·K + orientation_id``.

**"any".** The K rotations of the super-Fibonacci spiral (M. Alexa, "Super-Fibonacci Spirals:
Fast, Low-Discrepancy Sampling of SO(3)", CVPR 2022): deterministic and uniform in the Haar
measure for every K, with no clustering at the poles.

**Position-only tasks** (``[robot] task`` without angular rows, e.g. ``["x", "y", "z"]``): only
positions count (K = 1, no ``orientations`` key, quaternion columns of a poses file ignored).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.errors import ConfigError
from pipeline.model.grid import Grid, read_table_file

#: Keys of a task grid table.
TASK_KEYS = {
    "kind",
    "box",
    "poses",
    "orientations",
    "orientation_count",
    "seeds",
    "seed",
    "continuum_joints",
    "continuum_samples",
    "ik",
}
#: Largest number of voxels of a box (ids are int64; the plan is lazy, but a bound catches typos).
MAX_VOXELS = 10**9
#: Stated ranges of a box (m): every coordinate within ±MAX_COORD, the step in [MIN_STEP, MAX_COORD]
#: (a box of ±1e308 is one line, never an overflow in the voxel count).
MAX_COORD = 1e3
MIN_STEP = 1e-6
#: Largest number of continuum samples (product over the held joints).
MAX_CONTINUUM = 4096


@dataclass(frozen=True)
class TaskGrid(Grid):
    """A task-space grid: voxels × orientations. ``kind`` = "task"; ``size`` counts target poses.

    Box: ``origin`` (3,) m, ``step`` m, ``shape`` (nx, ny, nz). File: ``path`` (see the module
    docstring). ``quats`` (K, 4) unit quaternions [qx, qy, qz, qw], empty for position-only tasks
    or for a file with one quaternion per row (``per_row``)."""

    origin: tuple[float, ...] = ()
    step: float = 0.0
    shape: tuple[int, ...] = ()
    quats: tuple[tuple[float, ...], ...] = ()
    per_row: bool = False
    position_only: bool = False
    seeds: int = 16
    ik_seed: int = 0
    continuum_joints: tuple[int, ...] = ()  # 0-based
    continuum_samples: int = 8
    ik: str = "auto"
    file_voxels: int = 0  # rows of the poses file, counted when the config was read

    @property
    def n_orientations(self) -> int:
        return 1 if self.per_row or self.position_only else len(self.quats)

    @property
    def n_voxels(self) -> int:
        if self.path:
            return self.file_voxels or len(self.targets()[0])
        return math.prod(self.shape)

    @property
    def size(self) -> int:
        return self.n_voxels * self.n_orientations

    def targets(self) -> tuple[np.ndarray, np.ndarray | None]:
        """Every row of a poses file: positions (N, 3) [m] and, with ``per_row``, unit quaternions
        (N, 4) [qx, qy, qz, qw] (else None), read and validated once. The client calls it; each
        task carries its voxels' rows (:class:`pipeline.jobs.taskspace.Chunk`), so that workers
        never open the file (they may not share the client's file system)."""
        return _read_pose_file(Path(self.path), self.per_row)

    def voxel_positions(self, start: int, stop: int, rows: np.ndarray | None = None) -> np.ndarray:
        """Centres of voxels ``start:stop``, (k, 3) [m]. A poses file's are its rows ``rows``
        (k, 3), the task's (read from the file, :meth:`targets`, only when not given)."""
        if self.path:
            return self.targets()[0][start:stop] if rows is None else rows
        idx = np.unravel_index(np.arange(start, stop), self.shape)
        return np.asarray(self.origin)[None, :] + self.step * np.stack(idx, axis=1).astype(float)

    def poses(
        self, start: int, stop: int, rows: np.ndarray | None = None, row_quats: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
        """Targets of voxels ``start:stop``: (voxel_id (P,), orientation_id (P,), position (P, 3) m,
        quaternion (P, 4) [qx, qy, qz, qw] or None for position-only tasks), P = k·K, voxel-major.
        ``rows``, ``row_quats``: a poses file's rows ``start:stop`` (:meth:`voxel_positions`)."""
        K = self.n_orientations
        vox = np.repeat(np.arange(start, stop), K)
        ori = np.tile(np.arange(K), stop - start)
        pos = np.repeat(self.voxel_positions(start, stop, rows), K, axis=0)
        if self.position_only:
            return vox, ori, pos, None
        if self.per_row:
            quat = row_quats
            if quat is None:
                every = self.targets()[1]
                assert every is not None
                quat = every[start:stop]
            return vox, ori, pos, quat
        return vox, ori, pos, np.tile(np.asarray(self.quats), (stop - start, 1))

    def voxel_chunks(self, poses_per_task: int) -> Iterator[tuple[int, int, int]]:
        """(index, first voxel, stop voxel) of each task: whole voxels, about ``poses_per_task``
        target poses each (at least one voxel)."""
        per = max(1, poses_per_task // self.n_orientations)
        nv = self.n_voxels
        for k, s in enumerate(range(0, nv, per)):
            yield k, s, min(s + per, nv)

    def continuum_values(self, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
        """(C, d) values [rad or m] of the held joints: every combination of ``continuum_samples``
        midpoints of equal bins of each held joint's limits (C = 1, d = 0 when none are held)."""
        d = len(self.continuum_joints)
        if d == 0:
            return np.zeros((1, 0))
        s = self.continuum_samples
        axes = [lower[j] + (np.arange(s) + 0.5) * (upper[j] - lower[j]) / s for j in self.continuum_joints]
        mesh = np.meshgrid(*axes, indexing="ij")
        return np.stack([m.ravel() for m in mesh], axis=1)


def super_fibonacci(k: int) -> np.ndarray:
    """K unit quaternions [qx, qy, qz, qw] spread uniformly over SO(3) (Alexa 2022, module docstring)."""
    phi, psi = math.sqrt(2.0), 1.533751168755204288118041
    s = np.arange(k) + 0.5
    r, big_r = np.sqrt(s / k), np.sqrt(1.0 - s / k)
    a, b = 2 * np.pi * s / phi, 2 * np.pi * s / psi
    q = np.stack([r * np.sin(a), r * np.cos(a), big_r * np.sin(b), big_r * np.cos(b)], axis=1)
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (N, 3, 3) of unit quaternions (N, 4) [qx, qy, qz, qw]."""
    x, y, z, w = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    R = np.empty((len(q), 3, 3))
    R[:, 0, 0] = 1 - 2 * (y * y + z * z)
    R[:, 0, 1] = 2 * (x * y - z * w)
    R[:, 0, 2] = 2 * (x * z + y * w)
    R[:, 1, 0] = 2 * (x * y + z * w)
    R[:, 1, 1] = 1 - 2 * (x * x + z * z)
    R[:, 1, 2] = 2 * (y * z - x * w)
    R[:, 2, 0] = 2 * (x * z - y * w)
    R[:, 2, 1] = 2 * (y * z + x * w)
    R[:, 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def matrix_to_quat(R: np.ndarray) -> np.ndarray:
    """Unit quaternions (N, 4) [qx, qy, qz, qw], qw ≥ 0, of rotation matrices (N, 3, 3)."""
    tr = np.trace(R, axis1=1, axis2=2)
    cand = np.stack([R[:, 0, 0], R[:, 1, 1], R[:, 2, 2], tr], axis=1)
    k = np.argmax(cand, axis=1)
    q = np.empty((len(R), 4))
    for i in range(4):
        m = k == i
        if not m.any():
            continue
        Rm = R[m]
        if i == 3:
            w = 0.5 * np.sqrt(1 + tr[m])
            q[m] = np.stack(
                [
                    (Rm[:, 2, 1] - Rm[:, 1, 2]) / (4 * w),
                    (Rm[:, 0, 2] - Rm[:, 2, 0]) / (4 * w),
                    (Rm[:, 1, 0] - Rm[:, 0, 1]) / (4 * w),
                    w,
                ],
                axis=1,
            )
        else:
            a, b, c = i, (i + 1) % 3, (i + 2) % 3
            v = np.empty((m.sum(), 4))
            s = 0.5 * np.sqrt(np.maximum(1 + Rm[:, a, a] - Rm[:, b, b] - Rm[:, c, c], 0.0))
            v[:, a] = s
            v[:, b] = (Rm[:, b, a] + Rm[:, a, b]) / (4 * s)
            v[:, c] = (Rm[:, c, a] + Rm[:, a, c]) / (4 * s)
            v[:, 3] = (Rm[:, c, b] - Rm[:, b, c]) / (4 * s)
            q[m] = v
    q *= np.where(q[:, 3:4] < 0, -1.0, 1.0)
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def axis_spin(axis: np.ndarray, samples: int) -> np.ndarray:
    """Quaternions (samples, 4) putting the tool z axis along ``axis`` (world), spun about it by
    2π k / samples, k = 0 … samples − 1."""
    a = axis / np.linalg.norm(axis)
    e = np.zeros(3)
    e[int(np.argmin(np.abs(a)))] = 1.0
    u = np.cross(e, a)
    u /= np.linalg.norm(u)
    base = np.column_stack([u, np.cross(a, u), a])  # columns: tool x, y, z in the world
    out = []
    for k in range(samples):
        t = 2 * np.pi * k / samples
        c, s = math.cos(t), math.sin(t)
        spin = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        out.append(base @ spin)
    return matrix_to_quat(np.array(out))


def _read_pose_file(path: Path, with_quat: bool) -> tuple[np.ndarray, np.ndarray | None]:
    """(positions (N, 3) m, quaternions (N, 4) or None) of a poses CSV/Parquet file."""
    src = str(path)
    df = read_table_file(path, "poses", "grid.poses")
    missing = [c for c in ("x", "y", "z") if c not in df.columns]
    if missing or df.height == 0:
        raise ConfigError("expected columns x, y, z (m) and at least one row", src, "grid.poses")
    try:
        pos = df.select(["x", "y", "z"]).to_numpy().astype(float)
        quat = df.select(["qx", "qy", "qz", "qw"]).to_numpy().astype(float) if with_quat else None
    except Exception:
        raise ConfigError("x, y, z (m) and qx, qy, qz, qw must be numbers", src, "grid.poses") from None
    if not np.all(np.isfinite(pos)) or (quat is not None and not np.all(np.isfinite(quat))):
        raise ConfigError("pose values must be finite numbers", src, "grid.poses")
    if quat is not None:
        norm = np.linalg.norm(quat, axis=1)
        bad = np.flatnonzero(np.abs(norm - 1.0) > 1e-6)
        if bad.size:
            raise ConfigError(
                f"row {bad[0]}: quaternion norm {norm[bad[0]]:.6g}, expected 1 (±1e-6)", src, "grid.poses"
            )
        quat = quat / norm[:, None]
    return pos, quat


def _int(t: dict, key: str, default: int, lo: int, src: str, hi: int | None = None) -> int:
    v = t.get(key, default)
    if not isinstance(v, int) or isinstance(v, bool) or v < lo or (hi is not None and v > hi):
        rng = f"from {lo} to {hi}" if hi is not None else f">= {lo}"
        raise ConfigError(f"expected an integer {rng}, got {v!r}", src, f"grid.{key}")
    return v


def _box(b: Any, src: str) -> tuple[tuple[float, ...], float, tuple[int, ...]]:
    key = "grid.box"
    if not isinstance(b, dict) or set(b) != {"x", "y", "z", "step"}:
        raise ConfigError("expected { x = [lo, hi], y = [lo, hi], z = [lo, hi], step = STEP } (m)", src, key)
    step = b["step"]
    if isinstance(step, bool) or not isinstance(step, (int, float)) or not (MIN_STEP <= step <= MAX_COORD):
        raise ConfigError(f"expected a step from {MIN_STEP:g} to {MAX_COORD:g} (m), got {step!r}", src, f"{key}.step")
    origin, shape = [], []
    for ax in "xyz":
        r = b[ax]
        ok = (
            isinstance(r, list)
            and len(r) == 2
            and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in r)
        )
        if not ok or not all(abs(v) <= MAX_COORD for v in r) or r[1] < r[0]:
            raise ConfigError(
                f"expected [lo, hi] (m) with lo <= hi, within ±{MAX_COORD:g} m, got {r!r}", src, f"{key}.{ax}"
            )
        origin.append(float(r[0]))
        shape.append(int(math.floor((r[1] - r[0]) / step + 1e-9)) + 1)
    if math.prod(shape) > MAX_VOXELS:
        raise ConfigError(f"{math.prod(shape)} voxels; at most {MAX_VOXELS}: use a larger step", src, key)
    return tuple(origin), float(step), tuple(shape)


def _orientations(t: dict, src: str) -> tuple[tuple[float, ...], ...]:
    key = "grid.orientations"
    o = t.get("orientations", "any")
    if "orientation_count" in t and o != "any":
        raise ConfigError('orientation_count goes with orientations = "any"', src, "grid.orientation_count")
    if o == "any":
        k = _int(t, "orientation_count", 24, 1, src, 10**5)
        return tuple(map(tuple, super_fibonacci(k).tolist()))
    if isinstance(o, list):
        q = np.asarray(o, dtype=object)
        if (
            not o
            or q.ndim != 2
            or q.shape[1] != 4
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in q.ravel())
        ):
            raise ConfigError("expected a non-empty list of quaternions [qx, qy, qz, qw]", src, key)
        qf = q.astype(float)
        norm = np.linalg.norm(qf, axis=1)
        if not np.all(np.isfinite(qf)) or np.any(np.abs(norm - 1.0) > 1e-6):
            raise ConfigError("quaternions must be unit (norm 1 ± 1e-6) [qx, qy, qz, qw]", src, key)
        return tuple(map(tuple, (qf / norm[:, None]).tolist()))
    if isinstance(o, dict):
        if set(o) != {"axis", "spin_samples"}:
            raise ConfigError(
                "expected { axis = [x, y, z], spin_samples = K } (an axis alone is not an orientation)", src, key
            )
        a = o["axis"]
        if not (
            isinstance(a, list)
            and len(a) == 3
            and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in a)
        ):
            raise ConfigError("expected axis = [x, y, z] (world frame, nonzero)", src, f"{key}.axis")
        av = np.asarray(a, dtype=float)
        if not np.all(np.isfinite(av)) or np.linalg.norm(av) < 1e-12:
            raise ConfigError("expected axis = [x, y, z] (world frame, nonzero)", src, f"{key}.axis")
        k = _int(o, "spin_samples", 0, 1, src, 3600)
        return tuple(map(tuple, axis_spin(av, k).tolist()))
    raise ConfigError('expected "any", a list of quaternions, or { axis = [...], spin_samples = K }', src, key)


def _continuum_joints(cj: Any, n: int, src: str) -> tuple[int, ...]:
    """``grid.continuum_joints`` (1-based joint numbers) as 0-based indices; () when not given."""
    if cj is None:
        return ()
    if not isinstance(cj, list) or not all(isinstance(j, int) and not isinstance(j, bool) and 1 <= j <= n for j in cj):
        raise ConfigError(f"expected a list of joint numbers from 1 to {n}", src, "grid.continuum_joints")
    if len(set(cj)) != len(cj):
        raise ConfigError("joint numbers must be distinct", src, "grid.continuum_joints")
    return tuple(j - 1 for j in cj)


def _poses_grid(t: dict, n: int, src: str, base: Path, common: dict) -> TaskGrid:
    """A task grid of the target poses of a file (``grid.poses``), with the ``common`` settings."""
    import polars as pl

    p = t["poses"]
    if not isinstance(p, str):
        raise ConfigError("expected a path to a CSV or Parquet file", src, "grid.poses")
    path = (base / p).resolve()
    rows = len(_read_pose_file(path, False)[0])
    cols = set(pl.read_parquet_schema(path) if path.suffix == ".parquet" else pl.read_csv(path, n_rows=1).columns)
    per_row = {"qx", "qy", "qz", "qw"} <= cols
    if per_row:
        _read_pose_file(path, True)
        if "orientations" in t:
            raise ConfigError(
                "the poses file has quaternions (qx, qy, qz, qw): no orientations key", src, "grid.orientations"
            )
    quats = () if per_row else _orientations(t, src)
    return TaskGrid("task", n, path=str(path), quats=quats, per_row=per_row, file_voxels=rows, **common)


def task_grid_from_table(t: dict, n: int, src: str, base: Path) -> TaskGrid:
    """Parse and validate a ``[grid] kind = "task"`` table (module docstring). The orientation and
    continuum settings depend on the robot's task rows: :func:`for_task` completes them."""
    for k in t:
        if k not in TASK_KEYS:
            raise ConfigError(f"unknown key for a task grid; expected {', '.join(sorted(TASK_KEYS))}", src, f"grid.{k}")
    if ("box" in t) == ("poses" in t):
        raise ConfigError('a task grid needs exactly one of box = {...} or poses = "FILE"', src, "grid")
    seeds = _int(t, "seeds", 16, 1, src, 4096)
    seed = _int(t, "seed", 0, 0, src)
    samples = _int(t, "continuum_samples", 8, 1, src, MAX_CONTINUUM)
    joints = _continuum_joints(t.get("continuum_joints"), n, src)
    ik = t.get("ik", "auto")
    if ik not in ("auto", "numeric"):
        raise ConfigError(f'expected ik = "auto" or "numeric", got {ik!r}', src, "grid.ik")
    common = dict(seeds=seeds, ik_seed=seed, continuum_joints=joints, continuum_samples=samples, ik=ik)
    if "poses" in t:
        return _poses_grid(t, n, src, base, common)
    origin, step, shape = _box(t["box"], src)
    return TaskGrid("task", n, origin=origin, step=step, shape=shape, quats=_orientations(t, src), **common)


def for_task(grid: TaskGrid, raw_grid: dict, task_rows: tuple[int, ...], src: str) -> TaskGrid:
    """Complete a task grid for the robot's task rows: position-only tasks (no angular rows) drop
    the orientations; tasks with fewer rows than joints hold ``continuum_joints`` (default the
    last n − m) on a grid of ``continuum_samples`` values each."""
    from dataclasses import replace

    m, n = len(task_rows), grid.n
    pos_only = not any(r >= 3 for r in task_rows)
    if pos_only and "orientations" in raw_grid:
        raise ConfigError(
            "a position-only task ([robot] task without wx, wy, wz): no orientations", src, "grid.orientations"
        )
    d = n - m
    joints = grid.continuum_joints
    if d == 0 and joints:
        raise ConfigError("the task has as many rows as joints: no continuum to sample", src, "grid.continuum_joints")
    if d > 0:
        if not joints:
            joints = tuple(range(n - d, n))
        if len(joints) != d:
            raise ConfigError(f"expected {d} joints (n − m = {n} − {m})", src, "grid.continuum_joints")
        if grid.continuum_samples**d > MAX_CONTINUUM:
            raise ConfigError(
                f"{grid.continuum_samples}^{d} continuum samples; at most {MAX_CONTINUUM}",
                src,
                "grid.continuum_samples",
            )
    return replace(grid, position_only=pos_only, continuum_joints=joints)
