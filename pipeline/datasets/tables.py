"""Capability results -> Arrow tables (``capability/`` and ``dcc/`` rows), vectorised."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np
import pyarrow as pa

from pipeline.datasets.schema import arm_capability_columns, arrow_schema, check_columns, dcc_columns
from pipeline.dce.capability import Capability, worst_direction
from pipeline.dce.collision import Collisions
from pipeline.dce.curve import Curve
from pipeline.dce.facets import FacetDCE
from pipeline.dce.matrices import DCE, StaticRows
from pipeline.dce.payload import PayloadInterval
from pipeline.dce.trajectory import TrajectoryCheck


def _one_based(row: np.ndarray, dce: DCE | StaticRows) -> pa.Array:
    """Limiting rows (N,) -> 1-based actuators (row mod n, or the facet's limiting actuator)."""
    return pa.array((dce.actuator_of(row) + 1).astype(np.int32), mask=row < 0)


def _labels(labels: list[str], index: np.ndarray, mask: np.ndarray | None = None) -> pa.Array:
    """A string column labels[index] (null where ``mask``), built by Arrow's take: no Python
    string per row."""
    return pa.array(labels, pa.string()).take(pa.array(index.astype(np.int32), mask=mask))


def _constant(label: str, N: int) -> pa.Array:
    return _labels([label], np.zeros(N, dtype=np.int32))


def _bound(row: np.ndarray, dce: DCE) -> pa.Array:
    return _labels(["lower", "upper"], dce.upper_of(row).astype(np.int32), row < 0)


def _signed_lists(lists: list[list[int]]) -> pa.Array:
    return pa.array(lists, pa.list_(pa.int32()))


def _nullable(x: np.ndarray) -> pa.Array:
    """NaN means 'not applicable' (no angular task rows): written as null, never as NaN."""
    return pa.array(x, mask=np.isnan(x))


def _fixed_lists(M: np.ndarray) -> pa.Array:
    N = M.shape[0]
    flat = np.ascontiguousarray(M.reshape(N, -1))
    offsets = np.arange(0, flat.size + 1, flat.shape[1], dtype=np.int32)
    return pa.ListArray.from_arrays(pa.array(offsets), pa.array(flat.ravel()))


def _ragged(values: np.ndarray, counts: np.ndarray) -> pa.Array:
    """(N, K) padded values with per-row counts -> list array of the first counts[i] entries."""
    K = values.shape[1]
    keep = np.arange(K)[None, :] < counts[:, None]
    offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int32)
    return pa.ListArray.from_arrays(pa.array(offsets), pa.array(values[keep]))


@dataclass(frozen=True)
class _Rows:
    """What the ``capability/`` builders read: the result, its grid rows and payload intervals."""

    cap: Capability
    config_ids: np.ndarray
    within: np.ndarray
    payload: dict
    collisions: Collisions | None = None

    @property
    def N(self) -> int:
        return len(self.config_ids)

    @property
    def moving(self) -> Curve:
        assert self.cap.force_curve_moving is not None  # m < n: the mode's force curve
        return self.cap.force_curve_moving

    @property
    def facets(self) -> FacetDCE:
        assert isinstance(self.cap.dce, FacetDCE)  # m < n: evaluate uses facet_dce
        return self.cap.dce


def _point_payload(t: _Rows, k: int) -> PayloadInterval:
    return t.payload[t.cap.points[k].name]


def _vertices(curve: Curve, axis: int) -> pa.Array:
    nv = np.where(np.isnan(curve.vertices[..., 0]), 0, 1).sum(axis=1)
    v = curve.vertices[..., axis]
    return _ragged(v if axis == 0 else np.nan_to_num(v, nan=0.0), nv)


def _row_actuators(d: FacetDCE, N: int) -> pa.Array:
    R = d.T.shape[1]
    rows = np.broadcast_to(np.arange(R), (N, R))
    signed = np.where(d.upper_of(rows), 1, -1) * (d.actuator_of(rows) + 1) * d.valid
    return _fixed_lists(signed.astype(np.int32))


def _optional_lists(M: np.ndarray | None, N: int) -> pa.Array:
    """Velocity terms: null lists where they were not computed (--no-velocity)."""
    return _fixed_lists(M) if M is not None else pa.nulls(N, pa.list_(pa.float64()))


