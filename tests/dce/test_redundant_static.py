"""Redundant arms (m < n): the static force at rest, the speed limit of velocity levels and points,
and payload capacity, each against an independent reference (issue 21).

- force_max / moment_max: scipy's linprog on the static constraints |G⁻ᵀ (g + Jᵀ 𝓕)| <= Υ_b
  (q̈ = 0) with J and g from Pinocchio; force_max_moving: linprog with null-space acceleration.
- speed limit: ‖v‖_crit = min_j θ̇_max,j / ‖(G J⁺)_j,v‖ from Pinocchio's CRBA and Jacobian.
- payload: models rebuilt here with the point mass attached (Pinocchio), evaluated at
  m_max ± 2 tol, and the static hold against |G⁻ᵀ g(q, m)| <= Υ_b from RNEA.
"""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pinocchio as pin
import polars as pl
import pytest
from scipy.optimize import linprog

from pipeline.datasets.tables import capability_rows
from pipeline.dce.capability import evaluate
from pipeline.model.config import load_config
from pipeline.model.levels import Level, PayloadCapacity, PayloadGeometry, PerformancePoint
from tests.helpers import ROOT, run_cli

ARMS = ("panda", "xarm7")


@pytest.fixture(scope="module", params=ARMS)
def arm(request):
    return load_config(request.param).robot


