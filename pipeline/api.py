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
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any, ParamSpec, TypeVar

import numpy as np

from pipeline.dce import capability as _capability
from pipeline.dce import retime as _retime
from pipeline.dce import trajectory as _trajectory
from pipeline.dce.capability import evaluate as _evaluate
from pipeline.dce.capability import evaluate_sets as _evaluate_sets
from pipeline.errors import InputError, OutputError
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
    from pipeline.jobs.inspect import Inspection
    from pipeline.jobs.maprun import Summary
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
    from pipeline.model.urdf_load import MAX_MASS

    if not (np.isfinite(m) and 0 <= m <= MAX_MASS):
        raise InputError(f"expected a payload mass from 0 to {MAX_MASS:g} kg, got {payload!r}", "payload")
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
    from pipeline.datasets.trajectory_io import read_trajectory

    cfg = load_config(robot)
    target = check_target(out, cfg.robot.name, trajectory)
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
    meta = dataset_metadata(cfg.robot.name, "check", "-", trajectory=str(trajectory), payload_kg=f"{res.payload:g}")
    files = _write_check(res, cfg, target, meta, trajectory, figure=figure, recording=recording)
    return CheckResult(res, target, files)


class Retime(_retime.Retime):
    """:class:`pipeline.dce.retime.Retime` (``cycle_time``, ``summary()``) with the dataset
    conversions (:func:`pipeline.datasets.retime_io.retime_table`)."""

    def to_arrow(self) -> pa.Table:
        """The ``retime`` dataset: one row per path stage, units in the field metadata."""
        from pipeline.datasets.retime_io import retime_table

        return retime_table(self)

    def to_polars(self) -> pl.DataFrame:
        """:meth:`to_arrow` as a ``polars.DataFrame`` (units: :meth:`to_arrow`'s schema)."""
        import polars as pl

        out = pl.from_arrow(self.to_arrow())
        assert isinstance(out, pl.DataFrame)
        return out


def retime(
    config: RunConfig | Robot | str | Path,
    t: np.ndarray,
    q: np.ndarray,
    qd: np.ndarray | None = None,
    qdd: np.ndarray | None = None,
    *,
    actuators: ActuatorSet | str | None = None,
    stages: int = 1000,
    payload: float | None = None,
    acc_limit: np.ndarray | None = None,
    start_velocity: np.ndarray | None = None,
    end_velocity: np.ndarray | None = None,
    source: str = "trajectory",
) -> Retime:
    """The fastest these actuators can run the path of samples t (N,) [s], q (N, n) [rad]: its
    geometry (the cubic spline ``check`` uses) parameterised by joint-space arc length, retimed at
    ``stages`` stages under the motor torques (rotor inertia, Coriolis, gravity, ``payload`` [kg]),
    the speed–torque curves, the rotor and joint speed limits and optional joint acceleration
    limits ``acc_limit`` (n,) [rad/s²] (default: a config's ``[retime] acc_limit``). Boundary
    velocities: ``start_velocity``/``end_velocity`` (n,) [rad/s], else the ends of ``qd`` when
    given, else rest (``qd``, ``qdd`` enter only the uniform-scaling comparison: ``check`` of the
    input). ``actuators``: a set or a set name (default: the config's first set, or
    the robot's). Returns a :class:`Retime` (``cycle_time``, ``summary()``, ``to_polars()``). Bad
    input raises :class:`~pipeline.errors.InputError`; a path that cannot be run (a static
    overload) :class:`~pipeline.dce.retime.PathInfeasible`. The method: :mod:`pipeline.dce.retime`."""
    from pipeline.jobs.retime import config_acc_limit

    cfg = config if isinstance(config, RunConfig) else None
    if isinstance(config, (str, Path)):
        cfg = load_config(config)
    robot = cfg.robot if cfg is not None else config
    assert isinstance(robot, Robot)
    if isinstance(actuators, str):
        if cfg is None:
            raise InputError("an actuator set name needs a config, not a Robot", "actuators")
        actuators = cfg.actuator_set(actuators)
    acts = actuators or (cfg.actuator_sets[0] if cfg is not None else robot.actuators)
    if acc_limit is None and cfg is not None:
        acc_limit = config_acc_limit(cfg)
    m = 0.0 if payload is None else float(payload)
    opts = _retime.Options(stages, m, acc_limit, start_velocity, end_velocity)
    return _as(Retime, _retime.retime_trajectory(robot, t, q, qd, qdd, acts, opts, source=source))


