"""The datasets' schemas: every column with its Arrow type, SI unit and meaning.

The unit and description of each column travel in the Parquet field metadata (keys ``unit``,
``description``); the schema metadata carries ``dcmap.version``, ``dcmap.robot``,
``dcmap.fingerprint`` and ``dcmap.dataset``. The docs' dataset reference (docs/datasets.md) is generated from here
(``python -m pipeline schema``), so code, files and documentation agree.
"""

from __future__ import annotations

from dataclasses import dataclass

import pyarrow as pa

F64, I32, I64, STR, BOOL = pa.float64(), pa.int32(), pa.int64(), pa.string(), pa.bool_()
LF64, LI32 = pa.list_(pa.float64()), pa.list_(pa.int32())


@dataclass(frozen=True)
class Column:
    name: str
    type: pa.DataType
    unit: str
    description: str
    summary: bool = True  # kept with --columns summary

    def field(self) -> pa.Field:
        return pa.field(self.name, self.type, metadata={"unit": self.unit, "description": self.description})


def capability_columns(
    n: int, n_linear: int, levels=(), points=(), payload: bool = False, m: int | None = None
) -> list[Column]:
    """Columns of ``capability/``: one row per configuration × actuator set (``payload``: the
    config has a ``[payload_capacity]`` table).

    n joints, r = n_linear linear task rows, m task rows (None: m = n). For m < n (pipeline.dce.facets)
    the DCE list columns hold R rows (2 C(n, m - 1) facets, or 2n in "dce" mode) in place of 2n,
    and ``saturated_lin``, ``saturated_ang``, ``dce_row_actuator`` are added."""
    m = n if m is None else m
    ang = "rad/s^2" if m > n_linear else "-"
    cols = [
        Column("config_id", I64, "-", "row of the configuration grid (0-based)"),
        Column("actuator_set", STR, "-", "actuator set name (config [[actuator_sets]])"),
        *[Column(f"q{i}", F64, "rad", f"joint {i} angle") for i in range(1, n + 1)],
        Column("op_x", F64, "m", "operational point, world x"),
        Column("op_y", F64, "m", "operational point, world y"),
        Column("op_z", F64, "m", "operational point, world z"),
        Column("within_limits", BOOL, "-", "every joint angle within the URDF limits"),
        Column("singular", BOOL, "-", "Jacobian 1-norm condition number >= 1e8 (acceleration quantities are 0)"),
        Column(
            "cond_j",
            F64,
            "-",
            "1-norm condition number of J in SI units (mixes m and rad: a numerical flag, not a metric)",
        ),
        Column(
            "gravity_feasible",
            BOOL,
            "-",
            "the actuators can hold the arm at rest (qdd = 0: |G^-T g|_j < Y_bound,j) and every row of T > 0 "
            "(else capabilities 0; m < n: force and hold 0, the mode's accelerations may stay positive)",
        ),
        Column("acc_lin_max", F64, "m/s^2", "balanced linear acceleration |v'|_b at rest, angular acceleration 0"),
        Column(
            "acc_ang_max",
            F64,
            ang,
            "balanced angular acceleration |w'|_b at rest, linear acceleration 0 (null without angular task rows)",
        ),
        Column(
            "force_max",
            F64,
            "N",
            "balanced force |F| sustained at rest (qdd = 0: |G^-T (g + J_v^T F)|_j <= Y_bound,j), moment 0",
        ),
        Column(
            "moment_max",
            F64,
            "N*m",
            "balanced moment |M| sustained at rest (qdd = 0), force 0 (null without angular task rows)",
        ),
        Column("alpha_pct", F64, "%", "actuation efficiency (seed 000 eq. 12): useful / available torque-space volume"),
        Column("limiting_lin", I32, "-", "actuator (1-based) limiting acc_lin_max"),
        Column("limiting_lin_bound", STR, "-", "'upper' or 'lower' torque bound hit for acc_lin_max"),
        Column("limiting_ang", I32, "-", "actuator (1-based) limiting acc_ang_max"),
        Column("limiting_ang_bound", STR, "-", "'upper' or 'lower' torque bound hit for acc_ang_max"),
        Column("limiting_force", I32, "-", "actuator (1-based) limiting force_max"),
        Column("limiting_moment", I32, "-", "actuator (1-based) limiting moment_max"),
        Column("n_segments", I32, "-", "segments of the DCC at rest"),
    ]
    if m < n:
        i = next(k for k, c in enumerate(cols) if c.name == "alpha_pct")
        cols[i] = Column(
            "alpha_pct",
            F64,
            "%",
            "actuation efficiency: null, not defined with fewer task rows than joints (pipeline.dce.facets)",
        )
        i = next(k for k, c in enumerate(cols) if c.name == "alpha_pct")
        cols[i:i] = [
            Column(
                "force_max_moving",
                F64,
                "N",
                "balanced force |F| of the mode's DCE rows at rest, moment 0: the arm may accelerate in the null "
                "space while it pushes (exact mode: >= force_max)",
            ),
            Column(
                "moment_max_moving",
                F64,
                "N*m",
                "balanced moment |M| of the mode's DCE rows at rest, force 0 (null without angular task rows)",
            ),
        ]
        cols.insert(
            cols.index(next(c for c in cols if c.name == "n_segments")),
            Column(
                "saturated_lin",
                LI32,
                "-",
                "actuators at a torque bound on the facet limiting acc_lin_max, signed 1-based (+j upper, -j lower)",
            ),
        )
        cols.insert(
            cols.index(next(c for c in cols if c.name == "n_segments")),
            Column(
                "saturated_ang",
                LI32,
                "-",
                "actuators at a torque bound on the facet limiting acc_ang_max, signed 1-based",
            ),
        )
    for w, unit in (("worst_acc_lin", "-"), ("worst_acc_ang", "-"), ("worst_force", "-"), ("worst_moment", "-")):
        for ax in "xyz":
            cols.append(
                Column(
                    f"{w}_{ax}",
                    F64,
                    unit,
                    f"{w.replace('_', ' ')} direction (unit vector, world {ax}) saturating the limiting actuator",
                )
            )
    for lv in levels:
        cols.append(
            Column(
                f"acc_lin_max_{lv.tag}",
                F64,
                "m/s^2",
                f"|v'|_b at level {lv.tag} (vel_lin m/s, vel_ang rad/s, force N, moment N*m)",
            )
        )
        cols.append(Column(f"acc_ang_max_{lv.tag}", F64, ang, f"|w'|_b at level {lv.tag}"))
        cols.append(Column(f"limiting_lin_{lv.tag}", I32, "-", f"actuator (1-based) limiting |v'|_b at level {lv.tag}"))
    for lv in levels:
        cols.append(
            Column(
                f"speed_infeasible_{lv.tag}",
                BOOL,
                "-",
                f"at level {lv.tag} some joint's worst-case rotor speed exceeds its limit: the state is infeasible, "
                "capabilities 0",
            )
        )
    for p in points:
        cols.append(
            Column(
                f"point_{p.name}_scale",
                F64,
                "-",
                f"performance point {p.name}: largest scale alpha_i meeting the DCE (seed 001 eq. 11); inf if "
                "unbounded",
            )
        )
        cols.append(
            Column(f"point_{p.name}_satisfied", BOOL, "-", f"performance point {p.name}: scale >= 1 (seed 001 eq. 12)")
        )
        cols.append(
            Column(f"point_{p.name}_actuator", I32, "-", f"performance point {p.name}: limiting actuator (1-based)")
        )
        cols.append(
            Column(
                f"point_{p.name}_mixed_bound",
                BOOL,
                "-",
                f"performance point {p.name}: uses the conservative mixed-velocity Coriolis bound",
            )
        )
    if payload:
        cols += payload_columns(points, gap=m < n)
    lists = [
        Column(
            "dce_A",
            LF64,
            "N*m/(m/s^2) | N*m/(rad/s^2)",
            "A, 2n x 2 row-major: rows |E_v,i|, |E_w,i| (upper rows then lower rows)",
            False,
        ),
        Column("dce_F", LF64, "N*m/N | N*m/(N*m)", "F, 2n x 2 row-major: rows |calE_F,i|, |calE_M,i|", False),
        Column("dce_G", LF64, "N*m", "G, 2n: [G^-T g; -G^-T g] (motor side)", False),
        Column("dce_T", LF64, "N*m", "T, 2n: [Y_bound; Y_bound] - G", False),
        Column(
            "dce_C_v",
            LF64,
            "N*m/(m/s)^2",
            "C per unit |v|^2 (|w| = 0), 2n (seed 001 A.19-A.20); null when the map ran with --no-velocity",
            False,
        ),
        Column(
            "dce_C_w",
            LF64,
            "N*m/(rad/s)^2",
            "C per unit |w|^2 (|v| = 0), 2n (seed 001 A.21-A.22); null when the map ran with --no-velocity",
            False,
        ),
        Column(
            "speed_torque_v",
            LF64,
            "N*m/(m/s)",
            "torque capacity lost per unit |v| (linear speed-torque curve, worst direction), 2n",
            False,
        ),
        Column("speed_torque_w", LF64, "N*m/(rad/s)", "torque capacity lost per unit |w|, 2n", False),
        Column(
            "E",
            LF64,
            "N*m/(m/s^2) | N*m/(rad/s^2)",
            "E = G^-T A J^-1, n x n row-major (linear columns first)"
            if m == n
            else "the upper rows' normals nu (facets, or G^-T J^T Lambda in 'dce' mode), R/2 x m row-major",
            False,
        ),
        Column(
            "dcc_x", LF64, "m/s^2", "DCC vertices at rest, |v'| coordinates, from (0, |w'|_b) to (|v'|_b, 0)", False
        ),
        Column("dcc_y", LF64, "rad/s^2", "DCC vertices at rest, |w'| coordinates", False),
        Column("dcc_actuator", LI32, "-", "limiting actuator (1-based) of each DCC segment at rest", False),
        Column("fcc_x", LF64, "N", "force capability curve vertices, |F| coordinates", False),
        Column("fcc_y", LF64, "N*m", "force capability curve vertices, |M| coordinates", False),
    ]
    if m < n:
        lists = [
            Column(
                c.name,
                c.type,
                c.unit,
                c.description.replace("2n", "R")
                .replace("rows |E_v,i|, |E_w,i|", "rows |nu_lin|, |nu_ang| of the facet normals")
                .replace("rows |calE_F,i|, |calE_M,i|", "rows |(Lambda^-1 nu)_F|, |(Lambda^-1 nu)_M|")
                .replace("[G^-T g; -G^-T g] (motor side)", "[nu.J A^-1 g; -nu.J A^-1 g]")
                .replace("[Y_bound; Y_bound] - G", "h(nu) - G, h = sum_j |nu.k_j| Y_bound,j"),
                c.summary,
            )
            for c in lists
        ]
        lists.append(
            Column(
                "dce_row_actuator",
                LI32,
                "-",
                "limiting actuator of each DCE row, signed 1-based (+j upper, -j lower); 0: a repeated row, not a "
                "distinct facet",
                False,
            )
        )
    return cols + lists


