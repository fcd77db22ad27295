"""Actuator selection (seed 001 §3): each result is checked by an independent computation.

The independent check (:func:`sampled_ok`) does not use pipeline.dce.matrices/velocity/points: it calls
Pinocchio directly (rnea, crba-free), adds the reflected rotor inertia itself, differentiates J by
central differences along q̇, and tests the actuator torques Υ = G⁻ᵀ Γ for sampled task
directions against the speed-reduced capacity Υ_bound (1 − |θ̇|/θ̇_max).
"""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import pytest

from pipeline.errors import CatalogError, InputError
from pipeline.model.actuators import ActuatorSet, load_catalog
from pipeline.model.config import load_config
from pipeline.model.levels import PerformancePoint
from pipeline.selection import (
    ALPHA_CAP,
    Problem,
    evaluate_points,
    fd_jacobian,
    heuristic,
    interpolated_set,
    optimize,
    parse_points_text,
    parse_selection_table,
)
from pipeline.selection.optimize import _Objective
from tests.helpers import run_cli as _cli

FULL = "catalogs/seed001_table2.csv"
MONO = "catalogs/seed001_table2_new_monotone.csv"
Q0 = np.deg2rad([0, 0, 45, 0, 45, 0])


@pytest.fixture(scope="module")
def cfg():
    return load_config("puma560")


@pytest.fixture(scope="module")
def single(cfg):
    return Problem(cfg.robot, Q0[None], cfg.points)


@pytest.fixture(scope="module")
def heur_full(single):
    return heuristic(single, load_catalog(FULL))


@pytest.fixture(scope="module")
def heur_mono(single):
    return heuristic(single, load_catalog(MONO))


@pytest.fixture(scope="module")
def opt(single, heur_mono):
    return optimize(single, load_catalog(MONO), heur_mono)


# --------------------------------------------------------------------------- independent check


def _directions(k: int, dim: int, rng) -> np.ndarray:
    u = rng.normal(size=(k, dim))
    return u / np.linalg.norm(u, axis=1, keepdims=True)


def sampled_ok(
    robot, q, acts, point: PerformancePoint, alpha: float = 1.0, samples: int = 400, seed: int = 0, tol: float = 1e-9
) -> bool:
    """True if no sampled task direction at scale α violates an actuator's torque capacity."""
    model = robot.model_for(acts)
    data = model.createData()
    fid, rows = robot.frame_id, list(robot.task_rows)
    G = robot.transmission
    GiT = np.linalg.inv(G).T
    Irot = G.T @ np.diag(acts.rotor_inertia) @ G

    def jac(qq):
        return pin.computeFrameJacobian(model, data, qq, fid, pin.LOCAL_WORLD_ALIGNED)[rows]

    J = jac(q)
    Ji = np.linalg.inv(J)
    rng = np.random.default_rng(seed)
    vd, wd, f, m, v, w = np.asarray(point.values) * alpha
    dirs = [_directions(samples, 3, rng) for _ in range(6)]
    for s in range(samples):
        acc = np.concatenate([vd * dirs[0][s], wd * dirs[1][s]])
        vel = np.concatenate([v * dirs[2][s], w * dirs[3][s]])
        wrench = np.concatenate([f * dirs[4][s], m * dirs[5][s]])
        qd = Ji @ vel
        eps = 1e-6
        Jdot_qd = (jac(q + eps * qd) - jac(q - eps * qd)) @ qd / (2 * eps)
        qdd = Ji @ (acc - Jdot_qd)
        tau = pin.rnea(model, data, q, qd, qdd) + Irot @ qdd + J.T @ wrench
        ups = GiT @ tau
        cap = acts.peak_torque * (1 - np.abs(G @ qd) / acts.max_speed)
        if np.any(np.abs(ups) > cap + tol):
            return False
    return True


def independent_alpha_acc(robot, q, acts, point: PerformancePoint) -> float:
    """α of a pure acceleration point from E = G⁻ᵀ A J⁻¹ computed here (eq. 11 with ℂ = 𝔽 = 0)."""
    model = robot.model_for(acts)
    data = model.createData()
    A = pin.crba(model, data, q)
    A = np.triu(A) + np.triu(A, 1).T + robot.transmission.T @ np.diag(acts.rotor_inertia) @ robot.transmission
    g = pin.computeGeneralizedGravity(model, data, q)
    J = pin.computeFrameJacobian(model, data, q, robot.frame_id, pin.LOCAL_WORLD_ALIGNED)[list(robot.task_rows)]
    GiT = np.linalg.inv(robot.transmission).T
    E = GiT @ A @ np.linalg.inv(J)
    r = robot.n_linear
    need = np.linalg.norm(E[:, :r], axis=1) * point.acc_lin + np.linalg.norm(E[:, r:], axis=1) * point.acc_ang
    margin = acts.peak_torque - np.abs(GiT @ g)
    return float(np.min(margin / need))


