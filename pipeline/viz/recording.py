"""The Rerun recording of a map run: ``outputs/ROBOT/ROBOT.rrd`` (rerun-sdk 0.41, written offline).

Entity paths (SET = actuator set name; timeline ``config`` = config_id):

- ``robot/ROBOT/visual_geometries/LINK/visual_K`` (ROBOT: the URDF's robot name, e.g.
  ``robot/puma560/…``, ``robot/ur5/…``)  static: the URDF's visual geometry (meshes as
  Asset3D, primitives as Boxes3D / Cylinders3D / Ellipsoids3D) in the link's frame, loaded by
  Rerun's URDF support (:mod:`pipeline.viz.arm`)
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
from dataclasses import dataclass
from pathlib import Path

import numpy as np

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
from pipeline.dce.capability import evaluate
from pipeline.errors import OutputError
from pipeline.model.config import load_config
from pipeline.model.levels import POINT_FIELDS
from pipeline.surfaces.moments import finalize, merge, partial_from
from pipeline.surfaces.rays import ray_directions, ray_distances, ray_points
from pipeline.surfaces.settings import (
    ACC_VEL,
    AXIS_SYMBOLS,
    AXIS_UNITS,
    StatsConfig,
    parse_stats_table,
)
from pipeline.viz.arm import load_arm, log_geometry, log_poses
from pipeline.viz.sampling import DEFAULT_MAX_CONFIGS, Chooser, Sample

STAT_SURFACES = ("min", "mean_minus_std", "mean", "mean_plus_std", "max")
STAT_COLORS = {
    "min": (220, 50, 47, 255),
    "mean_minus_std": (255, 160, 60, 110),
    "mean": (60, 160, 80, 255),
    "mean_plus_std": (90, 140, 255, 110),
    "max": (120, 120, 120, 70),
}
ARROW_LENGTH = 0.25  # m
TAB10 = np.array(
    [
        (31, 119, 180),
        (255, 127, 14),
        (44, 160, 44),
        (214, 39, 40),
        (148, 103, 189),
        (140, 86, 75),
        (227, 119, 194),
        (127, 127, 127),
        (188, 189, 34),
        (23, 190, 207),
    ],
    dtype=np.uint8,
)
GREY = np.array((160, 160, 160), dtype=np.uint8)
#: (entity name, direction column prefix, limiting-actuator column, bound column or None, angular?)
WORST = (
    ("acc_lin", "worst_acc_lin", "limiting_lin", "limiting_lin_bound", False),
    ("acc_ang", "worst_acc_ang", "limiting_ang", "limiting_ang_bound", True),
    ("force", "worst_force", "limiting_force", None, False),
    ("moment", "worst_moment", "limiting_moment", None, True),
)
BLOCK = 20_000  # configurations per send_columns call (bounds memory)


@dataclass
class RecordSummary:
    path: Location
    configs: int
    sets: list[str]
    entities: list[str]
    seconds: float
    sample: Sample | None = None


def actuator_colors(actuator: np.ndarray) -> np.ndarray:
    """(N, 3) uint8: tab10 colour of 1-based actuator i (colour i - 1), grey where null / 0."""
    a = np.nan_to_num(np.asarray(actuator, dtype=float), nan=0.0).astype(np.int64)
    return np.where((a > 0)[:, None], TAB10[(a - 1) % 10], GREY)


def colormap(values: np.ndarray, name: str = "viridis") -> np.ndarray:
    """RGBA uint8 (N, 4) of values scaled to their finite range."""
    import matplotlib

    v = np.asarray(values, dtype=float)
    fin = np.isfinite(v)
    lo, hi = (np.min(v[fin]), np.max(v[fin])) if fin.any() else (0.0, 1.0)
    t = np.where(fin, (v - lo) / (hi - lo) if hi > lo else 0.5, 0.0)
    return (matplotlib.colormaps[name](t) * 255).astype(np.uint8)


def worst_labels(c, set_name: str, name: str, lim: str, bnd: str | None):
    """``SET name: actuator i (bound)`` per row of ``c`` (``SET name: -`` when nothing limits)."""
    import polars as pl

    ok = pl.col(lim).is_not_null() & (pl.col(lim) > 0)
    txt = (
        pl.format(f"{set_name} {name}: actuator {{}} ({{}})", pl.col(lim), pl.col(bnd))
        if bnd
        else pl.format(f"{set_name} {name}: actuator {{}}", pl.col(lim))
    )
    return c.select(pl.when(ok).then(txt).otherwise(pl.lit(f"{set_name} {name}: -")).alias("l"))["l"].to_list()


def payload_label(case: str, v: float | None) -> str:
    return f"{case} m_max {v:.4g} kg" if v is not None else f"{case} m_max: no feasible payload"


def payload_cloud(pts: np.ndarray, values: list, case: str):
    """Points3D of a workspace cloud coloured by m_max [kg] (:func:`colormap`, grey where null)."""
    import rerun as rr

    v = np.array([np.nan if x is None else x for x in values], dtype=float)
    col = colormap(v)
    col[~np.isfinite(v)] = (*GREY, 255)
    return rr.Points3D(pts, colors=col, radii=0.008, labels=[payload_label(case, x) for x in values], show_labels=False)


def blueprint(sets: list[str], root: str, has_stats: bool, payload: tuple[str, ...] = ()):
    import rerun.blueprint as rrb

    s0 = sets[0]
    world = rrb.SpatialInformation(target_frame=root, show_axes=True)
    arm = rrb.Tabs(
        rrb.Spatial3DView(
            name="Arm, worst-case directions, workspace (alpha %)",
            origin="/",
            contents=["+ robot/**", f"+ workspace/{s0}/alpha_pct"],
            spatial_information=world,
        ),
        rrb.Spatial3DView(
            name="Arm, workspace (|v'|_b m/s^2)",
            origin="/",
            contents=["+ robot/**", f"+ workspace/{s0}/acc_lin_b"],
            spatial_information=world,
        ),
        *[
            rrb.Spatial3DView(
                name=f"Arm, workspace ({c} m_max kg)",
                origin="/",
                contents=["+ robot/**", f"+ workspace/{s0}/{c}"],
                spatial_information=world,
            )
            for c in payload
        ],
        *[
            rrb.Spatial3DView(
                name=f"workspace {s}", origin="/", contents=[f"+ workspace/{s}/**"], spatial_information=world
            )
            for s in sets[1:]
        ],
    )
    series = rrb.Vertical(
        rrb.TimeSeriesView(name="alpha [%]", origin="timeseries/alpha_pct"),
        rrb.TimeSeriesView(name="|v'|_b [m/s^2]", origin="timeseries/acc_lin_b"),
        rrb.TimeSeriesView(name="|w'|_b [rad/s^2]", origin="timeseries/acc_ang_b"),
    )
    right: list[rrb.Container | rrb.View] = [
        rrb.Spatial2DView(name="DCC at rest, current configuration (x: |v'|/ref, y: -|w'|/ref)", origin="dcc"),
        series,
    ]
    if has_stats:
        right.append(rrb.Spatial3DView(name="Statistical hypersurfaces", origin="hypersurface"))
    return rrb.Blueprint(
        rrb.Horizontal(arm, *right, column_shares=[4, 2, 2, 2][: 1 + len(right)]),
        rrb.TimePanel(state="expanded"),
        collapse_panels=False,
    )


def _finite(x: np.ndarray) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    fin = x[np.isfinite(x)]
    big = float(fin.max()) if fin.size else 0.0
    return np.nan_to_num(x, nan=0.0, posinf=big, neginf=0.0)


def section_axes(scfg):
    """Arrows3D: the unit axes of a hypersurface section, labelled ``symbol [x ref unit]``."""
    import rerun as rr

    k = len(scfg.section)
    labels = [f"{AXIS_SYMBOLS[a]} [x {scfg.reference[a]:g} {AXIS_UNITS[a]}]" for a in scfg.section]
    return rr.Arrows3D(
        vectors=np.eye(3)[:k] * 1.2, labels=labels, colors=[(200, 60, 60), (60, 200, 60), (60, 60, 200)][:k]
    )


def surface_archetype(dist: np.ndarray, dirs: np.ndarray, tris: np.ndarray, color, label: str):
    """A sampled hypersurface in reference-scaled coordinates: vertex r = dist[r] · dirs[r]
    (non-finite distances clipped by :func:`_finite`). 3 axes: Mesh3D over the ray lattice's
    triangles; 2 axes: one LineStrips3D in the z = 0 plane."""
    import rerun as rr

    r = _finite(dist)[:, None] * dirs
    if dirs.shape[1] == 3:
        return rr.Mesh3D(vertex_positions=r, triangle_indices=tris, albedo_factor=color)
    return rr.LineStrips3D([np.column_stack([r, np.zeros(len(r))])], colors=[color], labels=[label])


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


def _frame(table, keep: np.ndarray | None = None, by: tuple[str, ...] = ("config_id",)):
    """A polars frame of an Arrow table, the rows of ``keep`` only (a boolean mask), sorted by ``by``."""
    import polars as pl

    f = pl.from_arrow(table)
    assert isinstance(f, pl.DataFrame)
    if keep is not None:
        f = f.filter(pl.Series(keep))
    return f.sort(list(by))


@storage_errors
@reads_output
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

    Memory is bounded by a part, not by the grid. A first pass reads, one actuator set at a
    time, only the columns of the sampling choice (:class:`pipeline.viz.sampling.Chooser`) and
    of the workspace clouds (which hold every configuration of the set: 3 coordinates [m] and the
    colouring values). A second pass reads the parts one grid chunk at a time and sends the rows
    of the chosen configurations columnar (``send_columns``), at most :data:`BLOCK` at a time.
    Refuses stale stats and records its provenance (:mod:`pipeline.datasets.derived`). Raises
    OutputError when the file cannot be written and RobotSpecError when a visual mesh of the URDF
    cannot be found."""
    import polars as pl
    import pyarrow.compute as pac

    os.environ.setdefault("RUST_LOG", "off")  # before Rerun starts: its own log lines on a write failure, unless asked
    import rerun as rr

    from pipeline.datasets import derived
    from pipeline.jobs import progress

    t0 = time.perf_counter()
    out = out_location(out)
    man = read_run(out, allow_partial)
    derived.require_fresh(out, man, [out / "stats"])
    cfg = load_config(man["robot"], man["config"])
    robot = cfg.robot
    angular = robot.n_angular > 0
    path = out_location(path, "--output") if path else out / f"{robot.name}.rrd"
    qcols = [f"q{i}" for i in range(1, robot.n + 1)]
    worst = [w for w in WORST if angular or not w[4]]
    parts = capability_parts(out)
    sets = sorted(parts)
    first_part = next(iter(parts[sets[0]].values()))
    payload = tuple(n for n in read_schema(first_part).names if n.startswith("payload_max_"))
    cloud_cols = ["config_id", "singular", "op_x", "op_y", "op_z", "alpha_pct", "acc_lin_max", "acc_ang_max"]
    row_cols = [
        "config_id",
        "op_x",
        "op_y",
        "op_z",
        "alpha_pct",
        "acc_lin_max",
        "acc_ang_max",
        *[f"{w}_{ax}" for _, w, _, _, _ in worst for ax in "xyz"],
        *[c for _, _, lim, bnd, _ in worst for c in (lim, bnd) if c],
    ]
    dcc_cols = [
        "config_id",
        "level",
        "segment",
        "acc_lin_0",
        "acc_ang_0",
        "acc_lin_1",
        "acc_ang_1",
        "actuator",
        "bound",
    ]
    st, scfg = read_stats(out) or (None, None)
    ref_x = scfg.reference.get("acc_lin", 10.0) if scfg else 10.0
    ref_y = scfg.reference.get("acc_ang", 100.0) if scfg else 100.0
    arm = load_arm(robot.urdf)

    derived.drop_output_manifest(path)  # until the new one is written last: no recording
    clean_dead_temps(path.parent, f".{path.name}.tmp-*")
    with atomic_file(path) as tmp:
        try:
            rec = rr.RecordingStream(
                "dcmap", recording_id=f"dcmap-{robot.name}-{man.get('fingerprint', '')[:16]}", send_properties=False
            )
            rec.save(str(tmp), default_blueprint=blueprint(sets, arm.root, st is not None, payload))
        except OSError as exc:
            raise OutputError(f"cannot write the recording ({exc})", str(path)) from None
        entities: set[str] = set()
        world = rr.CoordinateFrame(arm.root)

        def log(p, obj, static=False):
            entities.add(p)
            rec.log(p, obj, static=static)

        def send(p, times, cols):
            entities.add(p)
            rec.send_columns(p, indexes=[rr.TimeColumn("config", sequence=times)], columns=cols)

        # static: arm geometry, workspace clouds, series styles, DCC axes, hypersurfaces, about;
        # first pass, one actuator set at a time: the clouds and the sampling choice
        entities.update(log_geometry(rec, arm))
        chooser = Chooser()
        for s in sets:
            pieces = []
            for p in parts[s].values():
                piece = _frame(read_columns(p, [*cloud_cols, *payload]))
                chooser.add(s, piece)
                pieces.append(piece.drop("singular", "acc_ang_max"))
            c = pl.concat(pieces).sort("config_id")
            del pieces
            pts = c.select("op_x", "op_y", "op_z").to_numpy()
            log(
                f"workspace/{s}/alpha_pct",
                rr.Points3D(pts, colors=colormap(c["alpha_pct"].to_numpy()), radii=0.008),
                static=True,
            )
            log(
                f"workspace/{s}/acc_lin_b",
                rr.Points3D(pts, colors=colormap(c["acc_lin_max"].to_numpy(), "plasma"), radii=0.008),
                static=True,
            )
            for pc in payload:
                log(f"workspace/{s}/{pc}", payload_cloud(pts, c[pc].to_list(), pc[12:]), static=True)
            del c, pts
            for name, unit in (("alpha_pct", "%"), ("acc_lin_b", "m/s^2"), ("acc_ang_b", "rad/s^2"))[
                : 3 if angular else 2
            ]:
                log(
                    f"timeseries/{name}/{s}",
                    rr.SeriesLines(names=f"{s} [{unit}]", colors=TAB10[sets.index(s) % 10]),
                    static=True,
                )
        sample = chooser.sample(max_configs)
        ids = sample.ids
        log(
            "dcc/axes",
            rr.LineStrips2D(
                [[[0.0, 0.0], [1.2, 0.0]], [[0.0, 0.0], [0.0, -1.2]]],
                colors=[(200, 200, 200)],
                labels=[f"|v'| [x {ref_x:g} m/s^2]", f"|w'| [x {ref_y:g} rad/s^2]"],
                radii=0.003,
            ),
            static=True,
        )
        if st is not None:
            assert scfg is not None  # read_stats returns both or neither
            _, tris = ray_directions(len(scfg.section), scfg.rays)
            log("hypersurface/axes", section_axes(scfg), static=True)
            for s in sets:
                ss = st.filter(pl.col("actuator_set") == s).sort("ray")
                if ss.height == 0:
                    continue
                d = ss.select([f"dir_{a}" for a in scfg.section]).to_numpy()
                for stat in STAT_SURFACES:
                    log(
                        f"hypersurface/{s}/{stat}",
                        surface_archetype(ss[f"dist_{stat}"].to_numpy(), d, tris, STAT_COLORS[stat], stat),
                        static=True,
                    )
        log("about", rr.TextDocument(__doc__ or "", media_type="text/markdown"), static=True)
        for e in [
            "robot/op_point",
            *[f"workspace/{s}/{k}" for s in sets for k in ("alpha_pct", "acc_lin_b", *payload)],
            *[f"robot/worst/{s}/{w[0]}" for s in sets for w in worst],
        ]:
            rec.log(e, world, static=True)  # a frame is per entity: children do not inherit it

        # second pass, per configuration, columnar: one grid chunk (a part per set) at a time
        entities.update(["robot/op_point", *[f"robot/joints/{j}" for j in robot.joint_names]])
        for s in sets:
            entities.update(f"robot/worst/{s}/{name}" for name, *_ in worst)
            entities.update(
                f"timeseries/{k}/{s}" for k in ("alpha_pct", "acc_lin_b", "acc_ang_b")[: 3 if angular else 2]
            )
            entities.add(f"dcc/{s}")
        pbar = progress.bar(len(ids), "cfg", "record")
        for k in sorted({k for by_chunk in parts.values() for k in by_chunk}):
            done = np.zeros(0, dtype=np.int64)
            for si, s in enumerate(sets):
                part = parts[s].get(k)
                if part is None:
                    continue
                table = read_columns(part, [*row_cols, *(qcols if si == 0 else [])])
                keep = _selected(table.column("config_id").to_numpy(), ids)
                if not keep.any():
                    continue
                c = _frame(table, keep)
                del table
                t_all = c["config_id"].to_numpy()
                done = np.union1d(done, t_all)
                segs = None
                if angular:
                    dt = read_columns(out / "dcc" / part.name, dcc_cols)
                    dkeep = _selected(dt.column("config_id").to_numpy(), t_all)
                    dkeep &= pac.equal(dt.column("level"), "rest").to_numpy()
                    segs = _frame(dt, dkeep, ("config_id", "segment"))
                    del dt
                for a in range(0, c.height, BLOCK):
                    cb = c.slice(a, BLOCK)
                    t = cb["config_id"].to_numpy()
                    if si == 0:
                        log_poses(rec, arm, robot.joint_names, t, cb.select(qcols).to_numpy())
                        op = cb.select("op_x", "op_y", "op_z").to_numpy()
                        send(
                            "robot/op_point",
                            t,
                            rr.Points3D.columns(
                                positions=op, colors=np.tile((255, 220, 0), (len(op), 1)), radii=np.full(len(op), 0.02)
                            ),
                        )
                    pos = cb.select("op_x", "op_y", "op_z").to_numpy()
                    for name, w, lim, bnd, _ in worst:
                        vec = np.nan_to_num(cb.select([f"{w}_{ax}" for ax in "xyz"]).to_numpy()) * ARROW_LENGTH
                        send(
                            f"robot/worst/{s}/{name}",
                            t,
                            rr.Arrows3D.columns(
                                vectors=vec,
                                origins=pos,
                                colors=actuator_colors(cb[lim].to_numpy()),
                                labels=worst_labels(cb, s, name, lim, bnd),
                            ),
                        )
                    send(f"timeseries/alpha_pct/{s}", t, rr.Scalars.columns(scalars=cb["alpha_pct"].to_numpy()))
                    send(f"timeseries/acc_lin_b/{s}", t, rr.Scalars.columns(scalars=cb["acc_lin_max"].to_numpy()))
                    if angular:
                        send(
                            f"timeseries/acc_ang_b/{s}",
                            t,
                            rr.Scalars.columns(scalars=np.nan_to_num(cb["acc_ang_max"].to_numpy())),
                        )
                    send(f"dcc/{s}", t, dcc_columns(cb, segs, s, angular, ref_x, ref_y, si))
            pbar.update(len(done))
        pbar.close()
        finish_recording(rec, path)
    derived.write_output_manifest(
        out,
        path,
        derived.provenance(
            man,
            {"max_configs": max_configs, "stats": (derived.read_provenance(out / "stats") or {}).get("settings_hash")},
            "record",
        ),
        [path],
    )
    return RecordSummary(path, len(ids), sets, sorted(entities), time.perf_counter() - t0, sample)


