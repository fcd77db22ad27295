"""The URDF input gate of ``init --urdf`` and of the config loader (issue 32): each bad input is
one ``error:`` line, exit 2, no traceback, and nothing written or replaced; names from a URDF
never become TOML; the checks run in time linear in the file (no hang on a cycle)."""

from __future__ import annotations

import os
import re
from pathlib import Path

import pytest
import tomllib

from pipeline.model.config import load_config
from tests.helpers import run_cli
from tests.helpers.urdf_edits import init_argv, planar3_urdf, refused


def test_joint_name_with_a_newline_cannot_inject_a_toml_key(tmp_path):
    """The issue's attack: a newline in a joint name would become a ``payload.mass`` line."""
    bad = planar3_urdf(a=('name="joint2"', 'name="j2&#10;payload.mass = 40.0 #"'))
    refused(init_argv(tmp_path, bad), "joint j2", "control characters")
    assert not (tmp_path / "arm.toml").exists()


def test_joint_name_with_quotes_and_hashes_stays_a_string(tmp_path):
    """No control character: the name maps, quoted by the TOML library, and reads back exactly."""
    name = 'j2" payload.mass = 40.0 # [grid] x=\\'
    xml_name = name.replace('"', "&quot;")
    text = planar3_urdf().replace('name="joint2"', f'name="{xml_name}"')
    code, _, err = run_cli(init_argv(tmp_path, text))
    assert code == 0, err
    raw = tomllib.loads((tmp_path / "arm.toml").read_text())
    assert [a["name"] for a in raw["robot"]["actuators"]] == ["joint1", name, "joint3"]
    assert "payload" not in raw["robot"] and set(raw) == {"robot", "grid", "actuator_sets", "run", "levels", "points"}
    cfg = load_config("x", tmp_path / "arm.toml")
    assert cfg.robot.joint_names == ["joint1", name, "joint3"] and cfg.robot.model.inertias[2].mass == 3.0


def test_init_force_that_fails_keeps_the_old_file(tmp_path):
    """All links massless and the frame on the joints' common axis: the task rows are singular, so
    init fails after planning; the existing file is left as it was."""
    to = tmp_path / "arm.toml"
    to.write_text("# precious\n")
    spin = planar3_urdf(
        a=('<origin xyz="0.5 0 0" rpy="0 0 0"/>', '<origin xyz="0 0 0" rpy="0 0 0"/>'),
        b=('<origin xyz="0.4 0 0" rpy="0 0 0"/>', '<origin xyz="0 0 0" rpy="0 0 0"/>'),
        c=('<origin xyz="0.15 0 0" rpy="0 0 0"/>', '<origin xyz="0 0 0" rpy="0 0 0"/>'),
    )
    refused(init_argv(tmp_path, spin, "--force"), "singular")
    assert to.read_text() == "# precious\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["arm.toml", "arm.urdf"]  # no temporary left


TREE_CASES = {
    "self-parent": (('<child link="link2"/>', '<child link="link1"/>'), "same link 'link1' (a cycle)"),
    "two parents": (
        ('<parent link="link2"/>\n    <child link="link3"/>', '<parent link="link1"/>\n    <child link="link2"/>'),
        "link link2: the child of two joints",
    ),
    "cycle off the root": (
        (
            "</robot>",
            '<link name="x"/><link name="y"/><joint name="jx" type="fixed"><parent link="x"/><child link="y"/>'
            '</joint><joint name="jy" type="fixed"><parent link="y"/><child link="x"/></joint></robot>',
        ),
        "links x, y form a cycle not connected to the root link 'base_link'",
    ),
    "cycle through the root": (
        ("</robot>", '<joint name="back" type="fixed"><parent link="tip"/><child link="base_link"/></joint></robot>'),
        "no root link: the links form a cycle",
    ),
}


@pytest.mark.parametrize("case", sorted(TREE_CASES))
@pytest.mark.parametrize("frame", ["tip", None])
def test_cycles_and_self_parents_are_one_line(case, frame, tmp_path):
    edit, expected = TREE_CASES[case]
    argv = init_argv(tmp_path, planar3_urdf(a=edit))
    if frame is None:  # the old hang: a cycle and no --frame (the candidate list walked the cycle)
        argv = [a for a in argv if a not in ("--frame", "tip")]
    refused(argv, expected)
    assert not (tmp_path / "arm.toml").exists()


