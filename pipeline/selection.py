"""Actuator selection from performance points (seed 001 §3): heuristic (§3.1, Fig. 7),
optimisation (§3.2, eq. 10–14) and their workspace forms (§3.4, eq. 18).

A :class:`Problem` is a robot, a batch of configurations q (N, n) [rad], performance points
p_i = (‖v̇‖ m/s², ‖ω̇‖ rad/s², ‖F‖ N, ‖M‖ N·m, ‖v‖ m/s, ‖ω‖ rad/s) and an aggregation ``mode``:

- ``single``  (N = 1): α_i is the point scale of :func:`pipeline.points.point_scale` (eq. 11–12);
- ``average`` eq. (18): ᾱ_i = Σ_j w_j min(α_ij, ALPHA_CAP) / Σ_j w_j (α_ij = inf, "no row ever
  binds", is capped at :data:`ALPHA_CAP` so that one unbounded configuration cannot satisfy a point);
- ``all``     the strict mode: min_j α_ij (the point holds in every configuration).

A point is satisfied when its aggregate α_i ≥ 1. Every evaluation goes through
:func:`pipeline.capability.evaluate` (one batched in-process call per actuator set), so peak torque
(Υ_bound, speed–torque slope), max speed, rotor inertia (A, 𝔸, ℂ) and, when the catalogue has it,
motor mass (link masses, 𝔾, A; :meth:`Robot.model_for`) all enter, as in seed 001 eq. 7–9.

Decisions (documented, see also the report in the module's tests):

- Heuristic start: the actuator mass properties are zero only for the *initial* choice (the
  smallest catalogue peak torque strictly greater than |G⁻ᵀ g|_i, evaluated with zero rotor
  inertia and mass; in workspace modes the max over the configurations). During the iterations
  each chosen actuator's full properties (rotor inertia, max speed, mass) apply.
- Limiting actuator of the least satisfied point: single/all: the limiting row (mod n) at the
  configuration with the smallest α_ij; where that configuration is gravity-infeasible (some
  𝕋 row ≤ 0, possible once motor masses are added) the actuator with the smallest 𝕋 row; average:
  the actuator that limits the largest weighted share of the configurations with α_ij < 1.
- A catalogue that cannot satisfy the points is not an exception: the result has status
  ``infeasible`` and a message naming the point and the actuator that ran out (the CLI writes the
  outputs, prints that message and exits 1, via :class:`SelectionError`). A singular
  configuration (J⁻¹ undefined) cannot be fixed by any actuator and is reported the same way.
- Optimisation: the α_i are eliminated (α_i ≥ 1 ⇔ every row of eq. 11 holds on α ∈ [0, 1]).
  single/all modes use one smooth (C¹) constraint per row, configuration and point,
  (t_k − max_{α∈[0,1]} (quad_k α² + lin_k α)) / Υ_min ≥ 0; average mode one constraint per point,
  ᾱ_i − 1 ≥ 0 (piecewise smooth: a min over rows inside an average). Variables y = Υ/Υ_min, cost
  Σ y (eq. 14), bounds 1 ≤ y ≤ Υ_max/Υ_min (eq. 13). SLSQP with the exact cost gradient and
  central finite-difference constraint gradients (:func:`fd_jacobian`); the optimum is local.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from .actuators import Actuator, ActuatorSet, Catalog
from .capability import POINT_FIELDS, POINT_UNITS, PerformancePoint, evaluate
from .errors import ConfigError, InputError
from .robots.spec import Robot
from .velocity import coriolis_bound

MODES = ("single", "average", "all")
METHODS = ("heuristic", "optimize")
#: Cap of α_ij in the workspace average (eq. 18): "never binds" (inf) counts as this much.
ALPHA_CAP = 10.0
#: Feasibility tolerance on α for the optimiser's result.
ALPHA_TOL = 1e-6

UNITS = {
    "peak_torque": "N*m (motor side)",
    "max_speed": "rad/s (rotor)",
    "rotor_inertia": "kg*m^2",
    "mass": "kg",
    "q": "rad",
    "alpha": "1 (scale of the performance point, eq. 10; satisfied when >= 1)",
    "points": dict(zip(POINT_FIELDS, POINT_UNITS)),
    "cost": "1 (sum of peak_torque / peak_torque_min, eq. 14)",
}


# --------------------------------------------------------------------------- problem & parsing


@dataclass(frozen=True)
class Problem:
    """What must be satisfied: points at configurations q (N, n) [rad], aggregated by ``mode``."""

    robot: Robot
    q: np.ndarray
    points: tuple[PerformancePoint, ...]
    mode: str = "single"
    weights: np.ndarray | None = None  # (N,), average mode; None = 1 each
    client: object | None = field(default=None, compare=False, repr=False)  # dask.distributed.Client
    chunk: int = 256  # configurations per Dask task when ``client`` is set

    def __post_init__(self):
        q = np.atleast_2d(np.asarray(self.q, dtype=float))
        object.__setattr__(self, "q", q)
        if q.shape[1] != self.robot.n:
            raise ConfigError(f"expected {self.robot.n} joint angles per configuration, got {q.shape[1]}", "selection", "q")
        if self.mode not in MODES:
            raise ConfigError(f"unknown mode {self.mode!r}; expected one of {', '.join(MODES)}", "selection", "mode")
        if self.mode == "single" and q.shape[0] != 1:
            raise ConfigError("mode 'single' needs exactly one configuration", "selection", "q")
        if not self.points:
            raise ConfigError("no performance points: give [[points]] in the config or --points", "selection", "points")
        w = np.ones(q.shape[0]) if self.weights is None else np.asarray(self.weights, dtype=float)
        if w.shape != (q.shape[0],) or not np.all(np.isfinite(w)) or np.any(w < 0) or not w.sum() > 0:
            raise ConfigError(f"weights must be {q.shape[0]} finite numbers >= 0 with a positive sum", "selection", "weights")
        object.__setattr__(self, "weights", w)

    @property
    def mixed_points(self) -> list[str]:
        """Points with both ‖v‖ and ‖ω‖ nonzero: ℂ is the conservative mixed bound there."""
        return [p.name for p in self.points if p.mixed_velocity]


def parse_points_text(text: str, source: str = "--points") -> tuple[PerformancePoint, ...]:
    """``"vd,wd,F,M,v,w;..."`` (m/s², rad/s², N, N·m, m/s, rad/s) -> points p1, p2, ...

    Raises :class:`InputError` (one line) on anything but 6 finite numbers >= 0, not all zero."""
    parts = [s for s in text.split(";") if s.strip()]
    if not parts:
        raise InputError("expected at least one point 'vd,wd,F,M,v,w'", source)
    pts = []
    for i, s in enumerate(parts, start=1):
        try:
            vals = [float(x) for x in s.replace(" ", "").split(",")]
        except ValueError:
            raise InputError(f"point {i}: expected 6 comma-separated numbers vd,wd,F,M,v,w, got {s.strip()!r}", source) from None
        if len(vals) != 6:
            raise InputError(f"point {i}: expected 6 numbers vd,wd,F,M,v,w (m/s^2, rad/s^2, N, N*m, m/s, rad/s), got {len(vals)}", source)
        if not all(math.isfinite(v) for v in vals):
            raise InputError(f"point {i}: values must be finite", source)
        if any(v < 0 for v in vals):
            raise InputError(f"point {i}: components are magnitudes and must be >= 0", source)
        if not any(vals):
            raise InputError(f"point {i}: a performance point needs at least one nonzero component", source)
        pts.append(PerformancePoint(*vals, name=f"p{i}"))
    return tuple(pts)


@dataclass(frozen=True)
class SelectionSettings:
    """The validated ``[selection]`` table of a run config."""

    q: np.ndarray | None = None  # (n,) rad
    description: str = ""
    mode: str = "average"
    weights: np.ndarray | None = None


def parse_selection_table(t, n: int, grid_size: int, src: str) -> SelectionSettings:
    """Validate ``[selection]``::

        [selection]
        q = [0, -45, 45, 0, 45, 0]     # the single-configuration case, in `unit`
        unit = "deg"                   # "rad" (default) or "deg"
        description = "why this q"
        mode = "average"               # workspace mode: "average" (eq. 18) or "all"
        weights = [...]                # optional, one per grid configuration (eq. 18), >= 0
    """
    if t is None:
        return SelectionSettings()
    if not isinstance(t, dict):
        raise ConfigError("expected a table [selection]", src, "selection")
    extra = set(t) - {"q", "unit", "description", "mode", "weights"}
    if extra:
        raise ConfigError(f"unknown key(s) {sorted(extra)}; expected q, unit, description, mode, weights", src, "selection")
    unit = t.get("unit", "rad")
    if unit not in ("rad", "deg"):
        raise ConfigError(f"expected 'rad' or 'deg', got {unit!r}", src, "selection.unit")
    q = None
    if "q" in t:
        q = _numbers(t["q"], n, src, "selection.q")
        if unit == "deg":
            q = np.deg2rad(q)
    desc = t.get("description", "")
    if not isinstance(desc, str):
        raise ConfigError("expected a string", src, "selection.description")
    mode = t.get("mode", "average")
    if mode not in ("average", "all"):
        raise ConfigError(f"expected 'average' or 'all', got {mode!r}", src, "selection.mode")
    w = None
    if "weights" in t:
        w = _numbers(t["weights"], grid_size, src, "selection.weights")
        if np.any(w < 0) or not w.sum() > 0:
            raise ConfigError("weights must be >= 0 with a positive sum", src, "selection.weights")
    return SelectionSettings(q, desc, mode, w)


def _numbers(v, n: int, src: str, key: str) -> np.ndarray:
    if not isinstance(v, list) or len(v) != n or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
        raise ConfigError(f"expected a list of {n} numbers", src, key)
    a = np.array(v, dtype=float)
    if not np.all(np.isfinite(a)):
        raise ConfigError("values must be finite", src, key)
    return a


# --------------------------------------------------------------------------- evaluation


@dataclass(frozen=True)
class PointEval:
    """The points evaluated for one actuator set over a problem's configurations."""

    alpha_cfg: np.ndarray  # (k, N) α_ij (inf: no row binds; 0: singular or gravity-infeasible)
    row: np.ndarray  # (k, N) limiting row, -1 where none
    alpha: np.ndarray  # (k,) aggregate (mode)
    limiting: np.ndarray  # (k,) limiting actuator (0-based) of the aggregate, -1 if none can help
    singular: np.ndarray  # (N,) bool
    gravity_ok: np.ndarray  # (N,) bool

    @property
    def satisfied(self) -> np.ndarray:
        return self.alpha >= 1.0