def finish_recording(rec, path: Location) -> None:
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


def dcc_columns(c, d, set_name: str, angular: bool, ref_x: float, ref_y: float, si: int):
    """LineStrips2D columns of the DCC at rest of the rows of ``c`` (one config each, sorted):
    the segments of ``d`` (sorted by config_id, segment), or without angular rows the interval
    [0, ‖v̇‖_b / ref_x] on the x axis, coloured by the limiting actuator."""
    import polars as pl
    import rerun as rr

    t = c["config_id"].to_numpy()
    radius = 0.006 if si == 0 else 0.003
    if not angular:
        x = c["acc_lin_max"].to_numpy() / ref_x
        strips = np.zeros((len(t), 2, 2))
        strips[:, 1, 0] = x
        lim = c["limiting_lin"].to_numpy()
        labels = worst_labels(c, set_name, "|v'|_b", "limiting_lin", "limiting_lin_bound")
        return rr.LineStrips2D.columns(
            # rerun's LineStrip2DArrayLike admits float32 arrays only; it converts float64 ones
            strips=strips,  # type: ignore[arg-type]
            colors=actuator_colors(lim),
            labels=labels,
            radii=np.full(len(t), radius),
        )
    d = d.filter(pl.col("config_id").is_between(int(t[0]), int(t[-1])) & pl.col("config_id").is_in(t.tolist()))
    cid = d["config_id"].to_numpy()
    lengths = np.searchsorted(cid, t, side="right") - np.searchsorted(cid, t, side="left")
    seg = np.stack(
        [
            d["acc_lin_0"].to_numpy() / ref_x,
            -d["acc_ang_0"].to_numpy() / ref_y,
            d["acc_lin_1"].to_numpy() / ref_x,
            -d["acc_ang_1"].to_numpy() / ref_y,
        ],
        axis=1,
    ).reshape(-1, 2, 2)
    labels = d.select(pl.format(f"{set_name}: A{{}} {{}}", pl.col("actuator"), pl.col("bound")).alias("l"))[
        "l"
    ].to_list()
    return rr.LineStrips2D.columns(
        strips=seg, colors=actuator_colors(d["actuator"].to_numpy()), labels=labels, radii=np.full(len(seg), radius)
    ).partition(lengths)