def _q(robot, count: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    lo, hi = np.maximum(robot.lower, -np.pi), np.minimum(robot.upper, np.pi)
    return lo + (hi - lo) * rng.random((count, robot.n))


def _kinematics(robot, q):
    """J (task rows, world axes), A (CRBA + rotors), g (RNEA at rest), all from Pinocchio."""
    model = robot.model
    data = model.createData()
    J = pin.computeFrameJacobian(model, data, q, robot.frame_id, pin.LOCAL_WORLD_ALIGNED)[list(robot.task_rows)]
    A = pin.crba(model, data, q)
    A = np.triu(A) + np.triu(A, 1).T
    G = robot.transmission
    A = A + G.T @ np.diag(robot.actuators.rotor_inertia) @ G
    g = pin.computeGeneralizedGravity(model, data, q)
    return J, A, g


def _static_lp(robot, q, direction: np.ndarray, rows: slice) -> float:
    """max t: |G⁻ᵀ (g + J_rowsᵀ t d)| <= Υ_b (the arm at rest, holding; linprog)."""
    J, _, g = _kinematics(robot, q)
    GinvT = np.linalg.inv(robot.transmission).T
    a, b = GinvT @ g, GinvT @ J[rows].T @ direction
    peak = robot.actuators.peak_torque
    res = linprog(
        [-1.0],
        A_ub=np.concatenate([b, -b])[:, None],
        b_ub=np.concatenate([peak - a, peak + a]),
        bounds=[(0, None)],
        method="highs",
    )
    assert res.status == 0
    return float(res.x[0])


def _moving_lp(robot, q, direction: np.ndarray) -> float:
    """max t: A q̈ + g + J_vᵀ t d = Gᵀ Υ, J q̈ = 0, |Υ| <= Υ_b (null-space acceleration allowed)."""
    J, A, g = _kinematics(robot, q)
    n, m = robot.n, J.shape[0]
    G = robot.transmission
    # variables x = [t, q̈ (n), Υ (n)]
    A_eq = np.zeros((n + m, 1 + 2 * n))
    A_eq[:n, 0] = J[:3].T @ direction
    A_eq[:n, 1 : 1 + n] = A
    A_eq[:n, 1 + n :] = -G.T
    A_eq[n:, 1 : 1 + n] = J
    b_eq = np.concatenate([-g, np.zeros(m)])
    peak = robot.actuators.peak_torque
    bounds = [(0, None)] + [(None, None)] * n + [(-p, p) for p in peak]
    res = linprog(np.eye(1 + 2 * n)[0] * -1.0, A_eq=A_eq, b_eq=b_eq, bounds=bounds, method="highs")
    assert res.status == 0
    return float(res.x[0])


def test_force_max_is_the_static_push_at_rest(arm):
    """force_max equals the static LP along its worst direction, and no random direction's LP is
    below it; the moving value (today's, null-space acceleration allowed) is force_max_moving."""
    q = _q(arm, 6, seed=3)
    cap = evaluate(arm, q, velocity=False)
    fmax, mmax = cap.force_curve.x_intercept, cap.force_curve.y_intercept
    rng = np.random.default_rng(5)
    worst_dev = 0.0
    for k in range(len(q)):
        d = cap.worst["worst_force"][k]
        lp = _static_lp(arm, q[k], d, slice(0, 3))
        worst_dev = max(worst_dev, abs(lp - fmax[k]) / fmax[k])
        np.testing.assert_allclose(fmax[k], lp, rtol=1e-9)
        dm = cap.worst["worst_moment"][k]
        np.testing.assert_allclose(mmax[k], _static_lp(arm, q[k], dm, slice(3, 6)), rtol=1e-9)
        for u in rng.normal(size=(20, 3)):
            u /= np.linalg.norm(u)
            assert _static_lp(arm, q[k], u, slice(0, 3)) >= fmax[k] * (1 - 1e-9)
            assert _static_lp(arm, q[k], u, slice(3, 6)) >= mmax[k] * (1 - 1e-9)
        # the moving value: never below the static one, and the LP with null-space acceleration
        # along any direction is never below it
        moving = cap.force_curve_moving.x_intercept[k]
        assert moving >= fmax[k] * (1 - 1e-9)
        for u in rng.normal(size=(5, 3)):
            u /= np.linalg.norm(u)
            assert _moving_lp(arm, q[k], u) >= moving * (1 - 1e-7)
    assert worst_dev <= 1e-9
    t = pl.from_arrow(capability_rows(cap))
    np.testing.assert_allclose(t["force_max"].to_numpy(), fmax)
    np.testing.assert_allclose(t["force_max_moving"].to_numpy(), cap.force_curve_moving.x_intercept)


def test_issue_case_xarm7_static_force():
    """The issue's xArm7 configuration: 84.2 N moving, 32.0 N sustained at rest."""
    robot = load_config("xarm7").robot
    q = np.array([[-1.806, -1.775, -2.075, 2.87, -1.501, -1.148, 2.784]])
    cap = evaluate(robot, q, velocity=False)
    assert cap.force_curve.x_intercept[0] == pytest.approx(32.0, abs=0.1)
    assert cap.force_curve_moving.x_intercept[0] == pytest.approx(84.2, abs=0.1)


def test_gravity_beyond_the_actuators_gives_zero_force_and_the_flag(arm):
    q = _q(arm, 4, seed=8)
    weak = replace(
        arm.actuators,
        actuators=tuple(replace(a, peak_torque=a.peak_torque * 0.02) for a in arm.actuators.actuators),
    )
    cap = evaluate(arm, q, weak, velocity=False)
    J_g = np.array([np.abs(_kinematics(arm, qk)[2]) for qk in q])
    infeasible = np.any(J_g >= weak.peak_torque, axis=1)
    assert infeasible.any()
    assert np.array_equal(~cap.dce.gravity_feasible, infeasible)
    assert np.all(cap.force_curve.x_intercept[infeasible] == 0.0)
    assert np.all(cap.force_curve.x_intercept[~infeasible] > 0.0)


def _v_crit(robot, q) -> float:
    """min_j θ̇_max,j / ‖(G J⁺)_j,v‖ with the dynamically consistent J⁺ = A⁻¹ Jᵀ (J A⁻¹ Jᵀ)⁻¹."""
    J, A, _ = _kinematics(robot, q)
    Ainv_JT = np.linalg.solve(A, J.T)
    Jp = Ainv_JT @ np.linalg.inv(J @ Ainv_JT)
    R = robot.transmission @ Jp
    return float(np.min(robot.actuators.max_speed / np.linalg.norm(R[:, :3], axis=1)))


#: per arm, the joint given a low speed limit (0.5 rad/s, the others 1000 rad/s): at ‖v‖_crit its
#: generator drops out and the capability stays positive (n > m). Joint 7 of the Panda would not
#: do: its hand is balanced about axis 7, so joint 7 alone moves the facet about that axis.
SLOW_JOINT = {"panda": 0, "xarm7": 6}


@pytest.mark.parametrize("slow", [False, True], ids=["urdf-speeds", "one-slow-joint"])
def test_velocity_level_beyond_a_speed_limit_is_infeasible(arm, slow):
    """At (1 - 1e-3) ‖v‖_crit the level is not flagged (and, with one slow joint, keeps a positive
    capability); at (1 + 1e-3) ‖v‖_crit it is 0 and flagged, for the level's DCC, a point (scale
    below 1) and the point's payload interval (empty)."""
    if slow:
        j = SLOW_JOINT[arm.name]
        acts = tuple(replace(a, max_speed=0.5 if i == j else 1000.0) for i, a in enumerate(arm.actuators.actuators))
        arm = replace(arm, actuators=replace(arm.actuators, actuators=acts))
    for k, qk in enumerate(_q(arm, 6, seed=11)):
        vc = _v_crit(arm, qk)
        if slow and vc > 1.0:  # the slow joint hardly moves: Coriolis terms dominate at such speeds
            continue
        for f, beyond in ((1 - 1e-3), False), ((1 + 1e-3), True):
            lv = Level(vel_lin=f * vc)
            pt = PerformancePoint(acc_lin=0.01, vel_lin=f * vc, name="p")
            cap = evaluate(
                arm,
                qk[None],
                levels=(lv,),
                points=(pt,),
                payload_capacity=PayloadCapacity(PayloadGeometry(), 5.0, 1e-3),
            )
            row = pl.from_arrow(capability_rows(cap)).row(0, named=True)
            assert row[f"speed_infeasible_{lv.tag}"] is beyond, (k, f)
            if beyond:
                assert row[f"acc_lin_max_{lv.tag}"] == 0.0 and row[f"acc_ang_max_{lv.tag}"] == 0.0
                assert not row["point_p_satisfied"] and row["point_p_scale"] <= 1.0 / f * (1 + 1e-12)
                assert row["payload_max_p"] is None
            elif slow:
                assert row[f"acc_lin_max_{lv.tag}"] > 0.0, (k, f)
                assert row["point_p_satisfied"], (k, f)


def test_issue_case_xarm7_speed_limit():
    """The issue's xArm7 row: joint 5 at 3.1412 rad/s against 3.14 rad/s at ‖v‖ = 0.3 m/s reports 0."""
    robot = load_config("xarm7").robot
    q = np.array([[1.8988, -1.1736, 2.2791, 0.0429, -0.7447, 0.2513, 2.9908]])
    assert _v_crit(robot, q[0]) < 0.3
    lv = Level(vel_lin=0.3)
    cap = evaluate(robot, q, levels=(lv,))
    assert cap.level_speed_infeasible[0][0]
    assert cap.level_curves[0].x_intercept[0] == 0.0


def _rebuilt(robot, m: float, geometry: PayloadGeometry):
    model = robot.model.copy()
    f = model.frames[robot.frame_id]
    body = pin.Inertia(m, np.array(geometry.com), m * geometry.inertia_matrix)
    model.inertias[f.parentJoint] = model.inertias[f.parentJoint] + f.placement.act(body)
    return replace(robot, model=model)


POINTS = (
    PerformancePoint(acc_lin=2.0, name="lin"),  # exact ends
    PerformancePoint(acc_lin=1.0, acc_ang=5.0, name="both"),  # bisection
    PerformancePoint(acc_lin=0.5, vel_lin=0.1, name="vel"),  # bisection with speed terms
)


@pytest.mark.parametrize(
    "geometry, mode",
    [(PayloadGeometry(), "exact"), (PayloadGeometry(com=(0.0, 0.03, 0.06)), "exact"), (PayloadGeometry(), "dce")],
    ids=["point", "offset", "point-dce"],
)
def test_payload_ends_against_rebuilt_models(arm, geometry, mode):
    """m_max (and m_min) against models rebuilt with the payload at m ± 2 tol; hold against the
    static closed form from RNEA. The point mass is exact (the task rows fix its acceleration),
    an offset centre of mass is searched."""
    tol, bound = 1e-3, 12.0
    arm = replace(arm, redundancy=mode)
    settings = PayloadCapacity(geometry, bound, tol)
    q = _q(arm, 4, seed=21)
    cap = evaluate(arm, q, points=POINTS, payload_capacity=settings)
    checked = 0
    for name, iv in cap.payload.items():
        if name == "hold" or (name == "lin" and geometry == PayloadGeometry()):
            assert iv.method == "exact"
        elif geometry != PayloadGeometry():
            assert iv.method == "search"
        for k in range(len(q)):
            for end, side in ((iv.m_max[k], +1), (iv.m_min[k], -1)):
                if not np.isfinite(end) or (side > 0 and end >= bound) or (side < 0 and end <= 0.0):
                    continue
                inside, outside = end - side * 2 * tol, end + side * 2 * tol
                assert _holds(arm, q[k], name, inside, geometry), (name, k, end)
                assert not _holds(arm, q[k], name, outside, geometry), (name, k, end)
                checked += 1
        assert not np.any(iv.gap)
    assert checked >= 4


def _holds(robot, q, name: str, m: float, geometry) -> bool:
    rob = _rebuilt(robot, max(m, 0.0), geometry)
    if name == "hold":  # closed form, RNEA: |G⁻ᵀ g(q, m)| <= Υ_b
        model = rob.model
        g = pin.computeGeneralizedGravity(model, model.createData(), q)
        return bool(np.all(np.abs(np.linalg.solve(rob.transmission.T, g)) <= rob.actuators.peak_torque))
    p = next(p for p in POINTS if p.name == name)
    return bool(evaluate(rob, q[None], points=(p,)).point_results[0].satisfied[0])


def test_inspect_xarm7_with_payload_capacity_and_a_carried_payload(tmp_path, capsys):
    """The issue's crashes: inspect with [payload_capacity] and a point carrying 1.5 kg."""
    cfg = tmp_path / "xarm7.toml"
    cfg.write_text((ROOT / "configs" / "xarm7.toml").read_text() + "\n[payload_capacity]\nbound = 10.0\n")
    q = "0,0.3,0,1.2,0,0.9,0"
    code, out, err = run_cli(["inspect", cfg, "--q", q, "--json"], capsys)
    assert code == 0, err
    doc = json.loads(out)
    hold = doc["payload_capacity"]["hold"]
    assert 0.0 < hold["max"] <= 10.0
    code, out, err = run_cli(["inspect", "xarm7", "--q", q, "--point", "2,0,0,0,0,0,1.5", "--json"], capsys)
    assert code == 0, err
    doc = json.loads(out)
    assert doc["point"]["payload"] == 1.5
    # the carried payload equals the model rebuilt with 1.5 kg at the flange
    robot = load_config("xarm7").robot
    qa = np.array([float(x) for x in q.split(",")])
    p = PerformancePoint(acc_lin=2.0, name="p")
    ref = evaluate(_rebuilt(robot, 1.5, PayloadGeometry()), qa[None], points=(p,)).point_results[0].scale[0]
    assert doc["point"]["scale"] == pytest.approx(ref, rel=1e-9)


def test_search_flags_a_set_that_is_not_an_interval():
    """pipeline.dce.payload.search_interval on known feasible sets (one interval, two pieces,
    empty): ends within tol/4 and feasible, the gap flagged only for two pieces."""
    from pipeline.dce.payload import search_interval

    sets = [[(1.3, 4.7)], [(0.0, 2.2), (6.1, 8.9)], [], [(3.0, 12.0)]]

    def feasible(m, idx):
        return np.array([any(lo <= x <= hi for lo, hi in sets[i]) for x, i in zip(m, idx)])

    tol = 1e-3
    m_min, m_max, gap = search_interval(feasible, len(sets), 12.0, tol)
    assert list(gap) == [False, True, False, False]
    assert np.isnan(m_min[2]) and np.isnan(m_max[2])
    for i, want in ((0, (1.3, 4.7)), (1, (0.0, 8.9)), (3, (3.0, 12.0))):
        assert abs(m_min[i] - want[0]) <= tol / 4 and abs(m_max[i] - want[1]) <= tol / 4
        assert feasible(np.array([m_min[i], m_max[i]]), np.array([i, i])).all()


def test_hypersurface_rays_stop_at_the_speed_limit(arm):
    """A ray with a speed (stats) never goes past ‖v‖_crit: along the pure ‖v‖ ray the distance
    (m/s) is at most ‖v‖_crit, and along a mixed ray the speed at the distance is too."""
    from pipeline.surfaces.rays import RayTerms, ray_distances

    q = _q(arm, 8, seed=31)
    cap = evaluate(arm, q)
    P = np.array([[0, 0, 0, 0, 1.0, 0], [1.0, 0, 0, 0, 0.2, 0]])
    d = ray_distances(RayTerms.of(cap), P)
    vc = np.array([_v_crit(arm, qk) for qk in q])
    assert np.all(d[:, 0] <= vc * (1 + 1e-12)) and np.all(d[:, 1] * 0.2 <= vc * (1 + 1e-12))
    # and equal to the map's point scale of the same direction (capped the same way)
    pts = tuple(PerformancePoint(acc_lin=p[0], vel_lin=p[4], name=f"r{i}") for i, p in enumerate(P))
    ref = evaluate(arm, q, points=pts).point_results
    for i in range(len(P)):
        np.testing.assert_allclose(d[:, i], ref[i].scale, rtol=1e-9)
