"""Tests of the Dynamic Capability Curve against independent computations (LP, brute force)."""

from __future__ import annotations

from fractions import Fraction
from functools import lru_cache

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog

from pipeline.dce.curve import capability_curve

CASES = [(3, 3), (3, 2), (3, 1), (2, 2), (2, 1), (2, 0), (3, 0)]
ANGULAR = [c for c in CASES if c[1] > 0]


def random_arm(rng: np.random.Generator, r: int, s: int, N: int):
    """Random E (N, n, n) with unit-diverse columns, gravity g and bounds τb > |g|."""
    n = r + s
    E = rng.standard_normal((N, n, n)) * 10.0 ** rng.uniform(-1, 1, (N, 1, n))
    g = rng.uniform(-1, 1, (N, n)) * 10.0 ** rng.uniform(-1, 1, (N, 1))
    tau_b = np.abs(g) + rng.uniform(0.05, 2.0, (N, n)) * 10.0 ** rng.uniform(-1, 1, (N, 1))
    return E, g, tau_b


def dce_rows(E: np.ndarray, g: np.ndarray, tau_b: np.ndarray, r: int):
    """a, b, t of eq. (10)–(11): row norms of E_v, E_ω stacked twice, t = [τb − g; τb + g]."""
    a = np.linalg.norm(E[:, :, :r], axis=2)
    b = np.linalg.norm(E[:, :, r:], axis=2)
    return np.hstack([a, a]), np.hstack([b, b]), np.hstack([tau_b - g, tau_b + g])


def block_lp(a: np.ndarray, b: np.ndarray, t: np.ndarray, c: np.ndarray) -> np.ndarray:
    """argmax c_p·(x, y) s.t. a_p x + b_p y <= t_p, x, y >= 0, all P problems in one separable LP."""
    P, M = a.shape
    rows = np.repeat(np.arange(P * M), 2)
    cols = (2 * np.repeat(np.arange(P), M)[:, None] + np.arange(2)).ravel()
    vals = np.stack([a.ravel(), b.ravel()], axis=1).ravel()
    A_ub = sp.csr_array((vals, (rows, cols)), shape=(P * M, 2 * P))
    res = linprog(-c.ravel(), A_ub=A_ub, b_ub=t.ravel(), bounds=(0, None), method="highs")
    assert res.status == 0, res.message
    return res.x.reshape(P, 2)


def brute_height(a, b, t, x):
    """max y >= 0 with all rows holding at abscissa x: min over rows with b > 0 of (t − a x) / b."""
    with np.errstate(divide="ignore"):
        h = np.where(b[:, None, :] > 0, (t[:, None, :] - a[:, None, :] * x[..., None]) / b[:, None, :], np.inf)
    return h.min(axis=2)


def curve_height(curve, i: int, x: np.ndarray) -> np.ndarray:
    """Height of configuration i's polyline at abscissae x < x_b."""
    v = curve.vertices[i, : curve.n_vertices[i]]
    keep = np.r_[True, np.diff(v[:, 0]) > 0]  # a vertical last segment: keep its top
    return np.interp(x, v[keep, 0], v[keep, 1]) if v.shape[0] > 1 else np.full_like(x, v[0, 1])