# --------------------------------------------------------------------------- heuristic


def test_heuristic_satisfies_every_point_independently(cfg, heur_full, heur_mono):
    for res in (heur_full, heur_mono):
        assert res.status == "ok", res.message
        assert np.all(res.alpha_after >= 1)
        for p in cfg.points:
            assert sampled_ok(cfg.robot, Q0, res.actuators, p), p.name
        for p in cfg.points[:2]:
            assert independent_alpha_acc(cfg.robot, Q0, res.actuators, p) >= 1
    # and the original PUMA motors fail p1 and p3 here (the reason to select at all)
    assert not sampled_ok(cfg.robot, Q0, cfg.robot.actuators, cfg.points[2])
    # history: one record per evaluation, each change moves the limiting actuator one step up
    h = heur_full.history
    assert h[0]["peak_torque"].tolist() == heur_full.start.peak_torque.tolist()
    for a, b in zip(h, h[1:]):
        d = np.nonzero(a["peak_torque"] != b["peak_torque"])[0]
        assert d.tolist() == [a["moved"] - 1] and b["peak_torque"][d[0]] > a["peak_torque"][d[0]]


def test_heuristic_start_is_smallest_that_holds_gravity(cfg, single):
    cat = load_catalog(FULL)
    res = heuristic(single, cat)
    need = res.info["gravity_need"]
    P = cat.peak_torque
    for i, a in enumerate(res.start.actuators):
        assert a.peak_torque > need[i]
        assert not np.any((P > need[i]) & (P < a.peak_torque))


def test_heuristic_is_minimal_one_step_down(single, heur_full):
    """Moving any actuator one catalogue step down (not below the gravity start) breaks a point."""
    cat = load_catalog(FULL)
    idx = heur_full.info["catalog_index"]
    start = heur_full.info["start_index"]
    broken = {}
    for j in range(6):
        if idx[j] == start[j]:
            continue  # already the smallest that holds gravity: nothing below to try
        trial = list(idx)
        trial[j] -= 1
        from pipeline.model.actuators import ActuatorSet

        acts = ActuatorSet("t", tuple(cat.entries[i] for i in trial))
        broken[j] = not evaluate_points(single, acts).satisfied.all()
    assert broken and all(broken.values()), broken


# --------------------------------------------------------------------------- optimisation


def test_optimizer_feasible_cheaper_and_kkt(cfg, single, heur_mono, opt):
    assert opt.status == "ok", opt.message
    assert np.all(opt.alpha_after >= 1 - 1e-6)
    # independent check on a slightly relaxed point (the optimum sits on the boundary)
    for p in cfg.points:
        q = PerformancePoint(*(np.asarray(p.values) * (1 - 1e-5)), name=p.name)
        assert sampled_ok(cfg.robot, Q0, opt.actuators, q, samples=200), p.name
    for p in cfg.points[:2]:
        assert independent_alpha_acc(cfg.robot, Q0, opt.actuators, p) >= 1 - 1e-6
    # the check is tight: 5 % beyond the optimum some sampled direction already saturates
    assert not all(sampled_ok(cfg.robot, Q0, opt.actuators, p, alpha=1.05, samples=400) for p in cfg.points[:2])
    assert opt.cost <= opt.info["heuristic_cost"] + 1e-9
    kkt = opt.info["kkt"]
    assert kkt["relative_residual"] < 1e-4
    assert np.all(kkt["multipliers"] >= 0)
    # SLSQP's own multipliers are nonzero only on constraints the KKT check finds active
    lam = opt.info["slsqp_multipliers"]
    assert set(np.nonzero(lam > 1e-6)[0]) <= set(kkt["active_constraints"].tolist())
    # every actuator is pinned by a point or by its lower bound (Υ_min): nothing left to shave
    cat = load_catalog(MONO)
    umin = opt.info["peak_torque_min"]
    obj = _Objective(single, cat, umin)
    y = opt.peak_torque / umin
    c = obj.constraints(y)
    J = fd_jacobian(obj.constraints, y, 1e-6, np.ones(6), opt.info["peak_torque_max"] / umin)
    act_cols = np.abs(J[kkt["active_constraints"]]).sum(axis=0) > 0
    for j in range(6):
        assert act_cols[j] or j in kkt["active_lower"].tolist()
    assert np.min(c) > -1e-6


