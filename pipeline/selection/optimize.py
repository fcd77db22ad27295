"""Actuator optimisation (seed 001 §3.2, eq. 10–14): continuous peak torques, catalogue
properties interpolated linearly, SLSQP from the heuristic's result; a local optimum."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from pipeline.dce import payload as pl
from pipeline.dce.capability import evaluate
from pipeline.dce.points import peak_on_unit_interval as _phi
from pipeline.dce.points import point_terms as _point_terms
from pipeline.dce.velocity import rotor_speed_map
from pipeline.model.actuators import Actuator, ActuatorSet, Catalog
from pipeline.model.levels import PerformancePoint
from pipeline.selection.heuristic import heuristic
from pipeline.selection.problem import ALPHA_TOL, Problem, evaluate_points
from pipeline.selection.result import SelectionResult


def interpolated_set(catalog: Catalog, peak: np.ndarray, name: str = "optimized") -> ActuatorSet:
    """Actuators with the given peak torques [N·m] and max speed, rotor inertia and mass linearly
    interpolated in the catalogue (seed 001 §3.2); peak must lie in the catalogue's range."""
    e = catalog.entries
    P = catalog.peak_torque
    cols = {f: np.array([getattr(a, f) for a in e]) for f in ("max_speed", "rotor_inertia", "mass")}
    acts = []
    for p in np.asarray(peak, dtype=float):
        vals = {f: float(np.interp(p, P, c)) for f, c in cols.items()}
        acts.append(Actuator(f"interp-{p:.4g}", float(p), **vals))
    return ActuatorSet(name, tuple(acts))


def point_terms(cap, p: PerformancePoint):
    """lin, quad, t (N, 2n) of eq. 11 for one point (:func:`pipeline.dce.points.point_terms`)."""
    d = cap.dce
    if p.payload:  # the point carries a payload: A, g, H at that mass (pipeline.dce.payload)
        return pl.point_terms(d, cap.S_v, cap.S_w, cap.H, cap.payload_parts, p, p.payload)
    lin, quad = _point_terms(d.A, d.F, cap.S_v, cap.S_w, cap.H, d.n_linear, p.values)
    return lin[:, 0], quad[:, 0], d.T


def segment_slopes(catalog: Catalog, peak: np.ndarray) -> dict[str, np.ndarray]:
    """d(max_speed, rotor_inertia, mass)/dΥ of :func:`interpolated_set` at peak torques ``peak`` (n,).

    The interpolation is piecewise linear; at a catalogue node the slope of the segment *above*
    the node is used (at the last node, the segment below). That is the one-sided derivative in the
    only feasible direction at the lower bound y = 1 (Υ_min is a catalogue node) and the one the
    former one-sided finite differences saw there; at an interior node it is one element of the
    (two-valued) directional derivative, chosen the same way at every call."""
    e = catalog.entries
    P = catalog.peak_torque
    peak = np.asarray(peak, dtype=float)
    if len(P) < 2:
        return {f: np.zeros_like(peak) for f in ("max_speed", "rotor_inertia", "mass")}
    i = np.clip(np.searchsorted(P, peak, side="right") - 1, 0, len(P) - 2)
    out = {}
    for f in ("max_speed", "rotor_inertia", "mass"):
        c = np.array([getattr(a, f) for a in e])
        out[f] = (c[i + 1] - c[i]) / (P[i + 1] - P[i])
    return out


def _alpha_star(lin: np.ndarray, quad: np.ndarray) -> np.ndarray:
    """The maximiser α of :func:`_phi`, branch by branch as _phi takes them: ∂φ/∂lin = α, ∂φ/∂quad = α²."""
    with np.errstate(divide="ignore", invalid="ignore"):
        vertex = np.where(quad < 0, lin / (-2.0 * quad), np.inf)
    return np.where(vertex >= 1.0, 1.0, np.where(lin > 0, vertex, 0.0))


