"""The Rerun recording of a map run: ``outputs/ROBOT/ROBOT.rrd`` (rerun-sdk 0.41, written offline).

Entity paths (SET = actuator set name; timeline ``config`` = config_id):

- ``robot/ROBOT/visual_geometries/LINK/visual_K`` (ROBOT: the URDF's robot name, e.g.
  ``robot/puma560/…``, ``robot/ur5/…``)  static: the URDF's visual geometry (meshes as
  Asset3D, primitives as Boxes3D / Cylinders3D / Ellipsoids3D) in the link's frame, loaded by
  Rerun's URDF support (:mod:`pipeline.viz.arm`)
- ``robot/frames/LINK``, ``robot/frames/PARENT/JOINT``  static, only when visual mesh files are
  missing: each link frame's axes and a line [m] from each link's origin to its child joints'
  origins (the kinematic frames drawn instead of the missing meshes; ``record`` says so in one note line)
- ``robot/joints/JOINT``               Transform3D (parent link frame -> child link frame): static for
  fixed joints; one row per recorded configuration for actuated joints (the arm's pose)
- ``robot/op_point``                   Points3D [m], per config: the operational point
- ``robot/worst/SET/{acc_lin,acc_ang,force,moment}``  Arrows3D, per config: the worst-case
  direction (unit vector in world axes, drawn 0.25 m long) from the operational point, coloured
  by the limiting actuator (tab10, actuator i = colour i - 1) and labelled ``SET acc_lin:
  actuator i (upper|lower)`` (seed 001 Fig. 4). No angular entities for robots without
  angular task rows.
- ``workspace/SET/alpha_pct``          Points3D [m], static: every operational point coloured by α [%] (seed 001 Fig. 6)
- ``workspace/SET/acc_lin_b``          Points3D [m], static: the same points coloured by ‖v̇‖_b [m/s²]
- ``workspace/SET/payload_max_CASE``  Points3D [m], static (maps with ``[payload_capacity]``): the
  same points coloured by m_max [kg] of hold / performance point CASE (viridis over its finite
  range, grey where no payload is feasible), labelled ``CASE m_max X kg`` (shown on hover)
- ``dcc/SET``                          LineStrips2D, per config: the DCC at rest, one strip per segment,
  coloured and labelled by its limiting actuator (seed 000 Fig. 4, 7c); coordinates
  (‖v̇‖ / ref_acc_lin, −‖ω̇‖ / ref_acc_ang) (the 2-D view's y axis points down, hence the sign).
  Without angular task rows: the interval [0, ‖v̇‖_b] on the x axis.
- ``dcc/axes``                         LineStrips2D, static: the two axes, labelled with their units and scales
- ``timeseries/{alpha_pct,acc_lin_b,acc_ang_b}/SET``  Scalars [%, m/s², rad/s²] over ``config``
- ``hypersurface/SET/{min,mean_minus_std,mean,mean_plus_std,max}``  Mesh3D, static: the
  statistical hypersurfaces (seed 001 Fig. 5), reference-scaled (axis i = p_i / ref_i)
- ``hypersurface/axes``                Arrows3D, static: unit axes labelled with symbol, reference and unit
- ``about``                            TextDocument, static: this list and the units

Every 3-D entity of the world declares the URDF root link as its ``CoordinateFrame``; the 3-D
view's target frame is that link. Layout (the default blueprint): the arm with its arrows and
the α-coloured workspace | the DCC of the current configuration | the time series | the
hypersurfaces.

Big maps: by default at most :data:`~pipeline.viz.sampling.DEFAULT_MAX_CONFIGS` configurations
go on the timeline (the worst and best per actuator set, then an even spread;
:func:`pipeline.viz.sampling.choose`); the workspace clouds always hold every configuration.
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from pipeline.datasets.derived import writes_output
from pipeline.datasets.runs import read_run, read_stats
from pipeline.datasets.storage import (
    Location,
    atomic_file,
    clean_dead_temps,
    out_location,
    read_columns,
    read_schema,
    reads_output,
    storage_errors,
)
from pipeline.errors import OutputError
from pipeline.model.collision_geometry import CollisionModel
from pipeline.model.config import load_config
from pipeline.model.robot import Robot
from pipeline.surfaces.settings import StatsConfig
from pipeline.viz.arm import Arm, load_arm, log_geometry, log_poses
from pipeline.viz.arrows import ARROW_LENGTH, OP_COLUMNS, WORST, arrow_columns, send_arrows, worst_labels, worst_rows
from pipeline.viz.blueprints import blueprint, selection_blueprint
from pipeline.viz.clouds import log_clouds, log_payload_cloud, payload_cloud, payload_label
from pipeline.viz.curves import DCC_COLUMNS, dcc_columns, log_dcc_axes
from pipeline.viz.hypersurfaces import STAT_COLORS, STAT_SURFACES, log_hypersurfaces, section_axes, surface_archetype
from pipeline.viz.palette import GREY, TAB10, actuator_colors, colormap
from pipeline.viz.sampling import DEFAULT_MAX_CONFIGS, Chooser, Sample
from pipeline.viz.scene import log_scene
from pipeline.viz.selection_recording import (
    SELECTION_COLORS,
    SELECTION_DOC,
    SELECTION_MIN_COLORS,
    SELECTION_SETS,
    record_selection,
    selection_distances,
)
from pipeline.viz.series import log_series_styles, send_series, series_names
from pipeline.viz.stream import RecordSummary, Stream, is_dcmap_recording, open_recording

if TYPE_CHECKING:
    import polars as pl
    import pyarrow as pa
    import rerun as rr

#: The stages' names, re-exported: ``from pipeline.viz.recording import X`` keeps working.
__all__ = [
    "ARROW_LENGTH",
    "BLOCK",
    "GREY",
    "SELECTION_COLORS",
    "SELECTION_DOC",
    "SELECTION_MIN_COLORS",
    "SELECTION_SETS",
    "STAT_COLORS",
    "STAT_SURFACES",
    "TAB10",
    "WORST",
    "RecordSummary",
    "actuator_colors",
    "blueprint",
    "can_open_viewer",
    "capability_parts",
    "colormap",
    "dcc_columns",
    "find_recording",
    "finish_recording",
    "local_recording",
    "payload_cloud",
    "payload_label",
    "read_recording",
    "record_selection",
    "run_record",
    "section_axes",
    "selection_blueprint",
    "selection_distances",
    "surface_archetype",
    "worst_labels",
]

BLOCK = 20_000  # configurations per send_columns call (bounds memory)
#: The capability columns of the first pass: the sampling choice (:class:`Chooser`: ``singular``,
#: α, ‖v̇‖_b, ‖ω̇‖_b) and the workspace clouds (the operational point, α, ‖v̇‖_b).
CLOUD_COLUMNS = ["config_id", "singular", *OP_COLUMNS, "alpha_pct", "acc_lin_max", "acc_ang_max"]
#: The capability columns of the second pass (each recorded configuration), besides the arrows'
#: (:func:`pipeline.viz.arrows.arrow_columns`) and the first set's joint values.
ROW_COLUMNS = ["config_id", *OP_COLUMNS, "alpha_pct", "acc_lin_max", "acc_ang_max"]


def capability_parts(out: Location) -> dict[str, dict[int, Location]]:
    """The capability parts of a map run: actuator set -> chunk index -> part, from the part names
    ``part-<set>-<chunk>.parquet`` (one listing)."""
    parts: dict[str, dict[int, Location]] = {}
    found: list[Location] = sorted((out / "capability").glob("part-*.parquet"))
    for p in found:
        set_name, _, chunk = p.stem[len("part-") :].rpartition("-")
        if set_name and chunk.isdigit():
            parts.setdefault(set_name, {})[int(chunk)] = p
    return parts


def _selected(config_id: np.ndarray, ids: np.ndarray) -> np.ndarray:
    """Boolean mask: which of ``config_id`` are in the sorted array ``ids``."""
    if len(ids) == 0:
        return np.zeros(len(config_id), dtype=bool)
    pos = np.minimum(np.searchsorted(ids, config_id), len(ids) - 1)
    return ids[pos] == config_id


def _frame(table: pa.Table, keep: np.ndarray | None = None, by: tuple[str, ...] = ("config_id",)) -> pl.DataFrame:
    """A polars frame of an Arrow table, the rows of ``keep`` only (a boolean mask), sorted by ``by``."""
    import polars as pl

    f = pl.from_arrow(table)
    assert isinstance(f, pl.DataFrame)
    if keep is not None:
        f = f.filter(pl.Series(keep))
    return f.sort(list(by))


@dataclass
class RecordPlan:
    """What a map recording is made of, read before it is written: the robot and its arm, the
    capability parts per actuator set (:func:`capability_parts`), the payload columns, the stats
    (frame and settings, or None) and the DCC view's reference scales [m/s², rad/s²]."""

    out: Location
    robot: Robot
    arm: Arm
    parts: dict[str, dict[int, Location]]
    payload: tuple[str, ...]
    st: pl.DataFrame | None
    scfg: StatsConfig | None
    ref_x: float
    ref_y: float
    #: the run's collision geometry and scene (drawn: pipeline.viz.scene), None without one
    collision: CollisionModel | None = None

    @property
    def sets(self) -> list[str]:
        return sorted(self.parts)

    @property
    def angular(self) -> bool:
        return self.robot.n_angular > 0

    @property
    def worst(self) -> list[tuple]:
        return worst_rows(self.angular)

    @property
    def qcols(self) -> list[str]:
        return [f"q{i}" for i in range(1, self.robot.n + 1)]