def test_a_urdf_above_the_size_limit_is_refused_before_parsing(tmp_path):
    from pipeline.model.urdf_tree import MAX_URDF_BYTES

    text = planar3_urdf().replace("</robot>", "<!--" + "x" * MAX_URDF_BYTES + "--></robot>")
    refused(init_argv(tmp_path, text), "MB, larger than the 4.2 MB accepted")


def test_more_links_than_the_limit_are_refused(tmp_path):
    from pipeline.model.urdf_tree import MAX_URDF_LINKS

    extra = "".join(
        f'<link name="b{k}"/><joint name="bj{k}" type="fixed"><parent link="base_link"/><child link="b{k}"/></joint>'
        for k in range(MAX_URDF_LINKS)
    )
    refused(init_argv(tmp_path, planar3_urdf(a=("</robot>", extra + "</robot>"))), "expected at most 1000 of each")


@pytest.mark.parametrize("encoding", ["ISO-8859-1", "UTF-16"])
def test_declared_encodings_are_honoured(encoding, tmp_path):
    """A link name with an accent, in a Latin-1 file that says so, and a UTF-16 file (with its
    byte-order mark): both decode and map as UTF-8 text would."""
    text = planar3_urdf(
        a=('<?xml version="1.0"?>', f'<?xml version="1.0" encoding="{encoding}"?>'),
        b=("planar3: generated", "planar3 (été): generated"),
    )
    code, _, err = run_cli(init_argv(tmp_path, text.encode(encoding.lower().replace("iso-8859-1", "latin-1"))))
    assert code == 0, err
    assert load_config("x", tmp_path / "arm.toml").robot.n == 3
    # and it maps (the collision geometry reads the same document: it decoded the bytes as UTF-8)
    code, _, err = run_cli(["map", tmp_path / "arm.toml", "--out", tmp_path / "o", "--scheduler", "sync", "-q"])
    assert code == 0 and "Traceback" not in err, err


def test_undecodable_bytes_are_one_line(tmp_path):
    text = planar3_urdf(b=("planar3: generated", "planar3 \xe9t\xe9: generated")).encode("latin-1")  # no declaration
    refused(init_argv(tmp_path, text), "malformed XML")
    text = planar3_urdf(a=('<?xml version="1.0"?>', '<?xml version="1.0" encoding="no-such-codec"?>'))
    refused(init_argv(tmp_path, text), "malformed XML")


def test_symlink_loop_is_one_line(tmp_path):
    a, b = tmp_path / "a.urdf", tmp_path / "b.urdf"
    os.symlink(b, a)
    os.symlink(a, b)
    refused(["init", "--urdf", a, "--frame", "tip", "--to", tmp_path / "x.toml"], "--urdf", "symlink loop")


def test_symlink_loop_in_a_config_is_one_line(tmp_path):
    code, _, err = run_cli(init_argv(tmp_path, planar3_urdf()))
    assert code == 0, err
    cfg = tmp_path / "arm.toml"
    a, b = tmp_path / "a.urdf", tmp_path / "b.urdf"
    os.symlink(b, a)
    os.symlink(a, b)
    cfg.write_text(re.sub(r'^urdf = ".*"$', f'urdf = "{a}"', cfg.read_text(), flags=re.M))
    refused(["map", cfg, "--out", tmp_path / "out", "--scheduler", "sync"], "robot.urdf", "symlink loop")
    assert not (tmp_path / "out").exists()


def test_bad_srdf_is_one_line(tmp_path):
    srdf = tmp_path / "bad.srdf"
    srdf.write_text('<robot name="planar3"><rotor_params><joint name="joint1" mass="x"')
    refused(init_argv(tmp_path, planar3_urdf(), "--srdf", srdf), "bad.srdf", "--srdf")


@pytest.mark.parametrize("ns", ['xmlns:xacro="http://www.ros.org/wiki/xacro"', ""])
def test_xacro_include_in_a_plain_urdf_is_refused(ns, tmp_path):
    text = planar3_urdf(
        a=('<robot name="planar3">', f'<robot name="planar3" {ns}>\n  <xacro:include filename="arm.xacro"/>')
    )
    refused(init_argv(tmp_path, text), "xacro", "in a plain URDF")


def test_a_xacro_namespace_declared_but_unused_is_fine(tmp_path):
    """Talos' generated URDFs declare xmlns:xacro and keep <xacro:...> in comments: not refused."""
    text = planar3_urdf(
        a=(
            '<robot name="planar3">',
            '<robot name="planar3" xmlns:xacro="http://ros.org/wiki/xacro">\n<!-- <xacro:gripper name="x"/> -->',
        )
    )
    code, _, err = run_cli(init_argv(tmp_path, text))
    assert code == 0, err