@dataclass(frozen=True)
class RetimeResult:
    """What :func:`retime_file` did: the retime and the files it wrote (``out``: their folder)."""

    retime: Retime
    out: Path
    files: list[Path]


def retime_file(
    config: str | Path,
    trajectory: str | Path,
    *,
    actuator_set: str | None = None,
    stages: int = 1000,
    payload: float | None = None,
    acc_limit: np.ndarray | str | None = None,
    out: str | Path | None = None,
    figure: bool = True,
) -> RetimeResult:
    """``dcmap retime``: read a trajectory file (as ``check`` does), retime its path
    (:func:`retime`) and write, under ``out`` (default ``outputs/retime/<robot>-<file stem>``),
    ``retime/`` Parquet (one row per stage), ``retime/summary.json``, ``retimed.csv`` (check's
    format) and with ``figure`` ``retime.png``/``.svg``: one derived output with its manifest
    (:mod:`pipeline.datasets.retime_io`). ``acc_limit``: (n,) [rad/s²] or the text of
    ``--acc-limit`` ("a1,...,an"). Nothing is written for bad input or a path that cannot be run."""
    from pipeline.jobs.retime import FileOptions
    from pipeline.jobs.retime import retime_file as _retime_file

    draw = None
    if figure:
        from pipeline.viz.retime import retime_figure

        draw = retime_figure
    res = _retime_file(config, trajectory, FileOptions(actuator_set, stages, payload, acc_limit, out), draw)
    return RetimeResult(_as(Retime, res.retime), res.out, res.files)
@dataclass(frozen=True)
class PlaceResult:
    """What :func:`place` did: ``candidates``, the ``place/`` rows (one per candidate base pose,
    units in :func:`pipeline.datasets.schema.place_columns`); ``feasible`` (some candidate reaches
    every pose with margin >= 1) and else ``reason`` (one line naming the limiting pose and
    actuator); the search (``placement``: arrays, the best base's branches, timings), the folder
    and the files written."""

    candidates: pl.DataFrame
    feasible: bool
    reason: str
    placement: Any
    out: Path
    files: list[Path]

    def best(self, k: int = 10) -> pl.DataFrame:
        """The ``k`` best verified candidates, by decreasing margin."""
        import polars as pl

        ver = self.candidates.filter(pl.col("verified"))
        return ver.sort(["margin", "candidate"], descending=[True, False]).head(k)


def place(
    config: str | Path,
    task: str | Path,
    *,
    actuator_set: str | None = None,
    out: str | Path | None = None,
    figure: bool = True,
    branch_filter: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
    top: int = 10,
) -> PlaceResult:
    """``dcmap place``: where to put the robot so that it reaches every task pose of ``task`` (CSV
    or Parquet: x, y, z [m], qx, qy, qz, qw, optional requirements; :mod:`pipeline.datasets.place_io`)
    and meets its requirement there, over the config's ``[place]`` candidates
    (:mod:`pipeline.model.place`; the search: :mod:`pipeline.dce.place`). Writes, under ``out``
    (default ``outputs/place/<robot>-<task stem>``), ``place/`` Parquet and with ``figure`` the
    heat map ``place/place.png``/``.svg`` and the recording ``place/place.rrd``, one derived output with its
    manifest. ``branch_filter(q (S, n), bases (S, 4)) -> (S,) bool`` drops IK branches (a
    collision check). The ``top`` best are verified (exact). Nothing is written for bad input."""
    import polars as pl

    from pipeline.jobs.place import PlaceOptions, place_file

    draw = None
    if figure:
        from pipeline.viz.place import place_outputs

        draw = place_outputs
    run = place_file(config, task, PlaceOptions(actuator_set, out, branch_filter, top), draw)
    from pipeline.datasets.place_io import place_table
    from pipeline.datasets.schema import dataset_metadata

    frame = pl.from_arrow(place_table(run.placement, dataset_metadata(run.cfg.robot.name, "place", "-")))
    assert isinstance(frame, pl.DataFrame)
    return PlaceResult(frame, run.feasible, run.reason, run.placement, run.out, run.files)