@dataclass(frozen=True)
class PointsBatch:
    """What :func:`_point_eval` needs from :func:`evaluate`, for k points at N configurations."""

    scale: np.ndarray  # (k, N) α_ij
    row: np.ndarray  # (k, N) limiting row
    singular: np.ndarray  # (N,)
    gravity_feasible: np.ndarray  # (N,)
    T: np.ndarray  # (N, 2n) 𝕋

    @classmethod
    def concat(cls, parts: list["PointsBatch"]) -> "PointsBatch":
        return cls(np.concatenate([p.scale for p in parts], axis=1), np.concatenate([p.row for p in parts], axis=1),
                   np.concatenate([p.singular for p in parts]), np.concatenate([p.gravity_feasible for p in parts]),
                   np.concatenate([p.T for p in parts]))


def points_batch(robot: Robot, q: np.ndarray, acts: ActuatorSet, points: tuple[PerformancePoint, ...]) -> PointsBatch:
    """Evaluate the points at configurations q (a Dask task in workspace mode)."""
    cap = evaluate(robot, q, acts, velocity=False, points=points)
    return PointsBatch(np.stack([r.scale for r in cap.point_results]), np.stack([r.row for r in cap.point_results]),
                       cap.dce.singular, cap.dce.gravity_feasible, cap.dce.T)


