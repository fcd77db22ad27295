"""Actuator optimisation (seed 001 §3.2, eq. 10–14): continuous peak torques, catalogue
properties interpolated linearly, SLSQP from the heuristic's result; a local optimum."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..actuators import Actuator, ActuatorSet, Catalog
from ..capability import PerformancePoint, evaluate
from ..velocity import coriolis_bound
from .heuristic import heuristic
from .problem import ALPHA_TOL, Problem, evaluate_points
from .result import SelectionResult


def interpolated_set(catalog: Catalog, peak: np.ndarray, name: str = "optimized") -> ActuatorSet:
    """Actuators with the given peak torques [N·m] and max speed, rotor inertia and mass linearly
    interpolated in the catalogue (seed 001 §3.2); peak must lie in the catalogue's range."""
    e = catalog.entries
    P = catalog.peak_torque
    cols = {f: np.array([getattr(a, f) for a in e]) for f in ("max_speed", "rotor_inertia", "mass")}
    acts = []
    for i, p in enumerate(np.asarray(peak, dtype=float)):
        vals = {f: float(np.interp(p, P, c)) for f, c in cols.items()}
        acts.append(Actuator(f"interp-{p:.4g}", float(p), **vals))
    return ActuatorSet(name, tuple(acts))


def _phi(lin: np.ndarray, quad: np.ndarray) -> np.ndarray:
    """max over α ∈ [0, 1] of quad α² + lin α (C¹ in lin, quad)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        vertex = np.where(quad < 0, lin / (-2.0 * quad), np.inf)
        inner = np.where(quad < 0, lin * lin / (-4.0 * quad), 0.0)
    full = lin + quad
    return np.where(vertex >= 1.0, full, np.where(lin > 0, inner, 0.0))


def point_terms(cap, p: PerformancePoint):
    """lin, quad, t (N, 2n) of eq. 11 for one point, as :func:`capability.evaluate` forms them."""
    d = cap.dce
    vd, wd, f, m, v, w = p.values
    lin = d.A[..., 0] * vd + d.A[..., 1] * wd + d.F[..., 0] * f + d.F[..., 1] * m + cap.S_v * v + cap.S_w * w
    quad = coriolis_bound(cap.H, d.n_linear, v, w) if (v or w) else np.zeros_like(lin)
    return lin, quad, d.T


class _Objective:
    """Constraint values of the optimisation in y = Υ/Υ_min, cached by y."""

    def __init__(self, problem: Problem, catalog: Catalog, ymin: np.ndarray):
        self.problem, self.catalog, self.umin = problem, catalog, ymin
        self._cache: dict = {}
        self.evaluations = 0

    def acts(self, y):
        return interpolated_set(self.catalog, np.asarray(y) * self.umin)

    def constraints(self, y: np.ndarray) -> np.ndarray:
        key = np.asarray(y, dtype=float).tobytes()
        if key in self._cache:
            return self._cache[key]
        self.evaluations += 1
        pr = self.problem
        if pr.mode == "average":
            c = evaluate_points(pr, self.acts(y)).alpha - 1.0
        else:
            cap = evaluate(pr.robot, pr.q, self.acts(y), velocity=False, points=pr.points)
            scale = np.concatenate([self.umin, self.umin])[None, :]
            rows = []
            for p in pr.points:
                lin, quad, t = point_terms(cap, p)
                rows.append(((t - _phi(lin, quad)) / scale).ravel())
            c = np.concatenate(rows)
        if len(self._cache) > 256:
            self._cache.clear()
        self._cache[key] = c
        return c


def fd_jacobian(fun, y: np.ndarray, rel_step: float = 1e-6, lower=None, upper=None) -> np.ndarray:
    """Central finite differences of fun at y (one-sided at a bound), (m, len(y))."""
    y = np.asarray(y, dtype=float)
    cols = []
    for i in range(len(y)):
        h = rel_step * max(1.0, abs(y[i]))
        lo = y[i] - h if lower is None else max(y[i] - h, lower[i])
        hi = y[i] + h if upper is None else min(y[i] + h, upper[i])
        yl, yh = y.copy(), y.copy()
        yl[i], yh[i] = lo, hi
        cols.append((fun(yh) - fun(yl)) / (hi - lo))
    return np.stack(cols, axis=1)


def kkt_check(grad_f: np.ndarray, jac_c: np.ndarray, c: np.ndarray, y: np.ndarray, lb: np.ndarray, ub: np.ndarray,
              act_tol: float = 1e-6) -> dict:
    """KKT stationarity by non-negative least squares on the active set:
    ∇f = Σ_a λ_a ∇c_a + Σ μ_lb e_i − Σ μ_ub e_i, λ, μ ≥ 0 (minimise f s.t. c ≥ 0, lb ≤ y ≤ ub)."""
    from scipy.optimize import nnls

    act = np.nonzero(c <= act_tol)[0]
    alb = np.nonzero(y <= lb + act_tol * np.maximum(1, np.abs(lb)))[0]
    aub = np.nonzero(y >= ub - act_tol * np.maximum(1, np.abs(ub)))[0]
    n = len(y)
    cols = [jac_c[a] for a in act] + [np.eye(n)[i] for i in alb] + [-np.eye(n)[i] for i in aub]
    if cols:
        M = np.stack(cols, axis=1)
        lam, res = nnls(M, grad_f)
    else:
        lam, res = np.zeros(0), float(np.linalg.norm(grad_f))
    return {"active_constraints": act, "active_lower": alb, "active_upper": aub,
            "multipliers": lam, "residual": float(res), "relative_residual": float(res / max(np.linalg.norm(grad_f), 1e-300))}


def optimize(problem: Problem, catalog: Catalog, start: SelectionResult | None = None, *,
             maxiter: int = 200, ftol: float = 1e-10, rel_step: float = 1e-6) -> SelectionResult:
    """Seed 001 §3.2: continuous Υ_bound, properties interpolated in a monotone catalogue."""
    from scipy.optimize import minimize

    catalog.check_monotonic()
    n = problem.robot.n
    if start is None:
        start = heuristic(problem, catalog)
    before = start.alpha_before
    P = catalog.peak_torque
    umin = np.clip(start.start.peak_torque, P[0], P[-1])
    umax = np.full(n, P[-1])
    if start.status == "infeasible" and not start.history:  # gravity beyond the catalogue
        return replace(start, method="optimize")
    obj = _Objective(problem, catalog, umin)
    lb, ub = np.ones(n), umax / umin
    y0 = np.clip(start.peak_torque, umin, umax) / umin
    jac = lambda y: fd_jacobian(obj.constraints, y, rel_step, lb, ub)  # noqa: E731
    hist = []

    def cb(yk, *_):
        c = obj.constraints(yk)
        hist.append({"iteration": len(hist), "peak_torque": yk * umin, "cost": float(yk.sum()),
                     "min_constraint": float(c.min())})

    res = minimize(lambda y: float(np.sum(y)), y0, jac=lambda y: np.ones_like(y), method="SLSQP",
                   bounds=list(zip(lb, ub)), constraints=[{"type": "ineq", "fun": obj.constraints, "jac": jac}],
                   callback=cb, options={"maxiter": maxiter, "ftol": ftol})
    y = np.clip(res.x, lb, ub)
    acts = interpolated_set(catalog, y * umin)
    ev = evaluate_points(problem, acts)
    c = obj.constraints(y)
    kkt = kkt_check(np.ones(n), jac(y), c, y, lb, ub, act_tol=1e-6)
    feasible = bool(np.all(ev.alpha >= 1.0 - ALPHA_TOL))
    if res.success and feasible:
        status, msg = "ok", f"SLSQP converged (local optimum) in {res.nit} iterations: {res.message}"
    elif not feasible:
        worst = int(np.argmin(ev.alpha))
        status = "infeasible"
        msg = (f"optimiser ended infeasible ({res.message}): point {problem.points[worst].name} alpha "
               f"{ev.alpha[worst]:.4g} < 1, limited by actuator {ev.limiting[worst] + 1}"
               + (" at the catalogue maximum" if ev.limiting[worst] >= 0 and y[ev.limiting[worst]] >= ub[0] - 1e-9 else ""))
    else:
        status, msg = "not_converged", f"SLSQP did not converge: {res.message} (result feasible)"
    info = {"solver": "SLSQP", "success": bool(res.success), "solver_status": int(res.status),
            "solver_message": str(res.message), "nit": int(res.nit), "constraint_evaluations": obj.evaluations,
            "peak_torque_min": umin, "peak_torque_max": umax, "start_peak_torque": y0 * umin,
            "cost_start": float(np.sum(y0)), "heuristic_cost": float(np.sum(start.peak_torque / umin)),
            "gradients": "cost exact; constraints central finite differences (rel. step %g)" % rel_step,
            "constraint_form": "rows (smooth)" if problem.mode != "average" else "average alpha per point (eq. 18)",
            "kkt": kkt, "catalog": catalog.path, "local_optimum_only": True}
    sl = getattr(res, "multipliers", None)
    if sl is not None:
        info["slsqp_multipliers"] = np.asarray(sl, dtype=float)
    return SelectionResult("optimize", problem.mode, status, msg, acts, start.start, before, ev.alpha, problem.points,
                           hist, float(np.sum(y)), info)
