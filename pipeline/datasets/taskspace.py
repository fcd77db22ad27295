"""The task-space datasets ``taskspace/`` and ``voxels/``: columns (with units), tables, voxel aggregates.

``taskspace/part-<chunk>.parquet``: one row per (target pose, IK branch); a target with no branch
has one row (``reached`` false, its best attempt's q and errors, ``branch`` and ``config_id``
null). ``config_id`` = pose index · B + branch (B = max(8, seeds × continuum samples), the most
branches a target can have; pose index = ``voxel_id``·K + ``orientation_id``) keys the solution's rows in
``capability/`` and ``dcc/``, which hold the reached solutions only.

``voxels/part-<set>-<chunk>.parquet``: one row per voxel and actuator set. Aggregates:

1. per (voxel, orientation) the **best branch**: the highest ``acc_lin_max`` (‖v̇‖_b at rest;
   ties: the lowest branch number), since the planner chooses the branch;
2. over the voxel's K orientations: ``reachable_fraction`` = (orientations with a branch) / K, and
   for each aggregated quantity Q (:func:`aggregated`) ``Q_min`` and ``Q_mean`` of the best
   branches over the **reachable orientations only**: an unreachable orientation counts in the
   fraction, not in the min/mean. Null where no orientation is reachable, and where Q is null at
   some reachable orientation's best branch (m_max is null where no payload meets the point: the
   voxel then cannot carry one in every orientation; α is null for m < n).

Where the IK samples a continuum (fewer task rows than joints, :mod:`pipeline.dce.ik`), the best
branch is the best *sample*: a lower bound of the best over the continuum.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING, Any, cast

import numpy as np
import pyarrow as pa

from pipeline.datasets.schema import (
    BEST_BY,
    Column,
    Conditions,
    arrow_schema,
    taskspace_columns,
    voxel_aggregates,
    voxel_columns,
)

if TYPE_CHECKING:
    from pipeline.datasets.manifest import Manifest
    from pipeline.datasets.storage import Location
    from pipeline.dce.ik import Solutions
    from pipeline.model.config import RunConfig
    from pipeline.model.taskgrid import TaskGrid


def aggregated(n_angular: int, points: Sequence[Any] = (), payload: bool = False) -> list[tuple[str, str]]:
    """(capability column, unit) of the quantities aggregated per voxel: ‖v̇‖_b, ‖ω̇‖_b (with
    angular task rows), ‖𝓕‖_b, α, each point's scale and, with ``[payload_capacity]``, m_max
    (:func:`pipeline.datasets.schema.voxel_aggregates`)."""
    return voxel_aggregates(Conditions(0, 0, n_angular, points=tuple(points), payload=payload))


def _nullable(x: np.ndarray) -> pa.Array:
    return pa.array(x, pa.float64(), mask=np.isnan(x))


@dataclass(frozen=True)
class _Targets:
    """What the ``taskspace/`` builders read: the chunk's per-target arrays and its IK solutions."""

    pose_id: np.ndarray
    voxel_id: np.ndarray
    orientation_id: np.ndarray
    position: np.ndarray
    quat: np.ndarray | None
    sol: Solutions
    config_id: np.ndarray
    dropped: np.ndarray | None = None  # (T,) colliding branches dropped per target; None: not checked

    @property
    def t(self) -> np.ndarray:
        return self.sol.target

    @property
    def reached(self) -> np.ndarray:
        return self.sol.branch >= 0

    def oriented(self, x: Callable[[np.ndarray], np.ndarray]) -> pa.Array:
        """x(quat) where the targets have an orientation (quat (T, 4)), null for a position-only task."""
        return pa.nulls(len(self.t), pa.float64()) if self.quat is None else pa.array(x(self.quat))


