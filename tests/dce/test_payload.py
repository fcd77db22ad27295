"""Payload capacity (pipeline.dce.payload) against brute force on models rebuilt with the payload.

The reference models attach the payload body here, with Pinocchio directly; the reference torques
come from RNEA (tests.independent), never from the affine per-kg parts of the code.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

from pipeline.dce.capability import evaluate
from pipeline.dce.payload import HOLD, payload_capacity
from pipeline.model.config import load_config, parse_point_text
from pipeline.model.levels import PayloadCapacity, PayloadGeometry, PerformancePoint
from tests.helpers import run_cli
from tests.independent import torque_map

GEOM = PayloadGeometry(com=(0.05, -0.02, 0.08), inertia_per_kg=(0.004, 0.003, 0.002, 0.0005, 0.0, -0.0004))
SETTINGS = PayloadCapacity(GEOM, bound=15.0, tolerance=1e-3)
POINTS = (
    PerformancePoint(acc_lin=3.0, name="lin"),  # exact
    PerformancePoint(acc_ang=20.0, force=5.0, name="ang"),  # exact
    PerformancePoint(acc_lin=2.0, acc_ang=10.0, name="both"),  # bisection (two norms)
    PerformancePoint(acc_lin=1.0, vel_lin=0.15, name="vel"),  # bisection (speeds)
)


def rebuilt(robot, m: float, geometry: PayloadGeometry = GEOM):
    """The robot with a payload of m kg attached to the operational frame, built here."""
    model = robot.model.copy()
    f = model.frames[robot.frame_id]
    body = pin.Inertia(m, np.array(geometry.com), m * geometry.inertia_matrix)
    model.inertias[f.parentJoint] = model.inertias[f.parentJoint] + f.placement.act(body)
    return replace(robot, model=model)


def rnea_holds(robot_m, q: np.ndarray, p: PerformancePoint) -> bool:
    """The point holds at q on the rebuilt model, from RNEA: E and gravity column by column; for
    a speed, the quadratic form of the Coriolis torque rebuilt by polarisation of RNEA calls."""
    acts = robot_m.actuators
    E, g, J = torque_map(robot_m, q)
    G = robot_m.transmission
    tb = acts.peak_torque
    t = np.concatenate([tb - g, tb + g])
    if not np.all(t > 0):
        return False
    r = robot_m.n_linear
    vd, wd, f, mo, v, w = p.values
    calE = np.linalg.solve(G.T, J.T)
    lin = vd * np.linalg.norm(E[:, :r], axis=1) + wd * np.linalg.norm(E[:, r:], axis=1)
    lin = lin + f * np.linalg.norm(calE[:, :r], axis=1) + mo * np.linalg.norm(calE[:, r:], axis=1)
    quad = np.zeros(robot_m.n)
    qlo = np.zeros(robot_m.n)
    if v:
        assert not w
        model, data = robot_m.model, robot_m.model.createData()
        rotor = G.T @ np.diag(acts.rotor_inertia) @ G
        g_joint = pin.computeGeneralizedGravity(model, data, q)

        def h(vel3):  # actuator torque to keep the task acceleration zero at task velocity [vel3; 0]
            qd = np.linalg.solve(J, np.concatenate([vel3, np.zeros(robot_m.n - r)]))
            pin.forwardKinematics(model, data, q, qd, np.zeros(robot_m.n))
            pin.updateFramePlacements(model, data)
            acc = pin.getFrameClassicalAcceleration(model, data, robot_m.frame_id, pin.LOCAL_WORLD_ALIGNED).vector
            qdd = np.linalg.solve(J, -acc[list(robot_m.task_rows)])
            return np.linalg.solve(G.T, pin.rnea(model, data, q, qd, qdd) + rotor @ qdd - g_joint)

        eye = np.eye(r)
        Q = np.zeros((robot_m.n, r, r))
        diag = [h(eye[a]) for a in range(r)]
        for a in range(r):
            Q[:, a, a] = diag[a]
            for b in range(a + 1, r):
                Q[:, a, b] = Q[:, b, a] = 0.5 * (h(eye[a] + eye[b]) - diag[a] - diag[b])
        ev = np.linalg.eigvalsh(Q)
        quad, qlo = ev[:, -1] * v * v, -ev[:, 0] * v * v
        speed = np.linalg.norm((G @ np.linalg.inv(J))[:, :r], axis=1)  # rotor speed per unit |v|
        lin = lin + tb * speed / acts.max_speed * v
    alpha = np.linspace(0.0, 1.0, 2001)[:, None]
    up = alpha * lin + alpha**2 * quad <= tb - g
    down = alpha * lin + alpha**2 * qlo <= tb + g
    return bool(np.all(up) and np.all(down))


def eval_holds(robot_m, q: np.ndarray, p: PerformancePoint) -> bool:
    """The point holds at q through the existing evaluation path on the rebuilt model."""
    if p.name == HOLD:
        return bool(evaluate(robot_m, q[None], velocity=False).dce.gravity_feasible[0])
    return bool(evaluate(robot_m, q[None], velocity=False, points=(p,)).point_results[0].satisfied[0])


@pytest.fixture(scope="module")
def case(puma):
    rng = np.random.default_rng(7)
    q = puma.lower + (puma.upper - puma.lower) * rng.random((8, puma.n))
    cap = evaluate(puma, q, points=POINTS, payload_geometry=GEOM)
    return puma, q, payload_capacity(cap, SETTINGS)


def test_ends_against_rebuilt_models(case):
    """m_max − δ holds and m_max + δ fails (δ = tolerance), through evaluate on a rebuilt model
    and through RNEA; the same for m_min when it is above 0. Skipped at the bound."""
    robot, q, res = case
    d = SETTINGS.tolerance
    checked = 0
    for p in (PerformancePoint(name=HOLD), *POINTS):
        iv = res[p.name]
        assert iv.method == ("exact" if p.name in (HOLD, "lin", "ang") else "bisection")
        for k in range(len(q)):
            lo, hi = iv.m_min[k], iv.m_max[k]
            if np.isnan(hi):
                continue
            ends = [(hi - d, True)] + ([(hi + d, False)] if hi < SETTINGS.bound else [])
            if lo > 0:
                ends += [(lo + d, True), (lo - d, False)]
            for m, expect in ends:
                if m < 0 or (expect and not lo <= m <= hi):
                    continue
                if True:
                    rm = rebuilt(robot, m)
                    assert eval_holds(rm, q[k], p) == expect, (p.name, k, m)
                    if p.name != HOLD:
                        assert rnea_holds(rm, q[k], p) == expect, (p.name, k, m)
                    checked += 1
    assert checked > 40


def test_feasible_set_is_the_interval_on_a_mass_grid(case):
    """On a grid of masses, the point holds exactly inside [m_min, m_max] (rebuilt models)."""
    robot, q, res = case
    grid = np.linspace(0.0, SETTINGS.bound, 16)
    for m in grid:
        rm = rebuilt(robot, m)
        cap = evaluate(rm, q, velocity=False, points=POINTS)
        for p, pr in zip(POINTS, cap.point_results):
            iv = res[p.name]
            inside = (iv.m_min - 1e-3 <= m) & (m <= iv.m_max + 1e-3)
            strict = (iv.m_min + 1e-3 <= m) & (m <= iv.m_max - 1e-3)
            assert np.all(pr.satisfied[strict]) and not np.any(pr.satisfied & ~inside), (p.name, m)


def test_hold_against_the_direct_static_check(puma):
    """payload_max_hold is the largest m with |G⁻ᵀ(g(q) + m J_cᵀ (0, 0, 9.81))| ≤ Υ_b, J_c the
    linear Jacobian of the payload com (frame Jacobian shifted to the com)."""
    rng = np.random.default_rng(3)
    q = puma.lower + (puma.upper - puma.lower) * rng.random((40, puma.n))
    weak = puma.actuators.with_peak_torque(puma.actuators.peak_torque * 0.5)
    cap = evaluate(puma, q, weak, velocity=False, payload_geometry=GEOM)
    iv = payload_capacity(cap, SETTINGS)[HOLD]
    model, data = puma.model, puma.model.createData()
    G = puma.transmission
    tb = weak.peak_torque
    for k, qk in enumerate(q):
        J6 = pin.computeFrameJacobian(model, data, qk, puma.frame_id, pin.LOCAL_WORLD_ALIGNED)
        R = data.oMf[puma.frame_id].rotation
        dvec = R @ np.array(GEOM.com)
        skew = np.array([[0, -dvec[2], dvec[1]], [dvec[2], 0, -dvec[0]], [-dvec[1], dvec[0], 0]])
        Jc = J6[:3] - skew @ J6[3:]
        a = np.linalg.solve(G.T, pin.computeGeneralizedGravity(model, data, qk))
        b = np.linalg.solve(G.T, Jc.T @ np.array([0.0, 0.0, 9.81]))
        lo, hi = 0.0, SETTINGS.bound  # |a + m b| <= tb, row by row
        for ai, bi, ti in zip(a, b, tb):
            if bi == 0:
                ok = abs(ai) <= ti
                lo, hi = (lo, hi) if ok else (np.inf, -np.inf)
                continue
            r1, r2 = sorted(((ti - ai) / bi, (-ti - ai) / bi))
            lo, hi = max(lo, r1), min(hi, r2)
        if lo > hi:
            assert np.isnan(iv.m_max[k])
        else:
            assert iv.m_max[k] == pytest.approx(hi, rel=1e-9, abs=1e-9)
            assert iv.m_min[k] == pytest.approx(lo, rel=1e-9, abs=1e-9)
    assert np.nanmin(iv.m_max) < SETTINGS.bound  # some configurations are limited below the bound


def test_payload_can_be_required_and_scale_is_not_monotone(puma):
    """A payload can unload a joint that gravity loads: scale(m) then rises with m (seen in a
    share of random configurations), and with that joint's actuator just too weak to hold the
    arm alone the feasible set starts at m_min > 0 (checked on rebuilt models)."""
    rng = np.random.default_rng(11)
    q = puma.lower + (puma.upper - puma.lower) * rng.random((300, puma.n))
    p = PerformancePoint(acc_lin=2.0, name="p")
    s0 = evaluate(puma, q, velocity=False, points=(p,)).point_results[0].scale
    s1 = evaluate(rebuilt(puma, 1.0), q, velocity=False, points=(p,)).point_results[0].scale
    rising = np.mean(s1 > s0)
    assert 0.01 < rising < 0.5
    # A configuration and joint where the payload's gravity torque opposes the links'.
    zero = puma.actuators.with_peak_torque(np.full(puma.n, 1e3))
    g0 = evaluate(puma, q, zero, velocity=False).dce.G[:, : puma.n]
    g1 = evaluate(rebuilt(puma, 1.0), q, zero, velocity=False).dce.G[:, : puma.n] - g0
    k, i = np.unravel_index(np.argmax(np.where(g0 * g1 < 0, np.minimum(np.abs(g0), 10 * np.abs(g1)), 0)), g0.shape)
    assert abs(g0[k, i]) > 0.05 and abs(g1[k, i]) > 0.005  # N·m and N·m per kg, motor side
    peak = np.full(puma.n, 1e3)
    peak[i] = 0.9 * abs(g0[k, i])
    acts = puma.actuators.with_peak_torque(peak)
    p = PerformancePoint(acc_lin=0.05, name="p")
    cap = evaluate(puma, q[k : k + 1], acts, points=(p,), payload_geometry=GEOM)
    iv = payload_capacity(cap, SETTINGS)
    for name in (HOLD, "p"):
        lo, hi = iv[name].m_min[0], iv[name].m_max[0]
        assert 0 < lo < hi, name
        for m, expect in ((lo - 2e-3, False), (lo + 2e-3, True), (0.5 * (lo + hi), True)):
            c = evaluate(rebuilt(puma, m), q[k : k + 1], acts, velocity=False, points=(p,))
            ok = c.dce.gravity_feasible[0] if name == HOLD else c.point_results[0].satisfied[0]
            assert ok == expect, (name, m)
        assert iv[name].row[0] == -1 or iv[name].row[0] % puma.n != i or hi < SETTINGS.bound


def test_point_payload_equals_rebuilt_model(puma):
    """A point carrying 2.5 kg scales exactly as the point on a model rebuilt with 2.5 kg."""
    rng = np.random.default_rng(5)
    q = puma.lower + (puma.upper - puma.lower) * rng.random((20, puma.n))
    pts = tuple(replace(p, payload=2.5) for p in POINTS)
    got = evaluate(puma, q, points=pts, payload_geometry=GEOM)
    ref = evaluate(rebuilt(puma, 2.5), q, points=POINTS)
    for a, b in zip(got.point_results, ref.point_results):
        assert a.scale == pytest.approx(b.scale, rel=1e-9)
        assert np.array_equal(a.row, b.row)
    # consistency: satisfied with the payload  <=>  payload within [m_min, m_max]
    res = payload_capacity(got, SETTINGS)
    for p, a in zip(pts, got.point_results):
        iv = res[p.name]
        inside = (iv.m_min <= 2.5) & (2.5 <= iv.m_max)
        near = np.isclose(iv.m_max, 2.5, atol=2e-3) | np.isclose(iv.m_min, 2.5, atol=2e-3)
        assert np.array_equal(a.satisfied[~near], inside[~near])


def test_point_text_and_table_carry_a_payload():
    p = parse_point_text("9.8,0,0,0,0,0,2.5", "--point", "p")
    assert p.payload == 2.5 and p.acc_lin == 9.8
    assert parse_point_text("9.8,0,0,0,0,0", "--point", "p").payload == 0.0


@pytest.mark.parametrize(
    "table, key",
    [
        ("bound = -1.0", "payload_capacity.bound"),
        ("com = [0.0, 0.1]", "payload_capacity.com"),
        ("tolerance = 0.0", "payload_capacity.tolerance"),
        ("radius_of_gyration = 0.1\ninertia_per_kg = [0, 0, 0, 0, 0, 0]", "payload_capacity"),
    ],
)
def test_bad_payload_table_is_one_line_exit_2(tmp_path, capsys, table, key):
    src = (load_config("puma560").path).read_text().split("[payload_capacity]")[0]
    src = src.replace('urdf = "urdf/', f'urdf = "{load_config("puma560").path.parent}/urdf/')
    src = src.replace('"../catalogs/', f'"{load_config("puma560").path.parent.parent}/catalogs/')
    cfg = tmp_path / "bad.toml"
    cfg.write_text(src + "\n[payload_capacity]\n" + table + "\n")
    code, _, err = run_cli(
        ["map", str(cfg), "--config", str(cfg), "--out", str(tmp_path / "out"), "--scheduler", "sync", "--quiet"],
        capsys,
    )
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and key in err
    assert not (tmp_path / "out").exists()


def test_selection_sizes_actuators_for_a_carried_payload(puma):
    """Heuristic and optimiser with points carrying 2.5 kg (geometry GEOM): the chosen actuators
    meet the points on a model rebuilt with that payload, and need more torque than without it."""
    from pipeline.model.actuators import load_catalog
    from pipeline.selection import Problem, heuristic, optimize

    cat = load_catalog(load_config("puma560").path.parent.parent / "catalogs" / "seed001_table2_new_monotone.csv")
    q = np.deg2rad([[0, 0, 45, 0, 45, 0]])
    pts = (PerformancePoint(acc_lin=9.8, name="p1"), PerformancePoint(acc_ang=75.0, name="p2"))
    loaded = tuple(replace(p, payload=2.5) for p in pts)
    bare = optimize(Problem(puma, q, pts, "single"), cat)
    prob = Problem(puma, q, loaded, "single", payload_geometry=GEOM)
    heur = heuristic(prob, cat)
    opt = optimize(prob, cat, heur)
    for res in (heur, opt):
        assert res.status == "ok", res.message
        check = evaluate(rebuilt(puma, 2.5), q, res.actuators, velocity=False, points=pts)
        assert all(r.scale[0] >= 1 - 1e-6 for r in check.point_results)
    assert opt.actuators.peak_torque[:3].sum() > bare.actuators.peak_torque[:3].sum()
