"""Robot specs: PUMA 560 geometry against an independent modified-DH implementation, the
reference facts, and bad specs refused with one-line errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from pipeline.errors import InputError
from pipeline.model import load_robot
from pipeline.model.puma560 import build
from tests.helpers import random_q, run_cli

REPO = Path(__file__).resolve().parents[2]

# Modified DH from shared/reference/PUMA560.md, transcribed here independently of the generator.
DH = [(0, 0, 0), (0, -90, 0.2435), (0.4318, 0, -0.0934), (-0.0203, 90, 0.4331), (0, -90, 0), (0, 90, 0)]


def mdh_frames(q):
    T = np.eye(4)
    out = []
    for (a, alpha, d), th in zip(DH, q):
        al = np.deg2rad(alpha)
        ca, sa, ct, st = np.cos(al), np.sin(al), np.cos(th), np.sin(th)
        step = np.array(
            [[ct, -st, 0, a], [st * ca, ct * ca, -sa, -sa * d], [st * sa, ct * sa, ca, ca * d], [0, 0, 0, 1]]
        )
        T = T @ step
        out.append(T.copy())
    return out


def test_puma_operational_point_at_qz(puma):
    data = puma.model.createData()
    pin.framesForwardKinematics(puma.model, data, np.zeros(6))
    assert np.allclose(data.oMf[puma.frame_id].translation, [0.4115, 0.1501, 0.4331], atol=1e-12)


def test_puma_matches_independent_modified_dh(puma):
    data = puma.model.createData()
    for q in random_q(puma, 20, seed=11):
        pin.forwardKinematics(puma.model, data, q)
        frames = mdh_frames(q)
        for j in range(6):
            assert np.allclose(data.oMi[j + 1].homogeneous, frames[j], atol=1e-12)
        # wrist axes intersect: origins of frames 4, 5, 6 coincide (the operational point)
        assert np.allclose(frames[3][:3, 3], frames[5][:3, 3])


def test_puma_mass_and_named_poses(puma):
    assert sum(i.mass for i in puma.model.inertias) == pytest.approx(23.45)
    data = puma.model.createData()
    qr = np.array([0, -np.pi / 2, np.pi / 2, 0, 0, 0])
    pin.framesForwardKinematics(puma.model, data, qr)
    # qr ('ready'): upper arm and forearm straight up, 0.4318 + 0.4331 above the shoulder
    assert np.allclose(data.oMf[puma.frame_id].translation, mdh_frames(qr)[3][:3, 3])
    assert np.allclose(data.oMf[puma.frame_id].translation, [-0.0203, 0.1501, 0.4318 + 0.4331], atol=1e-12)


def test_committed_urdf_is_what_the_generator_writes():
    assert (REPO / "configs/urdf/puma560.urdf").read_text() == build().to_xml()


def test_reference_joint_torques_consistent_with_motors(puma):
    # PUMA560.md: peak motor torque x |G| = 91.4, 182.2, 87.0, 22.8, 18.7, 19.9 N m
    joint = puma.actuators.peak_torque * np.abs(np.diag(puma.transmission))
    assert np.allclose(joint, [91.4, 182.2, 87.0, 22.8, 18.7, 19.9], atol=0.1)


def _spec(tmp_path, body: str) -> Path:
    urdf = REPO / "configs/urdf/planar3.urdf"
    p = tmp_path / "bad.toml"
    p.write_text(body.replace("URDF", str(urdf)))
    return p


GOOD = """[robot]
urdf = "URDF"
frame = "tip"
task = ["x", "z", "wy"]
gear_ratios = [50.0, 50.0, 50.0]
actuators = [{peak_torque = 1.0, max_speed = 300.0, rotor_inertia = 1e-5},
             {peak_torque = 1.0, max_speed = 300.0, rotor_inertia = 1e-5},
             {peak_torque = 1.0, max_speed = 300.0, rotor_inertia = 1e-5}]
