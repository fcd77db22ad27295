"""``dcmap place``: the reachable base set of planar2 against the intersection of annuli, a task
made by FK from a known base, every verified row recomputed independently, the search's best
against an exhaustive IK + DCE over every candidate, exit 1 with a one-line reason."""

from __future__ import annotations

import numpy as np
import polars as pl
import pytest

import pipeline as dc
from pipeline.model.levels import PerformancePoint
from tests.helpers import run_cli
from tests.helpers.collision_reference import brute_force
from tests.helpers.placement import exact_margin, fk_world, place_config, write_task
from tests.tolerance import assert_close

L1, L2 = 0.5, 0.4  # planar2's links (m): reach |p - b| in [L1 - L2, L1 + L2], joints +-pi


def run(argv: list, capsys) -> tuple[int, str, str]:
    """``python -m pipeline ARGV`` in-process: (exit code, stdout, stderr)."""
    r = run_cli(argv)
    return r.returncode, r.stdout, r.stderr


def test_planar2_reached_region_is_the_intersection_of_annuli(tmp_path):
    cfg = place_config(
        tmp_path, "planar2", "x = [-0.6, 0.6]\ny = [0.0, 0.0]\nstep = 0.05\nz = [-0.6, 0.6]\nz_step = 0.05"
    )
    pts = np.array([[0.31, 0.0, 0.17], [-0.13, 0.0, 0.29], [0.07, 0.0, -0.22]])
    task = write_task(tmp_path / "task.csv", pts, None)
    res = dc.place(cfg, task, out=tmp_path / "out", figure=False)
    df = res.candidates
    b = df.select(["base_x", "base_y", "base_z"]).to_numpy()
    d = np.linalg.norm(pts[None, :, :] - b[:, None, :], axis=2)  # (C, P)
    inside = ((d >= L1 - L2) & (d <= L1 + L2)).all(axis=1)
    clear = (np.abs(d - (L1 + L2)) > 1e-6).all(axis=1) & (np.abs(d - (L1 - L2)) > 1e-6).all(axis=1)
    reached = df["reached"].to_numpy() == 1.0
    assert clear.sum() > 0.9 * len(df)
    assert inside[clear].sum() > 20 and (~inside[clear]).sum() > 20
    np.testing.assert_array_equal(reached[clear], inside[clear])
    # reached counts the poses each base reaches, cell by cell
    np.testing.assert_array_equal(df["reached"].to_numpy()[clear],
                                  ((d >= L1 - L2) & (d <= L1 + L2)).mean(axis=1)[clear])  # fmt: skip
    assert df.filter(pl.col("reached") < 1)["margin"].null_count() == int((~reached).sum())
    back = pl.read_parquet(tmp_path / "out" / "place" / "part-000000.parquet")
    assert back.schema["margin"] == pl.Float64 and back.height == len(df)


UR5_PLACE = 'x = [-0.5, 0.5]\ny = [-0.5, 0.5]\nstep = 0.25\nz = 0.0\nyaw = [0, 270]\nyaw_step = 90\nunit = "deg"'


def _task(tmp_path, base, n=6, seed=3, robot="ur5"):
    """n task poses by Pinocchio's FK from ``base`` at random configurations within 70 % of the
    limits, clear of singularities (cond J < 50) and of the arm's own body (the brute force, for an
    arm with collision geometry: the UR5), with acc_lin and payload requirements."""
    import pinocchio as pin

    rob = dc.load_robot(robot)
    rng = np.random.default_rng(seed)
    q = rng.uniform(0.7 * rob.lower, 0.7 * rob.upper, size=(40 * n, rob.n))
    data = rob.model.createData()

    def cond(qk):
        J = pin.computeFrameJacobian(rob.model, data, qk, rob.frame_id, pin.LOCAL_WORLD_ALIGNED)
        return np.linalg.cond(J)

    q = q[[cond(qk) < 50 for qk in q]]
    if dc.load_config(robot).collision() is not None:
        q = q[~brute_force(rob.description.file, q, "convex", scene=False, margin=0.0)[1]]
    q = q[:n]
    pos, rot = fk_world(rob, q, base)
    acc = np.array([0.5, 1.0, 0.0, 0.5, 0.0, 1.0])[:n]
    payload = np.array([0.0, 2.0, 3.0, 0.0, 1.0, 0.0])[:n]
    task = write_task(tmp_path / "task.csv", pos, rot, {"acc_lin": acc, "payload": payload})
    reqs = [
        PerformancePoint(acc_lin=a, payload=m) if a else (("payload", m) if m else None) for a, m in zip(acc, payload)
    ]
    return task, pos, rot, reqs


