"""The velocity module's numerics against LAPACK and the Cauchy–Schwarz bound."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from pipeline.dce.velocity import coriolis_bound, extreme_eigenvalues


@pytest.mark.parametrize("k", [1, 2, 3, 4])
def test_extreme_eigenvalues_match_lapack(k):
    rng = np.random.default_rng(k)
    S = rng.normal(size=(2000, k, k)) * 10.0 ** rng.uniform(-6, 6, size=(2000, 1, 1))
    S = S + np.swapaxes(S, 1, 2)
    S[:10] = np.eye(k) * 3.0  # repeated eigenvalues
    lo, hi = extreme_eigenvalues(S)
    e = np.linalg.eigvalsh(S)
    scale = np.abs(e).max(axis=1) + 1e-300
    assert np.all(np.abs(lo - e[:, 0]) <= 1e-9 * scale)
    assert np.all(np.abs(hi - e[:, -1]) <= 1e-9 * scale)


@settings(max_examples=60, deadline=None)
@given(arrays(np.float64, (3, 3), elements=st.floats(-1e3, 1e3)))
def test_extreme_eigenvalues_property(M):
    S = (M + M.T)[None]
    lo, hi = extreme_eigenvalues(S)
    e = np.linalg.eigvalsh(S)[0]
    tol = 1e-8 * (np.abs(e).max() + 1.0)
    assert abs(lo[0] - e[0]) <= tol and abs(hi[0] - e[-1]) <= tol


def test_mixed_bound_is_conservative_and_no_looser_than_cauchy_schwarz():
    rng = np.random.default_rng(0)
    n, r, N = 6, 3, 50
    H = rng.normal(size=(N, n, n, n))
    H = H + np.swapaxes(H, 2, 3)
    a, b = 0.7, 1.9
    bound = coriolis_bound(H, r, a, b)
    # sampled velocity pairs never exceed it
    x = rng.normal(size=(4000, 3))
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    y = rng.normal(size=(4000, 3))
    y /= np.linalg.norm(y, axis=1, keepdims=True)
    z = np.concatenate([a * x, b * y], axis=1)
    h = np.einsum("si,njil,sl->snj", z, H, z)
    assert np.all(h.max(axis=0) <= bound[:, :n] + 1e-9)
    assert np.all((-h).max(axis=0) <= bound[:, n:] + 1e-9)
    Hv, Hvw, Hw = H[..., :3, :3], H[..., :3, 3:], H[..., 3:, 3:]
    cs = (
        np.linalg.eigvalsh(Hv)[..., -1] * a * a
        + 2 * a * b * np.linalg.norm(Hvw, ord=2, axis=(2, 3))
        + np.linalg.eigvalsh(Hw)[..., -1] * b * b
    )
    assert np.all(bound[:, :n] <= cs + 1e-9)
    # and it is much tighter than Cauchy–Schwarz on average here
    assert np.mean(bound[:, :n] - h.max(axis=0)) < np.mean(cs - h.max(axis=0))


def test_single_speed_bounds_are_the_extreme_eigenvalues():
    rng = np.random.default_rng(1)
    H = rng.normal(size=(20, 6, 6, 6))
    H = H + np.swapaxes(H, 2, 3)
    bv = coriolis_bound(H, 3, 0.5, 0.0)
    e = np.linalg.eigvalsh(H[..., :3, :3])
    assert np.allclose(bv, np.concatenate([e[..., -1], -e[..., 0]], axis=1) * 0.25)


def test_flat_speed_torque_loses_no_torque_below_the_limit():
    """speed_torque = "flat" (a URDF speed limit): k_j = 0, so 𝕊 = 0 for those actuators, the
    linear ones keep Υ_j/θ̇_max,j ‖(G J⁻¹)_j‖ (recomputed here from J), and ‖v̇‖_b at a speed level
    is the rest capability with 𝕋 reduced by ℂ v² only (UR5, m = n; Panda, facets)."""
    from dataclasses import replace

    from pipeline.dce.capability import evaluate
    from pipeline.model.actuators import ActuatorSet
    from pipeline.model.config import load_config
    from pipeline.model.levels import Level

    cfg = load_config("ur5")
    rob = cfg.robot
    acts = rob.actuators.actuators
    mixed = ActuatorSet("mixed", tuple(replace(a, speed_torque="flat") if i < 3 else a for i, a in enumerate(acts)))
    q = np.deg2rad([[10, -60, 80, -40, 60, 20], [0, -90, 45, 30, -70, 0]])
    cap = evaluate(rob, q, mixed, velocity=True, levels=(Level(vel_lin=0.5),))
    R = rob.transmission @ np.linalg.inv(cap.dynamics.jacobian)  # rotor speed per task velocity
    k = np.array([0, 0, 0] + [a.peak_torque / a.max_speed for a in acts[3:]])
    expect = k * np.linalg.norm(R[:, :, :3], axis=2)
    np.testing.assert_allclose(cap.S_v, np.concatenate([expect, expect], axis=1), rtol=1e-9, atol=1e-12)
    flat = ActuatorSet("flat", tuple(replace(a, speed_torque="flat") for a in acts))
    cap = evaluate(rob, q, flat, velocity=True, levels=(Level(vel_lin=0.5),))
    assert not np.any(cap.S_v) and not np.any(cap.S_w)
    A_v = cap.dce.A[:, :, 0]
    slack = cap.dce.T - cap.C_v * 0.25
    intercept = np.min(np.where(A_v > 0, slack / np.where(A_v > 0, A_v, 1), np.inf), axis=1)
    # θ̇_max stays a hard limit: beyond it (worst-case rotor speed over the directions of ‖v‖) the
    # level reports 0 (speed_infeasible), flat or not
    max_speed = np.array([a.max_speed for a in acts])
    beyond = np.any(np.linalg.norm(R[:, :, :3], axis=2) * 0.5 > max_speed, axis=1)
    assert beyond.tolist() == [False, True]  # both cases
    np.testing.assert_allclose(cap.level_curves[0].x_intercept, np.where(beyond, 0.0, intercept), rtol=1e-9)
    assert cap.level_speed_infeasible[0].tolist() == beyond.tolist()
    panda = load_config("panda").robot
    pflat = ActuatorSet("flat", tuple(replace(a, speed_torque="flat") for a in panda.actuators.actuators))
    pcap = evaluate(panda, np.full((2, 7), 0.4), pflat, velocity=True)
    assert not np.any(pcap.S_v) and not np.any(pcap.S_w)
    assert np.any(evaluate(panda, np.full((2, 7), 0.4), velocity=True).S_v)
