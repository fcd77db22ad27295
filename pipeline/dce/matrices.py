"""The DCE matrices 𝔸, 𝔽, 𝔾, 𝕋 (seed 001 eq. 3–4, A.8–A.16; seed 000 eq. 4–5, 10–11).

From Υ = Gᵀ⁻¹ Γ and the operational-space equations of motion (seed 001 A.1–A.7) the actuator
torques are (A.8)

    Υ = E_v v̇ + E_ω ω̇ + ℰ_F 𝓕 + ℰ_M 𝓜 + h + G⁻ᵀ g,
    E = [E_v E_ω] = J_aᵀ Λ = G⁻ᵀ A J⁻¹       (A.9, non-redundant arm: Λ = J⁻ᵀ A J⁻¹)
    ℰ = [ℰ_F ℰ_M] = J_aᵀ = G⁻ᵀ Jᵀ             (A.10)

with the r linear task columns first. Requiring −Υ_bound ≤ Υ ≤ Υ_bound for *every* direction of
v̇, ω̇, 𝓕, 𝓜 of given magnitudes gives, row by row (the maximum of a row·u over unit u is the
row's norm), the 2n inequalities (3):

    𝔸 [‖v̇‖, ‖ω̇‖]ᵀ + 𝔽 [‖𝓕‖, ‖𝓜‖]ᵀ (+ velocity terms) ≤ 𝕋 = [Υ_bound; Υ_bound] − 𝔾,
    𝔸_i = 𝔸_{i+n} = (‖E_v,i‖, ‖E_ω,i‖)       (A.14)
    𝔽_i = 𝔽_{i+n} = (‖ℰ_F,i‖, ‖ℰ_M,i‖)       (A.15)
    𝔾 = [G⁻ᵀ g; −G⁻ᵀ g]                      (A.16)

Rows i < n are the upper torque bounds of actuator i, rows n + i the lower ones. Units: E in
N·m per (m/s²) (linear columns) and N·m per (rad/s²) (angular columns), ℰ in N·m/N and N·m/(N·m),
𝔾 and 𝕋 in N·m (motor side).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from pipeline.dce.linalg import batched_inv, norm1, norm_last

#: J is flagged singular when its 1-norm condition number ‖J‖₁‖J⁻¹‖₁ (SI units) reaches this.
SINGULAR_COND = 1e8


@dataclass(frozen=True)
class StaticRows:
    """The DCE rows of the arm at rest, holding (q̇ = 0, q̈ = 0): Υ = G⁻ᵀ (g + Jᵀ 𝓕), so that
    |Υ_j| <= Υ_bound,j for every wrench direction of given magnitudes reads, row by row,
    𝔽 (‖𝓕‖, ‖𝓜‖) <= 𝕋 = [Υ_bound; Υ_bound] − [G⁻ᵀ g; −G⁻ᵀ g] (2n rows, row i < n the upper
    bound of actuator i, n + i its lower bound). The balanced force is then in closed form,
    ‖𝓕‖_b = min_j (Υ_bound,j − |(G⁻ᵀ g)_j|) / ‖(G⁻ᵀ J_vᵀ)_j‖ (and ‖𝓜‖_b with J_ω), 0 where
    some |(G⁻ᵀ g)_j| >= Υ_bound,j (the arm cannot hold itself). For n = m these are the rows of
    :class:`DCE` itself; for m < n they differ from the mode's rows (pipeline.dce.facets), which
    let the arm accelerate in the null space while it pushes.

    Shapes: ``calE`` (N, n, m) = G⁻ᵀ Jᵀ [N·m/N, N·m/(N·m)], ``F`` (N, 2n, 2), ``G`` and ``T``
    (N, 2n) [N·m, motor side]."""

    calE: np.ndarray
    F: np.ndarray
    G: np.ndarray
    T: np.ndarray

    @property
    def n(self) -> int:
        return self.calE.shape[1]

    @property
    def gravity_feasible(self) -> np.ndarray:
        """(N,) True where every row of 𝕋 is > 0: the arm holds itself at rest."""
        return np.all(self.T > 0, axis=1)

    def actuator_of(self, row: np.ndarray) -> np.ndarray:
        """0-based actuator of row indices ``row`` (row mod n), -1 where row < 0."""
        return np.where(row >= 0, row % self.n, -1)

    def upper_of(self, row: np.ndarray) -> np.ndarray:
        return row < self.n


def static_rows(
    gravity: np.ndarray, jacobian: np.ndarray, transmission: npt.ArrayLike, peak_torque: np.ndarray, n_linear: int
) -> StaticRows:
    """:class:`StaticRows` for a batch: g (N, n) [N·m], J (N, m, n), G (n, n), Υ_bound (n,) [N·m]."""
    G_inv_T = np.linalg.inv(np.asarray(transmission, dtype=float)).T
    calE = G_inv_T @ np.swapaxes(jacobian, 1, 2)
    g_act = gravity @ G_inv_T.T
    Gs = np.concatenate([g_act, -g_act], axis=1)
    return StaticRows(calE, row_norms(calE, n_linear), Gs, margins(peak_torque, Gs))


@dataclass(frozen=True)
class DCE:
    """The DCE of a batch. Shapes: N configurations, n actuators, r linear task dims."""

    E: np.ndarray  # (N, n, n); zeros where singular
    calE: np.ndarray  # (N, n, n), ℰ = J_aᵀ
    A: np.ndarray  # (N, 2n, 2) 𝔸
    F: np.ndarray  # (N, 2n, 2) 𝔽
    G: np.ndarray  # (N, 2n) 𝔾
    T: np.ndarray  # (N, 2n) 𝕋
    J_inv: np.ndarray  # (N, n, n); zeros where singular
    cond_j: np.ndarray  # (N,) 1-norm condition number of J, SI units (inf where exactly singular)
    singular: np.ndarray  # (N,) bool
    n_linear: int

    @property
    def n(self) -> int:
        return self.E.shape[1]

    @property
    def gravity_feasible(self) -> np.ndarray:
        """(N,) True where every row of 𝕋 is > 0: the arm can hold itself (and its payload)."""
        return np.all(self.T > 0, axis=1)

    @property
    def static(self) -> StaticRows:
        """The rows at rest, holding (:class:`StaticRows`): for n = m, 𝔽, 𝔾 and 𝕋 themselves."""
        return StaticRows(self.calE, self.F, self.G, self.T)

    @property
    def det_E(self) -> np.ndarray:
        """(N,) |det E|, the volume scale from task accelerations to torques."""
        return np.abs(np.linalg.det(self.E))

    def actuator_of(self, row: np.ndarray) -> np.ndarray:
        """0-based actuator of row indices ``row`` (N, ...) of this batch, -1 where row < 0:
        row mod n (rows n + i are actuator i's lower bound). Redundant arms: pipeline.dce.facets."""
        return np.where(row >= 0, row % self.n, -1)

    def upper_of(self, row: np.ndarray) -> np.ndarray:
        """(N, ...) bool: row index ``row`` is an upper torque bound (row < n)."""
        return row < self.n


def row_norms(M: np.ndarray, r: int) -> np.ndarray:
    """(N, n, m) -> (N, 2n, 2): Euclidean norms of each row's first r and last n − r entries,
    stacked twice (upper and lower rows), eq. A.14–A.15."""
    lin = norm_last(M[:, :, :r])
    ang = norm_last(M[:, :, r:])
    pair = np.stack([lin, ang], axis=2)
    return np.concatenate([pair, pair], axis=1)


def _inverse_and_condition(J: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """J⁻¹ and the 1-norm condition number ‖J‖₁‖J⁻¹‖₁ (inf where J is exactly singular).

    An exactly singular J gets J⁻¹ = inf (:func:`pipeline.dce.linalg.batched_inv`), so cond = inf."""
    J_inv = batched_inv(J, fill=np.inf)
    with np.errstate(invalid="ignore", over="ignore"):
        cond = norm1(J) * norm1(J_inv)
    cond = np.where(np.isfinite(cond), cond, np.inf)
    return J_inv, cond


def dce_matrices(
    mass_matrix: np.ndarray,
    gravity: np.ndarray,
    jacobian: np.ndarray,
    transmission: np.ndarray,
    peak_torque: np.ndarray,
    n_linear: int,
    singular_cond: float = SINGULAR_COND,
) -> DCE:
    """𝔸, 𝔽, 𝔾, 𝕋 for a batch.

    Args:
        mass_matrix: A, (N, n, n), rotor inertia included.
        gravity: g, (N, n) joint torques [N·m].
        jacobian: J, (N, n, n) task rows, world frame.
        transmission: G, (n, n).
        peak_torque: Υ_bound, (n,) [N·m].
        n_linear: r.
    """
    N, n, _ = jacobian.shape
    J_inv, cond = _inverse_and_condition(jacobian)
    singular = ~(cond < singular_cond)
    J_inv[singular] = 0.0
    G_inv_T = np.linalg.inv(transmission).T
    if np.count_nonzero(G_inv_T - np.diag(np.diag(G_inv_T))) == 0:  # diagonal G: row scalings
        scale = np.diag(G_inv_T)[:, None]
        E = (mass_matrix @ J_inv) * scale
        calE = np.swapaxes(jacobian, 1, 2) * scale
    else:
        E = G_inv_T @ mass_matrix @ J_inv
        calE = G_inv_T @ np.swapaxes(jacobian, 1, 2)
    g_act = gravity @ G_inv_T.T  # G⁻ᵀ g per row
    Gdce = np.concatenate([g_act, -g_act], axis=1)
    T = margins(peak_torque, Gdce)
    return DCE(E, calE, row_norms(E, n_linear), row_norms(calE, n_linear), Gdce, T, J_inv, cond, singular, n_linear)


def margins(peak_torque: np.ndarray, Gdce: np.ndarray) -> np.ndarray:
    """𝕋 = [Υ_bound; Υ_bound] − 𝔾, (N, 2n) [N·m] (eq. 3): the only part of the DCE that depends
    on the actuators' peak torques (:func:`pipeline.dce.capability.evaluate_sets` shares the rest)."""
    return np.concatenate([peak_torque, peak_torque])[None, :] - Gdce
