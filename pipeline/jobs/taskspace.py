"""The task-space map job: target poses → batched IK → DCE per solution → voxel aggregates.

``map ROBOT`` dispatches here when the config's ``[grid]`` has ``kind = "task"``
(:mod:`pipeline.model.taskgrid`). One task = one chunk of whole voxels (about ``run.chunk``
target poses): the IK of its targets (:mod:`pipeline.dce.ik`, the whole chunk at once, in blocks
of :data:`IK_BLOCK` targets), :func:`pipeline.dce.capability.evaluate_sets` on every reached
solution (every column, set, level, point and payload of the joint map), then atomic Parquet
parts: per actuator set ``capability/`` and ``dcc/`` (rows keyed by ``config_id``) and
``voxels/``, and last ``taskspace/`` (:mod:`pipeline.datasets.taskspace`). Tasks are submitted in
a bounded window, so memory is flat in the number of voxels. A ``poses`` file is read once, by
the client: each task carries its voxels' targets (:class:`Chunk`), so that workers, which may not
share the client's file system, never open it. The job travels with each task, as the joint
map's, so a task lost with its worker is re-run elsewhere. The loop, the Dask runner and the output
protocol (resume, refusal to mix runs, interruption, object-store outputs, the manifest, the lock,
``--overwrite`` and the checksums of the parts) are the joint map's (:mod:`pipeline.jobs.maprun`,
:mod:`pipeline.jobs.runner`, :mod:`pipeline.jobs.protocol`); a chunk is complete when all its
parts carry the run's fingerprint and the bytes recorded for them.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from pipeline import faults
from pipeline.datasets.manifest import GridInfo, Manifest
from pipeline.datasets.schema import arm_capability_columns, arrow_schema, dataset_metadata
from pipeline.datasets.storage import Location, out_location, part_name, part_names, write_atomic
from pipeline.datasets.taskspace import aggregated, column_values, taskspace_table, voxel_columns, voxel_table
from pipeline.dce.collision import collision_free_branches
from pipeline.errors import ConfigError
from pipeline.jobs import maprun
from pipeline.jobs.job import Job, check_code, job_robot
from pipeline.jobs.protocol import finish_manifest, parts_intact
from pipeline.model.config import RunConfig
from pipeline.model.taskgrid import MAX_CONTINUUM, TaskGrid, quat_to_matrix

if TYPE_CHECKING:
    import pyarrow as pa

    from pipeline.datasets.storage import RunLock
    from pipeline.dce.ik import Kinematics, Solutions
    from pipeline.model.robot import Robot

#: Every dataset of a task-space map.
TASK_DATASETS = ("capability", "dcc", "voxels", "taskspace")
#: Pairs of IK problems held at once (targets × problems per target): bounds the pairwise branch test.
IK_BLOCK = 1 << 16
#: Solutions evaluated at once by the DCE.
EVAL_BLOCK = 4096


def taskspace_part(chunk: int) -> str:
    return f"part-{chunk:06d}.parquet"


@dataclass(frozen=True, eq=False)
class Chunk:
    """Voxels [start, stop) of the grid: task ``index``. A poses file's grid: the voxels' rows
    travel with the task, ``positions`` (k, 3) [m] and ``quats`` (k, 4) [qx, qy, qz, qw] (None
    without quaternion columns), read once by the client (:func:`chunks_of`); None for a box."""

    index: int
    start: int
    stop: int
    positions: np.ndarray | None = None
    quats: np.ndarray | None = None


def problems_per_target(grid: TaskGrid, n: int) -> int:
    """B, the most branches a target can have: seeds × continuum samples (numeric IK), and at least
    the closed forms' 8 candidates (:mod:`pipeline.dce.ik_pieper`, :mod:`pipeline.dce.ik_ur`)."""
    return max(8, grid.seeds * max(1, grid.continuum_samples ** len(grid.continuum_joints)))


_KIN: dict[str, Kinematics] = {}


def _kinematics(job: Job, rob: Robot) -> Kinematics:
    from pipeline.dce.ik import Kinematics

    kin = _KIN.get(job.fingerprint)
    if kin is None:
        _KIN.clear()
        kin = _KIN[job.fingerprint] = Kinematics.of(rob)
    return kin


