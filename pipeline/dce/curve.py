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
from typing import NamedTuple

import numpy as np

from pipeline.errors import InputError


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


def capability_curve(a: np.ndarray, b: np.ndarray, t: np.ndarray, *, rtol: float = 1e-12) -> Curve:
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
        InputError: (a ValueError) if shapes differ, the row count is not even and positive, some
            a or b is negative (row norms cannot be), or rtol < 0 (the walk must end).
    """
    a, b, t = (np.asarray(v, dtype=float) for v in (a, b, t))
    if a.ndim != 2 or a.shape != b.shape or a.shape != t.shape or a.shape[1] % 2 or not a.shape[1]:
        raise InputError(f"expected a, b, t of one shape (N, 2n), got {a.shape}, {b.shape}, {t.shape}", key="a, b, t")
    if not rtol >= 0:
        raise InputError(f"expected a tolerance >= 0, got {rtol!r}", key="rtol")
    N, M = a.shape
    K, S = M + 1, M
    # The float outputs are disjoint views of one NaN-filled allocation (their padding).
    flt = np.full(N * (2 * K + 6 * S), np.nan)
    seg = flt[2 * K * N : (2 * K + 4 * S) * N].reshape(4, N, S)  # x0, y0, x1, y1
    seg_m, seg_c = flt[(2 * K + 4 * S) * N :].reshape(2, N, S)
    curve = Curve(
        x_intercept=np.empty(N),
        y_intercept=np.empty(N),
        x_row=np.full(N, -1),
        y_row=np.full(N, -1),
        feasible=np.empty(N, dtype=bool),
        vertices=flt[: 2 * K * N].reshape(N, K, 2),
        n_vertices=np.zeros(N, dtype=int),
        seg_x0=seg[0],
        seg_y0=seg[1],
        seg_x1=seg[2],
        seg_y1=seg[3],
        seg_m=seg_m,
        seg_c=seg_c,
        seg_row=np.full((N, S), -1),
        n_segments=np.zeros(N, dtype=int),
        n_actuators=M // 2,
    )
    for lo in range(0, N, _BLOCK):
        hi = min(lo + _BLOCK, N)
        _fill(curve, lo, a[lo:hi], b[lo:hi], t[lo:hi], rtol)
    return curve


# Configurations per block: the (2n, block) work arrays of a block stay in the CPU caches.
_BLOCK = 8192


class _Ends(NamedTuple):
    """The per-configuration ends of a block's curves, (N,) each, and the ratios t_k / a_k,
    t_k / b_k, (M, N), that give them."""

    feasible: np.ndarray
    x_b: np.ndarray  # min_k t_k / a_k [the unit of t / a]
    y_b: np.ndarray
    has_x: np.ndarray  # feasible with a finite intercept
    has_y: np.ndarray
    x_zero: np.ndarray  # column of a all zero
    y_zero: np.ndarray
    qa: np.ndarray
    qb: np.ndarray


def _fill(curve: Curve, lo: int, a: np.ndarray, b: np.ndarray, t: np.ndarray, rtol: float) -> None:
    """Compute configurations lo … lo + N − 1 of ``curve`` (NaN / −1 / 0 initialised) in place.

    The work is done rows-first, on (M, N) C-contiguous copies of a, b, t: every reduction over
    the M = 2n rows is then an element-wise operation between N-vectors.
    """
    aT, bT, tT = _rows_first(a, b, t)
    ends = _ends(aT, bT, tT)
    _write_ends(curve, lo, ends)
    idx = np.flatnonzero(ends.has_x & ends.has_y)
    if idx.size:
        _write_walk(curve, lo, idx, aT, bT, tT, ends=ends, rtol=rtol)


def _rows_first(a: np.ndarray, b: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(M, N) C-contiguous copies of the (N, M) a, b, t, −0.0 made +0.0; a, b checked >= 0."""
    N, M = a.shape
    # Adding 0.0 maps -0.0 to +0.0, so that t / a = +inf where a = 0.
    aT, bT, tT = (np.add(v.T, 0.0, out=np.empty((M, N))) for v in (a, b, t))
    if (np.fmin.reduce(aT, axis=0) < 0).any() or (np.fmin.reduce(bT, axis=0) < 0).any():
        raise InputError("expected row norms >= 0 (some a or b is negative)", key="a, b")
    return aT, bT, tT


