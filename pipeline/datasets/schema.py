"""The datasets' column spec: every column once, with its Arrow type, SI unit, meaning, source and conditions.

:data:`CAPABILITY` and :data:`DCC` are the spec. Each :class:`Spec` names one column (a template
where it repeats over joints, axes, levels, points or payload cases), the result field it is read
from (``source``, built by :mod:`pipeline.datasets.tables`) and when it is present (``when``,
``full``). :func:`capability_columns` and :func:`dcc_columns` expand the spec for one robot and
config; the table builders, ``verify``, the ``schema`` command and the README's tables read them,
so code, files and documentation agree.

The unit and description of each column travel in the Parquet field metadata (keys ``unit``,
``description``); the schema metadata carries ``dcmap.version``, ``dcmap.robot``,
``dcmap.fingerprint`` and ``dcmap.dataset``. The docs' dataset reference (docs/datasets.md) is generated from here
(``python -m pipeline schema``), so code, files and documentation agree.
"""

from __future__ import annotations

import functools
import re
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import pyarrow as pa

if TYPE_CHECKING:
    from pipeline.model.levels import Level, PerformancePoint
    from pipeline.model.robot import Robot

F64, I32, I64, STR, BOOL = pa.float64(), pa.int32(), pa.int64(), pa.string(), pa.bool_()
LF64, LI32 = pa.list_(pa.float64()), pa.list_(pa.int32())


@dataclass(frozen=True)
class Column:
    """One concrete column: what a Parquet field carries (name, type, unit, description), whether
    ``--columns summary`` keeps it, and (for spec'd datasets) the spec source and expansion key
    the table builder reads it with."""

    name: str
    type: pa.DataType
    unit: str
    description: str
    summary: bool = True  # kept with --columns summary
    source: str = field(default="", compare=False)
    key: Any = field(default=None, compare=False)

    def field(self) -> pa.Field:
        return pa.field(self.name, self.type, metadata={"unit": self.unit, "description": self.description})


#: Expansion dimensions of a templated name: the placeholder each fills.
OVER = {
    "joint": "{i}",
    "axis": "{ax}",
    "quaternion": "{ax}",
    "level": "{tag}",
    "point": "{p}",
    "case": "{case}",
    "aggregate": "{a}",
}
#: Presence conditions: ``always``; ``m<n`` (redundant or task-reduced arms, pipeline.dce.facets);
#: ``payload`` (the config has [payload_capacity]); ``payload m<n`` (both).
WHEN = ("always", "m<n", "payload", "payload m<n")


@dataclass(frozen=True)
class Symbol:
    """A quantity's display symbol in three notations: ``plain`` (ASCII: the CLI, logs),
    ``unicode`` (the report, recordings) and ``latex`` (matplotlib mathtext: the figures). Each
    may hold the placeholder of its spec's ``over`` ({p}: a point name)."""

    plain: str
    unicode: str
    latex: str

    def fill(self, subs: dict[str, str]) -> Symbol:
        return Symbol(_fill(self.plain, subs), _fill(self.unicode, subs), _fill(self.latex, subs))


@dataclass(frozen=True)
class Spec:
    """One column of the spec.

    ``name`` holds the placeholder of ``over`` ({i} joint 1..n, {ax} x/y/z, {tag} level tag, {p}
    point name, {case} payload case: ``hold`` then the points), and ``description`` may too.
    ``source`` is the result field it is read from (``Capability.acc.x_intercept``: the code's name
    of the quantity). ``full``: only with ``--columns full``. ``redundant``: the description for
    m < n where it differs. ``angular_unit``: the unit is ``-`` without angular task rows.
    ``entity``: the Rerun entity leaf where the recording names it differently. ``null``: when the
    value is null. ``position_only``: the description for a position-only task grid where it differs.
    ``prismatic_unit``: the column's unit for a linear joint or motor where it differs from
    ``unit`` (``q{i}``: m, not rad; ``torque{i}``: N, not N*m). Which flags say "linear" is
    ``motor``: False, the joint's (:attr:`Conditions.prismatic`, joint side: q, qd, qdd); True,
    its motor's (:attr:`Conditions.linear_motors`, motor side: torques, rotor speeds, the DCE rows).
    A column of one joint or motor (``over="joint"``) takes the unit of its kind; a column holding
    every joint or motor (a list of the motors' rows, the path parameter) takes
    :func:`mixed_unit` of the kinds present.
    ``unit`` may hold ``{unit}`` (filled by the ``aggregate`` expansion). ``symbol``: how the CLI,
    the report and the figures show the quantity (:func:`symbol_of`)."""

    name: str
    type: pa.DataType
    unit: str
    description: str
    source: str
    over: str = ""
    when: str = "always"
    full: bool = False
    redundant: str = ""
    angular_unit: bool = False
    entity: str = ""
    null: str = ""
    position_only: str = ""
    symbol: Symbol | None = None
    prismatic_unit: str = ""
    motor: bool = False


@dataclass(frozen=True)
class Group:
    """Specs expanded together over one dimension, interleaved (level 1's columns, then level 2's)."""

    over: str
    specs: tuple[Spec, ...]


_WORST = "{w} direction (unit vector, world {ax}) saturating the limiting actuator"
_NO_ANG = "null without angular task rows"
_NO_VEL = "null when the map ran with --no-velocity"