def record_plan(out: Location, robot: Robot, collision: CollisionModel | None = None) -> RecordPlan:
    """The :class:`RecordPlan` of the map run in ``out``."""
    parts = capability_parts(out)
    first_part = next(iter(parts[sorted(parts)[0]].values()))
    payload = tuple(n for n in read_schema(first_part).names if n.startswith("payload_max_"))
    st, scfg = read_stats(out) or (None, None)
    ref_x = scfg.reference.get("acc_lin", 10.0) if scfg else 10.0
    ref_y = scfg.reference.get("acc_ang", 100.0) if scfg else 100.0
    return RecordPlan(out, robot, load_arm(robot.description), parts, payload, st, scfg, ref_x, ref_y, collision)


@storage_errors
@reads_output
@writes_output("record")
def run_record(
    out: str | Location,
    path: str | Location | None = None,
    max_configs: int | None = DEFAULT_MAX_CONFIGS,
    allow_partial: bool = False,
) -> RecordSummary:
    """Write the recording of the map run (and its stats, if computed) in ``out``.

    Args:
        out: the map run's output location: a directory or an object-store URL
            (:func:`pipeline.datasets.storage.out_location`).
        path: the ``.rrd`` file, a path or an object-store URL (default ``out/<robot>.rrd``),
            written atomically (:func:`~pipeline.datasets.storage.atomic_file`: on an object store
            a local temporary file, uploaded when complete).
        max_configs: at most this many configurations on the ``config`` timeline
            (:func:`pipeline.viz.sampling.choose`); None records every configuration.
        allow_partial: record an incomplete map (else OutputError saying how complete it is).

    Memory is bounded by a part, not by the grid. A first pass (:func:`log_static`) reads, one
    actuator set at a time, only the columns of the sampling choice
    (:class:`pipeline.viz.sampling.Chooser`) and of the workspace clouds (which hold every
    configuration of the set: 3 coordinates [m] and the colouring values). A second pass
    (:func:`log_configs`) reads the parts one grid chunk at a time and sends the rows of the
    chosen configurations columnar (``send_columns``), at most :data:`BLOCK` at a time.
    Refuses stale stats and records its provenance (:mod:`pipeline.datasets.derived`). Raises
    OutputError when the file cannot be written. Visual meshes whose files cannot be found are left
    out and the kinematic frames drawn instead (``robot/frames/…``, :func:`pipeline.viz.arm.log_frames`);
    the summary's ``notes`` then say so in one line."""
    os.environ.setdefault("RUST_LOG", "off")  # before Rerun starts: its own log lines on a write failure, unless asked
    from pipeline.datasets import derived

    t0 = time.perf_counter()
    out = out_location(out)
    man = read_run(out, allow_partial)
    derived.require_fresh(out, man, [out / "stats"])
    inputs = derived.input_records(out, man, upstream=("stats",))
    cfg = load_config(*man.robot_config())
    robot = cfg.robot
    path = derived.named_output(path, out, ".rrd") if path else out / f"{robot.name}.rrd"
    plan = record_plan(out, robot, cfg.collision())
    stats_hash = (derived.read_provenance(out / "stats") or {}).get("settings_hash")
    prov = derived.provenance(man.fingerprint, {"max_configs": max_configs, "stats": stats_hash}, "record", inputs)
    # the run's `record` lock is held (writes_output); the file's manifest and journal lie beside it
    with derived.rewrite_locked(path.parent, path, prov, [path], "record", owned=is_dcmap_recording) as written:
        stream, sample = write_recording(plan, path, f"dcmap-{robot.name}-{man.fingerprint[:16]}", max_configs)
        written.append(path)
    notes = () if plan.arm.note is None else (plan.arm.note,)
    return RecordSummary(
        path, len(sample.ids), plan.sets, sorted(stream.entities), time.perf_counter() - t0, sample, notes
    )


