"""Time-optimal retiming of a path: the shortest time in which these actuators can run this geometry.

**The path.** The input samples t (N,) [s], q (N, n) [rad or m] define the cubic spline q(t) that
``check`` uses (:func:`pipeline.dce.trajectory.cubic_spline`), clamped to the end velocities v₀,
v₁ (rest to rest, v = 0, by default). Its timing is dropped: the path is that curve
parameterised by its joint-space arc length s, ds = ‖q̇(t)‖ dt (Gauss–Legendre quadrature of the
spline, 8 pieces of 8 nodes per sample interval; t(s) by safeguarded Newton). s is a parameter
only: for a revolute arm it is in rad; with prismatic joints it sums rad and m in one norm, which
places the stages but enters no reported quantity except the s, ṡ, s̈ columns. Along the path

    q′ = q̇/‖q̇‖,   q″ = (q̈ − q′ (q′·q̈)) / ‖q̇‖²,

and q̇ = q′ ṡ, q̈ = q′ s̈ + q″ ṡ². At a rest end (q̇ = 0) q′ is the limit q̈/‖q̈‖ and q″ is set to 0:
it is multiplied by ṡ² = 0 there. A path that stops inside (‖q̇‖ = 0 between its ends) is refused.
The boundary speeds are ṡ = ‖v₀‖, ‖v₁‖.

**Constraints** in (u, x) = (s̈, ṡ²) at each stage s_i (i = 0..M−1, uniform):

- motor torques τ_m = G⁻ᵀ(RNEA(q, q̇, q̈) + Gᵀ J_m G q̈) = a(s) u + b(s) x + c(s) [N·m] with
  a = G⁻ᵀ A q′, b = G⁻ᵀ (A q″ + Σ_ij Γ_·ij q′_i q′_j), c = G⁻ᵀ g (A: link mass matrix plus the
  reflected rotor inertia and an optional payload; Γ: Christoffel symbols; batched,
  :mod:`pipeline.dce.dynamics`); |τ_m,j| ≤ τ_p,j (1 − |(G q′)_j| ṡ / θ̇_max,j) (linear
  speed–torque curve) or ≤ τ_p,j (flat);
- rotor speeds |(G q′)_j| ṡ ≤ θ̇_max,j and joint speeds |q′_j| ṡ ≤ q̇_max,j (URDF): x ≤ x_max(s);
- optional joint accelerations |q′_j u + q″_j x| ≤ q̈_max,j.

**Solver** (TOPP-RA, Pham & Pham 2018, collocation): stage i holds at (u_i, x_i), and
x_{i+1} = x_i + 2Δ u_i (s̈ constant within a stage, Δ = s_{i+1} − s_i). The backward pass
computes the controllable sets K_i = [lo_i, hi_i] from K_{M−1} = {x_end}; the forward pass
starts at x_start ∈ K_0 and takes the largest u_i whose x_{i+1} stays in K_{i+1}. Each K_i is a
two-variable LP, solved exactly: in (x, y = x_{i+1}) every row is a line, the stage's feasible
y form an interval I_i and, for y ∈ I_i, x ∈ [g_i(y), f_i(y)] with f_i concave, g_i convex
(piecewise linear). Their extremes over I_i are at pairwise intersections of the lines
(computed for all stages at once, :func:`_stage_lines`); max_{y∈J} f_i for J = I_i ∩ K_{i+1} is
then f_i at the projection of argmax f_i onto J (concavity), min g_i likewise. The cycle time is
T = Σ 2Δ / (ṡ_i + ṡ_{i+1}), exact for the constant s̈ of each stage.

**The linear speed–torque curve** (not linear in x: ±τ_m + k |G q′| √x ≤ τ_p) is replaced by the
tangent of √ at x₀ > 0, T(x) = √x₀/2 + x/(2√x₀). *Conservative*: (√x − √x₀)² ≥ 0 gives √x ≤ T(x)
for every x ≥ 0, and κ = k |G q′| ≥ 0 multiplies √x on the left of both rows, so every (u, x)
that meets ±τ_m + κ T(x) ≤ τ_p meets the true constraint. Each stage carries the row twice, with
x₀ at x_i and with the tangent of x_{i+1} = x + 2Δu: x is linear in s within a stage and T is
increasing, so the speed term holds across the whole stage (the torque term at its start, as every
collocation row). Tangent points: first the flat-model profile (an upper bound), then the profile
just found, floored at :data:`FLOOR_REL` × its largest x; iterate until T changes by less than
``rtol`` (relative). Once an iterate is feasible, the next one has T no larger: its tangents are
exact at the current profile, which therefore stays feasible (up to the floor). Every iterate is
feasible for the true curve; the result is the last one.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pipeline.dce import dynamics as dyn
from pipeline.dce import trajectory as tr
from pipeline.dce.payload import with_payload
from pipeline.dce.trajectory import BLOCK, coriolis_torque, cubic_spline, joint_speed_limit, rms_torque
from pipeline.dce.velocity import speed_torque_slope, torque_capacity, torque_usage
from pipeline.errors import InputError, PathInfeasible
from pipeline.model.actuators import ActuatorSet
from pipeline.model.levels import PayloadGeometry
from pipeline.model.robot import Robot

#: Kinds of the constraint active at a stage (``active_kind`` indexes this).
KINDS = ("torque", "motor speed", "joint speed", "acceleration")
#: Tangent points of √ are floored at this fraction of the profile's largest x = ṡ².
FLOOR_REL = 1e-10
#: Every limit is tightened by this relative margin, so that the retimed trajectory stays within
#: it after rounding (``check`` of ``retimed.csv`` finds usage ≤ 1, not 1 + 1e-13).
MARGIN = 1e-9
#: Most tangent-line iterations.
MAX_ITER = 40
_GAUSS = np.polynomial.legendre.leggauss(8)
_PIECES = 8  # quadrature pieces per sample interval
_TOL = 1e-10  # relative slack of the LP feasibility tests


@dataclass(frozen=True)
class Path:
    """The path at M stages: s (M,) [rad], the input time t (M,) [s] there, q, q′, q″ (M, n)."""

    s: np.ndarray
    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray


def _speed(spline: object, t: np.ndarray) -> np.ndarray:
    return np.linalg.norm(spline(t, 1), axis=-1)  # type: ignore[operator]


def _arc_table(spline: object, knots: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(t, s) at :data:`_PIECES` pieces per sample interval: s(t) = ∫ ‖q̇‖ dt (Gauss–Legendre)."""
    x, w = _GAUSS
    tt = np.concatenate([np.linspace(a, b, _PIECES + 1)[:-1] for a, b in zip(knots[:-1], knots[1:])] + [knots[-1:]])
    h = np.diff(tt)
    nodes = tt[:-1, None] + 0.5 * h[:, None] * (x + 1.0)
    piece = 0.5 * h * (_speed(spline, nodes.ravel()).reshape(nodes.shape) @ w)
    return tt, np.concatenate([[0.0], np.cumsum(piece)])


