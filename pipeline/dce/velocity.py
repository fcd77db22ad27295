"""Velocity effects: the Coriolis/centrifugal bound ℂ and the speed–torque curve.

**Coriolis/centrifugal torques as quadratic forms** (seed 001 eq. A.11, A.17–A.18). With
ϑ = [v; ω] = J q̇ and ϑ̇ = J q̈ + J̇ q̇, the actuator torque needed for ϑ̇ = 0 at velocity ϑ is

    h(ϑ) = G⁻ᵀ (b(q̇) − A J⁻¹ J̇ q̇),   q̇ = J⁻¹ ϑ,

quadratic in ϑ: h_j = ϑᵀ H_j ϑ with H_j = J⁻ᵀ (Σ_k (G⁻ᵀ)_jk B_k) J⁻¹ and the symmetric joint-space
forms B_k[i, l] = Γ_kil − Σ_a (A J⁻¹)_ka ½(∂J_ai/∂q_l + ∂J_al/∂q_i). Units of H_j: N·m per
(m/s)² in the linear block, N·m per (rad/s)² in the angular block.

**ℂ** (row j ≤ n upper, n + j lower): the largest h_j (resp. −h_j) over all velocity directions
of given magnitudes ‖v‖, ‖ω‖:

- ‖ω‖ = 0: ℂ_j = λ_max(H_jv) ‖v‖², ℂ_{j+n} = −λ_min(H_jv) ‖v‖² (A.19–A.20), exact;
- ‖v‖ = 0: the same with H_jω (A.21–A.22), exact;
- both nonzero (beyond the seeds): the *Lagrangian-dual bound*. With z = [‖v‖x; ‖ω‖y], x, y
  unit, K = D H D, D = diag(‖v‖ I_r, ‖ω‖ I_s): for any scalar d,
  zᵀHz = [x;y]ᵀ (K − diag(d I_r, −d I_s)) [x;y] ≤ 2 λ_max(K − diag(d I_r, −d I_s)) because
  ‖[x;y]‖² = 2. So every d gives a provably conservative bound; we minimise it over d (a convex
  1-D function) by golden section and also take the min with the Cauchy–Schwarz bound
  λ_max(H_v)‖v‖² + 2‖H_vω‖₂‖v‖‖ω‖ + λ_max(H_ω)‖ω‖², itself one such d. It is exact whenever the
  maximiser has block norms equal, and it reduces to A.19–A.22 when one speed is zero.

**Speed–torque curve** (a documented model choice): the torque capacity of actuator j falls
linearly with its rotor speed, |Υ_j| ≤ Υ_bound,j (1 − |θ̇_j| / θ̇_max,j), symmetric in sign. Rotor
speeds are θ̇ = G J⁻¹ ϑ; for a balanced velocity the worst case over directions is
|θ̇_j| = ‖(G J⁻¹)_j,v‖ ‖v‖ + ‖(G J⁻¹)_j,ω‖ ‖ω‖ (exact: the two directions are independent). The
capacity lost, S [N·m per m/s and per rad/s], enters both rows of each actuator and is *linear* in
speed, so a performance point scaled by α loses α·S (not α²).
"""

from __future__ import annotations

import functools

import numpy as np

from pipeline.dce.linalg import component_major, norm_last

GOLDEN = (np.sqrt(5.0) - 1.0) / 2.0


#: Configurations per block in :func:`coriolis_forms`: keeps its (n, n, n, block) temporaries in cache.
BLOCK = 1024


