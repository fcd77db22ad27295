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

# The names the command line uses besides the workflows below are re-exported here (noqa: F401):
# the CLI imports only this module, pipeline.errors and its own helpers (tests/test_layers.py).
from pipeline import __version__ as version  # noqa: F401
from pipeline.datasets.compare_options import CompareOptions
from pipeline.dce import capability as _capability
from pipeline.dce import retime as _retime
from pipeline.dce import trajectory as _trajectory
from pipeline.dce.capability import evaluate as _evaluate
from pipeline.dce.capability import evaluate_sets as _evaluate_sets
from pipeline.errors import InputError, OutputError
from pipeline.jobs.interrupt import Interrupted  # noqa: F401
from pipeline.jobs.interrupt import installed as interrupt_handlers  # noqa: F401
from pipeline.jobs.progress import configure as configure_progress  # noqa: F401
from pipeline.jsonio import dumps  # noqa: F401
from pipeline.model.actuators import ActuatorSet
from pipeline.model.config import RunConfig, parse_numbers, parse_point_text  # noqa: F401
from pipeline.model.config import load_config as _load_config
from pipeline.model.levels import PerformancePoint
from pipeline.model.robot import Robot, robot_names  # noqa: F401
from pipeline.model.robot import load_robot as _load_robot
from pipeline.viz import DEFAULT_MAX_CONFIGS  # noqa: F401

P = ParamSpec("P")

_T = TypeVar("_T")

if TYPE_CHECKING:
    import polars as pl
    import pyarrow as pa

    from pipeline.datasets.compare import Comparison
    from pipeline.datasets.manifest import Manifest
    from pipeline.datasets.storage import Location
    from pipeline.datasets.target import Target
    from pipeline.jobs.init_urdf import InitResult
    from pipeline.jobs.inspect import Inspection
    from pipeline.jobs.maprun import Summary
    from pipeline.jobs.selection import Selection
    from pipeline.jobs.stats import StatsSummary
    from pipeline.selection import SelectionResult
    from pipeline.viz.figures import Figures
    from pipeline.viz.stream import RecordSummary


def _polars(table: pa.Table) -> pl.DataFrame:
    """An Arrow table of a dataset as a ``polars.DataFrame`` (Polars keeps no field metadata: the
    units are in the Arrow schema, in ``pipeline schema`` and in the README's tables)."""
    import polars as pl

    out = pl.from_arrow(table)
    assert isinstance(out, pl.DataFrame)
    return out


class _Dataset:
    """A result with one dataset: :meth:`to_arrow` (its rows, units in the field metadata) and
    :meth:`to_polars` (the same as a Polars frame)."""

    def to_arrow(self) -> pa.Table:
        raise NotImplementedError

    def to_polars(self) -> pl.DataFrame:
        """:meth:`to_arrow` as a ``polars.DataFrame`` (units: :meth:`to_arrow`'s schema)."""
        return _polars(self.to_arrow())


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
        return _polars(self.to_arrow(config_ids, summary=summary))