def check_geometry(curve, a, b, t):
    """Feasible vertices, tight rows, contiguous convex positive-length segments, intercepts."""
    N = a.shape[0]
    for i in range(N):
        ns, nv = curve.n_segments[i], curve.n_vertices[i]
        assert nv == ns + 1 and ns >= 1
        v = curve.vertices[i, :nv]
        assert np.all(np.isnan(curve.vertices[i, nv:])) and np.all(curve.seg_row[i, ns:] == -1)
        lhs = (a[i] * v[:, :1] + b[i] * v[:, 1:]) / t[i]
        assert lhs.max() <= 1 + 1e-12
        assert np.allclose(v[0], [0, curve.y_intercept[i]], rtol=0, atol=0)
        assert np.allclose(v[-1], [curve.x_intercept[i], 0], rtol=0, atol=0)
        x0, y0 = curve.seg_x0[i, :ns], curve.seg_y0[i, :ns]
        x1, y1 = curve.seg_x1[i, :ns], curve.seg_y1[i, :ns]
        assert np.array_equal(np.c_[x0, y0], v[:-1]) and np.array_equal(np.c_[x1, y1], v[1:])
        k = curve.seg_row[i, :ns]
        assert len(set(k)) == ns and np.all(k >= 0)
        for xs, ys in ((x0, y0), (x1, y1)):
            assert np.all(np.abs(a[i, k] * xs + b[i, k] * ys - t[i, k]) <= 1e-10 * t[i, k])
        length = np.hypot((x1 - x0) / curve.x_intercept[i], (y1 - y0) / curve.y_intercept[i])
        assert np.all(length > 1e-9)
        m = curve.seg_m[i, :ns]
        assert np.all(np.diff(m) < 0)  # strictly convex: no collinear consecutive segments
        finite = np.isfinite(m)
        assert np.allclose(m[finite], -a[i, k][finite] / b[i, k][finite])
        assert np.allclose(curve.seg_c[i, :ns][finite], t[i, k][finite] / b[i, k][finite])
        assert curve.y_row[i] == k[0] and curve.x_row[i] == k[-1]
    x = np.linspace(0, 1, 257)[:-1] * curve.x_intercept[:, None]
    brute = brute_height(a, b, t, x)
    ours = np.stack([curve_height(curve, i, x[i]) for i in range(N)])
    assert np.allclose(ours, brute, rtol=1e-9, atol=1e-12 * curve.y_intercept[:, None])


@lru_cache
def make_arm(r: int, s: int):
    """300 random configurations of an (r, s) arm and their curves, in one batched call."""
    rng = np.random.default_rng(1000 + 10 * r + s)
    E, g, tau_b = random_arm(rng, r, s, 300)
    a, b, t = dce_rows(E, g, tau_b, r)
    return r, s, E, a, b, t, capability_curve(a, b, t)


@pytest.fixture(params=CASES, ids=lambda c: f"r{c[0]}s{c[1]}")
def arm(request):
    return make_arm(*request.param)


@pytest.fixture(params=ANGULAR, ids=lambda c: f"r{c[0]}s{c[1]}")
def angular_arm(request):
    return make_arm(*request.param)


def test_intercepts_and_vertices_vs_linprog(arm):
    r, s, E, a, b, t, curve = arm
    N = a.shape[0]
    assert curve.feasible.all()
    x_star = block_lp(a, b, t, np.tile([1.0, 0.0], (N, 1)))
    assert np.allclose(curve.x_intercept, x_star[:, 0], rtol=1e-8)
    assert np.allclose(curve.x_intercept, np.min(t / a, axis=1), rtol=1e-14)
    if s == 0:
        assert np.all(np.isnan(curve.y_intercept)) and np.all(curve.y_row == -1)
        assert np.all(curve.n_segments == 0) and np.all(curve.n_vertices == 1)
        assert np.array_equal(curve.vertices[:, 0], np.c_[curve.x_intercept, np.zeros(N)])
        assert np.array_equal(curve.x_row, np.argmin(t / a, axis=1))
        return
    y_star = block_lp(a, b, t, np.tile([0.0, 1.0], (N, 1)))
    assert np.allclose(curve.y_intercept, y_star[:, 1], rtol=1e-8)

    # Each vertex is the unique LP optimum for a direction inside its normal cone.
    owner, dirs, expect = [], [], []
    for i in range(N):
        nv, k = curve.n_vertices[i], curve.seg_row[i, : curve.n_segments[i]]
        normals = np.c_[a[i, k], b[i, k]]
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        cone = np.vstack([[0.0, 1.0], normals[:-1] + normals[1:], [1.0, 0.0]])
        owner += [i] * nv
        dirs.append(cone)
        expect.append(curve.vertices[i, :nv])
    owner, dirs, expect = np.array(owner), np.vstack(dirs), np.vstack(expect)
    got = block_lp(a[owner], b[owner], t[owner], dirs)
    scale = np.c_[curve.x_intercept, curve.y_intercept][owner]
    assert np.allclose(got / scale, expect / scale, rtol=0, atol=1e-7)

    # A fan of directions: the LP optimum lies on the curve and its value is the vertices' max.
    rng = np.random.default_rng(7)
    theta = rng.uniform(0, np.pi / 2, (N, 8))
    owner = np.repeat(np.arange(N), 8)
    c = np.c_[np.cos(theta.ravel()), np.sin(theta.ravel())]
    got = block_lp(a[owner], b[owner], t[owner], c)
    v = curve.vertices[owner]
    best = np.nanmax(v[:, :, 0] * c[:, :1] + v[:, :, 1] * c[:, 1:], axis=1)
    assert np.allclose(np.sum(got * c, axis=1), best, rtol=1e-8)
    height = np.array([curve_height(curve, i, x[None])[0] for i, x in zip(owner, got[:, 0])])
    assert np.allclose(got[:, 1], height, rtol=0, atol=1e-7 * curve.y_intercept[owner])