def _worst(w: str) -> Callable[[_Rows, int], pa.Array]:
    return lambda t, i: pa.array(t.cap.worst[w][:, i])


def _collision_column(k: str) -> Callable[[_Rows, Any], pa.Array]:
    """A collision column (:class:`pipeline.dce.collision.Collisions`), null where not checked."""
    types = {
        "collision_free": pa.bool_(),
        "colliding": pa.bool_(),
        "min_distance": pa.float64(),
        "closest_pair": pa.string(),
    }

    def build(t: _Rows, _: Any) -> pa.Array:
        c = t.collisions
        if c is None:
            return pa.nulls(t.N, types[k])
        if k == "closest_pair":
            return pa.array(c.pair_names(), pa.string())
        if k == "min_distance":
            return pa.array(c.min_distance, mask=~np.isfinite(c.min_distance))
        return pa.array(getattr(c, k))

    return build


#: source of :data:`pipeline.datasets.schema.CAPABILITY` -> builder (rows, expansion key) -> column.
CAPABILITY_BUILDERS: dict[str, Callable[[_Rows, Any], pa.Array]] = {
    "config_ids": lambda t, _: pa.array(t.config_ids, pa.int64()),
    "Capability.actuators.name": lambda t, _: _constant(t.cap.actuators.name, t.N),
    "Capability.dynamics.q": lambda t, i: pa.array(t.cap.dynamics.q[:, i]),
    "Capability.dynamics.op_point": lambda t, i: pa.array(t.cap.dynamics.op_point[:, i]),
    "Grid.within_limits": lambda t, _: pa.array(t.within),
    "Capability.dce.singular": lambda t, _: pa.array(t.cap.dce.singular),
    "Capability.dce.cond_j": lambda t, _: pa.array(
        np.where(np.isfinite(t.cap.dce.cond_j), t.cap.dce.cond_j, np.finfo(float).max)
    ),
    "Capability.dce.gravity_feasible": lambda t, _: pa.array(t.cap.dce.gravity_feasible),
    "Capability.acc.x_intercept": lambda t, _: _nullable(t.cap.acc.x_intercept),
    "Capability.acc.y_intercept": lambda t, _: _nullable(t.cap.acc.y_intercept),
    "Capability.force_curve.x_intercept": lambda t, _: _nullable(t.cap.force_curve.x_intercept),
    "Capability.force_curve.y_intercept": lambda t, _: _nullable(t.cap.force_curve.y_intercept),
    "Capability.force_curve_moving.x_intercept": lambda t, _: _nullable(t.moving.x_intercept),
    "Capability.force_curve_moving.y_intercept": lambda t, _: _nullable(t.moving.y_intercept),
    "Capability.alpha_pct": lambda t, _: _nullable(t.cap.alpha_pct),  # NaN (null) for m < n: not defined
    "Capability.acc.x_row": lambda t, _: _one_based(t.cap.acc.x_row, t.cap.dce),
    "Capability.acc.x_row:bound": lambda t, _: _bound(t.cap.acc.x_row, t.cap.dce),
    "Capability.acc.y_row": lambda t, _: _one_based(t.cap.acc.y_row, t.cap.dce),
    "Capability.acc.y_row:bound": lambda t, _: _bound(t.cap.acc.y_row, t.cap.dce),
    "Capability.force_curve.x_row": lambda t, _: _one_based(t.cap.force_curve.x_row, t.cap.dce.static),
    "Capability.force_curve.y_row": lambda t, _: _one_based(t.cap.force_curve.y_row, t.cap.dce.static),
    "FacetDCE.saturated_of(acc.x_row)": lambda t, _: _signed_lists(t.facets.saturated_of(t.cap.acc.x_row)),
    "FacetDCE.saturated_of(acc.y_row)": lambda t, _: _signed_lists(t.facets.saturated_of(t.cap.acc.y_row)),
    "Capability.acc.n_segments": lambda t, _: pa.array(t.cap.acc.n_segments.astype(np.int32)),
    **{f"Capability.worst[{w}]": _worst(w) for w in ("worst_acc_lin", "worst_acc_ang", "worst_force", "worst_moment")},
    "Capability.level_curves[k].x_intercept": lambda t, k: _nullable(t.cap.level_curves[k].x_intercept),
    "Capability.level_curves[k].y_intercept": lambda t, k: _nullable(t.cap.level_curves[k].y_intercept),
    "Capability.level_curves[k].x_row": lambda t, k: _one_based(t.cap.level_curves[k].x_row, t.cap.dce),
    "Capability.level_speed_infeasible[k]": lambda t, k: pa.array(t.cap.level_speed_infeasible[k]),
    "Capability.point_results[k].scale": lambda t, k: pa.array(t.cap.point_results[k].scale),
    "Capability.point_results[k].satisfied": lambda t, k: pa.array(t.cap.point_results[k].satisfied),
    "Capability.point_results[k].row": lambda t, k: _one_based(t.cap.point_results[k].row, t.cap.dce),
    "PerformancePoint.mixed_velocity": lambda t, k: pa.array(np.full(t.N, t.cap.points[k].mixed_velocity)),
    "PayloadInterval[hold].m_max": lambda t, _: _nullable(t.payload["hold"].m_max),
    "PayloadInterval[hold].m_min": lambda t, _: _nullable(t.payload["hold"].m_min),
    "PayloadInterval[hold].actuator": lambda t, _: _actuator(t.payload["hold"].actuator),
    "PayloadInterval[point].m_max": lambda t, k: _nullable(_point_payload(t, k).m_max),
    "PayloadInterval[point].m_min": lambda t, k: _nullable(_point_payload(t, k).m_min),
    "PayloadInterval[point].actuator": lambda t, k: _actuator(_point_payload(t, k).actuator),
    "PayloadInterval[case].gap": lambda t, case: pa.array(t.payload[case].gap),
    "Capability.dce.A": lambda t, _: _fixed_lists(t.cap.dce.A),
    "Capability.dce.F": lambda t, _: _fixed_lists(t.cap.dce.F),
    "Capability.dce.G": lambda t, _: _fixed_lists(t.cap.dce.G),
    "Capability.dce.T": lambda t, _: _fixed_lists(t.cap.dce.T),
    "Capability.C_v": lambda t, _: _optional_lists(t.cap.C_v, t.N),
    "Capability.C_w": lambda t, _: _optional_lists(t.cap.C_w, t.N),
    "Capability.S_v": lambda t, _: _fixed_lists(t.cap.S_v),
    "Capability.S_w": lambda t, _: _fixed_lists(t.cap.S_w),
    "Capability.dce.E": lambda t, _: _fixed_lists(t.cap.dce.E),
    "Capability.acc.vertices[..., 0]": lambda t, _: _vertices(t.cap.acc, 0),
    "Capability.acc.vertices[..., 1]": lambda t, _: _vertices(t.cap.acc, 1),
    "Capability.acc.seg_row": lambda t, _: _ragged(
        (t.cap.dce.actuator_of(t.cap.acc.seg_row) + 1).astype(np.int32), t.cap.acc.n_segments
    ),
    "Capability.force_curve.vertices[..., 0]": lambda t, _: _vertices(t.cap.force_curve, 0),
    "Capability.force_curve.vertices[..., 1]": lambda t, _: _vertices(t.cap.force_curve, 1),
    "FacetDCE.actuator_of/upper_of/valid": lambda t, _: _row_actuators(t.facets, t.N),
    **{
        f"Collisions.{k}": _collision_column(k) for k in ("collision_free", "colliding", "min_distance", "closest_pair")
    },
}


