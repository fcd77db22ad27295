"""Analytic constraint Jacobian of the optimiser (pipeline.selection.optimize._Objective.jacobian)
against central finite differences of the constraint values, its fallbacks, and the optimum, in
modes single/all (one row per DCE row) and average (one constraint per point)."""

from __future__ import annotations

import importlib

import numpy as np
import pytest

from pipeline.dce.points import point_scale
from pipeline.model.actuators import load_catalog
from pipeline.model.config import load_config
from pipeline.model.levels import PerformancePoint
from pipeline.selection import (
    ALPHA_CAP,
    ALPHA_TOL,
    Problem,
    evaluate_points,
    fd_jacobian,
    heuristic,
    interpolated_set,
    optimize,
)
from pipeline.selection.gradients import alpha_star as _alpha_star
from pipeline.selection.gradients import scale_slopes
from pipeline.selection.optimize import _Objective, _phi, segment_slopes
from tests.tolerance import assert_close

MONO = "catalogs/seed001_table2_new_monotone.csv"
UMIN = np.array([0.0004, 0.4, 0.2, 0.0004, 0.0004, 0.0004])
# peak torques strictly between catalogue nodes (0.0004, 0.004, 0.01, 0.2, 0.4, 0.6, 0.8, 1.2, 1.6)
PEAKS = [np.array([0.9, 1.1, 0.3, 0.003, 0.0021, 0.0007]), np.array([0.5, 1.5, 0.7, 0.1, 0.05, 0.007])]
POINTS = {
    "p1": PerformancePoint(9.8, 0, 0, 0, 0, 0, name="p1"),
    "p2": PerformancePoint(0, 75, 0, 0, 0, 0, name="p2"),
    "p3": PerformancePoint(0, 0, 0, 0, 1, 0, name="p3"),
    "mixed": PerformancePoint(0, 0, 0, 0, 0.3, 1.0, name="pm"),
    "ang": PerformancePoint(0, 0, 0, 0, 0, 2.0, name="pw"),
    "combo": PerformancePoint(3, 20, 5, 1, 0.5, 0, name="pc"),
}
#: Regression pin, not an independent reference: the seed example's optimum cost as measured with
#: the former all-finite-difference Jacobian (the analytic gradients must reach the same optimum).
SEED_COST_FD = 2050.366179679546


@pytest.fixture(scope="module")
def cfg():
    return load_config("puma560")


@pytest.fixture(scope="module")
def cat():
    return load_catalog(MONO)


def _configs(cfg, mode):
    if mode == "single":
        return np.deg2rad([0, 0, 45, 0, 45, 0])[None]
    return cfg.grid.chunk(0, cfg.grid.size)[112:121:4]  # 3 Table-1 configurations


def _rel_errors(Ja, Jf):
    """(error / Jacobian scale, error / scale of the part beyond the trivial ∂𝕋/∂Υ = 1 entries)."""
    err = np.abs(Ja - Jf).max()
    nontrivial = np.abs(Jf - (Jf != 0)).max()
    return err / np.abs(Jf).max(), err / nontrivial


@pytest.mark.parametrize("mode", ["single", "all"])
@pytest.mark.parametrize("point", list(POINTS))
def test_analytic_jacobian_matches_central_differences(cfg, cat, mode, point):
    pr = Problem(cfg.robot, _configs(cfg, mode), (POINTS[point],), mode)
    obj = _Objective(pr, cat, UMIN)
    for peaks in PEAKS:
        y = peaks / UMIN
        assert obj.analytic(y)
        Ja = obj.jacobian(y)
        Jf = fd_jacobian(obj.constraints, y, 1e-6)
        assert Ja.shape == Jf.shape == (len(obj.constraints(y)), 6)
        rel, rel_nt = _rel_errors(Ja, Jf)
        assert rel < 1e-5 and rel_nt < 1e-5, (rel, rel_nt)
        # each row depends on one actuator only (rows j and n + j on y_j): the sparsity used
        n = 6
        mask = np.zeros_like(Jf, dtype=bool)
        mask[np.arange(len(Jf)), np.arange(len(Jf)) % n] = True
        assert np.all(Jf[~mask] == 0) and np.all(Ja[~mask] == 0)