def test_geometry(angular_arm):
    r, s, E, a, b, t, curve = angular_arm
    check_geometry(curve, a, b, t)


def test_generic_rows_with_horizontal_and_vertical_lines():
    """Rows need not come in (upper, lower) pairs; a = 0 or b = 0 rows give flat or vertical parts."""
    rng = np.random.default_rng(3)
    N, M = 400, 8
    a = rng.uniform(0, 1, (N, M)) * (rng.uniform(size=(N, M)) > 0.2)
    b = rng.uniform(0, 1, (N, M)) * (rng.uniform(size=(N, M)) > 0.2)
    a[:, 0], b[:, 1] = 1.0, 1.0  # both columns non-zero
    t = rng.uniform(0.2, 1.0, (N, M))
    curve = capability_curve(a, b, t)
    check_geometry(curve, a, b, t)
    assert np.any(curve.seg_m == 0) and np.any(np.isneginf(curve.seg_m))
    assert np.all(np.isnan(curve.seg_c[np.isneginf(curve.seg_m)]))


def test_torque_space_brute_force(arm):
    """Points on the curve are inscribed: the worst sampled torque direction just reaches a bound."""
    r, s, E, a, b, t, curve = arm
    rng = np.random.default_rng(11)
    idx = np.arange(25)

    def sphere(dim, count):
        if dim == 1:
            return rng.choice([-1.0, 1.0], size=(1, count))
        u = rng.standard_normal((dim, count))
        return u / np.linalg.norm(u, axis=0)

    U = sphere(r, 60000 if r == 3 else 5000)
    W = sphere(s, 60000 if s == 3 else 5000) if s else np.zeros((0, 1))
    for i in idx:
        ns = curve.n_segments[i]
        v = curve.vertices[i, : curve.n_vertices[i]]
        if ns:
            mid = 0.5 * (v[1:] + v[:-1])
            v = np.vstack([v, mid])
        tv = E[i, :, :r] @ U  # (n, |U|) torque per unit ‖v̇‖ for each sampled direction
        tw = E[i, :, r:] @ W  # (n, |W|)
        # τ = tv[:, p] x + tw[:, q] y over the Cartesian product of samples (p, q): for each
        # actuator the max of a separable sum over a product set is the sum of the maxima.
        up = v[:, :1] * tv.max(axis=1) + v[:, 1:] * tw.max(axis=1)
        down = v[:, :1] * (-tv).max(axis=1) + v[:, 1:] * (-tw).max(axis=1)
        ratio = np.hstack([up, down]) / t[i]
        worst = ratio.max(axis=1)
        assert np.all(worst <= 1 + 1e-9), worst.max()
        assert np.all(worst >= 1 - 8e-4), worst.min()
        assert np.all(worst * (1 + 1e-3) > 1)


