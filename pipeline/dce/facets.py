"""DCE rows for redundant and task-reduced arms: the facets of the acceleration zonotope.

Notation (SI): n actuators/joints, m task rows (r linear first, then s = m − r angular), q̇ and
q̈ joint rates [rad/s, rad/s²], ϑ = [v; ω] = J q̇ the task velocity [m/s; rad/s], ϑ̇ = J q̈ + J̇ q̇
the task acceleration [m/s²; rad/s²], Υ the actuator torques [N·m, motor side], Γ = Gᵀ Υ the
joint torques, A the mass matrix (rotor inertia included), g gravity, b(q̇) Coriolis/centrifugal
torques, 𝓕 = [F; M] the wrench the arm exerts on the environment [N; N·m].

**Reachable accelerations ("exact" mode).** From A q̈ + b + g + Jᵀ 𝓕 = Gᵀ Υ,

    ϑ̇ = K Υ + c,   K = J A⁻¹ Gᵀ  (m × n),
    c = −J A⁻¹ g − J A⁻¹ Jᵀ 𝓕 + (J̇ q̇ − J A⁻¹ b(q̇)),

so with |Υ_j| ≤ Υ_b,j the task accelerations the arm can reach form the zonotope
P = {K Υ : |Υ| ≤ Υ_b} + c, null-space torques included. Its generators are k_j Υ_b,j (k_j the
columns of K).

**Facets (hyperplane shifting).** Every facet of a full-dimensional zonotope in R^m lies in a
plane spanned by m − 1 independent generators. For each (m − 1)-subset S of {0 … n − 1} with
independent {k_j}_{j∈S}, let ν ⊥ span{k_j : j ∈ S}; then

    max_{|Υ|≤Υ_b} ν·K Υ = Σ_j |ν·k_j| Υ_b,j =: h(ν),

attained at Υ_j = Υ_b,j sign(ν·k_j) for every j with ν·k_j ≠ 0 (the *saturated* actuators: the
n − m + 1 actuators outside S in general position) and with the actuators of S free. The set of
inequalities {ν·(ϑ̇ − c) ≤ h(ν)} over all subsets S and both signs ±ν is the H-representation of
P (a zonotope has at most 2 C(n, m − 1) facets). Two subsets give the same plane exactly when a
generator outside S lies in S's plane (ν·k_j = 0, j ∉ S): such duplicates are removed, and the
in-plane generators are free (not saturated) on the facet. Dependent subsets give no facet.

**Scale and orientation.** The inequality is homogeneous in ν. We scale ν so that |ν·k_l| = 1 for
the *limiting actuator* l: the saturated actuator with the largest share |ν·k_j| Υ_b,j of h(ν)
(ties to the lowest index), and orient it so that ν·k_l > 0 ("upper" row of l; −ν is l's
"lower" row). h is then in N·m of actuator l: h = Υ_b,l + Σ_{j≠l} |ν·k_j| Υ_b,j.

**Reduction to the DCE (n = m).** K is invertible and S = {0 … n−1} \\ {i}: ν ⊥ k_j (j ≠ i)
with ν·k_i = 1 is row i of K⁻¹ = G⁻ᵀ A J⁻¹ = E (seed 001 A.9), l = i, h = Υ_b,i: the 2n facets
are the 2n DCE rows, upper first. Subsets are enumerated in the order of their complements
(itertools.combinations of the saturated set), so that facet i is actuator i's row when n = m.

**Balanced rows.** Requiring ν·ϑ̇ ≤ h(ν) + ν·c for *every* direction of v̇, ω̇ (and 𝓕, 𝓜, v, ω)
of given magnitudes gives, per facet, one row of the form of seed 001 eq. (3):

    𝔸_ν (‖v̇‖, ‖ω̇‖) + 𝔽_ν (‖𝓕‖, ‖𝓜‖) + 𝕊_ν (‖v‖, ‖ω‖) + ℂ_ν(v, ω) ≤ 𝕋_ν = h(ν) − 𝔾_ν,

- 𝔸_ν = (‖ν_lin‖, ‖ν_ang‖)  [N·m/(m/s²), N·m/(rad/s²)], → (‖E_v,i‖, ‖E_ω,i‖) (A.14);
- 𝔾_ν = ν·J A⁻¹ g  [N·m], → (G⁻ᵀ g)_i (A.16); lower rows −𝔾_ν;
- 𝔽_ν = block norms of J A⁻¹ Jᵀ ν = Λ⁻¹ ν  [N·m/N, N·m/(N·m)], → ℰ_i = (G⁻ᵀ Jᵀ)_i (A.15),
  since E Λ⁻¹ = G⁻ᵀ A J⁻¹ J A⁻¹ Jᵀ = G⁻ᵀ Jᵀ;
- 𝕊_ν (speed–torque): actuator j's capacity falls to Υ_b,j (1 − |θ̇_j| / θ̇_max,j), so h(ν) falls
  by Σ_j |ν·k_j| Υ_b,j |θ̇_j| / θ̇_max,j with θ̇ = G q̇. Velocity assumption: q̇ = J⁺ ϑ with the
  dynamically consistent inverse J⁺ = A⁻¹ Jᵀ Λ, Λ = (J A⁻¹ Jᵀ)⁻¹ (no null-space velocity);
  J⁺ = J⁻¹ when n = m. With R = G J⁺ (n × m), |θ̇_j| ≤ ‖R_j,v‖ ‖v‖ + ‖R_j,ω‖ ‖ω‖, so
  𝕊_ν = Σ_j |ν·k_j| (Υ_b,j / θ̇_max,j) (‖R_j,v‖, ‖R_j,ω‖), a bound (the actuators' worst
  directions differ when n > m) that is exact and equal to S_i when n = m (one j only);
  it holds while every joint is within its speed limit (‖R_j,v‖ ‖v‖ + ‖R_j,ω‖ ‖ω‖ <= θ̇_max,j,
  a joint at its limit contributing no torque); beyond, the state is infeasible and the callers
  report zero capability (pipeline.dce.velocity.beyond_speed_limit): summed over the facet, the
  negative capacity of a joint past its limit would otherwise be covered by the others' margins;
- ℂ_ν: −ν·(J̇ q̇ − J A⁻¹ b(q̇)) = q̇ᵀ B_ν q̇ with B_ν = Σ_k w_k Γ_k − Σ_a ν_a ½(D_a + D_aᵀ),
  w = (J A⁻¹)ᵀ ν, Γ_k the Christoffel forms (b_k = q̇ᵀ Γ_k q̇) and D_a[j, i] = ∂J_aj/∂q_i; with
  q̇ = J⁺ ϑ it is ϑᵀ H_ν ϑ, H_ν = J⁺ᵀ B_ν J⁺ (m × m), bounded by the eigenvalues of its blocks as
  ℂ is today (pipeline.velocity.coriolis_bound takes H_ν unchanged). For n = m, w = (G⁻ᵀ)_i and
  ν = E_i, which is seed 001 A.17's H_i.

**"dce" mode (seed 001 A.8–A.13 without the non-redundant simplification).** The
minimum-norm, dynamically consistent torque with no null-space component,
Γ = Jᵀ (Λ ϑ̇ + μ + p + 𝓕) with p = Λ J A⁻¹ g and μ = Λ (J A⁻¹ b − J̇ q̇), gives

    Υ = E ϑ̇ + ℰ 𝓕 + h + 𝔾,   E = G⁻ᵀ Jᵀ Λ (n × m),   ℰ = G⁻ᵀ Jᵀ,   𝔾 = E J A⁻¹ g,

and 2n rows as today: (‖E_i,v‖, ‖E_i,ω‖) ≤ Υ_b,i ∓ 𝔾_i. That torque is one element of the box
producing ϑ̇ (J A⁻¹ (Gᵀ Υ − g) = J A⁻¹ Jᵀ Λ ϑ̇ = ϑ̇), so the "dce" region is inside P: an inner
bound, never above "exact". Its velocity rows are the same formula with ν = E_i.

**What the results hold for m < n** (:class:`FacetDCE`, used by
:func:`pipeline.dce.capability.evaluate` whenever the task has fewer rows than the arm joints):

- ``A, F, G, T, S_v, S_w`` and ℂ: 2F rows (R = 2F "exact", 2n "dce"), upper rows first; with
  duplicates and dependent subsets as repeated rows (``valid`` marks the distinct facets);
- ``E``: the R/2 upper row normals ν (R/2 × m; "dce": G⁻ᵀ Jᵀ Λ, n × m); ``calE``: the force
  rows Λ⁻¹ ν (R/2 × m; "dce": G⁻ᵀ Jᵀ); ``J_inv``: J⁺ (n × m);
- ``row_actuator``: each row's limiting actuator (largest share of h, ties to the lowest index);
  ``saturated``: per row, the actuators at a bound (+1 upper, −1 lower, 0 free);
- ``cond_j``: ‖J‖₁ ‖J⁺‖₁ with the dynamically consistent J⁺ (:func:`jacobian_condition`; the
  1-norm condition number of pipeline.dce.matrices when m = n), ``singular``: cond_j >= 1e8;
- α is not defined: seed 000's α compares n-volumes in torque space, and for m < n the useful
  set E(R) is m-dimensional (zero n-volume), while the reachable set in the "exact" sense is not
  the image of a square E. α is NaN (written as null); no generalisation is claimed.

At a singular configuration K has rank < m and P has no facets: the rows are zeros (T = 0), so
every acceleration capability is 0 there; the force capability at rest comes from the static
rows (:class:`~pipeline.dce.matrices.StaticRows`, no J⁻¹ needed) and is kept, as for m = n.
The static rows (``static``) also give ``force_max``/``moment_max`` and the payload hold for
m < n: at rest, holding, q̈ = 0 with the full gravity torque; the facet rows' own force
intercepts (null-space acceleration allowed) are reported as ``force_max_moving``.

**Size.** There are F = C(n, m − 1) subsets and 2F rows per configuration; the work per
configuration is one QR of Kᵀ (n × m) for all subsets (:func:`_normals`), O(F n m) for
the rows and dots, plus O(F n³) with velocity terms.
pipeline.model.robot.MAX_FACET_SUBSETS bounds F (specs beyond are refused).
"""