CAPABILITY: tuple[Spec | Group, ...] = (
    Spec("config_id", I64, "-", "row of the configuration grid (0-based)", "config_ids"),
    Spec("actuator_set", STR, "-", "actuator set name (config [[actuator_sets]])", "Capability.actuators.name"),
    Spec(
        "q{i}",
        F64,
        "rad",
        "joint {i} position: an angle, or a displacement (m) for a prismatic joint",
        "Capability.dynamics.q",
        over="joint",
        prismatic_unit="m",
    ),
    Spec("op_{ax}", F64, "m", "operational point, world {ax}", "Capability.dynamics.op_point", over="axis"),
    Spec("within_limits", BOOL, "-", "every joint angle within the URDF limits", "Grid.within_limits"),
    Spec(
        "singular",
        BOOL,
        "-",
        "Jacobian 1-norm condition number >= 1e8 (acceleration quantities are 0)",
        "Capability.dce.singular",
    ),
    Spec(
        "cond_j",
        F64,
        "-",
        "1-norm condition number of J in SI units (mixes m and rad: a numerical flag, not a metric)",
        "Capability.dce.cond_j",
    ),
    Spec(
        "gravity_feasible",
        BOOL,
        "-",
        "the actuators can hold the arm at rest (qdd = 0: |G^-T g|_j < Y_bound,j) and every row of T > 0 "
        "(else capabilities 0; m < n: force and hold 0, the mode's accelerations may stay positive)",
        "Capability.dce.gravity_feasible",
    ),
    Spec(
        "acc_lin_max",
        F64,
        "m/s^2",
        "balanced linear acceleration |v'|_b at rest, angular acceleration 0",
        "Capability.acc.x_intercept",
        entity="acc_lin_b",
        symbol=Symbol("|v'|_b", "‖v̇‖_b", r"$\|\dot{v}\|_b$"),
    ),
    Spec(
        "acc_ang_max",
        F64,
        "rad/s^2",
        f"balanced angular acceleration |w'|_b at rest, linear acceleration 0 ({_NO_ANG})",
        "Capability.acc.y_intercept",
        angular_unit=True,
        entity="acc_ang_b",
        null="no angular task rows",
        symbol=Symbol("|w'|_b", "‖ω̇‖_b", r"$\|\dot{\omega}\|_b$"),
    ),
    Spec(
        "force_max",
        F64,
        "N",
        "balanced force |F| sustained at rest (qdd = 0: |G^-T (g + J_v^T F)|_j <= Y_bound,j), moment 0",
        "Capability.force_curve.x_intercept",
        symbol=Symbol("|F|_b", "‖F‖_b", r"$\|F\|_b$"),
    ),
    Spec(
        "moment_max",
        F64,
        "N*m",
        f"balanced moment |M| sustained at rest (qdd = 0), force 0 ({_NO_ANG})",
        "Capability.force_curve.y_intercept",
        null="no angular task rows",
        symbol=Symbol("|M|_b", "‖M‖_b", r"$\|M\|_b$"),
    ),
    Spec(
        "force_max_moving",
        F64,
        "N",
        "balanced force |F| of the mode's DCE rows at rest, moment 0: the arm may accelerate in the null "
        "space while it pushes (exact mode: >= force_max)",
        "Capability.force_curve_moving.x_intercept",
        when="m<n",
    ),
    Spec(
        "moment_max_moving",
        F64,
        "N*m",
        f"balanced moment |M| of the mode's DCE rows at rest, force 0 ({_NO_ANG})",
        "Capability.force_curve_moving.y_intercept",
        when="m<n",
    ),
    Spec(
        "alpha_pct",
        F64,
        "%",
        "actuation efficiency (seed 000 eq. 12): useful / available torque-space volume",
        "Capability.alpha_pct",
        redundant="actuation efficiency: null, not defined with fewer task rows than joints (pipeline.dce.facets)",
        entity="alpha_pct",
        null="m < n",
        symbol=Symbol("alpha", "α", r"$\alpha$"),
    ),
    Spec("limiting_lin", I32, "-", "actuator (1-based) limiting acc_lin_max", "Capability.acc.x_row"),
    Spec(
        "limiting_lin_bound",
        STR,
        "-",
        "'upper' or 'lower' torque bound hit for acc_lin_max",
        "Capability.acc.x_row:bound",
    ),
    Spec("limiting_ang", I32, "-", "actuator (1-based) limiting acc_ang_max", "Capability.acc.y_row"),
    Spec(
        "limiting_ang_bound",
        STR,
        "-",
        "'upper' or 'lower' torque bound hit for acc_ang_max",
        "Capability.acc.y_row:bound",
    ),
    Spec("limiting_force", I32, "-", "actuator (1-based) limiting force_max", "Capability.force_curve.x_row"),
    Spec("limiting_moment", I32, "-", "actuator (1-based) limiting moment_max", "Capability.force_curve.y_row"),
    Spec(
        "saturated_lin",
        LI32,
        "-",
        "actuators at a torque bound on the facet limiting acc_lin_max, signed 1-based (+j upper, -j lower)",
        "FacetDCE.saturated_of(acc.x_row)",
        when="m<n",
    ),
    Spec(
        "saturated_ang",
        LI32,
        "-",
        "actuators at a torque bound on the facet limiting acc_ang_max, signed 1-based",
        "FacetDCE.saturated_of(acc.y_row)",
        when="m<n",
    ),
    Spec("n_segments", I32, "-", "segments of the DCC at rest", "Capability.acc.n_segments"),
    *(
        Spec(f"{w}_{{ax}}", F64, "-", _WORST.replace("{w}", w.replace("_", " ")), f"Capability.worst[{w}]", over="axis")
        for w in ("worst_acc_lin", "worst_acc_ang", "worst_force", "worst_moment")
    ),
    Group(
        "level",
        (
            Spec(
                "acc_lin_max_{tag}",
                F64,
                "m/s^2",
                "|v'|_b at level {tag} (vel_lin m/s, vel_ang rad/s, force N, moment N*m)",
                "Capability.level_curves[k].x_intercept",
            ),
            Spec(
                "acc_ang_max_{tag}",
                F64,
                "rad/s^2",
                "|w'|_b at level {tag}",
                "Capability.level_curves[k].y_intercept",
                angular_unit=True,
            ),
            Spec(
                "limiting_lin_{tag}",
                I32,
                "-",
                "actuator (1-based) limiting |v'|_b at level {tag}",
                "Capability.level_curves[k].x_row",
            ),
        ),
    ),
    Spec(
        "speed_infeasible_{tag}",
        BOOL,
        "-",
        "at level {tag} some joint's worst-case rotor speed exceeds its limit: the state is infeasible, capabilities 0",
        "Capability.level_speed_infeasible[k]",
        over="level",
    ),
    Group(
        "point",
        (
            Spec(
                "point_{p}_scale",
                F64,
                "-",
                "performance point {p}: largest scale alpha_i meeting the DCE (seed 001 eq. 11); inf if unbounded",
                "Capability.point_results[k].scale",
                symbol=Symbol("scale of point {p}", "scale of point {p}", "scale of point {p}"),
            ),
            Spec(
                "point_{p}_satisfied",
                BOOL,
                "-",
                "performance point {p}: scale >= 1 (seed 001 eq. 12)",
                "Capability.point_results[k].satisfied",
            ),
            Spec(
                "point_{p}_actuator",
                I32,
                "-",
                "performance point {p}: limiting actuator (1-based)",
                "Capability.point_results[k].row",
            ),
            Spec(
                "point_{p}_mixed_bound",
                BOOL,
                "-",
                "performance point {p}: uses the conservative mixed-velocity Coriolis bound",
                "PerformancePoint.mixed_velocity",
            ),
        ),
    ),
    Spec(
        "payload_max_hold",
        F64,
        "kg",
        "largest payload held at rest against gravity only (qdd = 0), |G^-T g(q, m)| <= Y_bound (payload body of "
        "[payload_capacity] on top of [robot.payload]); the bound if it holds there",
        "PayloadInterval[hold].m_max",
        when="payload",
        symbol=Symbol("m_max (hold)", "m_max (hold)", r"$m_{\max}$ (hold)"),
    ),
    Spec(
        "payload_min_hold",
        F64,
        "kg",
        "smallest payload held against gravity only (0 unless a payload is needed to balance a joint)",
        "PayloadInterval[hold].m_min",
        when="payload",
    ),
    Spec(
        "payload_limiting_hold",
        I32,
        "-",
        "limiting actuator (1-based) at payload_max_hold; null at the bound",
        "PayloadInterval[hold].actuator",
        when="payload",
    ),
    Group(
        "point",
        (
            Spec(
                "payload_max_{p}",
                F64,
                "kg",
                "performance point {p}: largest payload m with scale(m) >= 1 (m_max; the bound if it holds there)",
                "PayloadInterval[point].m_max",
                when="payload",
                symbol=Symbol("m_max ({p})", "m_max ({p})", r"$m_{\max}$ ({p})"),
            ),
            Spec(
                "payload_min_{p}",
                F64,
                "kg",
                "performance point {p}: smallest such payload (m_min; 0 unless the point fails without payload)",
                "PayloadInterval[point].m_min",
                when="payload",
            ),
            Spec(
                "payload_limiting_{p}",
                I32,
                "-",
                "performance point {p}: limiting actuator (1-based) at payload_max_{p}; null at the bound",
                "PayloadInterval[point].actuator",
                when="payload",
            ),
        ),
    ),
    Spec(
        "payload_gap_{case}",
        BOOL,
        "-",
        "{case}: the feasible payloads found by the search are not one interval (payload_min/max_{case} then "
        "bound their hull); always false where the task rows fix the payload's acceleration",
        "PayloadInterval[case].gap",
        over="case",
        when="payload m<n",
    ),
    Spec(
        "dce_A",
        LF64,
        "N*m/(m/s^2) | N*m/(rad/s^2)",
        "A, 2n x 2 row-major: rows |E_v,i|, |E_w,i| (upper rows then lower rows)",
        "Capability.dce.A",
        full=True,
        redundant="A, R x 2 row-major: rows |nu_lin|, |nu_ang| of the facet normals (upper rows then lower rows)",
        prismatic_unit="N/(m/s^2) | N/(rad/s^2)",
        motor=True,
    ),
    Spec(
        "dce_F",
        LF64,
        "N*m/N | N*m/(N*m)",
        "F, 2n x 2 row-major: rows |calE_F,i|, |calE_M,i|",
        "Capability.dce.F",
        full=True,
        redundant="F, R x 2 row-major: rows |(Lambda^-1 nu)_F|, |(Lambda^-1 nu)_M|",
        prismatic_unit="N/N | N/(N*m)",
        motor=True,
    ),
    Spec(
        "dce_G",
        LF64,
        "N*m",
        "G, 2n: [G^-T g; -G^-T g] (motor side)",
        "Capability.dce.G",
        full=True,
        redundant="G, R: [nu.J A^-1 g; -nu.J A^-1 g]",
        prismatic_unit="N",
        motor=True,
    ),
    Spec(
        "dce_T",
        LF64,
        "N*m",
        "T, 2n: [Y_bound; Y_bound] - G",
        "Capability.dce.T",
        full=True,
        redundant="T, R: h(nu) - G, h = sum_j |nu.k_j| Y_bound,j",
        prismatic_unit="N",
        motor=True,
    ),
    Spec(
        "dce_C_v",
        LF64,
        "N*m/(m/s)^2",
        f"C per unit |v|^2 (|w| = 0), 2n (seed 001 A.19-A.20); {_NO_VEL}",
        "Capability.C_v",
        full=True,
        redundant=f"C per unit |v|^2 (|w| = 0), R (seed 001 A.19-A.20); {_NO_VEL}",
        null="--no-velocity",
        prismatic_unit="N/(m/s)^2",
        motor=True,
    ),
    Spec(
        "dce_C_w",
        LF64,
        "N*m/(rad/s)^2",
        f"C per unit |w|^2 (|v| = 0), 2n (seed 001 A.21-A.22); {_NO_VEL}",
        "Capability.C_w",
        full=True,
        redundant=f"C per unit |w|^2 (|v| = 0), R (seed 001 A.21-A.22); {_NO_VEL}",
        null="--no-velocity",
        prismatic_unit="N/(rad/s)^2",
        motor=True,
    ),
    Spec(
        "speed_torque_v",
        LF64,
        "N*m/(m/s)",
        "torque capacity lost per unit |v| (linear speed-torque curve, worst direction), 2n",
        "Capability.S_v",
        full=True,
        redundant="torque capacity lost per unit |v| (linear speed-torque curve, worst direction), R",
        prismatic_unit="N/(m/s)",
        motor=True,
    ),
    Spec(
        "speed_torque_w",
        LF64,
        "N*m/(rad/s)",
        "torque capacity lost per unit |w|, 2n",
        "Capability.S_w",
        full=True,
        redundant="torque capacity lost per unit |w|, R",
        prismatic_unit="N/(rad/s)",
        motor=True,
    ),
    Spec(
        "E",
        LF64,
        "N*m/(m/s^2) | N*m/(rad/s^2)",
        "E = G^-T A J^-1, n x n row-major (linear columns first)",
        "Capability.dce.E",
        full=True,
        redundant="the upper rows' normals nu (facets, or G^-T J^T Lambda in 'dce' mode), R/2 x m row-major",
        prismatic_unit="N/(m/s^2) | N/(rad/s^2)",
        motor=True,
    ),
    Spec(
        "dcc_x",
        LF64,
        "m/s^2",
        "DCC vertices at rest, |v'| coordinates, from (0, |w'|_b) to (|v'|_b, 0)",
        "Capability.acc.vertices[..., 0]",
        full=True,
    ),
    Spec(
        "dcc_y", LF64, "rad/s^2", "DCC vertices at rest, |w'| coordinates", "Capability.acc.vertices[..., 1]", full=True
    ),
    Spec(
        "dcc_actuator",
        LI32,
        "-",
        "limiting actuator (1-based) of each DCC segment at rest",
        "Capability.acc.seg_row",
        full=True,
    ),
    Spec(
        "fcc_x",
        LF64,
        "N",
        "force capability curve vertices, |F| coordinates",
        "Capability.force_curve.vertices[..., 0]",
        full=True,
    ),
    Spec(
        "fcc_y",
        LF64,
        "N*m",
        "force capability curve vertices, |M| coordinates",
        "Capability.force_curve.vertices[..., 1]",
        full=True,
    ),
    Spec(
        "dce_row_actuator",
        LI32,
        "-",
        "limiting actuator of each DCE row, signed 1-based (+j upper, -j lower); 0: a repeated row, not a "
        "distinct facet",
        "FacetDCE.actuator_of/upper_of/valid",
        when="m<n",
        full=True,
    ),
    # --- collisions (issue 35, pipeline.dce.collision): null when the URDF has no collision geometry ---
    Spec(
        "collision_free",
        BOOL,
        "-",
        "proven clear: every checked pair (self pairs, scene objects) farther apart than the [scene] margin, on "
        "convex hulls or exact shapes; null: collisions not checked (no collision geometry)",
        "Collisions.collision_free",
        null="collisions not checked",
    ),
    Spec(
        "colliding",
        BOOL,
        "-",
        'proven in contact: a pair of exact shapes (primitives, or meshes with meshes = "exact") within the '
        "margin; false with collision_free false: only convex hulls touch (proves nothing)",
        "Collisions.colliding",
        null="collisions not checked",
    ),
    Spec(
        "min_distance",
        F64,
        "m",
        "distance of the closest checked pair; signed (negative in penetration) for convex and primitive pairs, "
        "0 for overlapping exact meshes",
        "Collisions.min_distance",
        null="collisions not checked, or no pair to check",
    ),
    Spec(
        "closest_pair",
        STR,
        "-",
        'the closest checked pair, "a|b" (link names, or scene object names; floor: the [scene] floor)',
        "Collisions.closest_pair",
        null="collisions not checked, or no pair to check",
    ),
)