# ---------------------------------------------------------------------------------------------
# The recording of an actuator selection (``select``): outputs/ROBOT/selection/<method>_<tag>.rrd

SELECTION_SETS = ("original", "heuristic", "optimized")
SELECTION_COLORS = {
    "original": (150, 150, 150, 120),
    "heuristic": (255, 140, 30, 200),
    "optimized": (60, 120, 255, 200),
}
SELECTION_MIN_COLORS = {"original": (90, 90, 90, 90), "heuristic": (200, 60, 20, 140), "optimized": (30, 50, 180, 140)}

SELECTION_DOC = """# Actuator selection: capability surfaces before and after (seed 001 Fig. 8-10)

Entity paths (all static; coordinates are reference-scaled, axis i = p_i / ref_i, exactly as
``hypersurface/...`` of the map recording):

- `selection/surface/original`   Mesh3D: the Dynamic Capability Hypersurface section with the robot's own actuators
- `selection/surface/heuristic`  Mesh3D: the same with the heuristic's actuators (seed 001 §3.1)
- `selection/surface/optimized`  Mesh3D: the same with the optimised actuators (method optimize only, §3.2)
- `selection/surface/SET/min`    Mesh3D: the minimum surface over the configurations (workspace mode `all` only)
- `selection/points`             Points3D: the performance points p_i / ref_i, labelled with their SI values and α
- `selection/axes`               Arrows3D: unit axes labelled with symbol, reference magnitude and unit
- `about`                        TextDocument: this text

A surface vertex along ray u (unit vector in the scaled coordinates) is s(u)·u, s(u) the
performance-point scale of the SI direction (u_i ref_i) (:func:`pipeline.jobs.stats.ray_distances`).
Single mode: the surface of the selection's configuration. Workspace modes: the mean surface over
the configurations (weights of the selection, eq. 18) and, for mode `all`, also the minimum surface;
as in ``stats/``, singular configurations are left out and a ray that never binds (+inf) is drawn at
the largest finite distance. A point whose direction lies in the section is on the single-mode
surface exactly when its α is 1 (inside when α > 1). Points with components outside the section are
drawn by their in-section components (their label says so).
"""