def evaluate_points(problem: Problem, acts: ActuatorSet) -> PointEval:
    """α per point and configuration, aggregated by mode. With ``problem.client`` the
    configurations are evaluated as Dask tasks of ``problem.chunk`` configurations each, on the
    same scheduler as the map job; otherwise in one batched call."""
    pr = problem
    if pr.client is None or len(pr.q) <= pr.chunk:
        return _point_eval(pr, points_batch(pr.robot, pr.q, acts, pr.points))
    blocks = [pr.q[s : s + pr.chunk] for s in range(0, len(pr.q), pr.chunk)]
    futures = pr.client.map(points_batch, [pr.robot] * len(blocks), blocks, [acts] * len(blocks),
                            [pr.points] * len(blocks), pure=False)
    return _point_eval(pr, PointsBatch.concat(pr.client.gather(futures)))


def _point_eval(problem: Problem, cap: PointsBatch) -> PointEval:
    n = problem.robot.n
    a = cap.scale
    row = cap.row
    w = problem.weights
    if problem.mode == "average":
        agg = (np.minimum(a, ALPHA_CAP) * w).sum(axis=1) / w.sum()
    else:
        agg = a.min(axis=1)
    sing = cap.singular
    gok = cap.gravity_feasible
    lim = np.full(len(problem.points), -1)
    for i in range(len(problem.points)):
        if problem.mode == "average":
            sel = a[i] < 1.0
            if not sel.any():
                sel = np.ones_like(sel)
            acts_ij = np.array([_limiting_at(cap, row[i, j], j, n) for j in range(a.shape[1])])
            ok = sel & (acts_ij >= 0)
            if ok.any():
                share = np.bincount(acts_ij[ok], weights=w[ok], minlength=n)
                lim[i] = int(np.argmax(share))
        else:
            j = int(np.argmin(a[i]))
            lim[i] = _limiting_at(cap, row[i, j], j, n)
    return PointEval(a, row, agg, lim, sing, gok)


