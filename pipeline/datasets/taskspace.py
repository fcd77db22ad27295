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

from typing import TYPE_CHECKING

import numpy as np
import pyarrow as pa

from pipeline.datasets.schema import BOOL, F64, I32, I64, STR, Column, arrow_schema

if TYPE_CHECKING:
    from pipeline.datasets.manifest import Manifest

#: The quantity that picks the best branch of a (voxel, orientation).
BEST_BY = "acc_lin_max"


def aggregated(n_angular: int, points=(), payload: bool = False) -> list[tuple[str, str]]:
    """(capability column, unit) of the quantities aggregated per voxel: ‖v̇‖_b, ‖ω̇‖_b (with
    angular task rows), ‖𝓕‖_b, α, each point's scale and, with ``[payload_capacity]``, m_max."""
    out = [("acc_lin_max", "m/s^2")]
    if n_angular:
        out.append(("acc_ang_max", "rad/s^2"))
    out += [("force_max", "N"), ("alpha_pct", "%")]
    out += [(f"point_{p.name}_scale", "-") for p in points]
    if payload:
        out += [(f"payload_max_{p.name}", "kg") for p in points]
    return out


def _base_xyz(what: str) -> list[Column]:
    """The x, y, z columns [m] of a position in the base frame."""
    return [Column(a, F64, "m", f"{what}, base frame {a}") for a in "xyz"]


def taskspace_columns(n: int, position_only: bool) -> list[Column]:
    """Columns of ``taskspace/`` (module docstring)."""
    qd = "null for a position-only task" if position_only else "unit quaternion, scalar last"
    cols = [
        Column("pose_id", I64, "-", "target pose index: voxel_id * K + orientation_id"),
        Column("voxel_id", I64, "-", "voxel of the target (grid box: (ix*ny + iy)*nz + iz; poses file: row)"),
        Column("orientation_id", I32, "-", "orientation of the target, 0..K-1"),
        *_base_xyz("target position"),
        *[Column(f"q{a}", F64, "-", f"target orientation quaternion {a} ({qd})") for a in ("x", "y", "z", "w")],
        Column("branch", I32, "-", "IK branch of the target, 0-based (null when not reached)"),
        Column("reached", BOOL, "-", "FK(q) is the target within 1e-6 m and 1e-6 rad, q within the joint limits"),
        Column("pos_err_m", F64, "m", "|p_target - p(q)|"),
        Column("rot_err_rad", F64, "rad", "rotation angle of R_target R(q)^T (null for a position-only task)"),
        *[Column(f"q{i}", F64, "rad", f"joint {i} angle of the solution (or best attempt)") for i in range(1, n + 1)],
        Column("config_id", I64, "-", "key into capability/ and dcc/: pose_id * B + branch (null when not reached)"),
    ]
    return cols


def voxel_columns(n_angular: int, points=(), payload: bool = False) -> list[Column]:
    """Columns of ``voxels/`` (module docstring)."""
    cols = [
        Column("voxel_id", I64, "-", "voxel (as in taskspace/)"),
        Column("actuator_set", STR, "-", "actuator set name (config [[actuator_sets]])"),
        *_base_xyz("voxel centre"),
        Column("n_orientations", I32, "-", "K, the orientations required at the voxel"),
        Column("reachable_orientations", I32, "-", "orientations with at least one IK branch"),
        Column("reachable_fraction", F64, "-", "reachable_orientations / K (unreachable ones count here only)"),
        Column(
            "best_config_id",
            I64,
            "-",
            f"config_id of the voxel's best solution (highest {BEST_BY} over its orientations' best branches)",
        ),
    ]
    for name, unit in aggregated(n_angular, points, payload):
        for stat in ("min", "mean"):
            cols.append(
                Column(
                    f"{name}_{stat}",
                    F64,
                    unit,
                    f"{stat} over the reachable orientations of the best branch's {name} (best = highest {BEST_BY}); "
                    "null where none is reachable or the value is null at one of them",
                )
            )
    return cols


