"""The Dynamic Capability Curve (seed 000 §2, eqs. 10–11, Fig. 4).

At zero velocity the DCE are 2n half-planes in the positive quadrant (eq. 10)

    a_k x + b_k y <= t_k,    k = 0 … 2n−1,    x, y >= 0,

with x = ‖v̇‖ (m/s²), y = ‖ω̇‖ (rad/s²), (a_k, b_k) = (‖E_v,k‖, ‖E_ω,k‖) >= 0 (eq. 11) and t_k the
gravity-shifted torque margin (N·m). Row k < n is the upper bound of actuator k, row k >= n the
lower bound of actuator k − n. The curve is the lower-left envelope of these lines: a convex,
piecewise-linear path from (0, y_b) to (x_b, 0), each segment limited by one row. The same code
serves force capability (x = ‖F‖ in N, y = ‖M‖ in N·m), hence the generic names x, y.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Curve:
    """Dynamic Capability Curves of a batch of N configurations with 2n rows.

    Sizes are fixed by n so that batches concatenate: K = 2n + 1 vertices, S = 2n segments
    (each row limits at most one segment). Padding is NaN for floats and -1 for row indices.

    A configuration is one of:

    - *infeasible* (some t_k <= 0, or a non-finite input): intercepts 0, rows -1, one vertex
      (0, 0), no segment;
    - *regular* (feasible, both columns non-zero): vertices from (0, y_b) to (x_b, 0), at least
      one segment;
    - *one-sided* (feasible, one column all zero, e.g. no angular task dims, s = 0): that
      intercept is NaN (unbounded), its row -1, one vertex on the other axis, no segment;
    - feasible with both columns zero (singular E): both intercepts NaN, no vertex.

    "Column all zero" includes columns so small that t/a (or t/b) overflows. NaN intercepts take
    precedence over the 0 of infeasibility (they describe the structure, not the gravity load).

    A vertical segment (limiting row with b_k = 0) has ``seg_m = -inf`` and ``seg_c = NaN``; it
    bounds nothing in y and contributes no area. A horizontal one (a_k = 0) has ``seg_m = 0``.
    A nearly vertical one may have ``seg_m = -inf`` by overflow, with a finite ``seg_c``.
    Ties (duplicate rows, several lines through a vertex) are resolved to the true envelope and
    never produce zero-length segments. Results are accurate to ~``rtol`` while the ratios t/a
    and t/b are normal floats; beyond that they are rounded, never NaN.
    """

    x_intercept: np.ndarray  # (N,) x_b = min_{a_k>0} t_k / a_k
    y_intercept: np.ndarray  # (N,) y_b = min_{b_k>0} t_k / b_k
    x_row: np.ndarray  # (N,) int, row limiting x_b (last segment's row)
    y_row: np.ndarray  # (N,) int, row limiting y_b (first segment's row)
    feasible: np.ndarray  # (N,) bool, all t_k > 0
    vertices: np.ndarray  # (N, K, 2), ordered from (0, y_b) to (x_b, 0)
    n_vertices: np.ndarray  # (N,) int
    seg_x0: np.ndarray  # (N, S)
    seg_y0: np.ndarray  # (N, S)
    seg_x1: np.ndarray  # (N, S), seg_x1 >= seg_x0
    seg_y1: np.ndarray  # (N, S), seg_y1 <= seg_y0
    seg_m: np.ndarray  # (N, S) slope dy/dx = −a_k / b_k of the limiting row's line
    seg_c: np.ndarray  # (N, S) y-intercept t_k / b_k of that line
    seg_row: np.ndarray  # (N, S) int limiting row of each segment
    n_segments: np.ndarray  # (N,) int
    n_actuators: int  # n

    @property
    def seg_actuator(self) -> np.ndarray:
        """(N, S) int: 0-based actuator of each segment's limiting row (row mod n), -1 padded."""
        return np.where(self.seg_row >= 0, self.seg_row % self.n_actuators, -1)

    @property
    def seg_bound(self) -> np.ndarray:
        """(N, S) str: ``"upper"`` (row < n) or ``"lower"`` bound of each segment, ``""`` padded."""
        upper = np.where(self.seg_row < self.n_actuators, "upper", "lower")
        return np.where(self.seg_row >= 0, upper, "")