def selection_distances(problem, actuators, scfg, block: int = 256) -> dict[str, np.ndarray]:
    """Surface distances (R,) per ray of ``scfg`` for one actuator set over a selection problem.

    Single mode: ``{"surface": s}`` (zeros at a singular configuration when the section has an
    acceleration or velocity axis). Workspace modes: ``{"mean", "min"}`` over the configurations with
    the problem's weights, via :func:`pipeline.jobs.stats.partial_from` / :func:`~pipeline.jobs.stats.finalize`
    (singular configurations excluded, as in ``stats``), evaluated ``block`` configurations at a time."""

    _, P, _ = ray_points(scfg)
    needs_vel = bool(np.any(P[:, 4:] > 0))
    exclude = bool(set(scfg.section) & ACC_VEL)
    q, w = problem.q, problem.weights
    if problem.mode == "single":
        cap = evaluate(problem.robot, q, actuators, velocity=needs_vel)
        d = ray_distances(cap, P)[0]
        if exclude and bool(cap.dce.singular[0]):
            d = np.zeros_like(d)
        return {"surface": d}
    total = None
    for a in range(0, len(q), block):
        qb, wb = q[a : a + block], w[a : a + block]
        cap = evaluate(problem.robot, qb, actuators, velocity=needs_vel)
        keep = ~cap.dce.singular if exclude else np.ones(len(qb), dtype=bool)
        dist = ray_distances(cap, P)[keep] if keep.any() else np.zeros((0, len(P)))
        part = partial_from(dist, wb[keep], np.arange(a, a + len(qb))[keep], int((~keep).sum()))
        total = part if total is None else merge(total, part)
    assert total is not None  # a Problem has at least one configuration (its weights sum to > 0)
    st = finalize(total, ())
    return {"mean": st["mean"], "min": st["min"]}


