"""Actuator optimisation (seed 001 §3.2, eq. 10–14): continuous peak torques, catalogue
properties interpolated linearly, SLSQP from the heuristic's result; a local optimum."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import Any

import numpy as np
import numpy.typing as npt

from pipeline.dce import dynamics as dyn
from pipeline.dce.capability import PointCapability, point_capability
from pipeline.dce.dynamics import Dynamics
from pipeline.dce.points import peak_on_unit_interval as _phi
from pipeline.model.actuators import Actuator, ActuatorSet, Catalog
from pipeline.model.levels import PerformancePoint
from pipeline.selection.gradients import ScaleGradient, fd_terms, point_terms, row_slopes, segment_slopes, term_slopes
from pipeline.selection.heuristic import heuristic
from pipeline.selection.problem import ALPHA_TOL, PointEval, Problem, evaluate_points
from pipeline.selection.result import SelectionResult

#: Workspace grids up to this many configurations are evaluated in this process by the optimiser
#: (values and gradients), with a block runner (Dask) too: SLSQP evaluates the constraints several hundred
#: times, one after the other, and a round trip to the workers costs more than evaluating such a
#: grid here (480 PUMA configurations, 3 points: ~19 ms in-process, ~45 ms on 2 local workers).
#: The modes single and all evaluate in-process at any size.
IN_PROCESS_CONFIGS = 4096


def interpolated_set(catalog: Catalog, peak: np.ndarray, name: str = "optimized") -> ActuatorSet:
    """Actuators with the given peak torques [N·m] and max speed, rotor inertia and mass linearly
    interpolated in the catalogue (seed 001 §3.2); peak must lie in the catalogue's range."""
    e = catalog.entries
    P = catalog.peak_torque
    cols = {f: np.array([getattr(a, f) for a in e]) for f in ("max_speed", "rotor_inertia", "mass")}
    acts = []
    for p in np.asarray(peak, dtype=float):
        vals = {f: float(np.interp(p, P, c)) for f, c in cols.items()}
        acts.append(
            Actuator(
                f"interp-{p:.4g}",
                float(p),
                max_speed=vals["max_speed"],
                rotor_inertia=vals["rotor_inertia"],
                mass=vals["mass"],
            )
        )
    return ActuatorSet(name, tuple(acts))


