"""The Python API: workflows that take and return objects, for notebooks and scripts.

>>> import numpy as np, pipeline as dc
>>> cfg = dc.load_config("puma560")
>>> cap = dc.evaluate(cfg.robot, np.zeros((1, 6)), cfg.actuator_set("original"), velocity=True,
...                   levels=cfg.levels, points=cfg.points)
>>> df = cap.to_polars()            # the capability dataset's columns, SI units
>>> run = dc.run_map(cfg, "outputs/puma560").open()
>>> run.capability.filter(...).collect()

Every function here is also what the command line calls; the CLI only parses, calls and prints.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any, ParamSpec, TypeVar

import numpy as np

from pipeline.dce import capability as _capability
from pipeline.dce import trajectory as _trajectory
from pipeline.dce.capability import evaluate as _evaluate
from pipeline.dce.capability import evaluate_sets as _evaluate_sets
from pipeline.errors import OutputError
from pipeline.model.actuators import ActuatorSet
from pipeline.model.config import RunConfig
from pipeline.model.config import load_config as _load_config
from pipeline.model.robot import Robot
from pipeline.model.robot import load_robot as _load_robot

P = ParamSpec("P")

_T = TypeVar("_T")

if TYPE_CHECKING:
    import polars as pl
    import pyarrow as pa

    from pipeline.datasets.compare import Comparison
    from pipeline.datasets.manifest import Manifest
    from pipeline.datasets.storage import Location
    from pipeline.jobs.mapping import Summary
    from pipeline.jobs.selection import Selection
    from pipeline.selection import SelectionResult


class Capability(_capability.Capability):
    """:class:`pipeline.dce.capability.Capability` with the dataset conversions. The conversion lives
    above ``dce/`` (:func:`pipeline.datasets.tables.capability_rows`): the maths package imports no
    layer above it and loads no I/O library."""

    def to_arrow(self, config_ids: np.ndarray | None = None, *, summary: bool = False) -> pa.Table:
        """The ``capability`` dataset's rows for this batch as a ``pyarrow.Table``: the same column
        names, types and units (Arrow field metadata ``unit``) as a map writes. ``config_ids``
        defaults to 0..N-1."""
        from pipeline.datasets.tables import capability_rows

        return capability_rows(self, config_ids, summary=summary)

    def to_polars(self, config_ids: np.ndarray | None = None, *, summary: bool = False) -> pl.DataFrame:
        """:meth:`to_arrow` as a ``polars.DataFrame`` (Polars keeps no field metadata: the units are
        in :meth:`to_arrow`'s schema, in ``pipeline schema`` and in the README's tables)."""
        import polars as pl

        out = pl.from_arrow(self.to_arrow(config_ids, summary=summary))
        assert isinstance(out, pl.DataFrame)
        return out


class TrajectoryCheck(_trajectory.TrajectoryCheck):
    """:class:`pipeline.dce.trajectory.TrajectoryCheck` with the dataset conversions
    (:func:`pipeline.datasets.tables.check_rows`)."""

    def to_arrow(self) -> pa.Table:
        """The ``check`` dataset: one row per sample × actuator set, units in the field metadata."""
        from pipeline.datasets.tables import check_rows

        return check_rows(self)

    def to_polars(self) -> pl.DataFrame:
        """:meth:`to_arrow` as a ``polars.DataFrame`` (units: :meth:`to_arrow`'s schema)."""
        import polars as pl

        out = pl.from_arrow(self.to_arrow())
        assert isinstance(out, pl.DataFrame)
        return out


def _as(cls: type[_T], obj: Any) -> _T:  # obj: a dataclass instance
    """``obj`` (a dce result dataclass) as the API's subclass ``cls``: the same fields, not copied."""
    return cls(**{f.name: getattr(obj, f.name) for f in fields(obj)})


def load_robot(name_or_path: str | Path) -> Robot:
    """A built-in robot (``"puma560"``, ``"ur5"``, ...) or a robot spec TOML file."""
    return _load_robot(str(name_or_path))


def load_config(name_or_path: str | Path, config: str | Path | None = None) -> RunConfig:
    """The run configuration of a built-in robot or of a config TOML file (``config`` overrides
    the file, as ``--config`` does)."""
    return _load_config(str(name_or_path), config)


def _one(fn: Callable[P, _capability.Capability]) -> Callable[P, Capability]:
    """``fn`` (a dce evaluation) returning the API's :class:`Capability` (``to_arrow``/``to_polars``):
    the same signature, defaults (``velocity=True``) and docstring: one definition of each."""

    @functools.wraps(fn)
    def wrapper(*args: P.args, **kwargs: P.kwargs) -> Capability:
        return _as(Capability, fn(*args, **kwargs))

    return wrapper


def _many(fn: Callable[P, list[_capability.Capability]]) -> Callable[P, list[Capability]]:
    """:func:`_one` for an evaluation of several actuator sets."""

    @functools.wraps(fn)
    def wrapper(*args: P.args, **kwargs: P.kwargs) -> list[Capability]:
        return [_as(Capability, c) for c in fn(*args, **kwargs)]

    return wrapper


#: :func:`pipeline.dce.capability.evaluate`, returning the API's :class:`Capability`: the DCE of
#: configurations q (N, n) [rad] (or one (n,)) for one actuator set (default: the robot's);
#: ``velocity=True`` by default adds ℂ; ``levels``, ``points`` and ``payload_capacity`` as in a run
#: config. Bad q (another length, NaN, inf) raises :class:`~pipeline.errors.InputError`.
evaluate = _one(_evaluate)
#: :func:`pipeline.dce.capability.evaluate_sets`, returning the API's :class:`Capability` per set
#: (the dynamics computed once, as the map does; each equals ``evaluate`` of its set).
evaluate_sets = _many(_evaluate_sets)


def check_trajectory(
    robot: Robot,
    t: np.ndarray,
    q: np.ndarray,
    qd: np.ndarray | None = None,
    qdd: np.ndarray | None = None,
    *,
    actuators: ActuatorSet | list[ActuatorSet] | None = None,
    payload: float | None = None,
    start_velocity: np.ndarray | None = None,
    end_velocity: np.ndarray | None = None,
    source: str = "trajectory",
) -> TrajectoryCheck:
    """Can the actuators execute this motion? Samples t (N,) [s], q (N, n) [rad or m], optional
    q̇ [rad/s], q̈ [rad/s²] (missing ones from the cubic spline of q: not-a-knot, or clamped with
    ``start_velocity``/``end_velocity``); ``actuators``: one set or a list (default: the robot's);
    ``payload`` [kg]: a point mass at the operational point. Returns a
    :class:`~pipeline.dce.trajectory.TrajectoryCheck` (``feasible``, ``sets``, ``summary()``,
    ``to_polars()``: one row per sample × set). Bad input raises :class:`~pipeline.errors.InputError`
    naming ``source``. The method and its limits: :mod:`pipeline.dce.trajectory`."""
    from pipeline.dce import trajectory as tr
    from pipeline.errors import InputError

    if actuators is None:
        actuators = robot.actuators
    sets = [actuators] if isinstance(actuators, ActuatorSet) else list(actuators)
    if not sets:
        raise InputError("expected at least one actuator set", "actuators")
    m = 0.0 if payload is None else float(payload)
    if not (np.isfinite(m) and m >= 0):
        raise InputError(f"expected a payload mass >= 0 kg, got {payload!r}", "payload")
    samples = tr.prepare(robot, t, q, qd, qdd, start_velocity=start_velocity, end_velocity=end_velocity, source=source)
    return _as(TrajectoryCheck, tr.check(robot, samples, sets, payload=m))


@dataclass(frozen=True)
class CheckResult:
    """What :func:`check_file` did: the check and the files it wrote (``out``: their folder)."""

    check: TrajectoryCheck
    out: Path
    files: list[Path]


def check_file(
    robot: str | Path,
    trajectory: str | Path,
    *,
    actuator_sets: list[str] | None = None,
    payload: float | None = None,
    out: str | Path | None = None,
    start_velocity: np.ndarray | None = None,
    end_velocity: np.ndarray | None = None,
    figure: bool = True,
    recording: bool = True,
) -> CheckResult:
    """``dcmap check``: read a trajectory file (CSV/Parquet: ``t`` [s], ``q1..qn``, optional
    ``qd1..qdn``, ``qdd1..qddn``, :mod:`pipeline.datasets.trajectory_io`), check it with the
    config's actuator sets (``actuator_sets``: names, default all) and write, under ``out``
    (default ``outputs/check/<robot>-<file stem>``): ``check/`` Parquet (one part per set, units
    in the field metadata) and ``check/summary.json``; with ``figure``, ``check.png``/``.svg``;
    with ``recording``, ``check.rrd``. Everything is validated before anything is written."""
    from pipeline.datasets.schema import dataset_metadata
    from pipeline.datasets.trajectory_io import read_trajectory, write_check

    cfg = load_config(robot)
    sets = [cfg.actuator_set(name) for name in actuator_sets] if actuator_sets else list(cfg.actuator_sets)
    t, q, qd, qdd = read_trajectory(trajectory, cfg.robot.n)
    res = check_trajectory(
        cfg.robot,
        t,
        q,
        qd,
        qdd,
        actuators=sets,
        payload=payload,
        start_velocity=start_velocity,
        end_velocity=end_velocity,
        source=str(trajectory),
    )
    target = Path(out) if out is not None else Path("outputs") / "check" / f"{cfg.robot.name}-{Path(trajectory).stem}"
    meta = dataset_metadata(cfg.robot.name, "check", "-", trajectory=str(trajectory), payload_kg=f"{res.payload:g}")
    files = write_check(res, target, meta)
    if figure:
        from pipeline.viz.check import check_figure

        files += check_figure(res, target / "check")
    if recording:
        from pipeline.viz.check import check_recording

        files.append(check_recording(res, target / "check.rrd"))
    return CheckResult(res, target, files)


@dataclass(frozen=True, repr=False)
class Run:
    """A map output (a local directory or an object-store prefix): its manifest and lazy Polars
    frames of its datasets (``stats`` is None until the stats stage has run). ``complete`` is False
    for an interrupted or running map. The parts are read by the storage layer
    (:func:`pipeline.datasets.storage.scan_parts`), as every command reads them."""

    path: Location
    manifest: Manifest

    def __repr__(self) -> str:
        m = self.manifest
        rows = (m.rows or {}).get("capability", "?")
        return f"Run({str(self.path)!r}, robot={m.robot!r}, status={m.status!r}, rows={rows})"

    @property
    def complete(self) -> bool:
        return self.manifest.complete

    def _scan(self, dataset: str) -> pl.LazyFrame | None:
        from pipeline.datasets.storage import scan_parts

        parts: list[Location] = sorted((self.path / dataset).glob("part-*.parquet"))
        return scan_parts(parts) if parts else None

    def _require(self, dataset: str) -> pl.LazyFrame:
        lf = self._scan(dataset)
        if lf is None:
            raise OutputError(f"no {dataset} parts (run `python -m pipeline map ROBOT` first)", str(self.path))
        return lf

    @property
    def capability(self) -> pl.LazyFrame:
        return self._require("capability")

    @property
    def dcc(self) -> pl.LazyFrame:
        return self._require("dcc")

    @property
    def stats(self) -> pl.LazyFrame | None:
        return self._scan("stats")


@dataclass(frozen=True)
class MapResult:
    """What :func:`run_map` did (``summary``: counts, flags, seconds) and where (``out``: a local
    directory or an object-store prefix)."""

    out: Location
    summary: Summary

    def open(self) -> Run:
        return open_run(self.out)


def open_run(out: str | Path | Location) -> Run:
    """The map output at ``out``: a directory, a ``file://``/``s3://``/``gs://``/``abfs://`` URL, or
    a built-in robot's name (its default ``outputs/<name>``)."""
    from pipeline.datasets.manifest import Manifest
    from pipeline.datasets.storage import default_out, out_location

    text = str(out)
    loc = out_location(out) if "://" in text or Path(text).is_dir() else default_out(text)
    man = Manifest.load(loc) if loc.is_dir() else None
    if man is None:
        raise OutputError("no map output here (manifest.json missing)", str(loc))
    return Run(loc, man)


def run_map(
    config: RunConfig | str | Path,
    out: str | Path | Location | None = None,
    *,
    scheduler: str | None = None,
    client: Any = None,
    workers: int | None = None,
    actuator_sets: list[str] | None = None,
    chunk: int | None = None,
    velocity: bool = True,
    columns: str = "full",
    overwrite: bool = False,
    progress: bool = False,
) -> MapResult:
    """Map a run configuration (object, built-in name or TOML path) to Parquet in ``out`` (a path or
    a ``file://``/``s3://``/``gs://``/``abfs://`` URL; default ``outputs/<robot>``); resumes a run
    of the same fingerprint, refuses to mix with another. A :class:`RunConfig` object is mapped as
    it is (edits made in memory included: they are in its fingerprint). ``client`` is a
    ``dask.distributed.Client`` to run on; else ``scheduler`` (processes | threads | sync |
    tcp://HOST:PORT, default processes) with ``workers`` local workers. ``dcmap map`` calls this."""
    from pipeline.datasets.storage import default_out, out_location
    from pipeline.errors import InputError
    from pipeline.jobs.mapping import MapOptions
    from pipeline.jobs.maps import run_map as _run_map

    cfg = config if isinstance(config, RunConfig) else load_config(config)
    if columns not in ("full", "summary"):
        raise InputError(f"expected full or summary, got {columns!r}", "--columns")
    if client is not None:
        scheduler = client.scheduler.address
    target = out_location(out) if out is not None else default_out(str(cfg.path))
    options = MapOptions(
        actuator_sets=actuator_sets,
        scheduler=scheduler or "processes",
        workers=workers,
        chunk=chunk,
        velocity=velocity,
        summary_columns=columns == "summary",
        overwrite=overwrite,
        progress=progress,
    )
    summary = _run_map(cfg, out=target, options=options)
    return MapResult(target, summary)


def hypersurface(
    out: str | Path | Run, *, config: str | Path | None = None, scheduler: str = "threads", workers: int | None = None
) -> pl.DataFrame:
    """Compute (or recompute) the statistical hypersurfaces of a finished map and return the
    ``stats`` dataset: one row per actuator set × ray (see ``pipeline schema``)."""
    from pipeline.datasets.storage import scan_parts
    from pipeline.jobs.stats import run_stats

    path = out.path if isinstance(out, Run) else open_run(out).path
    s = run_stats(str(path), str(config) if config else None, scheduler, workers)
    return scan_parts(sorted(s.path.glob("part-*.parquet"))).collect()


def select(
    config: RunConfig | str | Path, *, write: bool = False, out: str | Path | Location | None = None, **options: Any
) -> SelectionResult:
    """Actuator selection (seed 001 §3); ``options`` are those of
    :func:`pipeline.jobs.selection.run_selection`: ``method`` (heuristic | optimize), ``catalog``,
    ``points``, ``q`` [rad] or ``workspace=True`` (the config's grid) with ``mode``, ``scheduler``,
    ``workers``, ``client``. Returns the chosen method's result (``run_selection`` gives the
    heuristic start and the problem too). With ``write`` (or an ``out``), also writes what
    ``dcmap select`` writes (:func:`write_selection`)."""
    from pipeline.jobs.selection import run_selection

    cfg = config if isinstance(config, RunConfig) else load_config(config)
    sel = run_selection(cfg, **options)
    if write or out is not None:
        write_selection(sel, cfg, out=out)
    return sel.result


def write_selection(sel: Selection, cfg: RunConfig, *, out: str | Path | Location | None = None) -> list[Location]:
    """Write a selection as ``dcmap select`` does, under ``out`` (a directory or an object-store
    URL; default ``outputs/<robot>/selection``): ``<method>_<tag>.json`` (the report, with its
    provenance: the map's fingerprint and the settings) and ``<method>_<tag>.rrd`` (the Rerun
    recording, written first: the report is the selection's manifest, written last and naming it).
    Returns the two paths."""
    from pipeline import faults
    from pipeline.datasets import derived
    from pipeline.datasets.storage import default_out, out_location
    from pipeline.viz.recording import record_selection

    problem, optimised = sel.problem, sel.result if sel.method == "optimize" else None
    outdir = out_location(out) if out is not None else default_out(str(cfg.path)) / "selection"
    path = outdir / f"{sel.method}_{sel.tag}.json"
    doc = sel.to_dict()
    settings = {
        "method": sel.method,
        "mode": problem.mode,
        "catalog": str(sel.catalog.path),
        "points": [p.values.tolist() for p in problem.points],
        "q": problem.q.tolist() if problem.mode == "single" else None,
        "selection": cfg.written("selection"),
    }
    doc["provenance"] = derived.provenance(cfg.fingerprint(), settings, "select")
    derived.drop_output_manifest(path)  # the report is the selection's manifest: written last
    rrd = record_selection(
        outdir / f"{sel.method}_{sel.tag}.rrd",
        problem,
        sel.heuristic,
        optimised,
        stats=cfg.stats,
        source=str(cfg.path),
    )
    faults.at("select.before-report")
    derived.write_selection_report(path, doc, [rrd.path])
    return [path, rrd.path]


@dataclass(frozen=True)
class TaskspaceRun(Run):
    """A task-space map output (``[grid] kind = "task"``): :class:`Run`'s frames plus ``taskspace``
    (one row per target pose × IK branch) and ``voxels`` (one row per voxel × actuator set), lazy
    Polars frames (:mod:`pipeline.datasets.taskspace`)."""

    @property
    def taskspace(self) -> pl.LazyFrame:
        lf = self._scan("taskspace")
        if lf is None:
            raise OutputError("no taskspace parts: not a task-space map, or not mapped yet", str(self.path))
        return lf

    @property
    def voxels(self) -> pl.LazyFrame:
        lf = self._scan("voxels")
        if lf is None:
            raise OutputError("no voxels parts: not a task-space map, or not mapped yet", str(self.path))
        return lf


def taskspace_map(
    config: RunConfig | str | Path,
    out: str | Path | None = None,
    *,
    scheduler: str | None = None,
    actuator_sets: list[str] | None = None,
    chunk: int | None = None,
    overwrite: bool = False,
    progress: bool = False,
) -> TaskspaceRun:
    """Map a config with a task grid (``[grid] kind = "task"``) into ``out`` (default
    ``outputs/<robot>``; resumes, refuses to mix, like :func:`run_map`) and return its lazy frames:
    ``run.voxels.filter(pl.col("reachable_fraction") > 0.5).collect()``."""
    from pipeline.errors import ConfigError

    cfg = config if isinstance(config, RunConfig) else load_config(config)
    if cfg.grid.kind != "task":
        raise ConfigError(f'expected [grid] kind = "task", got {cfg.grid.kind!r}', str(cfg.path), "grid.kind")
    res = run_map(
        cfg, out, scheduler=scheduler, actuator_sets=actuator_sets, chunk=chunk, overwrite=overwrite, progress=progress
    )
    run = open_run(res.out)
    return TaskspaceRun(run.path, run.manifest)


def compare(
    out: str | Path,
    out2: str | Path | None = None,
    *,
    sets: tuple[str, str] | None = None,
    tolerance: float | None = None,
    write: bool = True,
    figures: bool = True,
) -> Comparison:
    """``dcmap compare``: two actuator sets of the run in ``out`` (``sets``, default its first
    two), or set A of ``out`` and B of ``out2`` (two runs of the same robot and grid), joined on
    ``config_id``. Returns a :class:`~pipeline.datasets.compare.Comparison`: ``frame`` (Polars,
    one row per configuration: ``Q_a``, ``Q_b``, ``Q_diff``, ``Q_ratio`` per quantity, the
    limiting actuators) and ``summary`` (``summary["quantities"]["alpha_pct"]["ratio"]["median"]``
    …). With ``write``, also writes ``out/compare/`` (and, with ``figures``, the hypersurface
    overlay and the ratio histogram). ``tolerance``: relative, default 0.01."""
    from pipeline.datasets.compare import TOLERANCE, compare_runs

    pair = (str(sets[0]), str(sets[1])) if sets else None
    second = None if out2 is None else str(out2)
    if write:
        from pipeline.viz.compare import run_compare

        return run_compare(str(out), second, sets=pair, tolerance=tolerance, figures=figures)[0]
    return compare_runs(str(out), second, sets=pair, tolerance=TOLERANCE if tolerance is None else tolerance)


def report(out: str | Path, *, allow_partial: bool = False) -> Path | str:
    """``dcmap report``: write ``out/report.html``, one self-contained HTML page of the run
    (:mod:`pipeline.viz.report`; ``out``: a robot name, an output directory or an object-store
    URL); returns its path (a URL string on an object store)."""
    from pipeline.viz.report import run_report

    path, _ = run_report(str(out), allow_partial=allow_partial)
    return path if isinstance(path, Path) else str(path)