def payload_columns(points=(), gap: bool = False) -> list[Column]:
    """The payload capacity columns (:mod:`pipeline.dce.payload`), null where no payload in [0, bound] works;
    ``gap`` (arms with m < n) adds ``payload_gap_<case>``."""
    body = "payload body of [payload_capacity] on top of [robot.payload]"
    cols = [
        Column(
            "payload_max_hold",
            F64,
            "kg",
            f"largest payload held at rest against gravity only (qdd = 0), |G^-T g(q, m)| <= Y_bound ({body}); the "
            "bound if it holds there",
        ),
        Column(
            "payload_min_hold",
            F64,
            "kg",
            "smallest payload held against gravity only (0 unless a payload is needed to balance a joint)",
        ),
        Column("payload_limiting_hold", I32, "-", "limiting actuator (1-based) at payload_max_hold; null at the bound"),
    ]
    gaps = []
    for name in ("hold", *(p.name for p in points)):
        gaps.append(
            Column(
                f"payload_gap_{name}",
                BOOL,
                "-",
                f"{name}: the feasible payloads found by the search are not one interval (payload_min/max_{name} "
                "then bound their hull); always false where the task rows fix the payload's acceleration",
            )
        )
    for p in points:
        cols.append(
            Column(
                f"payload_max_{p.name}",
                F64,
                "kg",
                f"performance point {p.name}: largest payload m with scale(m) >= 1 (m_max; the bound if it holds "
                "there)",
            )
        )
        cols.append(
            Column(
                f"payload_min_{p.name}",
                F64,
                "kg",
                f"performance point {p.name}: smallest such payload (m_min; 0 unless the point fails without payload)",
            )
        )
        cols.append(
            Column(
                f"payload_limiting_{p.name}",
                I32,
                "-",
                f"performance point {p.name}: limiting actuator (1-based) at payload_max_{p.name}; null at the bound",
            )
        )
    return cols + gaps if gap else cols