def _nullable(x: np.ndarray) -> pa.Array:
    return pa.array(x, pa.float64(), mask=np.isnan(x))


def taskspace_table(
    *,
    pose_id: np.ndarray,
    voxel_id: np.ndarray,
    orientation_id: np.ndarray,
    position: np.ndarray,
    quat: np.ndarray | None,
    sol,
    config_id: np.ndarray,
    metadata: dict,
) -> pa.Table:
    """``taskspace/`` rows of one chunk: per-target arrays indexed by ``sol.target``
    (:class:`pipeline.dce.ik.Solutions`), ``config_id`` (S,) for the solutions."""
    t = sol.target
    n = sol.q.shape[1]
    reached = sol.branch >= 0
    cols: dict[str, pa.Array] = {
        "pose_id": pa.array(pose_id[t], pa.int64()),
        "voxel_id": pa.array(voxel_id[t], pa.int64()),
        "orientation_id": pa.array(orientation_id[t].astype(np.int32)),
    }
    for i, ax in enumerate("xyz"):
        cols[ax] = pa.array(position[t, i])
    for i, ax in enumerate("xyzw"):
        cols[f"q{ax}"] = pa.nulls(len(t), pa.float64()) if quat is None else pa.array(quat[t, i])
    cols["branch"] = pa.array(sol.branch.astype(np.int32), mask=~reached)
    cols["reached"] = pa.array(reached)
    cols["pos_err_m"] = pa.array(sol.pos_err)
    cols["rot_err_rad"] = pa.nulls(len(t), pa.float64()) if quat is None else pa.array(sol.rot_err)
    for i in range(n):
        cols[f"q{i + 1}"] = pa.array(sol.q[:, i])
    cols["config_id"] = pa.array(config_id, pa.int64(), mask=~reached)
    schema = arrow_schema(taskspace_columns(n, quat is None), metadata)
    return pa.table([cols[f.name] for f in schema], schema=schema)


