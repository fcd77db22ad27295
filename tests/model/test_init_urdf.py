"""``init --urdf`` (issue "Bring your own arm"): what it writes, what it refuses (one ``error:``
line, exit 2, nothing written), the drive-limit warning, and ``init``'s paths and header."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
import tomllib

from pipeline.model.config import load_config
from pipeline.model.robot import erd_root
from tests.helpers import run_cli

ROOT = Path(__file__).resolve().parents[2]
UR3 = erd_root() / "ur_description/urdf/ur3_robot.urdf"


def _refused(argv, capsys, *expected: str) -> str:
    code, out, err = run_cli(argv, capsys)
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and lines[0].startswith("error: "), (code, err)
    for e in expected:
        assert e in lines[0], lines[0]
    return lines[0]


def test_frame_missing_lists_candidates_leaves_first(tmp_path, capsys):
    to = tmp_path / "z1.toml"
    line = _refused(
        ["init", "--urdf", "erd:z1_description/urdf/z1.urdf", "--to", to], capsys, "--frame: give the operational frame"
    )
    cands = line.split("candidate frames (leaves first): ")[1].split(", ")
    assert cands[0] == "gripperMover" and "gripperStator" in cands and "world" in cands
    assert not to.exists()
    _refused(["init", "--urdf", "erd:z1_description/urdf/z1.urdf", "--frame", "nope", "--to", to], capsys, "'nope'")


@pytest.mark.parametrize(
    "edit,expected",
    [
        (('effort="150.0"', 'effort="0"'), "joint elbow_joint: limit effort: zero; set <limit effort=...>"),
        (('velocity="3.15"', ""), "joint elbow_joint: limit velocity: missing; set <limit velocity=...>"),
        (('effort="150.0"', 'effort="2e6"'), "joint elbow_joint.peak_torque: peak_torque must be a finite number in"),
    ],
)
def test_missing_or_zero_effort_velocity_refused(edit, expected, tmp_path, capsys):
    text = UR3.read_text()
    assert text.count(edit[0]) == 1
    (tmp_path / "ur3.urdf").write_text(text.replace(edit[0], edit[1]))
    to = tmp_path / "ur3.toml"
    _refused(["init", "--urdf", tmp_path / "ur3.urdf", "--frame", "tool0", "--to", to], capsys, expected)
    assert not to.exists()


def _planar3() -> str:
    """planar3's URDF with joint efforts and speeds (its own limits give 0: no drives stated)."""
    text = (ROOT / "configs/urdf/planar3.urdf").read_text()
    return re.sub(r'effort="[^"]*" velocity="[^"]*"', 'effort="40.0" velocity="2.0"', text)


def _floating_planar3(tmp: Path) -> Path:
    text = _planar3()
    text = text.replace(
        "</robot>",
        '  <link name="world"/>\n  <joint name="base_float" type="floating">\n    <parent link="world"/>\n'
        '    <child link="base_link"/>\n  </joint>\n</robot>',
    )
    p = tmp / "floating.urdf"
    p.write_text(text)
    return p


def test_floating_joint_on_the_chain_suggests_root(tmp_path, capsys):
    urdf = _floating_planar3(tmp_path)
    to = tmp_path / "p.toml"
    _refused(["init", "--urdf", urdf, "--frame", "tip", "--to", to], capsys, "joint base_float", "--root base_link")
    code, _, err = run_cli(["init", "--urdf", urdf, "--frame", "tip", "--to", to, "--root", "base_link"], capsys)
    assert code == 0, err
    cfg = load_config(str(to))
    assert cfg.robot.n == 3 and dict(cfg.robot.locked_joints) == {"base_float": 0.0}
    raw = tomllib.loads(to.read_text())["robot"]
    assert raw["task"] == ["x", "z", "wy"]  # planar chain about world y