def check_target(out: str | Path | None, robot: str, trajectory: str | Path) -> Path:
    """The folder ``check`` writes: ``out`` through the one input gate
    (:func:`pipeline.datasets.storage.out_location`: ``s3://caps/chk`` is never a local
    ``./s3:/caps/chk``); ``check`` writes a local folder only, so an object-store URL is refused
    with one line. Default ``outputs/check/<robot>-<TRAJ stem>``."""
    from pipeline.datasets.storage import out_location

    if out is None:
        return Path("outputs") / "check" / f"{robot}-{Path(trajectory).stem}"
    loc = out_location(out)
    if not isinstance(loc, Path):
        raise OutputError(
            "check writes a local folder; give a local --out (then copy it to the store)", str(loc), "--out"
        )
    return loc


def _write_check(
    res: _trajectory.TrajectoryCheck,
    cfg: RunConfig,
    target: Path,
    meta: dict[str, str],
    trajectory: str | Path,
    *,
    figure: bool,
    recording: bool,
) -> list[Path]:
    """Write a check's outputs through the derived-output protocol
    (:func:`pipeline.datasets.derived.rewrite_output`): locked, nothing foreign touched, the old
    check removed first, the manifest ``check/provenance.json`` last; returns the files."""
    from pipeline.datasets import derived
    from pipeline.datasets.storage import file_crc32
    from pipeline.datasets.trajectory_io import check_files, write_check

    settings = {
        "trajectory": str(trajectory),
        "trajectory_crc32": file_crc32(Path(trajectory)),
        "sets": [c.actuators.name for c in res.sets],
        "payload": res.payload,
        "figure": figure,
        "recording": recording,
    }
    planned = check_files(res, target)
    planned += [target / "check.png", target / "check.svg", target / "check.rrd"] if figure or recording else []
    prov = derived.provenance(cfg.fingerprint(), settings, "check")
    with derived.rewrite_output(target, target / "check", prov, planned, "check") as files:
        files += write_check(res, target, meta)
        if figure:
            from pipeline.viz.check import check_figure

            files += check_figure(res, target / "check")
        if recording:
            from pipeline.viz.check import check_recording

            files.append(check_recording(res, target / "check.rrd"))
    return [Path(str(f)) for f in files]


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
    yes: bool = False,
) -> MapResult:
    """Map a run configuration (object, built-in name or TOML path) to Parquet in ``out`` (a path or
    a ``file://``/``s3://``/``gs://``/``abfs://`` URL; default ``outputs/<robot>``); resumes a run
    of the same fingerprint, refuses to mix with another. A :class:`RunConfig` object is mapped as
    it is (edits made in memory included: they are in its fingerprint). ``client`` is a
    ``dask.distributed.Client`` to run on; else ``scheduler`` (processes | threads | sync |
    tcp://HOST:PORT, default processes) with ``workers`` local workers. ``yes``: map even above the
    estimate's memory or time limits (:func:`pipeline.datasets.plan.require_affordable`).
    ``dcmap map`` calls this."""
    from pipeline.datasets.storage import default_out, out_location
    from pipeline.errors import InputError
    from pipeline.jobs.maprun import MapOptions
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
    summary = _run_map(cfg, out=target, options=options, yes=yes)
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
        "selection": cfg.raw.get("selection"),
    }
    doc["provenance"] = derived.provenance(cfg.fingerprint(), settings, "select")
    derived.drop_output_manifest(path)  # the report is the selection's manifest: written last
    rrd = record_selection(
        outdir / f"{sel.method}_{sel.tag}.rrd",
        problem,
        sel.heuristic,
        optimised,
        stats=cfg.raw.get("stats"),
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
    allow_different_models: bool = False,
) -> Comparison:
    """``dcmap compare``: two actuator sets of the run in ``out`` (``sets``, default its first
    two), or set A of ``out`` and B of ``out2`` (two runs of the same robot and grid), joined on
    ``config_id``. Returns a :class:`~pipeline.datasets.compare.Comparison`: ``frame`` (Polars,
    one row per configuration: ``Q_a``, ``Q_b``, ``Q_diff``, ``Q_ratio`` per quantity, the
    limiting actuators) and ``summary`` (``summary["quantities"]["alpha_pct"]["ratio"]["median"]``
    …). With ``write``, also writes ``out/compare/`` (and, with ``figures``, the hypersurface
    overlay and the ratio histogram). ``tolerance``: relative, default 0.01. Two runs must map the
    same robot model on the same grid, with the same q per ``config_id``;
    ``allow_different_models`` compares two models anyway, joined on q (``summary["joined_on"]``)."""
    from pipeline.datasets.compare import TOLERANCE, compare_runs

    pair = (str(sets[0]), str(sets[1])) if sets else None
    second = None if out2 is None else str(out2)
    if write:
        return write_comparison(
            out, out2, sets=pair, tolerance=tolerance, figures=figures, allow_different_models=allow_different_models
        )[0]
    tol = TOLERANCE if tolerance is None else tolerance
    return compare_runs(str(out), second, sets=pair, tolerance=tol, allow_different_models=allow_different_models)


