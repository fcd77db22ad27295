"""Retime on real arms: the arc-length path, the torque coefficients against Pinocchio's RNEA,
convergence as the stages double, feasibility and tightness under ``check``, conservativeness of
the linear speed–torque treatment under a dense speed search."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import quad

import pipeline as dc
from pipeline.dce import dynamics as dyn
from pipeline.dce import retime as rt
from pipeline.dce import trajectory as tr
from tests.dce.retime_paths import curved
from tests.tolerance import assert_close


@pytest.fixture(scope="module")
def planar2():
    return dc.load_config("planar2")


def test_path_is_the_spline_by_arc_length(planar2):
    rob = planar2.robot
    t, q = curved(rob)
    path = rt.path_stages(t, q, 41)
    spline = tr.cubic_spline(t, q, np.zeros(2), np.zeros(2))
    speed = lambda x: float(np.linalg.norm(spline(x, 1)))  # noqa: E731
    for i in (5, 20, 33):
        assert_close(quad(speed, t[0], path.t[i], limit=200, epsabs=1e-13)[0], path.s[i], rtol=1e-9)
        assert_close(path.q[i], spline(path.t[i]), rtol=1e-12)
    assert_close(np.diff(path.s), np.full(40, path.s[-1] / 40), rtol=1e-12)
    assert_close(np.linalg.norm(path.dq, axis=1), np.ones(41), rtol=1e-12)
    # q'' by finite differences of q(s) at an interior stage
    fine = rt.path_stages(t, q, 4001)
    k, h = 2000, fine.s[1] - fine.s[0]
    assert_close((fine.q[k + 1] - 2 * fine.q[k] + fine.q[k - 1]) / h**2, fine.ddq[k], rtol=1e-4, atol=1e-4)


@pytest.mark.parametrize("name", ["planar2", "ur5"])
def test_coefficients_are_the_motor_torques_of_rnea(name):
    """a u + b x + c = G⁻ᵀ (RNEA(q, q′ṡ, q′u + q″x) + Gᵀ J_m G q̈) for random (u, x)."""
    cfg = dc.load_config(name)
    rob, acts = cfg.robot, cfg.actuator_sets[0]
    path = rt.path_stages(*curved(rob), 25)
    coef = rt.coefficients(rob, path, acts)
    model = rob.model_for(acts)
    data = model.createData()
    G = rob.transmission
    R = dyn.reflected_rotor_inertia(G, acts.rotor_inertia)
    rng = np.random.default_rng(1)
    for i in (3, 12, 20):
        u, x = rng.normal(), rng.uniform(0, 4)
        qd, qdd = path.dq[i] * np.sqrt(x), path.dq[i] * u + path.ddq[i] * x
        want = np.linalg.solve(G.T, pin.rnea(model, data, path.q[i], qd, qdd) + R @ qdd)
        assert_close(coef.a[i] * u + coef.b[i] * x + coef.c[i], want, rtol=1e-9, atol=1e-12)


def test_cycle_time_converges_as_the_stages_double(planar2):
    """On a curved 2-DOF path the cycle time settles: each doubling changes it less, by at least
    1.5x, and the last doubling by under 0.5 % (collocation: first order in the stage length; the
    rest-to-rest spline's curvature grows like s^-1/2 at the ends, which slows the first steps)."""
    t, q = curved(planar2.robot, seed=3)
    times = [dc.retime(planar2, t, q, stages=m).cycle_time for m in (401, 801, 1601, 3201)]
    steps = np.abs(np.diff(times))
    assert np.all(steps[1:] < steps[:-1] / 1.5), times
    assert steps[-1] < 5e-3 * times[-1]


@pytest.mark.parametrize("name", ["puma560", "ur5", "panda"])
def test_feasible_and_tight_under_check(name):
    """``check`` of the retimed trajectory: feasible, on the limit somewhere (usage in [0.99, 1]),
    and no uniform speed-up left (time_scale_max in [1, 1.01])."""
    cfg = dc.load_config(name)
    rob, acts = cfg.robot, cfg.actuator_sets[0]
    t, q = curved(rob)
    r = dc.retime(cfg, t, q, stages=400)
    ck = dc.check_trajectory(rob, r.t, r.path.q, r.qd, r.qdd, actuators=acts)
    s = ck.summary()["sets"][0]
    assert ck.feasible
    assert 0.99 <= s["worst"]["usage"] <= 1 + 1e-6
    assert 1.0 <= s["time_scale_max"] <= 1.01
    assert r.cycle_time < r.uniform_cycle_time
    assert r.summary()["limiting"]


@pytest.mark.parametrize("name", ["planar2", "ur5"])
def test_linear_speed_torque_is_never_violated(name):
    """Dense search over ṡ at each stage, torques by RNEA and the true curve τ_p (1 − |θ̇|/θ̇_max)
    written here: (1) every ṡ the final tangent-line rows accept with the stage's s̈ is within
    the true curve (the linearisation is conservative); (2) the retimed point is accepted; (3) the
    speed term holds over the whole stage: |τ_m(s_i)| ≤ τ_p (1 − |G q′| ṡ/θ̇_max) for ṡ between
    ṡ_i and ṡ_{i+1}."""
    cfg = dc.load_config(name)
    rob, acts = cfg.robot, cfg.actuator_sets[0]
    assert not acts.flat_speed_torque.any()
    path = rt.path_stages(*curved(rob, seed=5), 120)
    coef = rt.coefficients(rob, path, acts)
    prof, iterations, rows = rt.retime_profile(coef, path, acts, x_start=0.0, x_end=0.0)
    assert iterations >= 1
    model = rob.model_for(acts)
    data = model.createData()
    G = rob.transmission
    R = dyn.reflected_rotor_inertia(G, acts.rotor_inertia)

    def usage(i: int, u: float, sd: float, sd_cap: float) -> float:
        qd, qdd = path.dq[i] * sd, path.dq[i] * u + path.ddq[i] * sd**2
        tau = np.linalg.solve(G.T, pin.rnea(model, data, path.q[i], qd, qdd) + R @ qdd)
        cap = acts.peak_torque * (1 - np.abs(G @ path.dq[i]) * sd_cap / acts.max_speed)
        return float(np.max(np.abs(tau) / np.maximum(cap, 1e-300)))

    top = 1.5 * float(np.sqrt(prof.x.max()))
    accepted = worst = 0
    for i in range(len(path.s) - 1):
        u = prof.u[i]
        assert np.all(rows.p[i] * u + rows.r[i] * prof.x[i] <= rows.w[i] + 1e-9 * rows.scale)
        for sd in np.linspace(0.0, top, 60):
            if np.all(rows.p[i] * u + rows.r[i] * sd**2 <= rows.w[i]):
                accepted += 1
                assert usage(i, u, sd, sd) <= 1.0, (i, sd)
        sd_i = float(np.sqrt(prof.x[i]))
        for sd in np.linspace(sd_i, np.sqrt(prof.x[i + 1]), 5):
            worst = max(worst, usage(i, u, sd_i, sd))
    assert accepted > len(path.s)
    assert 0.99 <= worst <= 1.0


def test_static_overload_names_the_first_stage_and_joint():
    """A payload too heavy to hold: PathInfeasible (exit code 1) at the first stage where gravity
    alone (Pinocchio, on the arm carrying the payload) needs more than a peak torque."""
    from pipeline.dce.payload import with_payload
    from pipeline.model.levels import PayloadGeometry

    cfg = dc.load_config("puma560")
    rob, acts = cfg.robot, cfg.actuator_sets[0]
    t, q = curved(rob)
    with pytest.raises(rt.PathInfeasible, match="static overload") as err:
        dc.retime(cfg, t, q, stages=50, payload=60.0)
    assert err.value.exit_code == 1
    path = rt.path_stages(t, q, 50)
    model = with_payload(rob, PayloadGeometry(), 60.0).model_for(acts)
    data = model.createData()
    G = rob.transmission
    over = [
        np.abs(np.linalg.solve(G.T, pin.computeGeneralizedGravity(model, data, x))) > acts.peak_torque for x in path.q
    ]
    first = next(i for i, o in enumerate(over) if o.any())
    assert (err.value.stage, err.value.joint) == (first, int(np.argmax(over[first])))


def test_boundary_speeds_come_from_the_end_velocities(planar2):
    """A path that starts moving: the clamped spline's start velocity v0 is the retimed q̇ at the
    first stage (ṡ_0 = ‖v0‖ along q′(0) = v0/‖v0‖); too fast a start cannot be run."""
    rob = planar2.robot
    t, q = curved(rob, seed=3)
    v0 = np.array([0.2, -0.1])
    r = dc.retime(planar2, t, q, stages=300, start_velocity=v0)
    assert_close(r.qd[0], v0, rtol=1e-9)
    assert_close(r.qd[-1], np.zeros(2), atol=1e-12)
    rest = dc.retime(planar2, t, q, stages=300)
    assert r.cycle_time < rest.cycle_time
    with pytest.raises(rt.PathInfeasible):
        dc.retime(planar2, t, q, stages=300, start_velocity=v0 * 1e3)


def test_acceleration_limits_hold_and_an_infinite_one_is_none(planar2):
    t, q = curved(planar2.robot, seed=3)
    free = dc.retime(planar2, t, q, stages=300)
    a1 = 0.5 * float(np.abs(free.qdd[:, 0]).max())
    r = dc.retime(planar2, t, q, stages=300, acc_limit=np.array([a1, np.inf]))
    assert np.abs(r.qdd[:, 0]).max() <= a1 * (1 + 1e-9)
    assert r.cycle_time > free.cycle_time
    assert "acceleration" in {x["kind"] for x in r.summary()["limiting"]}
    same = dc.retime(planar2.robot, t, q, stages=300, acc_limit=np.array([np.inf, np.inf]),
                     actuators=planar2.actuator_sets[0])  # fmt: skip
    assert_close(same.cycle_time, free.cycle_time, rtol=1e-12)


def test_to_polars_has_one_row_per_stage_with_consistent_torques(planar2):
    t, q = curved(planar2.robot, seed=3)
    r = dc.retime(planar2, t, q, stages=120)
    df = r.to_polars()
    assert df.height == 120 and df["t"][-1] == pytest.approx(r.cycle_time, rel=1e-15)
    check = dc.check_trajectory(planar2.robot, r.t, r.path.q, r.qd, r.qdd, actuators=planar2.actuator_sets[0])
    assert_close(df.select("torque1", "torque2").to_numpy(), check.sets[0].torque, rtol=1e-9, atol=1e-12)