#: source of :data:`pipeline.datasets.schema.TASKSPACE` -> builder (targets, expansion key) -> column.
TASKSPACE_BUILDERS: dict[str, Callable[[_Targets, Any], pa.Array]] = {
    "pose_id": lambda r, _: pa.array(r.pose_id[r.t], pa.int64()),
    "voxel_id": lambda r, _: pa.array(r.voxel_id[r.t], pa.int64()),
    "orientation_id": lambda r, _: pa.array(r.orientation_id[r.t].astype(np.int32)),
    "position": lambda r, i: pa.array(r.position[r.t, i]),
    "quaternion": lambda r, i: r.oriented(lambda quat: quat[r.t, i]),
    "Solutions.branch": lambda r, _: pa.array(r.sol.branch.astype(np.int32), mask=~r.reached),
    "Solutions.branch:reached": lambda r, _: pa.array(r.reached),
    "Solutions.pos_err": lambda r, _: pa.array(r.sol.pos_err),
    "Solutions.rot_err": lambda r, _: r.oriented(lambda _: r.sol.rot_err),
    "Solutions.q": lambda r, i: pa.array(r.sol.q[:, i]),
    "config_ids": lambda r, _: pa.array(r.config_id, pa.int64(), mask=~r.reached),
    "collision_free_branches:dropped": lambda r, _: (
        pa.nulls(len(r.t), pa.int32()) if r.dropped is None else pa.array(r.dropped[r.t].astype(np.int32))
    ),
}


def taskspace_table(
    *,
    pose_id: np.ndarray,
    voxel_id: np.ndarray,
    orientation_id: np.ndarray,
    position: np.ndarray,
    quat: np.ndarray | None,
    sol: Solutions,
    config_id: np.ndarray,
    metadata: dict,
    dropped: np.ndarray | None = None,
    prismatic: tuple[bool, ...] = (),
) -> pa.Table:
    """``taskspace/`` rows of one chunk: per-target arrays indexed by ``sol.target``
    (:class:`pipeline.dce.ik.Solutions`), ``config_id`` (S,) for the solutions; the columns of
    :data:`pipeline.datasets.schema.TASKSPACE`, each built from its source by :data:`TASKSPACE_BUILDERS`
    (``prismatic``: the arm's prismatic-joint flags, whose ``q{i}`` is in m)."""
    rows = _Targets(pose_id, voxel_id, orientation_id, position, quat, sol, config_id, dropped)
    specs = taskspace_columns(sol.q.shape[1], quat is None, prismatic)
    return pa.table([TASKSPACE_BUILDERS[c.source](rows, c.key) for c in specs], schema=arrow_schema(specs, metadata))


def column_values(table: pa.Table, name: str) -> np.ndarray:
    """A capability column as float64 (null → NaN)."""
    return np.asarray(table.column(name).to_numpy(zero_copy_only=False), dtype=float)


