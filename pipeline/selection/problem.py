"""What actuator selection must satisfy: a :class:`Problem` (robot, configurations, performance
points, aggregation mode) and the batched evaluation of its points for one actuator set
(seed 001 eq. 10–12, 18), in-process or in blocks on a :class:`BlockRunner` (Dask tasks,
:mod:`pipeline.jobs.selection`)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from pipeline.dce.capability import evaluate, point_capability
from pipeline.dce.dynamics import Dynamics
from pipeline.errors import ConfigError, InputError
from pipeline.model.actuators import Actuator, ActuatorSet
from pipeline.model.config import parse_point_text
from pipeline.model.levels import POINT_FIELDS, POINT_UNITS, PayloadGeometry, PerformancePoint
from pipeline.model.robot import Robot
from pipeline.model.selection_config import SelectionSettings, parse_selection_table  # noqa: F401  (re-exported)
from pipeline.selection.gradients import ScaleGradient, fd_terms, point_scale_slopes


class BlockRunner(Protocol):
    """Runs ``fn(*args)`` for each argument tuple of ``args``, possibly elsewhere, and returns the
    results in order; calls ``done(i)`` when block i is done. The selection layer knows no
    scheduler: :class:`pipeline.jobs.selection.DaskRunner` runs the blocks as Dask tasks."""

    def run(self, fn: Callable[..., Any], args: list[tuple], done: Callable[[int], None] | None = None) -> list: ...


MODES = ("single", "average", "all")
METHODS = ("heuristic", "optimize")
#: Cap of α_ij in the workspace average (eq. 18): "never binds" (inf) counts as this much.
ALPHA_CAP = 10.0
#: Feasibility tolerance on α for the optimiser's result.
ALPHA_TOL = 1e-6
#: Configurations per in-process block of :func:`evaluate_points` when the gradient is asked for.
GRADIENT_BLOCK = 1024

UNITS = {
    "peak_torque": "N*m (motor side; N for the motor of a prismatic joint)",
    "max_speed": "rad/s (rotor; m/s for the motor of a prismatic joint)",
    "rotor_inertia": "kg*m^2 (kg for the motor of a prismatic joint)",
    "mass": "kg",
    "q": "rad (m for a prismatic joint)",
    "alpha": "1 (scale of the performance point, eq. 10; satisfied when >= 1)",
    "points": dict(zip(POINT_FIELDS, POINT_UNITS)),
    "cost": "1 (sum of peak_torque / peak_torque_min, eq. 14)",
}


class PassProgress(Protocol):
    """Progress of the evaluation passes (e.g. :class:`pipeline.jobs.progress.Passes`)."""

    def start(self, total: int) -> None: ...

    def update(self, k: int) -> None: ...


@dataclass(frozen=True)
class Problem:
    """What must be satisfied: points at configurations q (N, n) [rad], aggregated by ``mode``."""

    robot: Robot
    q: np.ndarray
    points: tuple[PerformancePoint, ...]
    mode: str = "single"
    weights: np.ndarray | None = None  # (N,), average mode; None = 1 each
    #: where blocks of ``chunk`` configurations are evaluated (None: in this process)
    runner: BlockRunner | None = field(default=None, compare=False, repr=False)
    chunk: int = 256  # configurations per block when ``runner`` is set
    payload_geometry: PayloadGeometry | None = None  # body of the points' payloads (default: point mass)
    #: optional progress of each evaluation pass: ``progress.start(N)``, then ``progress.update(k)``
    #: per block of k configurations done (the CLI's bar, :mod:`pipeline.jobs.progress`)
    progress: PassProgress | None = field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        q = np.atleast_2d(np.asarray(self.q, dtype=float))
        object.__setattr__(self, "q", q)
        if q.shape[1] != self.robot.n:
            raise ConfigError(
                f"expected {self.robot.n} joint angles per configuration, got {q.shape[1]}", "selection", "q"
            )
        if self.mode not in MODES:
            raise ConfigError(f"unknown mode {self.mode!r}; expected one of {', '.join(MODES)}", "selection", "mode")
        if self.mode == "single" and q.shape[0] != 1:
            raise ConfigError("mode 'single' needs exactly one configuration", "selection", "q")
        if not self.points:
            raise ConfigError("no performance points: give [[points]] in the config or --points", "selection", "points")
        w = np.ones(q.shape[0]) if self.weights is None else np.asarray(self.weights, dtype=float)
        if w.shape != (q.shape[0],) or not np.all(np.isfinite(w)) or np.any(w < 0) or not w.sum() > 0:
            raise ConfigError(
                f"weights must be {q.shape[0]} finite numbers >= 0 with a positive sum", "selection", "weights"
            )
        object.__setattr__(self, "weights", w)


def parse_points_text(text: str, source: str = "--points") -> tuple[PerformancePoint, ...]:
    """``"vd,wd,F,M,v,w[,payload];..."`` (m/s², rad/s², N, N·m, m/s, rad/s, kg) -> points p1, p2, ...

    Raises :class:`InputError` (one line) on anything but 6 finite numbers >= 0, not all zero,
    and an optional payload mass >= 0."""
    parts = [s for s in text.split(";") if s.strip()]
    if not parts:
        raise InputError("expected at least one point 'vd,wd,F,M,v,w'", source)
    return tuple(parse_point_text(s, source, f"p{i}") for i, s in enumerate(parts, start=1))


@dataclass(frozen=True)
class PointEval:
    """The points evaluated for one actuator set over a problem's configurations."""

    alpha_cfg: np.ndarray  # (k, N) α_ij (inf: no row binds; 0: singular or gravity-infeasible)
    row: np.ndarray  # (k, N) limiting row, -1 where none
    alpha: np.ndarray  # (k,) aggregate (mode)
    limiting: np.ndarray  # (k,) limiting actuator (0-based) of the aggregate, -1 if none can help
    singular: np.ndarray  # (N,) bool
    gravity_ok: np.ndarray  # (N,) bool
    #: (k, n) [1/(N·m)] ∂alpha/∂Υ_k in mode ``average``, when asked for (``evaluate_points(...,
    #: gradient=...)``): Σ_j w_j ∂α_ij/∂Υ_k / Σ_j w_j over the configurations with α_ij < ALPHA_CAP
    #: (the cap and α = inf have derivative 0); None otherwise
    dalpha: np.ndarray | None = None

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
    T: np.ndarray  # (N, R) 𝕋, R = 2n rows (or the facet rows of an arm with m < n)
    row_actuator: np.ndarray  # (N, R) 0-based limiting actuator of each row (row mod n when m = n)
    #: (k, N) [1/(N·m)] ∂α_ij/∂Υ of the limiting row's actuator (pipeline.selection.gradients), when asked for
    dscale: np.ndarray | None = None

    @classmethod
    def concat(cls, parts: list[PointsBatch]) -> PointsBatch:
        """The batches side by side (configurations in order). Everything is per configuration, so
        the result does not depend on how the configurations were split."""
        ds = [p.dscale for p in parts if p.dscale is not None]
        return cls(
            np.concatenate([p.scale for p in parts], axis=1),
            np.concatenate([p.row for p in parts], axis=1),
            np.concatenate([p.singular for p in parts]),
            np.concatenate([p.gravity_feasible for p in parts]),
            np.concatenate([p.T for p in parts]),
            np.concatenate([p.row_actuator for p in parts]),
            np.concatenate(ds, axis=1) if ds and len(ds) == len(parts) else None,
        )


