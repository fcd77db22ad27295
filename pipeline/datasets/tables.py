"""Capability results -> Arrow tables (``capability/`` and ``dcc/`` rows), vectorised."""

from __future__ import annotations

import numpy as np
import pyarrow as pa

from pipeline.datasets.schema import arrow_schema, capability_columns, dcc_columns
from pipeline.dce.capability import Capability, worst_direction
from pipeline.dce.curve import Curve
from pipeline.dce.facets import FacetDCE


def _one_based(row: np.ndarray, dce) -> pa.Array:
    """Limiting rows (N,) -> 1-based actuators (row mod n, or the facet's limiting actuator)."""
    return pa.array((dce.actuator_of(row) + 1).astype(np.int32), mask=row < 0)


def _labels(labels: list[str], index: np.ndarray, mask: np.ndarray | None = None) -> pa.Array:
    """A string column labels[index] (null where ``mask``), built by Arrow's take: no Python
    string per row."""
    return pa.array(labels, pa.string()).take(pa.array(index.astype(np.int32), mask=mask))


def _constant(label: str, N: int) -> pa.Array:
    return _labels([label], np.zeros(N, dtype=np.int32))


def _bound(row: np.ndarray, dce) -> pa.Array:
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


def capability_table(
    cap: Capability,
    config_ids: np.ndarray,
    within: np.ndarray,
    metadata: dict,
    summary: bool = False,
    payload: dict | None = None,
) -> pa.Table:
    """One row per configuration of ``cap``; columns as :func:`pipeline.datasets.schema.capability_columns`
    (``payload``: :func:`pipeline.dce.payload.payload_capacity` of ``cap``)."""
    n, r, m = cap.n, cap.robot.n_linear, cap.robot.n_task
    N = len(config_ids)
    d, acc, fc = cap.dce, cap.acc, cap.force_curve
    cols: dict[str, pa.Array] = {
        "config_id": pa.array(config_ids, pa.int64()),
        "actuator_set": _constant(cap.actuators.name, N),
    }
    for i in range(n):
        cols[f"q{i + 1}"] = pa.array(cap.dynamics.q[:, i])
    for i, ax in enumerate("xyz"):
        cols[f"op_{ax}"] = pa.array(cap.dynamics.op_point[:, i])
    cols["within_limits"] = pa.array(within)
    cols["singular"] = pa.array(d.singular)
    cols["cond_j"] = pa.array(np.where(np.isfinite(d.cond_j), d.cond_j, np.finfo(float).max))
    cols["gravity_feasible"] = pa.array(d.gravity_feasible)
    cols["acc_lin_max"] = _nullable(acc.x_intercept)
    cols["acc_ang_max"] = _nullable(acc.y_intercept)
    cols["force_max"] = _nullable(fc.x_intercept)
    cols["moment_max"] = _nullable(fc.y_intercept)
    cols["alpha_pct"] = _nullable(cap.alpha_pct)  # NaN (null) for m < n: not defined
    cols["limiting_lin"] = _one_based(acc.x_row, d)
    cols["limiting_lin_bound"] = _bound(acc.x_row, d)
    cols["limiting_ang"] = _one_based(acc.y_row, d)
    cols["limiting_ang_bound"] = _bound(acc.y_row, d)
    cols["limiting_force"] = _one_based(fc.x_row, d.static)
    cols["limiting_moment"] = _one_based(fc.y_row, d.static)
    if cap.force_curve_moving is not None:  # m < n: the mode's force intercepts (null-space acceleration)
        cols["force_max_moving"] = _nullable(cap.force_curve_moving.x_intercept)
        cols["moment_max_moving"] = _nullable(cap.force_curve_moving.y_intercept)
    if m < n:  # the facet's saturated actuators (signed 1-based: +j upper, -j lower bound)
        assert isinstance(d, FacetDCE)  # m < n: evaluate uses facet_dce
        cols["saturated_lin"] = _signed_lists(d.saturated_of(acc.x_row))
        cols["saturated_ang"] = _signed_lists(d.saturated_of(acc.y_row))
    cols["n_segments"] = pa.array(acc.n_segments.astype(np.int32))
    for w, vec in cap.worst.items():
        for i, ax in enumerate("xyz"):
            cols[f"{w}_{ax}"] = pa.array(vec[:, i])
    for lv, c in zip(cap.levels, cap.level_curves):
        cols[f"acc_lin_max_{lv.tag}"] = _nullable(c.x_intercept)
        cols[f"acc_ang_max_{lv.tag}"] = _nullable(c.y_intercept)
        cols[f"limiting_lin_{lv.tag}"] = _one_based(c.x_row, d)
    for lv, out in zip(cap.levels, cap.level_speed_infeasible):
        cols[f"speed_infeasible_{lv.tag}"] = pa.array(out)
    for p, res in zip(cap.points, cap.point_results):
        cols[f"point_{p.name}_scale"] = pa.array(res.scale)
        cols[f"point_{p.name}_satisfied"] = pa.array(res.satisfied)
        cols[f"point_{p.name}_actuator"] = _one_based(res.row, d)
        cols[f"point_{p.name}_mixed_bound"] = pa.array(np.full(N, p.mixed_velocity))
    if payload is not None:
        for name, iv in payload.items():
            cols[f"payload_max_{name}"] = _nullable(iv.m_max)
            cols[f"payload_min_{name}"] = _nullable(iv.m_min)
            cols[f"payload_limiting_{name}"] = pa.array((iv.actuator + 1).astype(np.int32), mask=iv.actuator < 0)
            if m < n:
                cols[f"payload_gap_{name}"] = pa.array(iv.gap)
    specs = capability_columns(n, r, cap.levels, cap.points, payload is not None, m=m)
    if not summary:
        none = pa.nulls(N, pa.list_(pa.float64()))  # velocity terms not computed (--no-velocity)
        cols["dce_A"] = _fixed_lists(d.A)
        cols["dce_F"] = _fixed_lists(d.F)
        cols["dce_G"] = _fixed_lists(d.G)
        cols["dce_T"] = _fixed_lists(d.T)
        cols["dce_C_v"] = _fixed_lists(cap.C_v) if cap.C_v is not None else none
        cols["dce_C_w"] = _fixed_lists(cap.C_w) if cap.C_w is not None else none
        cols["speed_torque_v"] = _fixed_lists(cap.S_v)
        cols["speed_torque_w"] = _fixed_lists(cap.S_w)
        cols["E"] = _fixed_lists(d.E)
        nv = np.where(np.isnan(acc.vertices[..., 0]), 0, 1).sum(axis=1)
        cols["dcc_x"] = _ragged(acc.vertices[..., 0], nv)
        cols["dcc_y"] = _ragged(np.nan_to_num(acc.vertices[..., 1], nan=0.0), nv)
        cols["dcc_actuator"] = _ragged((d.actuator_of(acc.seg_row) + 1).astype(np.int32), acc.n_segments)
        if m < n:
            assert isinstance(d, FacetDCE)  # m < n: evaluate uses facet_dce
            R = d.T.shape[1]
            rows = np.broadcast_to(np.arange(R), (N, R))
            signed = np.where(d.upper_of(rows), 1, -1) * (d.actuator_of(rows) + 1) * d.valid
            cols["dce_row_actuator"] = _fixed_lists(signed.astype(np.int32))
        fv = np.where(np.isnan(fc.vertices[..., 0]), 0, 1).sum(axis=1)
        cols["fcc_x"] = _ragged(fc.vertices[..., 0], fv)
        cols["fcc_y"] = _ragged(np.nan_to_num(fc.vertices[..., 1], nan=0.0), fv)
    else:
        specs = [c for c in specs if c.summary]
    schema = arrow_schema(specs, metadata)
    return pa.table([cols[c.name] for c in specs], schema=schema)


