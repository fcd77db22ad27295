"""``init``'s speed level and moving point discriminate (issue 34), on three arms: the level is
within every joint's speed limit in >= 90 % of the probe configurations, by an independent
computation (J from Pinocchio, J⁺ = A⁻¹Jᵀ(JA⁻¹Jᵀ)⁻¹ by numpy, the worst direction of each joint's
row ‖(J⁺)_j,v‖ checked against random directions); the moving point is met in 25–75 % of the
configurations of the map ``init``'s config writes."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import polars as pl
import pytest
import tomllib

from pipeline.model.config import load_config
from tests.helpers import run_cli

ARMS = [
    ("erd:ur_description/urdf/ur3_robot.urdf", "tool0"),
    ("erd:panda_description/urdf/panda.urdf", "panda_hand"),
    ("erd:so_arm_description/urdf/so101.urdf", "gripper_frame_link"),
]


def _within(cfg, v: float, count: int) -> float:
    """Fraction of the first ``count`` grid configurations where every joint's worst-case speed
    at task speed v [m/s] is within its limit (independent of dcmap's DCE code)."""
    rob = cfg.robot
    model, data = rob.model, rob.model.createData()
    rows = list(rob.task_rows)
    lin = [k for k, r in enumerate(rows) if r < 3]
    qs = rob.wrap(cfg.grid.chunk(0, count, 0))
    rng = np.random.default_rng(0)
    u = rng.normal(size=(2000, len(lin)))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    ok = 0
    for q in qs:
        J = pin.computeFrameJacobian(model, data, q, rob.frame_id, pin.LOCAL_WORLD_ALIGNED)[rows]
        A = pin.crba(model, data, q)
        A = np.triu(A) + np.triu(A, 1).T + rob.transmission.T @ np.diag(rob.actuators.rotor_inertia) @ rob.transmission
        Ai = np.linalg.inv(A)
        if np.linalg.cond(J) > 1e8:
            continue
        Jp = Ai @ J.T @ np.linalg.inv(J @ Ai @ J.T)
        R = (rob.transmission @ Jp)[:, lin]
        worst = np.linalg.norm(R, axis=1) * v
        sampled = np.max(np.abs(u @ R.T), axis=0) * v  # random directions never exceed the row norm
        assert np.all(sampled <= worst * (1 + 1e-12))
        ok += bool(np.all(worst <= rob.actuators.max_speed * (1 + 1e-9)))
    return ok / len(qs)


@pytest.mark.slow
@pytest.mark.parametrize("urdf,frame", ARMS, ids=[a[1] for a in ARMS])
def test_level_within_limits_and_moving_point_discriminates(urdf, frame, tmp_path):
    to = tmp_path / "arm.toml"
    code, _, err = run_cli(["init", "--urdf", urdf, "--frame", frame, "--to", to, "--samples", "600"])
    assert code == 0, err
    raw = tomllib.loads(to.read_text())
    v = raw["levels"][0]["vel_lin"]
    moving = next(p for p in raw["points"] if p["name"] == "moving")
    assert moving["vel_lin"] == v
    cfg = load_config("x", to)
    assert _within(cfg, v, 200) >= 0.9  # the probe: the grid's first 200
    code, _, err = run_cli(["map", to, "--out", tmp_path / "out", "--scheduler", "sync", "-q"])
    assert code == 0, err
    df = pl.read_parquet(sorted((tmp_path / "out" / "capability").glob("*.parquet")))
    met = df["point_moving_scale"].to_numpy() >= 1.0
    assert 0.2 <= met.mean() <= 0.8, met.mean()  # 600 configurations around the probe's 25-75 %