def _invert(spline: object, tt: np.ndarray, ss: np.ndarray, target: np.ndarray) -> np.ndarray:
    """t (K,) with s(t) = target (K,): safeguarded Newton inside the table piece of each target."""
    x, w = _GAUSS
    k = np.clip(np.searchsorted(ss, target, side="right") - 1, 0, len(ss) - 2)
    lo, hi, s0 = tt[k].copy(), tt[k + 1].copy(), ss[k]
    t = lo + (target - s0) / np.maximum(ss[k + 1] - s0, 1e-300) * (hi - lo)
    for _ in range(60):
        h = t - tt[k]
        nodes = tt[k][:, None] + 0.5 * h[:, None] * (x + 1.0)
        F = s0 + 0.5 * h * (_speed(spline, nodes.ravel()).reshape(nodes.shape) @ w) - target
        if np.max(np.abs(F)) <= 1e-14 * max(ss[-1], 1e-300):
            break
        hi = np.where(F > 0, t, hi)
        lo = np.where(F <= 0, t, lo)
        v = _speed(spline, t)
        with np.errstate(divide="ignore", invalid="ignore"):
            new = t - F / v
        t = np.where((new > lo) & (new < hi), new, 0.5 * (lo + hi))
    return t


def path_stages(
    t: np.ndarray,
    q: np.ndarray,
    stages: int,
    start_velocity: np.ndarray | None = None,
    end_velocity: np.ndarray | None = None,
    *,
    source: str = "trajectory",
) -> Path:
    """The path of the samples t (N,) [s], q (N, n) (validated, unwrapped) at ``stages`` stages
    uniform in arc length (module docstring); end velocities (n,) [rad/s], default rest."""
    n = q.shape[1]
    v0 = np.zeros(n) if start_velocity is None else np.asarray(start_velocity, dtype=float)
    v1 = np.zeros(n) if end_velocity is None else np.asarray(end_velocity, dtype=float)
    spline = cubic_spline(t, q, v0, v1, source=source)
    tt, ss = _arc_table(spline, t)
    inner = tt[(tt > t[1]) & (tt < t[-2])]
    speed_inner = _speed(spline, inner) if len(inner) else np.zeros(0)
    top = float(_speed(spline, tt).max())
    if top <= 0 or ss[-1] <= 0:
        raise InputError("the path does not move (every q the same): nothing to retime", source, "q")
    if len(speed_inner) and speed_inner.min() <= 1e-9 * top:
        k = int(np.argmin(speed_inner))
        raise InputError(
            f"the path stops near t = {inner[k]:.6g} s (q̇ = 0 between its ends); retime needs a path that "
            "keeps moving (split it at the stop)",
            source,
            "q",
        )
    s = np.linspace(0.0, ss[-1], stages)
    ts = np.concatenate([[t[0]], _invert(spline, tt, ss, s[1:-1]), [t[-1]]])
    qs, qd, qdd = spline(ts), spline(ts, 1), spline(ts, 2)
    sigma = np.linalg.norm(qd, axis=1)
    rest = sigma <= 1e-12 * top
    with np.errstate(divide="ignore", invalid="ignore"):
        dq = np.where(rest[:, None], 0.0, qd / sigma[:, None])
        ddq = (qdd - dq * np.sum(dq * qdd, axis=1, keepdims=True)) / (sigma**2)[:, None]
    ddq[rest] = 0.0
    for i in np.flatnonzero(rest):
        acc = np.linalg.norm(qdd[i])
        chord = qs[min(i + 1, stages - 1)] - qs[max(i - 1, 0)]
        dq[i] = qdd[i] / acc * (1 if i == 0 else -1) if acc > 0 else chord / np.linalg.norm(chord)
    return Path(s, ts, qs, dq, ddq)