@pytest.mark.parametrize("robot", ["ur5", "puma560"])
def test_fk_task_from_a_known_base_reaches_there_and_the_best_is_at_least_its_margin(tmp_path, robot):
    base = np.array([0.25, -0.25, 0.0, np.pi / 2])
    task, pos, rot, reqs = _task(tmp_path, base, robot=robot)
    cfg = place_config(tmp_path, robot, UR5_PLACE)
    res = dc.place(cfg, task, out=tmp_path / "out", figure=False)
    df = res.candidates
    row = df.filter((pl.col("base_x") - 0.25).abs() < 1e-9, (pl.col("base_y") + 0.25).abs() < 1e-9,
                    (pl.col("base_yaw") - np.pi / 2).abs() < 1e-9)  # fmt: skip
    assert row["reached"].item() == 1.0
    own, _ = exact_margin(dc.load_config(robot, cfg), base, pos, rot, reqs)
    best = res.best(1)
    assert best["margin"].item() >= own * (1 - 1e-9)
    # every verified row recomputed independently: IK from the candidate base, then evaluate
    conf = dc.load_config(robot, cfg)
    for r in df.filter(pl.col("verified")).to_dicts():
        b = np.array([r["base_x"], r["base_y"], r["base_z"], r["base_yaw"]])
        m, lim = exact_margin(conf, b, pos, rot, reqs)
        assert_close(r["margin"], m, rtol=1e-7)
        assert r["limiting_pose"] == lim or np.isinf(m)


def test_search_best_equals_the_exhaustive_best_and_estimates_bound_the_exact_margin(tmp_path):
    base = np.array([0.0, 0.25, 0.0, 0.0])
    task, pos, rot, reqs = _task(tmp_path, base, seed=5)
    cfg = place_config(tmp_path, "ur5", "x = [-0.5, 0.5]\ny = [-0.5, 0.5]\nstep = 0.05\nz = 0.0")
    res = dc.place(cfg, task, out=tmp_path / "out", figure=False, top=3)
    df = res.candidates.filter(pl.col("reached") == 1.0)
    conf = dc.load_config("ur5", cfg)
    exact = np.array([exact_margin(conf, np.array([r["base_x"], r["base_y"], r["base_z"], r["base_yaw"]]),
                                   pos, rot, reqs)[0] for r in df.to_dicts()])  # fmt: skip
    m = df["margin"].to_numpy()
    ver = df["verified"].to_numpy()
    assert (~ver).any() and ver.sum() >= 3
    assert np.all(m[~ver] >= exact[~ver] * (1 - 1e-9))  # the estimate is an upper bound
    assert_close(m[ver], exact[ver], rtol=1e-7)
    assert_close(res.best(1)["margin"].item(), exact.max(), rtol=1e-7)
    top3 = np.sort(exact)[::-1][:3]
    assert_close(np.sort(res.best(3)["margin"].to_numpy())[::-1], top3, rtol=1e-7)


