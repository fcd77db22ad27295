"""Trajectory check (pipeline.dce.trajectory), against independent computations: Pinocchio's RNEA on
a model with the rotor inertia as armature (A + Gᵀ J_m G for a diagonal G), a model rebuilt with the
payload as a point mass, the speed–torque curve written out here, a dense grid of time scales s,
and the analytic derivatives of a known q(t)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from pipeline.dce import trajectory as tr
from pipeline.errors import InputError
from pipeline.model.actuators import Actuator, ActuatorSet
from pipeline.model.config import load_config
from pipeline.model.robot import load_robot


@pytest.fixture(scope="module")
def puma():
    cfg = load_config("puma560")
    return cfg.robot, [cfg.actuator_set(s.name) for s in cfg.actuator_sets]


def smooth_move(robot, N: int = 41, T: float = 2.0, scale: float = 1.0):
    """A rest-to-rest cosine blend between two poses of the PUMA, run ``scale`` times faster."""
    t = np.linspace(0.0, T, N)
    q0 = np.deg2rad([0, -45, 135, 0, 45, 0])
    q1 = np.deg2rad([60, -20, 100, 30, 20, 40])
    w = np.pi / T
    u, du, ddu = (1 - np.cos(w * t)) / 2, w * np.sin(w * t) / 2, w * w * np.cos(w * t) / 2
    d = q1 - q0
    return t / scale, q0 + d * u[:, None], scale * d * du[:, None], scale**2 * d * ddu[:, None]


def reference_model(robot, acts, payload: float = 0.0):
    """The link model with the motor masses, the rotor inertia as armature (diagonal G: G_jj² I_j)
    and, if any, the payload as a point mass at the operational frame's origin."""
    G = robot.transmission
    assert np.allclose(G, np.diag(np.diag(G)))
    model = robot.model_for(acts).copy()
    model.armature = np.diag(G) ** 2 * acts.rotor_inertia
    if payload:
        f = model.frames[robot.frame_id]
        point = pin.Inertia(payload, np.array(f.placement.translation), np.zeros((3, 3)))
        model.inertias[f.parentJoint] = model.inertias[f.parentJoint] + point
    return model


def reference_torque(robot, acts, q, qd, qdd, payload: float = 0.0) -> np.ndarray:
    """Motor torques G⁻ᵀ RNEA(q, q̇, q̈), one Pinocchio call per sample."""
    model = reference_model(robot, acts, payload)
    data = model.createData()
    tau = np.array([pin.rnea(model, data, a, b, c) for a, b, c in zip(q, qd, qdd)])
    return tau / np.diag(robot.transmission)


def reference_feasible(robot, acts, q, qd, qdd) -> np.ndarray:
    """(N,) bool, the linear speed–torque curve written out: |τ_m| ≤ Υ (1 − |θ̇|/θ̇_max), |θ̇| ≤ θ̇_max."""
    tau = reference_torque(robot, acts, q, qd, qdd)
    w = np.abs(qd * np.diag(robot.transmission))
    cap = acts.peak_torque * (1 - w / acts.max_speed)
    return np.all((np.abs(tau) <= cap) & (w <= acts.max_speed), axis=1)


def test_armature_is_the_reflected_rotor_inertia(puma):
    robot, (acts, _) = puma
    model = reference_model(robot, acts)
    q = np.deg2rad([10, -30, 120, 5, 40, 7])
    M = pin.crba(model, model.createData(), q)
    M = np.triu(M) + np.triu(M, 1).T
    G = robot.transmission
    M0 = pin.crba(robot.model, robot.model.createData(), q)
    M0 = np.triu(M0) + np.triu(M0, 1).T
    assert np.allclose(M, M0 + G.T @ np.diag(acts.rotor_inertia) @ G, rtol=1e-12, atol=1e-12)


def test_motor_torques_match_rnea_with_rotor_inertia(puma):
    robot, sets = puma
    rng = np.random.default_rng(3)
    N = 30
    t = np.linspace(0, 1, N)
    q = robot.lower + (robot.upper - robot.lower) * rng.random((N, robot.n))
    q[:, [3, 5]] = rng.uniform(-1.5, 1.5, (N, 2))  # continuous joints: no jump > π (unwrapping)
    qd, qdd = rng.normal(0, 1.5, (N, robot.n)), rng.normal(0, 5.0, (N, robot.n))
    s = tr.prepare(robot, t, q, qd, qdd)
    res = tr.check(robot, s, sets)
    for c in res.sets:
        ref = reference_torque(robot, c.actuators, q, qd, qdd)
        assert np.allclose(c.torque, ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())
        g = reference_torque(robot, c.actuators, q, 0 * qd, 0 * qdd)
        assert np.allclose(c.gravity, g, rtol=1e-9, atol=1e-12)