@dataclass(frozen=True)
class Coefficients:
    """Motor torques τ_m = a u + b x + c (M, n) [N·m; N·m per rad/s² of s̈; per (rad/s)² of ṡ²];
    ``rotor`` (M, n): G q′ (rotor speed per unit ṡ); ``x_max`` (M,): the speed bound on ṡ² with its
    kind (:data:`KINDS` index) and joint (0-based)."""

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    rotor: np.ndarray
    x_max: np.ndarray
    x_max_kind: np.ndarray
    x_max_joint: np.ndarray


def coefficients(robot: Robot, path: Path, actuators: ActuatorSet, *, payload: float = 0.0) -> Coefficients:
    """The torque coefficients a, b, c along ``path`` (module docstring), batched in blocks of
    :data:`~pipeline.dce.trajectory.BLOCK` stages, and the speed bounds x_max."""
    rob = with_payload(robot, PayloadGeometry(), payload) if payload > 0 else robot
    M, n = path.q.shape
    a, b, c = np.empty((M, n)), np.empty((M, n)), np.empty((M, n))
    for k in range(0, M, BLOCK):
        s = slice(k, min(k + BLOCK, M))
        d = dyn.compute(rob, path.q[s], actuators, velocity=True)
        assert d.christoffel is not None
        dq, ddq = path.dq[s], path.ddq[s]
        a[s] = np.einsum("Nij,Nj->Ni", d.mass_matrix, dq)
        b[s] = np.einsum("Nij,Nj->Ni", d.mass_matrix, ddq) + coriolis_torque(d.christoffel, dq)
        c[s] = d.gravity
    G = robot.transmission
    G_inv = np.linalg.inv(G)
    rotor = path.dq @ G.T
    with np.errstate(divide="ignore"):
        motor = (actuators.max_speed / np.abs(rotor)) ** 2
        joint = (joint_speed_limit(robot) / np.abs(path.dq)) ** 2
    both = np.concatenate([motor, joint], axis=1)
    at = np.argmin(both, axis=1)
    kind = np.where(at < n, 1, 2)
    return Coefficients(a @ G_inv, b @ G_inv, c @ G_inv, rotor, both[np.arange(M), at], kind, at % n)


@dataclass(frozen=True)
class Rows:
    """The stage constraints as one-sided rows p u + r x ≤ w, (M, R) each, with their kind
    (:data:`KINDS` index) and joint (0-based) (R,); plus x ≤ x_max (M,)."""

    p: np.ndarray
    r: np.ndarray
    w: np.ndarray
    kind: np.ndarray
    joint: np.ndarray
    x_max: np.ndarray
    scale: np.ndarray  # (R,) the row's limit (peak torque, acceleration limit): slack / scale is its margin


def constraint_rows(
    coef: Coefficients,
    path: Path,
    actuators: ActuatorSet,
    *,
    acc_limit: np.ndarray | None = None,
    tangent: np.ndarray | None = None,
) -> Rows:
    """The rows of every stage. ``tangent`` (M,): the tangent points x₀ of √ for the linear
    speed–torque actuators (module docstring; row pairs at x_i and at x_{i+1} = x + 2Δu, the tangent
    of stage i+1); None: the flat model for all (k = 0). ``acc_limit`` (n,) [rad/s²]: joint
    acceleration limits (inf: none)."""
    M, n = coef.a.shape
    peak = actuators.peak_torque * (1 - MARGIN)
    rows = [(coef.a, coef.b, peak - coef.c), (-coef.a, -coef.b, peak + coef.c)]
    kinds, joints = [0, 0], [np.arange(n)] * 2
    if tangent is not None:
        kappa = speed_torque_slope(peak, actuators.max_speed, actuators.flat_speed_torque) * np.abs(coef.rotor)
        delta = np.append(np.diff(path.s), 0.0)
        r0 = np.sqrt(tangent)[:, None]
        r1 = np.append(r0[1:], r0[-1:], axis=0)
        for sign in (1.0, -1.0):
            rows.append((sign * coef.a, sign * coef.b + kappa / (2 * r0), peak - sign * coef.c - kappa * r0 / 2))
            p1 = sign * coef.a + kappa * delta[:, None] / r1
            rows.append((p1, sign * coef.b + kappa / (2 * r1), peak - sign * coef.c - kappa * r1 / 2))
        kinds += [0] * 4
        joints += [np.arange(n)] * 4
    lim = np.full(n, np.inf) if acc_limit is None else np.asarray(acc_limit, dtype=float)
    js = np.flatnonzero(np.isfinite(lim))  # joints with an acceleration limit
    if len(js):
        w_acc = np.broadcast_to(lim[js] * (1 - MARGIN), (M, len(js)))
        rows += [(path.dq[:, js], path.ddq[:, js], w_acc), (-path.dq[:, js], -path.ddq[:, js], w_acc)]
        kinds += [3, 3]
        joints += [js, js]
    p, r, w = (np.concatenate([row[i] for row in rows], axis=1) for i in range(3))
    joint = np.concatenate(joints)
    kind = np.concatenate([np.full(len(j), k) for k, j in zip(kinds, joints)])
    scale = np.where(kind == 3, np.where(np.isfinite(lim), lim, 1.0)[joint], peak[joint])
    return Rows(p, r, w, kind, joint, coef.x_max * (1 - 2 * MARGIN), scale)


