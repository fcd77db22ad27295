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
share the client's file system, never open it. Resume, refusal to mix runs,
interruption, object-store outputs and the manifest are the joint map's
(:mod:`pipeline.jobs.mapping`); a chunk is complete when all its parts carry the run's
fingerprint.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import ExitStack
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from pipeline import faults
from pipeline.datasets.manifest import GridInfo, Manifest
from pipeline.datasets.schema import arrow_schema, capability_columns, dataset_metadata
from pipeline.datasets.storage import (
    Location,
    clean_temp_files,
    out_location,
    part_complete,
    part_name,
    part_names,
    run_lock,
    write_atomic,
)
from pipeline.datasets.taskspace import aggregated, column_values, taskspace_table, voxel_columns, voxel_table
from pipeline.dce.collision import collision_free_branches
from pipeline.errors import ConfigError, WorkerError
from pipeline.jobs import interrupt
from pipeline.jobs.collision_notes import touching_notes
from pipeline.jobs.mapping import (
    Job,
    MapOptions,
    MapStart,
    Progress,
    Summary,
    dask_client,
    finish_manifest,
    job_robot,
    map_options,
    prepare_output,
    run_windowed,
    running_manifest,
    start_map,
)
from pipeline.model.config import RunConfig, code_hash
from pipeline.model.taskgrid import TaskGrid, quat_to_matrix

