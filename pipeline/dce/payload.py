r"""Payload capacity: the payload masses m [kg] with which each configuration still meets a point.

**The model.** A payload body of mass m sits at the operational frame, on top of any fixed
``[robot.payload]``: centre of mass c (3,) [m] in the operational frame, inertia about c equal to
m·I₁ (I₁ [m²], :class:`~pipeline.model.levels.PayloadGeometry`; a point mass by default). Its
spatial inertia is m·Y₁, linear in m for fixed geometry (c, I₁). Every dynamic quantity is linear
in the inertias of the bodies, so with the m-independent parts (links, fixed payload, motors,
rotors; subscript 0) and the per-kg parts (a model whose only inertia is a 1 kg payload; subscript 1):

    A(m) = A₀ + m A₁,  A₁ = J_cᵀ J_c + J_ωᵀ R I₁ Rᵀ J_ω     [kg·m² per kg]
    g(m) = g₀ + m g₁,  g₁ = J_cᵀ (0, 0, 9.81)               [N·m per kg]
    Γ(m) = Γ₀ + m Γ₁   (Christoffel symbols of A(m), linear in A)
    J, J̇: kinematic, independent of m

(J_c, J_ω: linear Jacobian of the payload com and angular Jacobian, world frame). Hence, motor
side, E(m) = G⁻ᵀ A(m) J⁻¹ = E₀ + m E₁, 𝔾(m) = 𝔾₀ + m 𝔾₁, and the Coriolis forms of
:mod:`~pipeline.dce.velocity`, H_j = J⁻ᵀ Σ_k (G⁻ᵀ)_jk (Γ_k − Σ_a (A J⁻¹)_ka D_sym[a]) J⁻¹, are
affine in (Γ, A), so H(m) = H₀ + m H₁ with H₁ = coriolis_forms(Γ₁, D, A₁) exactly. ℰ = G⁻ᵀ Jᵀ and
the speed–torque loss 𝕊 do not depend on m. The parts are computed once per batch
(:func:`payload_parts`: one more :func:`~pipeline.dce.dynamics.compute` on the 1 kg model; for a
point mass at the operational point in closed form, :func:`_point_mass_parts`, where H₁ = 0).

**Why the feasible set is an interval.** A point p = (‖v̇‖, ‖ω̇‖, ‖𝓕‖, ‖𝓜‖, ‖v‖, ‖ω‖) is met when
its scale is ≥ 1 (seed 001 eq. 11–12, :mod:`~pipeline.dce.points`), i.e. when every row k holds
for all α ∈ [0, 1]:

    F_k(m) = max_{α∈[0,1]} [α lin_k(m) + α² quad_k(m)] − t_k(m) ≤ 0,
    lin_k(m) = ‖v̇‖ ‖E_v,i(m)‖ + ‖ω̇‖ ‖E_ω,i(m)‖ + 𝔽_k·(‖𝓕‖, ‖𝓜‖) + 𝕊_k·(‖v‖, ‖ω‖),
    quad_k(m) = ℂ_k(H(m)),   t_k(m) = Υ_bound,i − 𝔾_k(m)          (i = k mod n).

Each piece is convex in m: a norm of an affine function (‖E_v,i(m)‖, times ‖v̇‖ ≥ 0) is convex;
ℂ_k is λ_max(H_jv(m)) ‖v‖² (or −λ_min = λ_max(−H_jv)), and λ_max of an affine symmetric matrix is
convex; the mixed-speed bound min_d 2 λ_max(K(m) − d Σ) is the partial minimum of a function
jointly convex in (m, d), hence convex (its min with the Cauchy–Schwarz bound only removes
round-off: that bound is one of the d); −t_k(m) is affine. For each fixed α ≥ 0,
α lin_k + α² quad_k − t_k is then a non-negative combination of convex functions, and F_k, their
maximum over α, is convex. The sublevel set {m : F_k(m) ≤ 0} of a convex function is an interval,
and so is the intersection over rows and with [0, bound]: the feasible payloads are [m_min, m_max]
or empty. scale(m) itself is *not* monotone (a payload can unload a joint that gravity loads), so
m_min > 0 happens; only the set's convexity is used. "Hold" (gravity only) is the point p = 0:
t_k(m) ≥ 0, affine rows.

**How the ends are found** (vectorised over the batch), :func:`payload_interval`:

- *exact*, for static points (‖v‖ = ‖ω‖ = 0) with at most one of ‖v̇‖, ‖ω̇‖ nonzero, and for hold:
  row k reads w ‖e₀ + m e₁‖ ≤ s₀ − γ m (w the one nonzero acceleration magnitude, e the row of
  E_v or E_ω, s₀ = 𝕋₀,k − 𝔽_k·(‖𝓕‖, ‖𝓜‖), γ = 𝔾₁,k). Squaring gives the quadratic
  P(m) = ‖w e₀ + m w e₁‖² − (s₀ − γ m)² ≤ 0 together with s₀ − γ m ≥ 0; the row's interval has its
  ends among the real roots of P, the root of s₀ − γ m and 0, bound. These candidates split
  [0, bound] into pieces on which feasibility is constant; testing each piece's midpoint in the
  unsquared form gives the row's interval exactly (up to round-off), and the intersection over
  rows the answer. The limiting row is the one whose upper end is smallest.
- *bisection*, otherwise (points with speeds, or with both ‖v̇‖ and ‖ω̇‖ nonzero): on the convex
  function F(m) = max_k F_k(m)/Υ_bound,k. Where F(0) ≤ 0, m_min = 0 and m_max is bisected on
  [0, bound]; where F(0) > 0 but F(bound) ≤ 0, m_max = bound and m_min is bisected; where both are
  > 0, a golden-section search of the (unimodal) F looks for a feasible m first (stopping early
  where the convexity lower bound of F on its bracket is positive: then no m is feasible), and the
  two ends are then bisected on either side of it. The "bisection" is a bracketing search that uses
  the convexity of F (regula falsi and extrapolated secants, with bisection steps as a safeguard,
  :func:`_boundary`); it stops at a quarter of the tolerance; the reported m_max is feasible and
  within the tolerance of the true end, m_min likewise. A feasible interval shorter than the
  tolerance may be missed (reported empty). The limiting row is argmax_k F_k(m_max).
  Single-speed points read the 3 x 3 speed blocks of H₀ and H₁ packed once per batch.

Singular configurations (J⁻¹ undefined) have an empty set for every point that needs J⁻¹ (any
acceleration or speed); force-only points and hold do not need it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from pipeline.dce import dynamics as dyn
from pipeline.dce.matrices import DCE, row_norms
from pipeline.dce.points import peak_on_unit_interval as _phi
from pipeline.dce.points import point_terms as _point_terms
from pipeline.dce.velocity import beyond_speed_limit, coriolis_bound, coriolis_forms, moving_speed_ratios
from pipeline.errors import InputError
from pipeline.model.actuators import Actuator, ActuatorSet
from pipeline.model.levels import PayloadCapacity, PayloadGeometry, PerformancePoint
from pipeline.model.robot import Robot

if TYPE_CHECKING:  # capability imports this module; facets and points are imported lazily here
    from pipeline.dce.capability import Capability, PointCapability, _Owner
    from pipeline.dce.facets import FacetDCE
    from pipeline.dce.points import PointResult

#: A function of payload masses m (len(idx),) [kg] at configurations idx: F(m, idx) (len(idx),).
MassFunction = Callable[[np.ndarray, np.ndarray], np.ndarray]

#: Name of the gravity-only case in :func:`payload_capacity`'s result.
HOLD = "hold"


def payload_inertia(geometry: PayloadGeometry, mass: float) -> pin.Inertia:
    """The payload's spatial inertia in the operational frame for ``mass`` [kg]."""
    return pin.Inertia(float(mass), np.asarray(geometry.com, dtype=float), float(mass) * geometry.inertia_matrix)