def dcc_columns() -> list[Column]:
    """Columns of ``dcc/``: one row per DCC segment (rest and every level)."""
    cols = [
        Column("config_id", I64, "-", "row of the configuration grid"),
        Column("actuator_set", STR, "-", "actuator set name"),
        Column(
            "level",
            STR,
            "-",
            "'rest' or the level tag v<m/s>_w<rad/s>_f<N>_m<N*m> (e.g. v0p1_w0_f0_m0: '.' written 'p')",
        ),
        Column("segment", I32, "-", "segment index along the curve, from the |w'| axis (0) to the |v'| axis"),
        Column("acc_lin_0", F64, "m/s^2", "segment start, |v'|"),
        Column("acc_ang_0", F64, "rad/s^2", "segment start, |w'|"),
        Column("acc_lin_1", F64, "m/s^2", "segment end, |v'|"),
        Column("acc_ang_1", F64, "rad/s^2", "segment end, |w'|"),
        Column("slope", F64, "(rad/s^2)/(m/s^2)", "m of the segment's line |w'| = m |v'| + c (-inf: vertical)"),
        Column("intercept", F64, "rad/s^2", "c of the segment's line (null: vertical)"),
        Column("actuator", I32, "-", "limiting actuator (1-based)"),
        Column("bound", STR, "-", "'upper' or 'lower' torque bound"),
    ]
    for w in ("dir_acc_lin", "dir_acc_ang"):
        for ax in "xyz":
            cols.append(
                Column(
                    f"{w}_{ax}",
                    F64,
                    "-",
                    f"worst-case {'linear' if 'lin' in w else 'angular'} acceleration direction along the segment "
                    f"(unit, world {ax})",
                )
            )
    return cols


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


