"""Derivatives of the performance-point terms and scales in the actuators' peak torques Υ, for
the optimiser's analytic constraint Jacobian (:class:`pipeline.selection.optimize._Objective`).

The one place these formulae live: the row constraints of modes ``single`` and ``all`` and the
point scales α of mode ``average`` (eq. 18) are both built from :func:`term_slopes` (analytic) or
:func:`fd_term_slopes` (finite differences of the terms), in :func:`row_slopes` and
:func:`scale_slopes` respectively.

Assumption (checked by the caller, ``_Objective.analytic``): the actuator masses do not vary with
Υ, so the links, gravity, Γ, J and J̇ do not depend on Υ; only actuator k's own properties do
(peak torque Υ_k, rotor inertia I_k(Υ_k), max speed ω_k(Υ_k), interpolated in the catalogue).
Rotor inertia enters through A = A_links + Gᵀ diag(I) G. Then every DCE row ℓ (ℓ < n upper,
n + ℓ lower bound of actuator k = ℓ mod n) depends on Υ_k only, and (units: N·m per N·m, so 1)

    ∂t_ℓ/∂Υ_k = 1   (𝕋 = [Υ; Υ] − 𝔾, 𝔾 does not depend on I),
    ∂lin_ℓ/∂Υ_k = (‖v̇‖ ∂‖E_k,v‖/∂I_k + ‖ω̇‖ ∂‖E_k,ω‖/∂I_k) dI_k/dΥ_k + ‖v‖ ∂S_v,k/∂Υ_k + ‖ω‖ ∂S_ω,k/∂Υ_k,
    ∂quad_ℓ/∂Υ_k = speed² ∂λ(H_k,block)/∂I_k · dI_k/dΥ_k   (λ = λ_max for ℓ < n, −λ_min below),

with ∂E/∂I_k = e_k (G J⁻¹)_k,· (so ∂‖E_k,c‖/∂I_k = E_k,c·(GJ⁻¹)_k,c / ‖E_k,c‖, 0 where E_k,c = 0,
e.g. singular J), S_k = Υ_k ‖(GJ⁻¹)_k,c‖ / ω_k (so ∂S_k/∂Υ_k = S_k/Υ_k − S_k/ω_k · dω_k/dΥ_k),
∂H_k/∂I_k = −sym(J⁻ᵀ Σ_a (G J⁻¹)_ka D_sym[a] J⁻¹) (D_sym[a] = sym ∂J_a,·/∂q, the Christoffel
symbols do not depend on I), and ∂λ/∂I = xᵀ (∂H/∂I) x for the eigenvalue's unit eigenvector x
(a repeated extreme eigenvalue has only one-sided derivatives; x is then LAPACK's choice from the
eigenspace, one element of the subdifferential). dI/dΥ, dω/dΥ: :func:`segment_slopes`.

Terms that are not formed analytically (:func:`fd_terms`): points with both ‖v‖ and ‖ω‖ nonzero
(the golden-section dual bound of :func:`pipeline.dce.velocity.coriolis_bound`, whose minimiser can
sit at a kink) and points carrying a payload. Their terms are differenced centrally with every
Υ_k stepped at once, which is valid because each row depends on one Υ_k (above).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from pipeline.dce import payload as pl
from pipeline.dce.points import point_terms as _point_terms
from pipeline.dce.velocity import rotor_speed_map
from pipeline.model.actuators import ActuatorSet, Catalog
from pipeline.model.levels import PerformancePoint
from pipeline.model.robot import Robot

if TYPE_CHECKING:
    from pipeline.dce.capability import Capability, PointCapability

#: A root s of quad s² + lin s − t is taken as tangent (no derivative: the scale is a square-root
#: function of the terms there) when |2 quad s + lin| is below this fraction of |lin| + 2 |quad| s;
#: its gradient is then 0.
TANGENT_TOL = 1e-9


def point_terms(cap: Capability | PointCapability, p: PerformancePoint) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """lin, quad, t (N, 2n) [N·m] of eq. 11 for one point (:func:`pipeline.dce.points.point_terms`;
    a point with a payload: :func:`pipeline.dce.payload.point_terms`)."""
    d = cap.dce
    if p.payload:  # the point carries a payload: A, g, H at that mass (pipeline.dce.payload)
        assert cap.payload_parts is not None  # built by point_capability / evaluate for such a point
        return pl.point_terms(d, cap.S_v, cap.S_w, cap.H, cap.payload_parts, p, p.payload, cap)
    lin, quad = _point_terms(d.A, d.F, cap.S_v, cap.S_w, cap.H, d.n_linear, p.values, cap.C_v, cap.C_w)
    return lin[:, 0], quad[:, 0], d.T


def segment_slopes(catalog: Catalog, peak: np.ndarray) -> dict[str, np.ndarray]:
    """d(max_speed, rotor_inertia, mass)/dΥ of the catalogue interpolation
    (:func:`pipeline.selection.optimize.interpolated_set`) at peak torques ``peak`` (n,) [N·m];
    units rad/s, kg·m² and kg per N·m.

    The interpolation is piecewise linear; at a catalogue node the slope of the segment *above*
    the node is used (at the last node, the segment below). That is the one-sided derivative in the
    only feasible direction at the lower bound y = 1 (Υ_min is a catalogue node) and the one the
    former one-sided finite differences saw there; at an interior node it is one element of the
    (two-valued) directional derivative, chosen the same way at every call."""
    e = catalog.entries
    P = catalog.peak_torque
    peak = np.asarray(peak, dtype=float)
    if len(P) < 2:
        return {f: np.zeros_like(peak) for f in ("max_speed", "rotor_inertia", "mass")}
    i = np.clip(np.searchsorted(P, peak, side="right") - 1, 0, len(P) - 2)
    out = {}
    for f in ("max_speed", "rotor_inertia", "mass"):
        c = np.array([getattr(a, f) for a in e])
        out[f] = (c[i + 1] - c[i]) / (P[i + 1] - P[i])
    return out


def fd_terms(robot: Robot, p: PerformancePoint) -> bool:
    """Whether point p's terms are differenced numerically (module docstring): it carries a
    payload, or it has both speeds on an arm with angular task rows (the mixed bound)."""
    return bool(p.payload or (p.vel_lin and p.vel_ang and robot.n_task > robot.n_linear))


def _sym_eigvecs(S: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit eigenvectors of λ_min and λ_max of symmetric S (..., k, k): two (..., k) arrays."""
    _, V = np.linalg.eigh(S)
    return V[..., 0], V[..., -1]