def solve_targets(
    kin: Kinematics, grid: TaskGrid, pos: np.ndarray, R: np.ndarray | None, rng: np.random.Generator
) -> Solutions:
    """The IK of targets pos (P, 3) [m], R (P, 3, 3) (None: position-only) under the grid's
    settings: with a continuum (held joints), its grid and the refinement rule
    (:func:`pipeline.dce.ik_continuum.solve_refined`), else :func:`pipeline.dce.ik.solve`."""
    from pipeline.dce import ik
    from pipeline.dce.ik_continuum import solve_refined

    if grid.continuum_joints:
        return solve_refined(kin, pos, R, seeds=grid.seeds, rng=rng, fixed=grid.continuum_joints,
                             samples=grid.continuum_samples, max_values=MAX_CONTINUUM)  # fmt: skip
    return ik.solve(kin, pos, R, seeds=grid.seeds, rng=rng, analytic=grid.ik == "auto")


def solve_chunk(job: Job, ch: Chunk) -> tuple[dict[str, np.ndarray], Solutions, np.ndarray]:
    """IK of the targets of one chunk: (targets dict, :class:`pipeline.dce.ik.Solutions`, config ids)."""
    from pipeline.dce import ik

    grid = job.grid
    assert isinstance(grid, TaskGrid)
    rob = job_robot(job)
    kin = _kinematics(job, rob)
    vox, ori, pos, quat = grid.poses(ch.start, ch.stop, ch.positions, ch.quats)
    K = grid.n_orientations
    pose_id = vox * K + ori
    R = None if quat is None else quat_to_matrix(quat)
    B = problems_per_target(grid, rob.n)
    rng = np.random.default_rng([grid.ik_seed, ch.index])
    per = max(1, IK_BLOCK // (B * B // 16 + B))
    parts = []
    for s in range(0, len(pos), per):
        b = slice(s, s + per)
        sol = solve_targets(kin, grid, pos[b], None if R is None else R[b], rng)
        parts.append((s, sol))
    sol = ik.Solutions(
        np.concatenate([p.target + s for s, p in parts]),
        np.concatenate([p.branch for _, p in parts]),
        np.concatenate([p.q for _, p in parts]),
        np.concatenate([p.pos_err for _, p in parts]),
        np.concatenate([p.rot_err for _, p in parts]),
    )
    config_id = np.where(sol.branch >= 0, pose_id[sol.target] * B + sol.branch, -1)
    targets = {"pose_id": pose_id, "voxel_id": vox, "orientation_id": ori, "position": pos, "quat": quat}
    return targets, sol, config_id


def _meta(job: Job, dataset: str) -> dict[str, str]:
    return dataset_metadata(job.robot.name, dataset, job.fingerprint)


def run_task_chunk(job: Job, ch: Chunk) -> dict:
    """IK, DCE and every part of one chunk (runs on a Dask worker). Returns counts and the IK, the
    collision check's and the DCE seconds."""
    check_code(job)
    faults.at("map.task-start")
    t0 = time.perf_counter()
    targets, sol, config_id = solve_chunk(job, ch)
    rob = job_robot(job)
    n_targets = len(targets["pose_id"])
    t_ik = time.perf_counter() - t0
    sol, config_id, dropped = collision_free_branches(job.collision, rob.model, sol, config_id, n_targets)
    t_col = time.perf_counter() - t0 - t_ik
    ok = sol.branch >= 0
    caps, dccs, flags = _evaluate(job, rob, sol.q[ok], config_id[ok])
    t_dce = time.perf_counter() - t0 - t_ik - t_col
    sums: dict[str, dict[str, str]] = {}
    for k, aset in enumerate(job.actuator_sets):
        sums |= _write_set_parts(job, rob, ch, aset.name, caps[k], dccs[k], targets["voxel_id"][sol.target[ok]],
                                 targets["orientation_id"][sol.target[ok]], config_id[ok])  # fmt: skip
        caps[k] = dccs[k] = []
    tt = taskspace_table(
        pose_id=targets["pose_id"],
        voxel_id=targets["voxel_id"],
        orientation_id=targets["orientation_id"],
        position=targets["position"],
        quat=targets["quat"],
        sol=sol,
        config_id=config_id,
        metadata=_meta(job, "taskspace"),
        dropped=dropped,
        prismatic=rob.prismatic,
    )
    name = f"taskspace/{taskspace_part(ch.index)}"
    faults.at("map.write-part")
    sums[name] = write_atomic(tt, out_location(job.out) / name, durable=False)
    return {
        "checksums": sums,
        "rows": int(ok.sum()) * len(job.actuator_sets),
        "targets": len(targets["pose_id"]),
        "reached_targets": np.unique(sol.target[ok]).size,
        "solutions": int(ok.sum()),
        "ik_seconds": t_ik,
        "collision_seconds": t_col,
        "dce_seconds": t_dce,
        "colliding_branches": 0 if dropped is None else int(dropped.sum()),
        **flags,
    }


def _evaluate(job: Job, rob: Robot, q: np.ndarray, ids: np.ndarray) -> tuple[list[list], list[list], dict]:
    """``capability`` and ``dcc`` tables of the solutions q (S, n) per actuator set, in blocks of
    :data:`EVAL_BLOCK` (:func:`pipeline.dce.capability.evaluate_sets`), and the flag counts."""
    from pipeline.datasets.tables import capability_table, dcc_table
    from pipeline.dce.capability import evaluate_sets

    sets = list(job.actuator_sets)
    caps: list[list] = [[] for _ in sets]
    dccs: list[list] = [[] for _ in sets]
    flags = {"singular": 0, "gravity_infeasible": 0, "outside_limits": 0}
    for s in range(0, len(q), EVAL_BLOCK):
        b = slice(s, s + EVAL_BLOCK)
        res = evaluate_sets(
            rob, q[b], sets, velocity=job.velocity, levels=job.levels, points=job.points,
            payload_capacity=job.payload_capacity,
        )  # fmt: skip
        within = rob.within_limits(q[b])
        for k, cap in enumerate(res):
            meta = job.metadata["capability"]
            caps[k].append(
                capability_table(cap, ids[b], within, meta, summary=job.summary_columns, payload=cap.payload)
            )
            dccs[k].append(dcc_table(cap, ids[b], job.metadata["dcc"]))
            flags["singular"] += int(cap.dce.singular.sum())
            flags["gravity_infeasible"] += int((~cap.dce.gravity_feasible).sum())
            flags["outside_limits"] += int((~within).sum())
    return caps, dccs, flags


def _write_set_parts(
    job: Job,
    rob: Robot,
    ch: Chunk,
    aset: str,
    caps: list,
    dccs: list,
    sol_voxel: np.ndarray,
    sol_ori: np.ndarray,
    ids: np.ndarray,
) -> dict[str, dict[str, str]]:
    """The ``dcc``, ``capability`` and ``voxels`` parts of one actuator set of chunk ``ch`` (a
    ``dcc`` part only when some target was reached); their checksums by ``dataset/name``."""
    import pyarrow as pa

    grid = job.grid
    assert isinstance(grid, TaskGrid)
    out = out_location(job.out)
    name = part_name(aset, ch.index)
    cap_t = pa.concat_tables(caps) if caps else _empty_capability(job, rob)
    payload = job.payload_capacity is not None
    vals = {c: column_values(cap_t, c) for c, _ in aggregated(rob.n_angular, job.points, payload)}
    vt = voxel_table(
        voxel_ids=np.arange(ch.start, ch.stop),
        positions=grid.voxel_positions(ch.start, ch.stop, ch.positions),
        K=grid.n_orientations,
        sol_voxel=sol_voxel,
        sol_orientation=sol_ori,
        sol_config=ids,
        values=vals,
        actuator_set=aset,
        columns=voxel_columns(rob.n_angular, job.points, payload),
        metadata=_meta(job, "voxels"),
    )
    sums = {}
    faults.at("map.write-part")
    if dccs:
        sums[f"dcc/{name}"] = write_atomic(pa.concat_tables(dccs), out / "dcc" / name, durable=False)
    sums[f"capability/{name}"] = write_atomic(cap_t, out / "capability" / name, durable=False)
    sums[f"voxels/{name}"] = write_atomic(vt, out / "voxels" / name, durable=False)
    return sums


def _empty_capability(job: Job, rob: Robot) -> pa.Table:
    cols = arm_capability_columns(
        rob, job.levels, job.points, payload=job.payload_capacity is not None, summary=job.summary_columns
    )
    return arrow_schema(cols, job.metadata["capability"]).empty_table()


def chunk_parts(ch: Chunk, sets: list[str], checksums: dict) -> list[tuple[str, int | None]]:
    """The parts of chunk ``ch`` as ``(dataset/name, rows or None)``: its ``taskspace/`` part and per
    set its ``capability/`` and ``voxels/`` parts, and its ``dcc/`` part when one was recorded
    (none is written when no target of the chunk was reached)."""
    parts: list[tuple[str, int | None]] = [(f"taskspace/{taskspace_part(ch.index)}", None)]
    for s in sets:
        name = part_name(s, ch.index)
        parts += [(f"capability/{name}", None), (f"voxels/{name}", ch.stop - ch.start)]
        if f"dcc/{name}" in checksums:
            parts.append((f"dcc/{name}", None))
    return parts


def chunk_complete(out: Location, ch: Chunk, sets: list[str], fp: str, checksums: dict) -> bool:
    """Every part of chunk ``ch`` (:func:`chunk_parts`) is stored, readable, of this run (``fp``)
    and has the bytes recorded in ``checksums`` (the manifest's): resume keeps it
    (:func:`pipeline.jobs.protocol.parts_intact`)."""
    return parts_intact(out, chunk_parts(ch, sets, checksums), fp, checksums)


def chunks_of(grid: TaskGrid, chunk: int) -> Iterator[Chunk]:
    """The tasks of ``grid`` in chunks of about ``chunk`` target poses; a poses file is read here,
    once, and each task gets its voxels' rows (workers never open it)."""
    pos, quat = grid.targets() if grid.path else (None, None)
    if pos is not None and len(pos) != grid.n_voxels:
        raise ConfigError(f"has {len(pos)} rows, {grid.n_voxels} when the config was read", grid.path, "grid.poses")
    for k, a, b in grid.voxel_chunks(chunk):
        yield Chunk(k, a, b, None if pos is None else pos[a:b], None if quat is None else quat[a:b])


def run_task_map(cfg: RunConfig, out: str | Location | None, opts: maprun.MapOptions) -> maprun.Summary:
    """Run (or resume) the task-space map of ``cfg`` (module docstring) with ``opts`` (as the joint
    map's, :class:`pipeline.jobs.maprun.MapOptions`; ``chunk`` in target poses per task)."""
    grid = cfg.grid
    assert isinstance(grid, TaskGrid)
    sets, chunk, workers = maprun.map_options(cfg, opts)
    st = maprun.start_map(cfg, out, opts, sets, chunk, workers)
    loc = st.loc
    chunks = list(chunks_of(grid, chunk))
    summary = maprun.Summary(configurations=grid.size)
    with maprun.writing(st, TASK_DATASETS) as w:
        ntasks = len(chunks) * len(sets)
        manifest = _manifest(st, len(chunks), ntasks)
        old_sums = w.old_checksums
        done = {c.index for c in chunks if chunk_complete(loc, c, sets, st.fingerprint, old_sums)}
        manifest.checksums = w.kept_checksums(
            {rel for c in chunks if c.index in done for rel, _ in chunk_parts(c, sets, old_sums)}
        )
        manifest.save(loc)
        summary.tasks, summary.skipped = ntasks, len(done) * len(sets)
        totals = _run_chunks(st, manifest, summary, w.lock, [c for c in chunks if c.index not in done])
        maprun.tasks_done(st, w, summary)
        summary.task = totals
        manifest.taskspace_this_run = totals
        finish_manifest(manifest, loc, summary.seconds, ntasks, ntasks - len(done) * len(sets))
    return summary


def _run_chunks(
    st: maprun.MapStart, manifest: Manifest, summary: maprun.Summary, lock: RunLock, todo_chunks: list[Chunk]
) -> dict:
    """Evaluate ``todo_chunks`` (:func:`pipeline.jobs.maprun.execute`: in this process for ``sync``,
    else on Dask), counting each result; an interrupt marks the manifest ``interrupted``. Returns
    the IK totals of this run."""
    loc = st.loc
    grid = st.cfg.grid
    assert isinstance(grid, TaskGrid)
    totals = {"targets": 0, "reached_targets": 0, "solutions": 0, "ik_seconds": 0.0, "dce_seconds": 0.0}
    totals["collision_seconds"] = 0.0
    totals["colliding_branches"] = 0

    def add(res: dict) -> None:
        for k in totals:
            totals[k] += res[k]

    def parts_stored() -> int:
        return len(part_names(loc / "capability"))

    loop = maprun.Loop(
        todo=iter(todo_chunks),
        fn=run_task_chunk,
        args_of=lambda c: (st.job, c),
        key_of=lambda c: f"task-{c.index}",
        total=sum(c.stop - c.start for c in todo_chunks) * grid.n_orientations,
        units=lambda res: res["targets"],
        parts_stored=parts_stored,
        extra=add,
    )
    maprun.execute(st, manifest, summary, lock, loop)
    return totals


def _manifest(st: maprun.MapStart, chunks: int, ntasks: int) -> Manifest:
    """The running manifest of a task-space map: a map's (:func:`pipeline.jobs.maprun.map_manifest`),
    its ``grid`` saying kind "task" with the voxel, orientation and chunk counts."""
    grid = st.cfg.grid
    assert isinstance(grid, TaskGrid)
    man = maprun.map_manifest(st, grid.size, ntasks)
    man.grid = GridInfo(
        kind="task",
        size=grid.size,
        voxels=grid.n_voxels,
        orientations=grid.n_orientations,
        chunks=chunks,
        problems_per_target=problems_per_target(grid, st.cfg.robot.n),
    )
    return man
