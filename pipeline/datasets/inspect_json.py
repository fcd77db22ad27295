"""Every intermediate of one configuration as a JSON-ready dict (``python -m pipeline inspect``).

Keys and units (SI): ``q`` rad; ``mass_matrix`` A incl. rotor inertia (kg·m²); ``gravity`` g (N·m,
joint side); ``jacobian`` J task rows (m/rad, rad/rad); ``transmission`` G; ``op_point`` m;
``actuators`` (peak_torque N·m, max_speed rad/s, rotor_inertia kg·m², mass kg, speed_torque); ``E``; ``dce``
(``A``, ``F``, ``G``, ``T``, ``C_v`` N·m/(m/s)², ``C_w`` N·m/(rad/s)², ``speed_torque_v``,
``speed_torque_w``: lists of rows). Those are a revolute arm's units. A prismatic joint's ``q`` is in
m and its ``gravity`` in N (``joint_units``: per joint ``q`` and ``gravity``), its entries of A in kg
(kg·m with a revolute joint) and its column of J in m/m, rad/m; the linear motor of a prismatic
joint (a diagonal G, :attr:`pipeline.model.robot.Robot.motor_units`) has peak_torque in N,
max_speed in m/s and rotor_inertia in kg (``actuators``: ``peak_torque_unit``, ``max_speed_unit``,
``rotor_inertia_unit``), and the DCE rows of that motor (row j and n + j of motor j) are in N where
the table says N·m; ``dcc`` (vertices [[‖v̇‖, ‖ω̇‖], ...], segments with
``x0 y0 x1 y1 m c actuator bound``); ``acc_lin_max`` m/s², ``acc_ang_max`` rad/s², ``force_max`` N,
``moment_max`` N·m, ``alpha_pct`` %, ``limiting_*`` (1-based), ``worst_case`` unit vectors,
``point`` (with ``--point``; its 7th field is a payload in kg), ``payload_capacity`` (kg; when the
config has a ``[payload_capacity]`` table: ``hold`` and ``point``, each with ``max``, ``min``,
``limiting``, ``method``). The names agree with the ``capability`` table's columns.

With m task rows and n joints, ``jacobian`` is m × n and ``mass_matrix`` n × n. For m < n
(pipeline.dce.facets) the ``dce`` rows are the R facet rows, ``E`` their R/2 upper normals
(R/2 × m), and ``redundancy`` (the mode), ``row_actuator`` (signed 1-based per row, 0 for a
repeated row), ``saturated_lin`` and ``saturated_ang`` are added; ``alpha_pct`` is null.
"""

from __future__ import annotations

import numpy as np

from pipeline.dce.capability import Capability
from pipeline.dce.facets import FacetDCE
from pipeline.dce.matrices import DCE
from pipeline.jsonio import number as _f
from pipeline.model.actuators import ActuatorSet
from pipeline.model.levels import PayloadCapacity


def _rows(M: np.ndarray) -> list:
    return [[_f(v) for v in row] for row in np.atleast_2d(M)]


def _vec(v: np.ndarray) -> list:
    return [_f(x) for x in v]


def _act(dce: DCE, row: int) -> int | None:
    """The 1-based actuator of DCE row ``row`` (None for -1: no row)."""
    return int(dce.actuator_of(np.array([row]))[0] + 1) if row >= 0 else None


def _static_act(dce: DCE, row: int) -> int | None:
    """As :func:`_act` for a force row at rest: the static rows, row mod n."""
    return int(dce.static.actuator_of(np.array([row]))[0] + 1) if row >= 0 else None


def inspect_dict(cap: Capability, payload: dict | None = None, settings: PayloadCapacity | None = None) -> dict:
    """The JSON document for configuration 0 of ``cap`` (``payload``: its
    :func:`pipeline.dce.payload.payload_capacity` under ``settings``)."""
    k = 0
    d, dce, acc, fc = cap.dynamics, cap.dce, cap.acc, cap.force_curve
    out: dict[str, object] = {
        "units": "SI: m, rad, s, kg, N, N*m; torques motor side",
        "robot": cap.robot.name,
        "actuator_set": cap.actuators.name,
        "q": _vec(d.q[k]),
        "mass_matrix": _rows(d.mass_matrix[k]),
        "gravity": _vec(d.gravity[k]),
        "jacobian": _rows(d.jacobian[k]),
        "transmission": _rows(cap.robot.transmission),
        "op_point": _vec(d.op_point[k]),
        "joint_units": {
            "q": ["m" if p else "rad" for p in cap.robot.prismatic],
            "gravity": ["N" if p else "N*m" for p in cap.robot.prismatic],
        },
        "actuators": _actuators(cap.actuators, cap.robot.motor_units),
        "singular": bool(dce.singular[k]),
        "cond_j": _f(dce.cond_j[k]),
        "gravity_feasible": bool(dce.gravity_feasible[k]),
        "E": _rows(dce.E[k]),
        "dce": _dce_rows(cap, k),
        "dcc": _dcc(cap, k),
        "acc_lin_max": _f(acc.x_intercept[k]),
        "acc_ang_max": _f(acc.y_intercept[k]),
        "force_max": _f(fc.x_intercept[k]),
        "moment_max": _f(fc.y_intercept[k]),
        "alpha_pct": _f(cap.alpha_pct[k]),
        "limiting_lin": _act(dce, int(acc.x_row[k])),
        "limiting_ang": _act(dce, int(acc.y_row[k])),
        "limiting_force": _static_act(dce, int(fc.x_row[k])),
        "limiting_moment": _static_act(dce, int(fc.y_row[k])),
        "worst_case": {name: _vec(v[k]) for name, v in cap.worst.items()},
    }
    if cap.robot.redundant:
        out.update(_redundant(cap, k))
    if cap.points:
        p, res = cap.points[0], cap.point_results[0]
        out["point"] = {
            "values": _vec(p.values),
            "scale": _f(res.scale[k]),
            "satisfied": bool(res.satisfied[k]),
            "actuator": _act(dce, int(res.row[k])),
            "mixed_bound": p.mixed_velocity,
            "payload": _f(p.payload),
        }
    if payload is not None:
        assert settings is not None  # the payload capacity is computed under settings
        out["payload_capacity"] = _payload(payload, settings, k=k, redundant=cap.robot.redundant)
    return out


