"""``place`` in a scene (issues 35 and 36): "reached" means reached with a branch proven
collision-free, at the candidate base. The UR5 of the collision tests (a table under the base, a
box in front, the floor) at candidate bases around the scene's own base pose; task poses made by
forward kinematics from that base. Every candidate is verified (``top`` = all), and the reached
fraction of the candidate at the scene's base is recomputed independently: every IK branch of
each pose checked by Pinocchio's own ``computeDistances`` on every pair (no broad phase,
tests/helpers/collision_reference.py), a pose counted when one branch is clear."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin

import pipeline as dc
from pipeline.dce import ik
from pipeline.model.config import load_config
from tests.helpers.collision_reference import BASE_RPY, BASE_XYZ, brute_force, ur5_scene_config
from tests.helpers.placement import write_task


def _config(tmp: Path, spread: float = 1.0) -> Path:
    """The scene's UR5 with candidate bases around the scene's base (``spread`` 0: that base alone)."""
    cfg = ur5_scene_config(tmp, "convex")
    x, y, z = BASE_XYZ
    yaw, dx, dyaw = BASE_RPY[2], 0.05 * spread, 0.3 * spread
    place = (
        f"[place]\nx = [{x - dx}, {x + dx}]\ny = [{y}, {y}]\nstep = 0.05\nz = {z}\n"
        f"yaw = [{yaw - dyaw}, {yaw + dyaw}]\nyaw_step = 0.3\n"
    )
    cfg.write_text(cfg.read_text() + place)
    return cfg


def _random_q(n: int, k: int, seed: int = 5) -> np.ndarray:
    rng = np.random.default_rng(seed)
    q = rng.uniform(-np.pi, np.pi, size=(k, n))
    q[:, 1] = rng.uniform(-2.4, -0.8, size=k)  # mostly above the table
    return q


def _poses(cfg_path: Path, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Target poses: FK in the robot frame of the configurations q, and the same in the world
    (the scene's base B: world = B · robot)."""
    rob = load_config("ur5", cfg_path).robot
    data = rob.model.createData()
    p_r, R_r = [], []
    for qk in q:
        pin.framesForwardKinematics(rob.model, data, qk)
        M = data.oMf[rob.frame_id]
        p_r.append(M.translation.copy())
        R_r.append(M.rotation.copy())
    B = pin.SE3(pin.rpy.rpyToMatrix(*BASE_RPY), np.array(BASE_XYZ))
    p_w = np.array([B.act(p) for p in p_r])
    R_w = np.array([B.rotation @ R for R in R_r])
    return np.array(p_r), np.array(R_r), p_w, R_w


def test_reached_counts_only_collision_free_branches_at_the_candidate_base(tmp_path):
    cfg_path = _config(tmp_path)
    p_r, R_r, p_w, R_w = _poses(cfg_path, _random_q(6, 12))
    task = write_task(tmp_path / "task.csv", p_w, R_w)
    res = dc.place(cfg_path, task, out=tmp_path / "out", figure=False, top=10**6)
    f = res.candidates
    at_base = f.filter((abs(f["base_x"] - BASE_XYZ[0]) < 1e-9) & (abs(f["base_yaw"] - BASE_RPY[2]) < 1e-9)).row(
        0, named=True
    )
    # the independent count: every branch of each pose (closed-form IK in the robot frame, as the
    # candidate at the scene's base sees it), clear by the brute force
    cfg = load_config("ur5", cfg_path)
    sol = ik.solve(ik.Kinematics.of(cfg.robot), p_r, R_r, seeds=16, rng=np.random.default_rng(0))
    ok = sol.reached
    _, touch, _ = brute_force(cfg.robot.description.file, sol.q[ok], "convex")
    clear_pose = np.zeros(len(p_r), dtype=bool)
    clear_pose[sol.target[ok][~touch]] = True
    assert at_base["verified"]
    assert at_base["reached"] == clear_pose.mean()
    assert res.placement.stats["collision_dropped"] > 0  # the scene and the arm's body matter here
    if clear_pose.all():
        assert at_base["margin"] is not None
    else:
        assert at_base["margin"] is None  # null unless every pose is reached collision-free


def test_the_best_bases_branches_are_collision_free(tmp_path):
    """Poses made from configurations that are clear themselves (by the brute force): the scene's
    base reaches every pose collision-free, so it is the best (the only) candidate, and each of its
    chosen branches is clear by the brute force."""
    cfg_path = _config(tmp_path, spread=0.0)
    cfg = load_config("ur5", cfg_path)
    q = _random_q(cfg.robot.n, 40, seed=11)
    _, touch, _ = brute_force(cfg.robot.description.file, q, "convex")
    q = q[~touch][:6]
    assert len(q) == 6
    _, _, p_w, R_w = _poses(cfg_path, q)
    res = dc.place(cfg_path, write_task(tmp_path / "task.csv", p_w, R_w), out=tmp_path / "out", figure=False)
    placement = res.placement
    assert placement.best == 0 and res.candidates["reached"][0] == 1.0
    _, touch_best, _ = brute_force(cfg.robot.description.file, placement.best_q, "convex")
    assert not touch_best.any()
