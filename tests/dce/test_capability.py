"""The DCE results on real robots against brute-force searches in torque space.

Reference torques come from tests.independent (RNEA column by column), never from pipeline.dce.matrices.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

from pipeline.dce.capability import evaluate
from pipeline.model import load_robot
from pipeline.model.actuators import ActuatorSet
from pipeline.model.config import load_config
from pipeline.model.levels import PerformancePoint
from tests.helpers import random_q
from tests.independent import directions, torque_map

ARMS = ("puma560", "ur5", "planar3")


def _margins(robot, g_act, actuators=None):
    tb = (actuators or robot.actuators).peak_torque
    return tb - g_act, tb + g_act  # upper, lower margins


def _max_ratio(tau, up, lo):
    """Largest use of any bound by torques tau (..., n): τ_i/up_i or −τ_i/lo_i."""
    return np.maximum(tau / up, -tau / lo).max(axis=-1)


@pytest.fixture(scope="module", params=ARMS)
def case(request):
    robot = load_robot(request.param)
    q = random_q(robot, 6, seed=21)
    cap = evaluate(robot, q)
    return robot, q, cap


def test_intercepts_against_brute_force(case):
    robot, q, cap = case
    r, n = robot.n_linear, robot.n
    U = directions(r, 20000)
    W = directions(n - r, 20000) if n > r else None
    for k in range(len(q)):
        if cap.dce.singular[k] or not cap.dce.gravity_feasible[k]:
            continue
        E, g, _ = torque_map(robot, q[k])
        up, lo = _margins(robot, g)
        # largest |v̇| along each direction u, then the worst direction
        s = 1.0 / _max_ratio(U @ E[:, :r].T, up, lo)
        brute = s.min()
        x = cap.acc.x_intercept[k]
        assert x <= brute * (1 + 1e-9)
        assert brute <= x * (1 + 3e-3)
        if W is not None:
            sw = 1.0 / _max_ratio(W @ E[:, r:].T, up, lo)
            y = cap.acc.y_intercept[k]
            assert y <= sw.min() * (1 + 1e-9) and sw.min() <= y * (1 + 3e-3)


def test_dcc_vertices_touch_the_torque_box(case):
    """At every vertex (x, y) the composite set {x E_v u + y E_ω w} lies in the box and touches it;
    1% beyond the vertex it leaves the box. max over (u, w) of a sum of separate terms is the sum
    of the separate maxima, sampled here."""
    robot, q, cap = case
    r, n = robot.n_linear, robot.n
    assert n > r  # every arm of ARMS has angular task rows (planar2's single intercept: test_mapping)
    U, W = directions(r, 20000), directions(n - r, 20000)
    for k in range(len(q)):
        if cap.dce.singular[k] or not cap.dce.gravity_feasible[k]:
            continue
        E, g, _ = torque_map(robot, q[k])
        up, lo = _margins(robot, g)
        tu, tw = U @ E[:, :r].T, W @ E[:, r:].T  # torques per unit accel
        for x, y in cap.acc.vertices[k, : cap.acc.n_vertices[k]]:
            use = np.maximum((x * tu.max(0) + y * tw.max(0)) / up, (x * (-tu).max(0) + y * (-tw).max(0)) / lo).max()
            assert use <= 1 + 1e-9
            assert use >= 1 - 3e-3
            assert (
                max(1.01 * x * tu.max(0) / up + 1.01 * y * tw.max(0) / up) > 1
                or max((1.01 * x * (-tu).max(0) + 1.01 * y * (-tw).max(0)) / lo) > 1
            )


def test_limiting_actuator_moves_its_segment_only(case):
    robot, q, cap = case
    k = int(np.flatnonzero(~cap.dce.singular & cap.dce.gravity_feasible)[0])
    base = robot.actuators
    limiting = set(cap.acc.seg_actuator[k, : cap.acc.n_segments[k]].tolist()) | {int(cap.acc.x_row[k] % robot.n)}
    for i in range(robot.n):
        peak = base.peak_torque.copy()
        peak[i] *= 0.99
        c2 = evaluate(robot, q[k : k + 1], base.with_peak_torque(peak), velocity=False)
        same = np.allclose(np.nan_to_num(c2.acc.vertices[0]), np.nan_to_num(cap.acc.vertices[k]), rtol=1e-12, atol=0)
        assert same == (i not in limiting), (i, limiting)


def test_worst_case_direction_saturates_limiting_actuator(case):
    robot, q, cap = case
    r = robot.n_linear
    lin_rows = [t for t in robot.task_rows if t < 3]
    for k in range(len(q)):
        if cap.dce.singular[k] or not cap.dce.gravity_feasible[k]:
            continue
        E, g, _ = torque_map(robot, q[k])
        up, lo = _margins(robot, g)
        u = cap.worst["worst_acc_lin"][k][[t % 3 for t in lin_rows]]
        assert np.linalg.norm(u) == pytest.approx(1.0)
        tau = cap.acc.x_intercept[k] * E[:, :r] @ u
        i = int(cap.acc.x_row[k] % robot.n)
        assert max(tau[i] / up[i], -tau[i] / lo[i]) == pytest.approx(1.0, rel=1e-9)


def test_force_capability_against_brute_force(case):
    robot, q, cap = case
    r = robot.n_linear
    U = directions(r, 20000)
    data = robot.model.createData()
    for k in range(len(q)):
        if not cap.dce.gravity_feasible[k]:
            continue
        J = pin.computeFrameJacobian(robot.model, data, q[k], robot.frame_id, pin.LOCAL_WORLD_ALIGNED)[
            list(robot.task_rows)
        ]
        _, g, _ = (
            torque_map(robot, q[k])
            if not cap.dce.singular[k]
            else (
                None,
                np.linalg.solve(robot.transmission.T, pin.computeGeneralizedGravity(robot.model, data, q[k])),
                None,
            )
        )
        up, lo = _margins(robot, g)
        per_force = np.linalg.solve(robot.transmission.T, J.T[:, :r] @ U.T).T  # Υ = G⁻ᵀ Jᵀ F
        brute = (1.0 / _max_ratio(per_force, up, lo)).min()
        f = cap.force_curve.x_intercept[k]
        assert f <= brute * (1 + 1e-9) and brute <= f * (1 + 3e-3)


def test_coriolis_bound_never_exceeded_by_sampled_velocities():
    robot = load_robot("puma560")
    q = random_q(robot, 3, seed=31)
    cap = evaluate(robot, q)
    from pipeline.dce.velocity import coriolis_bound

    model, data = robot.model, robot.model.createData()
    rng = np.random.default_rng(5)
    G = robot.transmission
    rotor = G.T @ np.diag(robot.actuators.rotor_inertia) @ G
    for a, b in ((0.3, 0.0), (0.0, 2.0), (0.3, 2.0)):
        bound = coriolis_bound(cap.H, 3, a, b)
        for k in range(len(q)):
            J = cap.dynamics.jacobian[k]
            worst = np.full(12, -np.inf)
            for _ in range(400):
                v = rng.normal(size=3)
                w = rng.normal(size=3)
                theta = np.concatenate([a * v / np.linalg.norm(v), b * w / np.linalg.norm(w)])
                qd = np.linalg.solve(J, theta)
                pin.forwardKinematics(model, data, q[k], qd, np.zeros(6))
                pin.updateFramePlacements(model, data)
                acc = pin.getFrameClassicalAcceleration(model, data, robot.frame_id, pin.LOCAL_WORLD_ALIGNED).vector
                qdd = np.linalg.solve(J, -acc)
                tau = pin.rnea(model, data, q[k], qd, qdd) + rotor @ qdd - cap.dynamics.gravity[k]
                h = np.linalg.solve(G.T, tau)
                worst = np.maximum(worst, np.concatenate([h, -h]))
            assert np.all(worst <= bound[k] + 1e-12)
            if a == 0 or b == 0:  # exact bound (A.19-A.22): random sampling gets close
                spread = np.tile(bound[k][:6] + bound[k][6:], 2)  # λmax − λmin of each row, ≥ 0
                assert np.all(worst >= bound[k] - 0.05 * spread - 1e-12)


def test_speed_torque_loss_matches_worst_rotor_speed():
    robot = load_robot("puma560")
    q = random_q(robot, 3, seed=41)
    cap = evaluate(robot, q, velocity=False)
    U = directions(3, 20000)
    acts = robot.actuators
    for k in range(len(q)):
        J = cap.dynamics.jacobian[k]
        qd = np.linalg.solve(J, np.concatenate([U, np.zeros_like(U)], axis=1).T).T  # ‖v‖ = 1, ω = 0
        rotor_speed = np.abs(qd @ robot.transmission.T)
        loss = (acts.peak_torque * rotor_speed / acts.max_speed).max(axis=0)
        assert np.all(loss <= cap.S_v[k, :6] * (1 + 1e-9))
        assert np.all(loss >= cap.S_v[k, :6] * (1 - 1e-3))


def test_point_scale_against_bisection_on_brute_force_feasibility():
    robot = load_robot("puma560")
    q = random_q(robot, 3, seed=51)
    p = PerformancePoint(acc_lin=5.0, acc_ang=30.0, force=20.0, name="p")
    cap = evaluate(robot, q, velocity=False, points=(p,))
    U, W = directions(3, 8000), directions(3, 8000)
    for k in range(len(q)):
        E, g, J = torque_map(robot, q[k])
        up, lo = _margins(robot, g)
        cal = np.linalg.solve(robot.transmission.T, J.T)
        tv, tw, tf = U @ E[:, :3].T, W @ E[:, 3:].T, U @ cal[:, :3].T

        def feasible(s):
            hi = s * (5.0 * tv.max(0) + 30.0 * tw.max(0) + 20.0 * tf.max(0))  # noqa: B023 (called within the iteration)
            lo_ = s * (5.0 * (-tv).max(0) + 30.0 * (-tw).max(0) + 20.0 * (-tf).max(0))  # noqa: B023 (called within the iteration)
            return np.all(hi <= up) and np.all(lo_ <= lo)  # noqa: B023 (called within the iteration)

        a, b = 0.0, 100.0
        for _ in range(60):
            m = 0.5 * (a + b)
            a, b = (m, b) if feasible(m) else (a, m)
        assert cap.point_results[0].scale[k] == pytest.approx(a, rel=3e-3)
        assert cap.point_results[0].scale[k] <= b * (1 + 1e-9)  # sampled maxima under-estimate: brute force >= exact


def test_redesign_of_seed_000_halving_a_non_limiting_actuator():
    """Seed 000 §4: halving actuator 3 leaves the DCC unchanged where 3 limits nothing, and raises α."""
    cfg = load_config("puma560")
    q = cfg.grid.chunk(0, cfg.grid.size)
    before = evaluate(cfg.robot, q, cfg.actuator_set("original"), velocity=False)
    after = evaluate(cfg.robot, q, cfg.actuator_set("redesign_j3_half"), velocity=False)
    free = np.ones(len(q), bool)
    for c in (before, after):
        free &= ~np.any(c.acc.seg_actuator == 2, axis=1) & (c.acc.x_row % 6 != 2) & (c.acc.y_row % 6 != 2)
    assert free.sum() > 100
    assert np.allclose(np.nan_to_num(before.acc.vertices[free]), np.nan_to_num(after.acc.vertices[free]), rtol=1e-12)
    assert np.all(after.alpha_pct[free] > before.alpha_pct[free])


def test_efficiency_against_monte_carlo_on_puma():
    robot = load_robot("puma560")
    q = random_q(robot, 2, seed=61)
    cap = evaluate(robot, q, velocity=False)
    rng = np.random.default_rng(0)
    for k in range(len(q)):
        E, g, _ = torque_map(robot, q[k])
        up, lo = _margins(robot, g)
        N = 200_000
        tau = rng.uniform(-lo, up, size=(N, 6))
        acc = np.linalg.solve(E, tau.T).T
        x, y = np.linalg.norm(acc[:, :3], axis=1), np.linalg.norm(acc[:, 3:], axis=1)
        a, b = np.linalg.norm(E[:, :3], axis=1), np.linalg.norm(E[:, 3:], axis=1)
        inside = np.all(np.outer(x, a) + np.outer(y, b) <= np.minimum(up, lo)[None, :], axis=1)
        box = np.prod(up + lo)
        v_avail = np.pi**3 / 6 * np.prod(np.minimum(up, lo))
        frac = inside.mean()
        alpha_mc = 100 * box * frac / v_avail
        se = 100 * box * np.sqrt(frac * (1 - frac) / N) / v_avail
        assert abs(cap.alpha_pct[k] - alpha_mc) <= 4 * se + 1e-9


def test_singular_and_gravity_infeasible_rows_are_flagged_not_nan(puma):
    q = np.array([[0, -np.pi / 2, np.pi / 2, 0, 0, 0], [0.3, -0.5, 0.7, 0.2, 0.0, 0.1]])  # q5 = 0: wrist singular
    cap = evaluate(puma, q)
    assert cap.dce.singular.all()
    assert np.all(cap.acc.x_intercept == 0) and np.all(cap.alpha_pct == 0)
    assert np.all(np.isfinite(cap.force_curve.x_intercept))
    weak = ActuatorSet("weak", tuple(replace(a, peak_torque=1e-3) for a in puma.actuators.actuators))
    cap2 = evaluate(puma, random_q(puma, 4, seed=3), weak)
    assert not cap2.dce.gravity_feasible.any()
    assert (
        np.all(cap2.acc.x_intercept == 0) and np.all(cap2.alpha_pct == 0) and np.all(cap2.force_curve.x_intercept == 0)
    )


def test_dcc_against_linear_program_on_raw_rows(case):
    """Intercepts and vertices against scipy's linprog on the row inequalities a x + b y <= t,
    with the rows rebuilt from the RNEA torque map (not from pipeline.dce.matrices)."""
    from scipy.optimize import linprog

    robot, q, cap = case
    r, n = robot.n_linear, robot.n
    for k in range(len(q)):
        if cap.dce.singular[k] or not cap.dce.gravity_feasible[k]:
            continue
        E, g, _ = torque_map(robot, q[k])
        up, lo = _margins(robot, g)
        a = np.tile(np.linalg.norm(E[:, :r], axis=1), 2)
        b = np.tile(np.linalg.norm(E[:, r:], axis=1), 2)
        t = np.concatenate([up, lo])
        A_ub = np.stack([a, b], axis=1) if n > r else a[:, None]
        bounds = [(0, None)] * A_ub.shape[1]
        x_lp = -linprog([-1.0] + [0.0] * (A_ub.shape[1] - 1), A_ub=A_ub, b_ub=t, bounds=bounds, method="highs").fun
        assert cap.acc.x_intercept[k] == pytest.approx(x_lp, rel=1e-9)
        if n == r:
            continue
        y_lp = -linprog([0.0, -1.0], A_ub=A_ub, b_ub=t, bounds=bounds, method="highs").fun
        assert cap.acc.y_intercept[k] == pytest.approx(y_lp, rel=1e-9)
        verts = cap.acc.vertices[k, : cap.acc.n_vertices[k]]
        for theta in np.linspace(0.01, np.pi / 2 - 0.01, 25):
            c = np.array([np.cos(theta), np.sin(theta)])
            opt = -linprog(-c, A_ub=A_ub, b_ub=t, bounds=bounds, method="highs").fun
            assert (verts @ c).max() == pytest.approx(opt, rel=1e-9)  # the LP optimum is a curve vertex


def test_singular_rows_of_an_arm_without_angular_rows_keep_null_angular_capability():
    """planar2 stretched straight (q = 0) is singular: ‖v̇‖_b = 0, and ‖ω̇‖_b stays
    'not applicable' (NaN -> null), exactly as on its regular rows."""
    robot = load_robot("planar2")
    cap = evaluate(robot, np.array([[0.0, 0.0], [0.3, 0.5]]))
    assert cap.dce.singular.tolist() == [True, False]
    assert cap.acc.x_intercept[0] == 0 and cap.acc.x_intercept[1] > 0
    assert np.isnan(cap.acc.y_intercept).all() and cap.alpha_pct[0] == 0


def _same(a, b, path: str = "") -> None:
    """Every array of two results equal, element for element (NaN equal to NaN)."""
    import dataclasses

    if isinstance(a, np.ndarray):
        assert np.array_equal(a, b, equal_nan=True), path
    elif dataclasses.is_dataclass(a) and not isinstance(a, type):
        for f in dataclasses.fields(a):
            if f.name != "robot":
                _same(getattr(a, f.name), getattr(b, f.name), f"{path}.{f.name}")
    elif isinstance(a, (tuple, list)):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            _same(x, y, f"{path}[{i}]")
    elif isinstance(a, dict):
        assert a.keys() == b.keys(), path
        for k in a:
            _same(a[k], b[k], f"{path}/{k}")
    else:
        assert a == b, (path, a, b)


def test_sets_evaluated_together_equal_each_set_evaluated_alone():
    """evaluate_sets shares the link dynamics and, between sets of equal rotor inertia, E, 𝔸, 𝔽,
    H, ℂ; each result equals a fresh evaluate of its set (a set with other rotor inertias among
    them; the config's levels and points; a singular configuration)."""
    from pipeline.dce.capability import evaluate_sets
    from pipeline.dce.dynamics import compute

    cfg = load_config("puma560")
    rob = cfg.robot
    q = random_q(rob, 60, seed=3)
    q[0] = 0.0  # wrist singular
    sets = [cfg.actuator_set(s.name) for s in cfg.actuator_sets]
    heavy = tuple(replace(a, rotor_inertia=2 * a.rotor_inertia) for a in sets[0].actuators)
    sets.append(ActuatorSet("heavy_rotors", heavy))
    together = evaluate_sets(rob, q, sets, velocity=True, levels=cfg.levels, points=cfg.points)
    for s, c in zip(sets, together):
        d = compute(rob, q, s, velocity=True)  # fresh dynamics, rotors added by compute itself
        assert np.array_equal(d.mass_matrix, c.dynamics.mass_matrix)
        _same(evaluate(rob, q, s, velocity=True, levels=cfg.levels, points=cfg.points), c, s.name)
    assert not np.array_equal(together[0].dce.E, together[2].dce.E)  # the rotors count
    assert np.array_equal(together[0].dce.E, together[1].dce.E) and not np.array_equal(
        together[0].dce.T, together[1].dce.T
    )