def test_payload_matches_a_model_rebuilt_with_a_point_mass(puma):
    robot, sets = puma
    t, q, qd, qdd = smooth_move(robot, N=12)
    res = tr.check(robot, tr.prepare(robot, t, q, qd, qdd), sets[:1], payload=2.5)
    ref = reference_torque(robot, sets[0], q, qd, qdd, payload=2.5)
    assert np.allclose(res.sets[0].torque, ref, rtol=1e-9, atol=1e-10)
    bare = tr.check(robot, tr.prepare(robot, t, q, qd, qdd), sets[:1])
    assert not np.allclose(bare.sets[0].torque, ref, rtol=1e-3)


def test_capacity_margins_and_limiting_joint(puma):
    robot, sets = puma
    t, q, qd, qdd = smooth_move(robot)
    c = tr.check(robot, tr.prepare(robot, t, q, qd, qdd), sets[:1]).sets[0]
    acts = c.actuators
    w = np.abs(qd * np.diag(robot.transmission))
    cap = acts.peak_torque * (1 - w / acts.max_speed)
    tau = reference_torque(robot, acts, q, qd, qdd)
    assert np.allclose(c.capacity, cap, rtol=1e-12)
    assert np.allclose(c.margin, cap - np.abs(tau), atol=1e-9)
    assert np.array_equal(c.limiting, np.argmax(np.abs(tau) / cap, axis=1))
    assert c.feasible == bool(np.all(reference_feasible(robot, acts, q, qd, qdd)))


def _grid_check(robot, acts, traj, ts: tr.TimeScale, grid: np.ndarray) -> None:
    """Every s of ``grid`` (away from the component ends) is feasible, re-evaluated at that
    speed independently, exactly when ts.components contains it."""
    t, q, qd, qdd = traj
    comps = ts.components
    ends = comps[np.isfinite(comps)]
    for s in grid:
        if ends.size and np.min(np.abs(ends - s)) < 1e-6 * s:
            continue
        ok = bool(np.all(reference_feasible(robot, acts, q, s * qd, s * s * qdd)))
        inside = bool(np.any((comps[:, 0] <= s) & (s <= comps[:, 1])))
        assert ok == inside, (s, ok, comps)


@pytest.mark.slow
def test_time_scale_against_a_dense_grid_and_at_the_limiting_sample(puma):
    robot, sets = puma
    traj = smooth_move(robot)
    t, q, qd, qdd = traj
    for c in tr.check(robot, tr.prepare(robot, t, q, qd, qdd), sets).sets:
        ts = c.time_scale
        assert ts.contains_one and ts.lo == 0.0 and 1.0 < ts.hi < np.inf
        _grid_check(robot, c.actuators, traj, ts, np.linspace(0.02, 3.0, 150))
        lim = ts.limit_hi
        assert lim is not None and lim.kind == "torque"
        k = lim.sample
        sl = slice(k, k + 1)
        for f, expected in ((1 - 1e-6, True), (1 + 1e-6, False)):
            s = ts.hi * f
            assert bool(reference_feasible(robot, c.actuators, q[sl], s * qd[sl], s * s * qdd[sl])[0]) is expected


def test_faster_run_is_infeasible_and_reports_how_much_slower(puma):
    robot, sets = puma
    t, q, qd, qdd = smooth_move(robot)
    base = tr.check(robot, tr.prepare(robot, t, q, qd, qdd), sets[:1]).sets[0].time_scale
    k = 1.25 * base.hi
    fast = smooth_move(robot, scale=k)
    c = tr.check(robot, tr.prepare(robot, *fast), sets[:1]).sets[0]
    assert not c.feasible and not c.time_scale.contains_one
    assert c.time_scale.slower == pytest.approx(1 / 1.25, rel=1e-9)
    assert c.time_scale.max == c.time_scale.slower
    assert not np.all(reference_feasible(robot, c.actuators, *fast[1:]))