"""

BAD = {
    "missing urdf": (GOOD.replace('"URDF"', '"nope.urdf"'), "robot.urdf"),
    "unknown frame": (GOOD.replace('"tip"', '"hand"'), "robot.frame"),
    "singular G": (GOOD.replace("[50.0, 50.0, 50.0]", "[50.0, 0.0, 50.0]"), "robot.gear_ratios"),
    "G wrong shape": (
        GOOD.replace("gear_ratios = [50.0, 50.0, 50.0]", "transmission = [[1.0, 0.0], [0.0, 1.0]]"),
        "robot.transmission",
    ),
    "actuator count": (
        GOOD.replace("             {peak_torque = 1.0, max_speed = 300.0, rotor_inertia = 1e-5}]", "]").replace(
            "1e-5},\n]", "1e-5}]"
        ),
        "robot.actuators",
    ),
    "negative torque": (GOOD.replace("{peak_torque = 1.0", "{peak_torque = -1.0", 1), "peak_torque"),
    "more task rows than joints": (GOOD.replace('["x", "z", "wy"]', '["x", "y", "z", "wy"]'), "robot.task"),
    "unknown locked joint": (
        GOOD.replace("[robot]", "[robot]\nlocked_joints = { joint9 = 0.0 }"),
        "robot.locked_joints.joint9",
    ),
    "locked joint value": (
        GOOD.replace("[robot]", '[robot]\nlocked_joints = { joint1 = "up" }'),
        "robot.locked_joints.joint1",
    ),
    "unknown redundancy": (GOOD.replace("[robot]", '[robot]\nredundancy = "null-space"'), "robot.redundancy"),
    "malformed toml": (GOOD.replace("[robot]", "[robot"), "bad.toml"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_robot_specs_are_refused(tmp_path, case):
    body, key = BAD[case]
    path = _spec(tmp_path, body)
    with pytest.raises(InputError) as err:
        load_robot(path)
    assert key in str(err.value) and "\n" not in str(err.value)


def test_good_spec_loads(tmp_path):
    assert load_robot(_spec(tmp_path, GOOD)).n == 3


def test_bad_spec_cli_exit_code_2(tmp_path):
    path = _spec(tmp_path, BAD["unknown frame"][0])
    res = run_cli(["inspect", path, "--q", "0,0,0", "--json"])
    assert res.returncode == 2
    assert res.stderr.strip().count("\n") == 0 and "robot.frame" in res.stderr
    assert "Traceback" not in res.stderr


def test_committed_planar_urdfs_are_what_the_generator_writes():
    from pipeline.model.planar import ARMS
    from pipeline.model.planar import build as build_planar

    for name in ARMS:
        assert (REPO / "configs" / "urdf" / f"{name}.urdf").read_text() == build_planar(name).to_xml()


def test_puma_link_cylinders_join_the_joint_origins():
    """The visuals of link j (modified DH frame j) are the joint-j housing on z_j and cylinders whose
    ends chain from the frame origin to the next joint's origin, both read from the URDF XML and
    the ends computed with scipy from each cylinder's rpy and length."""
    import xml.etree.ElementTree as ET

    from scipy.spatial.transform import Rotation

    from tests.helpers.recordings import PUMA_URDF, urdf_joints, visual_specs

    joints = urdf_joints(PUMA_URDF)
    rpy = {}
    for link in ET.parse(PUMA_URDF).getroot().iterfind("link"):
        rpy[link.get("name")] = [
            np.array([float(x) for x in v.find("origin").get("rpy").split()]) for v in link.iterfind("visual")
        ]
    for j in range(1, 6):
        specs = [s for s in visual_specs(PUMA_URDF) if s[0] == f"link{j}"]
        housing = specs[0]
        assert housing[2] == "cylinder" and np.allclose(housing[4], 0) and np.allclose(rpy[f"link{j}"][0], 0)
        ends = [np.zeros(3)]
        for _, k, kind, size, xyz in specs[1:]:
            if kind == "box":  # link 2's a_2: a box along x from the origin
                ends.append(xyz + np.array([size[0] / 2, 0, 0]))
                continue
            axis = Rotation.from_euler("xyz", rpy[f"link{j}"][k]).apply([0, 0, 1])
            p0, p1 = xyz - axis * size[1] / 2, xyz + axis * size[1] / 2
            np.testing.assert_allclose(p0, ends[-1], atol=1e-9)
            ends.append(p1)
        np.testing.assert_allclose(ends[-1], joints[f"joint{j + 1}"][2], atol=1e-9)