DCC: tuple[Spec | Group, ...] = (
    Spec("config_id", I64, "-", "row of the configuration grid", "config_ids"),
    Spec("actuator_set", STR, "-", "actuator set name", "Capability.actuators.name"),
    Spec(
        "level",
        STR,
        "-",
        "'rest' or the level tag v<m/s>_w<rad/s>_f<N>_m<N*m> (e.g. v0p1_w0_f0_m0: '.' written 'p')",
        "Level.tag",
    ),
    Spec(
        "segment",
        I32,
        "-",
        "segment index along the curve, from the |w'| axis (0) to the |v'| axis",
        "Curve.seg_row (position)",
    ),
    Spec("acc_lin_0", F64, "m/s^2", "segment start, |v'|", "Curve.seg_x0"),
    Spec("acc_ang_0", F64, "rad/s^2", "segment start, |w'|", "Curve.seg_y0"),
    Spec("acc_lin_1", F64, "m/s^2", "segment end, |v'|", "Curve.seg_x1"),
    Spec("acc_ang_1", F64, "rad/s^2", "segment end, |w'|", "Curve.seg_y1"),
    Spec(
        "slope", F64, "(rad/s^2)/(m/s^2)", "m of the segment's line |w'| = m |v'| + c (-inf: vertical)", "Curve.seg_m"
    ),
    Spec("intercept", F64, "rad/s^2", "c of the segment's line (null: vertical)", "Curve.seg_c"),
    Spec("actuator", I32, "-", "limiting actuator (1-based)", "Curve.seg_row:actuator"),
    Spec("bound", STR, "-", "'upper' or 'lower' torque bound", "Curve.seg_row:bound"),
    *(
        Spec(
            f"{w}_{{ax}}",
            F64,
            "-",
            f"worst-case {kind} acceleration direction along the segment (unit, world {{ax}})",
            f"worst_direction({kind})",
            over="axis",
        )
        for w, kind in (("dir_acc_lin", "linear"), ("dir_acc_ang", "angular"))
    ),
)


