"""Pictures of a task-space map (``voxels/``, :mod:`pipeline.datasets.taskspace`).

- :func:`voxel_slices`: heat maps of one voxel aggregate on the x–z slice at a given y and the
  x–y slice at a given z (the voxel layer nearest to it), colour bar in the column's unit,
  unreachable voxels blank; ``figures/taskspace_<aggregate>_<set>_xz_y<…>.png|svg``.
- :func:`record_voxels`: a Rerun recording ``<robot>_taskspace.rrd``: the voxel cloud coloured by
  the aggregate (grey: no orientation reachable), and on the ``voxel`` timeline (one step per
  reachable voxel, by ``voxel_id``) the arm posed at that voxel's best branch
  (``best_config_id``) and the voxel highlighted: select a step to see it.

Both record their provenance (the map's fingerprint) like ``plot`` and ``record``
(:mod:`pipeline.datasets.derived`).
"""

from __future__ import annotations

from types import ModuleType
from typing import TYPE_CHECKING

import numpy as np

from pipeline.datasets import derived
from pipeline.datasets.storage import Location, atomic_file, out_location, storage_errors
from pipeline.errors import OutputError
from pipeline.viz.palette import MISSING, colormap
from pipeline.viz.stream import open_recording

if TYPE_CHECKING:
    import polars as pl
    from matplotlib.figure import Figure

    from pipeline.datasets.manifest import Manifest
    from pipeline.model.robot import Robot
    from pipeline.viz.arm import Arm


def _voxels(out: Location, aggregate: str, actuator_set: str | None) -> tuple[pl.DataFrame, str, str, Manifest]:
    """(voxels frame of one set, the set, the aggregate's unit, the manifest)."""
    import polars as pl
    import pyarrow.parquet as pq

    man, _ = derived.require_complete(out)
    if not man.is_task_map:
        raise OutputError("not a task-space map (its [grid] kind is not 'task')", str(out), "manifest.json")
    parts = sorted((out / "voxels").glob("part-*.parquet"))
    schema = pq.read_schema(str(parts[0]))
    if aggregate not in schema.names:
        opts = [n for n in schema.names if n.endswith(("_min", "_mean")) or n == "reachable_fraction"]
        raise OutputError(
            f"unknown aggregate {aggregate!r}; expected one of {', '.join(opts)}", str(out), "--aggregate"
        )
    unit = (schema.field(aggregate).metadata or {}).get(b"unit", b"-").decode()
    df = pl.read_parquet([str(p) for p in parts])
    sets = man.actuator_sets or sorted(set(df["actuator_set"]))
    s = actuator_set or sets[0]
    if s not in sets:
        raise OutputError(f"unknown actuator set {s!r}; expected one of {', '.join(sets)}", str(out), "--actuators")
    return df.filter(pl.col("actuator_set") == s), s, unit, man


