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

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from pipeline.dce.points import point_scale, point_terms
from pipeline.errors import InputError
from pipeline.model.levels import POINT_FIELDS
from pipeline.surfaces.settings import StatsConfig

if TYPE_CHECKING:
    from pipeline.dce.capability import Capability, PointCapability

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


@dataclass(frozen=True)
class RayTerms:
    """The DCE terms a ray's distance needs, for N configurations and m DCE rows (2n, or the 2F
    facet rows of a redundant arm): 𝔸, 𝔽 (N, m, 2) [N·m/(m/s²), N·m/(rad/s²); N·m/N, N·m/(N·m)],
    𝕋 (N, m) [N·m], S_v, S_w (N, m) [N·m/(m/s), N·m/(rad/s)], ℂ per unit speed² C_v, C_w (N, m)
    [N·m/(m/s)², N·m/(rad/s)²] (None without velocity terms), whether the arm has angular task
    rows, and for rays with both speeds the Coriolis forms H (N, n, m_t, m_t) with r linear rows."""

    A: np.ndarray
    F: np.ndarray
    T: np.ndarray
    S_v: np.ndarray
    S_w: np.ndarray
    C_v: np.ndarray | None
    C_w: np.ndarray | None
    angular: bool
    H: np.ndarray | None = None
    n_linear: int = 3
    #: (N, n, 2) worst-case rotor speed per speed limit, per unit ‖v‖ and ‖ω‖ [1/(m/s), 1/(rad/s)]
    #: (pipeline.dce.velocity.speed_ratio_per_unit): caps a ray's distance at the speed limit.
    #: None for m = n, where the DCE rows already enforce it.
    speed_ratio: np.ndarray | None = None

    @classmethod
    def of(cls, cap: Capability | PointCapability) -> RayTerms:
        """The terms of a :class:`pipeline.dce.capability.Capability`."""
        from pipeline.dce.velocity import speed_ratio_per_unit

        d, rob = cap.dce, cap.robot
        ratio = None
        if rob.redundant:
            ratio = speed_ratio_per_unit(d.J_inv, rob.transmission, cap.actuators.max_speed, d.n_linear)
        return cls(
            d.A, d.F, d.T, cap.S_v, cap.S_w, cap.C_v, cap.C_w, rob.n_task > rob.n_linear, cap.H, d.n_linear, ratio
        )