def points_batch(
    robot: Robot,
    q: np.ndarray,
    acts: ActuatorSet,
    points: tuple[PerformancePoint, ...],
    payload_geometry: PayloadGeometry | None = None,
    gradient: ScaleGradient | None = None,
    links: Dynamics | None = None,
) -> PointsBatch:
    """Evaluate the points at configurations q (a Dask task in workspace mode); with ``gradient``
    also ∂α_ij/∂Υ (:func:`pipeline.selection.gradients.point_scale_slopes`; the points whose terms
    are differenced are evaluated at ``gradient.below`` and ``gradient.above`` too). ``links``: the
    rotor-free dynamics of q for the motor masses of ``acts``, when known
    (:func:`pipeline.dce.dynamics.compute`)."""
    cap = point_capability(robot, q, acts, points=points, payload_geometry=payload_geometry, links=links)
    N, R = cap.dce.T.shape
    row_act = cap.dce.actuator_of(np.broadcast_to(np.arange(R), (N, R)))
    dscale = None
    if gradient is not None:
        fd = tuple(p for p in points if fd_terms(robot, p))
        below = above = None
        if fd:
            assert gradient.below is not None and gradient.above is not None
            below, above = (
                point_capability(
                    robot,
                    q,
                    a,
                    points=fd,
                    payload_geometry=payload_geometry,
                    links=links if np.array_equal(a.mass, acts.mass) else None,
                )
                for a in (gradient.below, gradient.above)
            )
        dscale = point_scale_slopes(cap, gradient, below, above)
    return PointsBatch(
        np.stack([r.scale for r in cap.point_results]),
        np.stack([r.row for r in cap.point_results]),
        cap.dce.singular,
        cap.dce.gravity_feasible,
        cap.dce.T,
        row_act,
        dscale,
    )