def write_recording(
    plan: RecordPlan, path: Location, recording_id: str, max_configs: int | None
) -> tuple[Stream, Sample]:
    """Write the recording of ``plan`` to ``path`` atomically (:func:`~pipeline.datasets.storage.atomic_file`;
    the dead temporary files of a killed ``record`` removed first): the static entities
    (:func:`log_static`), then the chosen configurations (:func:`log_configs`). Returns the
    stream (its entities) and the sampling choice."""

    clean_dead_temps(path.parent, f".{path.name}.tmp-*")
    with atomic_file(path) as tmp:
        layout = blueprint(plan.sets, plan.arm.root, plan.st is not None, plan.payload)
        rec = open_recording(tmp, recording_id, path=path, blueprint=layout)
        stream = Stream(rec)
        sample = log_static(stream, plan, max_configs)
        log_configs(stream, plan, sample.ids)
        finish_recording(rec, path)
    return stream, sample


def read_clouds(parts: Iterable[Location], payload: tuple[str, ...], chooser: Chooser, set_name: str) -> pl.DataFrame:
    """The workspace cloud rows of one actuator set (a polars frame sorted by config_id: the
    operational point, α, ‖v̇‖_b and the ``payload`` columns), read part by part from ``parts``;
    each part is offered to ``chooser`` (the sampling choice) as it is read."""
    import polars as pl

    pieces = []
    for p in parts:
        coll = ["colliding"] if "colliding" in read_schema(p).names else []
        piece = _frame(read_columns(p, [*CLOUD_COLUMNS, *payload, *coll]))
        chooser.add(set_name, piece)  # the worst and best: not among the proven collisions
        pieces.append(piece.drop("singular", "acc_ang_max", *coll))
    return pl.concat(pieces).sort("config_id")