def test_limiting_rows_move_the_curve_others_do_not(angular_arm):
    r, s, E, a, b, t, curve = angular_arm
    N, M = 60, a.shape[1]
    a, b, t = a[:N], b[:N], t[:N]
    cfg, row = np.divmod(np.arange(N * M), M)
    limiting = np.array([row[j] in curve.seg_row[cfg[j]] for j in range(N * M)])
    v = curve.vertices[cfg]
    slack = np.nanmin(
        1 - (a[cfg, row][:, None] * v[:, :, 0] + b[cfg, row][:, None] * v[:, :, 1]) / t[cfg, row][:, None], axis=1
    )
    assert np.all(slack[limiting] < 1e-10) and np.all(slack[~limiting] > 1e-9)

    # Tighten limiting rows by 1%, non-limiting ones by half their slack; then loosen by 10%.
    for factor, check in ((np.where(limiting, 0.99, 1 - slack / 2), np.ones(N * M, bool)), (1.1, ~limiting)):
        tp = t[cfg].copy()
        tp[np.arange(N * M), row] *= factor
        new = capability_curve(a[cfg], b[cfg], tp)
        for j in np.flatnonzero(check):
            i, nv = cfg[j], curve.n_vertices[cfg[j]]
            if limiting[j]:
                seg = list(curve.seg_row[i]).index(row[j])
                mid = 0.5 * (curve.vertices[i, seg] + curve.vertices[i, seg + 1])
                assert curve_height(new, j, mid[:1])[0] < mid[1] * (1 - 1e-3)
            else:
                assert new.n_vertices[j] == nv
                assert np.allclose(new.vertices[j, :nv], curve.vertices[i, :nv], rtol=1e-12, atol=0)
                assert np.array_equal(new.seg_row[j], curve.seg_row[i])


def test_infeasible():
    a = np.ones((3, 4))
    b = np.ones((3, 4))
    t = np.array([[1.0, 1, 1, 0], [1.0, -2, 1, 1], [1, 1, 1, 1]])
    curve = capability_curve(a, b, t)
    assert curve.feasible.tolist() == [False, False, True]
    for i in (0, 1):
        assert curve.x_intercept[i] == 0 and curve.y_intercept[i] == 0
        assert curve.n_segments[i] == 0 and curve.n_vertices[i] == 1
        assert curve.x_row[i] == -1 and curve.y_row[i] == -1
        assert np.array_equal(curve.vertices[i, 0], [0, 0])
    assert curve.x_intercept[2] == 1 and curve.y_intercept[2] == 1


def test_zero_columns():
    a = np.array([[2.0, 1.0], [0.0, 0.0], [0.0, 0.0]])
    b = np.array([[0.0, 0.0], [1.0, 4.0], [0.0, 0.0]])
    t = np.ones((3, 2))
    curve = capability_curve(a, b, t)
    assert curve.x_intercept[0] == 0.5 and np.isnan(curve.y_intercept[0]) and curve.x_row[0] == 0
    assert np.isnan(curve.x_intercept[1]) and curve.y_intercept[1] == 0.25 and curve.y_row[1] == 1
    assert np.array_equal(curve.vertices[1, 0], [0, 0.25])
    assert np.isnan(curve.x_intercept[2]) and np.isnan(curve.y_intercept[2]) and curve.n_vertices[2] == 0
    assert curve.n_segments.tolist() == [0, 0, 0] and curve.n_vertices[:2].tolist() == [1, 1]


