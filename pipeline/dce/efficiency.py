"""Actuation efficiency α (seed 000 §3, eqs. 12–24, Table 1).

Torques τ ∈ Rⁿ are taken relative to the gravity torque, so the actuator box is
−t_{i+n} <= τ_i <= t_i with t = 𝕋 of eq. (10). With E = [E_v E_ω] (n×n, E_v: n×r, E_ω: n×s) the
useful set is

    U = { E_v v̇ + E_ω ω̇ : (‖v̇‖, ‖ω̇‖) ∈ R },   R = { (x, y) >= 0 : a_k x + b_k y <= t_k ∀k },

the union of all composite hypersurfaces under the Dynamic Capability Curve. U lies in the box.
Since E is linear, Vol(U) = |det E| · Vol{ (u, w) ∈ R^r × R^s : (‖u‖, ‖w‖) ∈ R }.
"""

from __future__ import annotations

import math

import numpy as np

from pipeline.dce.curve import Curve
from pipeline.errors import InputError


def unit_ball_volume(k: int) -> float:
    """Volume ω_k = π^{k/2} / Γ(k/2 + 1) of the unit k-ball (seed 000 Table 1), ω_0 = 1.

    Args:
        k: dimension, >= 0.

    Returns:
        ω_k: 1, 2, π, 4π/3, π²/2, 8π²/15, π³/6 for k = 0 … 6.
    """
    if k < 0:
        raise InputError(f"expected a dimension >= 0, got {k}", key="k")
    return math.pi ** (k / 2) / math.gamma(k / 2 + 1)


def useful_volume(det_e: np.ndarray, curve: Curve, n_linear: int, n_angular: int) -> np.ndarray:
    """Volume of the useful torque set U, seed 000 eqs. (13)–(24), in (N·m)ⁿ.

    Slicing {(u, w) : (‖u‖, ‖w‖) ∈ R} at ‖u‖ = ρ leaves an s-ball of radius y(ρ), the curve's
    height, and the shell ‖u‖ = ρ has area r ω_r ρ^{r−1}; on a segment y = m ρ + c, so

        V_useful = |det E| Σ_segments ∫_{x0}^{x1} r ω_r ρ^{r−1} ω_s (m ρ + c)^s dρ
                 = |det E| Σ_segments [F_rs(x1) − F_rs(x0)],
        F_rs(ρ)  = r ω_r ω_s Σ_{j=0}^{s} C(s, j) m^j c^{s−j} ρ^{r+j} / (r + j),

    and for s = 0 (no angular dims) V_useful = |det E| ω_r x_b^r. For (r, s) = (3, 3) the
    prefactor r ω_r ω_s is 16π²/3, twice the 8π²/3 of the printed eq. (21); for (2, 2) it is 2π²,
    half the 4π² of the printed F22 in eq. (24). The prefactors of F32 (4π²), F31 (8π) and F21
    (4π) agree with eq. (24). The seed's λ products are |det E| (singular values of E_ω times those of
    P_ω E_v).

    The difference F(x1) − F(x0) cancels badly on steep segments (|m| large), so the same
    polynomial is evaluated in Bernstein form from the segment's end points, all terms >= 0:
    with p = r − 1, d = p + s,

        ∫_{x0}^{x1} ρ^p y^s dρ = (x1 − x0)/(d + 1) Σ_{i<=p, j<=s} C(p,i) C(s,j) / C(d, i+j)
                                  · x0^{p−i} x1^i y0^{s−j} y1^j.

    Vertical segments (x1 = x0) contribute nothing.

    Args:
        det_e: (N,) det E (its absolute value is used), (N·m)ⁿ per (m/s²)^r (rad/s²)^s.
        curve: the batch's Dynamic Capability Curves (seed 000 eq. 10).
        n_linear: r, the number of linear task dims.
        n_angular: s, the number of angular task dims.

    Returns:
        (N,) V_useful in (N·m)ⁿ; 0 where infeasible or det E = 0; inf where the curve is
        unbounded along a used axis with det E != 0 (impossible for an invertible E).
    """
    r, s = n_linear, n_angular
    if r < 0 or s < 0 or r + s == 0:
        raise InputError(f"expected r, s >= 0 and r + s >= 1, got r={r}, s={s}", key="r, s")
    det = np.abs(np.asarray(det_e, dtype=float))
    with np.errstate(invalid="ignore", over="ignore"):
        if s == 0:
            v0 = unit_ball_volume(r) * np.where(np.isnan(curve.x_intercept), np.inf, curve.x_intercept) ** r
        elif r == 0:
            v0 = unit_ball_volume(s) * np.where(np.isnan(curve.y_intercept), np.inf, curve.y_intercept) ** s
        else:
            # Evaluated on the valid segments only (padding contributes exactly 0), then summed
            # per configuration over the padded (N, S) layout, as one row sum.
            valid = np.flatnonzero(np.asarray(curve.seg_row).reshape(-1) >= 0)
            x0, y0, x1, y1 = (
                np.asarray(v, dtype=float).reshape(-1)[valid]
                for v in (curve.seg_x0, curve.seg_y0, curve.seg_x1, curve.seg_y1)
            )
            p, d = r - 1, r - 1 + s
            poly = np.zeros_like(x0)
            for i in range(p + 1):
                for j in range(s + 1):
                    coef = math.comb(p, i) * math.comb(s, j) / math.comb(d, i + j)
                    poly += coef * x0 ** (p - i) * x1**i * y0 ** (s - j) * y1**j
            terms = np.zeros(np.shape(curve.seg_x0))
            terms.reshape(-1)[valid] = (x1 - x0) / (d + 1) * poly
            integral = np.sum(terms, axis=1)
            v0 = r * unit_ball_volume(r) * unit_ball_volume(s) * integral
            unbounded = np.isnan(curve.x_intercept) | np.isnan(curve.y_intercept)
            v0 = np.where(unbounded, np.inf, v0)
        vol = det * v0
    return np.where(curve.feasible & (det != 0), vol, 0.0)