class _Objective:
    """Constraint values of the optimisation in y = Υ/Υ_min, cached by y, and their Jacobian.

    Constraint rows (modes ``single`` and ``all``): for each point p, configuration i and DCE row j
    (j < n upper, n + j lower bound of actuator j mod n), c = (𝕋 − φ(lin, quad)) / Υ_min,j with
    lin = 𝔸·(‖v̇‖, ‖ω̇‖) + 𝔽·(‖𝓕‖, ‖𝓜‖) + S_v ‖v‖ + S_w ‖ω‖, quad = ℂ(‖v‖, ‖ω‖) and
    φ = max over α ∈ [0, 1] of quad α² + lin α (eq. 11). Mode ``average`` (eq. 18): one constraint
    per point, c_p = Σ_j w_j min(α_pj, ALPHA_CAP) / Σ_j w_j − 1, α_pj the point scale at
    configuration j (:func:`pipeline.dce.points.point_scale`).

    :meth:`jacobian` (m, n) is **analytic** where it can be (:meth:`analytic`): a catalogue whose
    mass does not vary with Υ on the segments in use (the shipped seed catalogues have no mass
    column) and an arm with as many task rows as joints. Then the dynamics (links, gravity, Γ, J,
    J̇) do not depend on y; only the rotor inertia I_k enters, through A = A_links + Gᵀ diag(I) G,
    with the speed–torque slope S_k and Υ_k itself, and each DCE row ℓ depends on
    y_k (k = ℓ mod n) only. The term slopes ∂t_ℓ/∂Υ_k = 1, ∂lin_ℓ/∂Υ_k, ∂quad_ℓ/∂Υ_k (𝔸 through
    ∂E/∂I_k = e_k (G J⁻¹)_k,·, S through S_k/Υ_k and dω_k/dΥ_k, ℂ through the extreme eigenvalues
    of H_k) are :func:`pipeline.selection.gradients.term_slopes`; the derivation is in that
    module's docstring. From them, with Υ_k = y_k Υ_min,k:

    - modes ``single`` and ``all``: one nonzero per row,

          ∂c_ℓ/∂y_k = 1 − α* ∂lin_ℓ/∂Υ_k − α*² ∂quad_ℓ/∂Υ_k   (the row scale 1/Υ_min,k cancels
                                                          Υ_min,k = ∂Υ_k/∂y_k),

      with α* the maximiser of φ (∂φ/∂lin = α*, ∂φ/∂quad = α*²; :func:`gradients.row_slopes`);
    - mode ``average``: by the implicit function theorem at the limiting row ℓ* of each
      configuration (:func:`gradients.scale_slopes`),

          ∂α_pj/∂Υ_k = (∂t/∂Υ_k − s ∂lin/∂Υ_k − s² ∂quad/∂Υ_k) / (2 quad s + lin)   (row ℓ*, s = α_pj),
          ∂c_p/∂y_k = Υ_min,k Σ_j w_j [α_pj < ALPHA_CAP] [ℓ*_pj mod n = k] ∂α_pj/∂Υ_k / Σ_j w_j,

      0 for a configuration where α_pj ≥ ALPHA_CAP or inf (no row binds), where it is singular
      or gravity-infeasible (α = 0), and at a tangent root (2 quad s + lin ≈ 0). c_p is piecewise
      smooth (the cap; the limiting row switches between actuators): this is the derivative of
      the piece at y. The per-configuration ∂α_pj/∂Υ are computed with the values, in the same
      tasks when the problem has a block runner (:func:`evaluate_points` with a
      :class:`gradients.ScaleGradient`), so the Jacobian is the same with or without one;
    - terms of **mixed-velocity** points (‖v‖ and ‖ω‖ both nonzero, the golden-section dual bound
      of :func:`velocity.coriolis_bound`, whose minimiser can sit at a kink) and of points
      **carrying a payload** (:func:`gradients.fd_terms`): central finite differences, all y_k
      stepped at once (valid because each row depends on one y_k; one-sided at a bound), 2
      evaluations of those points: of their rows in modes single/all, of their (t, lin, quad) in
      mode average (then the formula above);
    - **fallback** to :func:`fd_jacobian` of all constraints (2n evaluations): catalogues whose
      mass varies with Υ at y (motor masses change link inertias and gravity; not implemented),
      and arms with fewer task rows than joints (pipeline.dce.facets: a facet row depends on
      every saturated actuator through h(ν) = Σ_j |ν·k_j| Υ_b,j, so the one-actuator-per-row
      structure above does not hold). Their rows are scaled by h(ν) instead of Υ_min,j: every
      term of a facet row is linear in ν, so c = (𝕋 − φ)/h does not depend on the normal's scale
      (which jumps when the limiting actuator changes), and is smooth in y.

    A repeated extreme eigenvalue of H_k has only one-sided derivatives (the eigenvector is then
    LAPACK's choice); catalogue nodes use the segment above (:func:`segment_slopes`).

    Workspace grids of up to :data:`IN_PROCESS_CONFIGS` configurations are evaluated in this
    process even when the problem has a block runner, with the rotor-free dynamics computed once
    per motor-mass vector (:meth:`links`); the values are the same numbers either way.
    """

    def __init__(self, problem: Problem, catalog: Catalog, ymin: np.ndarray) -> None:
        if problem.runner is not None and len(problem.q) <= IN_PROCESS_CONFIGS:
            problem = replace(problem, runner=None)  # a Dask round trip costs more than the grid
        self.problem, self.catalog, self.umin = problem, catalog, ymin
        self._cache: dict = {}
        self._caps: dict = {}
        self._links: dict[bytes, Dynamics] = {}
        self.evaluations = 0  # constraint values at a new y (and the steps of finite differences)
        self.jacobians = 0  # analytic Jacobians (mode average: one more pass over the grid each)

    def acts(self, y: npt.ArrayLike) -> ActuatorSet:
        return interpolated_set(self.catalog, np.asarray(y) * self.umin)

    def links(self, acts: ActuatorSet) -> Dynamics | None:
        """The rotor-free dynamics of the grid for the motor masses of ``acts``, computed once per
        mass vector (links, gravity, J, Γ, ∂J/∂q depend on nothing else the optimiser varies;
        :func:`pipeline.dce.dynamics.compute`); None for grids evaluated on a block runner."""
        pr = self.problem
        if pr.runner is not None or len(pr.q) > IN_PROCESS_CONFIGS:
            return None
        key = acts.mass.tobytes()
        if key not in self._links:
            if len(self._links) >= 2:  # (N, n, n, n) arrays: keep few
                self._links.clear()
            velocity = any(p.vel_lin or p.vel_ang for p in pr.points)
            self._links[key] = dyn.compute(pr.robot, pr.q, acts, velocity=velocity, rotors=False)
        return self._links[key]

    def _capability(self, y: np.ndarray, points: Sequence[PerformancePoint] | None = None) -> PointCapability:
        pr = self.problem
        acts = self.acts(y)
        return point_capability(
            pr.robot,
            pr.q,
            acts,
            points=pr.points if points is None else points,
            payload_geometry=pr.payload_geometry,
            links=self.links(acts),
        )

    def _rows(self, cap: PointCapability, points: Sequence[PerformancePoint]) -> np.ndarray:
        if cap.robot.redundant:  # h(ν) of each facet row (class docstring)
            F = cap.dce.T.shape[1] // 2
            h = 0.5 * (cap.dce.T[:, :F] + cap.dce.T[:, F:])
            scale = np.concatenate([h, h], axis=1)
        else:
            scale = np.concatenate([self.umin, self.umin])[None, :]
        rows = []
        for p in points:
            lin, quad, t = point_terms(cap, p)
            rows.append(((t - _phi(lin, quad)) / scale).ravel())
        return np.concatenate(rows)

    def _store(self, key: bytes, c: np.ndarray) -> np.ndarray:
        if len(self._cache) > 256:
            self._cache.clear()
        self._cache[key] = c
        return c

    def constraints(self, y: np.ndarray) -> np.ndarray:
        key = np.asarray(y, dtype=float).tobytes()
        if key in self._cache:
            return self._cache[key]
        self.evaluations += 1
        pr = self.problem
        if pr.mode == "average":
            acts = self.acts(y)
            c = evaluate_points(pr, acts, links=self.links(acts)).alpha - 1.0
        else:
            cap = self._capability(y)
            c = self._rows(cap, pr.points)
            if len(self._caps) >= 2:  # Capability holds H (N, n, n, n): keep few
                self._caps.clear()
            self._caps[key] = cap
        return self._store(key, c)

    def analytic(self, y: np.ndarray) -> bool:
        """Whether :meth:`jacobian` is (at least partly) analytic at y: every mode, unless the arm
        is redundant or the catalogue's mass varies with Υ at y (class docstring)."""
        if self.problem.robot.redundant:
            return False
        return not np.any(segment_slopes(self.catalog, np.asarray(y, dtype=float) * self.umin)["mass"] != 0)

    def _mixed(self, p: PerformancePoint) -> bool:
        """Points whose terms are differenced numerically (:func:`gradients.fd_terms`):
        mixed-velocity points, and points carrying a payload (each row still depends on one y_k:
        the payload adds to A and g, not to the rotors)."""
        return fd_terms(self.problem.robot, p)

    def _steps(
        self, y: np.ndarray, rel_step: float, lower: np.ndarray | None, upper: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray]:
        """y stepped down and up in every coordinate at once (central; one-sided at a bound)."""
        h = rel_step * np.maximum(1.0, np.abs(y))
        lo = y - h if lower is None else np.maximum(y - h, lower)
        hi = y + h if upper is None else np.minimum(y + h, upper)
        return lo, hi

    def jacobian(
        self, y: np.ndarray, rel_step: float = 1e-6, lower: np.ndarray | None = None, upper: np.ndarray | None = None
    ) -> np.ndarray:
        """∂constraints/∂y, (m, n) [1]: analytic, FD of the terms of mixed-velocity and payload
        points, or :func:`fd_jacobian` as the fallback (class docstring)."""
        y = np.asarray(y, dtype=float)
        if not self.analytic(y):
            return fd_jacobian(self.constraints, y, rel_step, lower, upper)
        pr = self.problem
        self.jacobians += 1
        if pr.mode == "average":
            return self._average_jacobian(y, rel_step, lower, upper)
        key = y.tobytes()
        if key not in self._caps:
            self._cache.pop(key, None)
            self.constraints(y)
        cap = self._caps[key]
        n = pr.robot.n
        mixed = [p for p in pr.points if self._mixed(p)]
        fd_rows = self._mixed_rows_fd(y, mixed, rel_step, lower, upper) if mixed else []
        diag = [fd_rows.pop(0) if self._mixed(p) else self._point_diag(cap, y, p) for p in pr.points]
        d = np.concatenate([v.ravel() for v in diag])  # value of the one nonzero of each row
        jac = np.zeros((len(d), n))
        jac[np.arange(len(d)), np.arange(len(d)) % n] = d  # row (p, i, j) depends on y_(j mod n)
        return jac

    def _average_jacobian(
        self, y: np.ndarray, rel_step: float, lower: np.ndarray | None, upper: np.ndarray | None
    ) -> np.ndarray:
        """(k, n): ∂c_p/∂y_k of mode average (class docstring). One evaluation of the points with
        their scale slopes (its values are kept as the constraints at y), plus 2 of the points
        whose terms are differenced, in the same tasks."""
        pr = self.problem
        slope = segment_slopes(self.catalog, y * self.umin)
        below = above = None
        if any(self._mixed(p) for p in pr.points):
            lo, hi = self._steps(y, rel_step, lower, upper)
            below, above = self.acts(lo), self.acts(hi)
            self.evaluations += 2
        grad = ScaleGradient(slope["rotor_inertia"], slope["max_speed"], below, above)
        acts = self.acts(y)
        ev = evaluate_points(pr, acts, grad, self.links(acts))
        key = y.tobytes()
        if key not in self._cache:
            self.evaluations += 1
            self._store(key, ev.alpha - 1.0)
        assert ev.dalpha is not None  # mode average with a gradient
        return ev.dalpha * self.umin[None, :]

    def _point_diag(self, cap: PointCapability, y: np.ndarray, p: PerformancePoint) -> np.ndarray:
        """(N, 2n): ∂c_row/∂y_(row mod n) for one point (analytic, :func:`gradients.row_slopes`)."""
        slope = segment_slopes(self.catalog, y * self.umin)
        lin, quad, _ = point_terms(cap, p)
        dlin, dquad = term_slopes(cap, p, slope["rotor_inertia"], slope["max_speed"])
        return row_slopes(lin, quad, 1.0, dlin, dquad)

    def _mixed_rows_fd(
        self,
        y: np.ndarray,
        points: Sequence[PerformancePoint],
        rel_step: float,
        lower: np.ndarray | None,
        upper: np.ndarray | None,
    ) -> list:
        """Central differences of the mixed-velocity points' rows, all y_k stepped at once."""
        lo, hi = self._steps(y, rel_step, lower, upper)
        N, n2 = self.problem.q.shape[0], 2 * self.problem.robot.n
        ch = self._rows(self._capability(hi, points), points).reshape(len(points), N, n2)
        cl = self._rows(self._capability(lo, points), points).reshape(len(points), N, n2)
        self.evaluations += 2
        step = np.concatenate([hi - lo, hi - lo])[None, :]
        return [np.divide(ch[i] - cl[i], step, out=np.zeros_like(ch[i]), where=step > 0) for i in range(len(points))]