def test_task_subsets_and_locked_joints(tmp_path):
    """A position-only task (planar3 x, z: m = 2 < n = 3) loads; locking joint 3 leaves 2 joints."""
    r = load_robot(_spec(tmp_path, GOOD.replace('["x", "z", "wy"]', '["x", "z"]')))
    assert (r.n, r.n_task, r.n_linear, r.n_angular, r.redundant, r.redundancy) == (3, 2, 2, 0, True, "exact")
    body = (
        GOOD.replace("[robot]", '[robot]\nlocked_joints = { joint3 = 0.5 }\nredundancy = "dce"')
        .replace('["x", "z", "wy"]', '["x", "z"]')
        .replace("[50.0, 50.0, 50.0]", "[50.0, 50.0]")
        .replace(",\n             {peak_torque = 1.0, max_speed = 300.0, rotor_inertia = 1e-5}]", "]")
    )
    r = load_robot(_spec(tmp_path, body))
    assert (r.n, r.n_task, r.redundant, r.locked_joints, r.joint_names) == (
        2,
        2,
        False,
        (("joint3", 0.5),),
        ["joint1", "joint2"],
    )


def test_panda_spec():
    """configs/panda.toml: 7 joints (fingers locked), flange frame, Franka's torque limits."""
    r = load_robot("panda")
    assert (r.n, r.n_task, r.redundant, r.frame_name) == (7, 6, True, "panda_link8")
    assert [n for n, _ in r.locked_joints] == ["panda_finger_joint1", "panda_finger_joint2"]
    assert np.array_equal(r.actuators.peak_torque, [87, 87, 87, 87, 12, 12, 12])
    assert np.allclose(r.actuators.max_speed, [2.175] * 4 + [2.61] * 3)


def test_too_many_joints_for_the_facets(tmp_path, capsys):
    """12 joints and a 6-row task: C(12, 5) = 792 facet subsets, refused in one line, exit 2."""
    from pipeline.model.urdf import Joint, Link, Urdf

    u = Urdf("chain12")
    u.links.append(Link("base"))
    parent = "base"
    for j in range(1, 13):
        u.links.append(Link(f"l{j}", mass=1.0, com=(0.05, 0, 0), inertia=(0.01, 0.01, 0.01, 0, 0, 0)))
        u.joints.append(
            Joint(f"j{j}", parent, f"l{j}", (0.1, 0, 0), (0, 0, 0), axis=((0, 0, 1), (0, 1, 0), (1, 0, 0))[j % 3])
        )
        parent = f"l{j}"
    (tmp_path / "chain12.urdf").write_text(u.to_xml())
    spec = tmp_path / "chain12.toml"
    acts = ", ".join(["{peak_torque = 10.0, max_speed = 3.0, rotor_inertia = 0.0}"] * 12)
    spec.write_text(
        f'[robot]\nurdf = "chain12.urdf"\nframe = "l12"\ntask = ["x", "y", "z", "wx", "wy", "wz"]\n'
        f"gear_ratios = [{', '.join(['1.0'] * 12)}]\nactuators = [{acts}]\n"
    )
    with pytest.raises(InputError, match="792 facet subsets") as err:
        load_robot(spec)
    assert "\n" not in str(err.value)
    code, _, errtext = run_cli(["inspect", str(spec), "--q", ",".join(["0"] * 12)], capsys)
    assert code == 2 and len(errtext.strip().splitlines()) == 1 and "792 facet subsets" in errtext