def column_values(table: pa.Table, name: str) -> np.ndarray:
    """A capability column as float64 (null → NaN)."""
    return np.asarray(table.column(name).to_numpy(zero_copy_only=False), dtype=float)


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
    module docstring)."""
    V = len(voxel_ids)
    key = (sol_voxel - voxel_ids[0]) * K + sol_orientation
    score = values[BEST_BY]
    order = np.lexsort((sol_config, -score, key))  # per key: best score first, then lowest branch
    first = np.ones(len(order), dtype=bool)
    first[1:] = key[order][1:] != key[order][:-1]
    best = order[first]
    has = np.zeros(V * K, dtype=bool)
    has[key[best]] = True
    reach = has.reshape(V, K).sum(axis=1)
    cols: dict[str, pa.Array] = {
        "voxel_id": pa.array(voxel_ids, pa.int64()),
        "actuator_set": pa.array([actuator_set] * V, pa.string()),
        "x": pa.array(positions[:, 0]),
        "y": pa.array(positions[:, 1]),
        "z": pa.array(positions[:, 2]),
        "n_orientations": pa.array(np.full(V, K, dtype=np.int32)),
        "reachable_orientations": pa.array(reach.astype(np.int32)),
        "reachable_fraction": pa.array(reach / K),
    }
    grid_score = np.full(V * K, -np.inf)
    grid_score[key[best]] = score[best]
    grid_cfg = np.full(V * K, -1, dtype=np.int64)
    grid_cfg[key[best]] = sol_config[best]
    arg = np.argmax(grid_score.reshape(V, K), axis=1)
    bc = grid_cfg.reshape(V, K)[np.arange(V), arg]
    cols["best_config_id"] = pa.array(bc, pa.int64(), mask=reach == 0)
    for c in columns:
        if c.name in cols:
            continue
        name, stat = c.name.rsplit("_", 1)
        flat = np.full(V * K, np.nan)
        flat[key[best]] = values[name][best]
        g = flat.reshape(V, K)
        ok = has.reshape(V, K)
        cnt = ok.sum(axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            if stat == "min":
                x = np.where(ok, g, np.inf).min(axis=1)
            else:
                x = np.where(ok, g, 0.0).sum(axis=1) / cnt
        x = np.where(cnt > 0, x, np.nan)
        cols[c.name] = _nullable(x)
    schema = arrow_schema(columns, metadata)
    return pa.table([cols[f.name] for f in schema], schema=schema)


def _float_nan(table: pa.Table, where: str) -> list[str]:
    import pyarrow.compute as pc

    out = []
    for f in table.schema:
        if f.type == pa.float64():
            nan = int(pc.sum(pc.is_nan(table.column(f.name))).as_py() or 0)
            if nan:
                out.append(f"{where}: {nan} NaN value(s) in column {f.name} (not-applicable values must be null)")
    return out


def verify_taskspace(loc, man: Manifest, cfg, fp: str | None) -> tuple[list[str], int]:
    """Problems of a task-space map's parts (``verify``; the manifest, lock, fingerprint and
    derived outputs are checked by :func:`pipeline.datasets.verify.verify`): every chunk's
    ``taskspace/`` part and, per actuator set, its ``capability/`` and ``voxels/`` parts exist, are
    readable, of this run (``fp``, None: not checked) and of the documented schema; no unexpected
    part; each voxels part holds exactly its chunk's voxels, each taskspace part exactly its
    chunk's targets; the reached solutions' config ids are unique and are exactly the capability
    rows of every set; no NaN in a float column. Returns (problems, capability rows read)."""
    from pipeline.datasets.schema import capability_columns, schema_problems
    from pipeline.datasets.storage import load_part, part_name

    opts = man.options
    sets = opts.get("actuator_sets") or [s.name for s in cfg.actuator_sets]
    grid, rob = cfg.grid, cfg.robot
    K = grid.n_orientations
    cap_cols = capability_columns(
        rob.n, rob.n_linear, cfg.levels, cfg.points, cfg.payload_capacity is not None, m=rob.n_task
    )
    if opts.get("columns") == "summary":
        cap_cols = [c for c in cap_cols if c.summary]
    schemas = {
        "capability": cap_cols,
        "voxels": voxel_columns(rob.n_angular, cfg.points, cfg.payload_capacity is not None),
        "taskspace": taskspace_columns(rob.n, grid.position_only),
    }
    probs: list[str] = []
    cap_rows = 0
    expected: dict[str, set[str]] = {ds: set() for ds in (*schemas, "dcc")}

    def part(ds: str, name: str, rows: int | None) -> pa.Table | None:
        why, table = load_part(loc / ds / name, rows, fp)
        if why is not None:
            probs.append(f"{loc / ds / name}: {why}")
            return None
        assert table is not None
        probs.extend(schema_problems(table.schema, schemas[ds], str(loc / ds / name)))
        probs.extend(_float_nan(table, str(loc / ds / name)))
        return table

    for k, a, b in grid.voxel_chunks(opts.get("chunk") or cfg.chunk):
        tname = f"part-{k:06d}.parquet"
        expected["taskspace"].add(tname)
        tt = part("taskspace", tname, None)
        ids = None
        if tt is not None:
            pose = np.unique(tt.column("pose_id").to_numpy())
            if not np.array_equal(pose, np.arange(a * K, b * K)):
                probs.append(f"{loc / 'taskspace' / tname}: targets are not exactly poses {a * K}..{b * K - 1}")
            cid = tt.column("config_id").drop_null().to_numpy()
            if np.unique(cid).size != cid.size:
                probs.append(f"{loc / 'taskspace' / tname}: duplicate config_id")
            ids = np.sort(cid)
        for s in sets:
            name = part_name(s, k)
            for ds in ("capability", "voxels", "dcc"):
                expected[ds].add(name)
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
    for ds, names in expected.items():
        for p in sorted((loc / ds).glob("part-*.parquet")):
            if p.name not in names:
                probs.append(f"{p}: part file not in the run's plan")
    return probs, cap_rows