def evaluate_points(
    problem: Problem, acts: ActuatorSet, gradient: ScaleGradient | None = None, links: Dynamics | None = None
) -> PointEval:
    """α per point and configuration, aggregated by mode. With ``problem.runner`` the
    configurations are evaluated in blocks of ``problem.chunk`` configurations each (Dask tasks on
    the same scheduler as the map job, :class:`pipeline.jobs.selection.DaskRunner`); otherwise in
    one batched call (in blocks of :data:`GRADIENT_BLOCK` configurations with ``gradient``, whose
    temporaries are several (N, n, n, n) arrays).

    With ``gradient`` (mode ``average``) the result's ``dalpha`` is ∂alpha/∂Υ: the tasks return
    ∂α_ij/∂Υ per configuration (k numbers each, like α_ij), summed here, so the result is the same
    however the configurations were split. ``links``: the rotor-free dynamics of ``problem.q`` for
    the motor masses of ``acts`` (:func:`pipeline.dce.dynamics.compute`); in-process only (they
    are evaluated here, with or without a client)."""
    pr = problem
    if pr.progress is not None:
        pr.progress.start(len(pr.q))
    if pr.runner is None or len(pr.q) <= pr.chunk or links is not None:
        step = len(pr.q) if gradient is None else GRADIENT_BLOCK
        parts = [
            points_batch(
                pr.robot,
                pr.q[s : s + step],
                acts,
                pr.points,
                pr.payload_geometry,
                gradient,
                None if links is None else links.block(slice(s, s + step)),
            )
            for s in range(0, len(pr.q), step)
        ]
        out = _point_eval(pr, parts[0] if len(parts) == 1 else PointsBatch.concat(parts))
        if pr.progress is not None:
            pr.progress.update(len(pr.q))
        return out
    blocks = [pr.q[s : s + pr.chunk] for s in range(0, len(pr.q), pr.chunk)]
    args = [(pr.robot, b, acts, pr.points, pr.payload_geometry, gradient) for b in blocks]
    progress = pr.progress
    done = None if progress is None else (lambda i: progress.update(len(blocks[i])))
    return _point_eval(pr, PointsBatch.concat(pr.runner.run(points_batch, args, done)))