def _gradient_note(obj: _Objective, problem: Problem, y: np.ndarray, rel_step: float) -> str:
    """What the constraint Jacobian of this run was (see :class:`_Objective`)."""
    if problem.robot.redundant:
        return (
            f"cost exact; constraints central finite differences (rel. step {rel_step:g}; facet rows of a redundant "
            "arm)"
        )
    if not obj.analytic(y):
        return (
            f"cost exact; constraints central finite differences (rel. step {rel_step:g}; motor mass varies with "
            "torque)"
        )
    how = "analytic"
    if problem.mode == "average":
        how = "analytic (mode average: implicit-function derivative of each configuration's alpha)"
    mixed = [p.name for p in problem.points if obj._mixed(p)]
    if mixed:
        what = "rows" if problem.mode != "average" else "terms"
        return (
            f"cost exact; constraints {how}, except {what} of mixed-velocity or payload point(s) {', '.join(mixed)}: "
            f"central finite differences (rel. step {rel_step:g})"
        )
    return f"cost exact; constraints {how}"


def fd_jacobian(
    fun: Callable[[np.ndarray], np.ndarray],
    y: np.ndarray,
    rel_step: float = 1e-6,
    lower: np.ndarray | None = None,
    upper: np.ndarray | None = None,
) -> np.ndarray:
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