def test_unmeetable_requirements_exit_1_with_a_one_line_reason(tmp_path, capsys):
    cfg = place_config(
        tmp_path, "planar2", "x = [-0.3, 0.3]\ny = [0.0, 0.0]\nstep = 0.1\nz = [-0.3, 0.3]\nz_step = 0.1"
    )
    pts = np.array([[0.31, 0.0, 0.17], [-0.13, 0.0, 0.29]])
    task = write_task(tmp_path / "task.csv", pts, None, {"acc_lin": [1e4, 1.0]})
    code, out, err = run(["place", str(cfg), str(task), "--out", str(tmp_path / "o"), "--no-figure"], capsys)
    assert code == 1, out + err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "limited at pose 0 by actuator" in lines[0], err
    assert (tmp_path / "o" / "place" / "part-000000.parquet").is_file()


def test_unreachable_task_exit_1_names_the_pose(tmp_path, capsys):
    cfg = place_config(tmp_path, "planar2", "x = [-0.3, 0.3]\ny = [0.0, 0.0]\nstep = 0.1\nz = 0.0")
    task = write_task(tmp_path / "task.csv", np.array([[0.2, 0.0, 0.0], [5.0, 0.0, 0.0]]), None)
    code, out, err = run(["place", str(cfg), str(task), "--out", str(tmp_path / "o"), "--no-figure"], capsys)
    assert code == 1 and "pose 1 is not reached" in err, out + err


@pytest.mark.parametrize(
    ("place", "key"),
    [
        ("x = [0.5, -0.5]\ny = [0, 0]\nstep = 0.1", "place.x"),
        ("x = [0, 1]\ny = [0, 0]", "place.step"),
        ("x = [0, 1]\ny = [0, 0]\nstep = 0.1\nz = [0, 1]", "place.z_step"),
        ('x = [0, 1]\ny = [0, 0]\nstep = 0.1\nyaw = [0, 90]\nyaw_step = 0\nunit = "deg"', "place.yaw_step"),
        ('x = [0, 1]\ny = [0, 0]\nstep = 0.1\nunit = "grad"', "place.unit"),
        ("x = [0, 1]\ny = [0, 0]\nstep = 0.1\nwobble = 1", "place.wobble"),
        ("x = [0, 1]\ny = [0, 0]\nstep = 1e-6", "place"),
    ],
)
def test_bad_place_table_is_one_line_exit_2_nothing_written(tmp_path, capsys, place, key):
    cfg = place_config(tmp_path, "planar2", place)
    task = write_task(tmp_path / "task.csv", np.array([[0.2, 0.0, 0.0]]), None)
    code, out, err = run(["place", str(cfg), str(task), "--out", str(tmp_path / "o")], capsys)
    assert code == 2, out + err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and f": {key}: " in lines[0], err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    ("extra", "col"),
    [({"acc_lin": [-1.0]}, "acc_lin"), ({"point": ["nope"]}, "point"), ({"payload": ["a"]}, "payload")],
)
def test_bad_task_file_is_one_line_exit_2(tmp_path, capsys, extra, col):
    cfg = place_config(tmp_path, "planar2", "x = [0, 0.2]\ny = [0, 0]\nstep = 0.1")
    task = write_task(tmp_path / "task.csv", np.array([[0.2, 0.0, 0.0]]), None, extra)
    code, out, err = run(["place", str(cfg), str(task), "--out", str(tmp_path / "o")], capsys)
    assert code == 2, out + err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and f": {col}: " in lines[0], err
    assert not (tmp_path / "o").exists()


def test_an_object_store_out_is_one_line_exit_2(tmp_path, capsys):
    cfg = place_config(tmp_path, "planar2", "x = [0, 0.2]\ny = [0, 0]\nstep = 0.1")
    task = write_task(tmp_path / "task.csv", np.array([[0.2, 0.0, 0.0]]), None)
    code, out, err = run(["place", cfg, task, "--out", "s3://bucket/place"], capsys)
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert code == 2 and len(lines) == 1 and "local folder" in lines[0], err