class TrajectoryCheck(_Dataset, _trajectory.TrajectoryCheck):
    """:class:`pipeline.dce.trajectory.TrajectoryCheck` with the dataset conversions
    (:func:`pipeline.datasets.tables.check_rows`)."""

    def to_arrow(self) -> pa.Table:
        """The ``check`` dataset: one row per sample × actuator set, units in the field metadata."""
        from pipeline.datasets.tables import check_rows

        return check_rows(self)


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
    q̇ [rad/s or m/s], q̈ [rad/s² or m/s²] (missing ones from the cubic spline of q: not-a-knot, or
    clamped with ``start_velocity``/``end_velocity``); ``actuators``: one set or a list (default:
    the robot's); ``payload`` [kg]: a point mass at the operational point. Returns a
    :class:`~pipeline.dce.trajectory.TrajectoryCheck` (``feasible``, ``sets``, ``summary()``: its
    ``units`` give each motor's N·m or N, ``to_polars()``: one row per sample × set). Bad input
    raises :class:`~pipeline.errors.InputError` naming ``source``. The method and its limits:
    :mod:`pipeline.dce.trajectory`."""
    from pipeline.dce import trajectory as tr
    from pipeline.errors import InputError

    if actuators is None:
        actuators = robot.actuators
    sets = [actuators] if isinstance(actuators, ActuatorSet) else list(actuators)
    if not sets:
        raise InputError("expected at least one actuator set", "actuators")
    m = tr.checked_payload(payload)
    samples = tr.prepare(robot, t, q, qd, qdd, start_velocity=start_velocity, end_velocity=end_velocity, source=source)
    return _as(TrajectoryCheck, tr.check(robot, samples, sets, payload=m))


@dataclass(frozen=True)
class CheckResult:
    """What :func:`check_file` did: the check and the files it wrote (``out``: their folder)."""

    check: TrajectoryCheck
    out: Path
    files: list[Path]
    #: note lines for stderr (visual meshes missing: the recording draws the kinematic frames)
    notes: tuple[str, ...] = ()


def _typed_velocity(v: np.ndarray | str | None, option: str, n: int) -> np.ndarray | None:
    """Joint velocities (n,) [rad/s, m/s] given as an array, or as typed after ``option``."""
    if not isinstance(v, str):
        return v
    return np.array(parse_numbers(v, option, n, "joint velocities", "(rad/s or m/s)"))


def check_file(
    robot: RunLike,
    trajectory: str | Path,
    *,
    actuator_sets: list[str] | None = None,
    payload: float | None = None,
    out: str | Path | None = None,
    start_velocity: np.ndarray | str | None = None,
    end_velocity: np.ndarray | str | None = None,
    figure: bool = True,
    recording: bool = True,
) -> CheckResult:
    """``dcmap check``: read a trajectory file (CSV/Parquet: ``t`` [s], ``q1..qn``, optional
    ``qd1..qdn``, ``qdd1..qddn``, :mod:`pipeline.datasets.trajectory_io`), check it with the
    config's actuator sets (``actuator_sets``: names, default all) and write, under ``out``
    (default ``outputs/check/<robot>-<file stem>``): ``check/`` Parquet (one part per set, units
    in the field metadata) and ``check/summary.json``; with ``figure``, ``check.png``/``.svg``;
    with ``recording``, ``check.rrd``. ``start_velocity``, ``end_velocity``: (n,) [rad/s, m/s],
    or as typed after ``--start-velocity`` ("v1,...,vn"). Everything is validated before anything
    is written."""
    from pipeline.datasets.schema import dataset_metadata
    from pipeline.datasets.trajectory_io import read_trajectory

    cfg = resolve_target(robot).load_config()
    start_velocity = _typed_velocity(start_velocity, "--start-velocity", cfg.robot.n)
    end_velocity = _typed_velocity(end_velocity, "--end-velocity", cfg.robot.n)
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
    from pipeline.viz.arm import mesh_note

    note = mesh_note(cfg.robot.description) if recording else None
    return CheckResult(res, target, files, () if note is None else (note,))


class Retime(_Dataset, _retime.Retime):
    """:class:`pipeline.dce.retime.Retime` (``cycle_time``, ``summary()``) with the dataset
    conversions (:func:`pipeline.datasets.retime_io.retime_table`)."""

    def to_arrow(self) -> pa.Table:
        """The ``retime`` dataset: one row per path stage, units in the field metadata."""
        from pipeline.datasets.retime_io import retime_table

        return retime_table(self)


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
    """The fastest these actuators can run the path of samples t (N,) [s], q (N, n) [rad, m for a
    prismatic joint]: its geometry (the cubic spline ``check`` uses) parameterised by joint-space
    arc length, retimed at ``stages`` stages under the motor torques (rotor inertia, Coriolis,
    gravity, ``payload`` [kg]), the speed–torque curves, the rotor and joint speed limits and
    optional joint acceleration limits ``acc_limit`` (n,) [rad/s², m/s² for a prismatic joint]
    (default: a config's ``[retime] acc_limit``). Boundary velocities:
    ``start_velocity``/``end_velocity`` (n,) [rad/s or m/s], else the ends of ``qd`` when given,
    else rest (``qd``, ``qdd`` enter only the uniform-scaling comparison: ``check`` of the input).
    ``actuators``: a set or a set name (default: the config's first set, or the robot's). Returns
    a :class:`Retime` (``cycle_time``, ``summary()``, ``to_polars()``). Bad input raises
    :class:`~pipeline.errors.InputError`; a path that cannot be run (a static overload)
    :class:`~pipeline.dce.retime.PathInfeasible`. The method: :mod:`pipeline.dce.retime`."""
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
    (:mod:`pipeline.datasets.retime_io`). ``acc_limit``: (n,) [rad/s² or m/s²] or the text of
    ``--acc-limit`` ("a1,...,an"). Nothing is written for bad input or a path that cannot be run."""
    from pipeline.jobs.retime import FileOptions
    from pipeline.jobs.retime import retime_file as _retime_file

    draw = None
    if figure:
        from pipeline.viz.retime import retime_figure

        draw = retime_figure
    cfg = resolve_target(config).load_config()
    res = _retime_file(cfg, trajectory, FileOptions(actuator_set, stages, payload, acc_limit, out), draw)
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
    #: note lines for stderr (visual meshes missing: the recording draws the kinematic frames)
    notes: tuple[str, ...] = ()

    def best(self, k: int = 10) -> pl.DataFrame:
        """The ``k`` best verified candidates, by decreasing margin; margins equal to 12 significant
        digits (a yaw about gravity changes no dynamics: such ties are common) in candidate order,
        so that the ranking does not depend on the last bits of a CPU's arithmetic."""
        import polars as pl

        ver = self.candidates.filter(pl.col("verified")).with_columns(pl.col("margin").round_sig_figs(12).alias("_m"))
        return ver.sort(["_m", "candidate"], descending=[True, False]).drop("_m").head(k)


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
    from pipeline.jobs.place import PlaceOptions, place_file

    draw = None
    if figure:
        from pipeline.viz.place import place_outputs

        draw = place_outputs
    cfg = resolve_target(config).load_config()
    run = place_file(cfg, task, PlaceOptions(actuator_set, out, branch_filter, top), draw)
    from pipeline.datasets.place_io import place_table
    from pipeline.datasets.schema import dataset_metadata

    frame = _polars(place_table(run.placement, dataset_metadata(run.cfg.robot.name, "place", "-")))  # as written
    from pipeline.viz.arm import mesh_note

    note = mesh_note(run.cfg.robot.description) if figure else None
    return PlaceResult(
        frame, run.feasible, run.reason, run.placement, run.out, run.files, () if note is None else (note,)
    )


def check_target(out: str | Path | None, robot: str, trajectory: str | Path) -> Path:
    """The folder ``check`` writes: ``out`` through the one input gate
    (:func:`pipeline.datasets.storage.out_location`: ``s3://caps/chk`` is never a local
    ``./s3:/caps/chk``); ``check`` writes a local folder only, so an object-store URL is refused
    with one line. Default ``outputs/check/<robot>-<TRAJ stem>``."""
    from pipeline.datasets.storage import local_out

    return local_out(out, "check", Path("outputs") / "check" / f"{robot}-{Path(trajectory).stem}")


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
    planned += ([target / "check.png", target / "check.svg"] if figure else []) + (
        [target / "check.rrd"] if recording else []
    )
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


if TYPE_CHECKING:
    #: What every API function that reads a run takes: a :class:`Run`, a resolved TARGET, a path
    #: (an output directory, a config file, a robot or run name) or a URL.
    RunLike = Run | Target | str | Path | Location


@dataclass(frozen=True)
class MapResult:
    """What :func:`run_map` did (``summary``: counts, flags, seconds) and where (``out``: a local
    directory or an object-store prefix)."""

    out: Location
    summary: Summary

    def open(self) -> Run:
        return open_run(self.out)


def resolve_target(target: RunLike, out: str | Path | Location | None = None) -> Target:
    """TARGET (a built-in robot, a run's name under outputs/, a config file, an output directory or
    a URL; a :class:`Run`: its output) resolved in the stated order of
    :mod:`pipeline.datasets.target`; ``out`` (``--out``) is the run's location when given."""
    from pipeline.datasets.target import Target, resolve_target

    if isinstance(target, Target) and out is None:
        return target
    if isinstance(target, Run):
        target = target.path
    elif isinstance(target, Target):
        target = target.given
    return resolve_target(target, out)


def default_out(robot: str | Path) -> Path:
    """``outputs/<name>`` of a built-in robot name or of a config file (its ``[robot] name``)."""
    from pipeline.datasets.storage import default_out as _default

    return _default(str(robot))


def where(target: RunLike, out: str | Path | Location | None = None) -> Location:
    """The output location of a run: a :class:`Run`'s, or TARGET's (:func:`resolve_target`)."""
    if isinstance(target, Run) and out is None:
        return target.path
    return resolve_target(target, out).out


def open_run(out: RunLike) -> Run:
    """The map output of ``out``: a :class:`Run`, a directory, a ``file://``/``s3://``/``gs://``/
    ``abfs://`` URL, a run's name under outputs/ or a built-in robot's name (its ``outputs/<name>``),
    or a config file (its ``outputs/<robot name>``)."""
    from pipeline.datasets.manifest import Manifest

    if isinstance(out, Run):
        return out
    loc = where(out)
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
    out: RunLike, *, config: str | Path | None = None, scheduler: str = "threads", workers: int | None = None
) -> pl.DataFrame:
    """Compute (or recompute) the statistical hypersurfaces of a finished map and return the
    ``stats`` dataset: one row per actuator set × ray (see ``pipeline schema``)."""
    from pipeline.datasets.storage import scan_parts

    s = compute_stats(open_run(out), config=config, scheduler=scheduler, workers=workers)
    return scan_parts(sorted(s.path.glob("part-*.parquet"))).collect()


def compute_stats(
    target: RunLike,
    *,
    out: str | Path | Location | None = None,
    config: str | Path | None = None,
    scheduler: str = "threads",
    workers: int | None = None,
    allow_partial: bool = False,
    include_colliding: bool = False,
) -> StatsSummary:
    """``dcmap stats``: write ``stats/`` (the statistical hypersurfaces) of the run of ``target``
    (``config``: a TOML whose ``[stats]`` table to use, default the run's); returns the summary
    (rows, sets, rays, parts, seconds, the rows excluded as singular, ``path``; ``colliding``: per
    set the configurations in proven collision left out, None when not checked or
    ``include_colliding``)."""
    from pipeline.jobs.stats import run_stats

    loc = where(target, out)
    cfg = str(config) if config else None
    return run_stats(loc, cfg, scheduler, workers, allow_partial=allow_partial, include_colliding=include_colliding)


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
    Returns the two paths. Holds the ``select`` lock of the folder while it writes
    (:func:`pipeline.datasets.derived.output_lock`)."""
    from pipeline.datasets import derived
    from pipeline.datasets.storage import default_out, out_location, storage_error

    outdir = out_location(out) if out is not None else default_out(str(cfg.path)) / "selection"
    try:
        outdir.mkdir(parents=True, exist_ok=True)
        with derived.output_lock(outdir, "select"):  # one writer per selection folder
            return _write_selection(sel, cfg, outdir)
    except OSError as exc:  # a full disk, a path taken: one line
        raise storage_error(exc, outdir) from None


def _write_selection(sel: Selection, cfg: RunConfig, outdir: Location) -> list[Location]:
    """The body of :func:`write_selection`, under its lock: through the derived-output protocol
    (:func:`pipeline.datasets.derived.rewrite_locked`), the report being the selection's manifest
    (:func:`pipeline.datasets.derived.write_selection_report`). Both files are journalled before
    either is written; a same-named file that is neither the previous dcmap report, nor listed
    in it, nor journalled by a ``select`` cut short is refused, untouched."""
    from pipeline import faults
    from pipeline.datasets import derived
    from pipeline.viz.recording import record_selection
    from pipeline.viz.stream import is_dcmap_recording

    problem, optimised = sel.problem, sel.result if sel.method == "optimize" else None
    path, rrd = outdir / f"{sel.method}_{sel.tag}.json", outdir / f"{sel.method}_{sel.tag}.rrd"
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
    report = functools.partial(derived.write_selection_report, path, doc)
    owned = is_dcmap_recording  # an older dcmap's selection recording (no report) is proven by its content
    with derived.rewrite_locked(
        outdir, path, doc["provenance"], [path, rrd], "select", manifest=report, owned=owned
    ) as written:
        written.append(
            record_selection(rrd, problem, sel.heuristic, optimised, stats=cfg.stats, source=str(cfg.path)).path
        )
        faults.at("select.before-report")
    return [path, *written]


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
    out: RunLike,
    out2: RunLike | None = None,
    *,
    sets: tuple[str, str] | None = None,
    tolerance: float | None = None,
    write: bool = True,
    figures: bool = True,
    allow_different_models: bool = False,
    include_colliding: bool = False,
) -> Comparison:
    """``dcmap compare``: two actuator sets of the run in ``out`` (``sets``, default its first
    two), or set A of ``out`` and B of ``out2`` (two runs of the same robot and grid), joined on
    ``config_id``. Returns a :class:`~pipeline.datasets.compare.Comparison`: ``frame`` (Polars,
    one row per configuration: ``Q_a``, ``Q_b``, ``Q_diff``, ``Q_ratio`` per quantity, the
    limiting actuators) and ``summary`` (``summary["quantities"]["alpha_pct"]["ratio"]["median"]``
    …). With ``write``, also writes ``out/compare/`` (and, with ``figures``, the hypersurface
    overlay and the ratio histogram). ``tolerance``: relative, default 0.01. Two runs must map the
    same robot model on the same grid, with the same q per ``config_id``;
    ``allow_different_models`` compares two models anyway, joined on q (``summary["joined_on"]``).
    Configurations in proven collision on either side (column ``colliding``) are left out, their
    count in ``summary["colliding_excluded"]``, unless ``include_colliding``. The options are one
    :class:`CompareOptions` record from here on."""
    from pipeline.datasets.compare import compare_runs

    opts = CompareOptions(sets, tolerance, allow_different_models, include_colliding)
    if write:
        return write_comparison(out, out2, opts, figures=figures)[0]
    return compare_runs(str(where(out)), None if out2 is None else str(where(out2)), opts)


def write_comparison(
    out: RunLike, out2: RunLike | None = None, opts: CompareOptions = CompareOptions(), *, figures: bool = True
) -> tuple[Comparison, list[Location], str | None]:
    """:func:`compare` with ``write``, as ``dcmap compare`` runs it: the workflow
    (:func:`pipeline.jobs.compare.run_compare`, as ``opts`` says) with the figures of
    :mod:`pipeline.viz.compare`; (comparison, files written, the overlay note or None)."""
    from pipeline.jobs.compare import run_compare
    from pipeline.viz.compare import write_compare_figures

    second = None if out2 is None else str(where(out2))
    return run_compare(str(where(out)), second, opts, write_figures=write_compare_figures if figures else None)


def report(out: RunLike, *, allow_partial: bool = False, include_colliding: bool = False) -> Path | str:
    """``dcmap report``: write ``out/report.html``, one self-contained HTML page of the run
    (:mod:`pipeline.jobs.report`, drawn by :mod:`pipeline.viz.report`; ``out``: a :class:`Run`, a
    robot or run name, a config file, an
    output directory or an object-store URL); returns its path (a URL string on an object store).
    Configurations in proven collision are left out unless ``include_colliding``."""
    path, _ = write_report(out, allow_partial=allow_partial, include_colliding=include_colliding)
    return path if isinstance(path, Path) else str(path)


def write_report(
    target: RunLike,
    *,
    out: str | Path | Location | None = None,
    allow_partial: bool = False,
    include_colliding: bool = False,
) -> tuple[Location, int]:
    """:func:`report` as ``dcmap report`` runs it: the workflow (:func:`pipeline.jobs.report.run_report`)
    with the page drawn by :func:`pipeline.viz.report.render_report`; (its location, the embedded
    figure count)."""
    from pipeline.jobs.report import run_report
    from pipeline.viz.report import render_report

    return run_report(where(target, out), allow_partial, render=render_report, include_colliding=include_colliding)


def record(
    target: RunLike,
    *,
    out: str | Path | Location | None = None,
    output: str | Location | None = None,
    max_configs: int | None = DEFAULT_MAX_CONFIGS,
    allow_partial: bool = False,
) -> RecordSummary:
    """``dcmap record``: the Rerun recording of the run (``output``, default ``OUT/<robot>.rrd``),
    at most ``max_configs`` configurations on the timeline (None: every one)."""
    from pipeline.viz.recording import run_record

    return run_record(where(target, out), output, max_configs, allow_partial=allow_partial)


def plot(
    target: RunLike,
    *,
    out: str | Path | Location | None = None,
    allow_partial: bool = False,
    include_colliding: bool = False,
) -> Figures:
    """``dcmap plot``: the figures (PNG + SVG) of the run in ``OUT/figures/``; the written files
    (a list; ``colliding_excluded``: the configurations in proven collision left out of the choice
    of the DCC configurations, None when not checked or ``include_colliding``)."""
    from pipeline.viz.figures import run_plot

    return run_plot(where(target, out), allow_partial=allow_partial, include_colliding=include_colliding)


def plot_configuration(
    target: RunLike, config_id: int, *, out: str | Path | Location | None = None, actuators: str | None = None
) -> list[Location]:
    """``dcmap plot --config-id K``: the arm of configuration K and its worst-case arrows
    (``actuators``: the set of the arrows, default the first) in ``OUT/figures/arm_<K>.png|svg``,
    added to the figures' own manifest (``figures/`` stays whole;
    :func:`pipeline.viz.pose.plot_configuration`)."""
    from pipeline.viz.pose import plot_configuration as _plot_configuration

    return _plot_configuration(where(target, out), config_id, actuators)


def describe_configuration(target: RunLike, config_id: int, *, out: str | Path | Location | None = None) -> str:
    """``dcmap show --config-id K``: configuration K's pose (deg, m) and, per actuator set, its
    capabilities (SI) and worst-case directions, as text."""
    from pipeline.viz.pose import describe, load_config_view

    return describe(load_config_view(where(target, out), config_id))


@dataclass(frozen=True)
class Recording:
    """Where a run's recording is (``path``: local or on an object store, ``remote``), and whether
    a Rerun viewer can open here (``viewer``: a display and the ``rerun`` executable)."""

    path: Location
    remote: bool
    viewer: bool


def find_recording(target: RunLike, *, out: str | Path | Location | None = None) -> Recording:
    """The recording ``OUT/<robot>.rrd`` of a run (refused when it records another map run)."""
    from pipeline.datasets.storage import ObjectPath
    from pipeline.viz.recording import can_open_viewer
    from pipeline.viz.recording import find_recording as _find

    t = resolve_target(target, out)
    rrd = _find(t.out, Path(t.robot).stem)
    return Recording(rrd, isinstance(rrd, ObjectPath), can_open_viewer())


def local_recording(rrd: Location) -> Path:
    """A local file of the recording ``rrd`` (an object-store one downloaded to a temporary file)."""
    from pipeline.viz.recording import local_recording as _local

    return _local(rrd)


def verify(target: RunLike, *, out: str | Path | Location | None = None) -> tuple[list[str], dict]:
    """``dcmap verify``: the problems of a run's output (parts, schema, row counts, keys, status,
    derived outputs) and a summary dict (``out``, ``robot``, ``parts``, ``rows``)."""
    from pipeline.datasets.verify import verify as _verify

    t = resolve_target(target, out)
    return _verify(t.robot if t.config is None else t.config, t.out)


def query(
    target: RunLike, sql: str, *, fmt: str = "table", output: str | Location | None = None, allow_partial: bool = False
) -> str:
    """``dcmap query``: ``sql`` (a SELECT over ``capability``, ``dcc`` and ``stats``, Polars SQL)
    over the run of ``target``, rendered as ``fmt`` (table, csv, json; parquet into ``output``)."""
    from pipeline.datasets.query import run_query

    return run_query(sql, str(where(target)), fmt, output, allow_partial=allow_partial)


def schema(target: RunLike = "puma560") -> str:
    """``dcmap schema``: the datasets' columns (name, type, unit, meaning) of a target's config as
    Markdown tables."""
    from pipeline.datasets.query import schema_markdown

    return schema_markdown(resolve_target(target).load_config())


def inspect(
    target: RunLike, q: np.ndarray | str, *, actuators: str | None = None, point: PerformancePoint | None = None
) -> Inspection:
    """``dcmap inspect``: every intermediate of one configuration q (n,) [rad] (or its text
    ``"q1,...,qn"``, as ``--q``) of the target's robot (A, g, J, G, E, DCE, DCC, α, ...; the
    payload capacity when the config has a ``[payload_capacity]`` table); ``actuators``: a set of
    the config (default: its first). The document names the set used and whether q is within the
    URDF joint limits; the warnings are the robot's and, when q is outside, one line saying so
    (:mod:`pipeline.jobs.inspect`)."""
    from pipeline.jobs.inspect import inspect_configuration

    cfg = resolve_target(target).load_config()
    qv = np.asarray(parse_numbers(q, "--q", cfg.robot.n) if isinstance(q, str) else q, dtype=float)
    return inspect_configuration(cfg, qv, actuators, point)


def voxel_figures(
    target: RunLike,
    *,
    out: str | Path | Location | None = None,
    aggregate: str = "acc_lin_max_mean",
    actuators: str | None = None,
    y: float | None = None,
    z: float | None = None,
    recording: bool = True,
) -> list[Location]:
    """``dcmap voxels``: heat maps of a voxel aggregate of a task-space map (x–z slice at ``y``,
    x–y slice at ``z``, m) and, with ``recording``, the voxel recording; the written files."""
    from pipeline.viz.taskspace import record_voxels, voxel_slices

    o = where(target, out)
    files = voxel_slices(o, aggregate, actuator_set=actuators, y=y, z=z)
    if recording:
        files.append(record_voxels(o, aggregate, actuator_set=actuators))
    return files


def recording_notes(target: RunLike, *, out: str | Path | Location | None = None) -> tuple[str, ...]:
    """The note lines of a recording of the map run's arm: one when visual mesh files are missing
    (the recording draws the kinematic frames instead, :func:`pipeline.viz.arm.mesh_note`), else none."""
    from pipeline.datasets.runs import read_run
    from pipeline.viz.arm import mesh_note

    man = read_run(where(target, out), True)
    note = mesh_note(load_config(*man.robot_config()).robot.description)
    return () if note is None else (note,)


def run_selection(config: RunConfig | str | Path, **options: Any) -> Selection:
    """:func:`pipeline.jobs.selection.run_selection` (what :func:`select` returns the result of):
    the heuristic start, the chosen method's result and the problem."""
    from pipeline.jobs.selection import run_selection as _run

    cfg = config if isinstance(config, RunConfig) else load_config(config)
    return _run(cfg, **options)


