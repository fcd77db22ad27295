"""MJCF arms (issue 34), checked against MuJoCo's own compiler (``mujoco``, the independent
reference): defaults and ranges as MuJoCo resolves them, torque limits from each form, mass
matrix and gravity (``mj_fullM``, ``mj_rne`` at zero velocity) equal to dcmap's to 1e-9 relative,
and maps of MJCF models written here from example-robot-data URDFs (full precision, a named site
at the frame; not MuJoCo's URDF import) equal to the maps of those URDFs."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin
import polars as pl
import pytest

from pipeline.model.config import load_config
from pipeline.model.mjcf import read_joints, read_mjcf, torque_limits
from pipeline.model.robot import erd_root
from tests.helpers import run_cli
from tests.helpers.mjcf_models import FORMS as MODEL
from tests.helpers.mujoco_reference import check_mass_and_gravity
from tests.helpers.urdf_edits import refused

mujoco = pytest.importorskip("mujoco")


def _write(tmp: Path, text: str, name: str = "forms.xml") -> Path:
    p = tmp / name
    p.write_text(text)
    return p


def test_defaults_and_ranges_resolved_as_mujocos_compiler(tmp_path):
    """Both cases Pinocchio's parser gets wrong: j2's own class (not the childclass) gives its
    armature and actuatorfrcrange; s3's slide range is metres under angle="degree"."""
    path = _write(tmp_path, MODEL)
    m = mujoco.MjModel.from_xml_path(str(path))
    joints = read_joints(ET.parse(path).getroot(), "forms")
    for k, (name, j) in enumerate(joints.items()):
        assert m.joint(k).name == name
        assert j.armature == pytest.approx(float(m.dof_armature[k]), rel=1e-15)
        if m.jnt_limited[k]:
            assert j.range == pytest.approx(tuple(m.jnt_range[k]), rel=1e-15, abs=1e-15)
        else:
            assert j.range is None
        frc = min(abs(m.jnt_actfrcrange[k][0]), abs(m.jnt_actfrcrange[k][1])) if m.jnt_actfrclimited[k] else math.inf
        assert j.frc == frc
    assert joints["j2"].frc == 7.0 and joints["j2"].armature == 0.02  # its own class
    assert joints["s3"].range == (-0.1, 0.1)  # metres, not degrees
    pm = pin.buildModelFromMJCF(str(path))  # the parser's own reading differs (why dcmap resolves them)
    assert pm.upperPositionLimit[2] != pytest.approx(0.1)


def _mujoco_limits(m) -> dict[str, float]:
    """The torque-limit rule evaluated on MuJoCo's compiled arrays (its defaults resolution)."""
    out = {}
    for k in range(m.njnt):
        total = 0.0
        for a in range(m.nu):
            if m.actuator_trnid[a][0] != k:
                continue
            if m.actuator_forcelimited[a]:
                f = min(abs(m.actuator_forcerange[a][0]), abs(m.actuator_forcerange[a][1]))
            elif m.actuator_biastype[a] == 0 and m.actuator_gaintype[a] == 0 and m.actuator_ctrllimited[a]:
                f = abs(m.actuator_gainprm[a][0]) * min(
                    abs(m.actuator_ctrlrange[a][0]), abs(m.actuator_ctrlrange[a][1])
                )
            else:
                f = math.inf
            total += abs(m.actuator_gear[a][0]) * f
        frc = min(abs(m.jnt_actfrcrange[k][0]), abs(m.jnt_actfrcrange[k][1])) if m.jnt_actfrclimited[k] else math.inf
        out[m.joint(k).name] = min(frc, total if total > 0 else math.inf)
    return out