def _actuator(a: np.ndarray | None) -> pa.Array:
    """0-based actuators (-1: none) -> 1-based, null where none."""
    assert a is not None  # payload_capacity sets every interval's actuators
    return pa.array((a + 1).astype(np.int32), mask=a < 0)


def capability_table(
    cap: Capability,
    config_ids: np.ndarray,
    within: np.ndarray,
    metadata: dict,
    summary: bool = False,
    payload: dict | None = None,
    collisions: Collisions | None = None,
) -> pa.Table:
    """One row per configuration of ``cap``; the columns of :data:`pipeline.datasets.schema.CAPABILITY`
    (:func:`~pipeline.datasets.schema.capability_columns`), each built from its source by
    :data:`CAPABILITY_BUILDERS` (``payload``: :func:`pipeline.dce.payload.payload_capacity` of ``cap``)."""
    specs = arm_capability_columns(cap.robot, cap.levels, cap.points, payload=payload is not None, summary=summary)
    rows = _Rows(cap, config_ids, within, payload or {}, collisions)
    cols = [CAPABILITY_BUILDERS[c.source](rows, c.key) for c in specs]
    return pa.table(cols, schema=arrow_schema(specs, metadata))


def dcc_table(cap: Capability, config_ids: np.ndarray, metadata: dict) -> pa.Table:
    """One row per DCC segment, at rest and at every level of ``cap``; the columns of
    :data:`pipeline.datasets.schema.DCC`, each built from its source by :data:`DCC_BUILDERS`."""
    specs = dcc_columns()
    parts = [_Segments.of(cap, cap.acc, "rest", config_ids)]
    parts += [_Segments.of(cap, c, lv.tag, config_ids) for lv, c in zip(cap.levels, cap.level_curves)]
    cols = [pa.concat_arrays([DCC_BUILDERS[c.source](p, c.key) for p in parts]) for c in specs]
    return pa.table(cols, schema=arrow_schema(specs, metadata))