def test_duplicate_rows():
    """Zero gravity makes each upper row a duplicate of its lower row."""
    rng = np.random.default_rng(5)
    E, g, tau_b = random_arm(rng, 3, 3, 200)
    a, b, t = dce_rows(E, 0 * g, tau_b, 3)
    curve = capability_curve(a, b, t)
    check_geometry(curve, a, b, t)
    assert np.all(curve.n_segments <= 6)


@pytest.mark.parametrize("perm", [[0, 1, 2, 3], [2, 1, 0, 3], [1, 2, 0, 3], [3, 0, 2, 1]])
def test_three_lines_through_a_vertex(perm):
    # Normals (1, 3), (1, 1), (3, 1) all through (1, 1): the middle one touches only there.
    # Row 3 is row 1 scaled by 2 (the same line).
    a = np.array([[1.0, 1.0, 3.0, 2.0]])
    b = np.array([[3.0, 1.0, 1.0, 2.0]])
    t = np.array([[4.0, 2.0, 4.0, 4.0]])
    p = np.array(perm)
    curve = capability_curve(a[:, p], b[:, p], t[:, p])
    inv = np.argsort(p)
    assert curve.n_segments[0] == 2
    assert np.allclose(curve.vertices[0, :3], [[0, 4 / 3], [1, 1], [4 / 3, 0]])
    assert [p[k] for k in curve.seg_row[0, :2]] == [0, 2]
    assert curve.y_row[0] == inv[0] and curve.x_row[0] == inv[2]


def test_ties_at_the_axes():
    # Rows 0, 1 through (0, 1); rows 2, 3 through (1, 0) (row 3 vertical); row 4 never binds.
    a = np.array([[0.0, 0.5, 1.0, 1.0, 0.0]])
    b = np.array([[1.0, 1.0, 0.5, 0.0, 0.0]])
    t = np.array([[1.0, 1.0, 1.0, 1.0, 3.0]])
    a, b, t = (np.c_[v, v[:, -1:]] for v in (a, b, t))  # even row count
    curve = capability_curve(a, b, t)
    assert curve.seg_row[0, : curve.n_segments[0]].tolist() == [1, 2]
    assert np.allclose(curve.vertices[0, :3], [[0, 1], [2 / 3, 2 / 3], [1, 0]])


def test_square_region_has_flat_and_vertical_segment():
    curve = capability_curve(np.array([[1.0, 0, 1, 0]]), np.array([[0.0, 1, 0, 1]]), np.array([[2.0, 3, 2, 3]]))
    assert curve.n_segments[0] == 2
    assert np.allclose(curve.vertices[0, :3], [[0, 3], [2, 3], [2, 0]])
    assert curve.seg_m[0, 0] == 0 and np.isneginf(curve.seg_m[0, 1]) and np.isnan(curve.seg_c[0, 1])
    assert curve.seg_actuator[0, :2].tolist() == [1, 0] and curve.seg_bound[0, :2].tolist() == ["upper", "upper"]


def test_seg_actuator_and_bound():
    rng = np.random.default_rng(9)
    E, g, tau_b = random_arm(rng, 3, 3, 50)
    curve = capability_curve(*dce_rows(E, g, tau_b, 3))
    rows = curve.seg_row
    assert np.array_equal(curve.seg_actuator, np.where(rows >= 0, rows % 6, -1))
    assert np.array_equal(curve.seg_bound == "upper", (rows >= 0) & (rows < 6))
    assert np.array_equal(curve.seg_bound == "lower", rows >= 6)
    assert np.array_equal(curve.seg_bound == "", rows < 0)


def test_scale_invariance():
    """Scaling x, y or t by powers of ten only rescales the curve (normalised walk)."""
    rng = np.random.default_rng(4)
    E, g, tau_b = random_arm(rng, 3, 2, 100)
    a, b, t = dce_rows(E, g, tau_b, 3)
    ref = capability_curve(a, b, t)
    for kx, ky, kt in ((1e-150, 1.0, 1.0), (1.0, 1e120, 1e-90), (1e100, 1e-100, 1e50)):
        c = capability_curve(a * kx, b * ky, t * kt)
        assert np.array_equal(c.seg_row, ref.seg_row)
        assert np.allclose(c.vertices * [kx / kt, ky / kt], ref.vertices, rtol=1e-12, equal_nan=True)


