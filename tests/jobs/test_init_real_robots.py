"""Real robots from ``init --urdf`` alone (issue 34): what the chain cannot feel is noted, not
refused (PR2, TIAGo); the opt-in inertia repair; prismatic joints in N and m/s; the printed chain
and its ``--root`` hint; placeholder SRDF rotor data flagged and ``--rotor none``."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import tomllib

from pipeline.model.config import load_config
from pipeline.model.robot import erd_root, urdf_model
from pipeline.model.urdf_inertia import inertia_defect, repaired_inertia
from pipeline.model.urdf_load import parse_urdf
from tests.helpers import run_cli
from tests.helpers.urdf_edits import init_argv, planar3_urdf, refused

PR2 = erd_root() / "pr2_description/urdf/pr2.urdf"
TIAGO = erd_root() / "tiago_description/robots/tiago.urdf"


def _rot(a: float, b: float, c: float) -> np.ndarray:
    return pin.rpy.rpyToMatrix(a, b, c)


def test_repair_of_pr2s_moments_and_principal_axes_kept():
    """(1, 1, 10)e-3 -> (5, 5, 10)e-3 (the issue's example), in a rotated frame too: the repaired
    tensor is R diag(5, 5, 10)e-3 Rᵀ, its principal axes those of the input."""
    In = np.diag([1e-3, 1e-3, 10e-3])
    np.testing.assert_allclose(repaired_inertia(In), np.diag([5e-3, 5e-3, 10e-3]), rtol=0, atol=1e-15)
    R = _rot(0.3, -1.1, 2.0)
    np.testing.assert_allclose(repaired_inertia(R @ In @ R.T), R @ np.diag([5e-3, 5e-3, 10e-3]) @ R.T, atol=1e-15)


def test_repaired_tensors_are_physical():
    """Random invalid tensors: the repair is valid by the independent test (eigenvalues of I >= 0
    and each <= the sum of the other two) and moves a valid tensor by nothing."""
    rng = np.random.default_rng(3)
    for _ in range(200):
        R = _rot(*rng.uniform(-3, 3, 3))
        In = R @ np.diag(rng.uniform(-1, 2, 3)) @ R.T
        J = repaired_inertia(In)
        e = np.linalg.eigvalsh(J)
        tol = 1e-12 * max(np.trace(J), 1.0)
        assert e.min() >= -tol and e[0] + e[1] >= e[2] - tol
        assert inertia_defect(J) is None
        if inertia_defect(In) is None:
            np.testing.assert_allclose(J, In, atol=1e-12)


def test_valid_urdf_untouched_bit_for_bit_by_the_repair_option():
    data = (erd_root() / "ur_description/urdf/ur5_robot.urdf").read_bytes()
    a, b = parse_urdf(data, "ur5"), parse_urdf(data, "ur5", repair=True)
    assert a.xml == b.xml and a.inertials == b.inertials and not b.warnings


def test_tiago_antenna_repaired_on_request():
    info = parse_urdf(TIAGO.read_bytes(), "tiago", repair=True)
    assert not info.defects
    line = next(w for w in info.warnings if "base_antenna_left_link" in w)
    assert "inertia repaired" in line and "->" in line and "relative change" in line
    assert inertia_defect(info.inertials["base_antenna_left_link"].matrix()) is None


def test_ignored_inertia_cannot_change_the_dynamics():
    """The rule itself, checked by physics: PR2's sensor_mount_link rides the prismatic torso only.
    Two different valid tensors for it give the same M(q) and g(q) of the left arm + torso chain."""
    text = PR2.read_text()
    locked = {j: 0.0 for j in _pr2_off_chain()}
    models = []
    for izz in ("0.002", "0.0005"):
        edited = re.sub(
            r'(<link name="sensor_mount_link">.*?<inertia )[^/]*/>',
            rf'\g<1>ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="{izz}"/>',
            text,
            count=1,
            flags=re.S,
        )
        models.append(urdf_model(edited, "pr2", locked, "pr2")[0])
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = pin.randomConfiguration(models[0])
        qd = rng.normal(size=models[0].nv)
        outs = [(pin.crba(m, m.createData(), q), pin.rnea(m, m.createData(), q, qd, np.zeros(m.nv))) for m in models]
        np.testing.assert_allclose(outs[0][0], outs[1][0], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(outs[0][1], outs[1][1], rtol=1e-12, atol=1e-12)


def _pr2_off_chain() -> list[str]:
    info = parse_urdf(PR2.read_bytes(), "pr2")
    chain = {j.name for j in info.path(info.root, "l_gripper_tool_frame") or []}
    return [j.name for j in info.joints.values() if j.moving and j.name not in chain and not j.mimic] + [
        j.name for j in info.joints.values() if j.moving and j.mimic and j.name not in chain
    ]


def test_pr2_left_arm_maps_with_its_off_chain_defects_noted(tmp_path):
    to = tmp_path / "pr2.toml"
    code, out, err = run_cli(["init", "--urdf", PR2, "--frame", "l_gripper_tool_frame", "--to", to, "--samples", "20"])
    assert code == 0, err
    notes = [ln for ln in err.splitlines() if ln.startswith("note: ")]
    assert any(
        "link sensor_mount_link: inertia ignored (it only translates with the prismatic joint torso_lift_joint" in n
        for n in notes
    ), err
    # the chain, with linear units on the prismatic torso, and the --root hint
    assert "torso_lift_joint  prismatic  effort 10000 N  velocity 0.013 m/s" in out
    assert "l_elbow_flex_joint  revolute  effort 30 N*m  velocity 3.3 rad/s" in out
    assert "hint: the chain starts with the prismatic joint torso_lift_joint" in out and "--root torso_lift_link" in out
    text = to.read_text()
    assert re.search(r'name = "torso_lift_joint".*# 10000 N, 0.013 m/s', text)
    code, _, err = run_cli(["map", to, "--out", tmp_path / "out", "--scheduler", "sync", "-q"])
    assert code == 0, err
    man = json.loads((tmp_path / "out/manifest.json").read_text())
    assert any("sensor_mount_link: inertia ignored" in n for n in man["notes"])
    code, out, err = run_cli(["inspect", to, "--q", "0.1,0,0,0,-0.5,0,-0.5,0", "--json"])
    acts = json.loads(out)["actuators"]
    assert acts["peak_torque_unit"][:2] == ["N", "N*m"] and acts["max_speed_unit"][:2] == ["m/s", "rad/s"]


def test_tiago_inits_with_its_antenna_noted(tmp_path):
    code, _, err = run_cli(
        ["init", "--urdf", TIAGO, "--frame", "arm_tool_link", "--to", tmp_path / "t.toml", "--samples", "20"]
    )
    assert code == 0, err
    assert "link base_antenna_left_link: inertia ignored (no chain joint moves it" in err


def test_a_defect_the_chain_feels_names_both_ways_out_and_the_repair_maps(tmp_path):
    bad = planar3_urdf(
        a=('iyy="0.04000000000000001" iyz="0" izz="0.04000000000000001"', 'iyy="0.04000000000000001" iyz="0" izz="0.9"')
    )
    refused(
        init_argv(tmp_path, bad),
        "link link2: inertia: expected principal moments",
        "--root",
        "--repair-inertia",
        "robot.repair_inertia = true",
        "joint2 rotates it",
    )
    code, _, err = run_cli(init_argv(tmp_path, bad, "--repair-inertia"))
    assert code == 0, err
    assert "warning: " in err and "link link2: inertia repaired" in err
    cfg = tmp_path / "arm.toml"
    assert tomllib.loads(cfg.read_text())["robot"]["repair_inertia"] is True
    code, _, err = run_cli(["map", cfg, "--out", tmp_path / "out", "--scheduler", "sync", "-q"])
    assert code == 0, err
    man = json.loads((tmp_path / "out/manifest.json").read_text())
    assert any("link link2: inertia repaired" in w for w in man["warnings"])
    # the model holds the repaired tensor: Σ's clipped eigenvalue makes izz = ixx' + iyy'
    In = load_config("x", cfg).robot.model.inertias[2].inertia
    assert inertia_defect(In) is None


def test_effort_outlier_gets_a_root_hint(tmp_path):
    text = (erd_root() / "ur_description/urdf/ur3_robot.urdf").read_text()
    text = text.replace('effort="330.0"', 'effort="9000.0"', 1)
    code, out, err = run_cli(init_argv(tmp_path, text, "--frame", "tool0"))
    assert code == 0, err
    assert "hint: joint shoulder_pan_joint's effort 9000 N*m is more than 20x the median" in out


def test_placeholder_rotor_data_flagged_and_rotor_none(tmp_path):
    urdf = erd_root() / "talos_data/robots/talos_left_arm.urdf"
    argv = ["init", "--urdf", urdf, "--frame", "gripper_left_base_link", "--to", tmp_path / "t.toml", "--samples", "20"]
    code, _, err = run_cli(argv)
    assert code == 0, err
    assert "the same rotor inertia 1e-05 kg*m^2 and gear ratio 100 on every chain joint" in err
    assert "0.1 kg*m^2 reflected to each joint" in err and "--rotor none" in err
    acts = tomllib.loads((tmp_path / "t.toml").read_text())["robot"]["actuators"]
    assert all(a["rotor_inertia"] == pytest.approx(0.1, rel=1e-12) for a in acts)
    code, _, err = run_cli(argv + ["--rotor", "none", "--force"])
    assert code == 0, err and "rotor inertia" not in err
    acts = tomllib.loads((tmp_path / "t.toml").read_text())["robot"]["actuators"]
    assert all(a["rotor_inertia"] == 0.0 for a in acts)


def test_generated_config_reads_back_identically(tmp_path):
    """The generated TOML parses (tomllib) to exactly what init meant: the config it loads has the
    URDF's limits per joint."""
    code, _, err = run_cli(
        [
            "init",
            "--urdf",
            PR2,
            "--frame",
            "r_gripper_tool_frame",
            "--to",
            tmp_path / "r.toml",
            "--samples",
            "20",
            "--root",
            "torso_lift_link",
        ],
    )
    assert code == 0, err
    cfg = load_config("x", tmp_path / "r.toml")
    info = parse_urdf(Path(PR2).read_bytes(), "pr2")
    for name, a in zip(cfg.robot.joint_names, cfg.robot.actuators.actuators, strict=True):
        assert a.peak_torque == info.joints[name].effort and a.max_speed == info.joints[name].velocity
