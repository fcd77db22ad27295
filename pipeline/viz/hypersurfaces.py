"""The statistical hypersurfaces of a recording (seed 001 Fig. 5), in reference-scaled
coordinates (axis i = p_i / ref_i): the meshes of a sampled hypersurface and the section's axes."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from pipeline.surfaces.rays import ray_directions
from pipeline.surfaces.settings import AXIS_SYMBOLS, AXIS_UNITS, StatsConfig
from pipeline.viz.stream import Stream

if TYPE_CHECKING:
    import polars as pl
    import rerun as rr

STAT_SURFACES = ("min", "mean_minus_std", "mean", "mean_plus_std", "max")
STAT_COLORS = {
    "min": (220, 50, 47, 255),
    "mean_minus_std": (255, 160, 60, 110),
    "mean": (60, 160, 80, 255),
    "mean_plus_std": (90, 140, 255, 110),
    "max": (120, 120, 120, 70),
}


def _finite(x: np.ndarray) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    fin = x[np.isfinite(x)]
    big = float(fin.max()) if fin.size else 0.0
    return np.nan_to_num(x, nan=0.0, posinf=big, neginf=0.0)


def section_axes(scfg: StatsConfig) -> rr.Arrows3D:
    """Arrows3D: the unit axes of a hypersurface section, labelled ``symbol [x ref unit]``."""
    import rerun as rr

    k = len(scfg.section)
    labels = [f"{AXIS_SYMBOLS[a]} [x {scfg.reference[a]:g} {AXIS_UNITS[a]}]" for a in scfg.section]
    return rr.Arrows3D(
        vectors=np.eye(3)[:k] * 1.2, labels=labels, colors=[(200, 60, 60), (60, 200, 60), (60, 60, 200)][:k]
    )


def surface_archetype(
    dist: np.ndarray, dirs: np.ndarray, tris: np.ndarray, color: tuple[int, ...], label: str
) -> rr.Mesh3D | rr.LineStrips3D:
    """A sampled hypersurface in reference-scaled coordinates: vertex r = dist[r] · dirs[r]
    (non-finite distances clipped by :func:`_finite`). 3 axes: Mesh3D over the ray lattice's
    triangles; 2 axes: one LineStrips3D in the z = 0 plane."""
    import rerun as rr

    r = _finite(dist)[:, None] * dirs
    if dirs.shape[1] == 3:
        return rr.Mesh3D(vertex_positions=r, triangle_indices=tris, albedo_factor=color)
    return rr.LineStrips3D([np.column_stack([r, np.zeros(len(r))])], colors=[color], labels=[label])


def log_hypersurfaces(stream: Stream, st: pl.DataFrame, scfg: StatsConfig, sets: list[str]) -> None:
    """Static ``hypersurface/axes`` and ``hypersurface/SET/STAT`` (:data:`STAT_SURFACES`) of each
    actuator set with rows in ``st``, the stats frame (``actuator_set``, ``ray``, ``dir_AXIS``,
    ``dist_STAT``) computed with the settings ``scfg``."""
    import polars as pl

    _, tris = ray_directions(len(scfg.section), scfg.rays)
    stream.log("hypersurface/axes", section_axes(scfg), static=True)
    for s in sets:
        ss = st.filter(pl.col("actuator_set") == s).sort("ray")
        if ss.height == 0:
            continue
        d = ss.select([f"dir_{a}" for a in scfg.section]).to_numpy()
        for stat in STAT_SURFACES:
            stream.log(
                f"hypersurface/{s}/{stat}",
                surface_archetype(ss[f"dist_{stat}"].to_numpy(), d, tris, STAT_COLORS[stat], stat),
                static=True,
            )
