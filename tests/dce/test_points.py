"""Tests of performance-point scales against a grid + bisection on the raw inequalities."""

from __future__ import annotations

from decimal import Decimal, getcontext

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.dce.points import point_scale

GRID = np.geomspace(1e-4, 1e4, 6000)


def holds(lin, quad, t, alpha):
    """(N, G) bool: every row holds at each α of (N, G), straight from α lin + α² quad <= t."""
    al = alpha[:, :, None]
    return np.all(al * lin[:, None, :] + al**2 * quad[:, None, :] <= t[:, None, :], axis=2)


def reference_scale(lin, quad, t):
    """First violation on a fine geometric grid of α, refined by bisection on all rows at once."""
    N = lin.shape[0]
    ok = holds(lin, quad, t, np.broadcast_to(GRID, (N, GRID.size)))
    first = np.argmin(ok, axis=1)  # first violated grid point
    never = ok.all(axis=1)
    assert not np.any(~never & (first == 0)), "grid starts too high"
    lo, hi = GRID[np.maximum(first - 1, 0)], GRID[first]
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        good = holds(lin, quad, t, mid[:, None])[:, 0]
        lo, hi = np.where(good, mid, lo), np.where(good, hi, mid)
    return np.where(never, np.inf, lo)


def random_rows(rng, N=400, M=12):
    lin = rng.standard_normal((N, M)) * (rng.uniform(size=(N, M)) > 0.15)
    quad = rng.standard_normal((N, M)) * (rng.uniform(size=(N, M)) > 0.15)
    t = rng.uniform(0.05, 2.0, (N, M))
    return lin, quad, t


def test_against_grid_and_bisection():
    rng = np.random.default_rng(1)
    lin, quad, t = random_rows(rng)
    # a few configurations where no row ever binds: lin <= 0 and quad <= 0, or quad < 0 with
    # a negative discriminant
    lin[:20], quad[:20] = -np.abs(lin[:20]), -np.abs(quad[:20])
    lin[20:40], quad[20:40] = np.abs(lin[20:40]), -(lin[20:40] ** 2) / (4 * t[20:40]) - 0.1
    res = point_scale(lin, quad, t)
    ref = reference_scale(lin, quad, t)
    finite = np.isfinite(ref)
    assert np.array_equal(np.isfinite(res.scale), finite)
    assert np.all(np.isinf(res.scale[:40])) and np.all(res.row[:40] == -1)
    assert finite.sum() > 300
    assert res.scale[finite] == pytest.approx(ref[finite], rel=1e-12)
    # the limiting row is tight at the scale, and holds up to it
    s, k = res.scale[finite], res.row[finite]
    i = np.flatnonzero(finite)
    resid = s * lin[i, k] + s**2 * quad[i, k] - t[i, k]
    assert np.all(np.abs(resid) <= 1e-12 * (np.abs(s * lin[i, k]) + np.abs(s**2 * quad[i, k]) + t[i, k]))
    assert np.all(holds(lin[i], quad[i], t[i], s[:, None] * np.linspace(0, 1 - 1e-12, 2000)))
    assert np.array_equal(res.satisfied, res.scale >= 1)


def test_special_rows():
    #            lin   quad   t      expected scale of that single row
    cases = [
        (2.0, 0.0, 1.0, 0.5),  # linear
        (0.0, 4.0, 1.0, 0.5),  # pure quadratic
        (-1.0, 2.0, 1.0, 1.0),  # 2α² − α − 1 = 0
        (3.0, -1.0, 2.0, 1.0),  # −α² + 3α − 2: roots 1, 2
        (1.0, -1.0, 1.0, np.inf),  # discriminant < 0
        (2.0, -1.0, 1.0, np.inf),  # tangent at α = 1: holds everywhere
        (0.0, 0.0, 1.0, np.inf),
        (-1.0, 0.0, 1.0, np.inf),
        (0.0, -1.0, 1.0, np.inf),
    ]
    lin, quad, t, expect = (np.array(c)[:, None] for c in zip(*cases))
    res = point_scale(lin, quad, t)
    assert res.scale == pytest.approx(expect[:, 0], rel=1e-15)
    assert res.row.tolist() == [0 if np.isfinite(e) else -1 for e in expect[:, 0]]
    assert res.satisfied.tolist() == [False, False, True, True, True, True, True, True, True]


def test_infeasible_and_ties():
    lin = np.array([[1.0, 1.0, 1.0, 1.0], [1.0, 2.0, 2.0, 1.0], [0.0, 0.0, 0.0, 0.0]])
    quad = np.zeros_like(lin)
    t = np.array([[1.0, 0.0, 1.0, 1.0], [1.0, 1.0, 1.0, 1.0], [-1.0, 1.0, 1.0, 1.0]])
    res = point_scale(lin, quad, t)
    assert res.scale.tolist() == [0.0, 0.5, 0.0]
    assert res.row.tolist() == [-1, 1, -1]  # ties go to the lowest row
    assert res.satisfied.tolist() == [False, False, False]


def test_no_cancellation():
    """Extreme ratios against 60-digit decimal arithmetic of the textbook root."""
    getcontext().prec = 60
    rng = np.random.default_rng(2)
    N = 300
    lin = rng.choice([-1, 1], N) * 10.0 ** rng.uniform(-8, 8, N)
    quad = rng.choice([-1, 1], N) * 10.0 ** rng.uniform(-8, 8, N)
    t = 10.0 ** rng.uniform(-8, 8, N)
    res = point_scale(lin[:, None], quad[:, None], t[:, None])
    for i in range(N):
        l_, q, tt = (Decimal(float(v)) for v in (lin[i], quad[i], t[i]))
        disc = l_ * l_ + 4 * q * tt
        if disc <= 0:
            roots = []
        else:
            roots = [(-l_ + sgn * disc.sqrt()) / (2 * q) for sgn in (1, -1)]
        positive = [x for x in roots if x > 0]
        if q < 0 and l_ <= 0:
            positive = []
        if not positive:
            assert np.isinf(res.scale[i])
        else:
            assert res.scale[i] == pytest.approx(float(min(positive)), rel=1e-14)


def test_shape_mismatch():
    with pytest.raises(ValueError):
        point_scale(np.ones((2, 4)), np.ones((2, 3)), np.ones((2, 4)))


finite = st.floats(-1e150, 1e150, allow_nan=False, allow_infinity=False)


@st.composite
def rows(draw):
    N, M = draw(st.integers(1, 3)), 2 * draw(st.integers(1, 4))
    cells = st.lists(st.one_of(finite, st.just(0.0)), min_size=N * M, max_size=N * M)
    return tuple(np.array(draw(cells)).reshape(N, M) for _ in range(3))


@settings(max_examples=300, deadline=None)
@given(rows())
def test_never_raises_nor_nan(arrays):
    lin, quad, t = arrays
    res = point_scale(lin, quad, t)
    assert not np.isnan(res.scale).any() and np.all(res.scale >= 0)
    feasible = np.all(t > 0, axis=1)
    assert np.all(res.scale[~feasible] == 0)
    assert np.all((res.row == -1) == (~feasible | np.isinf(res.scale)))
    i = np.flatnonzero(res.row >= 0)
    below = res.scale[i, None] * (1 - 1e-9)  # just below the scale every row holds
    with np.errstate(over="ignore", invalid="ignore"):
        lhs = below * lin[i] + below**2 * quad[i]
        size = np.abs(below * lin[i]) + np.abs(below**2 * quad[i]) + np.abs(t[i])
    assert np.all((lhs <= t[i] + 1e-9 * size) | ~np.isfinite(size))
