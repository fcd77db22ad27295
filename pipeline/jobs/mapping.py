"""The map job: configuration grid × actuator sets → Dask tasks → Parquet parts.

The client resolves the run once into a :class:`Job`: the robot (URDF *text*, frame, task rows,
transmission, payload, actuators), every actuator set with its catalogue rows already looked up,
the grid spec, levels, points, options, fingerprint and output URL. The job travels with each
task (a few kB plus the URDF text; at most ``2 × workers + 2`` tasks are in flight), so that a
task re-run after its worker died needs nothing that died with it (a scattered job could be lost
with the worker holding it); a task is ``run_chunk(job, tasks, q)``: one grid chunk, the parts
of all its actuator sets, which share the
dynamics. No task opens a config, URDF or catalogue path, so workers need only the installed
package (and, for object-store outputs, credentials): they may run anywhere, in any working
directory. A worker whose package source differs from the client's refuses its tasks.

Grids: ``sets``, ``ranges`` and ``random`` grids are a few numbers in the job; each worker
generates its chunk's rows. A ``file`` grid (CSV/Parquet) is read once by the client, and each
task carries its rows (8·n bytes per configuration), so workers never need the file; the client
then holds the file's q columns (48 MB per 10⁶ rows of a 6-joint arm): for 10⁸ and more
configurations use a generated grid.

Each task evaluates the DCE (:func:`pipeline.dce.capability.evaluate`) and writes its own
``capability`` and ``dcc`` parts atomically (:mod:`pipeline.datasets.storage`: temp + rename
locally, one PUT on an object store). Tasks are generated lazily and submitted in a bounded
window (at most ``2 × workers + 2`` in flight), so the client's memory and the scheduler's task
graph are flat in the grid size. A re-run with the same fingerprint skips complete parts
(resume); a run whose fingerprint differs from the output's manifest is refused (use another
``--out`` or ``--overwrite``), never mixed.
"""

from __future__ import annotations

import importlib.metadata
import os
import subprocess
import time
from collections.abc import Callable, Iterator, Sequence
from collections.abc import Set as AbstractSet
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, TypeVar

import numpy as np

from pipeline import SCHEMA_VERSION, __version__, faults
from pipeline.datasets import derived
from pipeline.datasets.manifest import GridInfo, Manifest
from pipeline.datasets.plan import Task
from pipeline.datasets.schema import dataset_metadata
from pipeline.datasets.storage import (
    DATASETS,
    Location,
    check_writable,
    checksum_problem,
    clean_temp_files,
    default_out,
    out_location,
    overwrite_lock,
    part_complete,
    part_listing,
    part_name,
    part_names,
    part_sizes,
    run_lock,
    write_atomic,
)
from pipeline.datasets.tables import capability_table, dcc_table
from pipeline.dce.capability import evaluate_sets
from pipeline.errors import ConfigError, OutputError, RunFailed, WorkerError
from pipeline.jobs import interrupt, resume
from pipeline.model.actuators import ActuatorSet
from pipeline.model.code import code_hash
from pipeline.model.config import RunConfig
from pipeline.model.grid import Grid
from pipeline.model.levels import Level, PayloadCapacity, PerformancePoint
from pipeline.model.robot import Robot

if TYPE_CHECKING:
    import logging

    from distributed import Client, Future, Worker

    from pipeline.datasets.storage import RunLock

#: A work item of :func:`run_windowed`.
Item = TypeVar("Item")

SCHEDULERS = ("processes", "threads", "sync")
#: Seconds between two rewrites of the manifest with the checksums of the parts written so far.
CHECKPOINT_S = 2.0
MAX_TASKS = 10**7  # a bound on the plan's size (tasks are generated lazily, never held as a list)


#: The row counts a task returns and :class:`Summary` sums: rows written, and those flagged singular,
#: gravity-infeasible, or outside the URDF's joint limits.
ROW_COUNTS = ("rows", "singular", "gravity_infeasible", "outside_limits")


@dataclass(kw_only=True)
class Summary:
    """What a map run did: its plan (configurations, or target poses; tasks; tasks kept from an
    earlier run), its time (s), the part files, the config's warnings, and the row counts
    (:data:`ROW_COUNTS`) of this run."""

    configurations: int = 0
    tasks: int = 0
    skipped: int = 0
    files: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)  # of the config (also in the manifest)
    rows: int = 0
    singular: int = 0
    gravity_infeasible: int = 0
    outside_limits: int = 0
    seconds: float = 0.0
    #: task-space maps only (pipeline.jobs.taskspace): targets, reached_targets, solutions, ik_seconds, dce_seconds
    task: dict | None = None

    @property
    def rate(self) -> float:
        """Rows written per second."""
        return self.rows / self.seconds if self.seconds > 0 else float("nan")

    def add(self, counts: dict) -> None:
        """Add a task's :data:`ROW_COUNTS`."""
        for k in ROW_COUNTS:
            setattr(self, k, getattr(self, k) + counts[k])


