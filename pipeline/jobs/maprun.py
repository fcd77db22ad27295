"""A map run, whatever its grid: its options, its start, its loop and what it reports.

This module owns :class:`MapOptions` (``dcmap map``'s flags), :class:`Summary` (what a run did),
:func:`map_options` and :func:`start_map` (the run resolved and checked before anything is
written: :class:`MapStart`), the running manifest of a map (:func:`map_manifest`), and
:func:`execute`, the loop both maps share: the progress bar (:mod:`pipeline.jobs.progress`), the
tasks on the runner (:mod:`pipeline.jobs.runner`), each result counted and its checksums recorded
(:class:`Recorder`, :class:`pipeline.jobs.protocol.Checkpoints`), an interrupt or a failure
written to the manifest. The joint map (:mod:`pipeline.jobs.mapping`) and the task-space map
(:mod:`pipeline.jobs.taskspace`) build on it and differ only in their plan, their task and their
parts. It may import the job spec (:mod:`pipeline.jobs.job`), the runner, the output protocol,
the progress bar, :mod:`pipeline.jobs.interrupt` and :mod:`pipeline.jobs.resume`, and the model
and datasets layers; no UI.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pipeline import faults
from pipeline.datasets.counts import RunCounts, run_counts
from pipeline.datasets.manifest import Manifest
from pipeline.datasets.storage import Location, clean_temp_files, default_out, out_location, run_lock
from pipeline.errors import ConfigError
from pipeline.jobs import interrupt, progress, resume
from pipeline.jobs.collision_notes import touching_notes
from pipeline.jobs.job import Job, make_job
from pipeline.jobs.protocol import (
    Checkpoints,
    RunIdentity,
    check_output,
    mark_failed,
    prepare_output,
    running_manifest,
)
from pipeline.jobs.runner import WORKER_LOG, Work, check_scheduler, run_items, worker_log_path
from pipeline.model.config import RunConfig

if TYPE_CHECKING:
    from pipeline.datasets.storage import RunLock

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
    #: the whole run's counts, over every part on disk once the run ends (pipeline.datasets.counts)
    run: RunCounts | None = None

    @property
    def rate(self) -> float:
        """Rows written per second."""
        return self.rows / self.seconds if self.seconds > 0 else float("nan")

    def add(self, counts: dict) -> None:
        """Add a task's :data:`ROW_COUNTS`."""
        for k in ROW_COUNTS:
            setattr(self, k, getattr(self, k) + counts[k])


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
    #: replace a different run in the output (only dcmap's files: :func:`~pipeline.jobs.protocol.remove_for_overwrite`).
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

    @property
    def identity(self) -> RunIdentity:
        return RunIdentity(fingerprint=self.fingerprint, inputs=self.inputs, options=self.options)


def start_map(
    cfg: RunConfig, out: str | Location | None, opts: MapOptions, sets: list[str], chunk: int, workers: int
) -> MapStart:
    """Resolve the output (default ``outputs/<robot>``), refuse a file there or another run and
    check that it is writable (:func:`pipeline.jobs.protocol.check_output`), and resolve the
    :class:`~pipeline.jobs.job.Job`."""
    loc: Location = out_location(out) if out else default_out(str(cfg.path))
    options = {
        "actuator_sets": sets,
        "chunk": chunk,
        "velocity": opts.velocity,
        "columns": "summary" if opts.summary_columns else "full",
    }
    inputs = resume.inputs(cfg)
    check_output(loc, RunIdentity(fingerprint=cfg.fingerprint(), inputs=inputs, options=options), opts.overwrite)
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


def map_manifest(st: MapStart, size: int, parts: int) -> Manifest:
    """The running manifest of a map (:func:`pipeline.jobs.protocol.running_manifest`): the worker
    log of a local cluster (a file of this run: ``--overwrite`` removes it), the config's warnings
    and notes, the collision notes (:func:`pipeline.jobs.collision_notes.touching_notes`), and the
    ``parts`` planned."""
    cfg = st.cfg
    manifest = running_manifest(cfg, st.loc, st.options, st.inputs, size)
    if st.local and st.opts.scheduler in ("processes", "threads"):
        manifest.worker_log = WORKER_LOG
    if cfg.warnings or cfg.notes:
        manifest.warnings, manifest.notes = list(cfg.warnings), list(cfg.notes)
    touching = touching_notes(cfg)  # pipeline.jobs.collision_notes (issue 35)
    if touching:
        manifest.notes = [*(manifest.notes or []), *touching]
    manifest.parts = parts
    return manifest


