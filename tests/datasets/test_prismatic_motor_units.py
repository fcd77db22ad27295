"""A prismatic joint's motor carries linear units everywhere (issue 34): N and m/s, not N·m and
rad/s, in the motor-side columns of ``check/`` (``rotor_speed``, ``torque``, ``capacity``,
``margin``), ``retime/`` (``torque``) and ``capability/`` (the DCE list columns: both units,
naming the motors), in ``summary.json`` and in the printed lines, read back from the files a real
``check``, ``retime`` and ``map`` wrote for the slide-joint planar3 (tests.helpers.urdf_edits).

The expectation is independent of the code under test: which joint slides is read from the URDF
text with xml.etree (``type="prismatic"``, in chain order from the root link), and whether G is
diagonal from the config's TOML. With a coupled G every motor stays rotary (the reason is stated
in :attr:`pipeline.model.robot.Robot.motor_units`: a motor of a coupled drive turns, G carries
rad/m), while the joint-side columns stay linear."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import polars as pl
import pyarrow.parquet as pq
import tomli_w
import tomllib

from tests.helpers import run_cli
from tests.helpers.urdf_edits import init_argv, slide_urdf

#: (rotary unit, linear unit) of each motor-side quantity of check/ and retime/.
MOTOR = {"rotor_speed": ("rad/s", "m/s"), "torque": ("N*m", "N"), "capacity": ("N*m", "N"), "margin": ("N*m", "N")}
#: (revolute unit, prismatic unit) of each joint-side quantity.
JOINT = {"q": ("rad", "m"), "qd": ("rad/s", "m/s"), "qdd": ("rad/s^2", "m/s^2")}


def chain_kinds(urdf: str, tip: str = "tip") -> list[bool]:
    """True per movable joint of the root-to-``tip`` chain of the URDF text that is prismatic."""
    root = ET.fromstring(urdf)
    by_child = {j.find("child").get("link"): j for j in root.iter("joint")}  # type: ignore[union-attr]
    chain, link = [], tip
    while link in by_child:
        j = by_child[link]
        chain.append(j.get("type"))
        link = j.find("parent").get("link")  # type: ignore[union-attr]
    return [k == "prismatic" for k in reversed(chain) if k != "fixed"]


def _slide(tmp: Path) -> tuple[Path, list[bool]]:
    code, _, err = run_cli(init_argv(tmp, slide_urdf()))
    assert code == 0, err
    kinds = chain_kinds(slide_urdf())
    assert kinds == [False, True, False]  # the helper's slide is joint 2: the premise of the test
    return tmp / "arm.toml", kinds


def _diagonal(cfg: Path) -> bool:
    robot = tomllib.loads(cfg.read_text())["robot"]
    if "gear_ratios" in robot:
        return True
    G = np.array(robot["transmission"], dtype=float)
    return bool(np.array_equal(G, np.diag(np.diag(G))))


def _move(tmp: Path, duration: float = 2.0) -> Path:
    """A smooth move near upright: hinges over 0.3 rad, the slide from 0.05 to 0.25 m."""
    t = np.linspace(0.0, duration, 41)
    s = 0.5 - 0.5 * np.cos(np.pi * t / duration)
    q = np.stack([0.3 * s - 1.5, 0.05 + 0.2 * s, -0.3 * s + 0.1], axis=1)
    p = tmp / f"move{duration:g}.csv"
    pl.DataFrame({"t": t, **{f"q{j + 1}": q[:, j] for j in range(3)}}).write_csv(p)
    return p


def _units(part: Path) -> dict[str, str]:
    return {f.name: (f.metadata or {})[b"unit"].decode() for f in pq.read_schema(part)}


def _expected(kinds: list[bool], diagonal: bool, quantities: dict, motor: bool) -> dict[str, str]:
    out = {}
    for name, (rot, lin) in quantities.items():
        for j, prismatic in enumerate(kinds):
            linear = prismatic and (diagonal or not motor)
            out[f"{name}{j + 1}"] = lin if linear else rot
    return out


def _per_kind_units(kinds: list[bool], linear_motor: list[bool]) -> dict[str, list[str]]:
    return {
        "torque": ["N" if m else "N*m" for m in linear_motor],
        "motor speed": ["m/s" if m else "rad/s" for m in linear_motor],
        "joint speed": ["m/s" if p else "rad/s" for p in kinds],
    }


def _check(cfg: Path, traj: Path, out: Path) -> tuple[dict[str, str], dict, str]:
    code, stdout, err = run_cli(["check", cfg, traj, "--out", out, "--no-recording"])
    assert code in (0, 1), err
    (part,) = sorted((out / "check").glob("part-*.parquet"))
    return _units(part), json.loads((out / "check" / "summary.json").read_text()), stdout


def test_check_motor_columns_summary_and_lines_are_linear_for_the_slide(tmp_path):
    cfg, kinds = _slide(tmp_path)
    assert _diagonal(cfg)
    units, summary, _ = _check(cfg, _move(tmp_path), tmp_path / "chk")
    want = _expected(kinds, True, MOTOR, motor=True) | _expected(kinds, True, JOINT, motor=False)
    assert {k: units[k] for k in want} == want
    assert units["torque2"] == "N" and units["torque1"] == "N*m"  # the premise, spelled out
    per = _per_kind_units(kinds, kinds)
    assert {k: summary["units"][k] for k in per} == per
    for c in summary["sets"][0]["constraints"]:
        assert c["unit"] == per[c["kind"]][c["joint"] - 1], c
    # a 0.4 s move: the slide's motor and joint run over 0.5 m/s; the printed line says m/s for it
    _, fast, stdout = _check(cfg, _move(tmp_path, 0.4), tmp_path / "fast")
    over = [c for c in fast["sets"][0]["constraints"] if c["violated"] and c["joint"] == 2]
    assert {c["kind"] for c in over} >= {"motor speed", "joint speed"}, fast["sets"][0]["constraints"]
    for c in over:
        text = f"joint 2 {c['kind']} at {c['usage']:.1%} of its limit"
        line = next(ln for ln in stdout.splitlines() if text in ln)
        assert f"{text} (sample {c['sample']}, t = {c['t']:.4g} s: {c['value']:.4g} of 0.5 m/s)" in line


def test_retime_torque_and_path_units_follow_the_joints(tmp_path):
    cfg, kinds = _slide(tmp_path)
    out = tmp_path / "rt"
    code, _, err = run_cli(["retime", cfg, _move(tmp_path), "--out", out, "--samples", "40"])
    assert code == 0, err
    units = _units(out / "retime" / "part-urdf-000000.parquet")
    want = _expected(kinds, True, {"torque": MOTOR["torque"]}, motor=True) | _expected(kinds, True, JOINT, False)
    assert {k: units[k] for k in want} == want
    # s is the arc length of q over every joint: rad and m added, each named
    assert units["s"] == "rad (joints 1, 3); m (joint 2)"
    assert units["sd"] == units["sd_max"] == "rad/s (joints 1, 3); m/s (joint 2)"
    assert units["sdd"] == "rad/s^2 (joints 1, 3); m/s^2 (joint 2)"
    summary = json.loads((out / "retime" / "summary.json").read_text())
    assert summary["units"]["torque"] == ["N*m", "N", "N*m"] and summary["units"]["position"] == ["rad", "m", "rad"]


def test_retime_figure_labels_its_axes_with_both_units(tmp_path):
    from pipeline.api import load_config, retime
    from pipeline.viz.retime import path_units

    cfg, _ = _slide(tmp_path)
    traj = pl.read_csv(_move(tmp_path))
    q = traj.select([f"q{j}" for j in (1, 2, 3)]).to_numpy()
    res = retime(load_config(str(cfg)), traj["t"].to_numpy(), q, stages=20)
    assert path_units(res) == ("rad (joints 1, 3); m (joint 2)", "rad/s (joints 1, 3); m/s (joint 2)")


def test_map_dce_list_columns_name_the_linear_motor(tmp_path):
    cfg, kinds = _slide(tmp_path)
    out = tmp_path / "map"
    code, _, err = run_cli(["map", cfg, "--out", out, "--scheduler", "sync", "-q"])
    assert code == 0, err
    units = _units(sorted((out / "capability").glob("*.parquet"))[0])
    rot = ", ".join(str(j + 1) for j, p in enumerate(kinds) if not p)
    lin = ", ".join(str(j + 1) for j, p in enumerate(kinds) if p)
    assert units["dce_G"] == units["dce_T"] == f"N*m (motors {rot}); N (motor {lin})"
    assert units["dce_A"] == f"N*m/(m/s^2) | N*m/(rad/s^2) (motors {rot}); N/(m/s^2) | N/(rad/s^2) (motor {lin})"
    assert units["speed_torque_w"] == f"N*m/(rad/s) (motors {rot}); N/(rad/s) (motor {lin})"
    assert units["q2"] == "m" and units["force_max"] == "N" and units["moment_max"] == "N*m"  # task side unchanged
    code, _, err = run_cli(["verify", cfg, "--out", out])
    assert code == 0, err


def test_a_coupled_transmission_keeps_every_motor_rotary(tmp_path):
    """With a full G the slide's motor is a rotary motor of a coupled drive: N·m and rad/s (the
    reason is stated on Robot.motor_units), while the slide's own q, qd, qdd stay in m."""
    from pipeline.model.robot import Robot

    cfg, kinds = _slide(tmp_path)
    raw = tomllib.loads(cfg.read_text())
    del raw["robot"]["gear_ratios"]
    raw["robot"]["transmission"] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.5, 1.0]]  # joint 3's motor also sees q2
    coupled = tmp_path / "coupled.toml"
    coupled.write_bytes(tomli_w.dumps(raw).encode())
    assert not _diagonal(coupled)
    units, summary, _ = _check(coupled, _move(tmp_path), tmp_path / "cpl")
    want = _expected(kinds, False, MOTOR, motor=True) | _expected(kinds, False, JOINT, motor=False)
    assert {k: units[k] for k in want} == want
    assert units["torque2"] == "N*m" and units["q2"] == "m"
    assert summary["units"]["torque"] == ["N*m"] * 3 and summary["units"]["joint speed"] == ["rad/s", "m/s", "rad/s"]
    doc = Robot.motor_units.__doc__ or ""
    assert "coupled" in doc and "rad/m" in doc


def test_schema_command_and_inspect_json_give_the_slide_units(tmp_path):
    cfg, kinds = _slide(tmp_path)
    code, md, err = run_cli(["schema", cfg])
    assert code == 0, err
    check_md = md[md.index("\n`check/`") : md.index("\n`retime/`")]
    retime_md = md[md.index("\n`retime/`") :]
    for j, p in enumerate(kinds, start=1):
        for name, (rot, lin) in MOTOR.items():
            assert f"| `{name}{j}` | double | {lin if p else rot} |" in check_md
        assert f"| `torque{j}` | double | {'N' if p else 'N*m'} |" in retime_md
    code, out, err = run_cli(["inspect", cfg, "--q", "0.3,0.1,-0.4"])
    assert code == 0, err
    doc = json.loads(out)
    assert doc["joint_units"] == {
        "q": ["m" if p else "rad" for p in kinds],
        "gravity": ["N" if p else "N*m" for p in kinds],
    }
    acts = doc["actuators"]
    assert acts["peak_torque_unit"] == ["N" if p else "N*m" for p in kinds]
    assert acts["rotor_inertia_unit"] == ["kg" if p else "kg*m^2" for p in kinds]