@pytest.mark.parametrize(
    "extra,expected",
    [
        (
            ("--lock", "joint2=1e9"),
            "joint2=1000000000.0: expected a value within the joint limits [-3.14159, 3.14159] rad",
        ),
        (("--samples", "0"), "--samples: expected a number of configurations in [1, 1000000], got 0"),
        (("--samples", str(10**12)), "in [1, 1000000], got 1e+12"),
        (("--samples", "1e12"), "in [1, 1000000], got 1e+12"),
        (("--samples", "2.5"), "in [1, 1000000], got 2.5"),
        (("--rotor", "maybe"), "--rotor: expected one of srdf, none"),
    ],
)
def test_numeric_options_out_of_range_are_refused(extra, expected, tmp_path):
    argv = [a for a in init_argv(tmp_path, planar3_urdf()) if a not in ("--samples", "20")]
    refused(argv + list(extra), expected)
    assert not (tmp_path / "arm.toml").exists()


def test_a_locked_joint_outside_its_limits_is_refused_in_a_config(tmp_path):
    code, _, err = run_cli(init_argv(tmp_path, planar3_urdf(), "--lock", "joint3=0.5"))
    assert code == 0, err
    cfg = tmp_path / "arm.toml"
    cfg.write_text(cfg.read_text().replace('"joint3" = 0.5', '"joint3" = 1e9').replace("joint3 = 0.5", "joint3 = 1e9"))
    with pytest.raises(Exception, match=r"robot.locked_joints.joint3: expected a value within the joint limits"):
        load_config("x", cfg)


def _mimic_planar3(follower_on_chain: bool) -> str:
    """planar3 with a gripper: finger_a (prismatic) and finger_b mimicking it (q_b = -2 q_a + 0.01);
    on the chain, joint3 mimics joint2 instead."""
    fingers = (
        '<link name="fa"><inertial><mass value="0.1"/><inertia ixx="1e-4" iyy="1e-4" izz="1e-4" ixy="0" ixz="0" '
        'iyz="0"/></inertial></link><link name="fb"><inertial><mass value="0.1"/><inertia ixx="1e-4" iyy="1e-4" '
        'izz="1e-4" ixy="0" ixz="0" iyz="0"/></inertial></link>'
        '<joint name="finger_a" type="prismatic"><parent link="link3"/><child link="fa"/><axis xyz="0 0 1"/>'
        '<limit lower="0.01" upper="0.04" effort="10" velocity="0.1"/></joint>'
        '<joint name="finger_b" type="prismatic"><parent link="link3"/><child link="fb"/><axis xyz="0 0 1"/>'
        '<limit lower="-0.1" upper="0.1" effort="10" velocity="0.1"/><mimic joint="finger_a" multiplier="-2" '
        'offset="0.01"/></joint></robot>'
    )
    text = planar3_urdf(a=("</robot>", fingers))
    if follower_on_chain:
        text = text.replace(
            '<child link="link3"/>', '<child link="link3"/>\n    <mimic joint="joint2" multiplier="1"/>'
        )
    return text


def test_mimic_follower_off_the_chain_is_locked_with_its_leader(tmp_path):
    code, _, err = run_cli(init_argv(tmp_path, _mimic_planar3(False)))
    assert code == 0, err
    locked = tomllib.loads((tmp_path / "arm.toml").read_text())["robot"]["locked_joints"]
    assert locked["finger_a"] == 0.01  # neutral 0 clamped into [0.01, 0.04]
    assert locked["finger_b"] == pytest.approx(-2 * 0.01 + 0.01, abs=1e-15)
    text = (tmp_path / "arm.toml").read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(re.sub(r'^"?finger_b"? = .*$', "finger_b = 0.05", text, flags=re.M))
    with pytest.raises(Exception, match=r"locked_joints.finger_b: locked at 0.05, but it mimics finger_a"):
        load_config("x", bad)


def test_mimic_joint_on_the_chain_is_coupled_to_its_leader(tmp_path):
    """joint3 follows joint2 on the chain: two actuators (joint1, joint2), the follower named in a
    note; the model behind it is tested in tests/dce/test_mimic_reduction.py."""
    code, out, err = run_cli(init_argv(tmp_path, _mimic_planar3(True)))
    assert code == 0, err
    assert "joint joint3 follows joint2: q = 1*q_joint2 + 0, reduced" in err
    robot = tomllib.loads((tmp_path / "arm.toml").read_text())["robot"]
    assert len(robot["actuators"]) == 2 and len(robot["gear_ratios"]) == 2
    assert "joint3" not in robot.get("locked_joints", {})