def capability_curve(
    a: np.ndarray, b: np.ndarray, t: np.ndarray, *, rtol: float = 1e-12
) -> Curve:
    """Lower-left envelope of the half-planes a_k x + b_k y <= t_k in the positive quadrant.

    Seed 000 eq. (10)–(11). The boundary is walked in coordinates normalised so that the
    intercepts are 1 and every row reads A_k X + B_k Y <= 1 with A_k, B_k in [0, 1]
    (X = x / x_b, Y = y / y_b), which makes the tolerances scale-free. From (0, 1) on the row
    minimising t/b, the walk moves along the current row k in direction d = (B_k, −A_k); a row j
    with den_j = A_j B_k − B_j A_k > rtol becomes tight after s_j = slack_j / den_j, the x axis
    after Y / A_k. The smallest s wins; ties go to the axis, else to the row of smallest normal
    angle atan2(B_j, A_j) (the steepest line, i.e. the true envelope past the vertex). The
    normal angle strictly decreases, so the walk takes at most 2n steps. Steps shorter than
    ``rtol`` are not recorded, so every segment has positive length.

    Args:
        a: (N, 2n) coefficients of x, >= 0 (e.g. ‖E_v,k‖ in N·m/(m/s²)).
        b: (N, 2n) coefficients of y, >= 0 (e.g. ‖E_ω,k‖ in N·m/(rad/s²)).
        t: (N, 2n) right-hand sides, N·m.
        rtol: relative tolerance for ties and zero-length steps.

    Returns:
        The curves, see :class:`Curve`. Never raises on finite non-negative input and never
        emits NaN outside the documented padding.

    Raises:
        ValueError: if shapes differ, the row count is not even and positive, or some a or b
            is negative (row norms cannot be).
    """
    a, b, t = (np.asarray(v, dtype=float) for v in (a, b, t))
    if a.ndim != 2 or a.shape != b.shape or a.shape != t.shape or a.shape[1] % 2 or not a.shape[1]:
        raise ValueError(f"a, b, t must share a shape (N, 2n), got {a.shape}, {b.shape}, {t.shape}")
    if np.any(a < 0) or np.any(b < 0):
        raise ValueError("a and b are row norms and must be >= 0")
    N, M = a.shape
    n = M // 2
    K, S = M + 1, M

    finite = np.all(np.isfinite(a) & np.isfinite(b) & np.isfinite(t), axis=1)
    feasible = finite & np.all(t > 0, axis=1)
    x_zero = np.all(a == 0, axis=1)
    y_zero = np.all(b == 0, axis=1)
    a = np.where(feasible[:, None], a, 0.0)
    b = np.where(feasible[:, None], b, 0.0)
    t = np.where(feasible[:, None], t, 1.0)
    with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
        x_b = np.min(np.where(a > 0, t / a, np.inf), axis=1)
        y_b = np.min(np.where(b > 0, t / b, np.inf), axis=1)
    has_x = feasible & np.isfinite(x_b)
    has_y = feasible & np.isfinite(y_b)

    x_intercept = np.where(has_x, x_b, np.where(x_zero | feasible, np.nan, 0.0))
    y_intercept = np.where(has_y, y_b, np.where(y_zero | feasible, np.nan, 0.0))
    x_row = np.full(N, -1)
    y_row = np.full(N, -1)
    vertices = np.full((N, K, 2), np.nan)
    n_vertices = np.zeros(N, dtype=int)
    seg = np.full((4, N, S), np.nan)  # x0, y0, x1, y1
    seg_row = np.full((N, S), -1)
    n_segments = np.zeros(N, dtype=int)

    vertices[~feasible, 0] = 0.0
    n_vertices[~feasible] = 1
    only_x = has_x & ~has_y
    only_y = has_y & ~has_x
    with np.errstate(divide="ignore", over="ignore"):
        x_row[only_x] = np.argmin(np.where(a > 0, t / a, np.inf)[only_x], axis=1)
        y_row[only_y] = np.argmin(np.where(b > 0, t / b, np.inf)[only_y], axis=1)
    vertices[only_x, 0] = np.stack([x_b[only_x], np.zeros(only_x.sum())], axis=1)
    vertices[only_y, 0] = np.stack([np.zeros(only_y.sum()), y_b[only_y]], axis=1)
    n_vertices[only_x | only_y] = 1

    idx = np.flatnonzero(has_x & has_y)
    if idx.size:
        xb, yb = x_b[idx, None], y_b[idx, None]
        verts, segs, rows, nseg = _walk(_normalise(a[idx], t[idx]), _normalise(b[idx], t[idx]), rtol)
        scale = np.concatenate([xb, yb], axis=1)
        vertices[idx] = verts * scale[:, None, :]
        seg[:, idx] = segs * np.stack([xb, yb, xb, yb])
        seg_row[idx] = rows
        n_segments[idx] = nseg
        n_vertices[idx] = nseg + 1
        y_row[idx] = rows[:, 0]
        x_row[idx] = rows[np.arange(idx.size), np.maximum(nseg - 1, 0)]

    valid = seg_row >= 0
    r = np.maximum(seg_row, 0)
    a_s = np.take_along_axis(a, r, axis=1)
    b_s = np.take_along_axis(b, r, axis=1)
    t_s = np.take_along_axis(t, r, axis=1)
    with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
        seg_m = np.where(b_s > 0, np.where(a_s > 0, -a_s / b_s, 0.0), -np.inf)
        seg_c = np.where(b_s > 0, t_s / b_s, np.nan)
    return Curve(
        x_intercept=x_intercept,
        y_intercept=y_intercept,
        x_row=x_row,
        y_row=y_row,
        feasible=feasible,
        vertices=vertices,
        n_vertices=n_vertices,
        seg_x0=seg[0],
        seg_y0=seg[1],
        seg_x1=seg[2],
        seg_y1=seg[3],
        seg_m=np.where(valid, seg_m, np.nan),
        seg_c=np.where(valid, seg_c, np.nan),
        seg_row=seg_row,
        n_segments=n_segments,
        n_actuators=n,
    )