def log_static(stream: Stream, plan: RecordPlan, max_configs: int | None) -> Sample:
    """The static entities: the arm's geometry, then (first pass, one actuator set at a time) the
    workspace clouds and the series styles, then the DCC axes, the hypersurfaces, ``about`` and
    the world frame of every 3-D entity. Returns the sampling choice of ``max_configs``."""
    import rerun as rr

    stream.entities.update(log_geometry(stream.rec, plan.arm))
    stream.entities.update(log_scene(stream, plan.collision, plan.arm.root))
    chooser = Chooser()
    sets = plan.sets
    for s in sets:
        c = read_clouds(plan.parts[s].values(), plan.payload, chooser, s)
        pts = c.select(OP_COLUMNS).to_numpy()
        log_clouds(stream, s, pts, c["alpha_pct"].to_numpy(), c["acc_lin_max"].to_numpy())
        for pc in plan.payload:
            log_payload_cloud(stream, s, pts, pc, c[pc].to_list())
        del c, pts
        log_series_styles(stream, s, TAB10[sets.index(s) % 10], plan.angular)
    sample = chooser.sample(max_configs)
    log_dcc_axes(stream, plan.ref_x, plan.ref_y)
    if plan.st is not None:
        assert plan.scfg is not None  # read_stats returns both or neither
        log_hypersurfaces(stream, plan.st, plan.scfg, sets)
    stream.log("about", rr.TextDocument(__doc__ or "", media_type="text/markdown"), static=True)
    world = rr.CoordinateFrame(plan.arm.root)
    for e in [
        "robot/op_point",
        *[f"workspace/{s}/{k}" for s in sets for k in ("alpha_pct", "acc_lin_b", *plan.payload)],
        *[f"robot/worst/{s}/{w[0]}" for s in sets for w in plan.worst],
    ]:
        stream.rec.log(e, world, static=True)  # a frame is per entity: children do not inherit it
    return sample