def _limiting_at(cap: PointsBatch, row: int, j: int, n: int) -> int:
    if row >= 0:
        return int(row) % n
    if cap.singular[j]:
        return -1
    T = cap.T[j]
    if np.any(T <= 0):  # gravity beyond an actuator
        return int(np.argmin(T)) % n
    return -1


def gravity_need(robot: Robot, q: np.ndarray) -> np.ndarray:
    """|G⁻ᵀ g|_i (n,) [N·m], max over the configurations, with zero actuator mass and inertia."""
    zero = ActuatorSet("zero", tuple(Actuator(f"zero{i}", 1.0, 1.0, 0.0, 0.0) for i in range(robot.n)))
    cap = evaluate(robot, np.atleast_2d(q), zero, velocity=False)
    return np.abs(cap.dce.G[:, : robot.n]).max(axis=0)


# --------------------------------------------------------------------------- results


@dataclass
class SelectionResult:
    """A selection: status ``ok`` | ``infeasible`` | ``not_converged``, and everything to report."""

    method: str
    mode: str
    status: str
    message: str
    actuators: ActuatorSet
    start: ActuatorSet  # the heuristic's gravity-based start (Υ_min of the optimisation)
    alpha_before: np.ndarray  # (k,) with the robot's own actuators
    alpha_after: np.ndarray  # (k,)
    points: tuple[PerformancePoint, ...]
    history: list = field(default_factory=list)
    cost: float = float("nan")
    info: dict = field(default_factory=dict)

    @property
    def peak_torque(self) -> np.ndarray:
        return self.actuators.peak_torque

    def to_dict(self) -> dict:
        """JSON-ready, units in ``units``."""
        def acts(s: ActuatorSet):
            return [dict(name=a.name, peak_torque=a.peak_torque, max_speed=a.max_speed,
                         rotor_inertia=a.rotor_inertia, mass=a.mass) for a in s.actuators]
        return {
            "method": self.method,
            "mode": self.mode,
            "status": self.status,
            "message": self.message,
            "local_optimum_only": self.method == "optimize",
            "cost": _num(self.cost),
            "actuators": acts(self.actuators),
            "start": acts(self.start),
            "points": [dict(name=p.name, **dict(zip(POINT_FIELDS, map(float, p.values))),
                            conservative_mixed_velocity_bound=p.mixed_velocity) for p in self.points],
            "alpha_before": [_num(x) for x in self.alpha_before],
            "alpha_after": [_num(x) for x in self.alpha_after],
            "history": _jsonable(self.history),
            "info": _jsonable(self.info),
            "units": UNITS,
        }


def _num(x):
    x = float(x)
    return x if math.isfinite(x) else ("inf" if x > 0 else ("-inf" if x < 0 else "nan"))


def _jsonable(v):
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return _jsonable(v.tolist())
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return _num(v)
    return v


# --------------------------------------------------------------------------- heuristic


def _catalog_set(catalog: Catalog, idx, name: str) -> ActuatorSet:
    return ActuatorSet(name, tuple(catalog.entries[i] for i in idx))