class Recorder:
    """Called with each finished task's result: counts it (:class:`Summary`, the progress bar by
    ``units(result)``, then ``extra(result)``), records the checksums of its parts
    (:class:`pipeline.jobs.protocol.Checkpoints`, which checks the run lock too)."""

    def __init__(
        self,
        summary: Summary,
        bar: progress.Bar,
        checkpoints: Checkpoints,
        units: Callable[[dict], float],
        extra: Callable[[dict], None] | None = None,
    ) -> None:
        self.summary, self.bar, self.checkpoints, self.units, self.extra = summary, bar, checkpoints, units, extra

    def __call__(self, c: dict) -> None:
        self.summary.add(c)
        self.bar.update(self.units(c))
        if self.extra is not None:
            self.extra(c)
        self.checkpoints.record(c.get("checksums", {}))
        faults.at("map.chunk_done")


@dataclass(frozen=True, kw_only=True)
class Loop:
    """What :func:`execute` runs: the work items ``todo`` of :class:`~pipeline.jobs.runner.Work`
    (``fn(*args_of(item))``, keys ``key_of(item)``), ``total`` progress units (configurations or
    target poses), ``units(result)`` per result, ``extra(result)`` besides counting, and
    ``parts_stored()`` for the interrupt message."""

    todo: Iterator[Any]
    fn: Callable[..., dict]
    args_of: Callable[[Any], tuple]
    key_of: Callable[[Any], str]
    total: float
    units: Callable[[dict], float]
    parts_stored: Callable[[], int]
    extra: Callable[[dict], None] | None = None


def execute(st: MapStart, manifest: Manifest, summary: Summary, lock: RunLock, loop: Loop) -> None:
    """Run ``loop`` (in this process for ``sync``, else on Dask: :func:`pipeline.jobs.runner.run_items`),
    recording each result (:class:`Recorder`); an interrupt marks the manifest ``interrupted``, a
    failure ``failed`` (:func:`pipeline.jobs.protocol.mark_failed`)."""
    loc = st.loc
    with interrupt.on_interrupt(loc, manifest, summary.tasks, loop.parts_stored, clean_temp_files):
        bar = progress.Bar(loop.total, "cfg", "map", on=st.opts.progress and progress.enabled())
        on_result = Recorder(summary, bar, Checkpoints(manifest, loc, lock), loop.units, loop.extra)
        work = Work(fn=loop.fn, args_of=loop.args_of, key_of=loop.key_of, log=worker_log_path(out_location(st.job.out)))
        try:
            run_items(st.opts.scheduler, st.workers, work, loop.todo, on_result)
        except Exception as exc:
            mark_failed(loc, manifest, exc)
            raise
        finally:
            bar.close()


@dataclass(frozen=True, kw_only=True)
class Writing:
    """A map writing its output (:func:`writing`): the run lock it holds, the manifest it replaces
    or resumes (None: a new output, or one being replaced), its datasets and its start (s,
    ``time.perf_counter``)."""

    lock: RunLock
    old: Manifest | None
    datasets: tuple[str, ...]
    t0: float

    @property
    def old_checksums(self) -> dict:
        """{part (relative to OUT): its recorded checksum} of the manifest resumed ({} for none)."""
        return (self.old.checksums if self.old is not None else None) or {}

    def kept_checksums(self, kept: set[str]) -> dict:
        """The recorded checksums of the parts ``kept`` (complete, not recomputed): the new manifest's."""
        return {n: v for n, v in self.old_checksums.items() if n in kept}


@contextmanager
def writing(st: MapStart, datasets: tuple[str, ...]) -> Iterator[Writing]:
    """Hold the run lock (and, with ``--overwrite``, the readers' lock) while the map writes its
    ``datasets`` in its output, once :func:`pipeline.jobs.protocol.prepare_output` has checked it."""
    with run_lock(st.loc) as lock, ExitStack() as held:
        old = prepare_output(st.loc, st.identity, overwrite=st.opts.overwrite, datasets=datasets, held=held)
        yield Writing(lock=lock, old=old, datasets=datasets, t0=time.perf_counter())


def tasks_done(st: MapStart, w: Writing, summary: Summary) -> None:
    """Once every task has run: the summary's time, part files and whole-run counts; temporary files are removed
    (e.g. left by a worker killed mid-write whose task was re-run elsewhere)."""
    summary.seconds = time.perf_counter() - w.t0
    clean_temp_files(st.loc)
    summary.files = sorted(str(p) for ds in w.datasets for p in (st.loc / ds).glob("part-*.parquet"))
    summary.run = replace(run_counts(st.loc), sets=tuple(st.sets))  # also sets with no row on disk