def parse_points_text(text: str, source: str = "--points") -> tuple[PerformancePoint, ...]:
    """``"vd,wd,F,M,v,w[,payload];..."`` (m/s², rad/s², N, N·m, m/s, rad/s, kg) -> points p1, p2, ..."""
    from pipeline.selection import parse_points_text as _parse

    return _parse(text, source)


def write_starter(robot: str, to: str | Path, force: bool = False) -> Path:
    """``dcmap init ROBOT --to FILE``: the annotated starter config of a built-in robot."""
    from pipeline.jobs.starter import write_starter as _write

    return _write(robot, Path(to), force)


def init_urdf(
    urdf: str,
    *,
    frame: str | None = None,
    to: Path | None = None,
    root: str | None = None,
    locks: tuple[tuple[str, float], ...] = (),
    free: tuple[str, ...] = (),
    samples: float | None = None,
    srdf: str | None = None,
    force: bool = False,
    repair_inertia: bool = False,
    rotor: str = "srdf",
    effort: tuple[float, ...] = (),
    max_speed: tuple[float, ...] = (),
    xacro_args: tuple[str, ...] = (),
    package_paths: tuple[str, ...] = (),
) -> InitResult:
    """``dcmap init --urdf FILE``: a complete config for any arm (:mod:`pipeline.jobs.init_urdf`;
    a ``.xacro`` file is expanded first with ``xacro_args`` NAME:=VALUE and ``package_paths``
    NAME=DIR, :mod:`pipeline.jobs.init_xacro`). ``repair_inertia``: repair invalid inertia tensors
    the chain depends on; ``rotor``: ``srdf`` or ``none``; ``effort`` (N·m, N for a prismatic
    joint) and ``max_speed`` (rad/s, m/s) fill chain joints whose URDF gives none (one value or one
    per chain joint). The result holds the file written, a summary line, the chain lines and the
    notes and warnings."""
    from pipeline.jobs.init_urdf import InitOptions, checked_samples, write_urdf_starter

    n = checked_samples(samples)
    opts = InitOptions(urdf, frame, to, root, locks, free, n, srdf, force, repair_inertia, rotor, effort, max_speed)
    from pipeline.jobs.init_xacro import is_xacro

    if is_xacro(urdf):
        from pipeline.jobs.init_xacro import write_xacro_starter

        return write_xacro_starter(opts, xacro_args, package_paths)
    return write_urdf_starter(opts)