def kkt_check(
    grad_f: np.ndarray,
    jac_c: np.ndarray,
    c: np.ndarray,
    y: np.ndarray,
    lb: np.ndarray,
    ub: np.ndarray,
    act_tol: float = 1e-6,
) -> dict:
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
    return {
        "active_constraints": act,
        "active_lower": alb,
        "active_upper": aub,
        "multipliers": lam,
        "residual": float(res),
        "relative_residual": float(res / max(np.linalg.norm(grad_f), 1e-300)),
    }


def optimize(
    problem: Problem,
    catalog: Catalog,
    start: SelectionResult | None = None,
    *,
    maxiter: int = 200,
    ftol: float = 1e-10,
    rel_step: float = 1e-6,
) -> SelectionResult:
    """Seed 001 §3.2: continuous Υ_bound, properties interpolated in a monotone catalogue."""
    catalog.check_monotonic()
    n = problem.robot.n
    if start is None:
        start = heuristic(problem, catalog)
    P = catalog.peak_torque
    umin = np.clip(start.start.peak_torque, P[0], P[-1])
    umax = np.full(n, P[-1])
    if start.status == "infeasible" and not start.history:  # gravity beyond the catalogue
        return replace(start, method="optimize")
    obj = _Objective(problem, catalog, umin)
    lb, ub = np.ones(n), umax / umin
    y0 = np.clip(start.peak_torque, umin, umax) / umin
    jac = lambda y: obj.jacobian(y, rel_step, lb, ub)  # noqa: E731
    res, hist = _slsqp(obj, y0, lb=lb, ub=ub, jac=jac, umin=umin, maxiter=maxiter, ftol=ftol)
    y = np.clip(res.x, lb, ub)
    acts = interpolated_set(catalog, y * umin)
    ev = evaluate_points(problem, acts)
    kkt = kkt_check(np.ones(n), jac(y), obj.constraints(y), y, lb, ub, act_tol=1e-6)
    status, msg = _verdict(res, ev, problem=problem, y=y, ub=ub)
    info = {
        "solver": "SLSQP",
        "success": bool(res.success),
        "solver_status": int(res.status),
        "solver_message": str(res.message),
        "nit": int(res.nit),
        "constraint_evaluations": obj.evaluations,
        "analytic_jacobians": obj.jacobians,
        "peak_torque_min": umin,
        "peak_torque_max": umax,
        "start_peak_torque": y0 * umin,
        "cost_start": float(np.sum(y0)),
        "heuristic_cost": float(np.sum(start.peak_torque / umin)),
        "gradients": _gradient_note(obj, problem, y, rel_step),
        "constraint_form": "rows (smooth)" if problem.mode != "average" else "average alpha per point (eq. 18)",
        "kkt": kkt,
        "catalog": catalog.path,
        "local_optimum_only": True,
    }
    sl = getattr(res, "multipliers", None)
    if sl is not None:
        info["slsqp_multipliers"] = np.asarray(sl, dtype=float)
    return SelectionResult(
        "optimize",
        problem.mode,
        status,
        msg,
        acts,
        start.start,
        start.alpha_before,
        ev.alpha,
        problem.points,
        hist,
        float(np.sum(y)),
        info,
    )