def _sym_eigvecs(S: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit eigenvectors of λ_min and λ_max of symmetric S (..., k, k): two (..., k) arrays."""
    _, V = np.linalg.eigh(S)
    return V[..., 0], V[..., -1]


class _Objective:
    """Constraint values of the optimisation in y = Υ/Υ_min, cached by y, and their Jacobian.

    Constraint rows (modes ``single`` and ``all``): for each point p, configuration i and DCE row j
    (j < n upper, n + j lower bound of actuator j mod n), c = (𝕋 − φ(lin, quad)) / Υ_min,j with
    lin = 𝔸·(‖v̇‖, ‖ω̇‖) + 𝔽·(‖𝓕‖, ‖𝓜‖) + S_v ‖v‖ + S_w ‖ω‖, quad = ℂ(‖v‖, ‖ω‖) and
    φ = max over α ∈ [0, 1] of quad α² + lin α (eq. 11). Mode ``average``: α per point − 1.

    :meth:`jacobian` is **analytic** where it can be:

    - modes ``single`` and ``all``, points with at most one nonzero speed, and a catalogue whose
      mass does not vary with Υ on the segments in use (the shipped seed catalogues have no mass
      column). Then the dynamics (links, gravity, Γ, J, J̇) do not depend on y; only the rotor
      inertia I_k enters, through A = A_links + Gᵀ diag(I) G, and each row j depends on y_(j mod n)
      only (∂E/∂I_k = e_k (G J⁻¹)_k,·, ∂H_j/∂I_k = −δ_jk sym(J⁻ᵀ Σ_a (G J⁻¹)_ka D_sym[a] J⁻¹)), so
      the Jacobian has one nonzero per row:

          ∂c_j/∂y_k = 1 − α ∂lin_j/∂Υ_k − α² ∂quad_j/∂Υ_k    (k = j mod n; Υ_k = y_k Υ_min,k
                                                         cancels the row scale 1/Υ_min,k),

      with α the maximiser of φ (∂φ/∂lin = α, ∂φ/∂quad = α²), ∂‖E_k,v‖/∂I_k = E_k,v·(GJ⁻¹)_k,v/‖E_k,v‖
      (0 where E_k,v = 0, e.g. singular J), ∂S_k/∂Υ_k = S_k/Υ_k − S_k/ω_k · dω_k/dΥ_k and
      ∂λ_max(H_k,v)/∂I_k = xᵀ (∂H_k,v/∂I_k) x for its unit eigenvector x (λ_min likewise). A
      repeated extreme eigenvalue has no derivative (only one-sided ones); x is then LAPACK's
      choice from the eigenspace, one element of the subdifferential. dI/dΥ, dω/dΥ: see
      :func:`segment_slopes` (segment above a node);
    - rows of **mixed-velocity** points (‖v‖ and ‖ω‖ both nonzero, the golden-section dual bound of
      :func:`velocity.coriolis_bound`, whose minimiser can sit at a kink): central finite
      differences of those rows only, all y_k stepped at once (valid because each row depends on
      one y_k, see above; one-sided at a bound), 2 evaluations of the mixed points;
    - **fallback** to :func:`fd_jacobian` of all constraints (2n evaluations): mode ``average``
      (piecewise smooth: α_ij capped at ALPHA_CAP, mins over rows), catalogues whose mass
      varies with Υ at y (motor masses change link inertias and gravity; not implemented), and
      arms with fewer task rows than joints (pipeline.dce.facets: a facet row depends on every
      saturated actuator through h(ν) = Σ_j |ν·k_j| Υ_b,j, so the one-nonzero structure above
      does not hold). Their rows are scaled by h(ν) instead of Υ_min,j: every term of a facet
      row is linear in ν, so c = (𝕋 − φ)/h does not depend on the normal's scale (which jumps
      when the limiting actuator changes), and is smooth in y.
    """

    def __init__(self, problem: Problem, catalog: Catalog, ymin: np.ndarray):
        self.problem, self.catalog, self.umin = problem, catalog, ymin
        self._cache: dict = {}
        self._caps: dict = {}
        self.evaluations = 0

    def acts(self, y):
        return interpolated_set(self.catalog, np.asarray(y) * self.umin)

    def _capability(self, y: np.ndarray, points=None):
        pr = self.problem
        return evaluate(
            pr.robot,
            pr.q,
            self.acts(y),
            velocity=False,
            points=pr.points if points is None else points,
            payload_geometry=pr.payload_geometry,
        )

    def _rows(self, cap, points) -> np.ndarray:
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

    def constraints(self, y: np.ndarray) -> np.ndarray:
        key = np.asarray(y, dtype=float).tobytes()
        if key in self._cache:
            return self._cache[key]
        self.evaluations += 1
        pr = self.problem
        if pr.mode == "average":
            c = evaluate_points(pr, self.acts(y)).alpha - 1.0
        else:
            cap = self._capability(y)
            c = self._rows(cap, pr.points)
            if len(self._caps) >= 2:  # Capability holds H (N, n, n, n): keep few
                self._caps.clear()
            self._caps[key] = cap
        if len(self._cache) > 256:
            self._cache.clear()
        self._cache[key] = c
        return c

    def analytic(self, y: np.ndarray) -> bool:
        """Whether :meth:`jacobian` is (at least partly) analytic at y (see the class docstring)."""
        if self.problem.mode == "average" or self.problem.robot.redundant:
            return False
        return not np.any(segment_slopes(self.catalog, np.asarray(y, dtype=float) * self.umin)["mass"] != 0)

    def _mixed(self, p: PerformancePoint) -> bool:
        """Rows differentiated by central differences: mixed-velocity points, and points carrying
        a payload (each row still depends on one y_k: the payload adds to A and g, not to the rotors)."""
        return bool(p.payload or (p.vel_lin and p.vel_ang and self.problem.robot.n_task > self.problem.robot.n_linear))

    def jacobian(self, y: np.ndarray, rel_step: float = 1e-6, lower=None, upper=None) -> np.ndarray:
        """∂constraints/∂y, (m, n): analytic, FD for mixed-velocity rows, or :func:`fd_jacobian`
        as the fallback (class docstring)."""
        y = np.asarray(y, dtype=float)
        if not self.analytic(y):
            return fd_jacobian(self.constraints, y, rel_step, lower, upper)
        pr = self.problem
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

    def _point_diag(self, cap, y: np.ndarray, p: PerformancePoint) -> np.ndarray:
        """(N, 2n): ∂c_row/∂y_(row mod n) for one point (analytic)."""
        d = cap.dce
        r, n = d.n_linear, d.n
        vd, wd, f, m, v, w = p.values
        peak = y * self.umin
        acts = cap.actuators
        slope = segment_slopes(self.catalog, peak)
        dI, dw = slope["rotor_inertia"], slope["max_speed"]
        lin, quad, _ = point_terms(cap, p)
        alpha = _alpha_star(lin, quad)
        R = rotor_speed_map(d.J_inv, self.problem.robot.transmission)  # (N, n, n)

        def dnorm(cols):  # ∂‖E_k,cols‖/∂I_k, (N, n)
            Ec, Rc = d.E[:, :, cols], R[:, :, cols]
            nrm = np.linalg.norm(Ec, axis=2)
            return np.divide((Ec * Rc).sum(axis=2), nrm, out=np.zeros_like(nrm), where=nrm > 0)

        lin_, ang_ = slice(0, r), slice(r, n)
        dlin = np.zeros((d.E.shape[0], n))
        if vd:
            dlin += vd * dnorm(lin_) * dI
        if wd:
            dlin += wd * dnorm(ang_) * dI
        ups, om = acts.peak_torque, acts.max_speed
        for speed, cols in ((v, lin_), (w, ang_)):
            if speed:
                Rn = np.linalg.norm(R[:, :, cols], axis=2)  # S_k = Υ_k Rn_k / ω_k
                dlin += speed * (Rn / om - ups * Rn / om**2 * dw)
        dlin2 = np.concatenate([dlin, dlin], axis=1)
        dquad2 = np.zeros_like(dlin2)
        if v or w:
            # as coriolis_bound: the linear block when ‖ω‖ = 0 or there are no angular task rows
            speed, cols = (v, lin_) if (not w or n == r) else (w, ang_)
            dj = cap.dynamics.jacobian_derivative
            D_sym = 0.5 * (dj + np.swapaxes(dj, 2, 3))
            Pm = np.einsum("nma,nail->nmil", R, D_sym)  # Σ_a (G J⁻¹)_ma D_sym[a]
            dH = -np.einsum("nia,nmil,nlb->nmab", d.J_inv, Pm, d.J_inv)
            dH = 0.5 * (dH + np.swapaxes(dH, 2, 3))[:, :, cols, cols]  # ∂H_m/∂I_m, the block in use
            x_lo, x_hi = _sym_eigvecs(cap.H[:, :, cols, cols])
            d_hi = np.einsum("nma,nmab,nmb->nm", x_hi, dH, x_hi)
            d_lo = np.einsum("nma,nmab,nmb->nm", x_lo, dH, x_lo)
            dquad2 = speed * speed * np.concatenate([d_hi, -d_lo], axis=1) * np.concatenate([dI, dI])[None, :]
        return 1.0 - alpha * dlin2 - alpha * alpha * dquad2

    def _mixed_rows_fd(self, y, points, rel_step, lower, upper) -> list:
        """Central differences of the mixed-velocity points' rows, all y_k stepped at once."""
        h = rel_step * np.maximum(1.0, np.abs(y))
        lo = y - h if lower is None else np.maximum(y - h, lower)
        hi = y + h if upper is None else np.minimum(y + h, upper)
        N, n2 = self.problem.q.shape[0], 2 * self.problem.robot.n
        ch = self._rows(self._capability(hi, points), points).reshape(len(points), N, n2)
        cl = self._rows(self._capability(lo, points), points).reshape(len(points), N, n2)
        self.evaluations += 2
        step = np.concatenate([hi - lo, hi - lo])[None, :]
        return [np.divide(ch[i] - cl[i], step, out=np.zeros_like(ch[i]), where=step > 0) for i in range(len(points))]