@dataclass(frozen=True, kw_only=True)
class RobotSpec:
    """A resolved robot, rebuilt on a worker without any file: the URDF as text (XML), the
    operational frame, task rows, transmission G (n × n), the default actuators, the payload
    table (kg, m, kg·m²) of the spec, the redundancy mode and the locked joints (rad or m)."""

    name: str
    urdf_xml: str | bytes
    frame: str
    task_rows: tuple[int, ...]
    transmission: tuple[tuple[float, ...], ...]
    actuators: ActuatorSet
    payload: dict | None
    source: str
    urdf_path: str
    redundancy: str = "exact"
    locked_joints: tuple[tuple[str, float], ...] = ()
    frame_type: str | None = None
    repair_inertia: bool = False

    @classmethod
    def of(cls, robot: Robot, raw: dict) -> RobotSpec:
        return cls(
            name=robot.name,
            urdf_xml=Path(robot.urdf).read_bytes(),
            frame=robot.frame_name,
            task_rows=tuple(robot.task_rows),
            transmission=tuple(map(tuple, np.asarray(robot.transmission, dtype=float).tolist())),
            actuators=robot.actuators,
            payload=(raw.get("robot") or {}).get("payload"),
            source=robot.source,
            urdf_path=robot.urdf,
            redundancy=robot.redundancy,
            locked_joints=tuple(robot.locked_joints),
            frame_type=robot.frame_type,
            repair_inertia=robot.repair_inertia,
        )

    def build(self) -> Robot:
        """The :class:`Robot`: Pinocchio model from the URDF text (read and checked as on the
        client, :func:`pipeline.model.robot.urdf_model`), payload added."""
        from pipeline.model.robot import urdf_model, with_payload
        from pipeline.model.urdf_load import resolve_frame

        model, _, info = urdf_model(
            self.urdf_xml, self.urdf_path, dict(self.locked_joints), self.source, repair=self.repair_inertia
        )
        frame_id = resolve_frame(model, self.frame, self.frame_type, self.source)
        if self.payload is not None:
            model = with_payload(model, frame_id, self.payload, self.source)
        names = list(model.names)[1:]
        return Robot(
            name=self.name,
            model=model,
            frame_id=frame_id,
            task_rows=self.task_rows,
            transmission=np.array(self.transmission),
            actuators=self.actuators,
            catalog=None,
            source=self.source,
            frame_name=self.frame,
            urdf=self.urdf_path,
            redundancy=self.redundancy,
            locked_joints=self.locked_joints,
            frame_type=self.frame_type,
            continuous_joints=tuple(j for j in names if j in info.continuous),
        )


@dataclass(frozen=True, kw_only=True)
class Job:
    """Everything a task needs, resolved once by the client (picklable, a few kB + the URDF).

    ``grid`` generates rows for ``sets``/``ranges``/``random`` grids; for a ``file`` grid the rows
    travel with each task (see the module docstring). ``code`` is the client's package source
    hash: a worker with other code refuses the task. ``out`` is the output location's URL or
    absolute path."""

    robot: RobotSpec
    actuator_sets: tuple[ActuatorSet, ...]
    grid: Grid
    levels: tuple[Level, ...]
    points: tuple[PerformancePoint, ...]
    velocity: bool
    summary_columns: bool
    fingerprint: str
    code: str
    out: str
    metadata: dict[str, dict[str, str]]
    payload_capacity: PayloadCapacity | None = None

    def actuator_set(self, name: str) -> ActuatorSet:
        return next(s for s in self.actuator_sets if s.name == name)


def make_job(cfg: RunConfig, sets: list[str], out: Location, *, velocity: bool, summary_columns: bool) -> Job:
    """Resolve ``cfg`` into a :class:`Job` (reads the URDF; validates the actuator sets)."""
    grid = cfg.grid if cfg.grid.kind != "file" else Grid("file", cfg.grid.n, path=cfg.grid.path)
    return Job(
        robot=RobotSpec.of(cfg.robot, cfg.raw),
        actuator_sets=tuple(cfg.actuator_set(s) for s in sets),
        grid=grid,
        levels=cfg.levels,
        points=cfg.points,
        velocity=velocity,
        summary_columns=summary_columns,
        fingerprint=cfg.fingerprint(),
        code=code_hash(),
        out=str(out),
        metadata={ds: metadata(cfg, ds) for ds in DATASETS},
        payload_capacity=cfg.payload_capacity,
    )


_ROBOTS: dict[str, Robot] = {}  # per worker process: fingerprint -> robot built from the job


def job_robot(job: Job) -> Robot:
    """The job's robot, built once per worker process."""
    rob = _ROBOTS.get(job.fingerprint)
    if rob is None:
        if len(_ROBOTS) >= 4:
            _ROBOTS.clear()
        rob = _ROBOTS[job.fingerprint] = job.robot.build()
    return rob


#: glibc's trim threshold in local worker processes, bytes (see :func:`dask_client`).
WORKER_MALLOC_TRIM = 1 << 30
#: glibc's mmap threshold there, bytes (its maximum): setting the trim threshold switches off
#: glibc's adaptive mmap threshold, which would leave every temporary above 128 KiB to mmap.
WORKER_MALLOC_MMAP = 32 << 20

#: Configurations evaluated at once inside a task: bounds a worker's memory whatever the chunk.
EVAL_BLOCK = 4096


