"""Task-space defaults that reach (issue 33): on three 7-joint arms (the Franka Panda, the xArm7 and
a TIAGo Pro arm chain made by ``init --urdf``), the IK of a task map at its default settings
(``[grid] kind = "task"`` with no IK keys: 16 seeds, joint 7 held on 8 values, then the run-time
refinement rule of :mod:`pipeline.dce.ik_continuum`) reaches at least 99.5 % of 1 000 poses made by
Pinocchio's forward kinematics at random configurations within the joint limits; every reported
solution is checked by Pinocchio's FK and the URDF limits. The rule itself: nested levels, and
reached targets are never refined."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from tests.helpers import ROOT
from tests.helpers.kinematics import fk

POSES = 1000
TIAGO = "erd:tiago_pro_description/robots/tiago_pro.urdf"


def task_config(robot: str, tmp: Path) -> Path:
    """configs/<robot>.toml (or the TIAGo Pro chain) with a task grid of default IK settings."""
    if robot == "tiago_pro":
        from pipeline.cli import main

        cfg = tmp / "tiago_pro.toml"
        argv = ["init", "--urdf", TIAGO, "--frame", "arm_left_tool_link", "--lock", "torso_lift_joint=0.1"]
        try:
            main([*argv, "--to", str(cfg), "-q"])
        except SystemExit as e:
            assert e.code in (0, None)
        text = cfg.read_text()
    else:
        text = (ROOT / "configs" / f"{robot}.toml").read_text().replace('"../catalogs/', f'"{ROOT}/catalogs/')
        text = text.replace('urdf = "urdf/', f'urdf = "{ROOT}/configs/urdf/')
    head, _, rest = text.partition("\n[grid]\n")
    rest = rest[rest.index("\n[") :] if "\n[" in rest else ""
    grid = '[grid]\nkind = "task"\nbox = { x = [0.3, 0.4], y = [0.0, 0.0], z = [0.3, 0.3], step = 0.1 }\n'
    out = tmp / f"{robot}_task.toml"
    out.write_text(head + "\n" + grid + rest)
    return out


@pytest.mark.slow
@pytest.mark.parametrize("robot", ["panda", "xarm7", "tiago_pro"])
def test_default_settings_reach_fk(robot: str, tmp_path: Path) -> None:
    from pipeline.dce.ik import Kinematics
    from pipeline.jobs.taskspace import solve_targets
    from pipeline.model.config import load_config

    cfg = load_config(robot, task_config(robot, tmp_path))
    grid, rob = cfg.grid, cfg.robot
    assert rob.n == 7 and grid.continuum_joints == (6,)
    assert (grid.seeds, grid.continuum_samples) == (16, 8)  # the defaults, not set in the config
    kin = Kinematics.of(rob)
    rng = np.random.default_rng(2026)
    q = kin.lower + (kin.upper - kin.lower) * rng.random((POSES, rob.n))
    P, R = fk(rob, q)
    sol = solve_targets(kin, grid, P, R, np.random.default_rng([0, 0]))  # type: ignore[arg-type]
    ok = sol.reached
    reached = np.unique(sol.target[ok])
    assert len(reached) >= 0.995 * POSES, f"{robot}: {len(reached)} of {POSES}"
    # every solution reaches its target (Pinocchio) within the URDF limits
    Pq, Rq = fk(rob, sol.q[ok])
    assert np.linalg.norm(Pq - P[sol.target[ok]], axis=1).max() <= 1e-6
    ang = [np.linalg.norm(pin.log3(a @ b.T)) for a, b in zip(Rq, R[sol.target[ok]])]
    assert max(ang) <= 1e-6
    assert np.all(sol.q[ok] >= rob.lower - 1e-12) and np.all(sol.q[ok] <= rob.upper + 1e-12)
    B = grid.seeds * grid.continuum_samples
    assert sol.branch.max() < B  # config ids stay pose * B + branch


def test_levels_are_nested_and_reached_targets_are_not_refined(tmp_path: Path) -> None:
    from pipeline.dce import ik
    from pipeline.dce.ik_continuum import level_values, solve_refined
    from pipeline.model.config import load_config

    lo, hi = np.array([-2.0]), np.array([2.0])
    v0, v1, v2 = (level_values(lo, hi, 8, k)[:, 0] for k in range(3))
    assert len(v0) == 8 and len(v1) == 16 and len(v2) == 48
    every1 = lo[0] + (np.arange(24) + 0.5) * 4.0 / 24  # midpoints of 24 bins: level 0 and 1 together
    np.testing.assert_allclose(np.sort(np.concatenate([v0, v1])), every1, rtol=0, atol=1e-15)
    assert len(level_values(np.zeros(2), np.ones(2), 2, 1)) == 36 - 4  # d = 2: the new combinations
    # poses the grid reaches: the refined solve is the grid's solve itself (same rng stream, no extra rows)
    cfg = load_config("panda", task_config("panda", tmp_path))
    kin = ik.Kinematics.of(cfg.robot)
    q = np.array([[0.0, -0.7854, 0.0, -2.3562, 0.0, 1.5708, lo7] for lo7 in (0.3, 0.7)])
    q[:, 6] = kin.lower[6] + (np.arange(8)[[2, 5]] + 0.5) * (kin.upper[6] - kin.lower[6]) / 8  # on the grid
    P, R = fk(cfg.robot, q)
    fv = level_values(kin.lower[6:], kin.upper[6:], 8, 0)
    a = ik.solve(kin, P, R, seeds=16, rng=np.random.default_rng(1), fixed=(6,), fixed_values=fv)
    b = solve_refined(kin, P, R, seeds=16, rng=np.random.default_rng(1), fixed=(6,), samples=8, max_values=4096)
    assert a.reached.all() and len(np.unique(a.target)) == 2
    for x, y in zip((a.target, a.branch, a.q), (b.target, b.branch, b.q)):
        np.testing.assert_array_equal(x, y)