def coriolis_forms(
    christoffel: np.ndarray,
    jacobian_derivative: np.ndarray,
    mass_matrix: np.ndarray,
    J_inv: np.ndarray,
    transmission: np.ndarray,
) -> np.ndarray:
    """H, (N, n, n, n): H[:, j] is actuator j's quadratic form in ϑ = [v; ω] (eq. A.17).

    The work is done component-major (configuration axis last in memory, as in
    :mod:`pipeline.dce.rigid`): Γ and D are read through N-last views (free for the numpy
    dynamics engine, which computes them that way), and H is returned as the N-first view of an
    (n, n, n, N) array.

    Args:
        christoffel: Γ, (N, n, n, n), b_k = Σ Γ[k, i, l] q̇_i q̇_l.
        jacobian_derivative: D, (N, n, n, n), D[:, a, i, l] = ∂J[a, i]/∂q_l.
        mass_matrix: A, (N, n, n) with rotor inertia.
        J_inv: (N, n, n).
        transmission: G, (n, n).
    """
    N, n, m = J_inv.shape
    G_inv_T = np.linalg.inv(transmission).T
    gam = np.moveaxis(christoffel, 0, -1)
    dj = np.moveaxis(jacobian_derivative, 0, -1)
    AJ = component_major(mass_matrix @ J_inv)  # [k, a, N] = (A J⁻¹)_ka
    Y = component_major(J_inv)  # [i, b, N] = (J⁻¹)_ib
    H = np.empty((n, m, m, N))
    for s in range(0, N, BLOCK):
        b = slice(s, min(s + BLOCK, N))
        H[..., b] = _forms_block(gam[..., b], dj[..., b], AJ[..., b], Y[..., b], G_inv_T)
    return np.moveaxis(H, -1, 0)