def test_constraint_gradient_against_independent_step(single):
    cat = load_catalog(MONO)
    umin = np.array([0.0004, 0.4, 0.2, 0.0004, 0.0004, 0.0004])
    obj = _Objective(single, cat, umin)
    peaks = np.array([0.9, 1.1, 0.3, 0.003, 0.0021, 0.0007])  # between catalogue nodes
    y = peaks / umin
    J1 = fd_jacobian(obj.constraints, y, 1e-6)
    # independent: 5-point stencil with a 100x larger step
    J2 = np.empty_like(J1)
    for i in range(6):
        h = 1e-4 * y[i]
        e = np.zeros(6)
        e[i] = h
        f = obj.constraints
        J2[:, i] = (-f(y + 2 * e) + 8 * f(y + e) - 8 * f(y - e) + f(y - 2 * e)) / (12 * h)
    scale = np.abs(J2).max()
    assert np.allclose(J1, J2, rtol=1e-4, atol=1e-6 * scale)


def test_optimize_refuses_nonmonotonic_catalogue(single, heur_mono):
    with pytest.raises(CatalogError, match="not monotonic"):
        optimize(single, load_catalog("catalogs/seed001_table2_new.csv"), heur_mono)


def test_interpolation_is_linear_between_rows():
    cat = load_catalog(MONO)
    s = interpolated_set(cat, np.array([0.3, 0.0004, 1.6]))
    assert np.isclose(s.rotor_inertia[0], 0.5 * (1.6e-7 + 2.7e-7))
    assert np.isclose(s.max_speed[0], 0.5 * (1885 + 1414))
    assert np.isclose(s.rotor_inertia[1], 1.1e-8) and np.isclose(s.max_speed[2], 859)


# --------------------------------------------------------------------------- workspace


def test_workspace_average_and_all(cfg):
    # 6 Table-1 configurations (q2 = 0, q3 = 45 deg, wrist varied); most of the full grid is
    # infeasible in "all" mode with this catalogue (see test_workspace_all_full_grid_infeasible)
    Q = cfg.grid.chunk(0, cfg.grid.size)[112:128:3]
    pts = cfg.points[:2]  # the acceleration points: α_ij checked independently below
    w = np.linspace(1, 2, len(Q))
    cat = load_catalog(MONO)
    for mode in ("average", "all"):
        pr = Problem(cfg.robot, Q, pts, mode, w if mode == "average" else None)
        res = heuristic(pr, cat)
        assert res.status == "ok", res.message
        a = np.array([[independent_alpha_acc(cfg.robot, q, res.actuators, p) for q in Q] for p in pts])
        agg = (np.minimum(a, ALPHA_CAP) * w).sum(1) / w.sum() if mode == "average" else a.min(1)
        assert np.allclose(agg, res.alpha_after, rtol=1e-9)
        assert np.all(agg >= 1)
        if mode == "all":  # strict mode: every configuration
            assert np.all(a >= 1)
    pr = Problem(cfg.robot, Q[:4], cfg.points, "all")
    o = optimize(pr, cat)
    assert o.status == "ok", o.message
    assert np.all(evaluate_points(pr, o.actuators).alpha_cfg >= 1 - 1e-6)


def test_workspace_all_full_grid_infeasible(cfg):
    """Strict mode on the whole Table-1 grid: near-singular configurations make p1 impossible."""
    Q = cfg.grid.chunk(0, cfg.grid.size)
    res = heuristic(Problem(cfg.robot, Q, cfg.points[:1], "all"), load_catalog(MONO))
    assert res.status == "infeasible" and "p1" in res.message and "ran out" in res.message


# --------------------------------------------------------------------------- errors and CLI


def test_infeasible_catalogue_names_point_and_actuator(single, tmp_path, capsys):
    small = tmp_path / "small.csv"
    small.write_text(
        "name,peak_torque[N*m],max_speed[rad/s],rotor_inertia[kg*m^2]\na,0.3,1885,1.6e-7\nb,0.5,1414,2.7e-7\n"
    )
    res = heuristic(single, load_catalog(small))
    assert res.status == "infeasible"
    assert "point p" in res.message and "actuator" in res.message
    tiny = tmp_path / "tiny.csv"
    tiny.write_text("name,peak_torque[N*m],max_speed[rad/s],rotor_inertia[kg*m^2]\na,0.01,1885,1e-8\n")
    res = heuristic(single, load_catalog(tiny))
    assert res.status == "infeasible" and res.message.startswith("gravity: actuator 2")
    code, out, err = _cli(["select", "puma560", "--catalog", str(small), "--out", str(tmp_path / "o")], capsys)
    assert code == 1 and err.count("\n") == 1 and "catalogue ran out" in err
    doc = json.loads((tmp_path / "o" / "heuristic_single.json").read_text())
    assert doc["status"] == "infeasible" and doc["units"]["peak_torque"].startswith("N*m")


