"""Retime against closed forms: a 1-DOF horizontal joint of inertia I moving d from rest to rest.

The solver (:mod:`pipeline.dce.retime`) is fed the 1-DOF problem directly: τ = I s̈ (a = I,
b = c = 0), q′ = 1, G = 1. The references are derived here, not taken from the code.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.special import lambertw

from pipeline.dce import retime as rt
from pipeline.model.actuators import Actuator, ActuatorSet
from tests.tolerance import assert_close


def one_dof(d: float, inertia: float, peak: float, speed: float, stages: int, model: str) -> rt.Profile:
    s = np.linspace(0.0, d, stages)
    path = rt.Path(s, s.copy(), s[:, None], np.ones((stages, 1)), np.zeros((stages, 1)))
    acts = ActuatorSet("one", (Actuator("m", peak, speed, 0.0, 0.0, None, model),))
    M = stages
    coef = rt.Coefficients(
        np.full((M, 1), inertia), np.zeros((M, 1)), np.zeros((M, 1)), np.ones((M, 1)),
        np.full(M, speed**2), np.ones(M, int), np.zeros(M, int),
    )  # fmt: skip
    prof, _, _ = rt.retime_profile(coef, path, acts, x_start=0.0, x_end=0.0)
    return prof


@pytest.mark.parametrize(("d", "inertia", "peak"), [(2.0, 0.5, 3.0), (0.3, 2.0, 40.0)])
def test_flat_torque_is_bang_bang(d, inertia, peak):
    """Full acceleration τ_p/I to d/2, full braking after: d/2 = ½ (τ_p/I) (T/2)², T = 2√(d I/τ_p)."""
    prof = one_dof(d, inertia, peak, 1e6, 101, "flat")  # the switch at the middle stage
    assert_close(prof.cycle_time, 2 * np.sqrt(d * inertia / peak), rtol=1e-6)
    assert np.all(np.abs(np.abs(prof.u[:-1]) - peak / inertia * (1 - rt.MARGIN)) <= 1e-6 * peak / inertia)


def test_speed_limit_gives_the_trapezoid():
    """Accelerate at α = τ_p/I to ω (distance ω²/2α), cruise, brake: T = d/ω + ω/α."""
    d, inertia, peak, w = 4.0, 1.0, 1.0, 1.0  # switch points s = 0.5, 3.5 on the stages (Δ = 0.5)
    for stages in (9, 17):
        prof = one_dof(d, inertia, peak, w, stages, "flat")
        assert_close(prof.cycle_time, d / w + w / (peak / inertia), rtol=1e-6)


def lambert_time(d: float, inertia: float, peak: float, w0: float) -> float:
    """T = 2 T_m [1 + c + W₀(−e^{−(1+c)})], T_m = I ω₀/τ_p, c = d τ_p/(2 I ω₀²).

    Derivation: full torque I ω̇ = τ_p (1 − ω/ω₀) from rest gives ω = ω₀ (1 − e^{−t/T_m}) and
    θ = ω₀ (t − T_m (1 − e^{−t/T_m})); braking mirrors it, so θ(t₁) = d/2 at t₁ = T/2. With
    τ = t₁/T_m: τ − 1 + e^{−τ} = c. Then w = τ − 1 − c satisfies w = −e^{−(1+c)} e^{−w}, i.e.
    w e^w = −e^{−(1+c)} ∈ (−1/e, 0), and τ > c (so w > −1) picks the principal branch W₀."""
    tm, c = inertia * w0 / peak, d * peak / (2 * inertia * w0**2)
    return float(2 * tm * (1 + c + lambertw(-np.exp(-(1 + c)), 0).real))


def ode_time(d: float, inertia: float, peak: float, w0: float) -> float:
    """The same optimum by integration: I ω̇ = τ_p (1 − ω/ω₀) from rest until θ = d/2; braking is its
    time mirror (|τ| ≤ τ_p (1 − |ω|/ω₀) in both directions), so T = 2 t(d/2)."""

    def half(t, y):
        return y[0] - d / 2

    half.terminal = True
    sol = solve_ivp(lambda t, y: [y[1], peak / inertia * (1 - y[1] / w0)], (0, 1e3), [0.0, 0.0],
                    events=half, rtol=1e-12, atol=1e-14)  # fmt: skip
    return 2 * float(sol.t_events[0][0])


@pytest.mark.parametrize(("d", "inertia", "peak", "w0"), [(2.0, 0.5, 3.0, 4.0), (1.0, 1.0, 2.0, 1.0)])
def test_lambert_form_is_the_exact_optimum(d, inertia, peak, w0):
    assert_close(lambert_time(d, inertia, peak, w0), ode_time(d, inertia, peak, w0), rtol=1e-9)


@pytest.mark.parametrize(("d", "inertia", "peak", "w0"), [(2.0, 0.5, 3.0, 4.0), (1.0, 1.0, 2.0, 1.0)])
def test_linear_speed_torque_is_conservative_and_close(d, inertia, peak, w0):
    """The tangent-line method's T is at least the exact optimum (every iterate is feasible in
    continuous time here: the speed term holds at both ends of each stage) and within 0.25 % of
    it at 1000 stages; the gap falls with the stage count (O(1/stages))."""
    exact = lambert_time(d, inertia, peak, w0)
    gaps = []
    for stages in (251, 1001):
        T = one_dof(d, inertia, peak, w0, stages, "linear").cycle_time
        assert T >= exact * (1 - 1e-12)
        gaps.append(T / exact - 1)
    assert gaps[1] <= 2.5e-3
    assert gaps[1] < gaps[0] / 2.5


def horizontal_planar2(model: str, peak: float, speed: float):
    """planar2 with gravity off (a horizontal arm), joint 1 driven by (peak [N·m], speed [rad/s],
    ``model``), joint 2 held by a motor too strong to bind; and the joint-1 inertia seen from
    joint 1 with joint 2 at 0.7 rad: Pinocchio's M₁₁ plus the reflected rotor inertia G₁₁² J_m."""
    import dataclasses

    import pinocchio as pin

    import pipeline as dc

    cfg = dc.load_config("planar2")
    rob = cfg.robot
    model_ = pin.Model(rob.model)
    model_.gravity = pin.Motion.Zero()
    rob = dataclasses.replace(rob, model=model_)
    a1, a2 = cfg.actuator_sets[0].actuators
    acts = ActuatorSet("h", (dataclasses.replace(a1, peak_torque=peak, max_speed=speed, speed_torque=model),
                             dataclasses.replace(a2, peak_torque=1e3, max_speed=1e4, speed_torque="flat")))  # fmt: skip
    m = rob.model_for(acts)
    G = rob.transmission[0, 0]
    inertia = pin.crba(m, m.createData(), np.array([0.0, 0.7]))[0, 0] + G**2 * a1.rotor_inertia
    return rob, acts, inertia, G


@pytest.mark.parametrize("model", ["flat", "linear"])
def test_one_joint_of_a_horizontal_arm_end_to_end(model):
    """The same closed forms through dcmap's dynamics: joint 1 of a horizontal planar2 moves d
    (joint 2 still): joint-side peak G τ_p, no-load speed θ̇_max/G."""
    import pipeline as dc

    peak, speed, d = 0.5, 200.0, 1.2
    rob, acts, inertia, G = horizontal_planar2(model, peak, speed if model == "linear" else 1e5)
    t = np.linspace(0.0, 2.0, 21)
    u = t / 2.0
    q = np.column_stack([d * (10 * u**3 - 15 * u**4 + 6 * u**5), np.full_like(t, 0.7)])
    r = dc.retime(rob, t, q, actuators=acts, stages=1001)
    if model == "flat":
        assert_close(r.cycle_time, 2 * np.sqrt(d * inertia / (G * peak)), rtol=1e-6)
    else:
        exact = lambert_time(d, inertia, G * peak, speed / G)
        assert exact * (1 - 1e-12) <= r.cycle_time <= exact * (1 + 2.5e-3)