@functools.cache
def _packing(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Upper-triangle indices (i ≤ l) of an n x n symmetric matrix and, for every (i, l), the
    position of its entry in that packed list."""
    iu, il = np.triu_indices(n)
    full = np.empty((n, n), dtype=np.intp)
    full[iu, il] = full[il, iu] = np.arange(len(iu))
    return iu, il, full


def _forms_block(gam: np.ndarray, dj: np.ndarray, AJ: np.ndarray, Y: np.ndarray, G_inv_T: np.ndarray) -> np.ndarray:
    """H (n, n, n, N) of one block, component-major inputs (see :func:`coriolis_forms`).

    The symmetric joint-space forms B[k] and Hq[j] are held by their upper triangles (i ≤ l)."""
    iu, il, full = _packing(gam.shape[0])
    D_sym = dj[:, iu, il] + dj[:, il, iu]  # [a, (i ≤ l)], twice the symmetric part
    D_sym *= 0.5
    # B[k] = Γ[k] − Σ_a (A J⁻¹)_ka D_sym[a], then the actuator forms Hq[j] = Σ_k (G⁻ᵀ)_jk B[k].
    B = gam[:, iu, il] - np.einsum("kaN,apN->kpN", AJ, D_sym)
    off = G_inv_T - np.diag(np.diag(G_inv_T))
    Hq = B * np.diag(G_inv_T)[:, None, None] if not off.any() else np.einsum("jk,kpN->jpN", G_inv_T, B)
    # H[j] = J⁻ᵀ Hq[j] J⁻¹.
    T = np.einsum("jilN,lbN->jibN", Hq[:, full], Y)
    H = np.einsum("iaN,jibN->jabN", Y, T)
    H += np.swapaxes(H, 1, 2)
    H *= 0.5
    return H


def extreme_eigenvalues(S: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(λ_min, λ_max) of symmetric matrices S (..., k, k).

    Closed form for k ≤ 3 (k = 3: the trigonometric solution of the characteristic cubic,
    O. K. Smith 1961), LAPACK otherwise: numpy's eigvalsh costs about 1 µs per 3 x 3 matrix."""
    k = S.shape[-1]
    if k == 1:
        return S[..., 0, 0], S[..., 0, 0]
    if k == 2:
        a, b, d = S[..., 0, 0], S[..., 0, 1], S[..., 1, 1]
        m, r = 0.5 * (a + d), np.hypot(0.5 * (a - d), b)
        return m - r, m + r
    if k != 3:
        e = np.linalg.eigvalsh(S)
        return e[..., 0], e[..., -1]
    q = np.trace(S, axis1=-2, axis2=-1) / 3.0
    off = S[..., 0, 1] ** 2 + S[..., 0, 2] ** 2 + S[..., 1, 2] ** 2
    d0, d1, d2 = S[..., 0, 0] - q, S[..., 1, 1] - q, S[..., 2, 2] - q
    p = np.sqrt((d0 * d0 + d1 * d1 + d2 * d2 + 2.0 * off) / 6.0)
    safe = np.where(p > 0, p, 1.0)
    b00, b11, b22 = d0 / safe, d1 / safe, d2 / safe
    b01, b02, b12 = S[..., 0, 1] / safe, S[..., 0, 2] / safe, S[..., 1, 2] / safe
    det = b00 * (b11 * b22 - b12 * b12) - b01 * (b01 * b22 - b12 * b02) + b02 * (b01 * b12 - b11 * b02)
    phi = np.arccos(np.clip(0.5 * det, -1.0, 1.0)) / 3.0
    lmax = q + 2.0 * p * np.cos(phi)
    lmin = q + 2.0 * p * np.cos(phi + 2.0 * np.pi / 3.0)
    return lmin, lmax


def coriolis_per_unit(H: np.ndarray, n_linear: int) -> tuple[np.ndarray, np.ndarray]:
    """ℂ per unit ‖v‖² and per unit ‖ω‖² (eq. A.19–A.22): two (N, 2n) arrays.

    Row j: λ_max of the block; row n + j: −λ_min. Units N·m/(m/s)² and N·m/(rad/s)².
    """
    r = n_linear
    lo, hi = extreme_eigenvalues(H[..., :r, :r])
    cv = np.concatenate([hi, -lo], axis=1)
    if H.shape[-1] > r:
        lo, hi = extreme_eigenvalues(H[..., r:, r:])
        cw = np.concatenate([hi, -lo], axis=1)
    else:
        cw = np.zeros_like(cv)
    return cv, cw


def coriolis_bound(H: np.ndarray, n_linear: int, speed_lin: float, speed_ang: float, iters: int = 60) -> np.ndarray:
    """ℂ(‖v‖, ‖ω‖), (N, 2n) [N·m]: an upper bound of h_j (rows j) and of −h_j (rows n + j) over
    all velocity directions with ‖v‖ = speed_lin [m/s], ‖ω‖ = speed_ang [rad/s]. Exact when one
    of the speeds is zero; the Lagrangian-dual bound of the module docstring otherwise."""
    r = n_linear
    a, b = float(speed_lin), float(speed_ang)
    if b == 0.0 or H.shape[-1] == r:
        cv, _ = coriolis_per_unit(H, r)
        return cv * a * a
    if a == 0.0:
        _, cw = coriolis_per_unit(H, r)
        return cw * b * b
    n = H.shape[-1]
    scale = np.concatenate([np.full(r, a), np.full(n - r, b)])
    K = H * scale[:, None] * scale[None, :]
    K = np.concatenate([K, -K], axis=1)  # rows n + j bound −h_j
    sign = np.concatenate([np.ones(r), -np.ones(n - r)])
    spec = np.linalg.norm(K, ord=2, axis=(2, 3))
    lo, hi = -2.0 * spec - 1.0, 2.0 * spec + 1.0

    def f(d: np.ndarray) -> np.ndarray:
        return 2.0 * np.linalg.eigvalsh(K - (d[..., None] * sign)[..., None] * np.eye(n))[..., -1]

    x1 = hi - GOLDEN * (hi - lo)
    x2 = lo + GOLDEN * (hi - lo)
    f1, f2 = f(x1), f(x2)
    best = np.minimum(f1, f2)
    for _ in range(iters):
        left = f1 < f2
        hi = np.where(left, x2, hi)
        lo = np.where(left, lo, x1)
        x2n = np.where(left, x1, lo + GOLDEN * (hi - lo))
        x1n = np.where(left, hi - GOLDEN * (hi - lo), x2)
        fn = f(np.where(left, x1n, x2n))
        f1, f2 = np.where(left, fn, f2), np.where(left, f1, fn)
        x1, x2 = x1n, x2n
        best = np.minimum(best, fn)
    # Cauchy–Schwarz bound: one feasible dual point, kept for safety against round-off.
    Hv, Hvw, Hw = K[..., :r, :r], K[..., :r, r:], K[..., r:, r:]
    cs = np.linalg.eigvalsh(Hv)[..., -1] + 2 * np.linalg.norm(Hvw, ord=2, axis=(2, 3)) + np.linalg.eigvalsh(Hw)[..., -1]
    return np.minimum(best, cs)


def rotor_speed_map(J_inv: np.ndarray, transmission: np.ndarray) -> np.ndarray:
    """G J⁻¹, (N, n, n): rotor speeds θ̇ = G q̇ [rad/s] per unit task velocity ϑ = J q̇ [m/s; rad/s]."""
    return transmission @ J_inv


def speed_torque_slope(peak_torque: np.ndarray, max_speed: np.ndarray, flat: np.ndarray | None = None) -> np.ndarray:
    """k_j [N·m per rad/s of rotor speed], (n,): the torque capacity lost per unit rotor speed,
    below the rotor speed limit θ̇_max,j: k = Υ_bound / θ̇_max for the linear curve (module
    docstring), 0 for the actuators ``flat`` (n,) bool marks (the flat model: full torque up to
    θ̇_max, none beyond; the θ̇_max cut-off is in :func:`torque_capacity` and
    :func:`beyond_speed_limit`).

    The one definition of the speed–torque curve's shape: :func:`torque_capacity`,
    :func:`speed_torque_per_unit` and the facet rows read it.
    """
    k = np.asarray(peak_torque, dtype=float) / np.asarray(max_speed, dtype=float)
    return k if flat is None or not np.any(flat) else np.where(flat, 0.0, k)


def torque_usage(torque: np.ndarray, capacity: np.ndarray) -> np.ndarray:
    """|τ_m| / capacity [-], elementwise (above 1: beyond the speed–torque curve); 0 where both are
    0, inf where the capacity is 0 and the torque is not."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(capacity > 0, np.abs(torque) / capacity, np.where(torque == 0, 0.0, np.inf))


def torque_capacity(
    peak_torque: np.ndarray, max_speed: np.ndarray, rotor_speed: np.ndarray, flat: np.ndarray | None = None
) -> np.ndarray:
    """The torque each motor can give at its rotor speed, (..., n) [N·m], for rotor speeds
    θ̇ (..., n) [rad/s]: Υ_bound − k |θ̇| up to |θ̇| = θ̇_max, and 0 beyond (the motor cannot run
    faster), with k of :func:`speed_torque_slope` (``flat``: see there). Symmetric in the signs of
    speed and torque."""
    w = np.abs(rotor_speed)
    cap = peak_torque - speed_torque_slope(peak_torque, max_speed, flat) * w
    return np.where(w <= max_speed, np.maximum(cap, 0.0), 0.0)


def speed_torque_per_unit(
    J_inv: np.ndarray,
    transmission: np.ndarray,
    peak_torque: np.ndarray,
    max_speed: np.ndarray,
    n_linear: int,
    *,
    flat: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Torque capacity lost per unit ‖v‖ [N·m/(m/s)] and per unit ‖ω‖ [N·m/(rad/s)], (N, 2n) each.

    S_j = k_j ‖(G J⁻¹)_j,·‖ over the linear (resp. angular) columns, repeated for the lower rows,
    with k_j = Υ_bound,j / θ̇_max,j (the linear speed–torque model of the module docstring), or
    k_j = 0 where ``flat`` (n,) bool marks a flat model (full torque up to θ̇_max,j). That a rotor
    speed beyond θ̇_max,j is infeasible is a separate check (issue "redundant arms", branch i21),
    not part of this per-unit loss.
    """
    r = n_linear
    R = rotor_speed_map(J_inv, transmission)
    k = speed_torque_slope(peak_torque, max_speed, flat)[None, :]
    sv = k * norm_last(R[:, :, :r])
    sw = k * norm_last(R[:, :, r:])
    return np.concatenate([sv, sv], axis=1), np.concatenate([sw, sw], axis=1)


def speed_ratio(per_unit: np.ndarray, speed_lin: float, speed_ang: float) -> np.ndarray:
    """Worst-case rotor speed over the balanced velocity's directions per rotor speed limit,
    |θ̇_j| / θ̇_max,j = (‖(G J⁺)_j,v‖ ‖v‖ + ‖(G J⁺)_j,ω‖ ‖ω‖) / θ̇_max,j, (N, n) [-], with
    ‖v‖ = speed_lin [m/s], ‖ω‖ = speed_ang [rad/s], from ``per_unit`` (N, n, 2), the two
    per-unit terms (:func:`speed_ratio_per_unit`; J⁺: J⁻¹, or the dynamically consistent inverse
    for m < n, no self-motion).

    Above 1 for some j the state is beyond joint j's speed limit: no torque is left there, and
    the velocity is infeasible whatever the other joints' margins. The test reads the speed limit
    only, not the torque it costs (the speed–torque slope), so it holds for any speed–torque model
    that keeps θ̇_max as a hard limit."""
    return per_unit[..., 0] * speed_lin + per_unit[..., 1] * speed_ang


def speed_ratio_per_unit(
    J_inv: np.ndarray, transmission: np.ndarray, max_speed: np.ndarray, n_linear: int
) -> np.ndarray:
    """(N, n, 2): :func:`speed_ratio` per unit ‖v‖ [1/(m/s)] and per unit ‖ω‖ [1/(rad/s)],
    ‖(G J⁺)_j,v‖ / θ̇_max,j and ‖(G J⁺)_j,ω‖ / θ̇_max,j (0 without angular task rows)."""
    r = n_linear
    R = rotor_speed_map(J_inv, transmission)
    out = np.zeros((*R.shape[:2], 2))
    out[..., 0] = norm_last(R[:, :, :r])
    if R.shape[2] > r:
        out[..., 1] = norm_last(R[:, :, r:])
    return out / np.asarray(max_speed, dtype=float)[None, :, None]


def moving_speed_ratios(
    J_inv: np.ndarray, transmission: np.ndarray, max_speed: np.ndarray, n_linear: int, moving: bool
) -> np.ndarray:
    """:func:`speed_ratio_per_unit` (N, n, 2) when some level or point ``moving`` has a speed; else
    (N, 0, 2), which :func:`beyond_speed_limit` never reads at zero speed (not computed for nothing)."""
    if not moving:
        return np.zeros((J_inv.shape[0], 0, 2))
    return speed_ratio_per_unit(J_inv, transmission, max_speed, n_linear)


def beyond_speed_limit(per_unit: np.ndarray, speed_lin: float, speed_ang: float) -> np.ndarray:
    """(N,) bool: some joint's worst-case rotor speed exceeds its limit (:func:`speed_ratio` > 1)
    at ‖v‖ = ``speed_lin`` [m/s], ‖ω‖ = ``speed_ang`` [rad/s]; ``per_unit`` (N, n, 2) from
    :func:`speed_ratio_per_unit`."""
    if not (speed_lin or speed_ang):
        return np.zeros(per_unit.shape[0], dtype=bool)
    return np.any(speed_ratio(per_unit, speed_lin, speed_ang) > 1.0, axis=1)


def coriolis_at(
    H: np.ndarray,
    r: int,
    speed_lin: float,
    speed_ang: float,
    C_v: np.ndarray | None = None,
    C_w: np.ndarray | None = None,
) -> np.ndarray:
    """ℂ(‖v‖, ‖ω‖), (N, 2n) N·m: :func:`coriolis_bound`, from ℂ per unit speed² when one speed
    is zero and ``C_v``, ``C_w`` (:func:`coriolis_per_unit` of H) are given (the same numbers,
    without recomputing the eigenvalues)."""
    if C_v is not None and (speed_ang == 0.0 or H.shape[-1] == r):
        return C_v * speed_lin * speed_lin
    if C_w is not None and speed_lin == 0.0:
        return C_w * speed_ang * speed_ang
    return coriolis_bound(H, r, speed_lin, speed_ang)