from __future__ import annotations

import functools
import itertools
import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from pipeline.dce.linalg import batched_inv
from pipeline.dce.matrices import DCE, SINGULAR_COND, StaticRows, static_rows
from pipeline.dce.velocity import speed_torque_slope
from pipeline.errors import InputError, RobotSpecError
from pipeline.model.robot import MAX_FACET_SUBSETS as MAX_SUBSETS

#: A subset is dependent when its normal's minor vector (:func:`_normals`, <= 1) is below this.
DEPENDENT_TOL = 1e-9
#: A generator lies in a facet's plane when its share of h is below this fraction of h.
PLANE_TOL = 1e-10


class FacetCountError(RobotSpecError):
    """Too many (m − 1)-subsets of the generators for the facet enumeration (a robot spec whose
    joints and task rows the exact mode cannot enumerate)."""


def check_size(n: int, m: int) -> int:
    """F = C(n, m − 1), the number of generator subsets; raises FacetCountError beyond MAX_SUBSETS
    and :class:`~pipeline.errors.RobotSpecError` unless 1 <= m <= n."""
    if not 1 <= m <= n:
        raise RobotSpecError(f"expected 1 <= m <= n task rows, got m={m}, n={n}", key="task_rows")
    f = math.comb(n, m - 1)
    if f > MAX_SUBSETS:
        raise FacetCountError(
            f"{n} joints and {m} task rows give C({n},{m - 1}) = {f} generator subsets "
            f"(> {MAX_SUBSETS}): the facet enumeration is not practical; use fewer joints or more task rows",
            key="task_rows",
        )
    return f


@functools.lru_cache(maxsize=64)
def subsets(n: int, m: int) -> tuple[np.ndarray, np.ndarray]:
    """The (m − 1)-subsets S (F, m − 1) and their complements (F, n − m + 1), int, ordered by
    the complement (itertools.combinations order): when n = m, subset i leaves out actuator i.
    Cached; the arrays are read-only."""
    check_size(n, m)
    comp = np.array(list(itertools.combinations(range(n), n - m + 1)), dtype=np.intp)
    sub = np.array([[j for j in range(n) if j not in c] for c in comp], dtype=np.intp).reshape(len(comp), m - 1)
    comp.flags.writeable = sub.flags.writeable = False
    return sub, comp