@dataclass(frozen=True)
class _Voxels:
    """What the ``voxels/`` builders read: V consecutive voxels, K orientations each, and the best
    branch of each reached (voxel, orientation): its flat slot voxel·K + orientation and its index
    into the solutions' ``config`` and capability ``values`` (NaN = null)."""

    ids: np.ndarray
    positions: np.ndarray
    K: int
    actuator_set: str
    slot: np.ndarray
    best: np.ndarray
    config: np.ndarray
    values: dict[str, np.ndarray]

    @property
    def V(self) -> int:
        return len(self.ids)

    def grid(self, x: np.ndarray, fill: float) -> np.ndarray:
        """(V, K): x of each (voxel, orientation)'s best branch, ``fill`` where none is reached."""
        flat = np.full(self.V * self.K, fill, dtype=x.dtype)
        flat[self.slot] = x[self.best]
        return flat.reshape(self.V, self.K)

    @cached_property
    def has(self) -> np.ndarray:
        """(V, K): the orientation has a branch."""
        return self.grid(np.ones(len(self.config), dtype=bool), False)

    @cached_property
    def reach(self) -> np.ndarray:
        return self.has.sum(axis=1)

    def best_config(self) -> pa.Array:
        arg = np.argmax(self.grid(self.values[BEST_BY], -np.inf), axis=1)
        bc = self.grid(self.config.astype(np.int64), -1)[np.arange(self.V), arg]
        return pa.array(bc, pa.int64(), mask=self.reach == 0)

    def aggregate(self, name: str, stat: str) -> pa.Array:
        """``stat`` (min or mean) of the best branches' ``name`` over the reachable orientations."""
        g, ok = self.grid(self.values[name], np.nan), self.has
        cnt = ok.sum(axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            if stat == "min":
                x = np.where(ok, g, np.inf).min(axis=1)
            else:
                x = np.where(ok, g, 0.0).sum(axis=1) / cnt
        return _nullable(np.where(cnt > 0, x, np.nan))


#: source of :data:`pipeline.datasets.schema.VOXELS` -> builder (voxels, expansion key) -> column.
VOXEL_BUILDERS: dict[str, Callable[[_Voxels, Any], pa.Array]] = {
    "voxel_ids": lambda v, _: pa.array(v.ids, pa.int64()),
    "actuator_set": lambda v, _: pa.array([v.actuator_set] * v.V, pa.string()),
    "positions": lambda v, i: pa.array(v.positions[:, i]),
    "K": lambda v, _: pa.array(np.full(v.V, v.K, dtype=np.int32)),
    "reach": lambda v, _: pa.array(v.reach.astype(np.int32)),
    "reach / K": lambda v, _: pa.array(v.reach / v.K),
    "best branch config_id": lambda v, _: v.best_config(),
    "best branch aggregate": lambda v, key: v.aggregate(*key),
}


def voxel_table(
    *,
    voxel_ids: np.ndarray,
    positions: np.ndarray,
    K: int,
    sol_voxel: np.ndarray,
    sol_orientation: np.ndarray,
    sol_config: np.ndarray,
    values: dict[str, np.ndarray],
    actuator_set: str,
    columns: list[Column],
    metadata: dict,
) -> pa.Table:
    """``voxels/`` rows of the V voxels ``voxel_ids`` (consecutive) from the S reached solutions
    (their voxel, orientation, config_id and capability ``values`` by column name, NaN = null;
    module docstring); the ``columns`` of :data:`pipeline.datasets.schema.VOXELS`, each built from its
    source by :data:`VOXEL_BUILDERS`."""
    key = (sol_voxel - voxel_ids[0]) * K + sol_orientation
    order = np.lexsort((sol_config, -values[BEST_BY], key))  # per key: best score first, then lowest branch
    first = np.ones(len(order), dtype=bool)
    first[1:] = key[order][1:] != key[order][:-1]
    best = order[first]
    vox = _Voxels(voxel_ids, positions, K, actuator_set, key[best], best, sol_config, values)
    return pa.table([VOXEL_BUILDERS[c.source](vox, c.key) for c in columns], schema=arrow_schema(columns, metadata))


def _float_nan(table: pa.Table, where: str) -> list[str]:
    import pyarrow.compute as pc

    out = []
    for f in table.schema:
        if f.type == pa.float64():
            nan = int(pc.sum(pc.is_nan(table.column(f.name))).as_py() or 0)
            if nan:
                out.append(f"{where}: {nan} NaN value(s) in column {f.name} (not-applicable values must be null)")
    return out


def _bytes_problems(loc: Location, sums: dict | None, rel: str, recorded_only: bool = False) -> list[str]:
    """The part ``rel`` of ``loc`` when its bytes are not those recorded in the manifest's
    ``checksums`` (``sums``; None: a map of a version that recorded none, not checked), or have no
    record (``recorded_only``: such a part is not checked)."""
    from pipeline.datasets.storage import checksum_problem

    if sums is None or (recorded_only and rel not in sums):
        return []
    why = checksum_problem(loc / rel, sums.get(rel))
    return [] if why is None else [f"{loc / rel}: {why}"]


def verify_taskspace(loc: Location, man: Manifest, cfg: RunConfig, fp: str | None) -> tuple[list[str], int]:
    """Problems of a task-space map's parts (``verify``; the manifest, lock, fingerprint and
    derived outputs are checked by :func:`pipeline.datasets.verify.verify`): every chunk's
    ``taskspace/`` part and, per actuator set, its ``capability/`` and ``voxels/`` parts exist, are
    readable, of this run (``fp``, None: not checked), of the bytes recorded in the manifest's
    ``checksums`` (a ``dcc/`` part: when recorded) and of the documented schema; no unexpected
    part; each voxels part holds exactly its chunk's voxels, each taskspace part exactly its
    chunk's targets; the reached solutions' config ids are unique and are exactly the capability
    rows of every set; no NaN in a float column. Returns (problems, capability rows read)."""
    from pipeline.datasets.schema import arm_capability_columns, schema_problems
    from pipeline.datasets.storage import load_part, part_name

    opts = man.options
    sums = man.checksums  # None: a task-space map of a version that recorded none
    sets = opts.get("actuator_sets") or [s.name for s in cfg.actuator_sets]
    grid, rob = cast("TaskGrid", cfg.grid), cfg.robot  # a task-space map's config has a task grid
    K = grid.n_orientations
    payload, summary = cfg.payload_capacity is not None, opts.get("columns") == "summary"
    cap_cols = arm_capability_columns(rob, cfg.levels, cfg.points, payload=payload, summary=summary)
    schemas = {
        "capability": cap_cols,
        "voxels": voxel_columns(rob.n_angular, cfg.points, cfg.payload_capacity is not None),
        "taskspace": taskspace_columns(rob.n, grid.position_only, rob.prismatic),
    }
    probs: list[str] = []
    cap_rows = 0
    expected: dict[str, set[str]] = {ds: set() for ds in (*schemas, "dcc")}

    def part(ds: str, name: str, rows: int | None) -> pa.Table | None:
        why, table = load_part(loc / ds / name, rows, fp)
        if why is not None:
            probs.append(f"{loc / ds / name}: {why}")
            return None
        probs.extend(_bytes_problems(loc, sums, f"{ds}/{name}"))
        assert table is not None
        probs.extend(schema_problems(table.schema, schemas[ds], str(loc / ds / name)))
        probs.extend(_float_nan(table, str(loc / ds / name)))
        return table

    for k, a, b in grid.voxel_chunks(opts.get("chunk") or cfg.chunk):
        tname = f"part-{k:06d}.parquet"
        expected["taskspace"].add(tname)
        tt = part("taskspace", tname, None)
        ids = None if tt is None else _solution_ids(tt, str(loc / "taskspace" / tname), a * K, b * K, probs)
        for s in sets:
            name = part_name(s, k)
            for ds in ("capability", "voxels", "dcc"):
                expected[ds].add(name)
            probs.extend(_bytes_problems(loc, sums, f"dcc/{name}", recorded_only=True))
            ct = part("capability", name, None)
            cap_rows += ct.num_rows if ct is not None else 0
            if (
                ct is not None
                and ids is not None
                and not np.array_equal(np.sort(ct.column("config_id").to_numpy()), ids)
            ):
                probs.append(f"{loc / 'capability' / name}: config ids differ from the reached solutions of taskspace/")
            vt = part("voxels", name, b - a)
            if vt is not None and not np.array_equal(vt.column("voxel_id").to_numpy(), np.arange(a, b)):
                probs.append(f"{loc / 'voxels' / name}: voxel ids are not exactly {a}..{b - 1}")
    return probs + _unplanned_parts(loc, expected), cap_rows


def _solution_ids(tt: pa.Table, where: str, first: int, stop: int, probs: list[str]) -> np.ndarray:
    """The sorted config ids of the reached solutions of a ``taskspace/`` part that must hold the
    target poses ``first..stop-1``; problems (other poses, duplicate ids) go to ``probs``."""
    pose = np.unique(tt.column("pose_id").to_numpy())
    if not np.array_equal(pose, np.arange(first, stop)):
        probs.append(f"{where}: targets are not exactly poses {first}..{stop - 1}")
    cid = tt.column("config_id").drop_null().to_numpy()
    if np.unique(cid).size != cid.size:
        probs.append(f"{where}: duplicate config_id")
    return np.sort(cid)


def _unplanned_parts(loc: Location, expected: dict[str, set[str]]) -> list[str]:
    """The part files of each dataset that the run's plan (``expected``: dataset -> names) has not."""
    out = []
    for ds, names in expected.items():
        found: list[Location] = sorted((loc / ds).glob("part-*.parquet"))
        out += [f"{p}: part file not in the run's plan" for p in found if p.name not in names]
    return out