def attach(model: pin.Model, frame_id: int, inertia: pin.Inertia) -> pin.Model:
    """A copy of ``model`` with ``inertia`` (given in frame ``frame_id``) added to the frame's parent body."""
    model = model.copy()
    f = model.frames[frame_id]
    model.inertias[f.parentJoint] = model.inertias[f.parentJoint] + f.placement.act(inertia)
    return model


def with_payload(robot: Robot, geometry: PayloadGeometry, mass: float) -> Robot:
    """``robot`` carrying the payload body of ``mass`` [kg] on top of its fixed payload."""
    return replace(robot, model=attach(robot.model, robot.frame_id, payload_inertia(geometry, mass)))


def unit_model(robot: Robot, geometry: PayloadGeometry) -> pin.Model:
    """The robot's kinematic tree with every body massless except a 1 kg payload (the per-kg model)."""
    model = robot.model.copy()
    for i in range(model.njoints):
        model.inertias[i] = pin.Inertia.Zero()
    return attach(model, robot.frame_id, payload_inertia(geometry, 1.0))


@dataclass(frozen=True)
class PayloadParts:
    """The per-kg parts of one batch (N configurations, n actuators, R mode rows), motor side.

    ``E1`` (N, R/2, m) [N·m per (m/s²) or (rad/s²), per kg]: E(m) = E₀ + m E1 (the mode's upper
    rows; for n = m, E = G⁻ᵀ A J⁻¹ and R = 2n); ``G1`` (N, R) [N·m/kg]: 𝔾(m) = 𝔾₀ + m G1;
    ``H1`` (N, R/2, m, m) or None [N·m per (m/s)² or (rad/s)², per kg]: H(m) = H₀ + m H1;
    ``G1_static`` (N, 2n) [N·m/kg]: the static rows' [G⁻ᵀ g₁; −G⁻ᵀ g₁] (hold);
    ``mass_matrix1`` (N, n, n) [kg·m²/kg], ``gravity1`` (N, n) [N·m/kg] and ``christoffel1``
    (N, n, n, n) or None, joint side. ``affine`` is False for an arm with m < n whose payload
    acceleration the task rows do not fix (module docstring): E1, G1 and H1 are then None and
    the rows are rebuilt at each mass (:func:`rows_at_mass`)."""

    geometry: PayloadGeometry
    E1: np.ndarray | None
    G1: np.ndarray | None
    H1: np.ndarray | None
    mass_matrix1: np.ndarray
    gravity1: np.ndarray
    G1_static: np.ndarray
    affine: bool = True
    christoffel1: np.ndarray | None = None


def _twice_signed(x: np.ndarray) -> np.ndarray:
    return np.concatenate([x, -x], axis=1)