def test_bad_input():
    with pytest.raises(ValueError):
        capability_curve(np.ones((2, 3)), np.ones((2, 3)), np.ones((2, 3)))
    with pytest.raises(ValueError):
        capability_curve(-np.ones((2, 2)), np.ones((2, 2)), np.ones((2, 2)))


magnitude = st.one_of(
    st.just(0.0),
    st.builds(lambda m, e: m * 10.0**e, st.floats(0.1, 10.0), st.integers(-100, 100)),
    st.sampled_from([1.0, 2.0, 0.5]),
)


@st.composite
def instances(draw):
    N = draw(st.integers(1, 4))
    M = 2 * draw(st.integers(1, 4))
    cell = st.lists(magnitude, min_size=N * M, max_size=N * M)
    a, b = (np.array(draw(cell)).reshape(N, M) for _ in range(2))
    sign = np.array(draw(st.lists(st.sampled_from([1.0, 1.0, 1.0, 1.0, 0.0, -1.0]), min_size=N * M, max_size=N * M)))
    t = np.array(draw(cell)).reshape(N, M) * sign.reshape(N, M)
    if draw(st.booleans()):  # exact duplicate rows, and rows through a common point
        j, k = draw(st.integers(0, M - 1)), draw(st.integers(0, M - 1))
        a[:, j], b[:, j], t[:, j] = a[:, k], b[:, k], t[:, k]
    return a, b, t


@settings(max_examples=300, deadline=None)
@given(instances())
def test_never_raises_nor_leaks_nan(inst):
    a, b, t = inst
    c = capability_curve(a, b, t)
    N, M = a.shape
    assert np.array_equal(c.feasible, np.all(t > 0, axis=1))
    for i in range(N):
        nv, ns = c.n_vertices[i], c.n_segments[i]
        assert not np.isnan(c.vertices[i, :nv]).any() and np.isnan(c.vertices[i, nv:]).all()
        for f in (c.seg_x0, c.seg_y0, c.seg_x1, c.seg_y1, c.seg_m):
            assert not np.isnan(f[i, :ns]).any() and np.isnan(f[i, ns:]).all()
        assert np.all(c.seg_row[i, :ns] >= 0) and np.all(c.seg_row[i, ns:] == -1)
        assert np.all(~np.isnan(c.seg_c[i, :ns]) | np.isneginf(c.seg_m[i, :ns]))  # vertical
        assert -1 <= c.x_row[i] < M and -1 <= c.y_row[i] < M
        if not c.feasible[i]:
            assert ns == 0 and nv == 1 and (c.vertices[i, 0] == 0).all()
            continue
        x_nan, y_nan = np.isnan(c.x_intercept[i]), np.isnan(c.y_intercept[i])
        assert x_nan == (c.x_row[i] == -1) and y_nan == (c.y_row[i] == -1)
        if x_nan or y_nan:
            assert ns == 0 and nv == (0 if x_nan and y_nan else 1)
            continue
        assert ns >= 1 and nv == ns + 1
        v = c.vertices[i, :nv]
        assert np.all(v >= 0) and np.all(np.diff(v[:, 0]) >= 0) and np.all(np.diff(v[:, 1]) <= 0)
        for k in range(M):  # exact rational arithmetic: immune to over/underflow
            ak, bk, tk = Fraction(a[i, k]), Fraction(b[i, k]), Fraction(t[i, k])
            for x, y in v:
                assert ak * Fraction(x) + bk * Fraction(y) <= tk * (1 + Fraction(1, 10**9))
        assert np.all(np.diff(c.seg_m[i, :ns]) < 0)
