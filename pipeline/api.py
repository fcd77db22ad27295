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

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pipeline.dce.capability import Capability
from pipeline.dce.capability import evaluate as _evaluate
from pipeline.dce.capability import evaluate_sets as _evaluate_sets
from pipeline.model.actuators import ActuatorSet
from pipeline.model.config import RunConfig
from pipeline.model.config import load_config as _load_config
from pipeline.model.levels import Level, PayloadCapacity, PerformancePoint
from pipeline.model.robot import Robot
from pipeline.model.robot import load_robot as _load_robot

if TYPE_CHECKING:
    import polars as pl

    from pipeline.datasets.compare import Comparison
    from pipeline.dce.trajectory import TrajectoryCheck
    from pipeline.jobs.mapping import Summary
    from pipeline.selection import SelectionResult


def load_robot(name_or_path: str | Path) -> Robot:
    """A built-in robot (``"puma560"``, ``"ur5"``, ...) or a robot spec TOML file."""
    return _load_robot(str(name_or_path))


def load_config(name_or_path: str | Path, config: str | Path | None = None) -> RunConfig:
    """The run configuration of a built-in robot or of a config TOML file (``config`` overrides
    the file, as ``--config`` does)."""
    return _load_config(str(name_or_path), config)


def evaluate(
    robot: Robot,
    q: np.ndarray,
    actuators: ActuatorSet | None = None,
    *,
    velocity: bool = False,
    levels: tuple[Level, ...] = (),
    points: tuple[PerformancePoint, ...] = (),
    payload_capacity: PayloadCapacity | None = None,
) -> Capability:
    """The DCE of configurations ``q`` (N, n) [rad] (or one (n,)) for one actuator set (default:
    the robot's). ``velocity=True`` adds ℂ; ``levels``, ``points`` and ``payload_capacity`` as in a
    run config (``cfg.levels``, ``cfg.points``, ``cfg.payload_capacity``). Use
    :meth:`Capability.to_polars` for the capability dataset's rows."""
    q = np.atleast_2d(np.asarray(q, dtype=float))
    return _evaluate(
        robot,
        q,
        actuators,
        velocity=velocity,
        levels=tuple(levels),
        points=tuple(points),
        payload_capacity=payload_capacity,
    )


def evaluate_sets(
    robot: Robot,
    q: np.ndarray,
    sets: list[ActuatorSet],
    *,
    velocity: bool = False,
    levels: tuple[Level, ...] = (),
    points: tuple[PerformancePoint, ...] = (),
    payload_capacity: PayloadCapacity | None = None,
) -> list[Capability]:
    """:func:`evaluate` for several actuator sets of the same configurations (e.g.
    ``[cfg.actuator_set(s.name) for s in cfg.actuator_sets]``), one :class:`Capability` per set, in
    order; the dynamics are computed once (as the map does). Each equals ``evaluate`` of its set."""
    q = np.atleast_2d(np.asarray(q, dtype=float))
    return _evaluate_sets(
        robot,
        q,
        list(sets),
        velocity=velocity,
        levels=tuple(levels),
        points=tuple(points),
        payload_capacity=payload_capacity,
    )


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
    return tr.check(robot, samples, sets, payload=m)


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


@dataclass(frozen=True)
class Run:
    """A map output: its manifest and lazy Polars frames of its datasets (``stats`` is None until
    the stats stage has run). ``complete`` is False for an interrupted or running map."""

    path: Path
    manifest: dict

    @property
    def complete(self) -> bool:
        return self.manifest.get("status") == "complete"

    def _scan(self, dataset: str) -> pl.LazyFrame | None:
        import polars as pl

        parts = sorted((self.path / dataset).glob("part-*.parquet"))
        return pl.scan_parquet([str(p) for p in parts]) if parts else None

    @property
    def capability(self) -> pl.LazyFrame:
        lf = self._scan("capability")
        if lf is None:
            raise FileNotFoundError(f"{self.path}: no capability parts")
        return lf

    @property
    def dcc(self) -> pl.LazyFrame:
        lf = self._scan("dcc")
        if lf is None:
            raise FileNotFoundError(f"{self.path}: no dcc parts")
        return lf

    @property
    def stats(self) -> pl.LazyFrame | None:
        return self._scan("stats")


