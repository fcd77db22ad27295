"""An arm whose chain has a ``<mimic>`` follower, end to end: ``init --urdf`` (one actuator per
independent joint, the follower named in a note), ``map``, ``verify``, ``inspect``, ``check``,
``retime``, ``stats``, ``record``, ``plot``, ``report``, and a task-space grid refused in one line.

Numbers are checked against the full model (every follower an independent joint, Pinocchio,
``mimic=False``) with S, c rebuilt from the URDF text (tests.helpers.mimic_arms.selection): the
check's motor torques (G = I) against Sᵀ RNEA(S q + c, S q̇, S q̈); the map's operational point
and the recording's composed tip position against the full model's forward kinematics.
"""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import polars as pl
import pytest
import tomllib

from pipeline.viz.recording import read_recording
from tests.helpers import one_line_refusal, run_cli
from tests.helpers.mimic_arms import planar_mimic_urdf, selection
from tests.helpers.recordings import compose
from tests.tolerance import assert_close

FREE = ["joint1", "joint2"]


def _ok(argv: list) -> str:
    code, out, err = run_cli(argv)
    assert code == 0, f"{argv[0]}: exit {code}: {err}"
    return out + err


@pytest.fixture(scope="module")
def arm(tmp_path_factory):
    """The planar mimic arm initialised and mapped (64 configurations, sync scheduler)."""
    tmp = tmp_path_factory.mktemp("mimic")
    urdf, cfg, out = tmp / "arm.urdf", tmp / "arm.toml", tmp / "out"
    urdf.write_text(planar_mimic_urdf())
    text = _ok(["init", "--urdf", urdf, "--frame", "tip", "--to", cfg, "--samples", "64"])
    _ok(["map", cfg, "--out", out, "--scheduler", "sync", "-q"])
    full = pin.buildModelFromXML(planar_mimic_urdf())
    S, c = selection(planar_mimic_urdf(), list(full.names)[1:], FREE)
    return tmp, cfg, out, text, full, S, c


def test_init_prints_the_note_and_writes_one_actuator_per_independent_joint(arm):
    _, cfg, _, text, *_ = arm
    assert "joint joint3 follows joint2: q = 0.5*q_joint2 + 0.1, reduced" in text
    assert "chain base -> tip: 2 joints" in text
    robot = tomllib.loads(cfg.read_text())["robot"]
    assert [a["name"] for a in robot["actuators"]] == FREE
    assert len(robot["gear_ratios"]) == 2 and "locked_joints" not in robot


def test_map_verifies_and_its_operational_point_is_the_full_models(arm):
    _, cfg, out, _, full, S, c = arm
    assert "ok:" in _ok(["verify", cfg, "--out", out])
    cap = pl.read_parquet(str(out / "capability" / "part-*.parquet")).sort("config_id")
    assert "q3" not in cap.columns
    q = cap.select("q1", "q2").to_numpy()
    data, fid = full.createData(), full.getFrameId("tip")
    ref = []
    for qk in q:
        pin.framesForwardKinematics(full, data, S @ qk + c)
        ref.append(data.oMf[fid].translation.copy())
    assert_close(cap.select("op_x", "op_y", "op_z").to_numpy(), np.array(ref))
    manifest = json.loads((out / "manifest.json").read_text())
    assert any("joint joint3 follows joint2" in n for n in manifest["notes"])


def test_inspect_takes_the_independent_joints(arm):
    _, cfg, out, *_ = arm
    doc = json.loads(_ok(["inspect", cfg, "--q", "0.3,-0.4", "-q"]))
    assert doc["q"] == [0.3, -0.4] and np.shape(doc["mass_matrix"]) == (2, 2)
    assert "expected 2 numbers" in one_line_refusal(run_cli(["inspect", cfg, "--q", "0.3,-0.4,0.1"]))