@dataclass(frozen=True)
class _Segments:
    """What the ``dcc/`` builders read: the valid segments of one curve (one level) of ``cap``."""

    cap: Capability
    curve: Curve
    level: str
    config_ids: np.ndarray
    valid: np.ndarray
    cfg: np.ndarray
    seg: np.ndarray

    @classmethod
    def of(cls, cap: Capability, curve: Curve, level: str, config_ids: np.ndarray) -> _Segments:
        valid = curve.seg_row >= 0
        cfg, seg = np.nonzero(valid)
        return cls(cap, curve, level, config_ids, valid, cfg, seg)

    def at(self, x: np.ndarray) -> np.ndarray:
        return x[self.valid]

    @cached_property
    def dir_lin(self) -> np.ndarray:
        """Worst-case linear acceleration direction along each segment, (S, 3)."""
        r, rows = self.cap.robot.n_linear, [k for k in self.cap.robot.task_rows if k < 3]
        return worst_direction(self.cap.dce.E, self.at(self.curve.seg_row), slice(0, r), rows, batch=self.cfg)

    @cached_property
    def dir_ang(self) -> np.ndarray:
        """Worst-case angular acceleration direction along each segment, (S, 3)."""
        r, m = self.cap.robot.n_linear, self.cap.robot.n_task
        rows = [k for k in self.cap.robot.task_rows if k >= 3]
        return worst_direction(self.cap.dce.E, self.at(self.curve.seg_row), slice(r, m), rows, batch=self.cfg)


#: source of :data:`pipeline.datasets.schema.DCC` -> builder (segments, expansion key) -> column.
DCC_BUILDERS: dict[str, Callable[[_Segments, Any], pa.Array]] = {
    "config_ids": lambda s, _: pa.array(s.config_ids[s.cfg], pa.int64()),
    "Capability.actuators.name": lambda s, _: _constant(s.cap.actuators.name, len(s.cfg)),
    "Level.tag": lambda s, _: _constant(s.level, len(s.cfg)),
    "Curve.seg_row (position)": lambda s, _: pa.array(s.seg.astype(np.int32)),
    "Curve.seg_x0": lambda s, _: pa.array(s.at(s.curve.seg_x0)),
    "Curve.seg_y0": lambda s, _: pa.array(s.at(s.curve.seg_y0)),
    "Curve.seg_x1": lambda s, _: pa.array(s.at(s.curve.seg_x1)),
    "Curve.seg_y1": lambda s, _: pa.array(s.at(s.curve.seg_y1)),
    "Curve.seg_m": lambda s, _: pa.array(s.at(s.curve.seg_m)),
    "Curve.seg_c": lambda s, _: _nullable(s.at(s.curve.seg_c)),
    "Curve.seg_row:actuator": lambda s, _: pa.array(
        (s.at(s.cap.dce.actuator_of(s.curve.seg_row)) + 1).astype(np.int32)
    ),
    "Curve.seg_row:bound": lambda s, _: _labels(
        ["lower", "upper"], s.at(s.cap.dce.upper_of(s.curve.seg_row)).astype(np.int32)
    ),
    "worst_direction(linear)": lambda s, i: pa.array(s.dir_lin[:, i]),
    "worst_direction(angular)": lambda s, i: pa.array(s.dir_ang[:, i]),
}