def check_columns(n: int) -> list[Column]:
    """Columns of ``check/`` (``dcmap check``): one row per trajectory sample × actuator set, motor
    side where it says so (pipeline.dce.trajectory). Joint angles in rad (m for a prismatic joint)."""
    per_joint = [
        ("q", "rad", "joint {i} position (unwrapped on continuous joints)"),
        ("qd", "rad/s", "joint {i} velocity (given, or from the cubic spline of q)"),
        ("qdd", "rad/s^2", "joint {i} acceleration (given, or from the cubic spline of q)"),
        ("rotor_speed", "rad/s", "rotor speed of motor {i}, (G qd)_{i}"),
        ("torque", "N*m", "motor {i} torque needed, G^-T (RNEA + G^T J_m G qdd), motor side"),
        ("capacity", "N*m", "torque motor {i} can give at its rotor speed (speed-torque curve), motor side"),
        ("margin", "N*m", "capacity - |torque| of motor {i} (negative: infeasible)"),
        ("usage", "-", "|torque| / capacity of motor {i} (above 1: infeasible)"),
    ]
    cols = [
        Column("actuator_set", STR, "-", "actuator set name"),
        Column("sample", I64, "-", "trajectory sample (0-based row of the input)"),
        Column("t", F64, "s", "sample time"),
    ]
    for prefix, unit, text in per_joint:
        cols += [Column(f"{prefix}{i}", F64, unit, text.format(i=i)) for i in range(1, n + 1)]
    cols += [
        Column("feasible", BOOL, "-", "every usage <= 1 and every rotor and joint speed within its limit"),
        Column("speed_ok", BOOL, "-", "every rotor speed <= max_speed and joint speed <= the URDF limit"),
        Column("limiting_joint", I32, "-", "motor (1-based) of the largest usage at this sample"),
        Column("usage_max", F64, "-", "largest usage at this sample"),
        Column("vel_lin", F64, "m/s", "|v| of the operational point (null without linear task rows)"),
        Column("vel_ang", F64, "rad/s", "|w| of the operational point (null without angular task rows)"),
        Column("acc_lin", F64, "m/s^2", "|v'| = |(J qdd + J' qd)_lin| (null without linear task rows)"),
        Column("acc_ang", F64, "rad/s^2", "|w'| of the operational point (null without angular task rows)"),
        Column(
            "point_utilisation",
            F64,
            "-",
            "1/alpha_p of p = (|v'|, |w'|, 0, 0, |v|, |w|) at q (indicative: the DCE bound holds for every "
            "direction, so above 1 is possible for a feasible sample; null where J is singular)",
        ),
    ]
    return cols