if TYPE_CHECKING:
    import pyarrow as pa
    from distributed import Future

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
    fv = grid.continuum_values(kin.lower, kin.upper)
    B = problems_per_target(grid, rob.n)
    rng = np.random.default_rng([grid.ik_seed, ch.index])
    per = max(1, IK_BLOCK // (B * B // 16 + B))
    parts = []
    for s in range(0, len(pos), per):
        b = slice(s, s + per)
        sol = ik.solve(
            kin,
            pos[b],
            None if R is None else R[b],
            seeds=grid.seeds,
            rng=rng,
            fixed=grid.continuum_joints,
            fixed_values=fv,
            analytic=grid.ik == "auto",
        )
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
    """IK, DCE and every part of one chunk (runs on a Dask worker). Returns counts and the IK and
    DCE seconds."""
    if job.code != code_hash():
        raise WorkerError("this worker's dcmap package differs from the client's: install the same version")
    t0 = time.perf_counter()
    targets, sol, config_id = solve_chunk(job, ch)
    rob = job_robot(job)
    n_targets = len(targets["pose_id"])
    sol, config_id, dropped = collision_free_branches(job.collision, rob.model, sol, config_id, n_targets)
    t_ik = time.perf_counter() - t0
    ok = sol.branch >= 0
    caps, dccs, flags = _evaluate(job, rob, sol.q[ok], config_id[ok])
    t_dce = time.perf_counter() - t0 - t_ik
    for k, aset in enumerate(job.actuator_sets):
        _write_set_parts(job, rob, ch, aset.name, caps[k], dccs[k], targets["voxel_id"][sol.target[ok]],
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
    )
    write_atomic(tt, out_location(job.out) / "taskspace" / taskspace_part(ch.index), durable=False)
    return {
        "rows": int(ok.sum()) * len(job.actuator_sets),
        "targets": len(targets["pose_id"]),
        "reached_targets": np.unique(sol.target[ok]).size,
        "solutions": int(ok.sum()),
        "ik_seconds": t_ik,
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
) -> None:
    """The ``dcc``, ``capability`` and ``voxels`` parts of one actuator set of chunk ``ch`` (a
    ``dcc`` part only when some target was reached)."""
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
    if dccs:
        write_atomic(pa.concat_tables(dccs), out / "dcc" / name, durable=False)
    write_atomic(cap_t, out / "capability" / name, durable=False)
    write_atomic(vt, out / "voxels" / name, durable=False)


def _empty_capability(job: Job, rob: Robot) -> pa.Table:
    cols = capability_columns(
        rob.n, rob.n_linear, job.levels, job.points, job.payload_capacity is not None, m=rob.n_task
    )
    if job.summary_columns:
        cols = [c for c in cols if c.summary]
    return arrow_schema(cols, job.metadata["capability"]).empty_table()


def chunk_complete(out: Location, job: Job, ch: Chunk, sets: list[str], fp: str) -> bool:
    """Every part of chunk ``ch`` is stored, readable and of this run (dcc parts may be absent
    when no target of the chunk was reached)."""
    if not part_complete(out / "taskspace" / taskspace_part(ch.index), None, fp):
        return False
    for s in sets:
        name = part_name(s, ch.index)
        if not part_complete(out / "capability" / name, None, fp):
            return False
        if not part_complete(out / "voxels" / name, ch.stop - ch.start, fp):
            return False
    return True


def chunks_of(grid: TaskGrid, chunk: int) -> Iterator[Chunk]:
    """The tasks of ``grid`` in chunks of about ``chunk`` target poses; a poses file is read here,
    once, and each task gets its voxels' rows (workers never open it)."""
    pos, quat = grid.targets() if grid.path else (None, None)
    if pos is not None and len(pos) != grid.n_voxels:
        raise ConfigError(f"has {len(pos)} rows, {grid.n_voxels} when the config was read", grid.path, "grid.poses")
    for k, a, b in grid.voxel_chunks(chunk):
        yield Chunk(k, a, b, None if pos is None else pos[a:b], None if quat is None else quat[a:b])


def run_task_map(cfg: RunConfig, out: str | Location | None, opts: MapOptions) -> Summary:
    """Run (or resume) the task-space map of ``cfg`` (module docstring) with ``opts`` (as the joint
    map's, :class:`pipeline.jobs.mapping.MapOptions`; ``chunk`` in target poses per task)."""
    grid = cfg.grid
    assert isinstance(grid, TaskGrid)
    sets, chunk, workers = map_options(cfg, opts)
    st = start_map(cfg, out, opts, sets, chunk, workers)
    loc = st.loc
    chunks = list(chunks_of(grid, chunk))
    summary = Summary(configurations=grid.size)
    with run_lock(loc) as lock, ExitStack() as held:
        prepare_output(st, TASK_DATASETS, held)
        t0 = time.perf_counter()
        ntasks = len(chunks) * len(sets)
        manifest = _manifest(cfg, st.options, st.inputs, loc, len(chunks), ntasks)
        manifest.save(loc)
        done = {c.index for c in chunks if chunk_complete(loc, st.job, c, sets, st.fingerprint)}
        summary.tasks, summary.skipped = ntasks, len(done) * len(sets)
        totals = _run_chunks(st, manifest, summary, lock, [c for c in chunks if c.index not in done])
        summary.seconds = time.perf_counter() - t0
        clean_temp_files(loc)
        summary.files = sorted(str(p) for ds in TASK_DATASETS for p in (loc / ds).glob("part-*.parquet"))
        summary.task = totals
        manifest.taskspace_this_run = totals
        finish_manifest(manifest, loc, summary.seconds, ntasks, ntasks - len(done) * len(sets))
    return summary


def _run_chunks(st: MapStart, manifest: Manifest, summary: Summary, lock: RunLock, todo_chunks: list[Chunk]) -> dict:
    """Evaluate ``todo_chunks`` (in this process for ``sync``, else on Dask), counting each result;
    an interrupt marks the manifest ``interrupted``. Returns the IK totals of this run."""
    loc, sets = st.loc, st.sets
    grid = st.cfg.grid
    assert isinstance(grid, TaskGrid)
    todo = iter(todo_chunks)
    totals = {"targets": 0, "reached_targets": 0, "solutions": 0, "ik_seconds": 0.0, "dce_seconds": 0.0}
    totals["colliding_branches"] = 0

    def add(res: dict) -> None:
        summary.add(res)
        for k in totals:
            totals[k] += res[k]
        bar.update(res["targets"] * len(sets))

    def parts_stored() -> int:
        return len(part_names(loc / "capability"))

    with interrupt.on_interrupt(loc, manifest, summary.tasks, parts_stored, clean_temp_files):
        bar = Progress(sum(c.stop - c.start for c in todo_chunks) * grid.n_orientations, len(sets), st.opts.progress)
        try:
            if st.opts.scheduler == "sync" or not todo_chunks:
                for c in todo:
                    add(run_task_chunk(st.job, c))
                    lock.check()
                    faults.at("map.chunk_done")
            else:
                _run_dask(st.opts.scheduler, st.workers, st.job, todo, add, lock)
        finally:
            bar.close()
    return totals


def _manifest(cfg: RunConfig, options: dict, inputs: dict, loc: Location, chunks: int, ntasks: int) -> Manifest:
    """The running manifest of a task-space map: the joint map's (:func:`running_manifest`), its
    ``grid`` saying kind "task" with the voxel, orientation and chunk counts."""
    grid = cfg.grid
    assert isinstance(grid, TaskGrid)
    man = running_manifest(cfg, loc, options, inputs, grid.size)
    man.grid = GridInfo(
        kind="task",
        size=grid.size,
        voxels=grid.n_voxels,
        orientations=grid.n_orientations,
        chunks=chunks,
        problems_per_target=problems_per_target(grid, cfg.robot.n),
    )
    man.notes = [*(man.notes or []), *touching_notes(cfg)]  # collisions (pipeline.jobs.collision_notes)
    man.parts = ntasks
    return man


def _run_dask(
    scheduler: str, workers: int, job: Job, todo: Iterator[Chunk], add: Callable[[dict], None], lock: RunLock
) -> None:
    """Submit ``todo`` in a bounded window (``2 × workers + 2`` chunks in flight)."""
    import uuid

    client = dask_client(scheduler, workers)

    def on_result(res: dict) -> None:
        add(res)
        lock.check()
        faults.at("map.chunk_done")

    try:
        job_f = client.scatter(job, broadcast=True, hash=False)
        token = uuid.uuid4().hex[:8]

        def submit(c: Chunk) -> Future:
            return client.submit(run_task_chunk, job_f, c, key=f"dcmap-task-{c.index}-{token}", retries=2, pure=False)

        run_windowed(client, workers, todo, submit, on_result)
    except interrupt.Interrupted:
        interrupt.quiet_cluster_logs(client)
        raise
    finally:
        client.close()
