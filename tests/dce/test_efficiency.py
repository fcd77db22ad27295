"""Tests of the actuation efficiency: Monte Carlo in torque space, quadrature, seed Table 1."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from pipeline.dce.curve import capability_curve
from pipeline.dce.efficiency import actuation_efficiency, available_volume, unit_ball_volume, useful_volume

CASES = [(3, 3), (3, 2), (3, 1), (2, 2), (2, 1), (2, 0), (3, 0)]
IDS = [f"r{r}s{s}" for r, s in CASES]


def random_arm(rng: np.random.Generator, r: int, s: int, N: int):
    """Random arm: gravity g, bounds τb > |g|, E = diag(τb)(I + 0.2 noise) with random units for
    the linear and angular blocks (so that U fills a fair part of the box); and a, b, t of
    seed 000 eq. (10)–(11)."""
    n = r + s
    g = rng.uniform(-0.5, 0.5, (N, n))
    tau_b = np.abs(g) + rng.uniform(0.2, 2.0, (N, n))
    units = np.repeat(10.0 ** rng.uniform(-1, 1, (N, 1, 2)), [r, s], axis=2)
    E = tau_b[:, :, None] * (np.eye(n) + 0.2 * rng.standard_normal((N, n, n))) * units
    a = np.linalg.norm(E[:, :, :r], axis=2)
    b = np.linalg.norm(E[:, :, r:], axis=2)
    return E, g, tau_b, np.hstack([a, a]), np.hstack([b, b]), np.hstack([tau_b - g, tau_b + g])


def test_unit_ball_volumes_table_1():
    expected = [1.0, 2.0, math.pi, 4 * math.pi / 3, math.pi**2 / 2, 8 * math.pi**2 / 15, math.pi**3 / 6]
    assert [unit_ball_volume(k) for k in range(7)] == pytest.approx(expected, rel=1e-15)


@pytest.mark.parametrize(("r", "s"), CASES, ids=IDS)
def test_useful_volume_monte_carlo(r, s):
    """Uniform torques in the gravity-shifted box; membership of E⁻¹τ from the raw rows."""
    rng = np.random.default_rng(2000 + 10 * r + s)
    E, g, tau_b, a, b, t = random_arm(rng, r, s, 4)
    closed = useful_volume(np.linalg.det(E), capability_curve(a, b, t), r, s)
    n, chunk, chunks = r + s, 250_000, 4
    for i in range(4):
        hits = 0
        for _ in range(chunks):
            tau = rng.uniform(-tau_b[i] - g[i], tau_b[i] - g[i], (chunk, n))
            acc = np.linalg.solve(E[i], tau.T).T
            x = np.linalg.norm(acc[:, :r], axis=1)
            y = np.linalg.norm(acc[:, r:], axis=1)
            hits += np.count_nonzero(np.all(a[i] * x[:, None] + b[i] * y[:, None] <= t[i], axis=1))
        samples = chunk * chunks
        p = hits / samples
        box = np.prod(2 * tau_b[i])
        se = box * math.sqrt(p * (1 - p) / samples)
        assert hits >= 300, hits  # a meaningful test
        assert abs(closed[i] - box * p) <= 4 * se, (closed[i], box * p, se)


@pytest.mark.parametrize(("r", "s"), CASES, ids=IDS)
def test_useful_volume_quadrature(r, s):
    """∫ r ω_r ρ^{r−1} ω_s h(ρ)^s dρ with h the brute-force height min_k (t_k − a_k ρ)/b_k."""
    rng = np.random.default_rng(3000 + 10 * r + s)
    E, g, tau_b, a, b, t = random_arm(rng, r, s, 6)
    curve = capability_curve(a, b, t)
    closed = useful_volume(np.ones(6), curve, r, s)
    for i in range(6):
        x_b = np.min(t[i] / a[i])
        if s == 0:
            expect = unit_ball_volume(r) * x_b**r
        else:
            kinks = sorted({v for v in curve.vertices[i, :, 0] if np.isfinite(v)})
            h = lambda rho: np.min((t[i] - a[i] * rho) / b[i])  # noqa: E731, B023
            f = lambda rho: r * unit_ball_volume(r) * rho ** (r - 1) * unit_ball_volume(s) * h(rho) ** s  # noqa: E731, B023
            expect = quad(f, 0, x_b, points=kinks[1:-1] or None, epsabs=0, epsrel=1e-12, limit=200)[0]
        assert closed[i] == pytest.approx(expect, rel=1e-10)


SEED_F = {  # seed 000 eq. (21), (24) as printed, with λ1…λn = 1
    (3, 3): lambda v, m, c: (
        8 * math.pi**2 / 3 * v**3 * (m**3 / 6 * v**3 + 3 * m**2 * c / 5 * v**2 + 3 * m * c**2 / 4 * v + c**3 / 3)
    ),
    (3, 2): lambda v, m, c: 4 * math.pi**2 * v**3 * (m**2 / 5 * v**2 + m * c / 2 * v + c**2 / 3),
    (3, 1): lambda v, m, c: 8 * math.pi * v**3 * (m / 4 * v + c / 3),
    (2, 2): lambda v, m, c: 4 * math.pi**2 * v**2 * (m**2 / 4 * v**2 + 2 * m * c / 3 * v + c**2 / 2),
    (2, 1): lambda v, m, c: 4 * math.pi * v**2 * (m / 3 * v + c / 2),
}


@pytest.mark.parametrize(("r", "s", "ratio"), [(3, 3, 0.5), (3, 2, 1), (3, 1, 1), (2, 2, 2), (2, 1, 1)])
def test_seed_antiderivatives(r, s, ratio):
    """Printed F32, F31, F21 match; printed F33 is half and F22 twice the (Monte Carlo checked) volume."""
    rng = np.random.default_rng(4000 + 10 * r + s)
    E, g, tau_b, a, b, t = random_arm(rng, r, s, 20)
    curve = capability_curve(a, b, t)
    ours = useful_volume(np.ones(20), curve, r, s)
    F = SEED_F[(r, s)]
    valid = curve.seg_row >= 0
    m, c = np.where(valid, curve.seg_m, 0), np.where(valid, curve.seg_c, 0)
    x0, x1 = np.where(valid, curve.seg_x0, 0), np.where(valid, curve.seg_x1, 0)
    seed = np.sum(F(x1, m, c) - F(x0, m, c), axis=1)
    assert seed == pytest.approx(ratio * ours, rel=1e-9)


def test_available_volume():
    t = np.array([[1.0, 2.0, 3.0, 0.5], [1.0, 2.0, 3.0, -0.5], [1.0, 2.0, 0.0, 1.0]])
    assert available_volume(t).tolist() == pytest.approx([math.pi * 1.0 * 0.5, 0.0, 0.0])
    t6 = np.arange(1.0, 13.0)[None]
    assert available_volume(t6)[0] == pytest.approx(math.pi**3 / 6 * math.prod(range(1, 7)))


def test_square_region_exceeds_100_percent():
    """E = I, r = s = 1, no gravity: U is the whole box [−1, 1]², α = 4/π = 127 %."""
    a, b, t = np.array([[1.0, 0, 1, 0]]), np.array([[0.0, 1, 0, 1]]), np.ones((1, 4))
    curve = capability_curve(a, b, t)
    assert useful_volume(np.ones(1), curve, 1, 1)[0] == pytest.approx(4.0)
    assert actuation_efficiency(np.ones(1), curve, t, 1, 1)[0] == pytest.approx(400 / math.pi)


def test_infeasible_and_singular_give_zero():
    rng = np.random.default_rng(5)
    E, g, tau_b, a, b, t = random_arm(rng, 3, 3, 3)
    t[0, 2] = -0.1  # gravity beyond actuator 2
    det = np.linalg.det(E)
    det[1] = 0.0
    curve = capability_curve(a, b, t)
    alpha = actuation_efficiency(det, curve, t, 3, 3)
    assert alpha[0] == 0 and alpha[1] == 0 and alpha[2] > 0
    assert useful_volume(det, curve, 3, 3)[:2].tolist() == [0.0, 0.0]
    zero = capability_curve(np.zeros((1, 12)), np.zeros((1, 12)), np.ones((1, 12)))  # E = 0
    assert actuation_efficiency(np.zeros(1), zero, np.ones((1, 12)), 3, 3)[0] == 0


@pytest.mark.parametrize(("r", "s"), CASES, ids=IDS)
def test_invariances(r, s):
    """E → kE leaves V_useful (a torque volume) unchanged; t → kt scales it by kⁿ, keeps α."""
    rng = np.random.default_rng(6000 + 10 * r + s)
    E, g, tau_b, a, b, t = random_arm(rng, r, s, 50)
    n, det = r + s, np.linalg.det(E)
    v = useful_volume(det, capability_curve(a, b, t), r, s)
    alpha = actuation_efficiency(det, capability_curve(a, b, t), t, r, s)
    k = 3.7
    assert useful_volume(det * k**n, capability_curve(k * a, k * b, t), r, s) == pytest.approx(v, rel=1e-12)
    curve_kt = capability_curve(a, b, k * t)
    assert useful_volume(det, curve_kt, r, s) == pytest.approx(k**n * v, rel=1e-12)
    assert actuation_efficiency(det, curve_kt, k * t, r, s) == pytest.approx(alpha, rel=1e-12)
    assert np.all(alpha > 0)


def test_halving_an_oversized_actuator_raises_alpha():
    """Seed 000 §4: shrinking a non-limiting actuator keeps the curve and raises α."""
    rng = np.random.default_rng(8)
    r, s, N = 3, 3, 200
    E, g, tau_b, a, b, t = random_arm(rng, r, s, N)
    tau_b[:, 2] *= 10  # oversized third actuator
    t = np.hstack([tau_b - g, tau_b + g])
    half = tau_b.copy()
    half[:, 2] /= 2
    t_half = np.hstack([half - g, half + g])
    det = np.linalg.det(E)
    before, after = capability_curve(a, b, t), capability_curve(a, b, t_half)
    same = np.all(
        np.isclose(before.vertices, after.vertices, rtol=1e-13, atol=0) | np.isnan(before.vertices), axis=(1, 2)
    )
    same &= np.all(before.seg_row == after.seg_row, axis=1)
    assert same.sum() > N // 2
    alpha0 = actuation_efficiency(det, before, t, r, s)[same]
    alpha1 = actuation_efficiency(det, after, t_half, r, s)[same]
    assert np.all(alpha1 > alpha0)
    assert useful_volume(det, after, r, s)[same] == pytest.approx(useful_volume(det, before, r, s)[same], rel=1e-12)
    semi = lambda tt: np.minimum(tt[:, 2], tt[:, 8])  # noqa: E731
    assert alpha1 / alpha0 == pytest.approx((semi(t) / semi(t_half))[same], rel=1e-12)


def test_bad_dimensions():
    curve = capability_curve(np.ones((1, 4)), np.ones((1, 4)), np.ones((1, 4)))
    with pytest.raises(ValueError):
        actuation_efficiency(np.ones(1), curve, np.ones((1, 4)), 2, 1)
    with pytest.raises(ValueError):
        useful_volume(np.ones(1), curve, 0, 0)
    with pytest.raises(ValueError):
        unit_ball_volume(-1)