def ray_distances(cap: Capability | PointCapability | RayTerms, P: np.ndarray, block: int = 48) -> np.ndarray:
    """Distances (N, R): the DCE scale of each SI performance point P[r] (R, 6) per configuration.

    The scale of :func:`pipeline.dce.points.point_scale` (the smallest positive root over rows of
    quad α² + lin α = t), computed for all rays at once as its inverse. On a ray lin ≥ 0 (norms
    times a direction ≥ 0); with t > 0 (every row holds at rest) divide by t: l = lin / t,
    q = quad / t, and u = 1/α solves u² − l u − q = 0, so

        u = (l + √(l² + 4q)) / 2    where l² + 4q > 0 (a row that binds),

    no crossing otherwise (q < 0 and l² + 4q < 0: the concave parabola stays below t; or l = q = 0),
    and the distance is 1 / max over rows of u (+inf where no row binds; 0 where some t ≤ 0, or
    an input is not finite: not feasible at rest). l = (K/t) Pᵀ with K = [𝔸 𝔽 S_v S_w] (N, 2n, 6)
    and 4q = (4 [ℂ_v ℂ_w]/t) (P_v², P_ω²)ᵀ are two matrix products per block of ``block``
    configurations; the rest is four elementwise passes, in cache. Equal to point_scale's roots to
    rounding (the same root, written as 1/α; tests/surfaces/test_stats.py), except at an exact tangency
    (l² + 4q = 0 with q < 0), which point_scale counts as holding and this as binding.

    With ``speed_ratio`` (arms with m < n) the distance is capped where a joint reaches its speed
    limit, as the map's points are (:func:`pipeline.dce.points.speed_capped`).

    Rays with both speeds nonzero (on an arm with angular task rows) use the conservative mixed
    Coriolis bound (:func:`pipeline.dce.velocity.coriolis_at`) through point_terms and point_scale,
    as the map's points. Singular configurations are not masked here (the caller excludes them).

    ``cap``: a :class:`RayTerms`, or a Capability (its terms)."""
    cap = cap if isinstance(cap, RayTerms) else RayTerms.of(cap)
    N, m, _ = cap.A.shape
    P = np.asarray(P, dtype=float).reshape(-1, 6)
    out = np.empty((N, len(P)))
    angular = cap.angular
    mixed = (P[:, 4] > 0) & (P[:, 5] > 0) & angular
    fast = ~mixed
    speed = P[:, 4:6] ** 2
    if not angular:
        speed[:, 1] = 0.0  # coriolis_at: ℂ_v ‖v‖² when the arm has no angular rows
    has_quad = bool(np.any(speed[fast] > 0))
    if has_quad and (cap.C_v is None or (angular and cap.C_w is None)):
        raise InputError("expected velocity terms: evaluate(..., velocity=True)", key="velocity")
    # only the point components some fast ray uses (a section has 2-3 of the 6)
    used = np.nonzero(np.any(P[fast] != 0, axis=0))[0]
    sused = np.nonzero(np.any(speed[fast] != 0, axis=0))[0]
    Pf, Sf = P[fast][:, used].T.copy(), speed[fast][:, sused].T.copy()
    for a in range(0, N if fast.any() else 0, block):
        b = min(N, a + block)
        t = cap.T[a:b]
        K = np.concatenate([cap.A[a:b], cap.F[a:b], cap.S_v[a:b, :, None], cap.S_w[a:b, :, None]], axis=2)
        K = K[..., used]
        C = None
        if has_quad:
            assert cap.C_v is not None  # checked above (InputError)
            C = np.stack([cap.C_v[a:b], cap.C_w[a:b] if angular and cap.C_w is not None else np.zeros_like(t)], axis=2)[
                ..., sused
            ]
        ok = np.all(np.isfinite(t) & (t > 0), axis=1) & np.all(np.isfinite(K), axis=(1, 2))
        if C is not None:
            ok &= np.all(np.isfinite(C), axis=(1, 2))
        inv_t = 1.0 / np.where(ok[:, None], t, 1.0)
        lin = ((K * inv_t[..., None]).reshape(-1, len(used)) @ Pf).reshape(b - a, m, -1)
        if C is not None:
            disc = lin * lin
            disc += ((C * (4.0 * inv_t)[..., None]).reshape(-1, len(sused)) @ Sf).reshape(lin.shape)
            with np.errstate(invalid="ignore"):
                np.sqrt(disc, out=disc)  # NaN where l² + 4q < 0: that row never binds
            disc += lin
            u2 = np.fmax.reduce(disc, axis=1)  # 2u; all NaN -> NaN
        else:
            u2 = 2.0 * lin.max(axis=1)  # q = 0: u = max(l, 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            d = np.where(u2 > 0, 2.0 / u2, np.inf)
        out[a:b, fast] = np.where(ok[:, None], d, 0.0)
    if mixed.any():
        out[:, mixed] = _ray_distances_general(cap, P[mixed])
    if cap.speed_ratio is not None and np.any(P[:, 4:6] > 0):
        # beyond a joint's speed limit the state is infeasible (pipeline.dce.points.speed_capped)
        s = np.einsum("njc,rc->nrj", cap.speed_ratio, P[:, 4:6]).max(axis=2)
        with np.errstate(divide="ignore"):
            np.minimum(out, np.where(s > 0, 1.0 / s, np.inf), out=out)
    return out


def _ray_distances_general(cap: RayTerms, P: np.ndarray, block_elems: int = 2_000_000) -> np.ndarray:
    """Distances (N, R) by point_terms and point_scale (any ray, the mixed Coriolis bound)."""
    N, m, _ = cap.A.shape
    R = P.shape[0]
    out = np.empty((N, R))
    step = max(1, block_elems // max(1, R * m))
    for a in range(0, N, step):
        b = min(N, a + step)
        H = cap.H[a:b] if cap.H is not None else None
        C_v = cap.C_v[a:b] if cap.C_v is not None else None
        C_w = cap.C_w[a:b] if cap.C_w is not None else None
        lin, quad = point_terms(cap.A[a:b], cap.F[a:b], cap.S_v[a:b], cap.S_w[a:b], H, cap.n_linear, P, C_v, C_w)
        T = np.broadcast_to(cap.T[a:b, None, :], lin.shape)
        res = point_scale(lin.reshape(-1, m), quad.reshape(-1, m), T.reshape(-1, m))
        out[a:b] = res.scale.reshape(b - a, R)
    return out