def payload_parts(robot: Robot, d: dyn.Dynamics, dce: DCE, geometry: PayloadGeometry, velocity: bool) -> PayloadParts:
    """Per-kg parts for the configurations of ``d`` (:class:`~pipeline.dce.dynamics.Dynamics`)
    and their DCE rows ``dce`` (:class:`~pipeline.dce.matrices.DCE` or, m < n, FacetDCE).

    One :func:`~pipeline.dce.dynamics.compute` on :func:`unit_model` with massless, inertia-free
    actuators: its mass matrix is A₁, its gravity g₁, its Christoffel symbols Γ₁ (see the module
    docstring). ``velocity`` also builds H₁ (needs ``d.jacobian_derivative``). A point mass at the
    operational point of an arm with the three linear task rows takes the closed form of
    :func:`_point_mass_parts` instead."""
    fast = _point_mass_parts(robot, d, dce, geometry, velocity)
    if fast is not None:
        return fast
    n = robot.n
    zero = ActuatorSet("zero", tuple(Actuator(f"zero{i}", 1.0, 1.0, 0.0, 0.0) for i in range(n)))
    d1 = dyn.compute(replace(robot, model=unit_model(robot, geometry)), d.q, zero, velocity=velocity)
    G_inv_T = np.linalg.inv(robot.transmission).T
    g1 = _twice_signed(d1.gravity @ G_inv_T.T)
    if robot.redundant:  # K(m) = J A(m)⁻¹ Gᵀ moves with m: rows rebuilt per mass (rows_at_mass)
        return PayloadParts(
            geometry, None, None, None, d1.mass_matrix, d1.gravity, g1, affine=False, christoffel1=d1.christoffel
        )
    J_inv = dce.J_inv
    E1 = G_inv_T @ d1.mass_matrix @ J_inv
    H1 = None
    if velocity:
        # d1 is computed with velocity; d must have been too (docstring)
        assert d1.christoffel is not None and d.jacobian_derivative is not None
        H1 = coriolis_forms(d1.christoffel, d.jacobian_derivative, d1.mass_matrix, J_inv, robot.transmission)
    return PayloadParts(geometry, E1, g1, H1, d1.mass_matrix, d1.gravity, g1)


def _point_mass_parts(
    robot: Robot, d: dyn.Dynamics, dce: DCE, geometry: PayloadGeometry, velocity: bool
) -> PayloadParts | None:
    """The per-kg parts of a point mass at the operational point in closed form, or None unless
    the geometry is one (com 0, no inertia) and the task's first rows are the three linear ones.

    The payload's velocity is J_v q̇ (J_v the linear rows of the task Jacobian), so
    A₁ = J_vᵀ J_v and g₁ = −J_vᵀ a_g (a_g the model gravity [m/s²]). Its acceleration is the
    task's linear acceleration v̇ = J_v q̈ + J̇_v q̇ (the task rows fix it), so the payload acts on
    the arm exactly as the wrench m (v̇ − a_g; 0) would: every DCE row k gains
    m ℓ_k,v·(v̇ − a_g), ℓ_k the row's force coefficients (``dce.calE``: G⁻ᵀ Jᵀ for n = m and in
    "dce" mode, Λ⁻¹ν for a facet ν). Hence E₁ = ℓ_v in the linear columns (0 in the angular
    ones), 𝔾₁ = −ℓ_v·a_g, and no Coriolis part: H₁ = 0 (the payload's Coriolis torque
    J_vᵀ J̇_v q̇ is inside m v̇). For n = m, E₁ = G⁻ᵀ A₁ J⁻¹ (J_v J⁻¹ = [I 0]). For m < n this
    also leaves the dynamically consistent inverse unchanged: A(m) J⁺₀ = Jᵀ Λ₀ + m J_vᵀ [I 0]
    = Jᵀ Λ(m), so J⁺(m) = J⁺₀, and the speed terms do not depend on m either. The facets of
    the payload-free arm stay exact: the feasible set is an interval as for n = m."""
    if tuple(robot.task_rows[:3]) != (0, 1, 2) or any(geometry.com) or any(geometry.inertia_per_kg):
        return None
    Jv = d.jacobian[:, :3, :]
    JvT = np.swapaxes(Jv, 1, 2)
    a_g = np.asarray(robot.model.gravity.linear, dtype=float)
    E1 = np.zeros_like(dce.E)
    E1[..., :3] = dce.calE[..., :3]
    G1 = _twice_signed(-(E1[..., :3] @ a_g))
    G1_static = _twice_signed(-(dce.static.calE[..., :3] @ a_g))
    N, rows, m = dce.E.shape
    H1 = np.zeros((N, rows, m, m)) if velocity else None
    return PayloadParts(geometry, E1, G1, H1, JvT @ Jv, -(JvT @ a_g), G1_static)


def rows_at_mass(
    robot: Robot,
    d: dyn.Dynamics,
    actuators: ActuatorSet,
    parts: PayloadParts,
    mass: np.ndarray,
    idx: np.ndarray | slice = slice(None),
) -> FacetDCE:
    """The mode's DCE rows (FacetDCE) of the configurations ``idx`` of an arm with m < n, each
    carrying ``mass`` (len(idx),) [kg] of the payload body: the dynamics A₀ + m A₁, g₀ + m g₁,
    Γ₀ + m Γ₁ of ``d`` and ``parts`` (exact, linear in the inertias), rebuilt into facets (or
    "dce" rows) for that mass."""
    from pipeline.dce.facets import facet_dce

    mm = np.asarray(mass, dtype=float)
    d = d.block(idx)  # type: ignore[arg-type]
    gam = None
    if d.christoffel is not None and parts.christoffel1 is not None:
        gam = d.christoffel + mm[:, None, None, None] * parts.christoffel1[idx]
    return facet_dce(
        d.mass_matrix + mm[:, None, None] * parts.mass_matrix1[idx],
        d.gravity + mm[:, None] * parts.gravity1[idx],
        d.jacobian,
        robot.transmission,
        actuators.peak_torque,
        actuators.max_speed,
        robot.n_linear,
        robot.redundancy,
        gam,
        d.jacobian_derivative if gam is not None else None,
    )