def run_chunk(job: Job, tasks: tuple[Task, ...], q: np.ndarray | None = None) -> dict:
    """Evaluate and write the parts of one grid chunk, one per actuator set of ``tasks`` (runs
    on a Dask worker; the tasks share chunk, start and stop). The sets are evaluated together
    (:func:`pipeline.dce.capability.evaluate_sets`: the dynamics once, and what does not depend
    on the peak torques once per rotor inertia). ``q`` (rad, (rows, n)): the chunk's rows of a
    file grid, else None (generated from ``job.grid``). Returns the counts summed over the parts."""
    import pyarrow as pa

    if job.code != code_hash():
        raise WorkerError(
            f"this worker's dcmap package differs from the client's (source hash {code_hash()[:12]} vs "
            f"{job.code[:12]}): install the same version on every worker"
        )
    faults.at("map.task-start")
    task = tasks[0]
    if q is None:
        q = job.grid.chunk(task.start, task.stop, task.chunk)
    ids = np.arange(task.start, task.stop)
    rob = job_robot(job)
    sets = [job.actuator_set(t.actuator_set) for t in tasks]
    within = rob.within_limits(q)
    meta_cap, meta_dcc = job.metadata["capability"], job.metadata["dcc"]
    caps: list[list] = [[] for _ in tasks]
    dccs: list[list] = [[] for _ in tasks]
    singular = infeasible = 0
    for s in range(0, len(q), EVAL_BLOCK):
        b = slice(s, s + EVAL_BLOCK)
        results = evaluate_sets(
            rob,
            q[b],
            sets,
            velocity=job.velocity,
            levels=job.levels,
            points=job.points,
            payload_capacity=job.payload_capacity,
        )
        for k, cap in enumerate(results):
            caps[k].append(
                capability_table(cap, ids[b], within[b], meta_cap, summary=job.summary_columns, payload=cap.payload)
            )
            dccs[k].append(dcc_table(cap, ids[b], meta_dcc))
            singular += int(cap.dce.singular.sum())
            infeasible += int((~cap.dce.gravity_feasible).sum())
        del results, cap
    outp = out_location(job.out)
    sums = {}
    for k, t in enumerate(tasks):
        name = part_name(t.actuator_set, t.chunk)
        faults.at("map.write-part")
        sums[f"dcc/{name}"] = write_atomic(pa.concat_tables(dccs[k]), outp / "dcc" / name, durable=False)
        sums[f"capability/{name}"] = write_atomic(pa.concat_tables(caps[k]), outp / "capability" / name, durable=False)
        caps[k] = dccs[k] = []  # free this set's tables before the next set's are written
    return {
        "checksums": sums,
        "rows": len(ids) * len(tasks),
        "singular": singular,
        "gravity_infeasible": infeasible,
        "outside_limits": int((~within).sum()) * len(tasks),
    }


def metadata(cfg: RunConfig, dataset: str) -> dict[str, str]:
    """Parquet schema metadata of a map dataset (:func:`pipeline.datasets.schema.dataset_metadata`)."""
    return dataset_metadata(cfg.robot.name, dataset, cfg.fingerprint())


def git_commit() -> str:
    try:
        return (
            subprocess.run(
                ["git", "rev-parse", "HEAD"], capture_output=True, text=True, cwd=Path(__file__).parent, timeout=5
            ).stdout.strip()
            or "unknown"
        )
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def _versions() -> dict[str, str]:
    out = {}
    for pkg in ("pin", "numpy", "polars", "pyarrow", "dask", "distributed", "rerun-sdk"):
        try:
            out[pkg] = importlib.metadata.version(pkg)
        except importlib.metadata.PackageNotFoundError:
            out[pkg] = "missing"
    return out


class Progress:
    """The map's progress bar (:mod:`pipeline.jobs.progress`): counts configurations (a task of
    one actuator set adds its rows / the number of sets) and parts."""

    def __init__(self, total_configs: float, n_sets: int, enabled: bool = True) -> None:
        from pipeline.jobs import progress

        self.n_sets, self.tasks = max(1, n_sets), 0
        self.bar = progress.Bar(total_configs, "cfg", "map", on=enabled and progress.enabled())

    def update(self, rows: int) -> None:
        self.tasks += 1
        self.bar.update(rows / self.n_sets)

    def close(self) -> None:
        self.bar.close()


def check_scheduler(scheduler: str) -> None:
    """Refuse anything but the documented schedulers (one-line InputError, exit 2)."""
    if scheduler not in SCHEDULERS and not scheduler.startswith("tcp://"):
        raise ConfigError(
            f"expected one of {', '.join(SCHEDULERS)} or tcp://HOST:PORT, got {scheduler!r}", "--scheduler"
        )


def dask_client(scheduler: str, workers: int) -> Client:
    """A dask.distributed client for ``scheduler`` (not ``sync``): of an existing scheduler
    (tcp://), or owning a local cluster of worker processes (or threads) that it shuts down when
    closed."""
    from dask.distributed import Client

    check_scheduler(scheduler)

    if scheduler.startswith("tcp://"):
        try:
            return Client(scheduler, timeout=10)
        except (OSError, TimeoutError) as exc:
            raise ConfigError(f"cannot reach the Dask scheduler ({exc})", "--scheduler", scheduler) from None
    import dask

    processes = scheduler == "processes"
    # Dask's nanny makes glibc return freed memory to the OS at 64 KiB; the DCE's per-block
    # temporaries are larger, so every block paid its page faults again (~25 % of a task). Both
    # thresholds are set: with the trim threshold alone, glibc's mmap threshold stays at 128 KiB
    # and every larger temporary is mapped and faulted in anew.
    env = "distributed.nanny.pre-spawn-environ."
    with dask.config.set(
        {env + "MALLOC_TRIM_THRESHOLD_": WORKER_MALLOC_TRIM, env + "MALLOC_MMAP_THRESHOLD_": WORKER_MALLOC_MMAP}
    ):
        client = _start_local_cluster(workers, processes)
    if processes:
        interrupt.silence_workers(client)
    return client


#: Attempts at starting the local cluster (a worker killed while it starts: "Nanny failed to start").
CLUSTER_STARTS = 3