def test_torque_limit_of_each_form(tmp_path):
    """j1: a position servo's forcerange from its class, asymmetric (min 11); j2: a motor's
    ctrlrange x gear 50 (50) against its class's actuatorfrcrange (7); j4: a general actuator with
    fixed gain 4 and gear -3 (3·4·2.5 = 30) plus one force-limited (2·1), under actuatorfrcrange
    1000; s3: actuatorfrcrange only; j5: a servo with no force limit and no joint range: none."""
    path = _write(tmp_path, MODEL)
    root = ET.parse(path).getroot()
    limits, _ = torque_limits(root, read_joints(root, "forms"), "forms")
    assert limits == {"j1": 11.0, "j2": 7.0, "s3": 50.0, "j4": 32.0, "j5": math.inf}
    assert limits == _mujoco_limits(mujoco.MjModel.from_xml_path(str(path)))


def _init_mjcf(tmp: Path, path: Path, frame: str, *extra: str) -> Path:
    to = tmp / f"{path.stem}.toml"
    code, _, err = run_cli(["init", "--mjcf", path, "--frame", frame, "--to", to, "--samples", "40", *extra])
    assert code == 0, err
    return to


def test_init_refuses_a_chain_joint_with_no_limit_and_no_speed(tmp_path):
    path = _write(tmp_path, MODEL)
    to = tmp_path / "f.toml"
    refused(["init", "--mjcf", path, "--frame", "tip", "--to", to], "--max-speed: an MJCF file has no speed")
    refused(
        ["init", "--mjcf", path, "--frame", "tip", "--to", to, "--max-speed", "2"],
        "joint j5: no torque limit on this chain joint",
        "actuatorfrcrange",
    )
    assert not to.exists() and not (tmp_path / "f.from-mjcf.urdf").exists()


def test_forms_model_matches_mujoco(tmp_path):
    """The actuator-forms model (j5 given a limit by actuatorfrcrange), continuous j2 included."""
    text = MODEL.replace('actuatorfrclimited="false"', 'actuatorfrcrange="-4 4"')
    path = _write(tmp_path, text)
    to = _init_mjcf(tmp_path, path, "tip", "--max-speed", "2,3,0.5,4,5")
    cfg = load_config("x", to)
    assert cfg.robot.continuous_joints == ("j2",)
    acts = cfg.robot.actuators
    assert list(acts.peak_torque) == [11.0, 7.0, 50.0, 32.0, 4.0]
    assert list(acts.max_speed) == [2.0, 3.0, 0.5, 4.0, 5.0]
    assert list(acts.rotor_inertia) == [0.05, 0.02, 0.05, 0.05, 0.05]
    assert cfg.robot.prismatic == (False, False, True, False, False)
    check_mass_and_gravity(load_config("x", to), path)


# ------------------------------------------------------------------------------------------------
# MJCF models written from example-robot-data URDFs (this writer is the test's, independent of
# dcmap's MJCF reader; it copies every number at full precision).


def _quat(rpy: str | None) -> str:
    r = [float(x) for x in (rpy or "0 0 0").split()]
    q = pin.Quaternion(pin.rpy.rpyToMatrix(*r))
    return f"{q.w!r} {q.x!r} {q.y!r} {q.z!r}"


def _origin(el: ET.Element | None) -> str:
    o = el.find("origin") if el is not None else None
    xyz = o.get("xyz", "0 0 0") if o is not None else "0 0 0"
    return f'pos="{xyz}" quat="{_quat(o.get("rpy") if o is not None else None)}"'


def _inertial(link: ET.Element) -> str:
    """The link's inertial; the tensor turned into the link frame (MJCF's fullinertia takes no quat)."""
    el = link.find("inertial")
    if el is None or float(el.find("mass").get("value")) == 0:
        return ""
    i = el.find("inertia")
    ixx, iyy, izz, ixy, ixz, iyz = (float(i.get(a)) for a in ("ixx", "iyy", "izz", "ixy", "ixz", "iyz"))
    o = el.find("origin")
    R = pin.rpy.rpyToMatrix(*[float(x) for x in (o.get("rpy", "0 0 0") if o is not None else "0 0 0").split()])
    In = R @ np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]) @ R.T
    full = " ".join(repr(float(v)) for v in (In[0, 0], In[1, 1], In[2, 2], In[0, 1], In[0, 2], In[1, 2]))
    pos = o.get("xyz", "0 0 0") if o is not None else "0 0 0"
    return f'<inertial pos="{pos}" mass="{el.find("mass").get("value")}" fullinertia="{full}"/>'