@dataclass(frozen=True)
class _Rows:
    """The rows of one point as functions of m (see the module docstring), for a batch."""

    E0: np.ndarray  # (N, n, n)
    E1: np.ndarray  # (N, n, n)
    const: np.ndarray  # (N, 2n) 𝔽·(‖𝓕‖, ‖𝓜‖) + 𝕊·(‖v‖, ‖ω‖)
    T0: np.ndarray  # (N, 2n)
    G1: np.ndarray  # (N, 2n)
    H0: np.ndarray | None
    H1: np.ndarray | None
    point: PerformancePoint
    r: int
    #: single-speed points with a 3 x 3 speed block: (H₀, H₁) of that block, packed as the six
    #: entries (00, 11, 22, 01, 02, 12), each (6, N, n) contiguous; see :func:`_packed_blocks`
    packed: tuple[np.ndarray, np.ndarray] | None = None

    def at(self, m: np.ndarray, idx: np.ndarray | slice = slice(None)) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """lin, quad, t (len(m), 2n) at payload m (per configuration of ``idx``)."""
        vd, wd, _, _, v, w = self.point.values
        mm = np.asarray(m, dtype=float)
        lin = self.const[idx].copy()
        if vd or wd:
            A = row_norms(self.E0[idx] + mm[:, None, None] * self.E1[idx], self.r)
            lin += A[..., 0] * vd + A[..., 1] * wd
        if self.packed is not None:
            P0, P1 = self.packed
            lo, hi = _eig3_packed(P0[:, idx] + mm[None, :, None] * P1[:, idx])
            s2 = v * v if v else w * w
            quad = np.concatenate([hi, -lo], axis=1) * s2
        elif v or w:
            # a point with velocities is evaluated with velocity terms: H₀ and the parts' H₁ exist
            assert self.H0 is not None and self.H1 is not None
            quad = coriolis_bound(self.H0[idx] + mm[:, None, None, None] * self.H1[idx], self.r, v, w)
        else:
            quad = np.zeros_like(lin)
        return lin, quad, self.T0[idx] - mm[:, None] * self.G1[idx]


def _pack3(H: np.ndarray, cols: slice) -> np.ndarray:
    """The six entries (00, 11, 22, 01, 02, 12) of the symmetric 3 x 3 blocks H[:, j, cols, cols],
    (6, N, n) contiguous."""
    B = H[:, :, cols, cols]
    return np.stack([B[..., 0, 0], B[..., 1, 1], B[..., 2, 2], B[..., 0, 1], B[..., 0, 2], B[..., 1, 2]])