def log_configs(stream: Stream, plan: RecordPlan, ids: np.ndarray) -> None:
    """Second pass, per configuration of ``ids`` (sorted), columnar: one grid chunk (a part per
    set) at a time, at most :data:`BLOCK` configurations per ``send_columns``
    (:func:`log_block`)."""
    from pipeline.jobs import progress

    stream.entities.update(["robot/op_point", *[f"robot/joints/{j}" for j in plan.robot.posed_joint_names]])
    for s in plan.sets:
        stream.entities.update(f"robot/worst/{s}/{name}" for name, *_ in plan.worst)
        stream.entities.update(f"timeseries/{k}/{s}" for k in series_names(plan.angular))
        stream.entities.add(f"dcc/{s}")
    pbar = progress.bar(len(ids), "cfg", "record")
    for k in sorted({k for by_chunk in plan.parts.values() for k in by_chunk}):
        done = np.zeros(0, dtype=np.int64)
        for si, s in enumerate(plan.sets):
            part = plan.parts[s].get(k)
            if part is None:
                continue
            cols = [*ROW_COLUMNS, *arrow_columns(plan.worst), *(plan.qcols if si == 0 else [])]
            table = read_columns(part, cols)
            keep = _selected(table.column("config_id").to_numpy(), ids)
            if not keep.any():
                continue
            c = _frame(table, keep)
            del table
            t_all = c["config_id"].to_numpy()
            done = np.union1d(done, t_all)
            segs = rest_segments(plan.out / "dcc" / part.name, t_all) if plan.angular else None
            for a in range(0, c.height, BLOCK):
                log_block(stream, plan, c.slice(a, BLOCK), segs, s, si)
        pbar.update(len(done))
    pbar.close()


def rest_segments(dcc_part: Location, config_ids: np.ndarray) -> pl.DataFrame:
    """The DCC segments at rest of the configurations ``config_ids`` (sorted) in one ``dcc`` part,
    sorted by (config_id, segment)."""
    import pyarrow.compute as pac

    dt = read_columns(dcc_part, DCC_COLUMNS)
    dkeep = _selected(dt.column("config_id").to_numpy(), config_ids)
    dkeep &= pac.equal(dt.column("level"), "rest").to_numpy()
    return _frame(dt, dkeep, ("config_id", "segment"))