def _start_local_cluster(workers: int, processes: bool) -> Client:
    """A client owning a local cluster; started again (up to :data:`CLUSTER_STARTS` times) when a
    worker fails to start. Still failing: :class:`RunFailed`."""
    from dask.distributed import Client

    last: BaseException | None = None
    for _ in range(CLUSTER_STARTS):
        try:
            faults.at("map.cluster-start")
            return Client(
                n_workers=workers if processes else 1,
                threads_per_worker=1 if processes else workers,
                processes=processes,
                dashboard_address=":0",
                silence_logs=40,
            )
        except (OSError, RuntimeError, TimeoutError) as exc:
            last = exc
    raise RunFailed(
        f"the local Dask cluster did not start ({CLUSTER_STARTS} attempts): {type(last).__name__}: "
        f"{' '.join(str(last).split())[:200]}"
    )


def _chunks(size: int, chunk: int) -> Iterator[tuple[int, int, int]]:
    for k, s in enumerate(range(0, size, chunk)):
        yield k, s, min(s + chunk, size)


def iter_tasks(
    sets: list[str], size: int, chunk: int, skip: AbstractSet[tuple[str, int]] = frozenset()
) -> Iterator[Task]:
    """The plan's tasks (actuator sets outer, chunks inner, as :func:`pipeline.datasets.plan.plan`),
    generated lazily, without those in ``skip`` ((set, chunk) pairs)."""
    for s in sets:
        for k, a, b in _chunks(size, chunk):
            if (s, k) not in skip:
                yield Task(s, k, a, b)


def iter_chunks(
    sets: list[str], size: int, chunk: int, skip: AbstractSet[tuple[str, int]] = frozenset()
) -> Iterator[tuple[Task, ...]]:
    """The work items of a run, generated lazily: per grid chunk in order, the tasks (parts) of
    its actuator sets not in ``skip``, evaluated together by :func:`run_chunk`."""
    for k, a, b in _chunks(size, chunk):
        tasks = tuple(Task(s, k, a, b) for s in sets if (s, k) not in skip)
        if tasks:
            yield tasks


def complete_parts(
    out: Location, sets: list[str], size: int, chunk: int, fingerprint: str, checksums: dict
) -> set[tuple[str, int]]:
    """(set, chunk) of the tasks whose parts are complete (resume skips them): footer, row count
    and fingerprint right, and the bytes those recorded in ``checksums`` (the manifest's, from
    the run that wrote them: :func:`pipeline.datasets.storage.checksum_problem`; a part with no
    record is computed again). One listing per dataset; parts are read only if they exist (in
    parallel: object stores answer each read in ~10–50 ms)."""
    from concurrent.futures import ThreadPoolExecutor

    listed = {ds: part_listing(out / ds) for ds in DATASETS}
    present = {ds: {n: size for n, (size, _) in listed[ds].items()} for ds in DATASETS}
    cands = [
        t
        for t in iter_tasks(sets, size, chunk)
        if part_name(t.actuator_set, t.chunk) in present["capability"]
        and part_name(t.actuator_set, t.chunk) in present["dcc"]
    ]
    if not cands:
        return set()

    def complete(t: Task) -> bool:
        name = part_name(t.actuator_set, t.chunk)
        return (
            part_complete(out / "capability" / name, t.stop - t.start, fingerprint, present["capability"][name])
            and part_complete(out / "dcc" / name, None, fingerprint, present["dcc"][name])
            and all(
                checksum_problem(out / ds / name, checksums.get(f"{ds}/{name}"), listed[ds][name][1]) is None
                for ds in DATASETS
            )
        )

    with ThreadPoolExecutor(16 if not isinstance(out, Path) else 1) as ex:
        ok = list(ex.map(complete, cands))
    return {(t.actuator_set, t.chunk) for t, good in zip(cands, ok) if good}


def adopt_unrecorded(out: Location, sets: list[str], size: int, chunk: int, fingerprint: str, checksums: dict) -> None:
    """On an interrupt (this process alive: no crash since the parts were written), record the
    checksums of the complete parts whose task result never reached the client (written by a
    worker just before the signal), from their bytes now, so that the resume keeps them. After
    a crash nothing is adopted: resume computes unrecorded parts again."""
    from pipeline.datasets.storage import file_crc32

    present = {ds: part_sizes(out / ds) for ds in DATASETS}
    for t in iter_tasks(sets, size, chunk):
        name = part_name(t.actuator_set, t.chunk)
        rels = [f"{ds}/{name}" for ds in DATASETS]
        if all(r in checksums for r in rels) or not all(name in present[ds] for ds in DATASETS):
            continue
        if task_complete(out, t, fingerprint):
            checksums.update({r: {"crc32": file_crc32(out / r)} for r in rels})


@dataclass(frozen=True, kw_only=True)
class MapOptions:
    """The options of a map run (``dcmap map``'s flags; :func:`pipeline.api.run_map`'s keywords),
    for either kind of grid. None: the config's (``actuator_sets``: all its sets; ``chunk``: its
    ``run.chunk``) or the machine's (``workers``: one per CPU)."""

    #: the actuator sets to map (names of the config's ``[[actuator_sets]]``).
    actuator_sets: Sequence[str] | None = None
    #: processes | threads | sync | tcp://HOST:PORT (an existing Dask scheduler).
    scheduler: str = "processes"
    #: local Dask workers (processes or threads).
    workers: int | None = None
    #: configurations (joint grid) or target poses (task grid) per task.
    chunk: int | None = None
    #: evaluate the velocity terms (Coriolis/centrifugal) and speed levels.
    velocity: bool = True
    #: write only the summary columns of ``capability`` (``--columns summary``).
    summary_columns: bool = False
    #: replace a different run in the output (dcmap's own files only: :func:`remove_for_overwrite`).
    overwrite: bool = False
    #: show a progress bar.
    progress: bool = True