def dcc_table(cap: Capability, config_ids: np.ndarray, metadata: dict) -> pa.Table:
    """One row per DCC segment, at rest and at every level of ``cap``."""
    parts = [_segments(cap, cap.acc, "rest", config_ids)]
    parts += [_segments(cap, c, lv.tag, config_ids) for lv, c in zip(cap.levels, cap.level_curves)]
    specs = dcc_columns()
    cols = {c.name: pa.concat_arrays([p[c.name] for p in parts]) for c in specs}
    return pa.table([cols[c.name] for c in specs], schema=arrow_schema(specs, metadata))


def _segments(cap: Capability, curve: Curve, level: str, config_ids: np.ndarray) -> dict[str, pa.Array]:

    r, m = cap.robot.n_linear, cap.robot.n_task
    valid = curve.seg_row >= 0
    cfg, seg = np.nonzero(valid)
    row = curve.seg_row[valid]
    act = cap.dce.actuator_of(curve.seg_row)[valid]
    upper = cap.dce.upper_of(curve.seg_row)[valid]
    lin_rows = [k for k in cap.robot.task_rows if k < 3]
    ang_rows = [k for k in cap.robot.task_rows if k >= 3]
    dv = worst_direction(cap.dce.E, row, slice(0, r), lin_rows, batch=cfg)
    dw = worst_direction(cap.dce.E, row, slice(r, m), ang_rows, batch=cfg)
    slope = curve.seg_m[valid]
    c = curve.seg_c[valid]
    out = {
        "config_id": pa.array(config_ids[cfg], pa.int64()),
        "actuator_set": _constant(cap.actuators.name, len(cfg)),
        "level": _constant(level, len(cfg)),
        "segment": pa.array(seg.astype(np.int32)),
        "acc_lin_0": pa.array(curve.seg_x0[valid]),
        "acc_ang_0": pa.array(curve.seg_y0[valid]),
        "acc_lin_1": pa.array(curve.seg_x1[valid]),
        "acc_ang_1": pa.array(curve.seg_y1[valid]),
        "slope": pa.array(slope),
        "intercept": pa.array(c, mask=np.isnan(c)),
        "actuator": pa.array((act + 1).astype(np.int32)),
        "bound": _labels(["lower", "upper"], upper.astype(np.int32)),
    }
    for name, vec in (("dir_acc_lin", dv), ("dir_acc_ang", dw)):
        for i, ax in enumerate("xyz"):
            out[f"{name}_{ax}"] = pa.array(vec[:, i])
    return out