def mjcf_from_urdf(urdf: Path, site: str, armature: dict[str, float], actuator: str) -> str:
    """An MJCF of the URDF: a body per link (a site ``tcp`` at link ``site``'s origin), joints with their ranges (rad)
    and armature; ``actuator`` "position" (position servos with forcerange = effort) or "frc"
    (actuatorfrcrange = effort on the joints, no actuator)."""
    root = ET.parse(urdf).getroot()
    links = {ln.get("name"): ln for ln in root.findall("link")}
    kids: dict[str, list[ET.Element]] = {}
    for j in root.findall("joint"):
        kids.setdefault(j.find("parent").get("link"), []).append(j)
    children = {j.find("child").get("link") for j in root.findall("joint")}
    acts: list[str] = []

    def body(j: ET.Element, depth: int) -> str:
        child = j.find("child").get("link")
        inner = _inertial(links[child]) + ('<site name="tcp" pos="0 0 0"/>' if child == site else "")
        kind = j.get("type")
        if kind in ("revolute", "continuous", "prismatic"):
            lim = j.find("limit")
            axis = j.find("axis").get("xyz") if j.find("axis") is not None else "1 0 0"
            rng = f' range="{lim.get("lower")} {lim.get("upper")}"' if kind != "continuous" else ""
            eff = lim.get("effort")
            frc = f' actuatorfrcrange="-{eff} {eff}"' if actuator == "frc" else ""
            arm = armature.get(j.get("name"), 0.0)
            mtype = "slide" if kind == "prismatic" else "hinge"
            inner += f'<joint name="{j.get("name")}" type="{mtype}" axis="{axis}"{rng}{frc} armature="{arm!r}"/>'
            if actuator == "position":
                acts.append(f'<position joint="{j.get("name")}" kp="100" forcerange="-{eff} {eff}"/>')
        inner += "".join(body(k, depth + 1) for k in kids.get(child, []))
        return f'<body name="{child}" {_origin(j)}>{inner}</body>'

    top = next(n for n in links if n not in children)
    world = "".join(body(j, 0) for j in kids.get(top, []))
    return (
        f'<mujoco model="{root.get("name")}"><compiler angle="radian" autolimits="true"/>'
        f"<worldbody>{_inertial(links[top]) and ''}{world}</worldbody><actuator>{''.join(acts)}</actuator></mujoco>"
    )


def _map_columns(cfg: Path, out: Path) -> pl.DataFrame:
    code, _, err = run_cli(["map", cfg, "--out", out, "--scheduler", "sync", "-q"])
    assert code == 0, err
    df = pl.read_parquet(sorted((out / "capability").glob("part-*.parquet"))).sort("config_id")
    # min_distance: the MJCF written here has no geoms (the URDF's meshes are not copied), so it is
    # not collision-checked; MJCF collision geometry is tested in tests/model/test_mjcf_collisions.py
    floats = [c for c in df.columns if df[c].dtype in (pl.Float64, pl.Float32) and c != "min_distance"]
    return df.select(floats)