def map_options(cfg: RunConfig, opts: MapOptions) -> tuple[list[str], int, int]:
    """The actuator sets, chunk size and worker count of a map of ``cfg`` (defaults from the config
    and the machine), checked with the scheduler before anything is written."""
    check_scheduler(opts.scheduler)
    sets = list(opts.actuator_sets or [s.name for s in cfg.actuator_sets])
    for s in sets:
        cfg.actuator_set(s)
    chunk = opts.chunk or cfg.chunk
    if chunk < 1:
        raise ConfigError("expected a chunk size >= 1", "--chunk")
    workers = opts.workers or os.cpu_count() or 1
    if workers < 1:
        raise ConfigError("expected at least 1 worker", "--workers")
    return sets, chunk, workers


@dataclass(frozen=True, kw_only=True)
class MapStart:
    """A map run resolved and checked before anything is written (:func:`start_map`), shared by the
    joint map and the task-space map (:mod:`pipeline.jobs.taskspace`)."""

    cfg: RunConfig
    opts: MapOptions
    sets: list[str]
    chunk: int
    workers: int
    loc: Location
    #: the options as the manifest records them (what must match on resume).
    options: dict
    #: what the map reads (:func:`pipeline.jobs.resume.inputs`).
    inputs: dict
    job: Job

    @property
    def fingerprint(self) -> str:
        return self.job.fingerprint

    @property
    def local(self) -> bool:
        return isinstance(self.loc, Path)


def start_map(
    cfg: RunConfig, out: str | Location | None, opts: MapOptions, sets: list[str], chunk: int, workers: int
) -> MapStart:
    """Resolve the output (default ``outputs/<robot>``), refuse a file there or another run
    (:func:`_refuse_mix`), check that it is writable and resolve the :class:`Job`."""
    loc: Location = out_location(out) if out else default_out(str(cfg.path))
    options = {
        "actuator_sets": sets,
        "chunk": chunk,
        "velocity": opts.velocity,
        "columns": "summary" if opts.summary_columns else "full",
    }
    local = isinstance(loc, Path)
    if local and loc.exists() and not loc.is_dir():
        raise OutputError("exists and is not a directory", str(loc), "--out")
    old = _old_manifest(loc, opts.overwrite) if not local or loc.exists() else None
    inputs = resume.inputs(cfg)
    _refuse_mix(old, cfg, inputs, options, opts.overwrite, loc)
    check_writable(loc)
    job = make_job(
        cfg,
        sets,
        loc.resolve() if isinstance(loc, Path) else loc,
        velocity=opts.velocity,
        summary_columns=opts.summary_columns,
    )
    return MapStart(
        cfg=cfg, opts=opts, sets=sets, chunk=chunk, workers=workers, loc=loc, options=options, inputs=inputs, job=job
    )


def prepare_output(st: MapStart, datasets: tuple[str, ...], held: ExitStack) -> Manifest | None:
    """Under the run lock: re-read the manifest (another run may have finished or started since
    :func:`start_map`) and refuse another run or unknown parts in ``datasets``; with ``--overwrite``
    take the readers' lock for the rest of the run (into ``held``) and remove the replaced run's
    files (:func:`remove_for_overwrite`); remove temporary files of killed runs. Returns the old
    manifest (None: a new output, or one being replaced)."""
    loc, overwrite = st.loc, st.opts.overwrite
    old = _old_manifest(loc, overwrite)
    _refuse_mix(old, st.cfg, st.inputs, st.options, overwrite, loc)
    if old is None and not overwrite and any(part_names(loc / ds) for ds in datasets):
        raise OutputError(
            "holds part files but no manifest.json; refusing to mix with an unknown run. "
            "Use another --out, or --overwrite to replace it",
            str(loc),
            "manifest.json",
        )
    if overwrite:
        held.enter_context(overwrite_lock(loc))  # no reader while the output is replaced
        keep_parts = old is not None and old.same_run(st.fingerprint, st.options)
        remove_for_overwrite(loc, old is not None, keep_parts, datasets)
    clean_temp_files(loc)  # hidden .part-*.tmp-PID of killed runs/workers
    return old


def finish_manifest(manifest: Manifest, loc: Location, seconds: float, parts: int, written: int) -> None:
    """Mark the run ``complete`` (finish time, ``seconds`` s, ``parts`` planned, ``written`` by it) and save it."""
    manifest.status = "complete"
    manifest.finished = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    manifest.seconds = seconds
    manifest.parts = parts
    manifest.parts_written_this_run = written
    manifest.save(loc)


