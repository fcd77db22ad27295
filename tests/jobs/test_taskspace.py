"""Task-space capability maps (issue 25): task grids, batched IK, taskspace/ and voxels/ datasets.

Every number is checked against an independent computation: Pinocchio's forward kinematics for
the IK solutions, :func:`pipeline.dce.capability.evaluate` at the solutions for the capability
rows, SQL (``python -m pipeline query``) for the voxel aggregates.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pinocchio as pin
import polars as pl
import pytest

from pipeline.api import evaluate  # the API result: to_polars()
from pipeline.datasets.query import run_query
from pipeline.datasets.verify import verify
from pipeline.errors import ConfigError
from pipeline.jobs.mapping import MapOptions
from pipeline.jobs.maps import run_map  # every kind of grid
from pipeline.model.config import load_config
from pipeline.model.taskgrid import axis_spin, matrix_to_quat, quat_to_matrix, super_fibonacci
from tests.helpers import robot_config, run_cli, task_config, write_config
from tests.helpers.kinematics import fk, rot_angle
from tests.tolerance import assert_close, assert_frames_close

ROOT = Path(__file__).resolve().parents[2]


# --------------------------------------------------------------------------------------- config


BAD = {
    "no box or poses": ('[grid]\nkind = "task"\n', "grid: a task grid needs exactly one of box"),
    "bad step": (
        '[grid]\nkind = "task"\nbox = { x = [0, 1], y = [0, 1], z = [0, 1], step = 0 }\n',
        "grid.box.step: expected a step from 1e-06 to 1000 (m)",
    ),
    "hi below lo": (
        '[grid]\nkind = "task"\nbox = { x = [1, 0], y = [0, 1], z = [0, 1], step = 0.1 }\n',
        "grid.box.x: expected [lo, hi] (m) with lo <= hi",
    ),
    "axis alone": (
        '[grid]\nkind = "task"\nbox = { x = [0, 1], y = [0, 1], z = [0, 1], step = 0.5 }\n'
        "orientations = { axis = [0, 0, -1] }\n",
        "grid.orientations: expected { axis = [x, y, z], spin_samples = K } (an axis alone is not an orientation)",
    ),
    "not unit": (
        '[grid]\nkind = "task"\nbox = { x = [0, 1], y = [0, 1], z = [0, 1], step = 0.5 }\n'
        "orientations = [[0, 0, 0, 2]]\n",
        "grid.orientations: quaternions must be unit",
    ),
    "unknown key": (
        '[grid]\nkind = "task"\nbox = { x = [0, 1], y = [0, 1], z = [0, 1], step = 0.5 }\nspin = 3\n',
        "grid.spin: unknown key for a task grid",
    ),
    "missing file": ('[grid]\nkind = "task"\nposes = "nope.csv"\n', "grid.poses: poses file not found"),
    "continuum on a square task": (
        '[grid]\nkind = "task"\nbox = { x = [0, 1], y = [0, 1], z = [0, 1], step = 0.5 }\ncontinuum_joints = [6]\n',
        "grid.continuum_joints: the task has as many rows as joints",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_task_grid_is_one_line_error(tmp_path, case):
    body, expect = BAD[case]
    cfg = task_config(tmp_path, body)
    with pytest.raises(ConfigError) as e:
        load_config("x", cfg)
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith(str(tmp_path)) and expect in msg, msg  # the config or the poses file


def test_bad_task_grid_cli_exit_2_and_nothing_written(tmp_path, capsys):
    cfg = task_config(tmp_path, BAD["bad step"][0])
    code, out, err = run_cli(["map", "puma560", "--config", cfg, "--out", tmp_path / "o"], capsys)
    assert code == 2 and err.startswith("error: ") and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_position_only_task_refuses_orientations(tmp_path):
    grid = '[grid]\nkind = "task"\nbox = { x = [0, 1], y = [0, 1], z = [0, 1], step = 0.5 }\norientations = "any"\n'
    cfg = task_config(tmp_path, grid, task=["x", "y", "z"])
    with pytest.raises(ConfigError, match="grid.orientations: a position-only task"):
        load_config("x", cfg)


# --------------------------------------------------------------------------------- orientations


def test_quaternions_agree_with_pinocchio():
    q = super_fibonacci(50)
    assert_close(np.linalg.norm(q, axis=1), np.ones(50))
    R = quat_to_matrix(q)
    want = np.array([pin.Quaternion(w, x, y, z).toRotationMatrix() for x, y, z, w in q])
    assert_close(R, want, atol=1e-14)
    back = matrix_to_quat(R)
    assert_close(np.abs(np.sum(back * q, axis=1)), np.ones(50), atol=1e-12)  # q and −q: one rotation


def test_super_fibonacci_covers_so3_evenly():
    """K = 24: every rotation's nearest neighbour lies within the same band of angles (no cluster,
    no hole), and the mean rotation matrix is near 0 (uniform in the Haar measure has mean 0)."""
    R = quat_to_matrix(super_fibonacci(240))
    ang = np.array([[np.linalg.norm(pin.log3(a @ b.T)) for b in R] for a in R])
    np.fill_diagonal(ang, np.inf)
    nn = ang.min(axis=1)
    assert nn.max() / nn.min() < 3.0
    assert np.abs(R.mean(axis=0)).max() < 0.05


def test_axis_spin_points_tool_z_along_the_axis_and_spins_30_degrees():
    axis = np.array([0.0, 0.0, -1.0])
    R = quat_to_matrix(axis_spin(axis, 12))
    assert_close(R[:, :, 2], np.tile(axis, (12, 1)), atol=1e-14)
    steps = rot_angle(R[1:], R[:-1])
    assert_close(steps, np.full(11, np.deg2rad(30.0)), atol=1e-12)


# ------------------------------------------------------------------------------------ IK checks


@pytest.fixture(scope="module")
def sampled(tmp_path_factory):
    """Joint configurations q_s of the PUMA 560 within the limits and away from singularities
    (cond J < 50 in SI units), their poses FK(q_s) as a poses file, mapped."""
    tmp = tmp_path_factory.mktemp("sampled")
    rob = load_config("puma560").robot
    rng = np.random.default_rng(7)
    q = rob.lower + (rob.upper - rob.lower) * rng.random((900, rob.n))
    data = rob.model.createData()
    cond = np.empty(len(q))
    for i, qi in enumerate(q):
        J = pin.computeFrameJacobian(rob.model, data, qi, rob.frame_id, pin.LOCAL_WORLD_ALIGNED)
        cond[i] = np.linalg.cond(J)
    keep = cond < 50
    q, cond = q[keep][:400], cond[keep][:400]
    P, R = fk(rob, q)
    quat = matrix_to_quat(R)
    pl.DataFrame(
        {
            "x": P[:, 0],
            "y": P[:, 1],
            "z": P[:, 2],
            "qx": quat[:, 0],
            "qy": quat[:, 1],
            "qz": quat[:, 2],
            "qw": quat[:, 3],
        }
    ).write_csv(tmp / "poses.csv")
    cfg = task_config(tmp, '[grid]\nkind = "task"\nposes = "poses.csv"\nseeds = 48\nik = "numeric"\n')
    out = tmp / "out"
    run_map("x", str(cfg), out, options=MapOptions(scheduler="sync", chunk=200, progress=False))
    return q, cond, P, R, cfg, out


@pytest.fixture(scope="module")
def sampled_closed_form(sampled, tmp_path_factory):
    """The same poses, mapped with the closed form (ik = "auto" on the PUMA 560)."""
    tmp = tmp_path_factory.mktemp("closed")
    q, cond, P, R, cfg_numeric, _ = sampled
    (tmp / "poses.csv").write_bytes((cfg_numeric.parent / "poses.csv").read_bytes())
    cfg = task_config(tmp, '[grid]\nkind = "task"\nposes = "poses.csv"\n')
    out = tmp / "out"
    run_map("x", str(cfg), out, options=MapOptions(scheduler="sync", chunk=200, progress=False))
    return q, cond, P, R, cfg, out


@pytest.mark.parametrize("which", ["sampled", "sampled_closed_form"])
def test_every_solution_reaches_its_target_by_pinocchio_fk(which, request):
    _, _, P, R, cfg, out = request.getfixturevalue(which)
    ts = pl.read_parquet(out / "taskspace" / "*.parquet").filter(pl.col("reached"))
    rob = load_config("x", cfg).robot
    q = ts.select([f"q{i}" for i in range(1, 7)]).to_numpy()
    Pq, Rq = fk(rob, q)
    vox = ts["voxel_id"].to_numpy()
    assert np.linalg.norm(Pq - P[vox], axis=1).max() <= 1e-6
    assert rot_angle(Rq, R[vox]).max() <= 1e-6
    assert rob.within_limits(q).all()
    assert_close(ts["pos_err_m"].to_numpy(), np.linalg.norm(Pq - P[vox], axis=1), atol=1e-9)


@pytest.mark.parametrize("which", ["sampled", "sampled_closed_form"])
def test_ik_completeness_on_reachable_poses(which, request):
    """≥ 99.5 % of the poses FK(q_s) are reached, and q_s (modulo 2π) is among the branches of
    ≥ 99 % of them, by the numeric IK (48 seeds) and by the closed form; the misses are listed with
    cond J and the distance to the nearest limit."""
    q, cond, _, _, cfg, out = request.getfixturevalue(which)
    rob = load_config("x", cfg).robot
    ts = pl.read_parquet(out / "taskspace" / "*.parquet")
    reached = ts.group_by("voxel_id").agg(pl.col("reached").any()).sort("voxel_id")["reached"].to_numpy()
    sols = ts.filter(pl.col("reached"))
    found = np.zeros(len(q), dtype=bool)
    sq, sv = sols.select([f"q{i}" for i in range(1, 7)]).to_numpy(), sols["voxel_id"].to_numpy()
    d = sq - q[sv]
    d = (d + np.pi) % (2 * np.pi) - np.pi
    found[sv[np.abs(d).max(axis=1) < 1e-4]] = True
    margin = np.minimum(q - rob.lower, rob.upper - q).min(axis=1)
    misses = [f"pose {i}: cond {cond[i]:.1f}, limit distance {margin[i]:.3f} rad" for i in np.flatnonzero(~found)]
    print(
        f"IK completeness ({which}): reached {reached.mean():.2%}, q_s among branches {found.mean():.2%}; "
        f"misses: {misses}"
    )
    assert reached.mean() >= 0.995, misses
    assert found.mean() >= 0.99, misses


def test_capability_rows_equal_evaluate_at_the_solutions(sampled):
    _, _, _, _, cfg_path, out = sampled
    cfg = load_config("x", cfg_path)
    ts = pl.read_parquet(out / "taskspace" / "*.parquet").filter(pl.col("reached")).sort("config_id").head(60)
    q = ts.select([f"q{i}" for i in range(1, 7)]).to_numpy()
    for s in cfg.actuator_sets:
        want = evaluate(
            cfg.robot, q, s, levels=cfg.levels, points=cfg.points, payload_capacity=cfg.payload_capacity
        ).to_polars(ts["config_id"].to_numpy())
        got = (
            pl.read_parquet(out / "capability" / f"part-{s.name}-*.parquet")
            .filter(pl.col("config_id").is_in(ts["config_id"].implode()))
            .sort("config_id")
        )
        assert got.columns == want.columns
        assert_frames_close(got, want, where={"cond_j": ~got["singular"].to_numpy()})


# ------------------------------------------------------------------------------ box map, voxels


@pytest.fixture(scope="module")
def box_map(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("box")
    grid = (
        '[grid]\nkind = "task"\nbox = { x = [0.3, 0.5], y = [-0.1, 0.1], z = [0.0, 0.2], step = 0.1 }\n'
        'orientations = "any"\norientation_count = 6\nseeds = 16\n'
    )
    cfg = task_config(tmp, grid)
    out = tmp / "out"
    s = run_map("x", str(cfg), out, options=MapOptions(scheduler="sync", chunk=30, progress=False))
    return cfg, out, s


def test_box_map_datasets_units_and_summary(box_map):
    cfg, out, s = box_map
    import pyarrow.parquet as pq

    assert s.task is not None and s.task["targets"] == 27 * 6
    vox = pl.read_parquet(out / "voxels" / "*.parquet")
    assert vox.height == 27 * 2 and vox.select(["voxel_id", "actuator_set"]).is_unique().all()
    md = pq.read_schema(next((out / "voxels").glob("part-*.parquet")))
    unit = {f.name: (f.metadata or {}).get(b"unit", b"").decode() for f in md}
    assert unit["x"] == "m" and unit["acc_lin_max_mean"] == "m/s^2" and unit["payload_max_p1_min"] == "kg"
    md = pq.read_schema(next((out / "taskspace").glob("part-*.parquet")))
    unit = {f.name: (f.metadata or {}).get(b"unit", b"").decode() for f in md}
    assert unit["pos_err_m"] == "m" and unit["rot_err_rad"] == "rad" and unit["q1"] == "rad"
    man = json.loads((out / "manifest.json").read_text())
    assert man["status"] == "complete" and man["grid"]["kind"] == "task" and man["grid"]["voxels"] == 27


def test_voxel_aggregates_recomputed_by_sql(box_map):
    _, out, _ = box_map
    sql = """
    WITH best AS (
      SELECT t.voxel_id, t.orientation_id, c.actuator_set, MAX(c.acc_lin_max) AS a
      FROM taskspace t JOIN capability c ON t.config_id = c.config_id
      WHERE t.reached GROUP BY t.voxel_id, t.orientation_id, c.actuator_set)
    SELECT voxel_id, actuator_set, COUNT(*) AS k, MIN(a) AS amin, AVG(a) AS amean
    FROM best GROUP BY voxel_id, actuator_set ORDER BY actuator_set, voxel_id
    """
    got = pl.read_json(run_query(sql, str(out), "json").encode())
    vox = pl.read_parquet(out / "voxels" / "*.parquet").sort("actuator_set", "voxel_id")
    j = vox.join(got, on=["voxel_id", "actuator_set"], how="left").sort("actuator_set", "voxel_id")
    assert_close(j["reachable_fraction"].to_numpy(), j["k"].fill_null(0).to_numpy() / 6)
    assert_close(j["acc_lin_max_min"].to_list(), j["amin"].to_list())
    assert_close(j["acc_lin_max_mean"].to_list(), j["amean"].to_list())
    assert (j["reachable_fraction"] > 0).any()


def test_other_aggregates_are_those_of_the_best_branch(box_map):
    """force_max, alpha, the point scale and m_max of the best branch (highest acc_lin_max, lowest
    config id on ties), min and mean over the reachable orientations, recomputed with Polars (null
    where a reachable orientation's value is null: no payload meets p1 there)."""
    _, out, _ = box_map
    ts = pl.read_parquet(out / "taskspace" / "*.parquet").filter(pl.col("reached"))
    cap = pl.read_parquet(out / "capability" / "*.parquet")
    j = ts.join(cap, on="config_id")
    best = (
        j.sort(["acc_lin_max", "config_id"], descending=[True, False])
        .group_by(["voxel_id", "orientation_id", "actuator_set"], maintain_order=True)
        .first()
    )
    cols = ["force_max", "alpha_pct", "point_p1_scale", "payload_max_p1", "acc_ang_max"]

    def stat(c: str, f: str) -> pl.Expr:  # null if any reachable orientation's value is null
        return pl.when(pl.col(c).null_count() > 0).then(None).otherwise(getattr(pl.col(c), f)()).alias(f"{c}_{f}")

    agg = best.group_by(["voxel_id", "actuator_set"]).agg([stat(c, f) for c in cols for f in ("min", "mean")])
    vox = pl.read_parquet(out / "voxels" / "*.parquet").filter(pl.col("reachable_fraction") > 0)
    cmp = vox.join(agg, on=["voxel_id", "actuator_set"], suffix="_re").sort("actuator_set", "voxel_id")
    assert cmp.height == vox.height
    for c in cols:
        for s in ("min", "mean"):
            assert_close(cmp[f"{c}_{s}"].to_list(), cmp[f"{c}_{s}_re"].to_list(), what=f"{c}_{s}")


def test_verify_and_resume(box_map, tmp_path):
    import shutil

    cfg, out, _ = box_map
    problems, _ = verify("x", str(out))
    assert problems == []
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    man = json.loads((copy / "manifest.json").read_text())
    man["out"] = str(copy)
    (copy / "manifest.json").write_text(json.dumps(man))
    victim = sorted((copy / "voxels").glob("part-*.parquet"))[1]
    victim.unlink()
    problems, _ = verify("x", str(copy))
    assert any("missing" in p for p in problems), problems
    s = run_map("x", str(cfg), copy, options=MapOptions(scheduler="sync", chunk=30, progress=False))
    assert s.skipped == s.tasks - 2  # the chunk of the missing part is redone (both sets)
    assert verify("x", str(copy))[0] == []
    for ds in ("taskspace", "voxels", "capability"):
        a = pl.read_parquet(out / ds / "*.parquet")
        b = pl.read_parquet(copy / ds / "*.parquet")
        assert a.equals(b), ds


def test_api_taskspace_map_returns_lazy_frames(box_map):
    import pipeline as dc

    cfg, out, _ = box_map
    run = dc.taskspace_map(cfg, out, scheduler="sync", chunk=30)  # complete: resumes with nothing to do
    assert isinstance(run.voxels, pl.LazyFrame) and isinstance(run.taskspace, pl.LazyFrame)
    assert run.voxels.select(pl.len()).collect().item() == 54
    with pytest.raises(ConfigError, match='kind = "task"'):
        dc.taskspace_map("puma560", out)


# ------------------------------------------------------------------------- continuum sampling


def test_position_only_task_samples_the_wrist_continuum(tmp_path):
    """PUMA with task x, y, z: joints 4–6 are held on a grid (2 values each), 8 samples per
    target; every solution puts the wrist centre on the target (Pinocchio FK)."""
    grid = (
        '[grid]\nkind = "task"\nbox = { x = [0.4, 0.5], y = [0.1, 0.1], z = [0.1, 0.1], step = 0.1 }\n'
        "seeds = 6\ncontinuum_samples = 2\n"
    )
    cfg_path = task_config(tmp_path, grid, task=["x", "y", "z"])
    out = tmp_path / "out"
    run_map("x", str(cfg_path), out, options=MapOptions(scheduler="sync", progress=False))
    cfg = load_config("x", cfg_path)
    ts = pl.read_parquet(out / "taskspace" / "*.parquet").filter(pl.col("reached"))
    q = ts.select([f"q{i}" for i in range(1, 7)]).to_numpy()
    P, _ = fk(cfg.robot, q)
    assert_close(P, ts.select(["x", "y", "z"]).to_numpy(), atol=1e-6)
    lo, hi = cfg.robot.lower[3:], cfg.robot.upper[3:]
    held = np.unique(np.round(q[:, 3:], 9), axis=0)
    assert len(held) == 8  # 2 x 2 x 2 samples of joints 4-6, each reaching both voxels
    assert np.all(np.isin(np.round(held, 9), np.round(np.stack([lo + (hi - lo) / 4, lo + 3 * (hi - lo) / 4]), 9)))
    assert ts["rot_err_rad"].null_count() == ts.height and ts["qw"].null_count() == ts.height


# ------------------------------------------------------------------ PUMA 560: analytic branches


def _sub1(w: np.ndarray, x: np.ndarray, y: np.ndarray) -> float:
    """Paden–Kahan subproblem 1: the angle θ about unit axis w with Rot(w, θ) x = y (x, y relative to
    a point of the axis)."""
    xp, yp = x - w * (w @ x), y - w * (w @ y)
    return float(np.arctan2(w @ np.cross(xp, yp), xp @ yp))


def _sub2(w1: np.ndarray, w2: np.ndarray, p: np.ndarray, q: np.ndarray) -> list[tuple[float, float]]:
    """Paden–Kahan subproblem 2: every (θ1, θ2) with Rot(w1, θ1) Rot(w2, θ2) p = q (intersecting axes)."""
    c = w1 @ w2
    a = (c * (w2 @ p) - w1 @ q) / (c * c - 1)
    b = (c * (w1 @ q) - w2 @ p) / (c * c - 1)
    n = np.cross(w1, w2)
    g2 = (p @ p - a * a - b * b - 2 * a * b * c) / (n @ n)
    out = []
    for g in (np.sqrt(max(g2, 0.0)), -np.sqrt(max(g2, 0.0))):
        z = a * w1 + b * w2 + g * n
        out.append((_sub1(w1, z, q), _sub1(w2, p, z)))
    return out


def _axes(rob, q: np.ndarray) -> np.ndarray:
    """World joint axes (n, 3) at q, from Pinocchio's Jacobian (angular rows)."""
    data = rob.model.createData()
    J = pin.computeFrameJacobian(rob.model, data, q, rob.frame_id, pin.LOCAL_WORLD_ALIGNED)
    return (J[3:] / np.linalg.norm(J[3:], axis=0)).T


def puma_analytic_branches(rob, p: np.ndarray, R: np.ndarray) -> tuple[list[np.ndarray], float, float]:
    """The ≤ 8 analytic IK solutions of the PUMA 560 (Pieper: the wrist axes meet at the wrist
    centre) from Pinocchio's FK alone: q3 from |W − S| (S the shoulder, where axes 1 and 2 meet),
    q1 from the constant offset of W along axis 2, q2 by subproblem 1, (q4, q5) by subproblem 2
    on axis 6, q6 by subproblem 1. Returns the solutions and the margins to the elbow and
    shoulder singularities (|cos| of the q3 and q1 equations away from 1)."""
    data = rob.model.createData()
    z = np.zeros(rob.n)

    def wc(q):
        pin.framesForwardKinematics(rob.model, data, q)
        return data.oMf[rob.frame_id].translation.copy(), data.oMf[rob.frame_id].rotation.copy()

    pin.forwardKinematics(rob.model, data, z)
    ax = _axes(rob, z)
    o1, o2 = data.oMi[1].translation, data.oMi[2].translation
    # S: the point of axis 1 closest to axis 2 (they meet for the PUMA)
    u1, u2 = ax[0], ax[1]
    d = o2 - o1
    A = np.array([[u1 @ u1, -(u1 @ u2)], [u1 @ u2, -(u2 @ u2)]])
    s, t = np.linalg.solve(A, [d @ u1, d @ u2])
    S = o1 + s * u1
    assert np.linalg.norm(S - (o2 + t * u2)) < 1e-9, "axes 1 and 2 must meet"
    f = [np.sum((wc(np.r_[0, 0, a, 0, 0, 0])[0] - S) ** 2) for a in (0.0, np.pi / 2, np.pi)]
    A0, B0, C0 = (f[0] + f[2]) / 2, (f[0] - f[2]) / 2, f[1] - (f[0] + f[2]) / 2
    r3 = (np.sum((p - S) ** 2) - A0) / np.hypot(B0, C0)
    h = (wc(z)[0] - S) @ u2
    x = p - S
    a, b, c = x @ u2 - (u1 @ x) * (u1 @ u2), x @ np.cross(u1, u2), (u1 @ x) * (u1 @ u2)
    r1 = (h - c) / np.hypot(a, b)
    sols = []
    for q3 in np.arctan2(C0, B0) + np.array([1, -1]) * np.arccos(np.clip(r3, -1, 1)):
        for q1 in np.arctan2(b, a) + np.array([1, -1]) * np.arccos(np.clip(r1, -1, 1)):
            w2 = _axes(rob, np.r_[q1, 0, q3, 0, 0, 0])[1]
            q2 = _sub1(w2, wc(np.r_[q1, 0, q3, 0, 0, 0])[0] - S, p - S)
            qa = np.r_[q1, q2, q3, 0, 0, 0]
            axq = _axes(rob, qa)
            R0 = wc(qa)[1]
            z6 = R0.T @ axq[5]  # axis 6 in the end frame: constant
            for q4, q5 in _sub2(axq[3], axq[4], axq[5], R @ z6):
                qb = np.r_[q1, q2, q3, q4, q5, 0]
                Rb = wc(qb)[1]
                e = np.array([1.0, 0, 0]) if abs(z6[0]) < 0.9 else np.array([0, 1.0, 0])
                q6 = _sub1(_axes(rob, qb)[5], Rb @ e, R @ e)
                sols.append(np.r_[q1, q2, q3, q4, q5, q6])
    return sols, 1 - abs(r3), 1 - abs(r1)


@pytest.mark.parametrize("which", ["sampled", "sampled_closed_form"])
def test_puma_every_analytic_branch_within_the_limits_is_found(which, request):
    """At poses with |q5| ≥ 10° away from the shoulder and elbow singularities, each of the 8
    analytic branches that lies within the joint limits (modulo 2π) is among the IK's branches
    (numeric and closed form: pipeline.dce.ik_pieper is vectorised code written apart from this
    test's scalar construction), and no other."""
    q, _, P, R, cfg, out = request.getfixturevalue(which)
    rob = load_config("x", cfg).robot
    ts = pl.read_parquet(out / "taskspace" / "*.parquet").filter(pl.col("reached"))
    checked = total = 0
    for i in range(len(q)):
        if abs(q[i, 4]) < np.deg2rad(10):
            continue
        sols, elbow, shoulder = puma_analytic_branches(rob, P[i], R[i])
        if elbow < 0.05 or shoulder < 0.05:
            continue
        inside = []
        for s in sols:
            Ps, Rs = fk(rob, s[None])
            assert np.linalg.norm(Ps[0] - P[i]) < 1e-9 and rot_angle(Rs, R[i][None])[0] < 1e-9  # a true solution
            k = np.ceil((rob.lower - s) / (2 * np.pi) - 1e-12)
            w = s + 2 * np.pi * k  # lowest representative >= the lower limit
            if np.all(w <= rob.upper):
                inside.append(w)
        found = ts.filter(pl.col("voxel_id") == i).select([f"q{j}" for j in range(1, 7)]).to_numpy()
        for s in inside:
            d = (found - s + np.pi) % (2 * np.pi) - np.pi
            assert (np.abs(d).max(axis=1) < 1e-4).any(), f"pose {i}: analytic branch {s} not found"
        assert len(found) == len(inside), f"pose {i}: {len(found)} branches found, {len(inside)} analytic"
        checked += 1
        total += len(inside)
        if checked == 12:
            break
    assert checked == 12
    print(f"PUMA analytic branches: {total} within the limits at {checked} poses, all found")


# ------------------------------------------------------------------------------------- pictures


def test_voxels_command_writes_slices_and_recording(box_map, tmp_path, capsys):
    import shutil

    _, out, _ = box_map
    copy = tmp_path / "o"
    shutil.copytree(out, copy)
    code, stdout, err = run_cli(["voxels", "x", "--out", copy, "--aggregate", "force_max_min", "--z", "0.1"], capsys)
    assert code == 0, err
    figs = sorted(p.name for p in (copy / "figures").glob("taskspace_*.png"))
    assert figs == ["taskspace_force_max_min_original_xy_z0p100.png", "taskspace_force_max_min_original_xz_y0p000.png"]
    rrd = copy / "puma560_task_taskspace.rrd"
    assert rrd.stat().st_size > 1000 and (copy / "puma560_task_taskspace.rrd.provenance.json").is_file()
    from pipeline.viz.recording import read_recording
    from tests.helpers.recordings import rows

    r = read_recording(rrd)
    assert "/voxels" in r and "/selected_voxel" in r
    vox = pl.read_parquet(copy / "voxels" / "part-original-*.parquet")
    pts = rows(r["/voxels"], "Points3D:positions", timeline=None)
    assert len(pts[0][1]) == vox.height  # the whole cloud, static
    sel = rows(r["/selected_voxel"], "Points3D:positions", timeline="voxel")
    reach = vox.filter(pl.col("best_config_id").is_not_null()).sort("voxel_id")
    assert [k for k, _ in sel] == reach["voxel_id"].to_list()  # one step per reachable voxel
    assert_close([v[0] for _, v in sel], reach.select(["x", "y", "z"]).to_numpy().tolist(), atol=1e-7)  # float32
    code, _, err = run_cli(["voxels", "x", "--out", copy, "--aggregate", "nope"], capsys)
    assert code == 2 and "unknown aggregate 'nope'" in err and len(err.strip().splitlines()) == 1


def test_voxel_coverage_of_a_random_joint_space_sample_is_reported(box_map):
    """Random q within the limits whose pose falls in a voxel (within step/2) is binned to its
    nearest orientation of the K; the fraction of those (voxel, orientation) bins that the map
    reached is printed, not asserted (orientation bins and boundary voxels make it < 100 %)."""
    cfg_path, out, _ = box_map
    cfg = load_config("x", cfg_path)
    g, rob = cfg.grid, cfg.robot
    q = rob.lower + (rob.upper - rob.lower) * np.random.default_rng(3).random((4000, rob.n))
    P, R = fk(rob, q)
    idx = np.round((P - np.asarray(g.origin)) / g.step).astype(int)
    inside = np.all((idx >= 0) & (idx < np.asarray(g.shape)), axis=1)
    vox = np.ravel_multi_index(idx[inside].T, g.shape)
    Rk = quat_to_matrix(np.asarray(g.quats))
    ori = np.array([np.argmin(rot_angle(np.repeat(r[None], len(Rk), 0), Rk)) for r in R[inside]])
    ts = pl.read_parquet(out / "taskspace" / "*.parquet").filter(pl.col("reached"))
    hit = set(zip(ts["voxel_id"].to_list(), ts["orientation_id"].to_list()))
    bins = set(zip(vox.tolist(), ori.tolist()))
    cov = len(bins & hit) / max(1, len(bins))
    print(f"voxel coverage of a random joint-space sample: {cov:.1%} of {len(bins)} (voxel, orientation) bins")
    assert bins


def test_closed_form_finds_every_numeric_branch(sampled, sampled_closed_form):
    """On every sampled pose the closed form finds each branch the numeric IK found (modulo 2π)."""
    cols = [f"q{i}" for i in range(1, 7)]
    a = pl.read_parquet(sampled[5] / "taskspace" / "*.parquet").filter(pl.col("reached"))
    b = pl.read_parquet(sampled_closed_form[5] / "taskspace" / "*.parquet").filter(pl.col("reached"))
    for v in range(len(sampled[0])):
        qa = a.filter(pl.col("voxel_id") == v).select(cols).to_numpy()
        qb = b.filter(pl.col("voxel_id") == v).select(cols).to_numpy()
        for s in qa:
            d = (qb - s + np.pi) % (2 * np.pi) - np.pi
            assert (np.abs(d).max(axis=1) < 1e-4).any(), f"pose {v}: numeric branch {s} missing from the closed form"
    assert b.height >= a.height


def test_closed_form_applies_to_the_puma_only():
    from pipeline.dce.ik import Kinematics

    assert Kinematics.of(load_config("puma560").robot).pieper is not None
    for r in ("ur5", "panda", "planar3"):
        assert Kinematics.of(load_config(r).robot).pieper is None, r


def test_panda_task_config_maps_a_continuum_end_to_end(tmp_path):
    """configs/panda_task.toml on 2 voxels: joint 7 held at its 8 sample values, the other joints
    solved; every reported solution reaches its target (Pinocchio FK) with q7 on the grid."""
    data = robot_config("panda_task")
    assert data["grid"]["box"] | {"x": [0.3, 0.7], "y": [-0.3, 0.3], "z": [0.1, 0.5]} == data["grid"]["box"]
    data["grid"]["box"] |= {"x": [0.4, 0.5], "y": [0.0, 0.0], "z": [0.3, 0.3]}
    cfg_path = write_config(tmp_path / "panda_task.toml", data)
    cfg = load_config("x", cfg_path)
    assert cfg.grid.continuum_joints == (6,) and cfg.grid.n_voxels == 2 and cfg.grid.n_orientations == 4
    out = tmp_path / "out"
    run_map("x", str(cfg_path), out, options=MapOptions(scheduler="sync", progress=False))
    ts = pl.read_parquet(out / "taskspace" / "*.parquet").filter(pl.col("reached"))
    q = ts.select([f"q{i}" for i in range(1, 8)]).to_numpy()
    P, R = fk(cfg.robot, q)
    assert np.linalg.norm(P - ts.select(["x", "y", "z"]).to_numpy(), axis=1).max() <= 1e-6
    Rt = quat_to_matrix(ts.select(["qx", "qy", "qz", "qw"]).to_numpy())
    assert rot_angle(R, Rt).max() <= 1e-6
    lo, hi = cfg.robot.lower[6], cfg.robot.upper[6]
    grid7 = lo + (np.arange(8) + 0.5) * (hi - lo) / 8
    assert np.abs(q[:, 6, None] - grid7[None]).min(axis=1).max() < 1e-12
    assert_close(R[:, :, 2], np.tile([0.0, 0.0, -1.0], (len(R), 1)), atol=1e-6)  # tool z down
    vox = pl.read_parquet(out / "voxels" / "*.parquet")
    assert vox.height == 2 and (vox["reachable_fraction"] == 1.0).all()
    assert vox["alpha_pct_mean"].null_count() == 2  # alpha is not defined for m < n
    assert verify("x", str(out))[0] == []


# --------------------------------------------------------------------------------- object store


@pytest.fixture()
def s3_env(tmp_path):
    """A moto S3 server holding the bucket of tests/jobs/test_cluster.py, for one test."""
    pytest.importorskip("s3fs")
    pytest.importorskip("moto")
    from tests.helpers import moto_s3
    from tests.helpers.servers import BUCKET

    with moto_s3(tmp_path, BUCKET) as env:
        yield env


def test_taskspace_map_on_an_object_store(box_map, s3_env, capsys):
    from tests.helpers.servers import BUCKET

    cfg, ref, _ = box_map
    out = f"s3://{BUCKET}/taskspace"
    code, _, err = run_cli(
        ["map", "x", "--config", cfg, "--out", out, "--scheduler", "sync", "--chunk", "30", "-q"], capsys
    )
    assert code == 0, err
    code, o, err = run_cli(["verify", "x", "--out", out], capsys)
    assert code == 0 and o.startswith("ok:"), o + err
    sql = (
        "SELECT voxel_id, actuator_set, reachable_fraction, acc_lin_max_mean FROM voxels "
        "ORDER BY actuator_set, voxel_id"
    )
    code, o, err = run_cli(["query", out, sql, "--format", "json"], capsys)
    assert code == 0, err
    got = pl.read_json(o.encode())
    want = pl.read_parquet(ref / "voxels" / "*.parquet").sort("actuator_set", "voxel_id").select(got.columns)
    assert got.equals(want)  # the same blocks, the same bits


def test_resume_after_a_kill_gives_the_clean_run(box_map, tmp_path):
    """SIGKILL the map after its 2nd chunk (a fault-injection pause, tests/helpers.pause_at), run it
    again: the complete chunks are kept, the rest done, and the datasets equal the clean run's."""
    import os
    import signal
    import subprocess
    import sys

    from tests.helpers import pause_at, wait_for_path

    cfg, ref, _ = box_map
    out, marks = tmp_path / "out", tmp_path / "marks"
    marks.mkdir()
    argv = [sys.executable, "-m", "pipeline", "map", "x", "--config", str(cfg), "--out", str(out)]
    argv += ["--scheduler", "sync", "--chunk", "30", "-q"]
    env = dict(os.environ, PYTHONPATH=str(ROOT), **pause_at(marks, "map.chunk_done", 2))
    proc = subprocess.Popen(argv, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    wait_for_path(marks / "map.chunk_done.2", proc, "the 2nd chunk")
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    man = json.loads((out / "manifest.json").read_text())
    assert man["status"] == "running"
    assert verify("x", str(out))[0]  # incomplete: problems
    # a chunk is kept when its parts' checksums reached the manifest before the kill (a checkpoint
    # at most every 2 s): the others cannot be vouched for and are computed again
    sums, sets = man.get("checksums") or {}, man["options"]["actuator_sets"]

    def parts(k: int) -> list[str]:
        return [f"taskspace/part-{k:06d}.parquet"] + [
            f"{ds}/part-{a}-{k:06d}.parquet" for ds in ("capability", "voxels") for a in sets
        ]

    recorded = [k for k in range(2) if all(n in sums for n in parts(k))]
    s = run_map("x", str(cfg), out, options=MapOptions(scheduler="sync", chunk=30, progress=False))
    assert s.skipped == len(recorded) * 2  # chunks kept x 2 actuator sets
    assert verify("x", str(out))[0] == []
    for ds in ("taskspace", "voxels", "capability", "dcc"):
        assert pl.read_parquet(out / ds / "*.parquet").equals(pl.read_parquet(ref / ds / "*.parquet")), ds


def test_config_ids_are_unique_with_fewer_seeds_than_closed_form_branches(tmp_path):
    """seeds = 2 with the closed form (up to 8 branches per target): config ids stay unique."""
    grid = (
        '[grid]\nkind = "task"\nbox = { x = [0.4, 0.5], y = [0.1, 0.1], z = [0.1, 0.1], step = 0.1 }\n'
        "orientation_count = 3\nseeds = 2\n"
    )
    cfg = task_config(tmp_path, grid)
    out = tmp_path / "out"
    run_map("x", str(cfg), out, options=MapOptions(scheduler="sync", progress=False))
    ts = pl.read_parquet(out / "taskspace" / "*.parquet").filter(pl.col("reached"))
    assert ts["branch"].max() >= 2 and ts["config_id"].n_unique() == ts.height
    assert verify("x", str(out))[0] == []


def test_spd_solve_equals_lapack():
    from pipeline.dce.ik import spd_solve

    rng = np.random.default_rng(0)
    for m in (2, 3, 6):
        J = rng.normal(size=(200, m, m + 1))
        A = J @ J.transpose(0, 2, 1) + 1e-3 * np.eye(m)
        b = rng.normal(size=(200, m))
        x = spd_solve(np.ascontiguousarray(np.moveaxis(A, 0, -1)), np.ascontiguousarray(b.T)).T
        assert_close(x, np.linalg.solve(A, b[:, :, None])[:, :, 0], rtol=1e-8, atol=1e-8)


def test_map_cli_lines_of_a_task_map(box_map, tmp_path, capsys):
    import shutil

    cfg, out, _ = box_map
    copy = tmp_path / "o"
    shutil.copytree(out, copy)
    code, o, err = run_cli(["map", "x", "--config", cfg, "--out", copy, "--scheduler", "sync", "--chunk", "30"], capsys)
    assert code == 0, err
    first, second, third = o.strip().splitlines()
    assert first.startswith("mapped 162 target poses x 2 actuator sets: ")  # the whole run
    assert second.startswith("this call: 12 parts (12 already complete), 0 rows written")  # 6 chunks x 2 sets
    assert third.startswith("task space: 0 target poses solved this run")