CASES = {
    # name: (URDF under erd, frame, actuator form, SRDF rotor data (reflected = armature))
    "ur5": ("ur_description/urdf/ur5_robot.urdf", "tool0", "position", None),
    "panda": ("panda_description/urdf/panda.urdf", "panda_hand", "frc", 0.1),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_mjcf_written_from_a_urdf_maps_as_the_urdf(case, tmp_path):
    rel, frame, form, arm = CASES[case]
    urdf = erd_root() / rel
    root = ET.parse(urdf).getroot()
    moving = [j for j in root.findall("joint") if j.get("type") in ("revolute", "continuous", "prismatic")]
    armature = {j.get("name"): arm for j in moving} if arm else {}
    xml = _write(tmp_path, mjcf_from_urdf(urdf, frame, armature, form), f"{case}.xml")
    vel = {j.get("name"): float(j.find("limit").get("velocity")) for j in moving}
    speeds = ",".join(repr(vel[n]) for n in read_joints(ET.parse(xml).getroot(), "x"))
    (tmp_path / "m").mkdir()
    cfg_m = _init_mjcf(tmp_path / "m", xml, "tcp", "--max-speed", speeds)
    srdf = tmp_path / "rotors.srdf"  # the URDF's rotor terms: I_rotor = armature, gear 1
    srdf.write_text(
        f'<robot name="{root.get("name")}"><rotor_params>'
        + "".join(f'<joint name="{n}" mass="{a!r}" gear_ratio="1.0"/>' for n, a in armature.items())
        + "</rotor_params></robot>"
    )
    extra = ["--srdf", srdf] if armature else ["--rotor", "none"]
    code, _, err = run_cli(
        ["init", "--urdf", urdf, "--frame", frame, "--to", tmp_path / "u.toml", "--samples", "40", *extra]
    )
    assert code == 0, err
    u, mj = load_config("u", tmp_path / "u.toml"), load_config("m", cfg_m)
    assert u.robot.joint_names == mj.robot.joint_names
    np.testing.assert_allclose(mj.robot.actuators.rotor_inertia, u.robot.actuators.rotor_inertia, rtol=1e-12)
    np.testing.assert_allclose(mj.robot.actuators.peak_torque, u.robot.actuators.peak_torque, rtol=0)
    check_mass_and_gravity(mj, xml)
    a = _map_columns(tmp_path / "u.toml", tmp_path / "out_u")
    b = _map_columns(cfg_m, tmp_path / "out_m")
    assert a.columns == b.columns and a.height == b.height == 40
    for c in a.columns:
        x, y = a[c].to_numpy(), b[c].to_numpy()
        fin = np.isfinite(x)
        assert np.array_equal(fin, np.isfinite(y)), c
        assert np.linalg.norm(x[fin] - y[fin]) <= 1e-9 * max(np.linalg.norm(x[fin]), 1e-300), c


def test_missing_mesh_files_do_not_stop_init(tmp_path):
    text = (
        MODEL.replace("<worldbody>", '<asset><mesh name="m" file="missing.stl"/></asset><worldbody>')
        .replace('<joint name="j1"', '<geom type="mesh" mesh="m"/><joint name="j1"')
        .replace('actuatorfrclimited="false"', 'actuatorfrcrange="-4 4"')
    )
    _init_mjcf(tmp_path, _write(tmp_path, text), "tip", "--max-speed", "2")
    arm = read_mjcf(tmp_path / "forms.xml", "forms")
    assert "<mesh" not in arm.urdf


def test_failing_init_force_keeps_the_old_urdf_and_config(tmp_path):
    text = MODEL.replace('actuatorfrclimited="false"', 'actuatorfrcrange="-4 4"')
    path = _write(tmp_path, text)
    to = _init_mjcf(tmp_path, path, "tip", "--max-speed", "2")
    urdf = tmp_path / "forms.from-mjcf.urdf"
    before = (to.read_text(), urdf.read_text())
    assert load_config("x", to).robot.description.file == urdf.resolve()
    _write(tmp_path, MODEL)  # j5 without a torque limit: refused
    refused(["init", "--mjcf", path, "--frame", "tip", "--to", to, "--max-speed", "2", "--force"], "joint j5")
    assert (to.read_text(), urdf.read_text()) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["forms.from-mjcf.urdf", "forms.toml", "forms.xml"]