@dataclass(frozen=True)
class Facets:
    """The facets of {K Υ : |Υ| <= Υ_b} for N configurations: F subsets, 2F rows (row f: ν_f,
    "upper"; row F + f: −ν_f, "lower").

    Not every row is a distinct facet: a duplicate (same plane as an earlier subset) holds its
    own, equal up to round-off, values; a dependent subset (no facet) holds a copy of the first
    valid facet of its configuration. Both are harmless in minima over rows (they repeat a row);
    ``valid`` marks the distinct facets and ``canonical`` (N, 2F) maps every row to its
    representative (itself when valid), e.g. for reporting limiting rows.
    """

    nu: np.ndarray  # (N, F, m) normals, |ν·k_l| = 1 and ν·k_l > 0
    dots: np.ndarray  # (N, F, n) ν·k_j, 0 where k_j lies in the plane (free actuator)
    h: np.ndarray  # (N, F) Σ_j |ν·k_j| Υ_b,j [N·m of actuator l]
    limiting: np.ndarray  # (N, F) int, actuator l
    valid: np.ndarray  # (N, 2F) bool: a facet, first of its duplicates
    canonical: np.ndarray  # (N, 2F) int
    subsets: np.ndarray  # (F, m − 1)

    @property
    def row_actuator(self) -> np.ndarray:
        """(N, 2F) int: the limiting actuator of each row."""
        return np.concatenate([self.limiting, self.limiting], axis=1)


def _normals(Kw: np.ndarray, comp: np.ndarray, Kw_t: np.ndarray | None = None) -> tuple[np.ndarray, list[np.ndarray]]:
    """Normals (N, F, m) of span{Kw[:, :, j] : j ∉ C} for every complement C, unscaled, and
    their minor vectors d_C as c arrays (N, F), one per column of ``comp``: νᵀ Kw = dᵀ, d
    supported on C.

    Kw (N, m, n) holds unit-normalised generators of rank m. With the complete QR
    Kwᵀ = [Q₁ Q₂] [R; 0], Z = Q₂ (n × (n − m), orthonormal) spans the null space of Kw and
    Kw⁺ = Q₁ R⁻ᵀ. A normal ν of subset S has νᵀ Kw = dᵀ with d_S = 0 and d in the row space
    (Zᵀ d = 0), so d is supported on C with Z_Cᵀ d_C = 0: d_C is the generalised cross product
    of the n − m columns of Z_C ((n − m + 1) × (n − m)), i.e. its signed maximal minors, and
    ν = Kw⁺ᵀ d = R⁻¹ Q₁ᵀ d. One QR per configuration serves all F subsets. S is dependent
    exactly when d_C = 0 (all minors vanish); since Z is orthonormal, ‖d_C‖ <= 1 is a
    scale-free measure. For n = m, d = e_i and ν is row i of Kw⁻¹. The dots ν·Kw_j are d itself
    (zero on S), so callers need not form them.

    The QR and R⁻¹ are computed batch-last (:func:`_householder_qr`, :func:`_triu_inv`): every
    operation is then on contiguous N-vectors, far cheaper than N small LAPACK calls."""
    if Kw_t is None:  # Kwᵀ batch-last (n, m, N); Kw is then not used
        Kw_t = np.ascontiguousarray(np.moveaxis(Kw, 0, -1).swapaxes(0, 1))
    n, m, N = Kw_t.shape
    F, c = comp.shape  # c = n − m + 1
    Q, R = _householder_qr(Kw_t)
    Rinv = _triu_inv(R)  # (m, m, N)
    P = np.einsum("ikn,jkn->ijn", Q[:, :m], Rinv)  # (n, m, N) = Kw⁺ᵀ = Q₁ R⁻ᵀ
    Pn = np.ascontiguousarray(P.transpose(2, 0, 1))  # (N, n, m)
    # ν = Σ_p d_p Kw⁺ᵀ[comp_p] with d_p = (−1)^p det(Z_C without row p), the signed minors
    if c == 1:
        return Pn[:, comp[:, 0]], [np.ones((N, F))]
    if c == 2:
        z = np.ascontiguousarray(Q[:, m].T)  # (N, n)
        dl = [z[:, comp[:, 1]], -z[:, comp[:, 0]]]
    else:
        ZC = np.moveaxis(Q[:, m:], -1, 0)[:, comp]  # (N, F, c, c − 1)
        dl = [(-1) ** p * np.linalg.det(np.delete(ZC, p, axis=2)) for p in range(c)]
    nu = np.take(Pn, comp[:, 0], axis=1)
    nu *= dl[0][..., None]
    for p in range(1, c):
        t = np.take(Pn, comp[:, p], axis=1)
        t *= dl[p][..., None]
        nu += t
    return nu, dl