def test_feasible_only_with_the_redesigned_set(puma):
    """The fast run fails with the original motors (joint 1 near its rotor speed limit) and passes
    with a redesign of twice the peak torques and rotor speeds."""
    robot, sets = puma
    t, q, qd, qdd = smooth_move(robot)
    base = tr.check(robot, tr.prepare(robot, t, q, qd, qdd), sets[:1]).sets[0].time_scale
    fast = smooth_move(robot, scale=1.2 * base.hi)
    stronger = ActuatorSet(
        "stronger",
        tuple(Actuator(a.name, 2 * a.peak_torque, 2 * a.max_speed, a.rotor_inertia) for a in sets[0].actuators),
    )
    res = tr.check(robot, tr.prepare(robot, *fast), [sets[0], stronger])
    verdict = [c.feasible for c in res.sets]
    assert verdict == [False, True]
    ref = [bool(np.all(reference_feasible(robot, a, *fast[1:]))) for a in (sets[0], stronger)]
    assert ref == verdict
    assert not res.feasible


def test_two_component_feasible_set_reports_the_one_containing_one():
    """Gravity against a fast segment: planar2's first link horizontal, decelerating against
    gravity, with a steep speed–torque curve. At s = 1/2.5 the motor runs out (capacity falls
    faster with speed than the inertial term helps); at s = 1 it holds again. Built so that
    S = [0, 0.5/2.5] ∪ [2/2.5, ~3.28/2.5] (module docstring's quadratics)."""
    robot = load_robot("planar2")
    G = np.diag(robot.transmission)
    q_h = np.zeros(2)
    model = robot.model
    data = model.createData()
    g = pin.computeGeneralizedGravity(model, data, q_h)
    M = pin.crba(model, data, q_h)
    if abs(g[0]) < 1e-3:  # first link not horizontal at q = 0: turn it a quarter
        q_h = np.array([np.pi / 2, 0.0])
        g = pin.computeGeneralizedGravity(model, data, q_h)
        M = pin.crba(model, data, q_h)
    gm = g[0] / G[0]
    peak = abs(gm) / 0.9
    a_m = -np.sign(gm) * 0.625 * peak  # inertial motor torque at s = 1, against gravity
    alpha = a_m * G[0] / M[0, 0]  # rotor inertia 0 for motor 1
    w = 0.625  # |θ̇| / θ̇_max at s = 1
    max_speed = 100.0
    v = w * max_speed / abs(G[0])
    strong = Actuator("strong", 1e3, 1e4, 0.0)
    acts = ActuatorSet("built", (Actuator("m1", peak, max_speed, 0.0), strong))
    delta = 2e-4
    t = np.linspace(-delta, delta, 5)
    q = np.column_stack([q_h[0] + v * t + 0.5 * alpha * t * t, np.zeros_like(t)])
    qd = np.column_stack([v + alpha * t, np.zeros_like(t)])
    qdd = np.column_stack([np.full_like(t, alpha), np.zeros_like(t)])
    c = tr.check(robot, tr.prepare(robot, t, q, qd, qdd), [acts]).sets[0]
    ts = c.time_scale
    assert len(ts.components) == 2
    assert ts.contains_one and c.feasible
    assert ts.lo == pytest.approx(2 / 2.5, rel=1e-2) and ts.hi == pytest.approx(3.28 / 2.5, rel=1e-2)
    assert ts.components[0, 0] == 0 and ts.components[0, 1] == pytest.approx(0.5 / 2.5, rel=1e-2)
    assert ts.limit_lo is not None and ts.limit_lo.joint == 0
    grid = np.linspace(0.01, 1.6, 160)
    model_ref = robot.model_for(acts)
    for s in grid:
        if np.min(np.abs(ts.components[np.isfinite(ts.components)] - s)) < 1e-6:
            continue
        tau = np.array([pin.rnea(model_ref, data, a, s * b, s * s * e) for a, b, e in zip(q, qd, qdd)]) / G
        wk = np.abs(s * qd * G)
        cap = acts.peak_torque * (1 - wk / acts.max_speed)
        ok = bool(np.all((np.abs(tau) <= cap) & (wk <= acts.max_speed)))
        assert ok == bool(np.any((ts.components[:, 0] <= s) & (s <= ts.components[:, 1]))), s


def test_at_rest_is_unbounded_and_thermal_rms_is_gravity(puma):
    robot, sets = puma
    N = 6
    t = np.linspace(0, 1, N)
    q = np.tile(np.deg2rad([0, -45, 135, 0, 45, 0]), (N, 1))
    acts = sets[0]
    g = reference_torque(robot, acts, q[:1], 0 * q[:1], 0 * q[:1])[0]
    rated = ActuatorSet(
        "rated",
        tuple(
            Actuator(a.name, a.peak_torque, a.max_speed, a.rotor_inertia, a.mass, continuous_torque=c)
            for a, c in zip(acts.actuators, np.maximum(np.abs(g), 1e-3) * [2, 0.5, 2, 2, 2, 2])
        ),
    )
    res = tr.check(robot, tr.prepare(robot, t, q), [acts, rated])
    for c in res.sets:
        assert c.feasible
        assert c.time_scale.hi == np.inf and c.time_scale.limit_hi is None
        assert np.allclose(c.rms, np.abs(g), rtol=1e-9, atol=1e-12)
    assert res.sets[0].thermal_ok is None
    assert res.sets[1].thermal_ok is False
    assert np.isclose(res.sets[1].thermal_usage[1], 2.0)