def test_written_config_for_so100_and_baxter(tmp_path, capsys):
    to = tmp_path / "so.toml"
    code, out, err = run_cli(
        [
            "init",
            "--urdf",
            "erd:so_arm_description/urdf/so100.urdf",
            "--frame",
            "gripper",
            "--to",
            to,
            "--samples",
            "50",
        ],
        capsys,
    )
    assert code == 0, err
    raw = tomllib.loads(to.read_text())
    assert raw["robot"]["task"] == ["x", "y", "z"] and raw["robot"]["redundancy"] == "exact"
    assert raw["robot"]["locked_joints"] == {"gripper": 0.0}
    assert raw["grid"] == {"kind": "random", "count": 50, "seed": 1}
    assert "fewer than 6" in to.read_text() and "off the chain; neutral 0" in to.read_text()
    assert all(a["speed_torque"] == "flat" and a["peak_torque"] == 35.0 for a in raw["robot"]["actuators"])
    to = tmp_path / "bax.toml"
    argv = ["init", "--urdf", "erd:baxter_description/urdf/baxter.urdf", "--frame", "left_gripper", "--to", to]
    code, out, err = run_cli([*argv, "--samples", "50", "--lock", "left_w2=0.5"], capsys)
    assert code == 0, err
    cfg = load_config(str(to))
    locked = dict(cfg.robot.locked_joints)
    assert cfg.robot.n == 6 and locked["left_w2"] == 0.5 and locked["head_pan"] == 0.0 and len(locked) == 13
    assert "--lock" in to.read_text().splitlines()[0]


def test_locked_value_clamped_into_limits(tmp_path, capsys):
    """A joint off the chain whose limits exclude 0 is locked at the nearest limit, and says so."""
    side = (
        '  <link name="side"><inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.5"/>'
        '<inertia ixx="1e-3" ixy="0" ixz="0" iyy="1e-3" iyz="0" izz="1e-3"/></inertial></link>\n'
        '  <joint name="side_joint" type="revolute"><parent link="link1"/><child link="side"/>'
        '<origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 1 0"/>'
        '<limit lower="0.2" upper="1.0" effort="5" velocity="1"/></joint>\n</robot>'
    )
    (tmp_path / "p.urdf").write_text(_planar3().replace("</robot>", side))
    to = tmp_path / "p.toml"
    code, _, err = run_cli(["init", "--urdf", tmp_path / "p.urdf", "--frame", "tip", "--to", to], capsys)
    assert code == 0, err
    assert dict(load_config(str(to)).robot.locked_joints) == {"side_joint": 0.2}
    assert "neutral 0 clamped into [0.2, 1]" in to.read_text()


def test_rotor_inertia_from_an_srdf(tmp_path, capsys):
    srdf = tmp_path / "ur3.srdf"
    srdf.write_text(
        '<robot name="ur3"><rotor_params>'
        + "".join(
            f'<joint name="{j}" mass="2e-5" gear_ratio="100."/>'
            for j in ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint")
        )
        + "</rotor_params></robot>"
    )
    to = tmp_path / "ur3.toml"
    argv = ["init", "--urdf", "erd:ur_description/urdf/ur3_robot.urdf", "--frame", "tool0", "--to", to]
    code, _, err = run_cli([*argv, "--samples", "50", "--srdf", srdf], capsys)
    assert code == 0, err
    inertia = load_config(str(to)).robot.actuators.rotor_inertia
    np.testing.assert_allclose(inertia, [2e-5 * 100**2] * 3 + [0.0] * 3, rtol=1e-12)  # I_rotor * gear^2


def test_drive_limit_warning(tmp_path, capsys):
    assert load_config("puma560").warnings == ()  # the geared PUMA is within its URDF limits
    text = (ROOT / "configs/ur5.toml").read_text()
    text = text.replace("peak_torque = 150.0, max_speed = 3.15", "peak_torque = 200.0, max_speed = 9.0", 1)
    text = text[: text.index("[grid]")] + '[grid]\nkind = "random"\ncount = 3\nseed = 1\n'
    cfg = tmp_path / "ur5.toml"
    cfg.write_text(text)
    out = tmp_path / "out"
    code, _, err = run_cli(["map", cfg, "--out", out, "--scheduler", "sync", "-q"], capsys)
    assert code == 0, err
    warn = [ln for ln in err.splitlines() if "exceed the URDF limits" in ln]
    assert len(warn) == 1 and warn[0].startswith("warning: ")
    assert (
        "shoulder_pan_joint 200 N*m > effort 150" in warn[0] and "shoulder_pan_joint 9 rad/s > velocity 3.15" in warn[0]
    )
    assert json.loads((out / "manifest.json").read_text())["warnings"] == [warn[0][len("warning: ") :]]