def selection_blueprint():
    import rerun.blueprint as rrb

    return rrb.Blueprint(
        rrb.Spatial3DView(
            name="Capability surfaces: original / heuristic / optimised (x: |v'|/ref, y: |w'|/ref, z: |v|/ref)",
            origin="selection",
        ),
        rrb.TimePanel(state="collapsed"),
        collapse_panels=False,
    )


def record_selection(
    path: str | Location, problem, heuristic, optimized=None, *, stats=None, source: str = "config", original=None
) -> RecordSummary:
    """Write the Rerun recording (0.41, offline) of an actuator selection to ``path``.

    Args:
        path: the ``.rrd`` file, a path or an object-store URL (conventionally next to the JSON:
            ``<method>_<tag>.rrd``).
        problem: the :class:`pipeline.selection.Problem` that was solved (robot, q, points, mode, weights).
        heuristic: the heuristic's :class:`~pipeline.selection.SelectionResult` (its ``.actuators``).
        optimized: the optimiser's result, or None (method heuristic).
        stats: the section, reference magnitudes and rays: a :class:`pipeline.jobs.stats.StatsConfig`, or
            the raw ``[stats]`` table of the run config (None = defaults), validated by
            :func:`pipeline.jobs.stats.parse_stats_table`.
        source: where ``stats`` came from (for error messages).
        original: the "before" actuators (default: the robot's own).

    Entity paths: see :data:`SELECTION_DOC` (also logged as ``about``). Raises OutputError when the
    file cannot be written."""
    import time

    import rerun as rr

    t0 = time.perf_counter()
    robot = problem.robot
    scfg = stats if isinstance(stats, StatsConfig) else parse_stats_table(stats, source, robot.n_angular > 0)
    path = out_location(path)
    dirs, tris = ray_directions(len(scfg.section), scfg.rays)
    sets = [("original", original or robot.actuators), ("heuristic", heuristic.actuators)]
    if optimized is not None:
        sets.append(("optimized", optimized.actuators))
    surfaces = {name: selection_distances(problem, acts, scfg) for name, acts in sets}

    clean_dead_temps(path.parent, f".{path.name}.tmp-*")
    with atomic_file(path) as tmp:
        try:
            rec = rr.RecordingStream(
                "dcmap", recording_id=f"dcmap-select-{robot.name}-{path.stem}", send_properties=False
            )
            rec.save(str(tmp), default_blueprint=selection_blueprint())
        except OSError as exc:
            raise OutputError(f"cannot write the selection recording ({exc})", str(path)) from None
        entities: list[str] = []

        def log(p, obj):
            entities.append(p)
            rec.log(p, obj, static=True)

        log("selection/axes", section_axes(scfg))
        for name, _ in sets:
            d = surfaces[name]
            main = d["surface"] if problem.mode == "single" else d["mean"]
            log(f"selection/surface/{name}", surface_archetype(main, dirs, tris, SELECTION_COLORS[name], name))
            if problem.mode == "all":
                log(
                    f"selection/surface/{name}/min",
                    surface_archetype(d["min"], dirs, tris, SELECTION_MIN_COLORS[name], f"{name} min"),
                )

        idx = [POINT_FIELDS.index(a) for a in scfg.section]
        pos, labels = [], []
        alphas = [("original", heuristic.alpha_before), ("heuristic", heuristic.alpha_after)]
        if optimized is not None:
            alphas.append(("optimized", optimized.alpha_after))
        for i, p in enumerate(problem.points):
            v = p.values
            x = np.zeros(3)
            x[: len(idx)] = [v[k] / scfg.reference[a] for k, a in zip(idx, scfg.section)]
            pos.append(x)
            inside = [f"{AXIS_SYMBOLS[a]} {v[k]:g} {AXIS_UNITS[a]}" for k, a in zip(idx, scfg.section) if v[k]]
            off = [
                f"{AXIS_SYMBOLS[a]} {v[k]:g} {AXIS_UNITS[a]}"
                for k, a in enumerate(POINT_FIELDS)
                if k not in idx and v[k]
            ]
            lab = f"{p.name}: " + (", ".join(inside) or "0")
            if off:
                lab += " (off-section, not drawn: " + ", ".join(off) + ")"
            lab += "; alpha " + ", ".join(f"{n} {float(a[i]):.3g}" for n, a in alphas)
            labels.append(lab)
        log(
            "selection/points",
            rr.Points3D(
                np.array(pos).reshape(-1, 3), labels=labels, colors=[(255, 230, 0)], radii=0.02, show_labels=True
            ),
        )

        where = (
            "q = [" + ", ".join(f"{x:.4g}" for x in problem.q[0]) + "] rad"
            if problem.mode == "single"
            else f"workspace: {len(problem.q)} configurations, mode {problem.mode}"
        )
        info = [
            "\n## This recording\n",
            f"- robot: {robot.name}; {where}; method: {'optimize' if optimized is not None else 'heuristic'}",
            "- section: "
            + ", ".join(f"{AXIS_SYMBOLS[a]} / {scfg.reference[a]:g} {AXIS_UNITS[a]}" for a in scfg.section),
            f"- rays: {len(dirs)} (requested {scfg.rays}), triangles: {len(tris)}",
        ]
        for name, acts in sets:
            info.append(f"- {name} peak torques [N*m]: " + ", ".join(f"{t:.4g}" for t in acts.peak_torque))
        log("about", rr.TextDocument(SELECTION_DOC + "\n".join(info) + "\n", media_type="text/markdown"))
        rec.flush()
        rec.disconnect()
    return RecordSummary(path, len(problem.q), [n for n, _ in sets], sorted(entities), time.perf_counter() - t0)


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
    from pipeline.datasets.storage import read_manifest

    rrd = out / f"{name}.rrd"
    if not rrd.is_file():
        found: list[Location] = sorted(out.glob("*.rrd")) if out.is_dir() else []
        if not found:
            raise OutputError("no recording; run `python -m pipeline record ROBOT` first", str(rrd))
        rrd = found[0]
    man = read_manifest(out)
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