@dataclass(frozen=True)
class Conditions:
    """What a dataset's columns depend on: n joints, r linear and m task rows, the config's levels
    and points, whether it has [payload_capacity], whether the task grid is position-only, which
    joints are prismatic (n flags, :attr:`pipeline.model.robot.Robot.prismatic`; empty: none) and
    which motors are linear (n flags, :attr:`pipeline.model.robot.Robot.linear_motors`: N and m/s,
    the motor of a prismatic joint through a diagonal G; empty: none). Empty flags leave every
    column in its revolute, rotary unit."""

    n: int
    n_linear: int
    m: int
    levels: Sequence[Any] = ()
    points: Sequence[Any] = ()
    payload: bool = False
    position_only: bool = False
    prismatic: tuple[bool, ...] = ()
    linear_motors: tuple[bool, ...] = ()

    def present(self, when: str) -> bool:
        return {
            "always": True,
            "m<n": self.m < self.n,
            "payload": self.payload,
            "payload m<n": self.payload and self.m < self.n,
        }[when]

    def values(self, over: str) -> list[tuple[Any, dict[str, str]]]:
        """(key, placeholder values) of each expansion of ``over``."""
        if over == "joint":
            return [(i, {"i": str(i + 1)}) for i in range(self.n)]
        if over in ("axis", "quaternion"):
            return [(i, {"ax": ax}) for i, ax in enumerate("xyz" if over == "axis" else "xyzw")]
        if over == "level":
            return [(k, {"tag": lv.tag}) for k, lv in enumerate(self.levels)]
        if over == "point":
            return [(k, {"p": p.name}) for k, p in enumerate(self.points)]
        if over == "case":
            return [(c, {"case": c}) for c in ("hold", *(p.name for p in self.points))]
        if over == "aggregate":
            return [
                ((a, stat), {"a": a, "unit": unit, "stat": stat})
                for a, unit in voxel_aggregates(self)
                for stat in ("min", "mean")
            ]
        return [(None, {})]


def _fill(text: str, subs: dict[str, str]) -> str:
    for k, v in subs.items():
        text = text.replace("{" + k + "}", v)
    return text


def _column(s: Spec, cond: Conditions, key: Any, subs: dict[str, str], over: str) -> Column:
    desc = s.redundant if (s.redundant and cond.m < cond.n) else s.description
    if s.position_only and cond.position_only:
        desc = s.position_only
    unit = "-" if (s.angular_unit and cond.m <= cond.n_linear) else _fill(s.unit, subs)
    if s.prismatic_unit:
        unit = _kind_unit(s, cond, key if over == "joint" else None, unit)
    return Column(_fill(s.name, subs), s.type, unit, _fill(desc, subs), not s.full, s.source, key)


