"""The joint-space map: configuration grid × actuator sets → Dask tasks → Parquet parts.

This module owns what is particular to a joint grid: the plan (:func:`iter_tasks`,
:func:`iter_chunks`: one work item per grid chunk, the parts of all its actuator sets, generated
lazily, so the client's memory and the scheduler's task graph are flat in the grid size), which
stored parts a resume keeps (:func:`complete_parts`, and :func:`adopt_unrecorded` on an
interrupt), and :func:`run_joint_map`. The task is :func:`pipeline.jobs.job.run_chunk` on the
:class:`~pipeline.jobs.job.Job` that travels with it; the loop, the progress bar and the Dask
runner are :mod:`pipeline.jobs.maprun` and :mod:`pipeline.jobs.runner`; the manifest, the lock,
``--overwrite``, the refusal to mix runs and the checksums are the output protocol
(:mod:`pipeline.jobs.protocol`), shared with the task-space map (:mod:`pipeline.jobs.taskspace`).
Grids: ``sets``, ``ranges`` and ``random`` grids are a few numbers in the job, each worker
generates its chunk's rows; a ``file`` grid (CSV/Parquet) is read once by the client and each
task carries its rows (48 MB per 10⁶ rows of a 6-joint arm on the client: for 10⁸ and more
configurations use a generated grid). A re-run with the same fingerprint skips complete parts
(resume); a run whose fingerprint differs from the output's manifest is refused (use another
``--out`` or ``--overwrite``), never mixed. It may import the other map modules of ``jobs``, the
model and the datasets layers.
"""

from __future__ import annotations

from collections.abc import Iterator
from collections.abc import Set as AbstractSet
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from pipeline.datasets.manifest import Manifest
from pipeline.datasets.plan import Task
from pipeline.datasets.storage import DATASETS, Location, part_complete, part_listing, part_name, part_sizes
from pipeline.errors import ConfigError
from pipeline.jobs.job import run_chunk
from pipeline.jobs.maprun import (
    Loop,
    MapOptions,
    MapStart,
    Summary,
    execute,
    map_manifest,
    map_options,
    start_map,
    tasks_done,
    writing,
)
from pipeline.jobs.protocol import finish_manifest, parts_intact
from pipeline.model.config import RunConfig

if TYPE_CHECKING:
    from pipeline.datasets.storage import RunLock

MAX_TASKS = 10**7  # a bound on the plan's size (tasks are generated lazily, never held as a list)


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

    listing = {f"{ds}/{n}": v for ds in DATASETS for n, v in listed[ds].items()}

    def complete(t: Task) -> bool:
        name = part_name(t.actuator_set, t.chunk)
        parts = [(f"capability/{name}", t.stop - t.start), (f"dcc/{name}", None)]
        return parts_intact(out, parts, fingerprint, checksums, listing)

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
    with writing(st, DATASETS) as w:
        manifest = map_manifest(st, size, ntasks)
        done = complete_parts(loc, sets, size, chunk, st.fingerprint, w.old_checksums)
        manifest.checksums = w.kept_checksums({f"{ds}/{part_name(s_, k)}" for s_, k in done for ds in DATASETS})
        manifest.save(loc)
        summary.tasks, summary.skipped = ntasks, len(done)
        _run_tasks(st, manifest, summary, w.lock, qfile, size, done)
        tasks_done(st, w, summary)
        manifest.rows = {"capability": size * len(sets)}
        manifest.rate_cfg_per_s = summary.rate
        finish_manifest(manifest, loc, summary.seconds, ntasks, ntasks - len(done))
    return summary


def _run_tasks(
    st: MapStart,
    manifest: Manifest,
    summary: Summary,
    lock: RunLock,
    qfile: np.ndarray | None,
    size: int,
    done: set[tuple[str, int]],
) -> None:
    """Evaluate the tasks not ``done`` (:func:`pipeline.jobs.maprun.execute`: in this process for
    ``sync``, else on Dask): one :func:`run_chunk` per grid chunk."""
    loc, sets, chunk, fp = st.loc, st.sets, st.chunk, st.fingerprint
    sums = manifest.checksums if manifest.checksums is not None else {}
    done_rows = sum(min(chunk, size - k * chunk) for _, k in done)
    n_sets = max(1, len(sets))

    def args_of(ts: tuple[Task, ...]) -> tuple:
        return (st.job, ts, None if qfile is None else qfile[ts[0].start : ts[0].stop])

    def parts_stored() -> int:  # for the interrupt message: the complete parts in the store
        adopt_unrecorded(loc, sets, size, chunk, fp, sums)
        return len(complete_parts(loc, sets, size, chunk, fp, sums))

    loop = Loop(
        todo=iter_chunks(sets, size, chunk, done),
        fn=run_chunk,
        args_of=args_of,
        key_of=lambda ts: str(ts[0].chunk),
        total=(size * len(sets) - done_rows) / n_sets,
        units=lambda c: c["rows"] / n_sets,
        parts_stored=parts_stored,
    )
    execute(st, manifest, summary, lock, loop)


def task_complete(out: Location, t: Task, fingerprint: str | None = None) -> bool:
    """Both parts of task ``t`` are stored and complete (resume skips it). The dcc part is
    written before the capability part, so a complete capability part implies a dcc part; both
    are checked anyway (a hand-deleted dcc part is rewritten)."""
    name = part_name(t.actuator_set, t.chunk)
    return part_complete(out / "capability" / name, t.stop - t.start, fingerprint) and part_complete(
        out / "dcc" / name, None, fingerprint
    )