def check_table(res, actuator_set: int, metadata: dict | None = None) -> pa.Table:
    """The ``check`` rows of one actuator set (index into ``res.sets``) of a
    :class:`pipeline.dce.trajectory.TrajectoryCheck`; columns as :func:`pipeline.datasets.schema.check_columns`."""
    from pipeline.datasets.schema import check_columns

    s, c = res.samples, res.sets[actuator_set]
    N, n = s.q.shape
    cols: dict[str, pa.Array] = {
        "actuator_set": _constant(c.actuators.name, N),
        "sample": pa.array(np.arange(N), pa.int64()),
        "t": pa.array(s.t),
    }
    per_joint = {
        "q": s.q,
        "qd": s.qd,
        "qdd": s.qdd,
        "rotor_speed": c.rotor_speed,
        "torque": c.torque,
        "capacity": c.capacity,
        "margin": c.margin,
        "usage": c.usage,
    }
    for prefix, x in per_joint.items():
        for i in range(n):
            cols[f"{prefix}{i + 1}"] = pa.array(x[:, i])
    cols["feasible"] = pa.array(c.sample_feasible)
    cols["speed_ok"] = pa.array(c.speed_ok)
    cols["limiting_joint"] = pa.array((c.limiting + 1).astype(np.int32))
    cols["usage_max"] = pa.array(c.usage.max(axis=1))
    for name in ("vel_lin", "vel_ang", "acc_lin", "acc_ang"):
        cols[name] = _nullable(getattr(res.task, name))
    cols["point_utilisation"] = _nullable(c.point_utilisation)
    meta = {"dcmap.robot": res.robot.name, "dcmap.dataset": "check", **(metadata or {})}
    return pa.Table.from_arrays(list(cols.values()), schema=arrow_schema(check_columns(n), meta))