def _kind_unit(s: Spec, cond: Conditions, joint: int | None, unit: str) -> str:
    """The unit of a column with a ``prismatic_unit`` (:class:`Spec`): that of joint (or motor)
    ``joint``'s kind, or, for a column holding every joint (``joint`` None), :func:`mixed_unit`."""
    flags = cond.linear_motors if s.motor else cond.prismatic
    if joint is None:
        return mixed_unit(unit, s.prismatic_unit, flags, "motor" if s.motor else "joint")
    return s.prismatic_unit if 0 <= joint < len(flags) and flags[joint] else unit


def mixed_unit(rotary: str, linear: str, flags: Sequence[bool], word: str = "joint") -> str:
    """The unit of a quantity held for every joint (or motor) of kinds ``flags`` (True: linear, a
    prismatic joint or its motor): ``rotary`` when none is linear, ``linear`` when all are, else
    both, each naming its joints (1-based), e.g. ``N*m (motors 1, 3); N (motor 2)``: never one
    unit that is wrong for some of them. In a list of DCE rows the rows of motor j (j and n + j;
    for m < n the facets whose limiting actuator, ``dce_row_actuator``, is j) are in motor j's unit."""
    lin = [i + 1 for i, f in enumerate(flags) if f]
    if not lin:
        return rotary
    rot = [i + 1 for i, f in enumerate(flags) if not f]
    if not rot:
        return linear

    def who(ix: list[int]) -> str:
        return f"{word}{'s' if len(ix) > 1 else ''} {', '.join(map(str, ix))}"

    return f"{rotary} ({who(rot)}); {linear} ({who(lin)})"


def expand(spec: Sequence[Spec | Group], cond: Conditions) -> Iterator[Column]:
    """The concrete columns of ``spec`` under ``cond``, in the dataset's order."""
    for item in spec:
        group = item if isinstance(item, Group) else Group(item.over, (item,))
        specs = [s for s in group.specs if cond.present(s.when)]
        for key, subs in cond.values(group.over):
            for s in specs:
                yield _column(s, cond, key, subs, group.over)


def capability_columns(
    n: int,
    n_linear: int,
    levels: Sequence[Level] = (),
    points: Sequence[PerformancePoint] = (),
    payload: bool = False,
    m: int | None = None,
    prismatic: Sequence[bool] = (),
    linear_motors: Sequence[bool] = (),
) -> list[Column]:
    """Columns of ``capability/``: one row per configuration × actuator set (``payload``: the
    config has a ``[payload_capacity]`` table), expanded from :data:`CAPABILITY`.

    n joints, r = n_linear linear task rows, m task rows (None: m = n). For m < n (pipeline.dce.facets)
    the DCE list columns hold R rows (2 C(n, m - 1) facets, or 2n in "dce" mode) in place of 2n,
    and ``saturated_lin``, ``saturated_ang``, ``dce_row_actuator`` are added. ``prismatic``: (n,)
    flags of the prismatic joints (:attr:`pipeline.model.robot.Robot.prismatic`), whose ``q{i}`` is
    in m; ``linear_motors``: (n,) flags of the linear motors
    (:attr:`pipeline.model.robot.Robot.linear_motors`), whose rows of the DCE list columns are in N
    (:func:`mixed_unit`)."""
    cond = Conditions(n, n_linear, n if m is None else m, tuple(levels), tuple(points), payload)
    cond = replace(cond, prismatic=tuple(prismatic), linear_motors=tuple(linear_motors))
    return list(expand(CAPABILITY, cond))


def arm_capability_columns(
    robot: Robot,
    levels: Sequence[Level] = (),
    points: Sequence[PerformancePoint] = (),
    *,
    payload: bool = False,
    summary: bool = False,
) -> list[Column]:
    """:func:`capability_columns` of ``robot``'s arm (its n, linear and task rows, prismatic
    joints and linear motors), the one way a map's writers and readers build them; ``summary``:
    only the summary columns (``map --columns summary``)."""
    cols = capability_columns(
        robot.n,
        robot.n_linear,
        levels,
        points,
        payload,
        m=robot.n_task,
        prismatic=robot.prismatic,
        linear_motors=robot.linear_motors,
    )
    return [c for c in cols if c.summary] if summary else cols


def dcc_columns() -> list[Column]:
    """Columns of ``dcc/``: one row per DCC segment (rest and every level), expanded from :data:`DCC`."""
    return list(expand(DCC, Conditions(0, 0, 0)))


def specs(spec: Sequence[Spec | Group]) -> list[Spec]:
    """The specs of ``spec``, groups flattened."""
    return [s for item in spec for s in (item.specs if isinstance(item, Group) else (item,))]


def names_markdown() -> str:
    """The table of a quantity's names: code (result field), column, Rerun entity leaf."""
    rows = ["| code (result field) | column | Rerun entity |", "|---|---|---|"]
    for s in specs(CAPABILITY):
        if s.entity:
            rows.append(f"| `{s.source}` | `{s.name}` | `{s.entity}` |")
    return "\n".join(rows) + "\n"


def arrow_schema(columns: list[Column], metadata: dict[str, str]) -> pa.Schema:
    return pa.schema([c.field() for c in columns], metadata=metadata)


def dataset_metadata(robot: str, dataset: str, fingerprint: str, **extra: str) -> dict[str, str]:
    """The schema metadata every dcmap Parquet file carries: package and schema versions, robot,
    dataset name, the fingerprint of the map it belongs to (or was built from) and the unit rule;
    ``extra`` adds dataset-specific keys (prefixed ``dcmap.``)."""
    from pipeline import SCHEMA_VERSION, __version__

    meta = {
        "dcmap.version": __version__,
        "dcmap.schema_version": str(SCHEMA_VERSION),
        "dcmap.robot": robot,
        "dcmap.dataset": dataset,
        "dcmap.fingerprint": fingerprint,
        "dcmap.units": "SI; per-column unit in field metadata 'unit'",
    }
    meta.update({f"dcmap.{k}": v for k, v in extra.items()})
    return meta