def test_all_points_together_and_counts(cfg, cat):
    """Several points at once (row layout as constraints()), and no extra evaluation when the
    constraints at y are cached (SLSQP asks for values, then the Jacobian, at the same y)."""
    pr = Problem(cfg.robot, _configs(cfg, "all"), tuple(POINTS[k] for k in ("p1", "p2", "p3", "mixed")), "all")
    obj = _Objective(pr, cat, UMIN)
    y = PEAKS[0] / UMIN
    obj.constraints(y)
    before = obj.evaluations
    Ja = obj.jacobian(y)
    assert obj.evaluations == before + 2  # the mixed point's rows only: one step up, one down
    Jf = fd_jacobian(obj.constraints, y, 1e-6)
    assert max(_rel_errors(Ja, Jf)) < 1e-5
    pr2 = Problem(cfg.robot, _configs(cfg, "all"), tuple(POINTS[k] for k in ("p1", "p2", "p3")), "all")
    obj2 = _Objective(pr2, cat, UMIN)
    obj2.constraints(y)
    before = obj2.evaluations
    obj2.jacobian(y)
    assert obj2.evaluations == before


def test_phi_derivatives_every_branch():
    """∂φ/∂lin = α*, ∂φ/∂quad = α*² in each branch of _phi (α* = 1; interior −lin/(2 quad); 0)."""
    lin = np.array([1.0, 2.0, 0.5, 3.0, 0.0, 0.2])
    quad = np.array([0.3, -0.5, -2.0, -0.1, -1.0, 0.0])
    a = _alpha_star(lin, quad)
    assert np.allclose(a, [1.0, 1.0, 0.125, 1.0, 0.0, 1.0])
    h = 1e-7
    d_lin = (_phi(lin + h, quad) - _phi(lin - h, quad)) / (2 * h)
    d_quad = (_phi(lin, quad + h) - _phi(lin, quad - h)) / (2 * h)
    assert np.allclose(d_lin, a, atol=1e-7) and np.allclose(d_quad, a * a, atol=1e-7)


def test_segment_slopes(cat):
    P = cat.peak_torque
    mid = 0.5 * (P[:-1] + P[1:])
    h = 1e-9
    s = segment_slopes(cat, mid)
    for f, attr in (("max_speed", "max_speed"), ("rotor_inertia", "rotor_inertia")):
        fd = (getattr(interpolated_set(cat, mid + h), attr) - getattr(interpolated_set(cat, mid - h), attr)) / (2 * h)
        assert np.allclose(s[f], fd, rtol=1e-5, atol=1e-12 * np.abs(fd).max())
    # at a node: the segment above; at the last node: the segment below
    at = segment_slopes(cat, P)
    assert np.allclose(at["rotor_inertia"][:-1], s["rotor_inertia"])
    assert at["rotor_inertia"][-1] == s["rotor_inertia"][-1]


def test_fallbacks_are_finite_differences(cfg, cat, tmp_path):
    y = PEAKS[0] / UMIN
    # a catalogue whose motor mass grows with torque: link inertia and gravity change, fd_jacobian
    rows = [f"{a.name},{a.peak_torque},{a.max_speed},{a.rotor_inertia},{0.05 + a.peak_torque}" for a in cat.entries]
    p = tmp_path / "mass.csv"
    p.write_text("name,peak_torque[N*m],max_speed[rad/s],rotor_inertia[kg*m^2],mass[kg]\n" + "\n".join(rows) + "\n")
    mcat = load_catalog(p)
    obj = _Objective(Problem(cfg.robot, _configs(cfg, "single"), (POINTS["p1"],)), mcat, UMIN)
    assert not obj.analytic(y)
    assert np.array_equal(obj.jacobian(y), fd_jacobian(obj.constraints, y, 1e-6))
    # constant (nonzero) masses do not depend on y: analytic again, and right
    const = tmp_path / "const.csv"
    const.write_text(
        "name,peak_torque[N*m],max_speed[rad/s],rotor_inertia[kg*m^2],mass[kg]\n"
        + "\n".join(f"{a.name},{a.peak_torque},{a.max_speed},{a.rotor_inertia},0.2" for a in cat.entries)
        + "\n"
    )
    obj = _Objective(
        Problem(cfg.robot, _configs(cfg, "single"), (POINTS["p1"], POINTS["p3"])), load_catalog(const), UMIN
    )
    assert obj.analytic(y)
    assert max(_rel_errors(obj.jacobian(y), fd_jacobian(obj.constraints, y, 1e-6))) < 1e-5