def _actuators(acts: ActuatorSet, units: tuple[tuple[str, str], ...]) -> dict[str, object]:
    """The actuator set's names and parameters (peak_torque N·m or N, max_speed rad/s or m/s,
    rotor_inertia kg·m² or kg, as ``units`` says per motor; mass kg)."""
    return {
        "names": acts.names,
        "peak_torque_unit": [u[0] for u in units],
        "max_speed_unit": [u[1] for u in units],
        "rotor_inertia_unit": ["kg" if u[0] == "N" else "kg*m^2" for u in units],
        "peak_torque": _vec(acts.peak_torque),
        "max_speed": _vec(acts.max_speed),
        "rotor_inertia": _vec(acts.rotor_inertia),
        "mass": _vec(acts.mass),
        "speed_torque": [a.speed_torque for a in acts.actuators],
    }


def _dce_rows(cap: Capability, k: int) -> dict[str, object]:
    """The DCE's A, F, G, T, C_v, C_w and speed-torque rows of configuration ``k``."""
    dce = cap.dce
    return {
        "A": _rows(dce.A[k]),
        "F": _rows(dce.F[k]),
        "G": _vec(dce.G[k]),
        "T": _vec(dce.T[k]),
        "C_v": _vec(cap.C_v[k]) if cap.C_v is not None else None,
        "C_w": _vec(cap.C_w[k]) if cap.C_w is not None else None,
        "speed_torque_v": _vec(cap.S_v[k]),
        "speed_torque_w": _vec(cap.S_w[k]),
    }


def _dcc(cap: Capability, k: int) -> dict[str, object]:
    """The DCC at rest of configuration ``k``: vertices [[|v'| m/s², |w'| rad/s²], ...] and segments."""
    acc, dce = cap.acc, cap.dce
    segs = []
    for s in range(int(acc.n_segments[k])):
        row = int(acc.seg_row[k, s])
        segs.append(
            {
                "x0": _f(acc.seg_x0[k, s]),
                "y0": _f(acc.seg_y0[k, s]),
                "x1": _f(acc.seg_x1[k, s]),
                "y1": _f(acc.seg_y1[k, s]),
                "m": _f(acc.seg_m[k, s]),
                "c": _f(acc.seg_c[k, s]),
                "actuator": _act(dce, row),
                "bound": "upper" if bool(dce.upper_of(np.array([row]))[0]) else "lower",
            }
        )
    nv = int(acc.n_vertices[k])
    return {"vertices": [[_f(x), _f(y)] for x, y in acc.vertices[k, :nv]], "segments": segs}


def _redundant(cap: Capability, k: int) -> dict[str, object]:
    """The keys added for m < n: the mode, each row's signed actuator, the saturated sets and the
    moving force/moment."""
    dce, acc = cap.dce, cap.acc
    assert isinstance(dce, FacetDCE)  # evaluate uses facet_dce for a redundant arm
    R = dce.T.shape[1]
    rows = np.arange(R)[None, :]
    signed = np.where(dce.upper_of(rows), 1, -1) * (dce.actuator_of(rows) + 1) * dce.valid[k : k + 1]
    out: dict[str, object] = {
        "redundancy": dce.mode,
        "row_actuator": [int(v) for v in signed[0]],
        "saturated_lin": dce.saturated_of(acc.x_row[k : k + 1])[0],
        "saturated_ang": dce.saturated_of(acc.y_row[k : k + 1])[0],
    }
    if cap.force_curve_moving is not None:
        out["force_max_moving"] = _f(cap.force_curve_moving.x_intercept[k])
        out["moment_max_moving"] = _f(cap.force_curve_moving.y_intercept[k])
    return out


def _payload(payload: dict, settings: PayloadCapacity, *, k: int, redundant: bool) -> dict[str, object]:
    """The payload capacity [kg] of hold and the point under ``settings`` (its bound, tolerance and geometry)."""
    g = settings.geometry
    doc: dict[str, object] = {
        "units": "kg",
        "bound": _f(settings.bound),
        "tolerance": _f(settings.tolerance),
        "com": _vec(np.asarray(g.com)),
        "inertia_per_kg": _vec(np.asarray(g.inertia_per_kg)),
    }
    for name, iv in payload.items():
        entry: dict[str, object] = {
            "max": _f(iv.m_max[k]),
            "min": _f(iv.m_min[k]),
            "limiting": int(iv.actuator[k]) + 1 if iv.actuator is not None and iv.actuator[k] >= 0 else None,
            "method": iv.method,
        }
        if iv.gap is not None and redundant:
            entry["gap"] = bool(iv.gap[k])
        doc[name] = entry
    return doc