def log_block(stream: Stream, plan: RecordPlan, cb: pl.DataFrame, segs: pl.DataFrame | None, s: str, si: int) -> None:
    """Send one block ``cb`` of capability rows of actuator set ``s`` (the ``si``-th): for the
    first set the arm's pose and the operational point, then the worst-case arrows, the series
    and the DCC at rest (``segs``: :func:`rest_segments`, None without angular rows)."""
    import rerun as rr

    t = cb["config_id"].to_numpy()
    if si == 0:
        log_poses(
            stream.rec, plan.arm, plan.robot.posed_joint_names, t, plan.robot.posed(cb.select(plan.qcols).to_numpy())
        )
        op = cb.select(OP_COLUMNS).to_numpy()
        stream.send(
            "robot/op_point",
            t,
            rr.Points3D.columns(
                positions=op, colors=np.tile((255, 220, 0), (len(op), 1)), radii=np.full(len(op), 0.02)
            ),
        )
    send_arrows(stream, s, cb, plan.worst)
    send_series(stream, s, cb, plan.angular)
    stream.send(f"dcc/{s}", t, dcc_columns(cb, segs, s, plan.angular, plan.ref_x, plan.ref_y, si))


def finish_recording(rec: rr.RecordingStream, path: Location) -> None:
    """Flush and close ``rec``; a writer that stopped (disk full, file size limit, file not
    writable: Rerun says only ``File-writer thread shut down prematurely``) is one OutputError
    line (exit 2) with the space left on the device."""
    import shutil

    try:
        rec.flush()
        rec.disconnect()
    except RuntimeError as exc:
        try:
            free = f"{shutil.disk_usage(Path(str(path)).parent).free / 2**20:.0f} MiB free on its device"
        except OSError:
            free = "free space unknown"
        raise OutputError(
            f"cannot write the recording: the writer stopped ({exc}; {free}): the disk is full, a file size limit "
            "was reached or the file is not writable; free some space and re-run `record`",
            str(path),
        ) from None


def read_recording(path: str | Path) -> dict[str, list]:
    """Entity path -> list of record batches, via Rerun's own 0.41 reader (rerun.chunk.RrdReader)."""
    from rerun.chunk import RrdReader

    out: dict[str, list] = {}
    for ch in RrdReader(str(path)).stream():
        out.setdefault(ch.entity_path, []).append(ch.to_record_batch())
    return out


def find_recording(out: Location, name: str) -> Location:
    """The recording of the map run in ``out`` (a directory or an object-store prefix):
    ``out/<name>.rrd``, else the first ``*.rrd`` there. OutputError (exit 2) when there is none,
    or when it was built from another map run (:func:`pipeline.datasets.derived.require_fresh`)."""
    from pipeline.datasets import derived
    from pipeline.datasets.manifest import Manifest

    rrd = out / f"{name}.rrd"
    if not rrd.is_file():
        found: list[Location] = sorted(out.glob("*.rrd")) if out.is_dir() else []
        if not found:
            raise OutputError("no recording; run `python -m pipeline record ROBOT` first", str(rrd))
        rrd = found[0]
    man = Manifest.load(out)
    if man is not None:
        derived.require_fresh(out, man, [rrd])
    return rrd


def local_recording(rrd: Location) -> Path:
    """A local file of the recording ``rrd`` for the Rerun viewer, which opens local files and
    http(s) URLs only: ``rrd`` itself, or for an object-store key a download to a new temporary
    directory (``dcmap-show-*``, left for the viewer, which outlives this process)."""
    import tempfile

    from pipeline.datasets.storage import ObjectPath, download

    if not isinstance(rrd, ObjectPath):
        return rrd
    return download(rrd, Path(tempfile.mkdtemp(prefix="dcmap-show-")) / rrd.name)


def can_open_viewer() -> bool:
    """True when a Rerun viewer window could be shown: macOS/Windows, or DISPLAY / WAYLAND_DISPLAY set."""
    import os
    import sys

    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