def term_slopes(
    cap: Capability | PointCapability,
    p: PerformancePoint,
    rotor_inertia_slope: np.ndarray,
    max_speed_slope: np.ndarray,
    rows: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """∂lin_ℓ/∂Υ_k and ∂quad_ℓ/∂Υ_k, k = ℓ mod n (module docstring), (N, 2n) each [1], for a point
    without a payload and with at most one nonzero speed (or an arm without angular rows).

    ``cap`` is the :class:`pipeline.dce.capability.PointCapability` (or Capability) of the
    configurations, evaluated with the point (so with velocity terms when it has a speed);
    ``rotor_inertia_slope`` (n,) [kg·m²/(N·m)] and ``max_speed_slope`` (n,) [rad/s/(N·m)] are
    dI/dΥ and dω/dΥ (:func:`segment_slopes`). With ``rows`` (N,) (0 ≤ row < 2n), ∂quad is formed
    at that one row per configuration only (0 elsewhere): the eigenvectors and ∂H of one actuator
    instead of n."""
    d = cap.dce
    r, n = d.n_linear, d.n
    vd, wd, _, _, v, w = p.values
    dI, dw = rotor_inertia_slope, max_speed_slope
    R = rotor_speed_map(d.J_inv, cap.robot.transmission)  # (N, n, n) G J⁻¹
    N = R.shape[0]

    def dnorm(cols: slice) -> np.ndarray:  # ∂‖E_k,cols‖/∂I_k, (N, n)
        Ec, Rc = d.E[:, :, cols], R[:, :, cols]
        nrm = np.linalg.norm(Ec, axis=2)
        return np.divide((Ec * Rc).sum(axis=2), nrm, out=np.zeros_like(nrm), where=nrm > 0)

    lin_, ang_ = slice(0, r), slice(r, n)
    dlin = np.zeros((N, n))
    if vd:
        dlin += vd * dnorm(lin_) * dI
    if wd:
        dlin += wd * dnorm(ang_) * dI
    ups, om = cap.actuators.peak_torque, cap.actuators.max_speed
    for speed, cols in ((v, lin_), (w, ang_)):
        if speed:
            Rn = np.linalg.norm(R[:, :, cols], axis=2)  # S_k = Υ_k Rn_k / ω_k
            dlin += speed * (Rn / om - ups * Rn / om**2 * dw)
    dlin2 = np.concatenate([dlin, dlin], axis=1)
    dquad2 = np.zeros_like(dlin2)
    if v or w:
        # as coriolis_bound: the linear block when ‖ω‖ = 0 or there are no angular task rows
        speed, cols = (v, lin_) if (not w or n == r) else (w, ang_)
        dj = cap.dynamics.jacobian_derivative  # (N, n, n, n), D[:, a, i, l] = ∂J_ai/∂q_l
        assert dj is not None and cap.H is not None  # evaluated with the point: velocity terms
        D_sym = 0.5 * (dj + np.swapaxes(dj, 2, 3))
        if rows is None:  # every actuator m
            Rm, Hm = R, cap.H[:, :, cols, cols]
        else:  # the actuator of each configuration's row
            idx, act = np.arange(N), rows % n
            Rm, Hm = R[idx, act][:, None, :], cap.H[idx, act][:, None][:, :, cols, cols]
        Pm = (Rm @ D_sym.reshape(N, n, n * n)).reshape(N, -1, n, n)  # Σ_a (G J⁻¹)_ma D_sym[a]
        Jc = d.J_inv[:, None, :, cols]  # (N, 1, n, c): the block's columns of J⁻¹
        dH = -(np.swapaxes(Jc, 2, 3) @ Pm @ Jc)  # (N, m, c, c): ∂H_m/∂I_m, the block in use
        dH = 0.5 * (dH + np.swapaxes(dH, 2, 3))
        x_lo, x_hi = _sym_eigvecs(Hm)
        d_hi = np.einsum("nma,nmab,nmb->nm", x_hi, dH, x_hi)
        d_lo = np.einsum("nma,nmab,nmb->nm", x_lo, dH, x_lo)
        if rows is None:
            dquad2 = speed * speed * np.concatenate([d_hi, -d_lo], axis=1) * np.concatenate([dI, dI])[None, :]
        else:
            dquad2[idx, rows] = speed * speed * np.where(rows < n, d_hi[:, 0], -d_lo[:, 0]) * dI[act]
    return dlin2, dquad2


def fd_term_slopes(
    below: Capability | PointCapability, above: Capability | PointCapability, p: PerformancePoint, step: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Central differences of (t, lin, quad) of point p, (N, 2n) each [1]: ``below`` and
    ``above`` are the capabilities with every Υ_k stepped down and up at once (by ``step`` (n,)
    [N·m] in all, valid because row ℓ depends on Υ_(ℓ mod n) only)."""
    lo, hi = point_terms(below, p), point_terms(above, p)
    h = np.concatenate([step, step])[None, :]
    lin, quad, t = (np.divide(b - a, h, out=np.zeros_like(b), where=h > 0) for a, b in zip(lo, hi))
    return t, lin, quad


def row_slopes(
    lin: np.ndarray, quad: np.ndarray, dt: np.ndarray | float, dlin: np.ndarray, dquad: np.ndarray
) -> np.ndarray:
    """∂(t − φ(lin, quad))/∂Υ_k of each row ℓ, (N, 2n) [1], k = ℓ mod n, with φ = max over α ∈ [0, 1]
    of quad α² + lin α (:func:`pipeline.dce.points.peak_on_unit_interval`; ∂φ/∂lin = α*,
    ∂φ/∂quad = α*² at its maximiser α*)."""
    alpha = alpha_star(lin, quad)
    return dt - alpha * dlin - alpha * alpha * dquad


def alpha_star(lin: np.ndarray, quad: np.ndarray) -> np.ndarray:
    """The maximiser α* of :func:`pipeline.dce.points.peak_on_unit_interval`, branch by branch as it
    takes them: ∂φ/∂lin = α*, ∂φ/∂quad = α*²."""
    with np.errstate(divide="ignore", invalid="ignore"):
        vertex = np.where(quad < 0, lin / (-2.0 * quad), np.inf)
    return np.where(vertex >= 1.0, 1.0, np.where(lin > 0, vertex, 0.0))


def scale_slopes(
    lin: np.ndarray,
    quad: np.ndarray,
    scale: np.ndarray,
    row: np.ndarray,
    dt: np.ndarray,
    dlin: np.ndarray,
    dquad: np.ndarray,
) -> np.ndarray:
    """∂α/∂Υ_k of the point scale α (:func:`pipeline.dce.points.point_scale`), (N,) [1/(N·m)], for
    k the actuator of the limiting row ℓ* (``row``; α depends on no other actuator locally).

    α = s is the smallest positive root of quad_ℓ* s² + lin_ℓ* s − t_ℓ* = 0; by the implicit
    function theorem

        ∂s/∂Υ_k = (∂t/∂Υ_k − s ∂lin/∂Υ_k − s² ∂quad/∂Υ_k) / (2 quad s + lin)   (row ℓ*),

    with the term slopes ``dt``, ``dlin``, ``dquad`` (N, 2n) of :func:`term_slopes` (dt = 1) or
    :func:`fd_term_slopes`. 0 where no row binds (α = inf, row −1), where α = 0 (singular J,
    gravity beyond an actuator), and at a tangent root (:data:`TANGENT_TOL`). Where two rows
    tie, α has one-sided derivatives only; the row :func:`point_scale` reports is used."""
    N = len(scale)
    ok = (row >= 0) & np.isfinite(scale) & (scale > 0)
    idx, ri = np.arange(N), np.where(ok, row, 0)
    s = np.where(ok, scale, 0.0)
    L, Qd = lin[idx, ri], quad[idx, ri]
    den = 2.0 * Qd * s + L
    num = dt[idx, ri] - s * dlin[idx, ri] - s * s * dquad[idx, ri]
    ok &= np.abs(den) > TANGENT_TOL * (np.abs(L) + 2.0 * np.abs(Qd) * s)
    return np.divide(num, den, out=np.zeros(N), where=ok)


@dataclass(frozen=True)
class ScaleGradient:
    """What :func:`point_scale_slopes` needs besides the capability: dI/dΥ (n,) [kg·m²/(N·m)] and
    dω/dΥ (n,) [rad/s/(N·m)] of the catalogue at the actuators (:func:`segment_slopes`), and the
    actuator sets with every Υ_k stepped down (``below``) and up (``above``), for the points
    whose terms are differenced (:func:`fd_terms`; None when there are none)."""

    rotor_inertia_slope: np.ndarray
    max_speed_slope: np.ndarray
    below: ActuatorSet | None = None
    above: ActuatorSet | None = None

    @property
    def step(self) -> np.ndarray:
        """(n,) [N·m]: Υ_above − Υ_below."""
        assert self.below is not None and self.above is not None
        return self.above.peak_torque - self.below.peak_torque


def point_scale_slopes(
    cap: Capability | PointCapability,
    grad: ScaleGradient,
    below: Capability | PointCapability | None = None,
    above: Capability | PointCapability | None = None,
) -> np.ndarray:
    """(k, N) [1/(N·m)]: ∂α_pj/∂Υ of each point p of ``cap.points`` at each configuration j,
    with respect to the peak torque of the actuator of the limiting row (:func:`scale_slopes`).

    ``below``, ``above``: the capabilities (same configurations) at ``grad.below`` and
    ``grad.above``, evaluated with (at least) the points :func:`fd_terms` selects; needed only
    when there are such points."""
    out = np.zeros((len(cap.points), cap.dce.T.shape[0]))
    for i, (p, res) in enumerate(zip(cap.points, cap.point_results)):
        lin, quad, _ = point_terms(cap, p)
        if fd_terms(cap.robot, p):
            assert below is not None and above is not None
            dt, dlin, dquad = fd_term_slopes(below, above, p, grad.step)
        else:
            rows = np.where(res.row >= 0, res.row, 0)  # only the limiting row is read
            dlin, dquad = term_slopes(cap, p, grad.rotor_inertia_slope, grad.max_speed_slope, rows)
            dt = np.ones_like(dlin)
        out[i] = scale_slopes(lin, quad, res.scale, res.row, dt, dlin, dquad)
    return out
