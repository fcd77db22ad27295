"""Bring your own arm, end to end (slow tier): ``init --urdf`` then ``map``, ``stats``, ``record``,
``plot`` and ``verify`` with no edit of the written config, for seven example-robot-data arms.
The test passes ``--samples`` (a small grid; the written default is for users) and runs the
commands in-process on the sync scheduler.

For UR3 and Z1, ‖v̇‖_b at rest is checked against an independent LP on a Pinocchio model built
here from the URDF (its own ``effortLimit`` as the torque box): along the reported worst direction
the LP's largest acceleration equals ‖v̇‖_b, along random directions it is never below it."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import polars as pl
import pytest
from scipy.optimize import linprog

from pipeline.model.robot import erd_root
from tests.helpers import run_cli

ARMS = {
    "ur3": ("erd:ur_description/urdf/ur3_robot.urdf", "tool0"),
    "z1": ("erd:z1_description/urdf/z1.urdf", "gripperStator"),
    "kinova": ("erd:kinova_description/robots/kinova.urdf", "j2s6s200_end_effector"),
    "so100": ("erd:so_arm_description/urdf/so100.urdf", "gripper"),
    "baxter_left": ("erd:baxter_description/urdf/baxter.urdf", "left_gripper"),
    "xarm7": ("erd:xarm_description/urdf/xarm7.urdf", "link_eef"),
    "panda": ("erd:panda_description/urdf/panda.urdf", "panda_link8"),
}
#: Joints the chain of each arm must have, in order (the rest locked automatically).
CHAIN = {"so100": 5, "baxter_left": 7, "panda": 7, "z1": 6, "ur3": 6, "kinova": 6, "xarm7": 7}


def _ok(argv, capsys) -> str:
    code, out, err = run_cli(argv, capsys)
    assert code == 0, f"{argv[0]}: exit {code}: {err}"
    return out + err


@pytest.mark.slow
@pytest.mark.parametrize("arm", sorted(ARMS))
def test_init_urdf_then_every_command(arm, tmp_path, capsys):
    urdf, frame = ARMS[arm]
    cfg, out = tmp_path / f"{arm}.toml", tmp_path / "out"
    t0 = time.perf_counter()
    _ok(["init", "--urdf", urdf, "--frame", frame, "--to", cfg, "--samples", "120"], capsys)
    text = cfg.read_text()
    _ok(["map", cfg, "--out", out, "--scheduler", "sync", "-q"], capsys)
    _ok(["stats", cfg, "--out", out, "--scheduler", "sync", "-q"], capsys)
    _ok(["record", cfg, "--out", out, "-q"], capsys)
    _ok(["plot", cfg, "--out", out, "-q"], capsys)
    assert "ok" in _ok(["verify", cfg, "--out", out], capsys)
    assert time.perf_counter() - t0 < 60, "over a minute"
    assert cfg.read_text() == text  # no edit
    # the URDF's effort/velocity are the actuators, joint by joint
    model = pin.buildModelFromUrdf(str(erd_root() / urdf[4:]))
    from pipeline.model.config import load_config

    rc = load_config(str(cfg))
    assert rc.robot.n == CHAIN[arm] and not rc.warnings
    for name, act in zip(rc.robot.joint_names, rc.robot.actuators.actuators):
        j = model.getJointId(name)
        assert act.peak_torque == model.effortLimit[model.joints[j].idx_v]
        assert act.max_speed == model.velocityLimit[model.joints[j].idx_v]
        assert act.speed_torque == "flat"
    manifest = json.loads((out / "manifest.json").read_text())
    assert any("rotor inertia 0" in n for n in manifest["notes"])
    assert (out / "stats").is_dir() and any((out / "figures").iterdir())
    if arm in ("ur3", "z1"):
        _check_against_lp(arm, out, model, frame)


def _lp_max(K: np.ndarray, g: np.ndarray, box: np.ndarray, d: np.ndarray) -> float:
    """max s such that K (tau - g) = [s d; 0] with |tau| <= box: the largest linear acceleration
    along unit d [m/s^2] at rest with zero angular acceleration (variables s, tau)."""
    n = len(box)
    a_eq = np.hstack([-np.concatenate([d, np.zeros(3)])[:, None], K])
    res = linprog(
        np.r_[-1.0, np.zeros(n)],
        A_eq=a_eq,
        b_eq=K @ g,
        bounds=[(0, None)] + [(-b, b) for b in box],
        method="highs",
    )
    assert res.status == 0, res.message
    return -res.fun


def _check_against_lp(arm: str, out: Path, model: pin.Model, frame: str) -> None:
    if arm == "z1":  # the gripper joint, locked at 0 by init
        model = pin.buildReducedModel(model, [model.getJointId("jointGripper")], pin.neutral(model))
    fid = model.getFrameId(frame, pin.FrameType.BODY)
    data = model.createData()
    box = np.asarray(model.effortLimit)
    cap = pl.read_parquet(out / "capability").filter(~pl.col("singular") & pl.col("gravity_feasible")).sort("config_id")
    rng = np.random.default_rng(5)
    n = model.nv
    for row in cap.head(4).iter_rows(named=True):
        q = np.array([row[f"q{i + 1}"] for i in range(n)])
        A = pin.crba(model, data, q)
        A = np.triu(A) + np.triu(A, 1).T
        g = pin.computeGeneralizedGravity(model, data, q)
        J = pin.computeFrameJacobian(model, data, q, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        K = J @ np.linalg.inv(A)  # task acceleration per joint torque, at rest

        worst = np.array([row["worst_acc_lin_x"], row["worst_acc_lin_y"], row["worst_acc_lin_z"]])
        assert _lp_max(K, g, box, worst) == pytest.approx(row["acc_lin_max"], rel=1e-7)
        for _ in range(20):
            d = rng.normal(size=3)
            assert _lp_max(K, g, box, d / np.linalg.norm(d)) >= row["acc_lin_max"] * (1 - 1e-9)