@dataclass(frozen=True)
class _Lines:
    """Stage LPs in (x, y = x_{i+1}) for stages 0..M−2: per stage the upper lines x ≤ e + d y and
    the lower lines x ≥ e + d y as Python lists of (e, d) (x ≥ 0 and x ≤ x_max included); the
    stage's feasible y interval [I_lo, I_hi] (NaN: empty); argmax f (``y_hi``) and argmin g
    (``y_lo``) over it."""

    upper: list[tuple[list[float], list[float]]]
    lower: list[tuple[list[float], list[float]]]
    I_lo: list[float]
    I_hi: list[float]
    y_hi: list[float]
    y_lo: list[float]


def _halfplanes(rows: Rows, delta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Stages 0..M−2 as half-planes α y + β x ≤ γ in (x, y = x_{i+1}), (M−1, R + 4) each, rows
    scaled to unit ‖(α, β)‖: the rows (u = (y − x)/(2Δ)), then x ≥ 0, x ≤ x_max,i, y ≥ 0 and
    y ≤ x_max,i+1."""
    m = len(delta)
    alpha = rows.p[:m] / (2 * delta[:, None])
    beta = rows.r[:m] - alpha
    one, zero = np.ones((m, 1)), np.zeros((m, 1))
    A = np.concatenate([alpha, zero, zero, -one, one], axis=1)
    B = np.concatenate([beta, -one, one, zero, zero], axis=1)
    C = np.concatenate([rows.w[:m], zero, rows.x_max[:m, None], zero, rows.x_max[1:, None]], axis=1)
    norm = np.hypot(A, B)
    norm = np.where(norm > 0, norm, 1.0)
    return A / norm, B / norm, C / norm


#: Tilt of the LP objectives (a tie-break: max x + ε y picks one end of a flat top, so the dual
#: basis of the optimum has both multipliers > 0 and its vertex is the optimum).
_TILT = 1e-9


def _pair_lp(pairs: tuple[np.ndarray, ...], cost: tuple[float, float], want_x: bool = False) -> np.ndarray:
    """The y of the vertex maximising c·(x, y) over each stage's polygon, (m,). By LP duality the
    optimum is the least c·v_kl over the pairs (k, l) of lines whose dual multipliers λ
    (n_k λ_k + n_l λ_l = c, n = (β, α)) are ≥ 0, and with both λ > 0 (a tilted c, :data:`_TILT`)
    v_kl is the optimal vertex (complementary slackness). NaN where no pair is dual feasible."""
    ak, bk, al, bl, x, y = pairs
    c1, c2 = cost
    with np.errstate(invalid="ignore"):
        lk = c1 * al - c2 * bl  # al, bl, ak, bk come divided by the pair's determinant
        ll = c2 * bk - c1 * ak
    finite = np.isfinite(x) & np.isfinite(y)
    val = c1 * np.where(finite, x, 0.0) + c2 * np.where(finite, y, 0.0)
    dual = (lk >= 0) & (ll >= 0) & finite
    k = np.argmin(np.where(dual, val, np.inf), axis=1)
    rng = np.arange(len(k))
    return np.where(dual[rng, k], (x if want_x else y)[rng, k], np.nan)


def _extremes(A: np.ndarray, B: np.ndarray, C: np.ndarray, block: int = 128, top_only: bool = False) -> np.ndarray:
    """(4, m): the y of the top vertex, of the bottom vertex, and the least and largest y of each
    stage's polygon α y + β x ≤ γ (A, B, C (m, L); :func:`_pair_lp`), in blocks of ``block``
    stages (cache-sized arrays); ``top_only``: (1, m), the largest x."""
    i, j = np.triu_indices(A.shape[1], 1)
    out = np.empty((4, len(A)))
    for s in range(0, len(A), block):
        b = slice(s, s + block)
        ak, bk, ck, al, bl, cl = A[b][:, i], B[b][:, i], C[b][:, i], A[b][:, j], B[b][:, j], C[b][:, j]
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / (bk * al - bl * ak)  # inf for parallel lines: their pairs drop out
            x = (ck * al - cl * ak) * inv
            y = (bk * cl - bl * ck) * inv
            pairs = (ak * inv, bk * inv, al * inv, bl * inv, x, y)
        if top_only:
            out[0, b] = _pair_lp(pairs, (1.0, _TILT), want_x=True)
            continue
        for k, cost in enumerate(((1.0, _TILT), (-1.0, _TILT), (_TILT, -1.0), (_TILT, 1.0))):
            out[k, b] = _pair_lp(pairs, cost)
    return out[:1] if top_only else out


def _stage_lines(rows: Rows, delta: np.ndarray) -> _Lines:
    """Every stage's LP data (:class:`_Lines`), all stages at once: the four LPs max/min x and
    max/min y over each stage's polygon by :func:`_pair_lp`; a stage whose optimal vertices break
    one of its half-planes is infeasible (NaN)."""
    A, B, C = _halfplanes(rows, delta)
    y_hi, y_lo, I_lo, I_hi = _extremes(A, B, C)
    ok = np.isfinite(I_lo) & np.isfinite(I_hi) & np.isfinite(y_hi) & (I_lo <= I_hi + _TOL * (1 + np.abs(I_hi)))
    for yv in (y_hi, y_lo):  # the top and bottom vertices must be feasible: else the polygon is empty
        yc = np.nan_to_num(np.clip(yv, I_lo, I_hi))
        f = np.min(np.where(B > 0, (C - A * yc[:, None]) / np.where(B > 0, B, 1.0), np.inf), axis=1)
        g = np.max(np.where(B < 0, (C - A * yc[:, None]) / np.where(B < 0, B, 1.0), -np.inf), axis=1)
        ybad = np.any((B == 0) & (A * yc[:, None] > C + _TOL), axis=1)
        ok &= (f >= g - _TOL * (1 + np.abs(f) + np.abs(g))) & ~ybad
    nan = np.where(ok, 1.0, np.nan)
    with np.errstate(divide="ignore", invalid="ignore"):
        e, d = C / B, -A / B
    upper, lower = _compact(B > 0, e, d, np.inf), _compact(B < 0, e, d, -np.inf)
    return _Lines(upper, lower, (I_lo * nan).tolist(), (I_hi * nan).tolist(), y_hi.tolist(), y_lo.tolist())


def _compact(mask: np.ndarray, e: np.ndarray, d: np.ndarray, fill: float) -> list:
    """Per stage the lines (e, d) where ``mask`` (m, L), as a pair of Python lists padded with
    (``fill``, 0) to the largest count over the stages (the sequential passes read them)."""
    width = max(int(mask.sum(axis=1).max()), 1) if mask.size else 1
    order = np.argsort(~mask, axis=1, kind="stable")[:, :width]
    keep = np.take_along_axis(mask, order, axis=1)
    ee = np.where(keep, np.take_along_axis(e, order, axis=1), fill)
    dd = np.where(keep, np.take_along_axis(d, order, axis=1), 0.0)
    return list(zip(ee.tolist(), dd.tolist()))


def _u_bounds(rows: Rows) -> tuple[list, list]:
    """Per stage the upper bounds u ≤ A − B x (rows with p > 0) and the lower bounds u ≥ A − B x
    (p < 0), as lists of (A, B) = (w/p, r/p)."""
    p = rows.p
    with np.errstate(divide="ignore", invalid="ignore"):
        A, B = rows.w / p, rows.r / p
    return _compact(p < 0, A, B, -np.inf), _compact(p > 0, A, B, np.inf)


def _u_interval(bounds: tuple[list, list], i: int, x: float) -> tuple[float, float]:
    """[u_lo, u_hi] of stage i's rows at ṡ² = x (rows free of u are not checked here)."""
    lo = max([a - b * x for a, b in zip(*bounds[0][i])])
    hi = min([a - b * x for a, b in zip(*bounds[1][i])])
    return lo, hi


def _static_check(rows: Rows, path: Path, x: float, i: int) -> None:
    """Raise :class:`PathInfeasible` at stage i: no u meets its rows at ṡ² = x."""
    over = np.where(rows.kind == 0, rows.w[i] - rows.r[i] * x, np.inf)
    j = int(rows.joint[np.argmin(over)])
    raise PathInfeasible(
        f"the path cannot be run: no feasible speed at stage {i} of {len(path.s)} (s = {path.s[i]:.6g}, "
        f"input t = {path.t[i]:.6g} s), limited by joint {j + 1}",
        i,
        j,
        float(path.t[i]),
    )


def static_overload(
    coef: Coefficients, path: Path, actuators: ActuatorSet, torque_units: Sequence[str] | None = None
) -> None:
    """Raise :class:`PathInfeasible` at the first stage and joint where gravity alone needs more
    than the peak torque, |c_j| > τ_p,j (the arm cannot even hold still there); ``torque_units``:
    each motor's (N·m, N for a linear motor: :func:`pipeline.dce.trajectory.kind_units`)."""
    over = np.abs(coef.c) > actuators.peak_torque
    if over.any():
        i, j = (int(v) for v in np.argwhere(over)[0])
        u = "N*m" if torque_units is None else torque_units[j]
        raise PathInfeasible(
            f"static overload: at stage {i} (s = {path.s[i]:.6g}, input t = {path.t[i]:.6g} s) gravity needs "
            f"{abs(coef.c[i, j]):.6g} {u} of motor {j + 1}, more than its peak torque "
            f"{actuators.peak_torque[j]:.6g} {u}",
            i,
            j,
            float(path.t[i]),
        )


@dataclass(frozen=True)
class Profile:
    """A solved profile: x = ṡ² (M,) [(rad/s)²], u = s̈ (M,) [rad/s²] (u[-1]: the last stage's,
    :func:`solve`), t (M,) [s] and the cycle time [s]."""

    x: np.ndarray
    u: np.ndarray
    t: np.ndarray
    cycle_time: float


def _backward(lines: _Lines, bounds: tuple[list, list], rows: Rows, path: Path, x_end: float) -> tuple[list, list]:
    """The controllable sets K_i = [lo_i, hi_i] (M,) each (module docstring)."""
    M = len(path.s)
    lo, hi = [0.0] * M, [0.0] * M
    u0, u1 = _u_interval(bounds, M - 1, x_end)
    if u0 > u1 + _TOL * (1 + abs(u1)) or x_end > rows.x_max[-1] * (1 + _TOL):
        _static_check(rows, path, x_end, M - 1)
    lo[-1] = hi[-1] = x_end
    I_lo, I_hi, y_hi, y_lo = lines.I_lo, lines.I_hi, lines.y_hi, lines.y_lo
    for i in range(M - 2, -1, -1):
        a, b = max(I_lo[i], lo[i + 1]), min(I_hi[i], hi[i + 1])
        if not a <= b + _TOL * (1 + abs(b)):  # also NaN: the stage alone is infeasible
            _static_check(rows, path, 0.0, i)
        b = max(a, b)
        y = min(max(y_hi[i], a), b)
        top = min([e + d * y for e, d in zip(*lines.upper[i])])
        y = min(max(y_lo[i], a), b)
        bottom = max([e + d * y for e, d in zip(*lines.lower[i])])
        hi[i], lo[i] = top, min(max(bottom, 0.0), top)
    return lo, hi


def _forward(
    bounds: tuple[list, list], rows: Rows, path: Path, K: tuple[list, list], x_start: float
) -> tuple[np.ndarray, np.ndarray]:
    """The greedy profile (x, u) from x_start: the largest u_i keeping x_{i+1} in K_{i+1}."""
    lo, hi = K
    M = len(path.s)
    delta = np.diff(path.s).tolist()
    if x_start > hi[0] * (1 + 1e-9) + 1e-300:
        _static_check(rows, path, x_start, 0)
    x, u = [0.0] * M, [0.0] * M
    x[0] = xi = x_start
    up = bounds[1]
    for i in range(M - 1):
        u_hi = min([a - b * xi for a, b in zip(*up[i])])
        y = min(xi + 2 * delta[i] * u_hi, hi[i + 1])
        y = max(y, lo[i + 1], 0.0)
        u[i] = (y - xi) / (2 * delta[i])
        x[i + 1] = xi = y
    u_lo, u_hi = _u_interval(bounds, M - 1, xi)
    u[-1] = min(max(u[-2], u_lo), u_hi)
    return np.array(x), np.array(u)


def solve(rows: Rows, path: Path, x_start: float, x_end: float) -> Profile:
    """The time-optimal profile under ``rows`` (TOPP-RA, module docstring), from ṡ² = x_start to
    x_end. u[-1] (the last stage, where s̈ is not defined) is the u of U_{M−1}(x_{M−1}) nearest
    the last stage's u[-2]. Raises :class:`PathInfeasible`."""
    delta = np.diff(path.s)
    lines = _stage_lines(rows, delta)
    bounds = _u_bounds(rows)
    K = _backward(lines, bounds, rows, path, x_end)
    x, u = _forward(bounds, rows, path, K, x_start)
    sd = np.sqrt(np.maximum(x, 0.0))
    with np.errstate(divide="ignore"):
        dt = 2 * delta / (sd[:-1] + sd[1:])
    if not np.all(np.isfinite(dt)):
        k = int(np.argmax(~np.isfinite(dt)))
        _static_check(rows, path, 0.0, k)
    t = np.concatenate([[0.0], np.cumsum(dt)])
    return Profile(x, u, t, float(t[-1]))


def retime_profile(
    coef: Coefficients,
    path: Path,
    actuators: ActuatorSet,
    *,
    x_start: float,
    x_end: float,
    acc_limit: np.ndarray | None = None,
    rtol: float = 1e-7,
    torque_units: Sequence[str] | None = None,
) -> tuple[Profile, int, Rows]:
    """The time-optimal profile, the number of tangent iterations (0: every actuator flat) and the
    rows it was solved under:
    exact for flat actuators, the conservative tangent iteration of the module docstring for
    linear ones (stopped when T changes by less than ``rtol`` relative); ``torque_units``: as
    :func:`static_overload`."""
    static_overload(coef, path, actuators, torque_units)
    rows = constraint_rows(coef, path, actuators, acc_limit=acc_limit)
    prof = solve(rows, path, x_start, x_end)
    if np.all(actuators.flat_speed_torque):
        return prof, 0, rows
    cur: tuple[Profile, Rows] | None = None
    x_ref = prof.x
    floor = FLOOR_REL * max(float(prof.x.max()), x_start, x_end)
    for it in range(1, MAX_ITER + 1):
        rows = constraint_rows(coef, path, actuators, acc_limit=acc_limit, tangent=np.maximum(x_ref, floor))
        try:
            new = solve(rows, path, x_start, x_end)
        except PathInfeasible:
            if cur is not None:
                raise
            x_ref = x_ref / 4  # the flat profile's tangents cut too much at low speed: lower them
            continue
        if cur is not None and abs(new.cycle_time - cur[0].cycle_time) <= rtol * new.cycle_time:
            return new, it, rows
        cur, x_ref = (new, rows), new.x
    assert cur is not None
    return cur[0], MAX_ITER, cur[1]


def max_velocity_curve(rows: Rows) -> np.ndarray:
    """(M,) the largest ṡ² of each stage alone, max{x : ∃u, p u + r x ≤ w, 0 ≤ x ≤ x_max}
    [(rad/s)²] (the maximum velocity curve; NaN where no x is feasible)."""
    M = len(rows.x_max)
    one, zero = np.ones((M, 1)), np.zeros((M, 1))
    A = np.concatenate([rows.p, zero, zero], axis=1)
    B = np.concatenate([rows.r, -one, one], axis=1)
    C = np.concatenate([rows.w, zero, rows.x_max[:, None]], axis=1)
    norm = np.hypot(A, B)
    norm = np.where(norm > 0, norm, 1.0)
    return _extremes(A / norm, B / norm, C / norm, top_only=True)[0]


@dataclass(frozen=True)
class Retime:
    """A retimed path (module docstring): M stages, n actuators, SI.

    ``sd``, ``sdd``, ``t`` (M,): ṡ [rad/s], s̈ [rad/s²] (at the last stage: :func:`solve`), time
    [s]; ``qd``, ``qdd`` (M, n); ``torque`` τ_m, ``capacity`` (true speed–torque curve at
    θ̇ = G q̇) [N·m] and ``usage`` |τ_m|/capacity [-] (M, n); ``active_kind`` (M,) index into
    :data:`KINDS` (−1: no constraint of the stage is active: it runs at the speed a later stage
    allows) and ``active_joint`` (M,, 0-based; −1 with it); ``sd_max`` (M,): the maximum velocity
    curve [rad/s]. ``uniform_scale``: the largest feasible time scale of ``check``'s feasible set
    for the input (NaN: none); ``rms``: the RMS motor torque of the retimed cycle [N·m]."""

    robot: Robot
    actuators: ActuatorSet
    path: Path
    sd: np.ndarray
    sdd: np.ndarray
    t: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    torque: np.ndarray
    capacity: np.ndarray
    usage: np.ndarray
    active_kind: np.ndarray
    active_joint: np.ndarray
    sd_max: np.ndarray
    input_duration: float
    uniform_scale: float
    iterations: int
    payload: float = 0.0

    @property
    def cycle_time(self) -> float:
        """The time-optimal cycle time [s]."""
        return float(self.t[-1])

    @property
    def uniform_cycle_time(self) -> float:
        """The input duration / the largest feasible uniform time scale [s] (NaN: none)."""
        return self.input_duration / self.uniform_scale if self.uniform_scale > 0 else float("nan")

    @property
    def rms(self) -> np.ndarray:
        return rms_torque(self.t, self.torque)

    def limiting(self) -> list[dict]:
        """The active constraints: kind, joint (1-based) and how many stages, most stages first."""
        on = self.active_kind >= 0
        keys, counts = np.unique(
            np.column_stack([self.active_kind[on], self.active_joint[on]]), axis=0, return_counts=True
        )
        order = np.argsort(-counts, kind="stable")
        return [{"kind": KINDS[keys[k][0]], "joint": int(keys[k][1]) + 1, "stages": int(counts[k])} for k in order]

    def summary(self) -> dict:
        """The result as plain values, SI: cycle_time, input_duration, uniform_cycle_time (input
        duration / largest feasible s of ``check``), limiting constraints, RMS torques, thermal;
        ``units``: each joint's and motor's (:func:`pipeline.dce.trajectory.kind_units`: RMS torque
        of motor j in ``units["torque"][j]``; ``path_length``, the arc length of q, in the
        ``position`` units, rad and m added where they are mixed)."""
        cont = self.actuators.continuous_torque
        rms = self.rms
        thermal = None
        if np.isfinite(cont).any():
            usage = rms / cont
            thermal = {"ok": bool(np.all(usage[np.isfinite(usage)] <= 1.0)), "continuous": cont, "usage": usage}
        flat = self.actuators.flat_speed_torque
        uniform = self.uniform_cycle_time
        return {
            "robot": self.robot.name,
            "actuator_set": self.actuators.name,
            "payload": self.payload,
            "stages": len(self.t),
            "path_length": float(self.path.s[-1]),
            "speed_torque": "flat" if flat.all() else ("linear" if not flat.any() else "mixed"),
            "tangent_iterations": self.iterations,
            "cycle_time": self.cycle_time,
            "input_duration": self.input_duration,
            "uniform_time_scale": None if np.isnan(self.uniform_scale) else float(self.uniform_scale),
            "uniform_cycle_time": None if np.isnan(uniform) else float(uniform),
            "usage_max": float(np.max(self.usage)),
            "limiting": self.limiting(),
            "rms_torque": rms,
            "thermal": thermal,
            "units": tr.kind_units(self.robot),
        }


def _active(rows: Rows, prof: Profile) -> tuple[np.ndarray, np.ndarray]:
    """(kind, joint) (M,) each of the tightest row at each stage of ``prof`` (the rows it was
    solved under; :data:`KINDS` index, 0-based joint), or of the speed bound x ≤ x_max; (−1, −1)
    where no margin is below 1e-6 (the stage runs at the speed a later stage allows)."""
    slack = (rows.w - rows.p * prof.u[:, None] - rows.r * prof.x[:, None]) / rows.scale
    at = np.argmin(slack, axis=1)
    least = slack[np.arange(len(at)), at]
    kind, joint = rows.kind[at], rows.joint[at]
    speed = prof.x >= rows.x_max * (1 - 1e-6)
    on = least <= 1e-6
    return np.where(speed, -2, np.where(on, kind, -1)), np.where(speed | on, joint, -1)


def stage_values(
    coef: Coefficients, path: Path, actuators: ActuatorSet, prof: Profile, rows: Rows, robot: Robot
) -> dict:
    """q̇, q̈, τ_m, capacity, usage and the active constraint at every stage of ``prof``."""
    sd = np.sqrt(np.maximum(prof.x, 0.0))
    qd = path.dq * sd[:, None]
    qdd = path.dq * prof.u[:, None] + path.ddq * prof.x[:, None]
    torque = coef.a * prof.u[:, None] + coef.b * prof.x[:, None] + coef.c
    cap = torque_capacity(actuators.peak_torque, actuators.max_speed, qd @ robot.transmission.T,
                          actuators.flat_speed_torque)  # fmt: skip
    usage = torque_usage(torque, cap)
    kind, joint = _active(rows, prof)
    speed = kind == -2  # the speed bound: its kind and joint from x_max
    kind = np.where(speed, coef.x_max_kind, kind)
    joint = np.where(speed, coef.x_max_joint, joint)
    return {"sd": sd, "qd": qd, "qdd": qdd, "torque": torque, "capacity": cap, "usage": usage,
            "active_kind": kind, "active_joint": joint}  # fmt: skip


def uniform_scale(robot: Robot, samples: tr.Samples, actuators: ActuatorSet, payload: float) -> float:
    """The largest feasible time scale of ``check``'s feasible set S for the input (NaN: S is
    empty; inf: unbounded)."""
    comps = tr.check(robot, samples, [actuators], payload=payload).sets[0].time_scale.components
    return float(comps[:, 1].max()) if len(comps) else float("nan")


@dataclass(frozen=True)
class Options:
    """How to retime: ``stages`` (≥ 3), ``payload`` [kg], ``acc_limit`` (n,) [rad/s²] or None,
    boundary velocities (n,) [rad/s] (None: rest), ``rtol`` of the tangent iteration."""

    stages: int = 1000
    payload: float = 0.0
    acc_limit: np.ndarray | None = None
    start_velocity: np.ndarray | None = None
    end_velocity: np.ndarray | None = None
    rtol: float = 1e-7


def retime(
    robot: Robot, samples: tr.Samples, actuators: ActuatorSet, options: Options, source: str = "trajectory"
) -> Retime:
    """Retime the path of ``samples`` (:func:`pipeline.dce.trajectory.prepare`d; its q̇ and q̈
    enter only ``uniform_scale``, ``check`` of the input) for ``actuators`` (module docstring).
    Raises :class:`PathInfeasible`."""
    o = options
    path = path_stages(samples.t, samples.q, o.stages, o.start_velocity, o.end_velocity, source=source)
    coef = coefficients(robot, path, actuators, payload=o.payload)
    x0 = float(np.sum(np.zeros(robot.n) if o.start_velocity is None else np.square(o.start_velocity)))
    x1 = float(np.sum(np.zeros(robot.n) if o.end_velocity is None else np.square(o.end_velocity)))
    prof, iterations, rows = retime_profile(
        coef, path, actuators, x_start=x0, x_end=x1, acc_limit=o.acc_limit, rtol=o.rtol,
        torque_units=tr.kind_units(robot)["torque"],
    )  # fmt: skip
    mvc = max_velocity_curve(rows)
    vals = stage_values(coef, path, actuators, prof, rows, robot)
    scale = uniform_scale(robot, samples, actuators, o.payload)
    return Retime(
        robot, actuators, path, sd=vals.pop("sd"), sdd=prof.u, t=prof.t, **vals, sd_max=np.sqrt(mvc),
        input_duration=float(samples.t[-1] - samples.t[0]), uniform_scale=scale, iterations=iterations,
        payload=float(o.payload),
    )  # fmt: skip


def _vector(v: np.ndarray | None, n: int, key: str, source: str, *, positive: bool = False) -> np.ndarray | None:
    """(n,) finite floats (> 0 with ``positive``; inf allowed there: no limit), or None."""
    if v is None:
        return None
    a = np.asarray(v, dtype=float).reshape(-1)
    good = a.shape == (n,) and not np.isnan(a).any() and (np.all(a > 0) if positive else np.all(np.isfinite(a)))
    if not good:
        what = "positive numbers (inf: no limit)" if positive else "finite numbers"
        raise InputError(f"expected {n} {what}, got {np.asarray(v).tolist()}", source, key)
    return a


def retime_trajectory(
    robot: Robot,
    t: np.ndarray,
    q: np.ndarray,
    qd: np.ndarray | None,
    qdd: np.ndarray | None,
    actuators: ActuatorSet,
    options: Options,
    *,
    source: str = "trajectory",
) -> Retime:
    """Validate and retime samples t (N,) [s], q (N, n): bad input raises :class:`InputError`
    (naming ``source``), as ``check`` does (:func:`pipeline.dce.trajectory.prepare`); the boundary
    velocities default to the input's qd at its ends when given, else rest. The given qd, qdd
    [rad/s, rad/s²] enter only the uniform-scaling comparison (``check`` of the input reads them);
    the path is the clamped spline of q. Raises :class:`PathInfeasible` when the path cannot be run."""
    o = options
    n = robot.n
    if not (isinstance(o.stages, (int, np.integer)) and o.stages >= 3):
        raise InputError(f"expected an integer number of stages >= 3, got {o.stages!r}", "--samples")
    tr.checked_payload(o.payload, "--payload")
    acc = _vector(o.acc_limit, n, "acc_limit", "--acc-limit", positive=True)
    v0 = _vector(o.start_velocity, n, "start_velocity", source)
    v1 = _vector(o.end_velocity, n, "end_velocity", source)
    if qd is not None:
        qd = np.asarray(qd, dtype=float)
        tr.prepare(robot, t, q, qd, qdd, source=source)  # the shape and NaN checks of the given qd, qdd
        v0 = qd[0] if v0 is None else v0
        v1 = qd[-1] if v1 is None else v1
    v0 = np.zeros(n) if v0 is None else v0
    v1 = np.zeros(n) if v1 is None else v1
    samples = tr.prepare(robot, t, q, qd, qdd, start_velocity=v0, end_velocity=v1, source=source)
    opts = Options(o.stages, float(o.payload), acc, v0, v1, o.rtol)
    return retime(robot, samples, actuators, opts, source=source)