def _layer(values: np.ndarray, want: float | None) -> float:
    """The voxel coordinate nearest ``want`` (default: the middle layer)."""
    u = np.unique(values)
    return float(u[len(u) // 2] if want is None else u[np.argmin(np.abs(u - want))])


def _heat(plt: ModuleType, df: pl.DataFrame, a: str, b: str, aggregate: str, unit: str, title: str) -> Figure:
    xs, ys = np.unique(df[a].to_numpy()), np.unique(df[b].to_numpy())
    grid = np.full((len(ys), len(xs)), np.nan)
    ix = np.searchsorted(xs, df[a].to_numpy())
    iy = np.searchsorted(ys, df[b].to_numpy())
    grid[iy, ix] = df[aggregate].to_numpy().astype(float)
    fig, ax = plt.subplots(figsize=(4.6, 3.8))
    step = (xs[1] - xs[0]) if len(xs) > 1 else 0.1
    stepy = (ys[1] - ys[0]) if len(ys) > 1 else 0.1
    ext = (xs[0] - step / 2, xs[-1] + step / 2, ys[0] - stepy / 2, ys[-1] + stepy / 2)
    im = ax.imshow(np.ma.masked_invalid(grid), origin="lower", extent=ext, cmap="viridis", aspect="equal")
    fig.colorbar(im, ax=ax, label=f"{aggregate} [{unit}]")
    ax.set_xlabel(f"{a} [m]")
    ax.set_ylabel(f"{b} [m]")
    ax.set_title(title)
    return fig


@storage_errors
@derived.writes_output("voxels")
def voxel_slices(
    out: str | Location,
    aggregate: str = "acc_lin_max_mean",
    *,
    actuator_set: str | None = None,
    y: float | None = None,
    z: float | None = None,
) -> list[Location]:
    """The x–z slice at ``y`` and the x–y slice at ``z`` [m] (nearest voxel layers; default the
    middle ones) of ``aggregate`` as heat maps (module docstring); the written paths."""
    from pipeline.viz.figures import save, style

    out = out_location(out)
    df, s, unit, man = _voxels(out, aggregate, actuator_set)
    import polars as pl

    plt = style()
    figdir = out / "figures"
    robot = man.robot or ""
    prov = derived.provenance(man.fingerprint, {"taskspace": aggregate}, "taskspace figures")
    with derived.extend_output(out, figdir, prov) as written:  # plot's figures/: listed beside them
        for a, b, c, want in (("x", "z", "y", y), ("x", "y", "z", z)):
            at = _layer(df[c].to_numpy(), want)
            sl = df.filter((pl.col(c) - at).abs() < 1e-9)
            title = f"{robot} ({s}): {aggregate}, {a}-{b} slice at {c} = {at:.3g} m"
            fig = _heat(plt, sl, a, b, aggregate, unit, title)
            tag = f"{at:+.3f}".replace(".", "p").replace("+", "").replace("-", "m")
            written += save(fig, figdir / f"taskspace_{aggregate}_{s}_{a}{b}_{c}{tag}")
            plt.close(fig)
    return written


@storage_errors
@derived.writes_output("voxels")
def record_voxels(
    out: str | Location, aggregate: str = "acc_lin_max_mean", *, actuator_set: str | None = None
) -> Location:
    """``<robot>_taskspace.rrd`` (module docstring); returns its path."""
    import polars as pl

    from pipeline.model.config import load_config
    from pipeline.viz.arm import load_arm
    from pipeline.viz.stream import is_dcmap_recording

    out = out_location(out)
    df, s, unit, man = _voxels(out, aggregate, actuator_set)
    cfg = load_config(*man.robot_config())
    rob = cfg.robot
    step = float(np.min(np.diff(np.unique(df["x"].to_numpy())))) if df.height > 1 else 0.05
    pos = df.select(["x", "y", "z"]).to_numpy()
    v = df[aggregate].cast(pl.Float64).fill_null(float("nan")).to_numpy()
    best = df.filter(pl.col("best_config_id").is_not_null()).sort("voxel_id")
    caps = pl.scan_parquet(str(out / "capability" / f"part-{s}-*.parquet"))
    qcols = [f"q{i}" for i in range(1, rob.n + 1)]
    q = (
        best.select("voxel_id", "best_config_id", "x", "y", "z")
        .join(caps.select(["config_id", *qcols]).collect(), left_on="best_config_id", right_on="config_id")
        .sort("voxel_id")
    )
    arm = load_arm(rob.description)
    path = out / f"{rob.name}_taskspace.rrd"
    prov = derived.provenance(man.fingerprint, {"taskspace": aggregate, "set": s}, "taskspace record")
    # the output protocol (its lock is held: writes_output): a user's file of that name is refused
    with derived.rewrite_locked(out, path, prov, [path], "voxels", owned=is_dcmap_recording) as written:
        _write_voxel_recording(path, rob, arm, (pos, v, step, f"{aggregate} [{unit}]"), q)
        written.append(path)
    return path


def _write_voxel_recording(path: Location, rob: Robot, arm: Arm, cloud: tuple, q: pl.DataFrame) -> None:
    """The task-space recording at ``path`` (atomically): the arm, the voxel cloud ``cloud`` =
    (positions (V, 3) m, values (V,), the voxel step m, the label), and per reached voxel (the
    ``voxel`` timeline) the best configuration's pose ``q`` (voxel_id, x, y, z, q1..qn)."""
    import rerun as rr

    from pipeline.viz.arm import log_geometry, log_poses
    from pipeline.viz.recording import finish_recording

    pos, v, step, label = cloud
    qcols = [f"q{i}" for i in range(1, rob.n + 1)]
    with atomic_file(path) as tmp:
        rec = open_recording(tmp, f"dcmap-taskspace-{rob.name}", path=path)
        log_geometry(rec, arm)
        rec.log(
            "voxels",
            rr.Points3D(pos, colors=colormap(v, missing=MISSING), radii=step * 0.35, labels=[label] * len(pos)),
            static=True,
        )
        ids = q["voxel_id"].to_numpy()
        if len(ids):
            idx = [rr.TimeColumn("voxel", sequence=ids)]
            log_poses(rec, arm, rob.posed_joint_names, None, rob.posed(q.select(qcols).to_numpy()), index=idx)
            rec.send_columns(
                "selected_voxel",
                indexes=idx,
                columns=rr.Points3D.columns(
                    positions=q.select(["x", "y", "z"]).to_numpy(), radii=[step * 0.6] * len(ids)
                ),
            )
        finish_recording(rec, path)  # closed before the rename: the bytes the manifest records are final