def available_volume(t: np.ndarray) -> np.ndarray:
    """Volume of the axis-aligned ellipsoid inscribed in the torque box (seed 000 §3.3, Table 1).

    V_available = ω_n Π_i min(t_i, t_{i+n}), the semi-axes being the smaller gravity-shifted
    margin of each actuator.

    Args:
        t: (N, 2n) gravity-shifted torque margins 𝕋, N·m.

    Returns:
        (N,) V_available in (N·m)ⁿ; 0 where some t_k <= 0 (or is NaN).
    """
    t = np.asarray(t, dtype=float)
    if t.ndim != 2 or t.shape[1] % 2 or not t.shape[1]:
        raise InputError(f"expected t of shape (N, 2n), got {t.shape}", key="t")
    n = t.shape[1] // 2
    ok = np.all(t > 0, axis=1)
    semi = np.minimum(t[:, :n], t[:, n:])
    return np.where(ok, unit_ball_volume(n) * np.prod(np.where(ok[:, None], semi, 1.0), axis=1), 0.0)


def actuation_efficiency(det_e: np.ndarray, curve: Curve, t: np.ndarray, n_linear: int, n_angular: int) -> np.ndarray:
    """Actuation efficiency α = 100 · V_useful / V_available, seed 000 eq. (12), in percent.

    α is a volume ratio, not a fraction of a set inside another: U is inscribed in the torque
    box, not in the inscribed ellipsoid, so α may in principle exceed 100.

    Args:
        det_e: (N,) det E.
        curve: the Dynamic Capability Curves built from the same 𝔸 and t.
        t: (N, 2n) gravity-shifted torque margins, N·m.
        n_linear: r.
        n_angular: s, with r + s = n.

    Returns:
        (N,) α in percent; 0 where infeasible or det E = 0.
    """
    t = np.asarray(t, dtype=float)
    if t.ndim != 2 or t.shape[1] != 2 * (n_linear + n_angular):
        raise InputError(f"expected t of shape (N, {2 * (n_linear + n_angular)}), got {t.shape}", key="t")
    v_useful = useful_volume(det_e, curve, n_linear, n_angular)
    v_available = available_volume(t)
    ok = curve.feasible & (v_available > 0) & (np.abs(np.asarray(det_e, dtype=float)) != 0)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        alpha = 100.0 * v_useful / v_available
    return np.where(ok, alpha, 0.0)