#: (column, unit, unit for a linear joint or motor, motor side?, meaning, source) of check/'s per-joint columns.
_PER_JOINT = (
    ("q", "rad", "m", False, "joint {i} position (unwrapped on continuous joints; m for a prismatic joint)",
     "Samples.q"),
    ("qd", "rad/s", "m/s", False,
     "joint {i} velocity (given, or from the cubic spline of q; m/s for a prismatic joint)", "Samples.qd"),
    ("qdd", "rad/s^2", "m/s^2", False,
     "joint {i} acceleration (given, or from the cubic spline of q; m/s^2 for a prismatic joint)", "Samples.qdd"),
    ("rotor_speed", "rad/s", "m/s", True,
     "rotor speed of motor {i}, (G qd)_{i} (m/s for a linear motor)", "SetCheck.rotor_speed"),
    ("torque", "N*m", "N", True,
     "motor {i} torque needed, G^-T (RNEA + G^T J_m G qdd), motor side (a force, N, for a linear motor)",
     "SetCheck.torque"),
    ("capacity", "N*m", "N", True,
     "torque (force, for a linear motor) motor {i} can give at its rotor speed (speed-torque curve), motor side",
     "SetCheck.capacity"),
    ("margin", "N*m", "N", True, "capacity - |torque| of motor {i} (negative: infeasible)", "SetCheck.margin"),
    ("usage", "-", "", True, "|torque| / capacity of motor {i} (above 1: infeasible)", "SetCheck.usage"),
)  # fmt: skip

#: (column, unit, quantity, the task rows it needs) of the operational point's motion in check/.
_TASK_MOTION = (
    ("vel_lin", "m/s", "|v| of the operational point", "linear"),
    ("vel_ang", "rad/s", "|w| of the operational point", "angular"),
    ("acc_lin", "m/s^2", "|v'| = |(J qdd + J' qd)_lin|", "linear"),
    ("acc_ang", "rad/s^2", "|w'| of the operational point", "angular"),
)

CHECK: tuple[Spec | Group, ...] = (
    Spec("actuator_set", STR, "-", "actuator set name", "SetCheck.actuators.name"),
    Spec("sample", I64, "-", "trajectory sample (0-based row of the input)", "sample index"),
    Spec("t", F64, "s", "sample time", "Samples.t"),
    *(
        Spec(f"{p}{{i}}", F64, unit, text, src, over="joint", prismatic_unit=lin, motor=motor)
        for p, unit, lin, motor, text, src in _PER_JOINT
    ),
    Spec(
        "feasible",
        BOOL,
        "-",
        "every usage <= 1 and every rotor and joint speed within its limit",
        "SetCheck.sample_feasible",
    ),
    Spec(
        "speed_ok",
        BOOL,
        "-",
        "every rotor speed <= max_speed and joint speed <= the URDF limit",
        "SetCheck.speed_ok",
    ),
    Spec("limiting_joint", I32, "-", "motor (1-based) of the largest usage at this sample", "SetCheck.limiting"),
    Spec("usage_max", F64, "-", "largest usage at this sample", "SetCheck.usage:max"),
    *(
        Spec(name, F64, unit, f"{text} (null without {rows} task rows)", f"TaskMotion.{name}")
        for name, unit, text, rows in _TASK_MOTION
    ),
    Spec(
        "point_utilisation",
        F64,
        "-",
        "1/alpha_p of p = (|v'|, |w'|, 0, 0, |v|, |w|) at q (indicative: the DCE bound holds for every "
        "direction, so above 1 is possible for a feasible sample; null where J is singular)",
        "SetCheck.point_utilisation",
    ),
)


def check_columns(n: int, prismatic: Sequence[bool] = (), linear_motors: Sequence[bool] = ()) -> list[Column]:
    """Columns of ``check/`` (``dcmap check``): one row per trajectory sample × actuator set, motor
    side where it says so (pipeline.dce.trajectory), expanded from :data:`CHECK`. Joint positions,
    velocities, accelerations in rad, rad/s, rad/s² (m, m/s, m/s² for the joints flagged in
    ``prismatic``, :attr:`pipeline.model.robot.Robot.prismatic`); rotor speeds, torques,
    capacities, margins in rad/s and N·m (m/s and N for the motors flagged in ``linear_motors``,
    :attr:`pipeline.model.robot.Robot.linear_motors`)."""
    cond = Conditions(n, 0, n, prismatic=tuple(prismatic), linear_motors=tuple(linear_motors))
    return list(expand(CHECK, cond))


#: The capability quantity that picks the best IK branch of a (voxel, orientation) (pipeline.datasets.taskspace).
BEST_BY = "acc_lin_max"

_QUAT = "target orientation quaternion {ax}"

TASKSPACE: tuple[Spec | Group, ...] = (
    Spec("pose_id", I64, "-", "target pose index: voxel_id * K + orientation_id", "pose_id"),
    Spec("voxel_id", I64, "-", "voxel of the target (grid box: (ix*ny + iy)*nz + iz; poses file: row)", "voxel_id"),
    Spec("orientation_id", I32, "-", "orientation of the target, 0..K-1", "orientation_id"),
    Spec("{ax}", F64, "m", "target position, base frame {ax}", "position", over="axis"),
    Spec(
        "q{ax}",
        F64,
        "-",
        f"{_QUAT} (unit quaternion, scalar last)",
        "quaternion",
        over="quaternion",
        position_only=f"{_QUAT} (null for a position-only task)",
    ),
    Spec("branch", I32, "-", "IK branch of the target, 0-based (null when not reached)", "Solutions.branch"),
    Spec(
        "reached",
        BOOL,
        "-",
        "FK(q) is the target within 1e-6 m and 1e-6 rad, q within the joint limits",
        "Solutions.branch:reached",
    ),
    Spec("pos_err_m", F64, "m", "|p_target - p(q)|", "Solutions.pos_err"),
    Spec(
        "rot_err_rad",
        F64,
        "rad",
        "rotation angle of R_target R(q)^T (null for a position-only task)",
        "Solutions.rot_err",
    ),
    Spec(
        "q{i}",
        F64,
        "rad",
        "joint {i} position of the solution (or best attempt): an angle, or m for a prismatic joint",
        "Solutions.q",
        over="joint",
        prismatic_unit="m",
    ),
    Spec(
        "config_id",
        I64,
        "-",
        "key into capability/ and dcc/: pose_id * B + branch (null when not reached)",
        "config_ids",
    ),
    # --- collisions (issue 35): reached means reached collision-free ---
    Spec(
        "collision_dropped",
        I32,
        "-",
        "IK branches of this target dropped as not proven collision-free (pipeline.dce.collision); null: "
        "collisions not checked",
        "collision_free_branches:dropped",
        null="collisions not checked",
    ),
)