def _joint_plan(cfg: RunConfig, sets: list[str], chunk: int) -> tuple[np.ndarray | None, int, int]:
    """(the file grid's rows or None, configurations, tasks) of a joint map; too many tasks are refused."""
    qfile = cfg.grid.file_rows() if cfg.grid.kind == "file" else None  # read once; rows travel with the tasks
    size = len(qfile) if qfile is not None else cfg.grid.size
    ntasks = len(sets) * -(-size // chunk)
    if ntasks > MAX_TASKS:
        raise ConfigError(
            f"{size} configurations x {len(sets)} actuator sets in chunks of {chunk} make {ntasks} tasks; "
            f"at most {MAX_TASKS} are supported: use a larger --chunk or a smaller grid",
            str(cfg.path),
            "grid",
        )
    return qfile, size, ntasks


def run_joint_map(cfg: RunConfig, out: str | Location | None, opts: MapOptions) -> Summary:
    """Run (or resume) the joint-space map of ``cfg`` with ``opts`` (see the module docstring).
    ``out``: a path or a ``file://``, ``s3://``, ``gs://``, ``abfs://`` URL
    (:func:`pipeline.datasets.storage.out_location`). The entry point for every kind of grid is
    :func:`pipeline.jobs.maps.run_map`."""
    if cfg.grid.kind == "task":
        raise ConfigError(
            'a task grid (kind = "task"): map it with pipeline.run_map or `dcmap map` (pipeline.jobs.maps)',
            str(cfg.path),
            "grid.kind",
        )
    sets, chunk, workers = map_options(cfg, opts)
    qfile, size, ntasks = _joint_plan(cfg, sets, chunk)
    return _run_joint(start_map(cfg, out, opts, sets, chunk, workers), qfile, size, ntasks)


def _run_joint(st: MapStart, qfile: np.ndarray | None, size: int, ntasks: int) -> Summary:
    """The joint map of :func:`run_joint_map` once started: under the run lock, the manifest, the tasks, the end."""
    loc, sets, chunk = st.loc, st.sets, st.chunk
    summary = Summary(configurations=size, warnings=list(st.cfg.warnings))
    with run_lock(loc) as lock, ExitStack() as held:
        old = prepare_output(st, DATASETS, held)
        t0 = time.perf_counter()
        manifest = _joint_manifest(st, size, ntasks)
        old_sums = (old.checksums if old is not None else None) or {}
        done = complete_parts(loc, sets, size, chunk, st.fingerprint, old_sums)
        kept = {f"{ds}/{part_name(s_, k)}" for s_, k in done for ds in DATASETS}
        manifest.checksums = {n: v for n, v in old_sums.items() if n in kept}
        manifest.save(loc)
        summary.tasks, summary.skipped = ntasks, len(done)
        _run_tasks(st, manifest, summary, lock, qfile, size, done)
        summary.seconds = time.perf_counter() - t0
        clean_temp_files(loc)  # e.g. left by a worker killed mid-write whose task was re-run elsewhere
        summary.files = sorted(str(p) for ds in DATASETS for p in (loc / ds).glob("part-*.parquet"))
        manifest.rows = {"capability": size * len(sets)}
        manifest.rate_cfg_per_s = summary.rate
        finish_manifest(manifest, loc, summary.seconds, ntasks, ntasks - len(done))
    return summary


def _joint_manifest(st: MapStart, size: int, ntasks: int) -> Manifest:
    """The running manifest of a joint map: :func:`running_manifest`, the worker log of a local
    cluster, the config's warnings and notes, and the planned parts."""
    cfg = st.cfg
    manifest = running_manifest(cfg, st.loc, st.options, st.inputs, size)
    if st.local and st.opts.scheduler in ("processes", "threads"):
        manifest.worker_log = WORKER_LOG  # a file of this run: --overwrite removes it
    if cfg.warnings or cfg.notes:
        manifest.warnings, manifest.notes = list(cfg.warnings), list(cfg.notes)
    manifest.parts = ntasks
    return manifest


def _run_tasks(
    st: MapStart,
    manifest: Manifest,
    summary: Summary,
    lock: RunLock,
    qfile: np.ndarray | None,
    size: int,
    done: set[tuple[str, int]],
) -> None:
    """Evaluate the tasks not ``done`` (in this process for ``sync``, else on Dask), recording each
    result (:class:`ResultRecorder`); an interrupt marks the manifest ``interrupted``, a failure ``failed``."""
    loc, sets, chunk, fp = st.loc, st.sets, st.chunk, st.fingerprint
    sums = manifest.checksums if manifest.checksums is not None else {}
    done_rows = sum(min(chunk, size - k * chunk) for _, k in done)
    todo = iter_chunks(sets, size, chunk, done)

    def rows_of(t: Task) -> np.ndarray | None:
        return None if qfile is None else qfile[t.start : t.stop]

    def parts_stored() -> int:  # for the interrupt message: the complete parts in the store
        adopt_unrecorded(loc, sets, size, chunk, fp, sums)
        return len(complete_parts(loc, sets, size, chunk, fp, sums))

    with interrupt.on_interrupt(loc, manifest, summary.tasks, parts_stored, clean_temp_files):
        bar = Progress((size * len(sets) - done_rows) / len(sets), len(sets), st.opts.progress)
        on_result = ResultRecorder(summary, bar, manifest, loc, lock)
        try:
            if st.opts.scheduler == "sync" or summary.tasks == len(done):
                for ts in todo:
                    on_result(run_chunk(st.job, ts, rows_of(ts[0])))
            else:
                _run_dask(st.opts.scheduler, st.workers, st.job, todo, rows_of, on_result)
        except Exception as exc:
            _mark_failed(loc, manifest, exc)
            raise
        finally:
            bar.close()


def running_manifest(cfg: RunConfig, loc: Location, options: dict, inputs: dict, size: int) -> Manifest:
    """The manifest a run writes first (status ``running``): what it maps, with what, where."""
    return Manifest(
        status="running",
        fingerprint=cfg.fingerprint(),
        fingerprint_parts=cfg.fingerprint_parts(),
        schema_version=SCHEMA_VERSION,
        robot=cfg.robot.name,
        config=str(cfg.path.resolve()),
        options=options,
        inputs=inputs,
        grid=GridInfo(kind=cfg.grid.kind, size=size),
        version=__version__,
        git_commit=git_commit(),
        packages=_versions(),
        started=time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        out=str(loc),
    )


class ResultRecorder:
    """Called with each finished task's result: counts it (summary, progress bar), records the
    checksums of its parts in ``manifest.checksums`` and rewrites the manifest at most every
    :data:`CHECKPOINT_S` (a SIGKILL loses only the latest records; resume computes those parts
    again); then checks that the run lock is still held."""

    def __init__(self, summary: Summary, bar: Progress, manifest: Manifest, loc: Location, lock: RunLock) -> None:
        self.summary, self.bar, self.manifest, self.loc, self.lock = summary, bar, manifest, loc, lock
        self.last = time.monotonic()

    def __call__(self, c: dict) -> None:
        self.summary.add(c)
        self.bar.update(c["rows"])
        if self.manifest.checksums is None:
            self.manifest.checksums = {}
        self.manifest.checksums.update(c["checksums"])
        if time.monotonic() - self.last > CHECKPOINT_S:
            self.manifest.save(self.loc)
            self.last = time.monotonic()
        self.lock.check()
        faults.at("map.chunk_done")


def _mark_failed(loc: Location, manifest: Manifest, exc: Exception) -> None:
    """The run stops on ``exc``: the manifest says ``failed`` with the reason (best effort: the
    storage may be what failed). A re-run resumes from the complete parts."""
    manifest.status = "failed"
    manifest.failure = " ".join(str(exc).split())[:300] or type(exc).__name__
    try:
        manifest.save(loc)
    except Exception:
        pass


def _old_manifest(loc: Location, overwrite: bool) -> Manifest | None:
    """The map manifest in ``loc``; with ``overwrite`` a damaged or foreign ``manifest.json``
    is None (:func:`remove_for_overwrite` then decides whether it may go)."""
    try:
        return Manifest.load(loc)
    except OutputError:
        if overwrite:
            return None
        raise


def remove_for_overwrite(
    loc: Location, has_manifest: bool, keep_parts: bool, datasets: tuple[str, ...] = DATASETS
) -> None:
    """``--overwrite``: remove dcmap's files only (:func:`pipeline.datasets.derived.overwrite_plan`):
    all of them, or (``keep_parts``: same fingerprint and options) the derived outputs. A
    directory without a dcmap manifest that holds any file not verifiably dcmap's is refused,
    naming it, and so is a foreign file where the map writes its parts (the folders ``datasets``:
    a task-space map adds its own)."""
    ours, others = derived.overwrite_plan(loc, has_manifest)
    mine = tuple(f"{ds}/" for ds in datasets)

    def rel(p: Location) -> str:
        return str(p)[len(str(loc)) :].lstrip("/")

    in_the_way = [f for f in others if rel(f).startswith(mine) and f.name.startswith("part-")]
    if others and (not has_manifest or in_the_way):
        f = (in_the_way or others)[0]
        more = f" (and {len(others) - 1} more)" if len(others) > 1 else ""
        raise OutputError(
            f"not a file dcmap wrote{more}, and --overwrite removes only dcmap's files (Parquet with dcmap's "
            "metadata, files listed in a dcmap manifest): move it away or choose another --out",
            str(f),
        )
    if keep_parts:
        ours = [f for f in ours if not rel(f).startswith(mine) and rel(f) != "manifest.json"]
    faults.at("overwrite.before-remove")
    derived.remove_files(loc, ours)


def _refuse_mix(
    old: Manifest | None, cfg: RunConfig, inputs: dict, options: dict, overwrite: bool, out: Location
) -> None:
    """Refuse to write into ``out`` when it holds another run; the message names what differs."""
    if old is None or overwrite:
        return
    if old.schema_version != SCHEMA_VERSION:
        raise OutputError(
            f"holds a run of dataset schema {old.schema_version} (dcmap {old.version or '?'}); "
            f"this dcmap {__version__} writes schema {SCHEMA_VERSION}: rebuild it with --overwrite, "
            "or use another --out",
            str(out),
            "manifest.json",
        )
    if "compute_version" not in (old.fingerprint_parts or {}):
        raise OutputError(
            f"holds a run of dcmap {old.version or '?'}, written before the fingerprint of what changes the "
            "numbers (COMPUTE_VERSION): rebuild it with --overwrite, or use another --out",
            str(out),
            "manifest.json",
        )
    fp = cfg.fingerprint()
    if old.same_run(fp, options):
        return
    diff = resume.differences(old, fp, inputs, options)
    raise OutputError(
        f"holds another run; differs: {'; '.join(diff)}; refusing to mix: "
        "use another --out, or --overwrite to replace it",
        str(out),
        "manifest.json",
    )


def task_complete(out: Location, t: Task, fingerprint: str | None = None) -> bool:
    """Both parts of task ``t`` are stored and complete (resume skips it). The dcc part is
    written before the capability part, so a complete capability part implies a dcc part; both
    are checked anyway (a hand-deleted dcc part is rewritten)."""
    name = part_name(t.actuator_set, t.chunk)
    return part_complete(out / "capability" / name, t.stop - t.start, fingerprint) and part_complete(
        out / "dcc" / name, None, fingerprint
    )


#: Local workers' log (``distributed.*`` loggers) in a local output: next to its parts, named
#: in the manifest (``worker_log``); for an object-store output, in the temporary directory.
WORKER_LOG = "map-workers.log"


def worker_log_path(out: Location) -> Path:
    """Where the local Dask workers of a map of ``out`` log (:data:`WORKER_LOG`)."""
    import tempfile

    return (
        out / WORKER_LOG if isinstance(out, Path) else Path(tempfile.gettempdir()) / f"dcmap-{os.getpid()}-{WORKER_LOG}"
    )


def log_distributed_to(path: str) -> list:
    """Send this process's ``distributed`` log records to ``path`` (appended; a failed write of a
    log line is dropped, as on a full disk); returns what :func:`restore_distributed_log` needs."""
    import logging

    class QuietFileHandler(logging.FileHandler):
        def handleError(self, record: logging.LogRecord) -> None:  # a full disk: lose the log line, not the error line
            pass

    handler = QuietFileHandler(path)
    handler.setFormatter(logging.Formatter("%(asctime)s %(process)d %(name)s %(levelname)s %(message)s"))
    lg = logging.getLogger("distributed")
    saved = [lg.handlers[:], lg.propagate, handler]
    lg.handlers, lg.propagate = [handler], False
    return saved


def restore_distributed_log(saved: list) -> None:
    import logging

    lg = logging.getLogger("distributed")
    lg.handlers, lg.propagate = saved[0], saved[1]
    saved[2].close()


def route_worker_logs(client: Client, path: Path) -> None:
    """Send the local workers' ``distributed`` log records to ``path``, not the terminal: a
    failing task would otherwise print its traceback once per worker before the one ``error:``
    line. A worker plugin, so that a worker started again later logs there too."""
    from distributed.diagnostics.plugin import WorkerPlugin

    class WorkerLog(WorkerPlugin):
        name = "dcmap-worker-log"

        def __init__(self, file: str) -> None:
            self.file = file
            self.saved: list = []

        def setup(self, worker: Worker) -> None:
            self.saved = log_distributed_to(self.file)

        def teardown(self, worker: Worker) -> None:
            if self.saved:
                restore_distributed_log(self.saved)

    try:
        client.register_plugin(WorkerLog(str(path)))
    except Exception:  # logging is not worth failing the run for
        pass


def _run_dask(
    scheduler: str,
    workers: int,
    job: Job,
    todo: Iterator[tuple[Task, ...]],
    rows_of: Callable[[Task], np.ndarray | None],
    on_result: Callable[[dict], None],
) -> None:
    """Submit ``todo`` in a bounded window (``2 × workers + 2`` tasks in flight): the scheduler
    never holds more, whatever the grid size. The job travels with each task (module docstring):
    a task lost with its worker is re-run elsewhere (``retries=2``). A run that cannot go on
    (tasks that killed every worker they ran on, the workers gone) is :class:`RunFailed`."""
    import uuid

    import distributed  # noqa: F401  (its import sets up its loggers: before they are sent to the log file)

    log = str(worker_log_path(out_location(job.out)))
    saved = log_distributed_to(log) if not scheduler.startswith("tcp://") else None  # the local scheduler's too
    try:
        client = dask_client(scheduler, workers)
    except BaseException:
        if saved:
            restore_distributed_log(saved)
        raise
    if saved:
        route_worker_logs(client, Path(log))
    try:
        if not client.scheduler_info().get("workers"):
            try:
                client.wait_for_workers(1, timeout=60)
            except TimeoutError:
                raise ConfigError(
                    "the Dask scheduler has no workers (waited 60 s); start `dask worker ADDRESS`",
                    "--scheduler",
                    scheduler,
                ) from None
        token = uuid.uuid4().hex[:8]

        def submit(ts: tuple[Task, ...]) -> Future:
            return client.submit(
                run_chunk, job, ts, rows_of(ts[0]), key=f"dcmap-{ts[0].chunk}-{token}", retries=2, pure=False
            )

        run_windowed(client, workers, todo, submit, on_result)
    except interrupt.Interrupted:
        interrupt.quiet_cluster_logs(client)
        raise
    except Exception as exc:
        if not _cluster_failure(exc):
            raise
        interrupt.quiet_cluster_logs()
        raise RunFailed(f"the map run failed: {type(exc).__name__}: {' '.join(str(exc).split())[:200]}") from None
    finally:
        client.close()
        if saved:
            restore_distributed_log(saved)


def run_windowed(
    client: Client,
    workers: int,
    todo: Iterator[Item],
    submit: Callable[[Item], Future],
    on_result: Callable[[dict], None],
) -> None:
    """Submit the items of ``todo`` (``submit(item)``: a future) in a bounded window of
    ``2 × workers + 2`` in flight (workers: the cluster's, else ``workers``), passing each result to
    ``on_result`` as it completes: the scheduler never holds more, whatever the grid size."""
    from dask.distributed import as_completed

    window = 2 * max(1, len(client.scheduler_info().get("workers", {})) or workers) + 2
    ac = as_completed([submit(t) for _, t in zip(range(window), todo)])
    for fut in ac:
        res = fut.result()
        fut.release()
        on_result(res)
        nxt = next(todo, None)
        if nxt is not None:
            ac.add(submit(nxt))


def _cluster_failure(exc: BaseException) -> bool:
    """An exception of the Dask cluster itself (a task that killed every worker it ran on, a
    cancelled future, a lost connection), not of a task's own code or storage."""
    import concurrent.futures

    mod = type(exc).__module__.split(".")[0]
    return mod == "distributed" or isinstance(exc, (concurrent.futures.CancelledError, TimeoutError))