def _eig3_packed(P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(λ_min, λ_max) of symmetric 3 x 3 matrices given by their six packed entries P (6, ...):
    the trigonometric solution of :func:`~pipeline.dce.velocity.extreme_eigenvalues`."""
    a00, a11, a22, a01, a02, a12 = P
    q = (a00 + a11 + a22) / 3.0
    off = a01 * a01 + a02 * a02 + a12 * a12
    d0, d1, d2 = a00 - q, a11 - q, a22 - q
    p = np.sqrt((d0 * d0 + d1 * d1 + d2 * d2 + 2.0 * off) / 6.0)
    safe = np.where(p > 0, p, 1.0)
    b00, b11, b22 = d0 / safe, d1 / safe, d2 / safe
    b01, b02, b12 = a01 / safe, a02 / safe, a12 / safe
    det = b00 * (b11 * b22 - b12 * b12) - b01 * (b01 * b22 - b12 * b02) + b02 * (b01 * b12 - b11 * b02)
    phi = np.arccos(np.clip(0.5 * det, -1.0, 1.0)) / 3.0
    lmax = q + 2.0 * p * np.cos(phi)
    lmin = q + 2.0 * p * np.cos(phi + 2.0 * np.pi / 3.0)
    return lmin, lmax


def point_rows(
    dce: DCE, S_v: np.ndarray, S_w: np.ndarray, H: np.ndarray | None, parts: PayloadParts, point: PerformancePoint
) -> _Rows:
    """The m-dependent rows of ``point`` from the m-independent DCE (``dce``: a
    :class:`~pipeline.dce.matrices.DCE` or FacetDCE), speed–torque losses S_v, S_w (N, R), H₀ and
    the (affine) parts."""
    assert parts.E1 is not None and parts.G1 is not None  # affine parts (payload_parts)
    _, _, f, mo, v, w = point.values
    const = dce.F[..., 0] * f + dce.F[..., 1] * mo + S_v * v + S_w * w
    r = dce.n_linear
    packed = None
    if (v or w) and not (v and w) and H is not None and parts.H1 is not None:
        cols = slice(0, r) if v else slice(r, H.shape[-1])
        if len(range(*cols.indices(H.shape[-1]))) == 3:
            packed = (_pack3(H, cols), _pack3(parts.H1, cols))
    return _Rows(dce.E, parts.E1, const, dce.T, parts.G1, H, parts.H1, point, r, packed)


def hold_rows(dce: DCE, parts: PayloadParts) -> _Rows:
    """The rows of "hold" (the arm at rest holding the payload, q̈ = 0): the static rows
    |G⁻ᵀ (g₀ + m g₁)| <= Υ_bound, affine in m for every arm and geometry."""
    st = dce.static
    zero = np.zeros_like(st.T)
    return _Rows(st.calE, st.calE, zero, st.T, parts.G1_static, None, None, PerformancePoint(name=HOLD), dce.n_linear)


def point_terms(
    dce: DCE,
    S_v: np.ndarray,
    S_w: np.ndarray,
    H: np.ndarray | None,
    parts: PayloadParts,
    point: PerformancePoint,
    mass: float,
    pc: Capability | PointCapability | _Owner | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """lin, quad, t (N, R) of eq. 11 for ``point`` carrying ``mass`` kg of payload. Parts that are
    not affine (m < n, :func:`rows_at_mass`) need ``pc``, an object with the fields ``robot``,
    ``dynamics`` and ``actuators`` (a Capability or PointCapability)."""
    N = dce.E.shape[0]
    if parts.affine:
        return point_rows(dce, S_v, S_w, H, parts, point).at(np.full(N, float(mass)))
    if pc is None:
        raise InputError("expected pc: a redundant arm's payload rows are rebuilt per mass", key="pc")
    f = rows_at_mass(pc.robot, pc.dynamics, pc.actuators, parts, np.full(N, float(mass)))
    lin, quad = _point_terms(f.A, f.F, f.S_v, f.S_w, f.H, f.n_linear, point.values)
    return lin[:, 0], quad[:, 0], f.T


@dataclass(frozen=True)
class PayloadInterval:
    """The feasible payloads [m_min, m_max] ⊂ [0, bound] of one point over a batch.

    ``m_min``, ``m_max`` (N,) [kg], NaN where the set is empty; ``row`` (N,) the limiting DCE row
    at m_max (-1 where empty or where m_max is the bound), ``actuator`` (N,) its 0-based actuator
    (-1 likewise); ``method`` "exact", "bisection" or "search"; ``gap`` (N,) bool: the search
    found feasible payloads that are not one interval ([m_min, m_max] is then their hull)."""

    m_min: np.ndarray
    m_max: np.ndarray
    row: np.ndarray
    method: str
    actuator: np.ndarray | None = None
    gap: np.ndarray | None = None


def _violation(rows: _Rows, m: np.ndarray, idx: np.ndarray, peak2: np.ndarray) -> np.ndarray:
    """(len(idx), R) F_k(m)/Υ_bound,k: ≤ 0 where row k meets the point at payload m (``peak2``
    (N, R): each row's scale, the peak torque of its limiting actuator)."""
    lin, quad, t = rows.at(m, idx)
    return (_phi(lin, quad) - t) / peak2[idx]


def _exact(rows: _Rows, bound: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-row quadratic solution (module docstring) for static points with ≤ 1 acceleration.

    Rows k and R/2 + k share the row of E: its dot products (u₀·u₀, u₀·u₁, u₁·u₁) are formed
    once, and ‖u₀ + m u₁‖ at the pieces' midpoints from them."""
    vd, wd = rows.point.values[:2]
    s0 = rows.T0 - rows.const
    gam = rows.G1
    if vd or wd:
        m, r = rows.E0.shape[2], rows.r
        cols = slice(0, r) if vd else slice(r, m)
        wgt = vd if vd else wd
        u0, u1 = wgt * rows.E0[:, :, cols], wgt * rows.E1[:, :, cols]
        p00, p01, p11 = (np.tile(np.einsum("nkd,nkd->nk", x, y), 2) for x, y in ((u0, u0), (u0, u1), (u1, u1)))
    else:  # hold: no acceleration, affine rows
        p00 = p01 = p11 = np.zeros_like(s0)
    a = p11 - gam * gam
    b = p01 + s0 * gam
    c = p00 - s0 * s0
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        sq = np.sqrt(np.maximum(b * b - a * c, 0.0))  # clamped: a spurious candidate only splits a piece
        qq = -(b + np.where(b >= 0, sq, -sq))
        r1 = np.where(a != 0, qq / a, -c / (2 * b))
        r2 = np.where(qq != 0, c / qq, np.nan)
        rs = s0 / gam
    c1, c2, c3 = (np.clip(np.nan_to_num(x, nan=0.0, posinf=bound, neginf=0.0), 0.0, bound) for x in (r1, r2, rs))
    c1, c2 = np.minimum(c1, c2), np.maximum(c1, c2)  # sorting network: c1 ≤ c2 ≤ c3
    c2, c3 = np.minimum(c2, c3), np.maximum(c2, c3)
    c1, c2 = np.minimum(c1, c2), np.maximum(c1, c2)
    lo_c = np.stack([np.zeros_like(s0), c1, c2, c3], axis=2)
    hi_c = np.stack([c1, c2, c3, np.full_like(s0, bound)], axis=2)
    mid = 0.5 * (lo_c + hi_c)
    lhs = np.sqrt(np.maximum(p00[..., None] + mid * (2.0 * p01[..., None] + mid * p11[..., None]), 0.0))
    ok = (hi_c > lo_c) & (lhs <= s0[..., None] - gam[..., None] * mid)
    any_ok = ok.any(axis=2)
    row_lo = np.where(ok, lo_c, np.inf).min(axis=2)
    row_hi = np.where(ok, hi_c, -np.inf).max(axis=2)
    m_lo, m_hi = row_lo.max(axis=1), row_hi.min(axis=1)
    empty = ~any_ok.all(axis=1) | (m_lo > m_hi)
    row = np.argmin(row_hi, axis=1)
    row = np.where(empty | (m_hi >= bound), -1, row)
    return np.where(empty, np.nan, m_lo), np.where(empty, np.nan, m_hi), row


def _convex_lower_bound(x: tuple[np.ndarray, ...], f: tuple[np.ndarray, ...]) -> np.ndarray:
    """A lower bound of a convex function on [x0, x3] from its values f at x0 < x1 < x2 < x3 (4
    arrays each): on [x0, x1] and [x2, x3] the secant through (x1, x2) extended, on [x1, x2] the
    larger of the secants through (x0, x1) and (x2, x3) extended (three-slope inequality)."""
    x0, x1, x2, x3 = x
    f0, f1, f2, f3 = f
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        s12 = (f2 - f1) / (x2 - x1)
        sa = (f1 - f0) / (x1 - x0)
        sb = (f3 - f2) / (x3 - x2)
        outer = np.minimum(np.minimum(f1, f1 + s12 * (x0 - x1)), np.minimum(f2, f2 + s12 * (x3 - x2)))
        xc = np.clip((f2 - f1 + sa * x1 - sb * x2) / (sa - sb), x1, x2)

        def env(x: np.ndarray) -> np.ndarray:
            return np.maximum(f1 + sa * (x - x1), f2 + sb * (x - x2))

        mid = np.minimum(np.minimum(env(x1), env(x2)), np.where(np.isfinite(xc), env(xc), np.inf))
    lb = np.minimum(outer, mid)
    return np.where(np.isnan(lb), -np.inf, lb)


def _golden(
    F: MassFunction, idx: np.ndarray, f_lo: np.ndarray, f_hi: np.ndarray, bound: float, tol: float
) -> tuple[np.ndarray, np.ndarray]:
    """A feasible payload (F ≤ 0) and F there per configuration of ``idx`` where F(0) = f_lo > 0
    and F(bound) = f_hi > 0, NaN where none is found: golden-section search of the convex F. A
    configuration leaves the search as soon as a feasible point is found or the convexity lower
    bound of F on the bracket (:func:`_convex_lower_bound`; outside the bracket F exceeds a value
    inside it) is positive: no feasible payload then."""
    g = (np.sqrt(5.0) - 1.0) / 2.0
    found, f_found = np.full(idx.size, np.nan), np.full(idx.size, np.nan)
    act: np.ndarray = np.arange(idx.size)
    lo: np.ndarray
    hi: np.ndarray
    lo, hi = np.zeros(idx.size), np.full(idx.size, bound)
    x1, x2 = hi - g * (hi - lo), lo + g * (hi - lo)
    f1, f2 = F(x1, idx), F(x2, idx)
    for _ in range(int(np.ceil(np.log(bound / tol) / -np.log(g))) + 1):
        hit1, hit2 = f1 <= 0, f2 <= 0
        found[act] = np.where(hit1, x1, np.where(hit2, x2, np.nan))
        f_found[act] = np.where(hit1, f1, np.where(hit2, f2, np.nan))
        keep = ~(hit1 | hit2) & (_convex_lower_bound((lo, x1, x2, hi), (f_lo, f1, f2, f_hi)) <= 0)
        if not keep.all():
            act, lo, hi, x1, x2, f_lo, f1, f2, f_hi = (a[keep] for a in (act, lo, hi, x1, x2, f_lo, f1, f2, f_hi))
        if not act.size:
            break
        left = f1 < f2  # the minimum lies in [lo, x2]
        f_hi, f_lo = np.where(left, f2, f_hi), np.where(left, f_lo, f1)
        hi, lo = np.where(left, x2, hi), np.where(left, lo, x1)
        nx = np.where(left, hi - g * (hi - lo), lo + g * (hi - lo))
        fn = F(nx, idx[act])
        x1, x2 = np.where(left, nx, x2), np.where(left, x1, nx)
        f1, f2 = np.where(left, fn, f2), np.where(left, f1, fn)
    else:
        found[act] = np.where(f1 <= 0, x1, np.where(f2 <= 0, x2, np.nan))
        f_found[act] = np.where(f1 <= 0, f1, np.where(f2 <= 0, f2, np.nan))
    return found, f_found


def _boundary(
    F: MassFunction, idx: np.ndarray, a: np.ndarray, fa: np.ndarray, b: np.ndarray, fb: np.ndarray, tol: float
) -> np.ndarray:
    """The end of the feasible interval between a feasible a (F(a) = fa ≤ 0) and an infeasible b
    (fb > 0), per configuration of ``idx`` (a < b for the upper end, a > b for the lower one):
    the last feasible point once |b − a| ≤ tol/4, so within tol/4 of the true end and feasible.

    The steps use the convexity of F. The secant of (a, b) lies above F between them, so its
    root is feasible (regula falsi: a moves). The line through the last two feasible points lies
    below F beyond them, so its root is no further than the end (extrapolation: b moves,
    typically). Alternating the two closes the bracket from both sides, superlinearly for a
    smooth F. Where two steps did not halve the bracket the next two are bisections, and a step
    not strictly inside the bracket becomes one, so the bracket at least halves every four steps
    whatever F looks like (kinks where the limiting row changes, round-off). Each step's point is
    evaluated: a and b stay proven."""
    out = a.copy()
    act = np.arange(idx.size)
    pa, pfa = np.full(idx.size, np.nan), np.full(idx.size, np.nan)  # the previous feasible point
    ref = np.abs(b - a)  # the bracket two steps ago
    slow = np.zeros(idx.size, dtype=bool)
    it = 0
    while True:
        width = np.abs(b - a)
        done = width <= 0.25 * tol
        if done.any():
            out[act[done]] = a[done]
            keep = ~done
            act, a, fa, b, fb, pa, pfa, ref, slow, width = (
                x[keep] for x in (act, a, fa, b, fb, pa, pfa, ref, slow, width)
            )
        if not act.size:
            return out
        if it % 2 == 0 and it:
            slow, ref = width > 0.5 * ref, width
        mid = 0.5 * (a + b)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            x = a - fa * (b - a) / (fb - fa)  # regula falsi
            if it % 2:
                ext = a - fa * (a - pa) / (fa - pfa)
                x = np.where(np.isfinite(ext), ext, x)
        x = np.where(~slow & np.isfinite(x) & ((x - a) * (x - b) < 0), x, mid)
        fx = F(x, idx[act])
        good = fx <= 0
        pa, pfa = np.where(good, a, pa), np.where(good, fa, pfa)
        a, fa = np.where(good, x, a), np.where(good, fx, fa)
        b, fb = np.where(good, b, x), np.where(good, fb, fx)
        it += 1


def _bisect(rows: _Rows, bound: float, tol: float, peak2: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Bisection on the convex F(m) = max_k F_k(m)/Υ_bound,k (module docstring)."""
    N = rows.T0.shape[0]
    every = np.arange(N)

    def F(m: np.ndarray, idx: np.ndarray) -> np.ndarray:
        return _violation(rows, m, idx, peak2).max(axis=1)

    f0, fM = F(np.zeros(N), every), F(np.full(N, bound), every)
    feas0, feasM = f0 <= 0, fM <= 0
    inner = np.full(N, np.nan)  # a feasible payload per configuration, F there
    inner[feas0] = 0.0
    inner[~feas0 & feasM] = bound
    f_inner = np.where(feas0, f0, fM)
    # Golden-section search of the convex F for a feasible interior point where both ends fail.
    idx = np.flatnonzero(~feas0 & ~feasM)
    if idx.size:
        inner[idx], f_inner[idx] = _golden(F, idx, f0[idx], fM[idx], bound, tol)
    ok = ~np.isnan(inner)
    m_max = np.where(feasM, bound, np.nan)
    m_min = np.where(feas0, 0.0, np.nan)
    # upper end: feasible inner, infeasible bound
    up = np.flatnonzero(ok & ~feasM)
    if up.size:
        m_max[up] = _boundary(F, up, inner[up], f_inner[up], np.full(up.size, bound), fM[up], tol)
    down = np.flatnonzero(ok & ~feas0)
    if down.size:
        m_min[down] = _boundary(F, down, inner[down], f_inner[down], np.zeros(down.size), f0[down], tol)
    m_max[~ok], m_min[~ok] = np.nan, np.nan
    row = np.full(N, -1)
    lim = np.flatnonzero(ok & (m_max < bound))
    if lim.size:
        row[lim] = np.argmax(_violation(rows, m_max[lim], lim, peak2), axis=1)
    return m_min, m_max, row


def payload_interval(
    rows: _Rows, settings: PayloadCapacity, row_peak: np.ndarray, singular: np.ndarray
) -> PayloadInterval:
    """[m_min, m_max] of one point (or hold: the zero point) for a batch; see the module docstring.
    ``row_peak`` (N, R): each row's scale [N·m], the peak torque of its limiting actuator."""
    vd, wd, _, _, v, w = rows.point.values
    bound, tol = settings.bound, settings.tolerance
    if not (v or w) and not (vd and wd):
        m_min, m_max, row = _exact(rows, bound)
        method = "exact"
    else:
        m_min, m_max, row = _bisect(rows, bound, tol, row_peak)
        method = "bisection"
    if vd or wd or v or w:  # needs J⁻¹
        m_min, m_max, row = (
            np.where(singular, np.nan, m_min),
            np.where(singular, np.nan, m_max),
            np.where(singular, -1, row),
        )
    return PayloadInterval(m_min, m_max, row, method)


#: Payload masses sampled on [0, bound] by the search of :func:`search_interval`.
SEARCH_POINTS = 17


def search_interval(
    feasible: MassFunction, N: int, bound: float, tol: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The feasible payloads of a batch where no interval argument holds (m < n with rows rebuilt
    per mass): ``feasible(m, idx)`` -> (len(idx),) bool at payloads m (len(idx),) [kg].

    The search samples SEARCH_POINTS masses evenly on [0, bound]; m_min and m_max are then
    bisected to tol/4 between the first (last) feasible sample and its infeasible neighbour,
    and are feasible payloads. ``gap`` (N,) is True where an infeasible sample lies between two
    feasible ones: the set is not an interval, and [m_min, m_max] is its hull. Limits: a feasible
    piece or a gap narrower than bound/(SEARCH_POINTS − 1) can be missed, and one boundary is
    assumed between two neighbouring samples. Returns m_min, m_max (NaN where nothing is
    feasible), gap."""
    grid = np.linspace(0.0, bound, SEARCH_POINTS)
    every = np.arange(N)
    ok = np.stack([feasible(np.full(N, m), every) for m in grid], axis=1)  # (N, K)
    anyf = ok.any(axis=1)
    first = np.argmax(ok, axis=1)
    last = SEARCH_POINTS - 1 - np.argmax(ok[:, ::-1], axis=1)
    k = np.arange(SEARCH_POINTS)[None, :]
    gap = anyf & np.any(~ok & (k > first[:, None]) & (k < last[:, None]), axis=1)

    def refine(good_i: np.ndarray, bad_i: np.ndarray, idx: np.ndarray) -> np.ndarray:
        a, b = grid[good_i], grid[bad_i]
        while True:
            open_ = np.abs(b - a) > 0.25 * tol
            if not open_.any():
                return a
            mid = 0.5 * (a + b)
            f = np.ones(len(a), dtype=bool)
            f[open_] = feasible(mid[open_], idx[open_])
            a = np.where(open_ & f, mid, a)
            b = np.where(open_ & ~f, mid, b)

    m_min = np.where(anyf, 0.0, np.nan)
    m_max = np.where(anyf, bound, np.nan)
    lo = np.flatnonzero(anyf & (first > 0))
    if lo.size:
        m_min[lo] = refine(first[lo], first[lo] - 1, lo)
    hi = np.flatnonzero(anyf & (last < SEARCH_POINTS - 1))
    if hi.size:
        m_max[hi] = refine(last[hi], last[hi] + 1, hi)
    return m_min, m_max, gap


def payload_capacity(cap: Capability, settings: PayloadCapacity) -> dict[str, PayloadInterval]:
    """Hold and every point of ``cap`` (a :class:`~pipeline.dce.capability.Capability` evaluated with
    ``payload_geometry=settings.geometry``): name -> :class:`PayloadInterval`. A point's own
    ``payload`` plays no part: m is the total mass of the payload body.

    Hold is static (the arm at rest, q̈ = 0: :func:`hold_rows`) for every arm. A point whose speed
    puts a joint beyond its speed limit has no feasible payload (the speed does not depend on m,
    :func:`_point_mass_parts`; rebuilt rows include it per mass)."""
    parts = cap.payload_parts
    needs_velocity = any(p.vel_lin or p.vel_ang for p in cap.points)
    if parts is None or parts.geometry != settings.geometry or (needs_velocity and parts.affine and parts.H1 is None):
        parts = payload_parts(cap.robot, cap.dynamics, cap.dce, settings.geometry, needs_velocity)
    dce, peak = cap.dce, cap.actuators.peak_torque
    st = dce.static
    m_lo, m_hi, row = _exact(hold_rows(dce, parts), settings.bound)
    out = {HOLD: PayloadInterval(m_lo, m_hi, row, "exact", st.actuator_of(row), np.zeros(len(row), dtype=bool))}
    R = dce.T.shape[1]
    row_peak = np.broadcast_to(peak[dce.actuator_of(np.broadcast_to(np.arange(R), dce.T.shape))], dce.T.shape)
    moving = parts.affine and any(p.vel_lin or p.vel_ang for p in cap.points)
    per_unit = moving_speed_ratios(dce.J_inv, cap.robot.transmission, cap.actuators.max_speed, dce.n_linear, moving)
    for p in cap.points:
        if parts.affine:
            iv = payload_interval(point_rows(dce, cap.S_v, cap.S_w, cap.H, parts, p), settings, row_peak, dce.singular)
            beyond = beyond_speed_limit(per_unit, p.vel_lin, p.vel_ang)
            m_min, m_max, prow = (
                np.where(beyond, np.nan, iv.m_min),
                np.where(beyond, np.nan, iv.m_max),
                np.where(beyond, -1, iv.row),
            )
            out[p.name] = PayloadInterval(
                m_min, m_max, prow, iv.method, dce.actuator_of(prow), np.zeros(len(prow), dtype=bool)
            )
        else:
            out[p.name] = _searched(cap, parts, p, settings)
    return out


def _searched(cap: Capability, parts: PayloadParts, p: PerformancePoint, settings: PayloadCapacity) -> PayloadInterval:
    """:func:`search_interval` of point ``p`` with the rows rebuilt per mass (:func:`rows_at_mass`);
    the limiting actuator is the point's at m_max."""
    from pipeline.dce.points import point_result

    robot, d, acts = cap.robot, cap.dynamics, cap.actuators

    def result(m: np.ndarray, idx: np.ndarray) -> tuple[FacetDCE, PointResult]:
        f = rows_at_mass(robot, d, acts, parts, m, idx)
        return f, point_result(f, f.S_v, f.S_w, f.H, p, transmission=robot.transmission, max_speed=acts.max_speed)

    def feasible(m: np.ndarray, idx: np.ndarray) -> np.ndarray:
        return result(m, idx)[1].satisfied

    N = len(d.q)
    m_min, m_max, gap = search_interval(feasible, N, settings.bound, settings.tolerance)
    row = np.full(N, -1)
    lim = np.flatnonzero(np.isfinite(m_max) & (m_max < settings.bound))
    act = np.full(N, -1)
    if lim.size:
        f, res = result(m_max[lim], lim)
        row[lim] = res.row
        act[lim] = f.actuator_of(res.row[:, None])[:, 0]
    return PayloadInterval(m_min, m_max, row, "search", act, gap)
