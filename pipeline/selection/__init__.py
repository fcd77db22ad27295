"""Actuator selection from performance points (seed 001 §3): heuristic (§3.1, Fig. 7),
optimisation (§3.2, eq. 10–14) and their workspace forms (§3.4, eq. 18).

A :class:`Problem` is a robot, a batch of configurations q (N, n) [rad], performance points
p_i = (‖v̇‖ m/s², ‖ω̇‖ rad/s², ‖F‖ N, ‖M‖ N·m, ‖v‖ m/s, ‖ω‖ rad/s) and an aggregation ``mode``:

- ``single``  (N = 1): α_i is the point scale of :func:`pipeline.dce.points.point_scale` (eq. 11–12);
- ``average`` eq. (18): ᾱ_i = Σ_j w_j min(α_ij, ALPHA_CAP) / Σ_j w_j (α_ij = inf, "no row ever
  binds", is capped at :data:`ALPHA_CAP` so that one unbounded configuration cannot satisfy a point);
- ``all``     the strict mode: min_j α_ij (the point holds in every configuration).

A point is satisfied when its aggregate α_i ≥ 1. Every evaluation goes through
:func:`pipeline.dce.capability.evaluate` (batched; in workspace modes optionally as Dask tasks), so peak torque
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
  analytic constraint gradients (𝕋, 𝔸 through the reflected rotor inertia, speed–torque, ℂ
  eigenvalue derivatives; in average mode the implicit-function derivative of each
  configuration's α at its limiting row), checked against central finite differences; finite
  differences of the terms of mixed-velocity and payload points, and of all constraints
  (:func:`fd_jacobian`) for redundant arms and catalogues whose mass varies with torque. The
  optimum is local.

Modules: :mod:`.problem` (problem, parsing, evaluation), :mod:`.heuristic`, :mod:`.optimize`,
:mod:`.gradients` (derivatives of the point terms and scales in Υ), :mod:`.result` (the result
type and its reports).
"""

from pipeline.selection.heuristic import heuristic
from pipeline.selection.optimize import fd_jacobian, interpolated_set, kkt_check, optimize
from pipeline.selection.problem import (
    ALPHA_CAP,
    ALPHA_TOL,
    METHODS,
    MODES,
    UNITS,
    PointEval,
    PointsBatch,
    Problem,
    SelectionSettings,
    evaluate_points,
    gravity_need,
    parse_points_text,
    parse_selection_table,
    points_batch,
)
from pipeline.selection.result import SelectionResult, comparison_markdown, comparison_rows

__all__ = [
    "ALPHA_CAP",
    "ALPHA_TOL",
    "METHODS",
    "MODES",
    "UNITS",
    "PointEval",
    "PointsBatch",
    "Problem",
    "SelectionResult",
    "SelectionSettings",
    "comparison_markdown",
    "comparison_rows",
    "evaluate_points",
    "fd_jacobian",
    "gravity_need",
    "heuristic",
    "interpolated_set",
    "kkt_check",
    "optimize",
    "parse_points_text",
    "parse_selection_table",
    "points_batch",
]