VOXELS: tuple[Spec | Group, ...] = (
    Spec("voxel_id", I64, "-", "voxel (as in taskspace/)", "voxel_ids"),
    Spec("actuator_set", STR, "-", "actuator set name (config [[actuator_sets]])", "actuator_set"),
    Spec("{ax}", F64, "m", "voxel centre, base frame {ax}", "positions", over="axis"),
    Spec("n_orientations", I32, "-", "K, the orientations required at the voxel", "K"),
    Spec("reachable_orientations", I32, "-", "orientations with at least one IK branch", "reach"),
    Spec(
        "reachable_fraction",
        F64,
        "-",
        "reachable_orientations / K (unreachable ones count here only)",
        "reach / K",
    ),
    Spec(
        "best_config_id",
        I64,
        "-",
        f"config_id of the voxel's best solution (highest {BEST_BY} over its orientations' best branches)",
        "best branch config_id",
    ),
    Spec(
        "{a}_{stat}",
        F64,
        "{unit}",
        f"{{stat}} over the reachable orientations of the best branch's {{a}} (best = highest {BEST_BY}); "
        "null where none is reachable or the value is null at one of them",
        "best branch aggregate",
        over="aggregate",
    ),
)


def voxel_aggregates(cond: Conditions) -> list[tuple[str, str]]:
    """(capability column, unit) of the quantities ``voxels/`` aggregates: |v'|_b, |w'|_b (with
    angular task rows, m > r), |F|_b, alpha, each point's scale and, with [payload_capacity], m_max."""
    out = [("acc_lin_max", "m/s^2")]
    if cond.m > cond.n_linear:
        out.append(("acc_ang_max", "rad/s^2"))
    out += [("force_max", "N"), ("alpha_pct", "%")]
    out += [(f"point_{p.name}_scale", "-") for p in cond.points]
    if cond.payload:
        out += [(f"payload_max_{p.name}", "kg") for p in cond.points]
    return out


def taskspace_columns(n: int, position_only: bool, prismatic: Sequence[bool] = ()) -> list[Column]:
    """Columns of ``taskspace/`` (pipeline.datasets.taskspace): one row per (target pose, IK branch)
    of an n-joint arm, expanded from :data:`TASKSPACE` (``q{i}`` in m for the joints flagged in
    ``prismatic``)."""
    return list(expand(TASKSPACE, Conditions(n, 0, n, position_only=position_only, prismatic=tuple(prismatic))))


def voxel_columns(n_angular: int, points: Sequence[Any] = (), payload: bool = False) -> list[Column]:
    """Columns of ``voxels/`` (pipeline.datasets.taskspace): one row per voxel and actuator set,
    expanded from :data:`VOXELS` (``n_angular`` angular task rows)."""
    return list(expand(VOXELS, Conditions(0, 0, n_angular, points=tuple(points), payload=payload)))


#: (column, type, unit, meaning) of ``stats/payload-<set>.parquet`` (pipeline.jobs.stats.payload_summary).
_PAYLOAD_STATS = (
    ("actuator_set", STR, "-", "actuator set name"),
    ("column", STR, "-", "payload column of capability/ (payload_max_<case> = m_max, payload_min_<case>)"),
    ("n_configs", I64, "-", "configurations of the actuator set (rows of capability/)"),
    ("n_null", I64, "-", "configurations with no feasible payload (null): excluded from min, mean, max"),
    ("min", F64, "kg", "minimum over the workspace of the non-null values"),
    ("mean", F64, "kg", "mean (unweighted) over the workspace of the non-null values"),
    ("max", F64, "kg", "maximum over the workspace of the non-null values"),
)
PAYLOAD_STATS: tuple[Spec | Group, ...] = tuple(Spec(*row, f"payload_summary.{row[0]}") for row in _PAYLOAD_STATS)


def payload_stats_columns() -> list[Column]:
    """Columns of ``stats/payload-<set>.parquet``: one row per payload column of ``capability/``,
    expanded from :data:`PAYLOAD_STATS`."""
    return list(expand(PAYLOAD_STATS, Conditions(0, 0, 0)))


def schema_problems(schema: pa.Schema, columns: Sequence[Column], where: str) -> list[str]:
    """What differs between a part's Arrow ``schema`` and the documented ``columns`` (names and
    order, types, units), one line each, prefixed with ``where``; empty when they agree."""
    want = [(c.name, c.type, c.unit) for c in columns]
    got = [(f.name, f.type, (f.metadata or {}).get(b"unit", b"").decode(errors="replace")) for f in schema]
    if want == got:
        return []
    wn, gn = [w[0] for w in want], [g[0] for g in got]
    if wn != gn:
        missing = [n for n in wn if n not in gn]
        extra = [n for n in gn if n not in wn]
        if missing or extra:
            return [
                f"{where}: columns differ from the documented schema (missing {missing[:5]}, unexpected {extra[:5]})"
            ]
        return [f"{where}: columns are not in the documented order"]
    out = []
    for (n, wt, wu), (_, gt, gu) in zip(want, got):
        if wt != gt:
            out.append(f"{where}: column {n} has type {gt}, documented {wt}")
        elif wu != gu:
            out.append(f"{where}: column {n} has unit {gu!r}, documented {wu!r}")
    return out


# --- retime/ (dcmap retime: the time-optimal parameterization of a path, pipeline.dce.retime) ---

RETIME: tuple[Spec | Group, ...] = (
    Spec("actuator_set", STR, "-", "actuator set name", "Retime.actuators.name"),
    Spec("stage", I64, "-", "path stage (0-based)", "stage index"),
    Spec(
        "s",
        F64,
        "rad",
        "path parameter: joint-space arc length of the input path, ds = |dq| over every joint in SI values "
        "(with a prismatic joint the norm adds its m to the others' rad: s only orders the stages)",
        "Path.s",
        prismatic_unit="m",
    ),
    Spec("sd", F64, "rad/s", "path speed ds/dt", "Retime.sd", prismatic_unit="m/s"),
    Spec(
        "sdd",
        F64,
        "rad/s^2",
        "path acceleration d2s/dt2, constant over the stage to the next (last stage: see docs/retime.md)",
        "Retime.sdd",
        prismatic_unit="m/s^2",
    ),
    Spec(
        "sd_max",
        F64,
        "rad/s",
        "maximum velocity curve: the largest feasible ds/dt at this stage alone (linear speed-torque curves: "
        "under the final tangent lines)",
        "Retime.sd_max",
        prismatic_unit="m/s",
    ),
    Spec("t", F64, "s", "time of the retimed trajectory", "Retime.t"),
    Spec("t_input", F64, "s", "time of the input trajectory at this point of the path", "Path.t"),
    Spec(
        "q{i}", F64, "rad", "joint {i} position (m for a prismatic joint)", "Path.q", over="joint", prismatic_unit="m"
    ),
    Spec(
        "qd{i}",
        F64,
        "rad/s",
        "joint {i} velocity q' sd (m/s for a prismatic joint)",
        "Retime.qd",
        over="joint",
        prismatic_unit="m/s",
    ),
    Spec(
        "qdd{i}",
        F64,
        "rad/s^2",
        "joint {i} acceleration q' sdd + q'' sd^2 (m/s^2 for a prismatic joint)",
        "Retime.qdd",
        over="joint",
        prismatic_unit="m/s^2",
    ),
    Spec(
        "torque{i}",
        F64,
        "N*m",
        "motor {i} torque, G^-T (RNEA + G^T J_m G qdd), motor side (a force, N, for a linear motor)",
        "Retime.torque",
        over="joint",
        prismatic_unit="N",
        motor=True,
    ),
    Spec("usage{i}", F64, "-", "|torque| / capacity of motor {i} at its rotor speed", "Retime.usage", over="joint"),
    Spec(
        "active_kind",
        STR,
        "-",
        "the constraint on its limit at this stage: torque, motor speed, joint speed, acceleration (null: none; "
        "the stage runs at the speed a later stage allows)",
        "Retime.active_kind",
    ),
    Spec("active_joint", I32, "-", "joint (1-based) of the active constraint (null: none)", "Retime.active_joint"),
)


