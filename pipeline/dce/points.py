"""Performance-point scales (seed 001 eqs. 5, 10–12).

A performance point p = (‖v̇‖, ‖ω̇‖, ‖F‖, ‖M‖, ‖v‖, ‖ω‖) (eq. 5; m/s², rad/s², N, N·m, m/s,
rad/s) is scaled by α (eq. 10). Substituted in the DCE, row k reads

    α lin_k + α² quad_k <= t_k,
    lin_k  = 𝔸_k (‖v̇‖, ‖ω̇‖) + 𝔽_k (‖F‖, ‖M‖) + 𝕊_k (‖v‖, ‖ω‖),
    quad_k = ℂ_k (‖v‖², ‖ω‖²),

with t_k the gravity-shifted margin (N·m). ℂ_k is the Coriolis/centrifugal bound and may be
negative. 𝕊_k is the speed–torque loss per unit speed: it is linear in speed, hence scaled by α
and not by α². This departs on purpose from eq. (11), which puts every velocity term in the α²
term. The point is satisfied when the smallest positive root is >= 1 (eq. 12).

**Speed limits.** The rows hold for joint speeds within the limits only. At scale α the worst-case
rotor speed of joint j is α s_j θ̇_max,j (s_j of :func:`pipeline.dce.velocity.speed_ratio` at the
point's speeds); beyond α = 1 / max_j s_j the state is infeasible, so the scale is capped there
(:func:`point_result`; the limiting actuator is then null). For n = m the rows already enforce
it (the two rows of joint j would need opposite torques beyond its limit); for m < n the facet
rows would let the other joints' margins cover a joint past its limit.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from pipeline.dce.velocity import coriolis_at, speed_ratio, speed_ratio_per_unit
from pipeline.errors import InputError

if TYPE_CHECKING:
    from pipeline.dce.matrices import DCE
    from pipeline.model.levels import PerformancePoint


@dataclass(frozen=True)
class PointResult:
    """Scales of one performance point over a batch of N configurations."""

    scale: np.ndarray  # (N,) largest α >= 0 with every row holding on [0, α]; inf if none binds
    satisfied: np.ndarray  # (N,) bool, scale >= 1 (eq. 12)
    row: np.ndarray  # (N,) int limiting row (0..2n−1); -1 where scale is inf or infeasible


def point_terms(
    A: np.ndarray,
    F: np.ndarray,
    S_v: np.ndarray,
    S_w: np.ndarray,
    H: np.ndarray | None,
    n_linear: int,
    P: np.ndarray,
    C_v: np.ndarray | None = None,
    C_w: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """lin and quad of the module docstring, (N, R, 2n) [N·m], for R performance points P (R, 6) SI.

    The one place these terms are formed (the map's points, the hypersurface rays, the optimiser).
    ``A``, ``F`` (N, 2n, 2) are 𝔸 and 𝔽; ``S_v``, ``S_w`` (N, 2n) the speed–torque losses; ``H``
    (N, n, n, n) the Coriolis forms (None when no point has a speed). quad is
    ℂ(‖v‖, ‖ω‖) of :func:`pipeline.dce.velocity.coriolis_bound`: exact when one speed is zero,
    the conservative mixed bound when both are nonzero. ``C_v``, ``C_w`` (N, 2n), ℂ per unit speed²
    when already computed, spare the eigenvalues for points with one speed.
    """
    P = np.asarray(P, dtype=float).reshape(-1, 6)
    lin = (
        np.einsum("nkc,rc->nrk", A, P[:, 0:2])
        + np.einsum("nkc,rc->nrk", F, P[:, 2:4])
        + S_v[:, None, :] * P[None, :, 4, None]
        + S_w[:, None, :] * P[None, :, 5, None]
    )
    quad = np.zeros_like(lin)
    for k in np.nonzero((P[:, 4] > 0) | (P[:, 5] > 0))[0]:
        if H is None:
            raise InputError("expected velocity terms: evaluate(..., velocity=True)", key="velocity")
        quad[:, k] = coriolis_at(H, n_linear, P[k, 4], P[k, 5], C_v, C_w)
    return lin, quad


def peak_on_unit_interval(lin: np.ndarray, quad: np.ndarray) -> np.ndarray:
    """max over α ∈ [0, 1] of quad α² + lin α, elementwise [N·m]: the largest torque a row needs
    along the scaled point's path (C¹ in lin and quad). A row meets the point at scale 1 exactly
    when this is ≤ its margin t (used by the optimiser's constraints and the payload bisection)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        vertex = np.where(quad < 0, lin / (-2.0 * quad), np.inf)
        inner = np.where(quad < 0, lin * lin / (-4.0 * quad), 0.0)
    return np.where(vertex >= 1.0, lin + quad, np.where(lin > 0, inner, 0.0))


def point_scale(lin: np.ndarray, quad: np.ndarray, t: np.ndarray) -> PointResult:
    """Smallest positive root over rows of quad_k α² + lin_k α − t_k = 0 (seed 001 eq. 11–12).

    With t_k > 0 the row holds at α = 0. Writing h = 2 √(|quad| t) (so that the discriminant is
    lin² ± h²), the first crossing is, without cancellation:

    - lin > 0, quad >= 0:      α = 2 t / (lin + hypot(lin, h))   (→ t / lin as quad → 0);
    - lin > 0, quad < 0, lin > h:  α = 2 t / (lin + √((lin − h)(lin + h)))   (smaller root);
    - lin > 0, quad < 0, lin <= h: never binds (the concave parabola stays <= t; touching
      at one α, lin = h, counts as holding);
    - lin <= 0, quad > 0:      α = (−lin + hypot(lin, h)) / (2 quad);
    - lin <= 0, quad <= 0:     never binds.

    Args:
        lin: (N, 2n) coefficients of α, N·m.
        quad: (N, 2n) coefficients of α², N·m.
        t: (N, 2n) gravity-shifted margins, N·m.

    Returns:
        scale 0 and row -1 where some t_k <= 0 (or any input is non-finite); +inf and row -1
        where no row ever binds; ties go to the lowest row index.
    """
    lin, quad, t = (np.asarray(v, dtype=float) for v in (lin, quad, t))
    if lin.ndim != 2 or lin.shape != quad.shape or lin.shape != t.shape:
        raise InputError(
            f"expected lin, quad, t of one shape (N, 2n), got {lin.shape}, {quad.shape}, {t.shape}", key="lin, quad, t"
        )
    finite = np.all(np.isfinite(lin) & np.isfinite(quad) & np.isfinite(t), axis=1)
    feasible = finite & np.all(t > 0, axis=1)
    tt = np.where(feasible[:, None], t, 1.0)
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        h = 2.0 * np.sqrt(np.abs(quad)) * np.sqrt(tt)
        hyp = np.hypot(lin, h)
        up = 2.0 * tt / (lin + hyp)
        down = 2.0 * tt / (lin + np.sqrt(lin - h) * np.sqrt(lin + h))
        rising = (-lin + hyp) / (2.0 * quad)
        alpha = np.where(
            lin > 0,
            np.where(quad >= 0, up, np.where(lin > h, down, np.inf)),
            np.where(quad > 0, rising, np.inf),
        )
    alpha = np.where(feasible[:, None], alpha, np.inf)
    row = np.argmin(alpha, axis=1) if alpha.shape[1] else np.zeros(alpha.shape[0], dtype=int)
    scale = np.min(alpha, axis=1, initial=np.inf)
    scale = np.where(feasible, scale, 0.0)
    row = np.where(feasible & np.isfinite(scale), row, -1)
    return PointResult(scale=scale, satisfied=scale >= 1.0, row=row)


def speed_capped(res: PointResult, per_unit: np.ndarray, speed_lin: float, speed_ang: float) -> PointResult:
    """``res`` with the scale capped at the speed limit (module docstring): α <= 1 / max_j s_j, s
    the worst-case rotor speed ratios at ‖v‖ = ``speed_lin`` [m/s], ‖ω‖ = ``speed_ang`` [rad/s]
    (:func:`pipeline.dce.velocity.speed_ratio` of ``per_unit`` (N, n, 2)). Where the cap binds
    strictly the row is -1 (no DCE row limits; a joint's speed does)."""
    if not (speed_lin or speed_ang):
        return res
    s = speed_ratio(per_unit, speed_lin, speed_ang).max(axis=1)
    with np.errstate(divide="ignore"):
        cap = np.where(s > 0, 1.0 / s, np.inf)
    capped = cap < res.scale
    scale = np.where(capped, cap, res.scale)
    return PointResult(scale, scale >= 1.0, np.where(capped, -1, res.row))


def point_result(
    dce: DCE,
    S_v: np.ndarray,
    S_w: np.ndarray,
    H: np.ndarray | None,
    point: PerformancePoint,
    *,
    transmission: np.ndarray,
    max_speed: np.ndarray,
    C_v: np.ndarray | None = None,
    C_w: np.ndarray | None = None,
    terms: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> PointResult:
    """The scale of one performance point (``point``: a PerformancePoint) over a batch: the rows of
    ``dce`` (a DCE or FacetDCE; ``terms`` = (lin, quad, t) (N, R) when already formed, e.g. with a
    payload), capped at the speed limits (:func:`speed_capped`), and 0 at a singular J for a
    point that needs J⁻¹ (an acceleration or a speed)."""
    if terms is None:
        lin, quad = point_terms(dce.A, dce.F, S_v, S_w, H, dce.n_linear, point.values, C_v, C_w)
        terms = (lin[:, 0], quad[:, 0], dce.T)
    res = point_scale(*terms)
    if point.vel_lin or point.vel_ang:
        per_unit = speed_ratio_per_unit(dce.J_inv, transmission, max_speed, dce.n_linear)
        res = speed_capped(res, per_unit, point.vel_lin, point.vel_ang)
    sing = dce.singular
    if sing.any() and (point.acc_lin or point.acc_ang or point.vel_lin or point.vel_ang):
        res = PointResult(
            np.where(sing, 0.0, res.scale), np.where(sing, False, res.satisfied), np.where(sing, -1, res.row)
        )
    return res
