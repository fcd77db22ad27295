"""Rays of a hypersurface section, and the distance along them.

Statistical Dynamic Capability Hypersurfaces (seed 001 §2 Fig. 5, §3.4 eq. 18).

**One configuration.** The Dynamic Capability Hypersurface of a configuration is sampled along
rays from the origin in a *section* of p = (‖v̇‖, ‖ω̇‖, ‖F‖, ‖M‖, ‖v‖, ‖ω‖): the axes in the
section vary, the others are 0. Each axis i is scaled by a reference magnitude ref_i (SI), so a
ray is a unit vector u in the dimensionless coordinates x_i = p_i / ref_i and no norm ever mixes
units. The *distance* along ray u is the performance-point scale of the direction
p(u) = (u_i ref_i): the largest s with every DCE row holding on [0, s] (seed 001 eq. 11,
:func:`pipeline.dce.points.point_scale`). The surface point is s·u (dimensionless), i.e. the
performance point s·u_i·ref_i in SI.

**Rays.** 2 axes: ``rays`` angles evenly spaced on [0, π/2]. 3 axes: the triangular lattice of
level k on the simplex x + y + z = 1 (k the smallest with (k+1)(k+2)/2 >= ``rays``), projected
onto the unit sphere; its k² triangles give the meshes. The lattice includes the three
coordinate planes (2-axis sub-sections, used by the figures).

**Across configurations** (optionally weighted, eq. 18 with w_j from the config): per ray and
actuator set the minimum and maximum (over configurations with w_j > 0), the weighted mean
μ = Σ w_j s_j / Σ w_j, the weighted population standard deviation
σ = √(Σ w_j (s_j − μ)² / Σ w_j), the *deviation surfaces* μ − σ and μ + σ, and quantiles.

**Singular configurations** (capability column ``singular``) are excluded when the section has
an acceleration or velocity axis (no balanced acceleration exists there: J⁻¹ is needed); they
are counted in ``n_excluded``. Gravity-infeasible configurations stay in, with distance 0 (their
true capability). Rays where no DCE row ever binds have distance +inf (counted in
``n_unbounded``; then mean = +inf and σ = NaN).

**Computation.** A Dask graph with one task per capability Parquet part (it reads only
config_id, actuator_set, q1..qn, singular and the weight column, evaluates the dynamics once per
block of configurations and vectorises over rays) and a binary tree reduction of mergeable
partials: weight sums, weighted means and squared-deviation sums (Chan's parallel update),
min/max with their configuration ids, and per-ray histograms. Quantiles come from those
histograms: 2048 log-spaced bins on [1e-4, 1e4] plus an underflow and an overflow bin,
log-linear interpolation inside the bin, clipped to [min, max]: the result lies in the bin of the
exact (weighted, inverse-CDF) quantile, so the relative error is <= 0.9 % (bin ratio 10^(8/2048))
for distances in [1e-4, 1e4]; below and above, it is interpolated towards min and max. Memory is bounded by
the part size, never the
dataset.
"""

from __future__ import annotations

import numpy as np

from pipeline.dce.points import point_scale, point_terms
from pipeline.model.levels import POINT_FIELDS
from pipeline.surfaces.settings import StatsConfig

# ---------------------------------------------------------------------------------------------
# Rays


def lattice_level(rays: int) -> int:
    k = 1
    while (k + 1) * (k + 2) // 2 < rays:
        k += 1
    return k


def ray_directions(n_axes: int, rays: int) -> tuple[np.ndarray, np.ndarray]:
    """Unit directions (R, n_axes) >= 0 and triangles (T, 3) (empty for 2 axes); see module doc."""
    if n_axes == 2:
        th = np.linspace(0.0, np.pi / 2, rays)
        d = np.stack([np.cos(th), np.sin(th)], axis=1)
        d[np.abs(d) < 1e-15] = 0.0
        return d, np.zeros((0, 3), dtype=np.int64)
    k = lattice_level(rays)
    idx: dict[tuple[int, int], int] = {}
    pts: list[tuple[int, int, int]] = []
    for i in range(k + 1):
        for j in range(k + 1 - i):
            idx[i, j] = len(pts)
            pts.append((i, j, k - i - j))
    p = np.array(pts, dtype=float)
    d = p / np.linalg.norm(p, axis=1, keepdims=True)
    tris = []
    for i in range(k):
        for j in range(k - i):
            tris.append((idx[i, j], idx[i + 1, j], idx[i, j + 1]))
            if j < k - i - 1:
                tris.append((idx[i + 1, j], idx[i + 1, j + 1], idx[i, j + 1]))
    return d, np.array(tris, dtype=np.int64)


def ray_points(cfg: StatsConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(dirs (R, d), SI performance points (R, 6), triangles)."""
    dirs, tris = ray_directions(len(cfg.section), cfg.rays)
    P = np.zeros((len(dirs), 6))
    for c, a in enumerate(cfg.section):
        P[:, POINT_FIELDS.index(a)] = dirs[:, c] * cfg.reference[a]
    return dirs, P, tris


def ray_distances(cap, P: np.ndarray, block_elems: int = 2_000_000) -> np.ndarray:
    """Distances (N, R): the DCE scale of each SI performance point P[r] (R, 6) per configuration.

    The point terms are :func:`pipeline.dce.points.point_terms`, as for the map's points (with the
    conservative mixed Coriolis bound on rays where both speeds are nonzero), in blocks of
    configurations. Singular configurations are not masked here (the caller excludes them)."""
    dce = cap.dce
    N, m, _ = dce.A.shape
    R = P.shape[0]
    out = np.empty((N, R))
    step = max(1, block_elems // max(1, R * m))
    for a in range(0, N, step):
        b = min(N, a + step)
        H = cap.H[a:b] if cap.H is not None else None
        C_v = cap.C_v[a:b] if cap.C_v is not None else None
        C_w = cap.C_w[a:b] if cap.C_w is not None else None
        lin, quad = point_terms(dce.A[a:b], dce.F[a:b], cap.S_v[a:b], cap.S_w[a:b], H, dce.n_linear, P, C_v, C_w)
        T = np.broadcast_to(dce.T[a:b, None, :], lin.shape)
        res = point_scale(lin.reshape(-1, m), quad.reshape(-1, m), T.reshape(-1, m))
        out[a:b] = res.scale.reshape(b - a, R)
    return out