def retime_columns(n: int, prismatic: Sequence[bool] = (), linear_motors: Sequence[bool] = ()) -> list[Column]:
    """Columns of ``retime/`` (``dcmap retime``): one row per path stage, expanded from :data:`RETIME`
    (``q{i}``, ``qd{i}``, ``qdd{i}`` in m, m/s, m/s² for the joints flagged in ``prismatic``,
    ``torque{i}`` in N for the motors flagged in ``linear_motors``; ``s``, ``sd``, ``sdd``,
    ``sd_max`` in :func:`mixed_unit` of the joints)."""
    cond = Conditions(n, 0, n, prismatic=tuple(prismatic), linear_motors=tuple(linear_motors))
    return list(expand(RETIME, cond))


# --- place/ (dcmap place, pipeline.dce.place): one row per candidate base pose ---
PLACE: tuple[Spec | Group, ...] = (
    Spec("candidate", I64, "-", "candidate id (x slowest, then y, z, yaw)", "Placement.candidate"),
    Spec("base_x", F64, "m", "base frame origin x (world)", "Placement.bases:x"),
    Spec("base_y", F64, "m", "base frame origin y (world)", "Placement.bases:y"),
    Spec("base_z", F64, "m", "base frame origin z (world)", "Placement.bases:z"),
    Spec("base_yaw", F64, "rad", "base frame turn about world z", "Placement.bases:yaw"),
    Spec(
        "reached",
        F64,
        "-",
        "fraction of task poses with an IK branch within the joint limits (exact)",
        "Placement.reached",
    ),  # fmt: skip
    Spec(
        "margin",
        F64,
        "-",
        "min over the task poses of the best branch's margin: the point scale alpha of the row's point, "
        "m_max / m_req for a payload-only row, inf for a row without requirement; exact when verified, "
        "else an upper bound (the min over a subset of the poses)",
        "Placement.margin",
        null="reached < 1",
    ),
    Spec(
        "limiting_pose",
        I64,
        "-",
        "task row (0-based) of the margin, or the first unreached row",
        "Placement.limiting_pose",
        null="no pose limits (every row without requirement)",
    ),  # fmt: skip
    Spec(
        "limiting_actuator",
        I32,
        "-",
        "actuator (1-based) limiting the margin at the limiting pose",
        "Placement.limiting_actuator",
        null="reached < 1, or no torque bound binds",
    ),  # fmt: skip
    Spec(
        "verified",
        BOOL,
        "-",
        "margin from direct IK + DCE at every task pose (else the search's estimate; false where reached < 1)",
        "Placement.verified",
    ),  # fmt: skip
)


def place_columns() -> list[Column]:
    """Columns of ``place/`` (``dcmap place``), expanded from :data:`PLACE`."""
    return list(expand(PLACE, Conditions(1, 0, 1)))


# --- Display symbols (issue 33): each quantity's plain, Unicode and LaTeX symbol lives on its spec
# entry (``Spec.symbol``); the CLI, the report, the recordings and the figures read them here.

#: The headline quantities, in the order every summary shows them (α first: the seeds' headline).
HEADLINE = ("alpha_pct", "acc_lin_max", "acc_ang_max", "force_max", "moment_max")

NOTATIONS = ("plain", "unicode", "latex")


def _template(name: str) -> re.Pattern[str]:
    """A spec name with placeholders ({p}, {i}, ...) as a regex whose groups are the placeholders."""
    parts = re.split(r"\{(\w+)\}", name)
    rx = "".join(re.escape(x) if k % 2 == 0 else f"(?P<{x}>.+)" for k, x in enumerate(parts))
    return re.compile(f"^{rx}$")


@functools.cache
def _symbol_specs() -> tuple[tuple[re.Pattern[str], Spec], ...]:
    return tuple((_template(s.name), s) for s in specs(CAPABILITY) if s.symbol is not None)


def spec_of(column: str) -> Spec | None:
    """The spec entry of a concrete capability column with a symbol (``point_p1_scale`` matches
    ``point_{p}_scale``), or None."""
    for rx, s in _symbol_specs():
        if rx.match(column):
            return s
    return None


def symbol_of(column: str, notation: str = "plain") -> str:
    """The display symbol of a concrete capability column in ``notation`` (:data:`NOTATIONS`),
    placeholders filled; the column name itself when its spec has no symbol."""
    if notation not in NOTATIONS:
        from pipeline.errors import InputError

        raise InputError(f"unknown notation {notation!r}; expected one of {', '.join(NOTATIONS)}", "notation")
    for rx, s in _symbol_specs():
        m = rx.match(column)
        if m and s.symbol is not None:
            return str(getattr(s.symbol.fill(m.groupdict()), notation))
    return column


def unit_of(column: str) -> str:
    """The SI unit (ASCII, as in the Parquet metadata) of a concrete capability column with a
    symbol; ``-`` when unknown."""
    s = spec_of(column)
    return s.unit if s is not None else "-"


def unit_text(unit: str) -> str:
    """An ASCII unit as the report prints it: ``m/s^2`` -> ``m/s²``, ``N*m`` -> ``N·m``."""
    return unit.replace("^2", "²").replace("^3", "³").replace("*", "·")