def test_follower_off_the_chain_of_a_free_leader_is_coupled_and_its_lock_refused(tmp_path):
    """The frame at finger_a's link: finger_a is on the chain, its follower finger_b is off it and
    moves with it (init leaves it free, coupled); a spec locking finger_b while finger_a is free is
    refused in one line."""
    argv = [("fa" if a == "tip" else a) for a in init_argv(tmp_path, _mimic_planar3(False))]
    code, _, err = run_cli(argv)
    assert code == 0, err
    assert "joint finger_b follows finger_a" in err
    text = (tmp_path / "arm.toml").read_text()
    assert "finger_b" not in tomllib.loads(text)["robot"].get("locked_joints", {})
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("\n[robot]\n", "\n[robot]\nlocked_joints = { finger_b = 0.0 }\n", 1))
    assert bad.read_text() != text
    with pytest.raises(Exception, match=r"locked_joints.finger_b: locked, but it mimics the free joint finger_a"):
        load_config("x", bad)


def _xacro_arm(tmp: Path) -> Path:
    """planar3 as xacro: joint3's offset from ``<xacro:arg l2>``, link3's mass from a property in
    a file of package ``mypkg`` (``$(find mypkg)``)."""
    pkg = tmp / "somewhere" / "mypkg" / "urdf"
    pkg.mkdir(parents=True)
    (pkg / "props.xacro").write_text(
        '<?xml version="1.0"?><robot xmlns:xacro="http://www.ros.org/wiki/xacro">'
        '<xacro:property name="m3" value="2.5"/></robot>'
    )
    text = planar3_urdf(
        a=(
            '<robot name="planar3">',
            '<robot name="planar3" xmlns:xacro="http://www.ros.org/wiki/xacro">\n'
            '  <xacro:arg name="l2" default="0.4"/>\n  <xacro:include filename="$(find mypkg)/urdf/props.xacro"/>',
        ),
        b=('<origin xyz="0.4 0 0" rpy="0 0 0"/>', '<origin xyz="$(arg l2) 0 0" rpy="0 0 0"/>'),
    )
    text = re.sub(r'(<link name="link3">.*?<mass value=")[^"]*', r"\g<1>${m3}", text, count=1, flags=re.S)
    p = tmp / "arm.urdf.xacro"
    p.write_text(text)
    return p


def test_xacro_with_arguments_and_packages_maps(tmp_path):
    xacro = _xacro_arm(tmp_path)
    to = tmp_path / "arm.toml"
    base = ["init", "--urdf", xacro, "--frame", "tip", "--to", to, "--samples", "20"]
    refused(base, "cannot resolve the package 'mypkg'", "--package-path mypkg=DIR")
    assert not to.exists() and not (tmp_path / "arm.from-xacro.urdf").exists()
    pkg = ["--package-path", f"mypkg={tmp_path / 'somewhere' / 'mypkg'}"]
    code, _, err = run_cli(base + pkg + ["--xacro-arg", "l2:=0.7"])
    assert code == 0, err
    expanded = (tmp_path / "arm.from-xacro.urdf").read_text()
    assert 'xyz="0.7 0 0"' in expanded and "xacro" not in expanded.split("-->", 1)[-1]
    raw = tomllib.loads(to.read_text())["robot"]
    assert raw["xacro"] == str(xacro) and raw["urdf"] == str((tmp_path / "arm.from-xacro.urdf").resolve())
    cfg = load_config("x", to)
    assert cfg.robot.model.inertias[3].mass == 2.5
    fp = cfg.fingerprint()
    code, _, err = run_cli(["map", to, "--out", tmp_path / "out", "--scheduler", "sync", "-q"])
    assert code == 0, err
    code, _, err = run_cli(base + pkg + ["--xacro-arg", "l2:=0.5", "--force"])
    assert code == 0, err
    assert load_config("x", to).fingerprint() != fp  # the expanded URDF is covered
    (tmp_path / "arm.from-xacro.urdf").write_text("<robot name='mine'/>")  # a user's file of that name
    refused(base + pkg + ["--force"], "was not written by dcmap init: not replaced")
    assert (tmp_path / "arm.from-xacro.urdf").read_text() == "<robot name='mine'/>"