def test_cli_outputs_and_mixed_point(tmp_path, capsys):
    code, out, err = _cli(
        ["select", "puma560", "--catalog", FULL, "--points", "2,0,0,0,0.1,0.5", "--out", str(tmp_path)], capsys
    )
    assert code == 0, err
    assert "conservative mixed bound" in err and "(mixed bound)" in out
    doc = json.loads((tmp_path / "heuristic_single.json").read_text())
    assert doc["points"][0]["conservative_mixed_velocity_bound"] is True
    assert len(doc["history"]) >= 1 and len(doc["alpha_before"]) == len(doc["alpha_after"]) == 1
    assert "| Joint | Original | Heuristic |" in out


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--points", "1,2,3"], "expected 6 or 7 numbers"),
        (["--points", "a,0,0,0,0,0"], "6 comma-separated numbers"),
        (["--points", "-1,0,0,0,0,0"], ">= 0"),
        (["--points", "0,0,0,0,0,0"], "nonzero"),
        (["--points", "nan,0,0,0,0,1"], "finite"),
        (["--q", "0,0,0"], "expected 6"),
        (["--method", "fast"], "heuristic or optimize"),
        (["--method", "optimize", "--catalog", "catalogs/seed001_table2_new.csv"], "not monotonic"),
        (["--mode", "all"], "only with --workspace"),
    ],
)
def test_cli_malformed_input_exit_2(args, needle, tmp_path, capsys):
    code, out, err = _cli(["select", "puma560", "--out", str(tmp_path)] + args, capsys)
    assert code == 2 and err.count("\n") == 1 and needle in err, err


def test_parsers():
    pts = parse_points_text("9.8,0,0,0,0,0; 0,75,0,0,0,0")
    assert [p.name for p in pts] == ["p1", "p2"] and pts[1].acc_ang == 75
    with pytest.raises(InputError):
        parse_points_text(";")
    s = parse_selection_table({"q": [0, 90], "unit": "deg", "mode": "all"}, 2, 3, "x.toml")
    assert np.allclose(s.q, [0, np.pi / 2]) and s.mode == "all"
    for bad in ({"q": [0]}, {"unit": "grad"}, {"mode": "max"}, {"weights": [1, -1, 1]}, {"foo": 1}):
        with pytest.raises(InputError):
            parse_selection_table(bad, 2, 3, "x.toml")


def test_workspace_evaluation_on_a_real_dask_cluster_equals_in_process(cfg):
    """Workspace mode evaluates the configurations as Dask tasks (seed 001 §3.4 on the pipeline's
    scheduler): a local cluster of worker processes on 127.0.0.1 gives the same heuristic run."""
    from pathlib import Path

    from dask.distributed import Client

    from pipeline.jobs.selection import DaskRunner
    from pipeline.selection import Problem, heuristic

    Q = cfg.grid.chunk(0, 60)
    cat = load_catalog(Path(__file__).resolve().parents[2] / "catalogs/seed001_table2.csv")
    local = heuristic(Problem(cfg.robot, Q, cfg.points, "average"), cat)
    with Client(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0", silence_logs=40) as client:
        assert all(addr.startswith("tcp://127.0.0.1") for addr in client.scheduler_info()["workers"])
        dist = heuristic(Problem(cfg.robot, Q, cfg.points, "average", runner=DaskRunner(client), chunk=16), cat)
    assert dist.status == local.status == "ok"
    assert np.array_equal(dist.peak_torque, local.peak_torque)
    assert np.allclose(dist.alpha_after, local.alpha_after, rtol=1e-12)
    assert len(dist.history) == len(local.history)


def test_heuristic_on_the_redundant_panda():
    """Panda (7 joints, 6 task rows): the heuristic moves, at each step, the facet's saturated
    actuator with the largest share |ν·k_j| Υ_b,j of h(ν) (recomputed here from K = J A⁻¹ and ν),
    and ends with every point satisfied."""
    from pipeline.dce.capability import evaluate
    from pipeline.model.robot import load_robot

    robot = load_robot("panda")
    q = np.deg2rad([[0, -45, 0, -135, 0, 90, 45]])
    points = (PerformancePoint(acc_lin=12.0, name="fast"),)
    res = heuristic(Problem(robot, q, points, mode="single"), robot.catalog)
    assert res.status == "ok" and np.all(res.alpha_after >= 1.0)
    moved = [h for h in res.history if "moved" in h]
    assert moved
    for h in moved:
        acts = ActuatorSet("h", tuple(robot.catalog[name] for name in h["actuators"]))
        cap = evaluate(robot, q, acts, velocity=False, points=points)
        row = cap.point_results[0].row[0]
        nu = cap.dce.nu[0, row]
        K = np.linalg.solve(cap.dynamics.mass_matrix[0], cap.dynamics.jacobian[0].T).T
        share = np.abs(nu @ K) * acts.peak_torque
        assert h["moved"] == int(np.argmax(share)) + 1