def test_rms_torque_is_the_cycle_rms():
    t = np.linspace(0, 2 * np.pi, 2001)
    tau = np.column_stack([np.sin(t), 3 * np.cos(2 * t), np.full_like(t, -2.0)])
    assert np.allclose(tr.rms_torque(t, tau), [1 / np.sqrt(2), 3 / np.sqrt(2), 2.0], rtol=1e-5)


def _known(t):
    """q(t) within the PUMA limits and its analytic derivatives; max |q⁗| = 0.3 * 2.5⁴."""
    w = np.array([2.5, 1.7, 2.1, 2.4, 1.9, 2.2])
    mid = np.deg2rad([0, -45, 135, 0, 45, 0])
    ph = np.arange(6)
    q = mid + 0.3 * np.sin(w * t[:, None] + ph)
    qd = 0.3 * w * np.cos(w * t[:, None] + ph)
    qdd = -0.3 * w * w * np.sin(w * t[:, None] + ph)
    return q, qd, qdd, 0.3 * w.max() ** 4


def test_spline_derivatives_converge_at_second_order(puma):
    robot, _ = puma
    errs = []
    for N in (41, 81, 161):
        t = np.linspace(0, 4, N)
        h = t[1] - t[0]
        q, qd, qdd, q4 = _known(t)
        s = tr.prepare(robot, t, q)
        assert s.derived == ("qd", "qdd")
        inner = (t > 0.5) & (t < 3.5)
        e2 = np.abs(s.qdd - qdd)[inner].max()
        e1 = np.abs(s.qd - qd)[inner].max()
        assert e2 <= 0.5 * h * h * q4 and e1 <= 0.5 * h * h * q4
        errs.append(e2)
    ratios = np.array(errs[:-1]) / np.array(errs[1:])
    assert np.all((ratios > 3.0) & (ratios < 5.5)), ratios


def test_clamped_spline_uses_the_end_velocities(puma):
    robot, _ = puma
    t = np.linspace(0, 4, 81)
    q, qd, _, _ = _known(t)
    s = tr.prepare(robot, t, q, start_velocity=qd[0], end_velocity=qd[-1])
    assert np.allclose(s.qd[[0, -1]], qd[[0, -1]], atol=1e-12)


@pytest.mark.parametrize(
    "case, key, words",
    [
        ("short", "t", "at least 4 samples"),
        ("order", "t", "strictly increasing: sample 3"),
        ("nan", "q2", "sample 5"),
        ("limits", "q3", "sample 7 (t = 0.7 s)"),
    ],
)
def test_bad_input_is_one_line(puma, case, key, words):
    robot, _ = puma
    t = np.linspace(0, 1, 11)
    q = np.tile(np.deg2rad([0, -45, 135, 0, 45, 0]), (11, 1))
    if case == "short":
        t, q = t[:3], q[:3]
    elif case == "order":
        t[3] = t[2]
    elif case == "nan":
        q[5, 1] = np.nan
    else:
        q[7, 2] = 4.0
    with pytest.raises(InputError) as e:
        tr.prepare(robot, t, q, source="traj.csv")
    msg = e.value.one_line()
    assert msg.startswith(f"traj.csv: {key}: ") and words in msg and "\n" not in msg


def test_catalogue_continuous_torque_column(tmp_path):
    from pipeline.errors import CatalogError
    from pipeline.model.actuators import load_catalog

    p = tmp_path / "cat.csv"
    head = "name,peak_torque[N*m],max_speed[rad/s],rotor_inertia[kg*m^2],continuous_torque[N*m]\n"
    p.write_text(head + "a,1.0,100,1e-4,0.4\nb,2.0,100,2e-4,\n")
    cat = load_catalog(p)
    assert cat["a"].continuous_torque == 0.4 and cat["b"].continuous_torque is None
    acts = ActuatorSet("s", (cat["a"], cat["b"]))
    assert acts.continuous_torque[0] == 0.4 and np.isnan(acts.continuous_torque[1])
    p.write_text(head + "a,1.0,100,1e-4,-1\n")
    with pytest.raises(CatalogError, match="continuous_torque"):
        load_catalog(p)