def test_check_torques_are_the_full_models_rnea_contracted_with_s(arm):
    tmp, cfg, _, _, full, S, c = arm
    t = np.linspace(0.0, 1.0, 11)
    q = np.stack([0.4 * np.sin(t), -0.3 + 0.5 * t], axis=1)
    qd = np.stack([0.4 * np.cos(t), np.full_like(t, 0.5)], axis=1)
    qdd = np.stack([-0.4 * np.sin(t), np.zeros_like(t)], axis=1)
    cols = {"t": t} | {f"{p}{i + 1}": x[:, i] for p, x in (("q", q), ("qd", qd), ("qdd", qdd)) for i in range(2)}
    traj = tmp / "traj.csv"
    pl.DataFrame(cols).write_csv(traj)
    _ok(["check", cfg, traj, "--out", tmp / "chk", "-q"])
    got = pl.read_parquet(str(tmp / "chk" / "check" / "part-*.parquet")).sort("sample")
    data = full.createData()
    ref = np.array([S.T @ pin.rnea(full, data, S @ a + c, S @ b, S @ d) for a, b, d in zip(q, qd, qdd)])
    assert_close(got.select("torque1", "torque2").to_numpy(), ref)
    _ok(["retime", cfg, traj, "--out", tmp / "rt", "-q"])
    assert (tmp / "rt" / "retime" / "summary.json").is_file()


def test_derived_outputs_and_the_recording_pose_the_follower(arm):
    _, cfg, out, _, full, S, c = arm
    for cmd in (["stats", cfg, "--out", out, "--scheduler", "sync", "-q"], ["record", cfg, "--out", out, "-q"]):
        _ok(cmd)
    _ok(["plot", cfg, "--out", out, "-q"])
    _ok(["report", cfg, "--out", out, "-q"])
    assert "ok:" in _ok(["verify", cfg, "--out", out])
    r = read_recording(out / "arm.rrd")
    assert "/robot/joints/joint3" in r
    cap = pl.read_parquet(str(out / "capability" / "part-*.parquet")).sort("config_id")
    poses = compose(r, "tip")
    data, fid = full.createData(), full.getFrameId("tip")
    for cid, qk in zip(cap["config_id"], cap.select("q1", "q2").to_numpy()):
        pin.framesForwardKinematics(full, data, S @ qk + c)
        np.testing.assert_allclose(poses[cid], data.oMf[fid].translation, atol=1e-5)  # float32 in Rerun


def test_a_task_space_grid_is_refused_in_one_line(arm):
    tmp, cfg, *_ = arm
    text = cfg.read_text()
    start = text.index("\n[grid]\n") + 1
    end = text.index("\n[", start)
    task = tmp / "task.toml"
    task.write_text(
        text[:start] + '[grid]\nkind = "task"\nbox = { x = [0.5, 1.0], z = [-0.5, 0.5], step = 0.25 }\n' + text[end:]
    )
    line = one_line_refusal(run_cli(["map", task, "--out", tmp / "task_out", "--scheduler", "sync"]))
    assert "grid.kind" in line and "does not model <mimic> joints (joint joint3 follows joint2)" in line
    assert not (tmp / "task_out").exists()


def test_init_leaves_out_the_followers_srdf_rotor_with_a_note(tmp_path):
    urdf, srdf, to = tmp_path / "arm.urdf", tmp_path / "arm.srdf", tmp_path / "arm.toml"
    urdf.write_text(planar_mimic_urdf())
    srdf.write_text(
        '<robot name="mimic3"><rotor_params>'
        + "".join(f'<joint name="{j}" mass="2e-5" gear_ratio="100."/>' for j in ("joint1", "joint2", "joint3"))
        + "</rotor_params></robot>"
    )
    text = _ok(["init", "--urdf", urdf, "--frame", "tip", "--to", to, "--samples", "20", "--srdf", srdf])
    assert "joint joint3: its SRDF rotor (armature 0.2) is not modelled" in text
    acts = tomllib.loads(to.read_text())["robot"]["actuators"]
    assert [a["rotor_inertia"] for a in acts] == pytest.approx([2e-5 * 100**2] * 2, rel=1e-12)


def test_init_locks_a_follower_on_the_chain_whose_leader_is_above_the_root(tmp_path):
    """joint3 mimics joint1; with --root link1, joint1 is above the root, locked at 0, so joint3 is
    locked at 0.5 * 0 + 0.1 and the chain is joint2 alone."""
    urdf, to = tmp_path / "arm.urdf", tmp_path / "arm.toml"
    urdf.write_text(planar_mimic_urdf().replace('<mimic joint="joint2"', '<mimic joint="joint1"'))
    text = _ok(["init", "--urdf", urdf, "--frame", "tip", "--root", "link1", "--to", to, "--samples", "20"])
    assert "chain link1 -> tip: 1 joints" in text
    robot = tomllib.loads(to.read_text())["robot"]
    assert robot["locked_joints"] == {"joint1": 0.0, "joint3": pytest.approx(0.1, abs=1e-15)}
    assert len(robot["actuators"]) == 1