def _householder_qr(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Complete QR of a batch stored batch-last, A (n, m, N) with n >= m, by Householder
    reflections: Q (n, n, N) orthogonal, R (m, m, N) upper triangular, A = Q[:, :m] R per
    configuration (the algorithm of LAPACK's geqrf, unblocked)."""
    n, m, N = A.shape
    A = np.array(A, dtype=float)
    vs, bs = [], []
    for k in range(m):
        x = A[k:, k]  # (n − k, N)
        nx = np.sqrt(np.einsum("in,in->n", x, x))
        alpha = np.where(x[0] < 0, nx, -nx)
        v = x.copy()
        v[0] -= alpha
        vn2 = np.einsum("in,in->n", v, v)
        beta = np.divide(2.0, vn2, out=np.zeros_like(vn2), where=vn2 > 0)
        if k + 1 < m:
            S = A[k:, k + 1 :]
            w = np.einsum("in,ijn->jn", v, S)
            w *= beta
            S -= v[:, None, :] * w[None, :, :]
        A[k, k] = alpha
        A[k + 1 :, k] = 0.0
        vs.append(v)
        bs.append(beta)
    Q = np.zeros((n, n, N))
    for i in range(n):
        Q[i, i] = 1.0
    for k in range(m - 1, -1, -1):
        v, Qs = vs[k], Q[k:, k:]
        w = np.einsum("in,ijn->jn", v, Qs)
        w *= bs[k]
        Qs -= v[:, None, :] * w[None, :, :]
    return Q, A[:m]


def _triu_inv(R: np.ndarray) -> np.ndarray:
    """Inverse of upper triangular R (m, m, N), batch-last, by back substitution; zeros where
    a diagonal entry is exactly 0 (as :func:`pipeline.dce.linalg.batched_inv`)."""
    m, _, N = R.shape
    diag = R[np.arange(m), np.arange(m)]  # (m, N)
    ok = np.all(diag != 0, axis=0)
    dinv = 1.0 / np.where(ok, diag, 1.0)
    X = np.zeros_like(R)
    with np.errstate(invalid="ignore", over="ignore"):
        for i in range(m - 1, -1, -1):
            X[i, i] = dinv[i]
            if i + 1 < m:
                X[i, i + 1 :] = np.einsum("kn,kjn->jn", R[i, i + 1 :], X[i + 1 :, i + 1 :]) * -dinv[i]
    X[..., ~ok] = 0.0
    return X


def enumerate_facets(K: np.ndarray, peak_torque: np.ndarray) -> Facets:
    """The facets of {K Υ : |Υ_j| <= Υ_b,j}; :func:`_enumerate` without its sparse dots."""
    return _enumerate(K, peak_torque)[0]


def _enumerate(
    K: np.ndarray, peak_torque: np.ndarray, r: int | None = None, K_t: np.ndarray | None = None
) -> tuple[Facets, list[np.ndarray] | None, np.ndarray | None]:
    """The facets of {K Υ : |Υ_j| <= Υ_b,j}, batched over N configurations.

    Args:
        K: (N, m, n) = J A⁻¹ Gᵀ [task acceleration per N·m].
        peak_torque: Υ_b, (n,) [N·m], > 0.

    Returns:
        :class:`Facets` (see the module docstring for the scaling and orientation), and the
        dots on the complements, c arrays (N, F) (``dots`` at the actuators ``comp[:, p]``),
        and with ``r`` the block norms of ν (N, F, 2) (:func:`_block_norms`); both None where
        some configuration has a dependent subset (its rows are copies).

    Only the n − m + 1 actuators of a subset's complement C can carry a share of h: with the
    minors d of :func:`_normals`, ν·k_j = d_j ‖k_j Υ_b,j‖ / Υ_b,j (unscaled ν), zero on S. So
    the shares, the limiting actuator and the in-plane test work on (N, F, c) arrays.
    """
    K = np.asarray(K, dtype=float)
    N, m, n = K.shape
    peak = np.asarray(peak_torque, dtype=float)
    sub, comp = subsets(n, m)
    F = comp.shape[0]
    nu_raw, dl, gnorm = _raw_normals(K, peak, comp, K_t)
    sh = _shares(dl, gnorm, peak, comp)
    nn, blocks = _squared_norms(nu_raw, r)
    indep = (sh.size > DEPENDENT_TOL) & (nn > 0) & np.isfinite(nn) & (np.abs(sh.top) > 0) & np.isfinite(sh.top)
    scale = np.divide(1.0, sh.top, out=np.zeros_like(sh.top), where=indep)
    nu = nu_raw
    nu *= scale[..., None]  # independent of the sign of d
    abs_scale = np.abs(scale)
    h = sh.total * abs_scale
    norms = None
    if blocks is not None:
        norms = np.sqrt(blocks, out=blocks)
        norms *= abs_scale[..., None]
    tol = PLANE_TOL * sh.total
    in_c = [sp <= tol for sp in sh.share]  # scale-free
    dots = np.zeros((N, F, n))
    flat = dots.reshape(N, F * n)
    on_c = [np.where(in_c[p], 0.0, dkp * scale) for p, dkp in enumerate(sh.dk)]
    for p, dp in enumerate(on_c):
        flat[:, np.arange(F) * n + comp[:, p]] = dp
    sparse: list[np.ndarray] | None = on_c
    valid, canonical = _deduplicate(indep, in_c, sub, comp)
    dep = np.flatnonzero(~indep.all(axis=1))
    if dep.size:  # dependent subsets copy the first valid facet (canonical says which)
        src = canonical[dep, :F]
        for a in (nu, dots, h, sh.lim):
            a[dep] = np.take_along_axis(a[dep], src.reshape(src.shape + (1,) * (a.ndim - 2)), axis=1)
        sparse = norms = None
    return Facets(nu, dots, h, sh.lim, valid, canonical, sub), sparse, norms


def _raw_normals(
    K: np.ndarray, peak: np.ndarray, comp: np.ndarray, K_t: np.ndarray | None
) -> tuple[np.ndarray, list[np.ndarray], np.ndarray]:
    """The unscaled normals ν (N, F, m), their minors d over the complements (c arrays (N, F),
    :func:`_normals`) and the generators' norms ‖k_j Υ_b,j‖ (N, n), from unit generators."""
    if K_t is not None:  # Kᵀ batch-last (n, m, N), as kinetics computed it
        gen_t = K_t * peak[:, None, None]
        gnorm_t = np.sqrt(np.einsum("jin,jin->jn", gen_t, gen_t))  # (n, N)
        gnorm = np.ascontiguousarray(gnorm_t.T)
        if np.all(gnorm_t > 0):
            gen_t /= gnorm_t[:, None, :]
        else:
            np.divide(gen_t, gnorm_t[:, None, :], out=gen_t, where=gnorm_t[:, None, :] > 0)
            gen_t[np.broadcast_to(gnorm_t[:, None, :] == 0, gen_t.shape)] = 0.0
        nu_raw, dl = _normals(K, comp, gen_t)
        return nu_raw, dl, gnorm
    gen = K * peak  # generators k_j Υ_b,j
    gnorm = np.sqrt(np.einsum("nij,nij->nj", gen, gen))
    if np.all(gnorm > 0):
        Kw = gen / gnorm[:, None, :]
    else:
        Kw = np.divide(gen, gnorm[:, None, :], out=np.zeros_like(gen), where=gnorm[:, None, :] > 0)
    nu_raw, dl = _normals(Kw, comp)  # (N, F, m), c × (N, F)
    return nu_raw, dl, gnorm


class _Shares(NamedTuple):
    """Per complement position p, (N, F) arrays (c is small, the loops are over p only)."""

    share: list[np.ndarray]  # |ν·k_j| Υ_b,j over C (unscaled) [N·m per unit of ν]
    dk: list[np.ndarray]  # ν·k_j (unscaled)
    total: np.ndarray  # Σ_p share: h of the unscaled ν
    top: np.ndarray  # ν·k_l of the largest share
    size: np.ndarray  # ‖d‖ over C
    lim: np.ndarray  # (N, F) the limiting actuator l (intp)


def _shares(dl: list[np.ndarray], gnorm: np.ndarray, peak: np.ndarray, comp: np.ndarray) -> _Shares:
    """The complement actuators' shares of h, their total and the limiting actuator (argmax over
    p, ties to the lowest index: comp rows ascend)."""
    c = comp.shape[1]
    gl = [gnorm[:, comp[:, p]] for p in range(c)]
    share = [np.abs(dp) * gp for dp, gp in zip(dl, gl)]  # |ν·k_j| Υ_b,j over C (unscaled)
    dk = [dp * (gp / peak[comp[:, p]]) for p, (dp, gp) in enumerate(zip(dl, gl))]  # ν·k_j (unscaled)
    total, best, top, size = share[0].copy(), share[0], dk[0], dl[0] * dl[0]
    lim = np.broadcast_to(comp[:, 0], total.shape)
    for p in range(1, c):
        total += share[p]
        size += dl[p] * dl[p]
        up = share[p] > best
        best = np.where(up, share[p], best)
        top = np.where(up, dk[p], top)
        lim = np.where(up, comp[:, p], lim)
    lim = np.array(lim, dtype=np.intp, copy=c == 1)  # (N, F) actuator l (a view when c = 1)
    return _Shares(share, dk, total, top, np.sqrt(size), lim)


def _squared_norms(nu_raw: np.ndarray, r: int | None) -> tuple[np.ndarray, np.ndarray | None]:
    """‖ν‖² (N, F), and with ``r`` the squared block norms (N, F, 2) (linear rows, angular rows),
    which give 𝔸 (their sum is ‖ν‖²)."""
    if r is None:
        return np.einsum("nfm,nfm->nf", nu_raw, nu_raw), None
    N, F = nu_raw.shape[:2]
    blocks = np.empty((N, F, 2))
    lin, ang = nu_raw[..., :r], nu_raw[..., r:]
    np.einsum("nfi,nfi->nf", lin, lin, out=blocks[..., 0])
    np.einsum("nfi,nfi->nf", ang, ang, out=blocks[..., 1])
    return blocks[..., 0] + blocks[..., 1], blocks


def _deduplicate(
    indep: np.ndarray, in_c: list[np.ndarray], sub: np.ndarray, comp: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(valid (N, 2F), canonical (N, 2F)) from the independence flags (N, F) and the in-plane
    flags of the complements' actuators (c arrays (N, F), one per column of ``comp``; the
    members of S are in the plane).

    Two independent subsets s, s' give the same plane exactly when their in-plane sets are
    equal: same plane ⇒ same generators in it; equal sets ⇒ S' ⊂ plane(s), and span S' (of
    dimension m − 1) is then plane(s). A combinatorial test, consistent with the in-plane
    tolerance. Duplicates need more than m − 1 generators in a plane, so only configurations
    with such a facet are looked at; there the in-plane sets, as bit masks, are looked up in a
    per-configuration table written in reverse subset order (the first subset with a mask
    wins), or sorted stably when 2ⁿ is too large for tables. A duplicate's representative is
    the earliest equal facet, in the same half (duplicates share the limiting actuator, hence
    the orientation, except at exact share ties); a dependent subset's is the first valid facet
    (same half). Configurations without any facet keep canonical = itself."""
    N, F = indep.shape
    n = sub.shape[1] + comp.shape[1]
    keep = indep.copy()
    canon = np.broadcast_to(np.arange(F), (N, F))
    any_in = in_c[0].copy()
    for x in in_c[1:]:
        any_in |= x
    hits = np.flatnonzero(np.any(indep & any_in, axis=1))
    cand: np.ndarray | slice = hits
    if hits.size == N:  # e.g. a structural in-plane generator (the Panda's joint 7): no gathers
        cand = slice(None)
    if not isinstance(cand, np.ndarray) or cand.size:
        # in-plane sets as bit masks (exact integers); dependent subsets get masks of their own
        mask = np.broadcast_to((2 ** sub.astype(np.int64)).sum(axis=1), (N, F))[cand]
        for p, x in enumerate(in_c):
            mask = mask + x[cand] * (np.int64(1) << comp[:, p])
        mask = np.where(indep[cand], mask, (np.int64(1) << n) + np.arange(F))
        Nc = mask.shape[0]
        width = (1 << n) + F
        if width <= 4096:
            flat = mask + (np.arange(Nc) * width)[:, None]
            table = np.empty(Nc * width, dtype=np.intp)  # only written entries are read
            for f in range(F - 1, -1, -1):
                table[flat[:, f]] = f
            rep = table[flat]
        else:
            order = np.argsort(mask, axis=1, kind="stable")
            sm = np.take_along_axis(mask, order, axis=1)
            new = np.ones(sm.shape, dtype=bool)
            new[:, 1:] = sm[:, 1:] != sm[:, :-1]
            first = np.take_along_axis(order, np.maximum.accumulate(np.where(new, np.arange(F), 0), axis=1), axis=1)
            rep = np.empty_like(order)
            np.put_along_axis(rep, order, first, axis=1)
        keep[cand] &= rep == np.arange(F)
        canon = canon.copy()
        canon[cand] = rep
    if not indep.all():
        dep = ~indep & keep.any(axis=1, keepdims=True)
        canon = np.where(dep, np.argmax(keep, axis=1)[:, None], canon)
    both = np.empty((N, 2 * F), dtype=np.intp)
    both[:, :F] = canon
    np.add(canon, F, out=both[:, F:])
    return np.concatenate([keep, keep], axis=1), both


def _block_norms(V: np.ndarray, r: int, twice: bool = False) -> np.ndarray:
    """(N, R, m) -> (N, R, 2): norms of the first r and the last m − r entries; with ``twice``,
    (N, 2R, 2) holding them twice (:func:`_twice`)."""
    N, R = V.shape[:2]
    full = np.empty((N, 2 * R if twice else R, 2))
    out = full[:, :R]
    lin, ang = V[..., :r], V[..., r:]
    np.einsum("nfi,nfi->nf", lin, lin, out=out[..., 0])
    np.einsum("nfi,nfi->nf", ang, ang, out=out[..., 1])
    np.sqrt(out, out=out)
    if twice:
        full[:, R:] = out
    return full


def _twice(x: np.ndarray) -> np.ndarray:
    return np.concatenate([x, x], axis=1)


def _cholesky(A: np.ndarray) -> np.ndarray:
    """Lower Cholesky factor of symmetric positive definite A (k, k, N), batch-last (every
    operation on N-vectors); NaN where A is not numerically positive definite."""
    k = A.shape[0]
    L = np.zeros_like(A)
    with np.errstate(invalid="ignore", divide="ignore"):
        for j in range(k):
            Lj = L[j, :j]
            d = np.sqrt(A[j, j] - np.einsum("kn,kn->n", Lj, Lj))
            L[j, j] = d
            if j + 1 < k:
                L[j + 1 :, j] = (A[j + 1 :, j] - np.einsum("ikn,kn->in", L[j + 1 :, :j], Lj)) / d
    return L


def _cho_solve(L: np.ndarray, B: np.ndarray) -> np.ndarray:
    """X (k, r, N) with L Lᵀ X = B (k, r, N), batch-last, L from :func:`_cholesky`."""
    k = L.shape[0]
    Y = np.empty(B.shape)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        for i in range(k):
            Y[i] = (B[i] - np.einsum("kn,krn->rn", L[i, :i], Y[:i])) / L[i, i]
        for i in range(k - 1, -1, -1):
            Y[i] = (Y[i] - np.einsum("kn,krn->rn", L[i + 1 :, i], Y[i + 1 :])) / L[i, i]
    return Y


def jacobian_condition(J: np.ndarray, J_pinv: np.ndarray) -> np.ndarray:
    """(N,) cond_j = ‖J‖₁ ‖J⁺‖₁ for a generalised inverse J⁺ (J J⁺ = I; zeros or non-finite
    where it does not exist): a numerical flag in SI units, like pipeline.dce.matrices'. With
    J⁺ = J⁻¹ (m = n) it is that 1-norm condition number; for m < n we use the dynamically
    consistent inverse A⁻¹ Jᵀ Λ (the one the velocity terms use), which exists exactly when J
    has full row rank; inf where singular."""
    with np.errstate(invalid="ignore", over="ignore"):
        c = np.abs(J).sum(axis=1).max(axis=1) * np.abs(J_pinv).sum(axis=1).max(axis=1)
        c = np.where(np.all(J_pinv == 0, axis=(1, 2)), np.inf, c)
    return np.where(np.isfinite(c), c, np.inf)


@dataclass(frozen=True)
class Kinetics:
    """Task-space quantities shared by both modes, (N, …), SI."""

    K: np.ndarray  # (N, m, n) J A⁻¹ Gᵀ
    JAinv: np.ndarray  # (N, m, n) J A⁻¹
    Linv: np.ndarray  # (N, m, m) Λ⁻¹ = J A⁻¹ Jᵀ
    J_pinv: np.ndarray  # (N, n, m) dynamically consistent J⁺ (J⁻¹ when n = m)
    grav: np.ndarray  # (N, m) J A⁻¹ g  [m/s², rad/s²]
    cond_j: np.ndarray  # (N,)
    singular: np.ndarray  # (N,) bool
    K_t: np.ndarray | None = None  # (n, m, N) Kᵀ batch-last (m < n), for the facet enumeration


def kinetics(
    mass_matrix: np.ndarray,
    gravity: np.ndarray,
    jacobian: np.ndarray,
    transmission: npt.ArrayLike,
    singular_cond: float = SINGULAR_COND,
) -> Kinetics:
    """K, J A⁻¹, Λ⁻¹, J⁺, J A⁻¹ g for a batch: A (N, n, n), g (N, n), J (N, m, n), G (n, n)."""
    J = np.asarray(jacobian, dtype=float)
    _, m, n = J.shape
    G = np.asarray(transmission, dtype=float)
    if m == n:
        JAinv = np.swapaxes(np.linalg.solve(mass_matrix, np.swapaxes(J, 1, 2)), 1, 2)  # A symmetric
        Linv = JAinv @ np.swapaxes(J, 1, 2)
        J_pinv = batched_inv(J)
    else:  # Cholesky solves, batch-last (A and Λ⁻¹ are symmetric positive definite)
        Jb = np.ascontiguousarray(J.transpose(1, 2, 0))  # (m, n, N)
        Xb = _cho_solve(
            _cholesky(np.ascontiguousarray(np.asarray(mass_matrix, dtype=float).transpose(1, 2, 0))),
            Jb.transpose(1, 0, 2),
        )  # A⁻¹ Jᵀ (n, m, N)
        Linv_b = np.einsum("ain,ibn->abn", Jb, Xb)
        Linv_b = 0.5 * (Linv_b + Linv_b.transpose(1, 0, 2))
        Pb = _cho_solve(
            _cholesky(Linv_b), Xb.transpose(1, 0, 2)
        )  # Λ (J A⁻¹) = J⁺ᵀ (m, n, N); NaN where Λ⁻¹ is singular
        JAinv = np.ascontiguousarray(Xb.transpose(2, 1, 0))
        Linv = np.ascontiguousarray(Linv_b.transpose(2, 0, 1))
        J_pinv = np.ascontiguousarray(Pb.transpose(2, 1, 0))
        # jacobian_condition(J, J_pinv), on the batch-last copies (column sums over N-vectors)
        with np.errstate(invalid="ignore", over="ignore"):
            cond = np.abs(Jb).sum(axis=0).max(axis=0) * np.abs(Pb).sum(axis=1).max(axis=0)
            cond = np.where(np.all(Pb == 0, axis=(0, 1)), np.inf, cond)
        cond = np.where(np.isfinite(cond), cond, np.inf)
    K = JAinv if np.array_equal(G, np.eye(n)) else JAinv @ G.T
    if m == n:
        cond = jacobian_condition(J, J_pinv)
    singular = ~(cond < singular_cond)
    J_pinv[singular] = 0.0
    grav = (JAinv @ gravity[..., None])[..., 0]
    K_t = None
    if m < n:
        K_t = Xb if np.array_equal(G, np.eye(n)) else np.einsum("jk,kin->jin", G, Xb)
    return Kinetics(K, JAinv, Linv, J_pinv, grav, cond, singular, K_t)


def coriolis_row_forms(
    nu: np.ndarray,
    dots: np.ndarray,
    transmission: npt.ArrayLike,
    kin: Kinetics,
    christoffel: np.ndarray,
    jacobian_derivative: np.ndarray,
) -> np.ndarray:
    """H_ν (N, R, m, m) for row normals ν (N, R, m): ϑᵀ H_ν ϑ = −ν·(J̇ q̇ − J A⁻¹ b(q̇)), q̇ = J⁺ ϑ.

    The joint-torque weights w = (J A⁻¹)ᵀ ν are formed as G⁻¹ (Kᵀ ν) from dots = Kᵀ ν (N, R, n)
    with the in-plane entries zeroed: for n = m, dots = e_i and w = (G⁻ᵀ)_i without round-off,
    as in pipeline.velocity.

    Args:
        christoffel: Γ (N, n, n, n), b_k = Σ Γ[k, i, l] q̇_i q̇_l [kg·m²].
        jacobian_derivative: D (N, m, n, n), D[:, a, j, i] = ∂J_aj/∂q_i.
    """
    N, R, m = nu.shape
    n = christoffel.shape[1]
    w = dots @ np.linalg.inv(np.asarray(transmission, dtype=float))  # (N, R, n): (G⁻ᵀ)ᵀ rows
    D = jacobian_derivative.reshape(N, m, n * n)
    B = w @ christoffel.reshape(N, n, n * n) - nu @ D
    B = B.reshape(N, R, n, n)
    B = 0.5 * (B + np.swapaxes(B, 2, 3))
    P = kin.J_pinv[:, None]
    H = np.swapaxes(P, 2, 3) @ B @ P
    return 0.5 * (H + np.swapaxes(H, 2, 3))


def speed_torque_rows(dots: np.ndarray, x: _ModeInputs) -> np.ndarray:
    """𝕊 per unit (‖v‖, ‖ω‖), (N, R, 2) [N·m/(m/s), N·m/(rad/s)], for rows with ν·k_j = dots (N, R, n)."""
    return np.abs(dots) @ _speed_per_actuator(x)


def _speed_per_actuator(x: _ModeInputs) -> np.ndarray:
    """(N, n, 2): actuator j's k_j (‖R_j,v‖, ‖R_j,ω‖), R = G J⁺, k_j = Υ_b,j / θ̇_max,j (0 for a
    flat speed–torque model, ``x.flat`` (n,) bool: :func:`pipeline.dce.velocity.speed_torque_slope`)."""
    Rm = np.asarray(x.transmission, dtype=float) @ x.kin.J_pinv  # (N, n, m) rotor speed per task velocity
    return speed_torque_slope(x.peak, x.max_speed, x.flat)[None, :, None] * _block_norms(Rm, x.r)


@dataclass(frozen=True)
class FacetDCE(DCE):
    """The DCE rows of an arm with m < n task rows, R rows per configuration (module docstring):
    the fields of :class:`~pipeline.dce.matrices.DCE` with R rows in place of 2n, plus these."""

    row_actuator: np.ndarray  # (N, R) int, 0-based limiting actuator of each row
    dots: np.ndarray  # (N, R/2, n) ν·k_j of the upper rows, 0 for free actuators (identity: "dce")
    valid: np.ndarray  # (N, R) bool: a distinct facet (all True in "dce" mode)
    canonical: np.ndarray  # (N, R) int: the row each row repeats (itself when valid)
    S_v: np.ndarray  # (N, R) 𝕊 per unit ‖v‖ [N·m/(m/s)]
    S_w: np.ndarray  # (N, R) per unit ‖ω‖ [N·m/(rad/s)]
    H: np.ndarray | None  # (N, R/2, m, m) Coriolis forms of the upper rows (lower rows: −H)
    mode: str  # "exact" or "dce"
    n_actuators: int
    static_rows: StaticRows  # the 2n rows at rest, holding (q̈ = 0, full gravity)

    @property
    def n(self) -> int:
        return self.n_actuators

    @property
    def static(self) -> StaticRows:
        """The rows at rest, holding: Υ = G⁻ᵀ (g + Jᵀ 𝓕), full gravity, no null-space
        acceleration (:class:`~pipeline.dce.matrices.StaticRows`): force_max, moment_max and
        the payload hold read these, not the mode's rows."""
        return self.static_rows

    @property
    def gravity_feasible(self) -> np.ndarray:
        """(N,) True where the arm holds itself at rest (|G⁻ᵀ g|_j < Υ_bound,j, the static rows)
        and, away from a singular J, every row of the mode's 𝕋 is > 0."""
        return self.static_rows.gravity_feasible & (self.singular | np.all(self.T > 0, axis=1))

    @property
    def n_rows(self) -> int:
        return self.T.shape[1]

    @property
    def nu(self) -> np.ndarray:
        """(N, R, m) the row normals: E for the upper rows, −E for the lower rows."""
        return np.concatenate([self.E, -self.E], axis=1)

    @property
    def saturated(self) -> np.ndarray:
        """(N, R, n) int8: per row, +1 actuator at its upper bound, −1 lower bound, 0 free."""
        s = np.sign(self.dots).astype(np.int8)
        return np.concatenate([s, -s], axis=1)

    @property
    def det_E(self) -> np.ndarray:
        """Not defined for m < n (α is NaN, module docstring)."""
        return np.full(self.T.shape[0], np.nan)

    def actuator_of(self, row: np.ndarray) -> np.ndarray:
        """0-based limiting actuator of row indices ``row`` (N, ...), -1 where row < 0."""
        N = row.shape[0]
        safe = np.where(row >= 0, row, 0).reshape(N, -1)
        act = np.take_along_axis(self.row_actuator, safe, axis=1).reshape(row.shape)
        return np.where(row >= 0, act, -1)

    def upper_of(self, row: np.ndarray) -> np.ndarray:
        """(N, ...) bool: row index ``row`` is an upper row (its limiting actuator at its upper bound)."""
        return row < self.n_rows // 2

    def saturated_of(self, row: np.ndarray) -> list[list[int]]:
        """Per configuration, the saturated actuators of row ``row`` (N,) as signed 1-based
        indices (+j: upper bound of actuator j, −j: lower bound); [] where row < 0."""
        out: list[list[int]] = []
        for k, rr in enumerate(row):
            if rr < 0:
                out.append([])
                continue
            half = self.dots.shape[1]
            sat = np.sign(self.dots[k, rr % half]) * (1 if rr < half else -1)
            j = np.flatnonzero(sat)
            out.append([int(sat[i]) * int(i + 1) for i in j])
        return out


def _velocity(
    nu_up: np.ndarray,
    dots_up: np.ndarray,
    transmission: npt.ArrayLike,
    kin: Kinetics,
    christoffel: np.ndarray | None,
    jacobian_derivative: np.ndarray | None,
) -> np.ndarray | None:
    if christoffel is None:
        return None
    assert jacobian_derivative is not None  # given with christoffel (facet_dce's docstring)
    return coriolis_row_forms(nu_up, dots_up, transmission, kin, christoffel, jacobian_derivative)


def facet_dce(
    mass_matrix: np.ndarray,
    gravity: np.ndarray,
    jacobian: np.ndarray,
    transmission: npt.ArrayLike,
    peak_torque: npt.ArrayLike,
    max_speed: np.ndarray,
    n_linear: int,
    mode: str = "exact",
    christoffel: np.ndarray | None = None,
    jacobian_derivative: np.ndarray | None = None,
    *,
    flat: np.ndarray | None = None,
) -> FacetDCE:
    """The DCE rows of a batch with m <= n task rows.

    Args:
        mass_matrix: A (N, n, n) [kg·m²], rotor inertia included.
        gravity: g (N, n) [N·m].
        jacobian: J (N, m, n), task rows, world frame.
        transmission: G (n, n).
        peak_torque: Υ_b (n,) [N·m]; max_speed: θ̇_max (n,) [rad/s].
        n_linear: r.
        mode: "exact" (facets of the zonotope, :func:`_exact_rows`: R = 2F rows) or "dce"
            (E = G⁻ᵀ Jᵀ Λ, :func:`_dce_rows`: R = 2n rows).
        christoffel, jacobian_derivative: Γ (N, n, n, n), D (N, m, n, n) for ℂ, or None.
        flat: (n,) bool, actuators with a flat speed–torque model, or None (all linear).
    """
    if mode not in ("exact", "dce"):
        raise InputError(f"expected 'exact' or 'dce', got {mode!r}", key="mode")
    kin = kinetics(mass_matrix, gravity, jacobian, transmission)
    peak = np.asarray(peak_torque, dtype=float)
    build = _exact_rows if mode == "exact" else _dce_rows
    rows = build(_ModeInputs(kin, mass_matrix, jacobian, transmission, peak, max_speed, n_linear, flat))
    same: dict[str, Any] = {k: v for k, v in rows._asdict().items() if k not in _MODE_ONLY}  # as FacetDCE names them
    return FacetDCE(
        **same,
        G=np.concatenate([rows.g, -rows.g], axis=1),
        J_inv=kin.J_pinv,
        cond_j=kin.cond_j,
        singular=kin.singular,
        n_linear=n_linear,
        H=_velocity(rows.E, rows.coriolis_dots, transmission, kin, christoffel, jacobian_derivative),
        mode=mode,
        n_actuators=kin.K.shape[2],
        static_rows=static_rows(gravity, jacobian, transmission, peak, n_linear),
    )


class _ModeInputs(NamedTuple):
    """What both modes' row builders read: the batch's kinetics and its A (N, n, n) [kg·m²] and J
    (N, m, n), the drive (G (n, n), Υ_b (n,) [N·m], θ̇_max (n,) [rad/s], flat (n,) bool or None)
    and r, the linear task rows."""

    kin: Kinetics
    mass_matrix: np.ndarray
    jacobian: np.ndarray
    transmission: npt.ArrayLike
    peak: np.ndarray
    max_speed: np.ndarray
    r: int
    flat: np.ndarray | None


class _ModeRows(NamedTuple):
    """What a mode's rows differ in (:func:`facet_dce` builds the rest once); every field but
    :data:`_MODE_ONLY` is the :class:`FacetDCE` field of the same name."""

    E: np.ndarray  # (N, R/2, m) upper rows' normals
    calE: np.ndarray  # (N, R/2, m) their force rows
    A: np.ndarray  # (N, R, 2)
    F: np.ndarray  # (N, R, 2)
    g: np.ndarray  # (N, R/2) the upper rows' gravity torque
    T: np.ndarray  # (N, R)
    row_actuator: np.ndarray
    dots: np.ndarray
    valid: np.ndarray
    canonical: np.ndarray
    S_v: np.ndarray
    S_w: np.ndarray
    coriolis_dots: np.ndarray  # the second argument of the Coriolis row forms


#: The :class:`_ModeRows` fields that are not :class:`FacetDCE` fields of the same name.
_MODE_ONLY = ("g", "coriolis_dots")


def _exact_rows(x: _ModeInputs) -> _ModeRows:
    """ "exact" mode: one row per facet of P (module docstring), R = 2F rows."""
    kin, peak_torque, r = x.kin, x.peak, x.r
    fac, sparse, nu_norms = _enumerate(kin.K, peak_torque, r, kin.K_t)
    g = (fac.nu @ kin.grav[..., None])[..., 0]  # (N, F) ν·J A⁻¹ g
    if sparse is None:
        S = speed_torque_rows(fac.dots, x)
        S_v, S_w = _twice(S[..., 0]), _twice(S[..., 1])
    else:  # Σ_j over the complement only (the other dots are 0), both halves at once
        per = _speed_per_actuator(x)
        _, comp = subsets(kin.K.shape[2], kin.K.shape[1])
        F = comp.shape[0]
        S_v, S_w = np.empty((2, len(g), 2 * F))
        for out, pk in ((S_v, per[..., 0]), (S_w, per[..., 1])):
            half = out[:, :F]
            np.multiply(np.abs(sparse[0]), np.take(pk, comp[:, 0], axis=1), out=half)
            for p in range(1, len(sparse)):
                half += np.abs(sparse[p]) * np.take(pk, comp[:, p], axis=1)
            out[:, F:] = half
    force = fac.nu @ kin.Linv  # rows (Λ⁻¹ ν)ᵀ = νᵀ Λ⁻¹ (Λ⁻¹ symmetric)
    return _ModeRows(
        E=fac.nu,
        calE=force,
        A=_block_norms(fac.nu, r, twice=True) if nu_norms is None else np.concatenate([nu_norms, nu_norms], axis=1),
        F=_block_norms(force, r, twice=True),
        g=g,
        T=np.concatenate([fac.h - g, fac.h + g], axis=1),
        row_actuator=fac.row_actuator,
        dots=fac.dots,
        valid=fac.valid,
        canonical=fac.canonical,
        S_v=S_v,
        S_w=S_w,
        coriolis_dots=fac.dots,
    )


def _dce_rows(x: _ModeInputs) -> _ModeRows:
    """ "dce" mode: E = G⁻ᵀ Jᵀ Λ, R = 2n rows (module docstring)."""
    kin, transmission, peak_torque, r = x.kin, x.transmission, x.peak, x.r
    mass_matrix, jacobian = x.mass_matrix, x.jacobian
    N, _, n = kin.K.shape
    GinvT = np.linalg.inv(np.asarray(transmission, dtype=float)).T
    # E = G⁻ᵀ Jᵀ Λ = G⁻ᵀ A J⁺ (J⁺ = A⁻¹ Jᵀ Λ), = G⁻ᵀ A J⁻¹ when n = m as in pipeline.dce.matrices.
    E = GinvT @ mass_matrix @ kin.J_pinv  # (N, n, m)
    g = np.einsum("nim,nm->ni", E, kin.grav)  # 𝔾 = E J A⁻¹ g = G⁻ᵀ Jᵀ p
    eye = np.broadcast_to(np.eye(n), (N, n, n))
    # row i is actuator i's torque: its speed–torque loss involves actuator i only
    S = speed_torque_rows(eye, x)
    calE = GinvT @ np.swapaxes(jacobian, 1, 2)
    idx = np.tile(np.arange(2 * n), (N, 1))
    return _ModeRows(
        E=E,
        calE=calE,
        A=_twice(_block_norms(E, r)),
        F=_twice(_block_norms(calE, r)),
        g=g,
        T=np.concatenate([peak_torque, peak_torque])[None, :] - np.concatenate([g, -g], axis=1),
        row_actuator=idx % n,
        dots=eye,
        valid=np.ones((N, 2 * n), dtype=bool),
        canonical=idx,
        S_v=_twice(S[..., 0]),
        S_w=_twice(S[..., 1]),
        coriolis_dots=E @ kin.K,
    )