def test_task_motion_matches_pinocchio_frame_velocity_and_acceleration(puma):
    robot, sets = puma
    t, q, qd, qdd = smooth_move(robot, N=9)
    res = tr.check(robot, tr.prepare(robot, t, q, qd, qdd), sets[:1])
    model, data = robot.model, robot.model.createData()
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    for k in range(len(t)):
        pin.forwardKinematics(model, data, q[k], qd[k], qdd[k])
        pin.updateFramePlacements(model, data)
        v = pin.getFrameVelocity(model, data, robot.frame_id, lwa)
        a = pin.getFrameClassicalAcceleration(model, data, robot.frame_id, lwa)
        assert res.task.vel_lin[k] == pytest.approx(np.linalg.norm(v.linear), rel=1e-9, abs=1e-12)
        assert res.task.vel_ang[k] == pytest.approx(np.linalg.norm(v.angular), rel=1e-9, abs=1e-12)
        assert res.task.acc_lin[k] == pytest.approx(np.linalg.norm(a.linear), rel=1e-9, abs=1e-12)
        assert res.task.acc_ang[k] == pytest.approx(np.linalg.norm(a.angular), rel=1e-9, abs=1e-12)


def test_point_utilisation_is_one_over_the_dce_point_scale():
    """planar2 (no angular rows: the Coriolis bound is exact) against evaluate() with each sample's point."""
    from pipeline.dce.capability import evaluate
    from pipeline.model.levels import PerformancePoint

    robot = load_robot("planar2")
    t = np.linspace(0, 1, 6)
    q = np.column_stack([0.3 + 0.5 * t, 0.8 - 0.4 * t**2])
    res = tr.check(robot, tr.prepare(robot, t, q), [robot.actuators])
    c = res.sets[0]
    for k in range(len(t)):
        p = PerformancePoint(acc_lin=res.task.acc_lin[k], vel_lin=res.task.vel_lin[k])
        cap = evaluate(robot, q[k : k + 1], velocity=True, points=(p,))
        assert c.point_utilisation[k] == pytest.approx(1 / cap.point_results[0].scale[0], rel=1e-9)


def test_point_utilisation_with_both_speeds_is_conservative(puma):
    """PUMA: both speeds nonzero; the per-sample Cauchy–Schwarz bound is at least the map's bound."""
    from pipeline.dce.capability import evaluate
    from pipeline.model.levels import PerformancePoint

    robot, sets = puma
    t, q, qd, qdd = smooth_move(robot, N=7)
    res = tr.check(robot, tr.prepare(robot, t, q, qd, qdd), sets[:1])
    task, u = res.task, res.sets[0].point_utilisation
    for k in range(1, len(t) - 1):
        p = PerformancePoint(task.acc_lin[k], task.acc_ang[k], 0, 0, task.vel_lin[k], task.vel_ang[k])
        ref = 1 / evaluate(robot, q[k : k + 1], sets[0], velocity=True, points=(p,)).point_results[0].scale[0]
        assert ref * (1 - 1e-9) <= u[k] <= 1.5 * ref


def test_joint_speed_limits_cap_the_time_scale(puma):
    """URDF velocity limits (the PUMA's URDF gives none: set here) bound s at v_lim / max |q̇|."""
    from dataclasses import replace

    robot, sets = puma
    model = robot.model.copy()
    model.velocityLimit = np.array([1.0, 5, 5, 5, 5, 5.0])
    limited = replace(robot, model=model)
    t, q, qd, qdd = smooth_move(robot)
    c = tr.check(limited, tr.prepare(limited, t, q, qd, qdd), sets[:1]).sets[0]
    ts = c.time_scale
    cap = 1.0 / np.abs(qd[:, 0]).max()  # about 1.2, below the torque bound (about 1.69)
    assert ts.hi == pytest.approx(cap, rel=1e-12) and ts.limit_hi is not None
    assert ts.limit_hi.kind == "joint speed" and ts.limit_hi.joint == 0
    assert ts.limit_hi.sample == int(np.argmax(np.abs(qd[:, 0])))
    fast = tr.check(limited, tr.prepare(limited, t, q, 1.2 * cap * qd, (1.2 * cap) ** 2 * qdd), sets[:1]).sets[0]
    assert not fast.feasible and not fast.speed_ok.all() and np.all(fast.usage <= 1)