def heuristic(problem: Problem, catalog: Catalog, max_iter: int = 10000) -> SelectionResult:
    """Seed 001 Fig. 7 on a discrete catalogue; every iteration is recorded in ``history``."""
    robot, n = problem.robot, problem.robot.n
    peaks = catalog.peak_torque
    before = evaluate_points(problem, robot.actuators).alpha
    need = gravity_need(robot, problem.q)
    idx = []
    for i in range(n):
        above = np.nonzero(peaks > need[i])[0]
        if not len(above):
            start = _catalog_set(catalog, [len(peaks) - 1] * n, "start")
            msg = (f"gravity: actuator {i + 1} needs more than {need[i]:.4g} N*m to hold the arm; "
                   f"the largest catalogue entry {catalog.entries[-1].name!r} has {peaks[-1]:.4g} N*m")
            return SelectionResult("heuristic", problem.mode, "infeasible", msg, start, start, before,
                                   np.zeros(len(problem.points)), problem.points, [], info={"gravity_need": need})
        idx.append(int(above[0]))
    start = _catalog_set(catalog, idx, "start")
    idx0 = list(idx)
    history = []
    status, msg = "not_converged", f"stopped after {max_iter} iterations"
    for it in range(max_iter):
        acts = _catalog_set(catalog, idx, "heuristic")
        ev = evaluate_points(problem, acts)
        rec = {"iteration": it, "actuators": acts.names, "peak_torque": acts.peak_torque,
               "alpha": ev.alpha, "limiting": ev.limiting + 1}
        history.append(rec)
        if ev.satisfied.all():
            status, msg = "ok", f"all {len(problem.points)} points satisfied after {it} changes"
            break
        worst = int(np.argmin(ev.alpha))
        pname = problem.points[worst].name
        j = int(ev.limiting[worst])
        if j < 0:
            status = "infeasible"
            msg = (f"point {pname} (alpha {ev.alpha[worst]:.4g}) has no limiting actuator: the "
                   f"configuration is singular; no actuator can satisfy it")
            break
        if idx[j] + 1 >= len(peaks):
            status = "infeasible"
            msg = (f"catalogue ran out: point {pname} (alpha {ev.alpha[worst]:.4g} < 1) is limited by "
                   f"actuator {j + 1}, already the largest entry {catalog.entries[idx[j]].name!r} "
                   f"({peaks[idx[j]]:g} N*m)")
            break
        rec.update(point=pname, moved=j + 1, from_=catalog.entries[idx[j]].name, to=catalog.entries[idx[j] + 1].name)
        idx[j] += 1
    acts = _catalog_set(catalog, idx, "heuristic")
    return SelectionResult("heuristic", problem.mode, status, msg, acts, start, before, ev.alpha, problem.points,
                           history, info={"gravity_need": need, "catalog": catalog.path,
                                          "catalog_index": list(idx), "start_index": idx0})


# --------------------------------------------------------------------------- optimisation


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
        n = pr.robot.n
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
    robot, n = problem.robot, problem.robot.n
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


# --------------------------------------------------------------------------- reporting


def comparison_rows(original: ActuatorSet, heur: SelectionResult | None, opt: SelectionResult | None):
    """(joint, original, heuristic, optimised) peak torques [N·m], seed 001 Table 3 layout."""
    rows = []
    for i in range(original.n):
        rows.append((i + 1, original.peak_torque[i],
                     heur.peak_torque[i] if heur is not None else None,
                     opt.peak_torque[i] if opt is not None else None))
    return rows


def comparison_markdown(original: ActuatorSet, heur: SelectionResult | None, opt: SelectionResult | None,
                        seed: dict | None = None) -> str:
    """Markdown table of peak torques per joint (N·m); ``seed`` adds columns (name -> values)."""
    cols = ["Joint", "Original"] + (["Heuristic"] if heur else []) + (["Optimisation"] if opt else [])
    seed = seed or {}
    cols += list(seed)
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for i, (j, o, h, p) in enumerate(comparison_rows(original, heur, opt)):
        vals = [str(j), f"{o:.4g}"] + ([f"{h:.4g}"] if heur else []) + ([f"{p:.3g}"] if opt else [])
        vals += [f"{v[i]:g}" for v in seed.values()]
        lines.append("| " + " | ".join(vals) + " |")
    return "\n".join(lines)