def write_comparison(
    out: str | Path,
    out2: str | Path | None = None,
    *,
    sets: tuple[str, str] | None = None,
    tolerance: float | None = None,
    figures: bool = True,
    allow_different_models: bool = False,
) -> tuple[Comparison, list[Location], str | None]:
    """:func:`compare` with ``write``, as ``dcmap compare`` runs it: the workflow
    (:func:`pipeline.jobs.compare.run_compare`) with the figures of :mod:`pipeline.viz.compare`;
    (comparison, files written, the overlay note or None)."""
    from pipeline.jobs.compare import run_compare
    from pipeline.viz.compare import write_compare_figures

    pair = (str(sets[0]), str(sets[1])) if sets else None
    second = None if out2 is None else str(out2)
    draw = write_compare_figures if figures else None
    return run_compare(
        str(out),
        second,
        sets=pair,
        tolerance=tolerance,
        write_figures=draw,
        allow_different_models=allow_different_models,
    )


def inspect(
    robot: str | Path, q: Sequence[float] | np.ndarray, *, actuators: str | None = None, point: str | None = None
) -> Inspection:
    """``dcmap inspect``: every intermediate of configuration ``q`` (n,) [rad] of ``robot``, with
    the config's actuator set ``actuators`` (default: its first) and an optional ``point``
    (``"vd,wd,F,M,v,w[,kg]"``): the JSON document (its ``actuator_set``, ``within_limits`` and
    ``outside_limits`` fields) and the warning lines (:mod:`pipeline.jobs.inspect`)."""
    from pipeline.jobs.inspect import inspect_configuration

    return inspect_configuration(str(robot), np.asarray(q, dtype=float), actuators, point)


def report(out: str | Path, *, allow_partial: bool = False) -> Path | str:
    """``dcmap report``: write ``out/report.html``, one self-contained HTML page of the run
    (:mod:`pipeline.jobs.report`, drawn by :mod:`pipeline.viz.report`; ``out``: a robot name, an
    output directory or an object-store URL); returns its path (a URL string on an object store)."""
    path, _ = write_report(out, allow_partial=allow_partial)
    return path if isinstance(path, Path) else str(path)


def write_report(out: str | Path | Location, *, allow_partial: bool = False) -> tuple[Location, int]:
    """:func:`report` as ``dcmap report`` runs it: the workflow (:func:`pipeline.jobs.report.run_report`)
    with the page drawn by :func:`pipeline.viz.report.render_report`; (its path, the embedded figure count)."""
    from pipeline.jobs.report import run_report
    from pipeline.viz.report import render_report

    return run_report(out if not isinstance(out, Path) else str(out), allow_partial, render=render_report)