def _point_eval(problem: Problem, cap: PointsBatch) -> PointEval:
    n = problem.robot.n
    a = cap.scale
    row = cap.row
    w = problem.weights
    assert w is not None  # __post_init__ replaces None by ones
    if problem.mode == "average":
        agg = (np.minimum(a, ALPHA_CAP) * w).sum(axis=1) / w.sum()
    else:
        agg = a.min(axis=1)
    sing = cap.singular
    gok = cap.gravity_feasible
    dalpha = None
    if problem.mode == "average" and cap.dscale is not None:
        # ∂/∂Υ_k of Σ_j w_j min(α_ij, ALPHA_CAP) / Σ_j w_j: α_ij depends on its limiting row's actuator
        dalpha = np.zeros((len(problem.points), n))
        for i in range(len(problem.points)):
            on = (row[i] >= 0) & (a[i] < ALPHA_CAP)
            act = cap.row_actuator[np.nonzero(on)[0], row[i][on]]
            dalpha[i] = np.bincount(act, weights=(w * cap.dscale[i])[on], minlength=n) / w.sum()
    lim = np.full(len(problem.points), -1)
    for i in range(len(problem.points)):
        if problem.mode == "average":
            sel = a[i] < 1.0
            if not sel.any():
                sel = np.ones_like(sel)
            acts_ij = _limiting_all(cap, row[i])
            ok = sel & (acts_ij >= 0)
            if ok.any():
                share = np.bincount(acts_ij[ok], weights=w[ok], minlength=n)
                lim[i] = int(np.argmax(share))
        else:
            j = int(np.argmin(a[i]))
            lim[i] = _limiting_at(cap, row[i, j], j, n)
    return PointEval(a, row, agg, lim, sing, gok, dalpha)


def _limiting_all(cap: PointsBatch, row: np.ndarray) -> np.ndarray:
    """:func:`_limiting_at` of every configuration at once, for limiting rows ``row`` (N,)."""
    idx = np.arange(len(row))
    by_row = cap.row_actuator[idx, np.maximum(row, 0)]
    by_gravity = cap.row_actuator[idx, np.argmin(cap.T, axis=1)]
    gravity = ~cap.singular & np.any(cap.T <= 0, axis=1)
    return np.where(row >= 0, by_row, np.where(gravity, by_gravity, -1))


def _limiting_at(cap: PointsBatch, row: int, j: int, n: int) -> int:
    """The actuator to move up for configuration j: the limiting row's actuator (for a facet,
    the saturated actuator with the largest share of h, pipeline.dce.facets), else the actuator
    of the most violated row when gravity is beyond the actuators; -1 if none."""
    if row >= 0:
        return int(cap.row_actuator[j, row])
    if cap.singular[j]:
        return -1
    T = cap.T[j]
    if np.any(T <= 0):  # gravity beyond an actuator
        return int(cap.row_actuator[j, np.argmin(T)])
    return -1


def gravity_need(
    robot: Robot, q: np.ndarray, payload: float = 0.0, geometry: PayloadGeometry | None = None
) -> np.ndarray:
    """|G⁻ᵀ g|_i (n,) [N·m], max over the configurations, with zero actuator mass and inertia,
    carrying ``payload`` kg (the body ``geometry``, default a point mass)."""
    if payload:
        from pipeline.dce.payload import with_payload

        robot = with_payload(robot, geometry or PayloadGeometry(), payload)
    zero = ActuatorSet("zero", tuple(Actuator(f"zero{i}", 1.0, 1.0, 0.0, 0.0) for i in range(robot.n)))
    cap = evaluate(robot, np.atleast_2d(q), zero, velocity=False)
    if robot.redundant:  # 𝔾 has facet rows: the torque holding every joint still is G⁻ᵀ g
        return np.abs(cap.dynamics.gravity @ np.linalg.inv(robot.transmission)).max(axis=0)
    return np.abs(cap.dce.G[:, : robot.n]).max(axis=0)
