"""The UR arms' closed-form IK (pipeline.dce.ik_ur): detection from the kinematic structure,
FK(IK(FK(q))) = FK(q) by Pinocchio, q among the branches, the branch count against a brute-force
numeric count, the polish of a slightly perturbed geometry, and IK completeness through the map."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pinocchio as pin
import polars as pl
import pytest

from pipeline.dce.ik import Kinematics, solve
from pipeline.jobs.mapping import MapOptions
from pipeline.jobs.maps import run_map
from pipeline.model.config import load_config
from pipeline.model.taskgrid import matrix_to_quat
from tests.helpers import task_config
from tests.helpers.collision_reference import brute_force
from tests.helpers.kinematics import fk, rot_angle

ROOT = Path(__file__).resolve().parents[2]


def ur3_config(tmp: Path) -> Path:
    """configs/ur5.toml with robot_descriptions' UR3 URDF (example-robot-data's ur3_robot.urdf)."""
    text = (ROOT / "configs" / "ur5.toml").read_text().replace("ur5_robot.urdf", "ur3_robot.urdf")
    p = tmp / "ur3.toml"
    p.write_text(text.replace('name = "ur5"', 'name = "ur3"'))
    return p


def regular_sample(rob, count: int, seed: int, bound: float = 50.0) -> np.ndarray:
    """``count`` configurations uniform within the limits with cond J < ``bound`` (SI units)."""
    rng = np.random.default_rng(seed)
    q = rob.lower + (rob.upper - rob.lower) * rng.random((4 * count, rob.n))
    data = rob.model.createData()
    cond = np.array(
        [
            np.linalg.cond(pin.computeFrameJacobian(rob.model, data, qi, rob.frame_id, pin.LOCAL_WORLD_ALIGNED))
            for qi in q
        ]
    )
    return q[cond < bound][:count]


def among(found: np.ndarray, q: np.ndarray) -> bool:
    d = (found - q + np.pi) % (2 * np.pi) - np.pi
    return bool((np.abs(d).max(axis=1) < 1e-4).any())


def solve_at_fk_poses(rob, kin: Kinematics, q: np.ndarray):
    """The IK (ik = "auto") of the poses FK(q); asserts that Pinocchio's FK of every reached
    solution equals its target (1e-6 m, 1e-6 rad) within the limits. (solutions, (N,) bool: q
    modulo 2π among its target's branches)."""
    P, R = fk(rob, q)
    sol = solve(kin, P, R, rng=np.random.default_rng(0))
    ok = sol.reached
    Pq, Rq = fk(rob, sol.q[ok])
    t = sol.target[ok]
    assert np.linalg.norm(Pq - P[t], axis=1).max() <= 1e-6
    assert rot_angle(Rq, R[t]).max() <= 1e-6
    assert rob.within_limits(sol.q[ok]).all()
    return sol, np.array([among(sol.q[ok][t == i], q[i]) for i in range(len(q))])


@pytest.fixture(scope="module")
def robots(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("ur3")
    return {"ur5": load_config("ur5").robot, "ur10": load_config("ur10").robot,
            "ur3": load_config(str(ur3_config(tmp))).robot}  # fmt: skip


def test_detected_from_the_structure_not_the_name(robots):
    for name, rob in robots.items():
        kin = Kinematics.of(rob)
        assert kin.ur is not None and kin.pieper is None, name
        assert kin.ur.exact, name
    for name in ("puma560", "panda", "planar3"):
        assert Kinematics.of(load_config(name).robot).ur is None, name


@pytest.mark.parametrize("arm", ["ur3", "ur5", "ur10"])
def test_fk_of_ik_equals_the_target_and_q_is_among_the_branches(robots, arm):
    rob = robots[arm]
    kin = Kinematics.of(rob)
    sol, found = solve_at_fk_poses(rob, kin, regular_sample(rob, 300, 3))
    assert np.mean(found) >= 0.99, np.flatnonzero(~found)
    assert np.bincount(sol.target[sol.reached]).max() <= 8


def test_branch_count_equals_a_brute_force_numeric_count(robots):
    """On a few poses, the closed form's branches (modulo 2π) are exactly those the numeric DLS
    finds from 400 random seeds (deduplicated by the same branch rule)."""
    rob = robots["ur5"]
    kin = Kinematics.of(rob)
    q = regular_sample(rob, 6, 11)
    P, R = fk(rob, q)
    closed = solve(kin, P, R, rng=np.random.default_rng(0))
    brute = solve(kin, P, R, rng=np.random.default_rng(1), seeds=400, analytic=False, max_iter=60)
    counts = []
    for i in range(len(q)):
        a = closed.q[closed.reached & (closed.target == i)]
        b = brute.q[brute.reached & (brute.target == i)]
        assert len(a) == len(b), f"pose {i}: {len(a)} closed-form branches, {len(b)} numeric"
        assert all(among(a, s) for s in b), f"pose {i}: a numeric branch missing from the closed form"
        counts.append(len(a))
    print(f"UR5 branches per pose (closed form = brute force): {counts}")
    assert max(counts) == 8


def test_an_approximate_geometry_is_polished_to_the_tolerance(robots):
    """A UR5 whose elbow and wrist placements are off by 20 µm and 50 µrad (a calibrated arm): the
    closed form is approximate (``exact`` False), the polish reaches every pose at 1e-6 m / rad."""
    rob = robots["ur5"]
    model = pin.Model(rob.model)
    for j, dt in ((3, [2e-5, 0.0, -1e-5]), (5, [0.0, 1.5e-5, 0.0])):
        M = model.jointPlacements[j]
        model.jointPlacements[j] = pin.SE3(M.rotation @ pin.exp3(np.array([5e-5, 0.0, 0.0])), M.translation + dt)
    bent = replace(rob, model=model)
    kin = Kinematics.of(bent)
    assert kin.ur is not None and not kin.ur.exact
    _, found = solve_at_fk_poses(bent, kin, regular_sample(bent, 200, 5))
    assert np.mean(found) >= 0.99


def test_ik_completeness_of_the_ur5_through_the_map(robots, tmp_path):
    """Issue 25's completeness check for the UR5 (ik = "auto": the closed form): poses FK(q_s) of
    regular configurations as a poses file, mapped; ≥ 99.5 % reached, q_s among the branches of
    ≥ 99 %. The map keeps only branches proven collision-free (issue 35: the UR5 URDF has collision
    meshes), so the q_s are those clear of the arm's own body by Pinocchio's ``computeDistances``
    on every pair (tests/helpers/collision_reference.py)."""
    rob = robots["ur5"]
    q = regular_sample(rob, 800, 7)
    q = q[~brute_force(rob.description.file, q, "convex", scene=False, margin=0.0)[1]][:400]
    assert len(q) >= 300
    P, R = fk(rob, q)
    quat = matrix_to_quat(R)
    cols = dict(zip(["x", "y", "z", "qx", "qy", "qz", "qw"], np.column_stack([P, quat]).T))
    pl.DataFrame(cols).write_csv(tmp_path / "poses.csv")
    cfg = task_config(tmp_path, '[grid]\nkind = "task"\nposes = "poses.csv"\n', robot="ur5")
    run_map("x", str(cfg), tmp_path / "out", options=MapOptions(scheduler="sync", chunk=200, progress=False))
    ts = pl.read_parquet(tmp_path / "out" / "taskspace" / "*.parquet")
    reached = ts.group_by("voxel_id").agg(pl.col("reached").any()).sort("voxel_id")["reached"].to_numpy()
    sols = ts.filter(pl.col("reached"))
    sq, sv = sols.select([f"q{i}" for i in range(1, 7)]).to_numpy(), sols["voxel_id"].to_numpy()
    found = np.array([among(sq[sv == i], q[i]) for i in range(len(q))])
    Pq, Rq = fk(rob, sq)
    assert np.linalg.norm(Pq - P[sv], axis=1).max() <= 1e-6 and rot_angle(Rq, R[sv]).max() <= 1e-6
    print(f"UR5 IK completeness: reached {reached.mean():.2%}, q_s among branches {found.mean():.2%}")
    assert reached.mean() >= 0.995 and found.mean() >= 0.99