def test_init_paths_valid_anywhere_and_one_header(tmp_path, capsys):
    to = tmp_path / "elsewhere" / "p.toml"
    assert run_cli(["init", "puma560", "--to", to], capsys)[0] == 0
    raw = tomllib.loads(to.read_text())
    paths = [raw["robot"]["urdf"], raw["robot"]["catalog"], raw["selection"]["optimize_catalog"]]
    assert all(Path(p).is_absolute() and Path(p).is_file() for p in paths), paths
    to2 = tmp_path / "again" / "p2.toml"
    assert run_cli(["init", to, "--to", to2], capsys)[0] == 0
    assert to2.read_text().count("# dcmap run configuration, written by") == 1
    load_config(str(to2))


def test_many_joints_get_redundancy_dce_and_map(tmp_path, capsys):
    """11 joints and 6 task rows: C(11, 5) = 462 facet subsets, beyond the exact enumeration, so
    init writes redundancy = "dce" (said in a comment) and the config maps and verifies."""
    from pipeline.model.urdf import Joint, Link, Urdf

    u = Urdf("snake")
    u.links.append(Link("base"))
    parent = "base"
    for k in range(11):
        child = f"l{k}"
        u.links.append(Link(child, mass=0.5, com=(0.05, 0.0, 0.0), inertia=(1e-3, 2e-3, 2e-3, 0.0, 0.0, 0.0)))
        axis = ((0.0, 0.0, 1.0), (0.0, 1.0, 0.0), (1.0, 0.0, 0.0))[k % 3]
        xyz = (0.1, 0.0, 0.0) if k else (0.0, 0.0, 0.0)
        u.joints.append(Joint(f"j{k}", parent, child, xyz, (0, 0, 0), axis=axis, effort=80.0, velocity=2.0))
        parent = child
    u.links.append(Link("tip"))
    u.joints.append(Joint("tip_joint", parent, "tip", (0.1, 0.0, 0.0), (0, 0, 0), kind="fixed"))
    (tmp_path / "snake.urdf").write_text(u.to_xml())
    to, out = tmp_path / "snake.toml", tmp_path / "out"
    code, _, err = run_cli(
        ["init", "--urdf", tmp_path / "snake.urdf", "--frame", "tip", "--to", to, "--samples", "20"], capsys
    )
    assert code == 0, err
    raw = tomllib.loads(to.read_text())["robot"]
    assert raw["redundancy"] == "dce" and len(raw["task"]) == 6 and "C(11,5) = 462" in to.read_text()
    assert run_cli(["map", to, "--out", out, "--scheduler", "sync", "-q"], capsys)[0] == 0
    assert run_cli(["verify", to, "--out", out], capsys)[0] == 0


def test_count_mismatch_names_the_joints(tmp_path, capsys):
    """A spec for the Z1 with 6 actuators and its gripper joint left free says which joints count."""
    text = (
        '[robot]\nurdf = "erd:z1_description/urdf/z1.urdf"\nframe = "gripperStator"\n'
        'task = ["x", "y", "z", "wx", "wy", "wz"]\ngear_ratios = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]\n'
        "actuators = []\n"
    )
    (tmp_path / "z1.toml").write_text(text)
    _refused(
        ["inspect", tmp_path / "z1.toml", "--q", "0,0,0,0,0,0"],
        capsys,
        "expected 7 gear ratios",
        "jointGripper",
        "robot.locked_joints",
    )


def test_task_rows_singular_over_the_grid_refused(tmp_path, capsys):
    """A 3-joint chain whose joints all turn about one world axis but whose frame sits on that axis
    cannot move it: init refuses (one line), and leaves no file."""
    from pipeline.model.urdf import Joint, Link, Urdf

    u = Urdf("spinner")
    u.links += [
        Link("base"),
        Link("a", mass=1.0, inertia=(1e-2, 1e-2, 1e-2, 0, 0, 0)),
        Link("b", mass=1.0, inertia=(1e-2, 1e-2, 1e-2, 0, 0, 0)),
        Link("c", mass=1.0, inertia=(1e-2, 1e-2, 1e-2, 0, 0, 0)),
    ]
    for k, (p, c) in enumerate((("base", "a"), ("a", "b"), ("b", "c"))):
        u.joints.append(Joint(f"j{k}", p, c, (0.0, 0.0, 0.1), (0, 0, 0), axis=(0, 0, 1), effort=10.0, velocity=2.0))
    (tmp_path / "s.urdf").write_text(u.to_xml())
    to = tmp_path / "s.toml"
    _refused(
        ["init", "--urdf", tmp_path / "s.urdf", "--frame", "c", "--to", to, "--samples", "30"],
        capsys,
        "robot.task: the task rows",
        "are singular in 30 of 30",
    )
    assert not to.exists()