def _gradient_note(obj: _Objective, problem: Problem, y: np.ndarray, rel_step: float) -> str:
    """What the constraint Jacobian of this run was (see :class:`_Objective`)."""
    if problem.mode == "average":
        return f"cost exact; constraints central finite differences (rel. step {rel_step:g}; mode average)"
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
    mixed = [p.name for p in problem.points if obj._mixed(p)]
    if mixed:
        return (
            f"cost exact; constraints analytic, except rows of mixed-velocity or payload point(s) {', '.join(mixed)}: "
            f"central finite differences (rel. step {rel_step:g})"
        )
    return "cost exact; constraints analytic"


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
    jac = lambda y: obj.jacobian(y, rel_step, lb, ub)  # noqa: E731
    hist: list[dict[str, object]] = []

    def cb(yk, *_):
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
        msg = (
            f"optimiser ended infeasible ({res.message}): point {problem.points[worst].name} alpha "
            f"{ev.alpha[worst]:.4g} < 1, limited by actuator {ev.limiting[worst] + 1}"
            + (" at the catalogue maximum" if ev.limiting[worst] >= 0 and y[ev.limiting[worst]] >= ub[0] - 1e-9 else "")
        )
    else:
        status, msg = "not_converged", f"SLSQP did not converge: {res.message} (result feasible)"
    info = {
        "solver": "SLSQP",
        "success": bool(res.success),
        "solver_status": int(res.status),
        "solver_message": str(res.message),
        "nit": int(res.nit),
        "constraint_evaluations": obj.evaluations,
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
        before,
        ev.alpha,
        problem.points,
        hist,
        float(np.sum(y)),
        info,
    )