def _normalise(c: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(R, M) c_k x_b / t_k = (c_k / t_k) / max_j (c_j / t_j), in [0, 1], free of overflow.

    The ratios are formed as mantissas and exponents (frexp), so that neither c/t nor x_b may
    overflow or underflow on the way; only negligible rows underflow to 0.
    """
    mc, ec = np.frexp(c)
    mt, et = np.frexp(t)
    m, e = mc / mt, ec - et
    with np.errstate(divide="ignore"):
        key = np.where(m > 0, e + np.log2(m), -np.inf)
    j = np.argmax(key, axis=1)[:, None]
    ratio = m / np.take_along_axis(m, j, axis=1)
    return np.where(c > 0, np.ldexp(ratio, e - np.take_along_axis(e, j, axis=1)), 0.0)


def _walk(
    A: np.ndarray, B: np.ndarray, rtol: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Walk the normalised envelope A X + B Y <= 1 from (0, 1) to (1, 0).

    Args:
        A, B: (R, M) normalised coefficients in [0, 1]; max A = max B = 1 in each config.
        rtol: tie and zero-length tolerance (normalised units).

    Returns:
        vertices (R, M+1, 2), segments (4, R, M) as x0, y0, x1, y1, rows (R, M), counts (R,).
    """
    R, M = A.shape
    ar = np.arange(R)
    theta = np.arctan2(B, A)
    cur = np.argmin(np.where(B >= 1.0 - rtol, theta, np.inf), axis=1)
    X, Y = np.zeros(R), np.ones(R)
    verts = np.full((R, M + 1, 2), np.nan)
    verts[:, 0] = (0.0, 1.0)
    segs = np.full((4, R, M), np.nan)
    rows = np.full((R, M), -1)
    nseg = np.zeros(R, dtype=int)
    active = np.ones(R, dtype=bool)
    for _ in range(M + 1):
        ia = np.flatnonzero(active)
        if not ia.size:
            break
        k = cur[ia]
        ak, bk = A[ia, k], B[ia, k]
        x, y = X[ia], Y[ia]
        slack = np.maximum(1.0 - A[ia] * x[:, None] - B[ia] * y[:, None], 0.0)
        den = A[ia] * bk[:, None] - B[ia] * ak[:, None]
        binds = den > rtol
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            s_row = np.where(binds, slack / den, np.inf)
            s_axis = np.where(ak > 0, y / ak, np.inf)
        s_min = s_row.min(axis=1)
        stop = s_axis <= s_min + rtol
        tied = binds & (s_row <= (s_min + rtol)[:, None])
        nxt = np.argmin(np.where(tied, theta[ia], np.inf), axis=1)
        step = np.where(stop, s_axis, s_min)
        with np.errstate(invalid="ignore", over="ignore"):
            x_new = np.minimum(x + step * bk, 1.0)
            y_new = np.where(stop, 0.0, np.maximum(y - step * ak, 0.0))
        emit = np.hypot(x_new - x, y_new - y) > rtol
        e, j = ia[emit], nseg[ia[emit]]
        segs[:, e, j] = np.stack([x[emit], y[emit], x_new[emit], y_new[emit]])
        rows[e, j] = k[emit]
        verts[e, j + 1] = np.stack([x_new[emit], y_new[emit]], axis=1)
        nseg[e] += 1
        X[ia], Y[ia] = np.where(emit, x_new, x), np.where(emit, y_new, y)
        cur[ia] = np.where(stop, k, nxt)
        active[ia[stop]] = False
    # Snap the end onto the axis intercept (1, 0), exact by definition of x_b.
    last = nseg > 0
    verts[ar[last], nseg[last]] = (1.0, 0.0)
    segs[2, ar[last], nseg[last] - 1] = 1.0
    segs[3, ar[last], nseg[last] - 1] = 0.0
    return verts, segs, rows, nseg