def _slsqp(
    obj: _Objective,
    y0: np.ndarray,
    *,
    lb: np.ndarray,
    ub: np.ndarray,
    jac: Callable[[np.ndarray], np.ndarray],
    umin: np.ndarray,
    maxiter: int,
    ftol: float,
) -> tuple[Any, list[dict[str, object]]]:
    """SLSQP of the cost Σ y (y = Υ_bound / umin, dimensionless) from ``y0`` within [lb, ub] under
    the constraints of ``obj``; returns scipy's result and one record per iteration (peak torque N·m)."""
    from scipy.optimize import minimize

    hist: list[dict[str, object]] = []

    def cb(yk: np.ndarray, *_: object) -> None:
        c = obj.constraints(yk)
        hist.append(
            {
                "iteration": len(hist),
                "peak_torque": yk * umin,
                "cost": float(yk.sum()),
                "min_constraint": float(c.min()),
            }
        )

    res = minimize(
        lambda y: float(np.sum(y)),
        y0,
        jac=lambda y: np.ones_like(y),
        method="SLSQP",
        bounds=list(zip(lb, ub)),
        constraints=[{"type": "ineq", "fun": obj.constraints, "jac": jac}],
        callback=cb,
        options={"maxiter": maxiter, "ftol": ftol},
    )
    return res, hist


def _verdict(res: Any, ev: PointEval, *, problem: Problem, y: np.ndarray, ub: np.ndarray) -> tuple[str, str]:
    """(status, message) of the optimiser's end ``res`` with the points evaluated at its result."""
    feasible = bool(np.all(ev.alpha >= 1.0 - ALPHA_TOL))
    if res.success and feasible:
        return "ok", f"SLSQP converged (local optimum) in {res.nit} iterations: {res.message}"
    if not feasible:
        worst = int(np.argmin(ev.alpha))
        msg = (
            f"optimiser ended infeasible ({res.message}): point {problem.points[worst].name} alpha "
            f"{ev.alpha[worst]:.4g} < 1, limited by actuator {ev.limiting[worst] + 1}"
            + (" at the catalogue maximum" if ev.limiting[worst] >= 0 and y[ev.limiting[worst]] >= ub[0] - 1e-9 else "")
        )
        return "infeasible", msg
    return "not_converged", f"SLSQP did not converge: {res.message} (result feasible)"