def _ends(aT: np.ndarray, bT: np.ndarray, tT: np.ndarray) -> _Ends:
    """Feasibility and intercepts of each column; an infeasible column's a, b, t are set to 0, 0, 1
    in place (so that the ratios stay finite)."""
    # Maxima propagate NaN, so with a, b >= 0: finite and all > 0 <=> min > 0 and max < inf.
    a_max, b_max = np.maximum.reduce(aT, axis=0), np.maximum.reduce(bT, axis=0)
    feasible = (a_max < np.inf) & (b_max < np.inf)
    feasible &= (np.minimum.reduce(tT, axis=0) > 0) & (np.maximum.reduce(tT, axis=0) < np.inf)
    x_zero, y_zero = a_max == 0, b_max == 0  # column all zero (False if some NaN)
    if not feasible.all():
        aT[:, ~feasible] = 0.0
        bT[:, ~feasible] = 0.0
        tT[:, ~feasible] = 1.0
    with np.errstate(divide="ignore", over="ignore"):
        qa = tT / aT  # t_k / a_k, +inf where a_k = 0 (t_k > 0 from here on)
        qb = tT / bT
    x_b = np.minimum.reduce(qa, axis=0)
    y_b = np.minimum.reduce(qb, axis=0)
    has_x = feasible & np.isfinite(x_b)
    has_y = feasible & np.isfinite(y_b)
    return _Ends(feasible, x_b, y_b, has_x, has_y, x_zero, y_zero, qa, qb)


def _write_ends(curve: Curve, lo: int, e: _Ends) -> None:
    """Write feasibility and intercepts of the block at ``lo``, and the one-vertex curves of the
    infeasible configurations and of those with one intercept only."""
    feasible, has_x, has_y = e.feasible, e.has_x, e.has_y
    hi = lo + feasible.size
    curve.feasible[lo:hi] = feasible
    curve.x_intercept[lo:hi] = np.where(has_x, e.x_b, np.where(e.x_zero | feasible, np.nan, 0.0))
    curve.y_intercept[lo:hi] = np.where(has_y, e.y_b, np.where(e.y_zero | feasible, np.nan, 0.0))
    vertices = curve.vertices[lo:hi]
    n_vertices = curve.n_vertices[lo:hi]
    vertices[~feasible, 0] = 0.0
    n_vertices[~feasible] = 1
    only_x = has_x & ~has_y
    only_y = has_y & ~has_x
    if only_x.any():
        curve.x_row[lo:hi][only_x] = np.argmin(e.qa[:, only_x], axis=0)
        vertices[only_x, 0, 0] = e.x_b[only_x]
        vertices[only_x, 0, 1] = 0.0
    if only_y.any():
        curve.y_row[lo:hi][only_y] = np.argmin(e.qb[:, only_y], axis=0)
        vertices[only_y, 0, 0] = 0.0
        vertices[only_y, 0, 1] = e.y_b[only_y]
    n_vertices[only_x | only_y] = 1


def _write_walk(
    curve: Curve,
    lo: int,
    idx: np.ndarray,
    aT: np.ndarray,
    bT: np.ndarray,
    tT: np.ndarray,
    *,
    ends: _Ends,
    rtol: float,
) -> None:
    """Walk the curves of the block's columns ``idx`` (both intercepts finite) and scatter their
    vertices, segments and limiting rows into the block at ``lo``."""
    N = aT.shape[1]
    hi = lo + N
    K, S = aT.shape[0] + 1, aT.shape[0]
    if idx.size < N:
        aT, bT, tT = (np.take(v, idx, axis=1) for v in (aT, bT, tT))
    xb, yb = ends.x_b[idx], ends.y_b[idx]
    cfg, j, k, x0, y0, x1, y1, nseg = _walk(_normalise(aT, tT), _normalise(bT, tT), rtol)
    # rtol >= 0 (checked above): the normal angle strictly decreases, so j < S = 2n steps.
    # Scatter the walk's records through flat indices: segment j of configuration idx[cfg],
    # limited by row k, runs from vertex j = (x0, y0) to vertex j + 1 = (x1, y1) (scaled by
    # the intercepts).
    c = idx[cfg]
    xs, ys = xb[cfg], yb[cfg]
    vflat = curve.vertices[lo:hi].reshape(-1)
    vflat[2 * K * idx] = 0.0 * xb
    vflat[2 * K * idx + 1] = 1.0 * yb
    v1 = 2 * (K * c + j + 1)
    x1, y1 = x1 * xs, y1 * ys
    vflat[v1] = x1
    vflat[v1 + 1] = y1
    s = S * c + j
    for name, v in (("seg_x0", x0 * xs), ("seg_y0", y0 * ys), ("seg_x1", x1), ("seg_y1", y1)):
        getattr(curve, name)[lo:hi].reshape(-1)[s] = v
    curve.seg_row[lo:hi].reshape(-1)[s] = k
    curve.n_segments[lo + idx] = nseg
    curve.n_vertices[lo:hi][idx] = nseg + 1
    first = j == 0
    curve.y_row[lo:hi][c[first]] = k[first]
    last = j == nseg[cfg] - 1
    curve.x_row[lo:hi][c[last]] = k[last]
    # Line of each segment's limiting row, y = m x + c.
    a_s, b_s, t_s = (v.reshape(-1)[idx.size * k + cfg] for v in (aT, bT, tT))
    with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
        curve.seg_m[lo:hi].reshape(-1)[s] = np.where(b_s > 0, np.where(a_s > 0, -a_s / b_s, 0.0), -np.inf)
        curve.seg_c[lo:hi].reshape(-1)[s] = np.where(b_s > 0, t_s / b_s, np.nan)