@dataclass(frozen=True)
class _CheckRows:
    """What the ``check/`` builders read: a :class:`pipeline.dce.trajectory.TrajectoryCheck` and one
    of its actuator sets."""

    res: Any
    c: Any  # the set's SetCheck

    @property
    def N(self) -> int:
        return len(self.res.samples.t)


def _per_joint(x: Callable[[_CheckRows], np.ndarray]) -> Callable[[_CheckRows, int], pa.Array]:
    return lambda t, i: pa.array(x(t)[:, i])


#: source of :data:`pipeline.datasets.schema.CHECK` -> builder (rows, expansion key) -> column.
CHECK_BUILDERS: dict[str, Callable[[_CheckRows, Any], pa.Array]] = {
    "SetCheck.actuators.name": lambda t, _: _constant(t.c.actuators.name, t.N),
    "sample index": lambda t, _: pa.array(np.arange(t.N), pa.int64()),
    "Samples.t": lambda t, _: pa.array(t.res.samples.t),
    "Samples.q": _per_joint(lambda t: t.res.samples.q),
    "Samples.qd": _per_joint(lambda t: t.res.samples.qd),
    "Samples.qdd": _per_joint(lambda t: t.res.samples.qdd),
    "SetCheck.rotor_speed": _per_joint(lambda t: t.c.rotor_speed),
    "SetCheck.torque": _per_joint(lambda t: t.c.torque),
    "SetCheck.capacity": _per_joint(lambda t: t.c.capacity),
    "SetCheck.margin": _per_joint(lambda t: t.c.margin),
    "SetCheck.usage": _per_joint(lambda t: t.c.usage),
    "SetCheck.sample_feasible": lambda t, _: pa.array(t.c.sample_feasible),
    "SetCheck.speed_ok": lambda t, _: pa.array(t.c.speed_ok),
    "SetCheck.limiting": lambda t, _: pa.array((t.c.limiting + 1).astype(np.int32)),
    "SetCheck.usage:max": lambda t, _: pa.array(t.c.usage.max(axis=1)),
    "TaskMotion.vel_lin": lambda t, _: _nullable(t.res.task.vel_lin),
    "TaskMotion.vel_ang": lambda t, _: _nullable(t.res.task.vel_ang),
    "TaskMotion.acc_lin": lambda t, _: _nullable(t.res.task.acc_lin),
    "TaskMotion.acc_ang": lambda t, _: _nullable(t.res.task.acc_ang),
    "SetCheck.point_utilisation": lambda t, _: _nullable(t.c.point_utilisation),
}


def check_table(res: TrajectoryCheck, actuator_set: int, metadata: dict | None = None) -> pa.Table:
    """The ``check`` rows of one actuator set (index into ``res.sets``) of a
    :class:`pipeline.dce.trajectory.TrajectoryCheck`; the columns of
    :data:`pipeline.datasets.schema.CHECK`, each built from its source by :data:`CHECK_BUILDERS`."""
    specs = check_columns(res.samples.q.shape[1], res.robot.prismatic, res.robot.linear_motors)
    rows = _CheckRows(res, res.sets[actuator_set])
    meta = {"dcmap.robot": res.robot.name, "dcmap.dataset": "check", **(metadata or {})}
    return pa.table([CHECK_BUILDERS[c.source](rows, c.key) for c in specs], schema=arrow_schema(specs, meta))


def capability_rows(cap: Capability, config_ids: np.ndarray | None = None, *, summary: bool = False) -> pa.Table:
    """The ``capability`` dataset's rows of one evaluated batch as a ``pyarrow.Table``: the same
    column names, types and units (Arrow field metadata ``unit``) as a map writes. ``config_ids``
    defaults to 0..N-1 (``pipeline.api.Capability.to_arrow``)."""
    q = cap.dynamics.q
    ids = np.arange(len(q)) if config_ids is None else np.asarray(config_ids)
    meta = {"dcmap.robot": cap.robot.name, "dcmap.dataset": "capability"}
    return capability_table(cap, ids, cap.robot.within_limits(q), meta, summary=summary, payload=cap.payload)


def check_rows(res: TrajectoryCheck) -> pa.Table:
    """The ``check`` dataset of a :class:`pipeline.dce.trajectory.TrajectoryCheck`: one row per
    sample × actuator set, units in the field metadata (``pipeline.api.TrajectoryCheck.to_arrow``)."""
    return pa.concat_tables([check_table(res, i) for i in range(len(res.sets))])