@dataclass(frozen=True)
class MapResult:
    """What :func:`run_map` did (``summary``: counts, flags, seconds) and where (``out``)."""

    out: Path
    summary: Summary

    def open(self) -> Run:
        return open_run(self.out)


def open_run(out: str | Path) -> Run:
    """The map output in directory ``out`` (or a built-in robot's default ``outputs/<name>``)."""
    from pipeline.datasets.storage import default_out, read_manifest
    from pipeline.errors import OutputError

    path = Path(out)
    if not path.is_dir():
        path = default_out(str(out))
    man = read_manifest(path) if path.is_dir() else None
    if man is None:
        raise OutputError("no map output here (manifest.json missing)", str(path))
    return Run(path, man)


def run_map(
    config: RunConfig | str | Path,
    out: str | Path | None = None,
    *,
    scheduler: str | None = None,
    client: Any = None,
    actuator_sets: list[str] | None = None,
    chunk: int | None = None,
    velocity: bool = True,
    columns: str = "full",
    overwrite: bool = False,
    progress: bool = False,
) -> MapResult:
    """Map a run configuration (object, built-in name or TOML path) to Parquet in ``out`` (default
    ``outputs/<robot>``); resumes a run of the same fingerprint, refuses to mix with another.
    ``client`` is a ``dask.distributed.Client`` to run on; else ``scheduler`` (processes | threads
    | sync | tcp://HOST:PORT, default processes)."""
    from pipeline.datasets.storage import default_out
    from pipeline.errors import InputError
    from pipeline.jobs.mapping import run_map as _run_map

    cfg = config if isinstance(config, RunConfig) else load_config(config)
    if columns not in ("full", "summary"):
        raise InputError(f"expected full or summary, got {columns!r}", "columns")
    if client is not None:
        scheduler = client.scheduler.address
    target = Path(out) if out is not None else default_out(str(cfg.path))
    summary = _run_map(
        str(cfg.path),
        None,
        target,
        actuator_sets,
        scheduler or "processes",
        None,
        chunk,
        velocity,
        columns == "summary",
        overwrite,
        progress,
    )
    return MapResult(target, summary)


def hypersurface(
    out: str | Path | Run, *, config: str | Path | None = None, scheduler: str = "threads", workers: int | None = None
) -> pl.DataFrame:
    """Compute (or recompute) the statistical hypersurfaces of a finished map and return the
    ``stats`` dataset: one row per actuator set × ray (see ``pipeline schema``)."""
    import polars as pl

    from pipeline.jobs.stats import run_stats

    path = out.path if isinstance(out, Run) else open_run(out).path
    s = run_stats(path, str(config) if config else None, scheduler, workers)
    return pl.read_parquet(sorted(str(p) for p in s.path.glob("part-*.parquet")))


def select(
    config: RunConfig | str | Path,
    *,
    method: str = "heuristic",
    catalog: str | Path | None = None,
    points: tuple[PerformancePoint, ...] | None = None,
    q: np.ndarray | None = None,
    workspace: bool = False,
    mode: str | None = None,
    scheduler: str = "processes",
    client: Any = None,
) -> SelectionResult:
    """Actuator selection (seed 001 §3): ``heuristic`` or ``optimize``, at ``q`` [rad] or over the
    config's grid (``workspace=True``). Returns the chosen method's result; see
    :func:`pipeline.jobs.selection.run_selection` for the heuristic start and the problem too."""
    from pipeline.jobs.selection import run_selection

    cfg = config if isinstance(config, RunConfig) else load_config(config)
    return run_selection(
        cfg,
        method=method,
        catalog=catalog,
        points=points,
        q=q,
        workspace=workspace,
        mode=mode,
        scheduler=scheduler,
        client=client,
    ).result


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
