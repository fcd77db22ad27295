"""The figure and the Rerun recording of ``dcmap place`` (:mod:`pipeline.jobs.place`).

- ``place.{png,svg}``: heat map over (x, y) [m] of each base position's best margin over its yaws
  (and heights) [-], candidates that do not reach every pose blank, the best base marked; a
  search over (x, z) (one y value, several z) is drawn over (x, z).
- ``place.rrd`` (both in ``OUT/place/``): the arm at the best base (``robot`` placed by a static
  ``Transform3D``), on the timeline ``task_pose`` posed at each task pose's best IK branch;
  ``task/poses`` coloured by their margin at that base (viridis, grey where none is evaluated);
  ``candidates`` the candidate base positions coloured by their margin (grey where reached < 1).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from pipeline.datasets.storage import atomic_file
from pipeline.viz.palette import MISSING, colormap

if TYPE_CHECKING:
    from pipeline.jobs.place import PlaceRun


def margin_grid(bases: np.ndarray, margin: np.ndarray, a: int, b: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(values of axis a (A,), of axis b (B,), (B, A) max margin over the other axes, NaN where no
    candidate reaches every pose)."""
    ua, ia = np.unique(bases[:, a], return_inverse=True)
    ub, ib = np.unique(bases[:, b], return_inverse=True)
    grid = np.full((len(ub), len(ua)), -np.inf)
    np.maximum.at(grid, (ib, ia), np.where(np.isnan(margin), -np.inf, margin))
    return ua, ub, np.where(np.isneginf(grid), np.nan, grid)


def plane_axes(bases: np.ndarray) -> tuple[int, int]:
    """(0, 1): x–y; (0, 2) for a search with one y and several z values."""
    return (0, 2) if len(np.unique(bases[:, 1])) == 1 and len(np.unique(bases[:, 2])) > 1 else (0, 1)


def place_figure(run: PlaceRun, path: Path) -> list[Path]:
    """Draw ``path.png`` and ``path.svg`` (module docstring); returns the files."""
    from pipeline.viz.canvas import save, style

    res = run.placement
    a, b = plane_axes(res.bases)
    ua, ub, grid = margin_grid(res.bases, res.margin, a, b)
    plt = style()
    fig, ax = plt.subplots(figsize=(6.0, 5.0))
    finite = np.isfinite(grid)
    ext = [ua[0], ua[-1], ub[0], ub[-1]]
    da, db = (np.diff(ua).min() if len(ua) > 1 else 0.05), (np.diff(ub).min() if len(ub) > 1 else 0.05)
    ext = [ext[0] - da / 2, ext[1] + da / 2, ext[2] - db / 2, ext[3] + db / 2]
    img = ax.imshow(np.where(finite, grid, np.nan), origin="lower", extent=ext, cmap="viridis", aspect="equal")
    fig.colorbar(img, ax=ax, label="best margin over yaw [-] (unverified: an upper bound)")
    ver = res.verified
    if ver.any():
        ax.plot(
            res.bases[ver, a],
            res.bases[ver, b],
            marker=".",
            color="white",
            mec="k",
            mew=0.3,
            ms=4,
            ls="none",
            label="verified",
        )
    if res.best >= 0:
        bb = res.bases[res.best]
        ax.plot(
            bb[a], bb[b], marker="*", color="red", ms=12, ls="none", label=f"best: margin {res.margin[res.best]:.3g}"
        )
        ax.legend(loc="best", fontsize=8, framealpha=0.6)
    names = "xyz"
    ax.set_xlabel(f"base {names[a]} [m]")
    ax.set_ylabel(f"base {names[b]} [m]")
    ax.set_title(f"{run.cfg.robot.name}: base placement for {run.task.size} task poses", loc="left")
    try:
        return [Path(str(p)) for p in save(fig, path)]
    finally:
        plt.close(fig)


def place_recording(run: PlaceRun, path: Path) -> Path:
    """Write the Rerun recording ``path`` (module docstring) atomically; returns it."""
    import rerun as rr

    from pipeline.viz.arm import load_arm, log_geometry, log_poses
    from pipeline.viz.recording import finish_recording
    from pipeline.viz.stream import open_recording

    res, rob = run.placement, run.cfg.robot
    arm = load_arm(rob.description)
    with atomic_file(path) as tmp:
        rec = open_recording(tmp, f"dcmap-place-{rob.name}", path=path)
        log_geometry(rec, arm)
        m = np.where(res.reached >= 1, res.margin, np.nan)
        rec.log(
            "candidates", rr.Points3D(res.bases[:, :3], colors=colormap(m, missing=MISSING), radii=0.01), static=True
        )
        labels = [f"pose {i}: margin {v:.3g}" for i, v in enumerate(res.best_pose_margin)]
        colors = colormap(res.best_pose_margin, missing=MISSING)
        rec.log("task/poses", rr.Points3D(run.task.position, colors=colors, radii=0.015, labels=labels), static=True)
        if res.best >= 0:
            b = res.bases[res.best]
            rec.log("robot", rr.Transform3D(translation=b[:3], rotation=rr.RotationAxisAngle([0, 0, 1], radians=b[3])),
                    static=True)  # fmt: skip
            idx = [rr.TimeColumn("task_pose", sequence=np.arange(run.task.size))]
            log_poses(rec, arm, rob.posed_joint_names, None, rob.posed(res.best_q), index=idx)
        finish_recording(rec, path)
    return path


def place_outputs(run: PlaceRun, folder: Path) -> list[Path]:
    """The figure and the recording of a place run in ``folder``; returns the files."""
    return [*place_figure(run, folder / "place"), place_recording(run, folder / "place.rrd")]