def test_seed_optimum_unchanged(cfg, cat, monkeypatch):
    """The seed example (puma560, the config's [selection] q, the monotone catalogue): the same
    optimum with the analytic Jacobian as with the former finite-difference one."""
    sel = cfg.selection
    pr = Problem(cfg.robot, sel.q[None], cfg.points)
    start = heuristic(pr, cat)
    res = optimize(pr, cat, start)
    assert res.status == "ok", res.message
    assert res.info["gradients"] == "cost exact; constraints analytic"
    assert abs(res.cost - SEED_COST_FD) <= 1e-6 * SEED_COST_FD
    # and against a run forced onto the finite-difference path now
    monkeypatch.setattr(_Objective, "analytic", lambda self, y: False)
    fd = optimize(pr, cat, start)
    assert fd.status == "ok"
    assert abs(res.cost - fd.cost) <= 1e-6 * fd.cost
    assert np.allclose(res.peak_torque, fd.peak_torque, rtol=1e-6)
    assert res.info["constraint_evaluations"] < fd.info["constraint_evaluations"]


# --------------------------------------------------------------------------- mode average

#: Peak torques [N·m] between catalogue nodes; the third holds joint 2 below the gravity torque of
#: some configurations (α = 0 there).
AVG_PEAKS = [*PEAKS, np.array([0.9, 0.41, 0.3, 0.003, 0.0021, 0.0007])]
AVG_POINTS = {
    "config": None,  # the config's p1, p2, p3
    "speed_w": (PerformancePoint(0, 0, 0, 0, 0, 2.0, name="pw"),),  # Coriolis: angular block
    "combo": (POINTS["combo"],),  # acceleration, force, moment and ‖v‖
    "mixed": (POINTS["mixed"],),  # terms by finite differences
    "payload": (PerformancePoint(9.8, 0, 0, 0, 0.5, 0, payload=0.5, name="pl"),),  # likewise
}


def _avg_configs(cfg, count: int = 40):
    """``count`` random Table-1 configurations and a wrist-singular one (q5 = 0: α = 0)."""
    Q = cfg.grid.chunk(0, cfg.grid.size)
    sub = Q[np.sort(np.random.default_rng(0).choice(len(Q), count, replace=False))]
    return np.concatenate([sub, np.deg2rad([[0, 0, 45, 0, 0, 0]])])


@pytest.mark.parametrize("points", list(AVG_POINTS))
def test_average_jacobian_matches_central_differences(cfg, cat, points):
    """Mode average: the implicit-function Jacobian against central differences of the
    constraint values (the weighted, capped mean of α over the configurations), with weights, a
    singular configuration, gravity-infeasible ones and capped ones among them."""
    pts = AVG_POINTS[points] or cfg.points
    Q = _avg_configs(cfg)
    pr = Problem(cfg.robot, Q, pts, "average", np.linspace(0.5, 2.0, len(Q)))
    obj = _Objective(pr, cat, UMIN)
    for peaks in AVG_PEAKS if points != "mixed" else AVG_PEAKS[2:]:  # the mixed bound is slow
        y = peaks / UMIN
        assert obj.analytic(y)
        Ja = obj.jacobian(y)
        Jf = fd_jacobian(obj.constraints, y, 1e-6)
        assert Ja.shape == Jf.shape == (len(pts), 6)
        assert np.abs(Jf).max() > 0
        err = np.abs(Ja - Jf).max() / np.abs(Jf).max()
        assert err < 1e-5, (peaks, err)
    ev = evaluate_points(pr, obj.acts(AVG_PEAKS[2] / UMIN))
    assert ev.singular.sum() == 1 and (~ev.gravity_ok).sum() >= 1  # α = 0 cases were in the mean
    if points == "config":
        assert np.all(evaluate_points(pr, obj.acts(AVG_PEAKS[1] / UMIN)).alpha_cfg[1, :-1] >= ALPHA_CAP)  # p2 capped


def test_scale_slopes_implicit_function_theorem():
    """∂α/∂(t, lin, quad) of the limiting row (gradients.scale_slopes) against central differences
    of point_scale itself, on random rows of every branch; 0 where α is inf or 0 and at a tangent root."""
    rng = np.random.default_rng(3)
    N = 400
    lin = rng.normal(0.5, 1.0, (N, 4))
    quad = rng.normal(0.0, 1.0, (N, 4))
    t = rng.uniform(0.2, 2.0, (N, 4))
    t[:5, 1] = -0.1  # gravity beyond an actuator: α = 0
    res = point_scale(lin, quad, t)
    assert np.any(np.isinf(res.scale)) and np.any(res.scale == 0) and np.any(np.isfinite(res.scale) & (res.scale > 0))
    one, zero = np.ones_like(lin), np.zeros_like(lin)
    h = 1e-7
    for k, (dt, dl, dq) in enumerate(((one, zero, zero), (zero, one, zero), (zero, zero, one))):
        d = scale_slopes(lin, quad, res.scale, res.row, dt, dl, dq)
        args_hi = [lin + h * dl, quad + h * dq, t + h * dt]
        args_lo = [lin - h * dl, quad - h * dq, t - h * dt]
        hi, lo = point_scale(*args_hi).scale, point_scale(*args_lo).scale
        ok = np.isfinite(hi) & np.isfinite(lo) & (res.scale > 0)
        fd = (hi[ok] - lo[ok]) / (2 * h)
        assert np.allclose(d[ok], fd, rtol=1e-5, atol=1e-6), k
        assert np.all(d[~np.isfinite(res.scale) | (res.scale == 0)] == 0)
    # tangent root of quad s² + lin s − t (lin² = 4 |quad| t): s = 1, 2 quad s + lin = 0
    L, Qd = np.array([[2.0]]), np.array([[-1.0]])
    assert scale_slopes(L, Qd, np.array([1.0]), np.array([0]), np.ones((1, 1)), L, Qd)[0] == 0.0