_TINY = 2.0 * np.finfo(float).tiny  # ratios at least this large are safely normal floats
_HUGE = 0.25 * np.finfo(float).max


def _count(mask: np.ndarray) -> np.ndarray:
    """(R,) number of True per column of a (M, R) mask."""
    return np.add.reduce(mask, axis=0, dtype=np.int8 if mask.shape[0] < 127 else np.intp)


def _normalise(c: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(M, R) c_k x_b / t_k = (c_k / t_k) / max_j (c_j / t_j), in [0, 1], free of overflow.

    Rows-first: c, t are (M, R), one configuration per column, t > 0, c >= 0 (no -0.0).
    Where all ratios r_k = c_k / t_k and r_k / max_j r_j are normal floats, the two divisions
    are exact scalings of the mantissa quotients and give bit for bit the result of the
    mantissa–exponent form (:func:`_normalise_exact`); configurations where some ratio leaves
    the normal range, or where the maximum is nearly tied (within 1e-9) by a distinct ratio
    (that form may then take the other one as the maximum), go through that form.
    """
    with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
        r = c / t
        r_max = np.maximum.reduce(r, axis=0)
        out = r / r_max
        low = _TINY * np.maximum(2.0, 2.0 / r_max)  # out >= low => r, out >= 2 tiny (r ~ out r_max)
    ok = _count(out < low) == _count(c == 0)  # only the zeros are small
    ok &= _count(out >= 1.0 - 1e-9) == _count(r == r_max)  # no near tie of the maximum
    ok &= (r_max > 0) & (r_max < _HUGE)
    bad = np.flatnonzero(~ok)
    if bad.size:
        out[:, bad] = _normalise_exact(c[:, bad].T, t[:, bad].T).T
    return out


def _normalise_exact(c: np.ndarray, t: np.ndarray) -> np.ndarray:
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


def _pick(mask: np.ndarray, A: np.ndarray, B: np.ndarray, need: np.ndarray | None = None) -> np.ndarray:
    """(R,) per column of mask (M, R), the flagged row of smallest normal angle atan2(B, A),
    the first one on ties; 0 if none is flagged.

    The arctangent is only evaluated for columns with several flagged rows that are not all
    equal (duplicate rows share the angle, so the first one wins); ``need`` (R,) bool, if
    given, restricts which columns matter at all.
    """
    M, R = mask.shape
    dt = np.int8 if M < 127 else np.intp
    rank = np.arange(1, M + 1, dtype=dt)[:, None]
    first = M - np.maximum.reduce(mask * (M + 1 - rank), axis=0).astype(np.intp)
    count = _count(mask)
    multi = count != 1
    if need is not None:
        multi &= need
    cols = np.flatnonzero(multi)
    if not cols.size:
        return first
    n_c = count[cols]
    first[cols[n_c == 0]] = 0
    two = cols[n_c == 2]
    if two.size:
        last = np.maximum.reduce(mask[:, two] * rank, axis=0).astype(np.intp) - 1
        f = first[two]
        same = (A[f, two] == A[last, two]) & (B[f, two] == B[last, two])
        cols = np.concatenate([cols[n_c > 2], two[~same]])
    else:
        cols = cols[n_c > 2]
    if cols.size:
        theta = np.arctan2(B[:, cols], A[:, cols])
        first[cols] = np.argmin(np.where(mask[:, cols], theta, np.inf), axis=0)
    return first


def _walk(
    A: np.ndarray, B: np.ndarray, rtol: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Walk the normalised envelope A X + B Y <= 1 from (0, 1) to (1, 0).

    Per step, for the configurations still walking (current row k, position (X, Y)):

        slack_j = max(1 − A_j X − B_j Y, 0),   den_j = A_j B_k − B_j A_k,
        s_j = slack_j / den_j if den_j > rtol else +inf,   s_axis = Y / A_k (+inf if A_k = 0),

    the step is s_axis if s_axis <= min_j s_j + rtol (the walk ends on the x axis), else
    min_j s_j, and the next row is the tied row (s_j <= min s + rtol) of smallest normal angle.
    The walk starts on the row of smallest normal angle among those with B_k >= 1 − rtol.
    Configurations leave the arrays as they reach the axis.

    Args:
        A, B: (M, R) normalised coefficients in [0, 1], one configuration per column
            (rows-first); max A = max B = 1 in each configuration.
        rtol: tie and zero-length tolerance (normalised units).

    Returns:
        One record per segment, as arrays cfg (column), j (segment number), k (limiting row),
        (x0, y0) and (x1, y1), its start and end vertices, the last end of each configuration
        snapped onto (1, 0); then the segment counts (R,).
    """
    M, R = A.shape
    k = _pick(B >= 1.0 - rtol, A, B)
    cfg = np.arange(R)
    x, y = np.zeros(R), np.ones(R)
    nseg = np.zeros(R, dtype=np.intp)
    n_all = np.zeros(R, dtype=np.intp)
    records = []
    for it in range(M + 1):
        Ra = cfg.size
        if not Ra:
            break
        at = k * Ra + np.arange(Ra)
        ak, bk = A.reshape(-1)[at], B.reshape(-1)[at]
        if it:
            slack = A * x
            np.subtract(1.0, slack, out=slack)
            slack -= B * y
        else:  # (X, Y) = (0, 1): 1 − A·0 − B·1 is exactly 1 − B
            slack = np.subtract(1.0, B)
        np.maximum(slack, 0.0, out=slack)
        den = A * bk
        den -= B * ak
        binds = den > rtol
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            s_row = np.divide(slack, den, out=slack)
            s_axis = np.where(ak > 0, y / ak, np.inf)
        # s_j = +inf where row j does not bind (fmax also clears the NaN of 0 / 0 there).
        pen = np.subtract(0.5, binds, out=den)
        pen *= np.inf
        np.fmax(s_row, pen, out=s_row)
        s_min = np.minimum.reduce(s_row, axis=0)
        stop = s_axis <= s_min + rtol
        nxt = _pick(s_row <= (s_min + rtol), A, B, ~stop)
        step = np.where(stop, s_axis, s_min)
        with np.errstate(invalid="ignore", over="ignore"):
            x_new = np.minimum(x + step * bk, 1.0)
            y_new = np.where(stop, 0.0, np.maximum(y - step * ak, 0.0))
        emit = np.hypot(x_new - x, y_new - y) > rtol
        e = np.flatnonzero(emit)
        records.append((cfg[e], nseg[e], k[e], x[e], y[e], x_new[e], y_new[e]))
        nseg += emit
        x, y = np.where(emit, x_new, x), np.where(emit, y_new, y)
        k = np.where(stop, k, nxt)
        if stop.any():
            n_all[cfg[stop]] = nseg[stop]
            keep = ~stop
            cfg, x, y, nseg, k = cfg[keep], x[keep], y[keep], nseg[keep], k[keep]
            A, B = np.compress(keep, A, axis=1), np.compress(keep, B, axis=1)
    n_all[cfg] = nseg  # configurations still walking after M + 1 steps
    cfg, j, k, x0, y0, x1, y1 = (np.concatenate(v) for v in zip(*records))
    # Snap the end onto the axis intercept (1, 0), exact by definition of x_b.
    last = j == n_all[cfg] - 1
    x1[last], y1[last] = 1.0, 0.0
    return cfg, j, k, x0, y0, x1, y1, n_all
