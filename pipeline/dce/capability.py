"""One configuration batch, one actuator set: everything the DCE say, in one result.

:func:`evaluate` composes the layers (dynamics → dce → velocity → points → dcc → efficiency)
for q of shape (N, n). Units are SI throughout; the fields of :class:`Capability` say theirs.
:func:`point_capability` is its first four layers alone (what actuator selection reads);
:func:`evaluate_sets` evaluates several actuator sets of the same configurations at once.

Degenerate physics is flagged, never raised: where J is singular (``singular``) the
acceleration quantities are 0 (no balanced acceleration exists), α = 0, and E/𝔸/ℂ are zeros;
force capability needs no J⁻¹ and stays meaningful. Where gravity exceeds an actuator
(``gravity_feasible`` False: some 𝕋 row ≤ 0, or the static hold fails), every capability is 0
and α = 0 (for m < n the static force and hold; the mode's acceleration rows may stay positive).
The force capability at rest is static (q̈ = 0, :class:`~pipeline.dce.matrices.StaticRows`) for
every arm; for m < n the mode's force curve is ``force_curve_moving``. A joint beyond its speed
limit makes a level's state infeasible (capability 0, ``level_speed_infeasible``) and caps a
point's scale (:func:`pipeline.dce.points.speed_capped`).

Arms with fewer task rows than joints (m < n: redundant arms, position-only tasks) take their
DCE rows from :mod:`pipeline.dce.facets` (the facets of the acceleration zonotope, or the seeds'
E = G⁻ᵀ Jᵀ Λ with ``robot.redundancy = "dce"``): 2F rows in place of 2n, each with a limiting
actuator (``dce.actuator_of``); α is NaN there (not defined, see that module). For m = n this
module's path is today's, unchanged (the facet path is proven equal to it in tests/dce/test_facets.py).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from pipeline.dce import dynamics as dyn
from pipeline.dce import payload as pl
from pipeline.dce.curve import Curve, capability_curve
from pipeline.dce.efficiency import actuation_efficiency
from pipeline.dce.facets import FacetDCE, facet_dce
from pipeline.dce.linalg import norm_last
from pipeline.dce.matrices import DCE, dce_matrices, margins
from pipeline.dce.points import PointResult, point_result
from pipeline.dce.velocity import (
    beyond_speed_limit,
    coriolis_at,
    coriolis_forms,
    coriolis_per_unit,
    moving_speed_ratios,
    speed_torque_per_unit,
)
from pipeline.errors import InputError
from pipeline.model.actuators import ActuatorSet
from pipeline.model.levels import Level, PayloadCapacity, PayloadGeometry, PerformancePoint
from pipeline.model.robot import Robot


@dataclass(frozen=True)
class Capability:
    """Results for N configurations and one actuator set (n actuators, r linear task dims).

    Curves: ``acc`` is the DCC (x = ‖v̇‖ m/s², y = ‖ω̇‖ rad/s²) at zero velocity and force;
    ``force_curve`` the force capability curve (x = ‖𝓕‖ N, y = ‖𝓜‖ N·m) at rest, holding (q̈ = 0,
    the static rows ``dce.static``: a sustained push); ``level_curves`` the DCC at each requested
    :class:`Level` (zero where a joint's speed is beyond its limit, ``level_speed_infeasible``).
    Worst-case directions are unit 3-vectors in the world frame (zero where not applicable).
    """

    robot: Robot
    actuators: ActuatorSet
    dynamics: dyn.Dynamics
    dce: DCE
    acc: Curve
    force_curve: Curve
    alpha_pct: np.ndarray  # (N,) percent
    C_v: np.ndarray | None  # (N, 2n) N·m/(m/s)², None unless velocity terms were computed
    C_w: np.ndarray | None  # (N, 2n) N·m/(rad/s)²
    S_v: np.ndarray  # (N, 2n) N·m/(m/s)
    S_w: np.ndarray  # (N, 2n) N·m/(rad/s)
    H: np.ndarray | None  # (N, n, n, n)
    levels: tuple[Level, ...] = ()
    level_curves: tuple[Curve, ...] = ()
    points: tuple[PerformancePoint, ...] = ()
    point_results: tuple[PointResult, ...] = ()
    worst: dict = field(default_factory=dict)  # name -> (N, 3)
    payload_parts: pl.PayloadParts | None = None  # per-kg parts, when a point carries a payload
    payload: dict | None = None  # "hold" and point name -> pl.PayloadInterval, with payload_capacity
    #: m < n: the force capability curve of the mode's rows (the arm accelerates in the null space
    #: while it pushes); ``force_curve`` is the static one (at rest, holding), None for m = n
    force_curve_moving: Curve | None = None
    #: per level, (N,) bool: some joint's worst-case rotor speed is beyond its limit (capability 0)
    level_speed_infeasible: tuple[np.ndarray, ...] = ()

    @property
    def n(self) -> int:
        return self.dce.n


def _embed(vectors: np.ndarray, rows: list[int]) -> np.ndarray:
    """Task-space vectors (N, k) over the given spatial rows (0..2 or 3..5) -> world 3-vectors."""
    out = np.zeros((vectors.shape[0], 3))
    for col, row in enumerate(rows):
        out[:, row % 3] = vectors[:, col]
    return out


def worst_direction(
    M: np.ndarray, row: np.ndarray, cols: slice, spatial_rows: list[int], batch: np.ndarray | None = None
) -> np.ndarray:
    """The unit direction that saturates limiting row ``row`` (K,) of a DCE row block.

    Actuator i = row mod n pushes its upper bound (row < n) hardest along +M_i,cols and its lower
    bound along −M_i,cols (seed 001 Fig. 4). ``M`` (N, n, n); row k refers to matrix ``batch[k]``
    (default k, K = N). Returns (K, 3), world frame; zeros where row < 0."""
    n = M.shape[1]
    valid = row >= 0
    act = np.where(valid, row % n, 0)
    vec = M[np.arange(len(row)) if batch is None else batch, act][:, cols]
    norm = norm_last(vec)[:, None]
    sign = np.where(row < n, 1.0, -1.0)[:, None]
    unit = np.divide(vec, norm, out=np.zeros_like(vec), where=norm > 0) * sign
    unit[~valid] = 0.0
    return _embed(unit, spatial_rows)


def _linear(base: np.ndarray | None, sign: float, terms: Sequence[tuple[np.ndarray, float]]) -> np.ndarray:
    """base + sign Σ coef · array over (array, coef) terms, summed left to right, skipping zero
    coefficients (the arrays are finite, so a skipped term only ever added ±0)."""
    out = None if base is None else np.array(base, dtype=float)
    for arr, coef in terms:
        if coef:
            term = arr * coef
            if out is None:
                out = term if sign > 0 else -term
            elif sign > 0:
                out += term
            else:
                out -= term
    return out if out is not None else np.zeros(terms[0][0].shape)


def level_margin(
    cap_T: np.ndarray,
    F: np.ndarray,
    S_v: np.ndarray,
    S_w: np.ndarray,
    H: np.ndarray | None,
    r: int,
    level: Level,
    C_v: np.ndarray | None = None,
    C_w: np.ndarray | None = None,
) -> np.ndarray:
    """𝕋 minus the force, speed–torque and Coriolis terms of a level, (N, 2n) N·m (eq. 3)."""
    t = _linear(
        cap_T, -1.0, ((F[..., 0], level.force), (F[..., 1], level.moment), (S_v, level.vel_lin), (S_w, level.vel_ang))
    )
    if level.vel_lin or level.vel_ang:
        assert H is not None  # evaluate builds the velocity terms for a level with a speed
        t = t - coriolis_at(H, r, level.vel_lin, level.vel_ang, C_v, C_w)
    return t


@dataclass(frozen=True)
class PointCapability:
    """The part of :class:`Capability` the performance points need (:func:`point_capability`):
    the dynamics, the DCE, the velocity terms and the point scales, without the capability curves,
    α and the worst-case directions. Fields and units as in :class:`Capability`."""

    robot: Robot
    actuators: ActuatorSet
    dynamics: dyn.Dynamics
    dce: DCE
    C_v: np.ndarray | None
    C_w: np.ndarray | None
    S_v: np.ndarray
    S_w: np.ndarray
    H: np.ndarray | None
    points: tuple[PerformancePoint, ...] = ()
    point_results: tuple[PointResult, ...] = ()
    payload_parts: pl.PayloadParts | None = None

    @property
    def n(self) -> int:
        return self.dce.n


def point_capability(
    robot: Robot,
    q: np.ndarray,
    actuators: ActuatorSet | None = None,
    *,
    velocity: bool = False,
    points: Sequence[PerformancePoint] = (),
    payload_geometry: PayloadGeometry | None = None,
    links: dyn.Dynamics | None = None,
) -> PointCapability:
    """The first stages of :func:`evaluate` (dynamics, DCE, velocity terms, performance points),
    for configurations q (N, n) [rad]: all that actuator selection reads, at about two thirds of
    the cost of :func:`evaluate`. The velocity terms are computed with ``velocity`` or when a point
    has a speed; the point results are those of :func:`evaluate` (the same code). ``links``: the
    rotor-free dynamics of q, when known (:func:`pipeline.dce.dynamics.compute`)."""
    actuators = actuators or robot.actuators
    needs_velocity = velocity or any(p.vel_lin or p.vel_ang for p in points)
    d = dyn.compute(robot, q, actuators, velocity=needs_velocity, links=links)
    return _point_stage(robot, actuators, d, None, needs_velocity, points, payload_geometry)


def _point_stage(
    robot: Robot,
    actuators: ActuatorSet,
    d: dyn.Dynamics,
    shared: tuple | None,
    needs_velocity: bool,
    points: Sequence[PerformancePoint],
    payload_geometry: PayloadGeometry | None,
) -> PointCapability:
    """DCE, velocity terms and points of one actuator set from its dynamics ``d`` (rotors in).
    ``shared``: (DCE, H, C_v, C_w) of a set with the same rotor inertias and masses (arms with
    m = n), of which only 𝕋 is recomputed (:func:`evaluate_sets`); None computes everything."""
    r = robot.n_linear
    dce: DCE
    if robot.redundant:
        dce = facet_dce(
            d.mass_matrix,
            d.gravity,
            d.jacobian,
            robot.transmission,
            actuators.peak_torque,
            actuators.max_speed,
            r,
            robot.redundancy,
            d.christoffel,
            d.jacobian_derivative,
            flat=actuators.flat_speed_torque,
        )
    elif shared is None:
        dce = dce_matrices(d.mass_matrix, d.gravity, d.jacobian, robot.transmission, actuators.peak_torque, r)
    else:
        dce = replace(shared[0], T=margins(actuators.peak_torque, shared[0].G))
    H = C_v = C_w = None
    if robot.redundant:
        assert isinstance(dce, FacetDCE)  # facet_dce above
        S_v, S_w, H = dce.S_v, dce.S_w, dce.H
    else:
        S_v, S_w = speed_torque_per_unit(
            dce.J_inv,
            robot.transmission,
            actuators.peak_torque,
            actuators.max_speed,
            r,
            flat=actuators.flat_speed_torque,
        )
        if needs_velocity and shared is not None and shared[1] is not None:
            H, C_v, C_w = shared[1:]
        elif needs_velocity:
            # dyn.compute(velocity=True) fills Γ and dJ/dq
            assert d.christoffel is not None and d.jacobian_derivative is not None
            H = coriolis_forms(d.christoffel, d.jacobian_derivative, d.mass_matrix, dce.J_inv, robot.transmission)
    if needs_velocity and C_v is None:
        assert H is not None  # with Γ and dJ/dq, facet_dce computes H too
        C_v, C_w = coriolis_per_unit(H, r)
    results = []
    parts = None
    for p in points:
        terms = None
        if p.payload:
            parts = parts or pl.payload_parts(robot, d, dce, payload_geometry or PayloadGeometry(), needs_velocity)
            pc = _Owner(robot, d, actuators)
            terms = pl.point_terms(dce, S_v, S_w, H, parts, p, p.payload, pc)
        res = point_result(
            dce,
            S_v,
            S_w,
            H,
            p,
            transmission=robot.transmission,
            max_speed=actuators.max_speed,
            C_v=C_v,
            C_w=C_w,
            terms=terms,
        )
        results.append(res)
    return PointCapability(robot, actuators, d, dce, C_v, C_w, S_v, S_w, H, tuple(points), tuple(results), parts)


@dataclass(frozen=True)
class _Owner:
    """What :func:`pipeline.dce.payload.point_terms` reads to rebuild a redundant arm's rows per mass."""

    robot: Robot
    dynamics: dyn.Dynamics
    actuators: ActuatorSet


def joint_configurations(robot: Robot, q: np.ndarray) -> np.ndarray:
    """``q`` as configurations (N, n) of ``robot`` [rad, m for a prismatic joint] (one (n,) is one
    row). Raises :class:`~pipeline.errors.InputError` on another length, or on NaN or inf (no
    configuration: not a flagged row)."""
    try:
        q = np.atleast_2d(np.asarray(q, dtype=float))
    except (TypeError, ValueError):
        raise InputError(f"expected numbers, shape (N, {robot.n}) [rad]", key="q") from None
    if q.ndim != 2 or q.shape[1] != robot.n:
        raise InputError(
            f"expected {robot.n} joint values per configuration ({robot.name}: shape (N, {robot.n}) [rad]), "
            f"got shape {np.shape(q)}",
            key="q",
        )
    bad = ~np.isfinite(q).all(axis=1)
    if bad.any():
        rows = np.flatnonzero(bad)
        raise InputError(
            f"expected finite joint values, got NaN or inf in {bad.sum()} configuration(s) (rows "
            f"{', '.join(map(str, rows[:5]))}{', ...' if rows.size > 5 else ''})",
            key="q",
        )
    return q


def evaluate(
    robot: Robot,
    q: np.ndarray,
    actuators: ActuatorSet | None = None,
    *,
    velocity: bool = True,
    levels: tuple[Level, ...] = (),
    points: tuple[PerformancePoint, ...] = (),
    payload_geometry: PayloadGeometry | None = None,
    payload_capacity: PayloadCapacity | None = None,
) -> Capability:
    """Evaluate the DCE for configurations q (N, n) [rad] and one actuator set.

    A point with ``payload`` > 0 is evaluated carrying that mass in the body ``payload_geometry``
    (default: a point mass at the operational point), :mod:`pipeline.dce.payload`. With
    ``payload_capacity`` (a config's ``[payload_capacity]``; its geometry then applies), the
    feasible payload intervals of "hold" and of every point are computed too (``payload``).
    The dynamics, DCE, velocity terms and points are :func:`point_capability`'s. ``velocity``
    (default True, as ``map``) adds ℂ; False leaves the rest quantities only (faster).

    Bad ``q`` (another length than n, NaN, inf) raises :class:`~pipeline.errors.InputError`.
    ``pipeline.evaluate`` is this function returning ``pipeline.Capability``, which adds
    ``to_arrow``/``to_polars`` (the capability dataset's rows, :mod:`pipeline.datasets`)."""
    return evaluate_sets(
        robot,
        q,
        [actuators or robot.actuators],
        velocity=velocity,
        levels=levels,
        points=points,
        payload_geometry=payload_geometry,
        payload_capacity=payload_capacity,
    )[0]


def evaluate_sets(
    robot: Robot,
    q: np.ndarray,
    sets: list[ActuatorSet],
    *,
    velocity: bool = True,
    levels: tuple[Level, ...] = (),
    points: tuple[PerformancePoint, ...] = (),
    payload_geometry: PayloadGeometry | None = None,
    payload_capacity: PayloadCapacity | None = None,
) -> list[Capability]:
    """:func:`evaluate` for each actuator set of ``sets`` at the same configurations q (N, n)
    [rad], computing once what does not depend on the set:

    - the link dynamics (A without rotors, g, J, Γ, ∂J/∂q): once per motor masses (they move
      the link inertias; the shipped catalogues have none);
    - for sets with the same rotor inertias and masses (e.g. a redesign that scales torques):
      A with the rotors, E, ℰ, 𝔸, 𝔽, 𝔾, J⁻¹, cond J and the Coriolis forms H and ℂ; only 𝕋 =
      [Υ; Υ] − 𝔾 is the set's (arms with m = n; a redundant arm's facets depend on Υ).

    Each result equals ``evaluate(robot, q, set, ...)`` (tests/dce/test_capability.py)."""
    if payload_capacity is not None:
        payload_geometry = payload_capacity.geometry
    needs_velocity = velocity or any(lv.vel_lin or lv.vel_ang for lv in levels)
    pcs = point_capability_sets(
        robot, q, sets, velocity=needs_velocity, points=points, payload_geometry=payload_geometry
    )
    return [_complete(robot, pc, levels, payload_capacity) for pc in pcs]


def point_capability_sets(
    robot: Robot,
    q: np.ndarray,
    sets: list[ActuatorSet],
    *,
    velocity: bool = False,
    points: tuple[PerformancePoint, ...] = (),
    payload_geometry: PayloadGeometry | None = None,
    links: dict[bytes, dyn.Dynamics] | None = None,
) -> list[PointCapability]:
    """:func:`point_capability` for each set of ``sets``, sharing what does not depend on the set
    (:func:`evaluate_sets`, whose first stages these are). ``links``: rotor-free dynamics of q
    already known, keyed by the motor masses (``ActuatorSet.mass.tobytes()``; with the velocity
    terms when needed); the ones missing are computed. Bad ``q`` (length, NaN, inf) raises
    :class:`~pipeline.errors.InputError` (:func:`joint_configurations`)."""
    q = joint_configurations(robot, q)
    needs_velocity = velocity or any(p.vel_lin or p.vel_ang for p in points)
    links = dict(links or {})
    inertial: dict[bytes, tuple[dyn.Dynamics, tuple]] = {}
    out = []
    for actuators in sets:
        mass = actuators.mass.tobytes()
        if mass not in links:
            links[mass] = dyn.compute(robot, q, actuators, velocity=needs_velocity, rotors=False)
        key = mass + actuators.rotor_inertia.tobytes()
        if key in inertial:
            d, shared = inertial[key]
            pc = _point_stage(robot, actuators, d, shared, needs_velocity, points, payload_geometry)
        else:
            d = dyn.compute(robot, q, actuators, velocity=needs_velocity, links=links[mass])
            pc = _point_stage(robot, actuators, d, None, needs_velocity, points, payload_geometry)
            if not robot.redundant:
                inertial[key] = (d, (pc.dce, pc.H, pc.C_v, pc.C_w))
        out.append(pc)
    return out


def _complete(
    robot: Robot, pc: PointCapability, levels: tuple[Level, ...], payload_capacity: PayloadCapacity | None
) -> Capability:
    """The rest of :func:`evaluate` after :func:`_point_stage`: the DCC at rest and at each level,
    the force capability curve, α, the worst-case directions and the payload intervals."""
    actuators, d, dce = pc.actuators, pc.dynamics, pc.dce
    S_v, S_w, H, C_v, C_w = pc.S_v, pc.S_w, pc.H, pc.C_v, pc.C_w
    r, n, n_task = robot.n_linear, robot.n, robot.n_task
    sing = dce.singular
    # Singular J: no balanced acceleration. Rows of the column structure of a regular arm with
    # non-finite margins make the curve report them as infeasible (intercepts 0, no segment;
    # null where the arm has no angular rows), like every other degenerate row.
    any_sing = bool(sing.any())
    A = np.where(sing[:, None, None], [1.0, 1.0 if n_task > r else 0.0], dce.A) if any_sing else dce.A

    def acc_curve(t: np.ndarray) -> Curve:
        return capability_curve(A[..., 0], A[..., 1], np.where(sing[:, None], np.nan, t) if any_sing else t)

    acc = acc_curve(dce.T)
    st = dce.static  # at rest, holding: q̈ = 0, full gravity (the mode's rows for m = n)
    force_curve = capability_curve(st.F[..., 0], st.F[..., 1], st.T)
    moving = capability_curve(dce.F[..., 0], dce.F[..., 1], dce.T) if robot.redundant else None
    if robot.redundant:
        alpha = np.full(len(d.q), np.nan)  # α needs a square E (pipeline.dce.facets)
    else:
        alpha = actuation_efficiency(np.where(sing, 0.0, dce.det_E), acc, dce.T, r, n - r)
    level_curves, beyond = [], []
    at_speed = any(lv.vel_lin or lv.vel_ang for lv in levels)  # (N, n, 2) once for every level
    per_unit = moving_speed_ratios(dce.J_inv, robot.transmission, actuators.max_speed, r, at_speed)
    for lv in levels:
        t = level_margin(dce.T, dce.F, S_v, S_w, H, r, lv, C_v, C_w)
        out = beyond_speed_limit(per_unit, lv.vel_lin, lv.vel_ang)
        if out.any():  # beyond a joint's speed limit: infeasible, whatever the others' margins
            t = np.where(out[:, None], 0.0, t)
        level_curves.append(acc_curve(t))
        beyond.append(out)
    lin_rows = [k for k in robot.task_rows if k < 3]
    ang_rows = [k for k in robot.task_rows if k >= 3]
    worst = {
        "worst_acc_lin": worst_direction(dce.E, acc.x_row, slice(0, r), lin_rows),
        "worst_acc_ang": worst_direction(dce.E, acc.y_row, slice(r, n_task), ang_rows),
        "worst_force": worst_direction(st.calE, force_curve.x_row, slice(0, r), lin_rows),
        "worst_moment": worst_direction(st.calE, force_curve.y_row, slice(r, n_task), ang_rows),
    }
    cap = Capability(
        robot,
        actuators,
        d,
        dce,
        acc,
        force_curve,
        alpha,
        C_v,
        C_w,
        S_v,
        S_w,
        H,
        tuple(levels),
        tuple(level_curves),
        pc.points,
        pc.point_results,
        worst,
        pc.payload_parts,
        force_curve_moving=moving,
        level_speed_infeasible=tuple(beyond),
    )
    if payload_capacity is not None:
        cap = replace(cap, payload=pl.payload_capacity(cap, payload_capacity))
    return cap