def test_average_gradient_is_the_same_on_dask_blocks(cfg, cat, monkeypatch):
    """The per-configuration slopes are computed in the evaluation tasks and summed on the
    client: the same Jacobian (within the suite's tolerance: other blocks round differently) with a Dask
    client in blocks of 7 configurations as in-process."""
    from dask.distributed import Client

    from pipeline.jobs.selection import DaskRunner

    opt = importlib.import_module("pipeline.selection.optimize")  # the module, not the function

    Q = _avg_configs(cfg, 12)
    pts = (*cfg.points, POINTS["mixed"])
    y = AVG_PEAKS[0] / UMIN
    local = _Objective(Problem(cfg.robot, Q, pts, "average", np.linspace(0.5, 2.0, len(Q))), cat, UMIN)
    J_local, c_local = local.jacobian(y), local.constraints(y)
    monkeypatch.setattr(opt, "IN_PROCESS_CONFIGS", 0)  # evaluate on the client
    with Client(processes=False, n_workers=2, threads_per_worker=1, dashboard_address=":0") as client:
        pr = Problem(cfg.robot, Q, pts, "average", np.linspace(0.5, 2.0, len(Q)), runner=DaskRunner(client), chunk=7)
        dist = _Objective(pr, cat, UMIN)
        assert dist.problem.runner is pr.runner and dist.links(dist.acts(y)) is None
        J_dist, c_dist = dist.jacobian(y), dist.constraints(y)
    assert_close(J_dist, J_local, what="constraint Jacobian")
    assert_close(c_dist, c_local, what="constraints")


@pytest.mark.parametrize("sl, points", [(slice(96, 112, 4), ("p1", "p2", "p3")), (slice(224, 240, 3), ("p2", "p3"))])
def test_average_optimum_unchanged_vs_finite_differences(cfg, cat, monkeypatch, sl, points):
    """Mode average on a few Table-1 configurations: the analytic Jacobian reaches the optimum of a
    run forced onto finite differences (cost, peak torques, feasibility, the KKT active sets), in
    fewer constraint evaluations. (The constraints are piecewise smooth; the optimum sits on kinks,
    where the two Jacobians pick different one-sided derivatives, so the KKT residuals differ.)"""
    Q = cfg.grid.chunk(0, cfg.grid.size)[sl]
    pts = tuple(p for p in cfg.points if p.name in points)
    pr = Problem(cfg.robot, Q, pts, "average")
    start = heuristic(pr, cat)
    res = optimize(pr, cat, start)
    assert res.info["gradients"].startswith("cost exact; constraints analytic (mode average")
    monkeypatch.setattr(_Objective, "analytic", lambda self, y: False)
    fd = optimize(pr, cat, start)
    assert "central finite differences" in fd.info["gradients"]
    # SLSQP's iteration count depends on the last bits (another CPU's BLAS, DCMAP_JITTER): one of
    # the two runs may stop at its iteration limit. "not_converged" is accepted for at most one of
    # them, and only within the stated bound: the same active sets (asserted below) and a cost
    # within 1e-6 (relative) of the converged run's, the iterate feasible (α >= 1 - ALPHA_TOL).
    assert "ok" in (res.status, fd.status) and {res.status, fd.status} <= {"ok", "not_converged"}, (
        res.message,
        fd.message,
    )
    assert abs(res.cost - fd.cost) <= 1e-6 * fd.cost
    assert np.allclose(res.peak_torque, fd.peak_torque, rtol=1e-4)
    for r in (res, fd):
        assert np.all(r.alpha_after >= 1 - ALPHA_TOL)
    for k in ("active_constraints", "active_lower", "active_upper"):
        assert np.array_equal(res.info["kkt"][k], fd.info["kkt"][k]), k
    assert res.info["constraint_evaluations"] < fd.info["constraint_evaluations"]