def init_mjcf(
    mjcf: str,
    *,
    frame: str | None = None,
    to: Path | None = None,
    root: str | None = None,
    locks: tuple[tuple[str, float], ...] = (),
    free: tuple[str, ...] = (),
    samples: float | None = None,
    force: bool = False,
    repair_inertia: bool = False,
    effort: tuple[float, ...] = (),
    max_speed: tuple[float, ...] = (),
    no_velocity: bool = False,
) -> InitResult:
    """``dcmap init --mjcf FILE``: a config for an MJCF (MuJoCo) arm, written through an
    equivalent URDF beside it (:mod:`pipeline.jobs.init_mjcf`); ``max_speed`` (rad/s, m/s for a
    slide joint) is required, one value or one per joint of the file, unless ``no_velocity``: the
    config then maps without velocity terms (``[run] velocity = false``). The options and the result
    are those of :func:`init_urdf`."""
    from pipeline.jobs.init_mjcf import write_mjcf_starter
    from pipeline.jobs.init_urdf import InitOptions, checked_samples

    n = checked_samples(samples)
    opts = InitOptions(
        "", frame, to, root, locks, free, n, None, force, repair_inertia, effort=effort, no_velocity=no_velocity
    )
    return write_mjcf_starter(opts, mjcf, max_speed)


def comparison_markdown(
    original: ActuatorSet,
    heuristic: SelectionResult | None,
    optimised: SelectionResult | None = None,
    units: Sequence[str] = (),
) -> str:
    """The seed 001 Table 3 comparison of a selection (:func:`pipeline.selection.comparison_markdown`;
    ``units``: each motor's torque unit, N·m or N, from :attr:`pipeline.model.robot.Robot.motor_units`)."""
    from pipeline.selection import comparison_markdown as _table

    return _table(original, heuristic, optimised, units=units)
