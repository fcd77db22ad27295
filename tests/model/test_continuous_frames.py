"""Continuous joints and names shared by several frame types (issue "Bring your own arm").

The references are Pinocchio models built straight from the example-robot-data URDFs, with their
native (cos θ, sin θ) continuous joints: the model dcmap builds (revolute on [−π, π)) must give the
same M, g and J at the same angles, whichever engine, and q + 2π must give the same row.
"""

from __future__ import annotations

import importlib.metadata
import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import polars as pl
import pytest

from pipeline.api import evaluate  # the API result: to_polars()
from pipeline.dce import dynamics as dyn
from pipeline.errors import RobotSpecError
from pipeline.model.robot import load_robot, wrap_angle
from pipeline.model.urdf_load import reduce_model, resolve_frame
from tests.helpers import run_cli

ERD = Path(
    str(
        importlib.metadata.distribution("example-robot-data").locate_file(
            "cmeel.prefix/share/example-robot-data/robots"
        )
    )
)
KINOVA = "kinova_description/robots/kinova.urdf"


def arm_toml(
    tmp: Path, urdf: str, frame: str, n: int, *, locked: str = "", extra: str = "", task: str = "", grid: str = ""
) -> Path:
    """A minimal spec for an example-robot-data arm: joint-side drives of 50 N*m, 3 rad/s."""
    acts = ", ".join(["{ peak_torque = 50.0, max_speed = 3.0, rotor_inertia = 0.0 }"] * n)
    task = task or '["x", "y", "z", "wx", "wy", "wz"]'
    text = (
        f'[robot]\nname = "arm"\nurdf = "erd:{urdf}"\nframe = "{frame}"\ntask = {task}\n'
        f"gear_ratios = {[1.0] * n}\nactuators = [{acts}]\n{extra}\n"
    )
    if locked:
        text += f"locked_joints = {{ {locked} }}\n"
    text += grid or '\n[grid]\nkind = "random"\ncount = 8\nseed = 3\n'
    p = tmp / "arm.toml"
    p.write_text(text)
    return p


@pytest.fixture(scope="module")
def kinova(tmp_path_factory):
    return load_robot(arm_toml(tmp_path_factory.mktemp("kinova"), KINOVA, "j2s6s200_end_effector", 6))


def _native_q(model: pin.Model, q: np.ndarray) -> np.ndarray:
    """Pinocchio's configuration vector of the native model for joint angles q (n,): (cos, sin)
    for a continuous (unbounded revolute) joint, the angle otherwise."""
    out = np.empty(model.nq)
    for j in range(1, model.njoints):
        jm, a = model.joints[j], q[model.joints[j].idx_v]
        if jm.nq == 2:
            out[jm.idx_q : jm.idx_q + 2] = (math.cos(a), math.sin(a))
        else:
            out[jm.idx_q] = a
    return out


def test_kinova_continuous_joints_match_native_pinocchio(kinova):
    native = pin.buildModelFromUrdf(str(ERD / KINOVA))
    assert native.nq == 9 and native.nv == 6  # three (cos, sin) joints
    assert list(kinova.continuous) == [True, False, False, True, False, True]
    data = native.createData()
    fid = native.getFrameId("j2s6s200_end_effector")
    rng = np.random.default_rng(7)
    q = rng.uniform(-7.0, 7.0, (5, 6))  # continuous angles beyond +-pi on purpose
    for engine in ("numpy", "pinocchio"):
        d = dyn.compute(kinova, q, engine=engine)
        for k in range(len(q)):
            qn = _native_q(native, q[k])
            M = pin.crba(native, data, qn)
            M = np.triu(M) + np.triu(M, 1).T
            np.testing.assert_allclose(d.mass_matrix[k], M, rtol=1e-9, atol=1e-12)
            np.testing.assert_allclose(
                d.gravity[k], pin.computeGeneralizedGravity(native, data, qn), rtol=1e-9, atol=1e-12
            )
            J = pin.computeFrameJacobian(native, data, qn, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
            np.testing.assert_allclose(d.jacobian[k], J, rtol=1e-9, atol=1e-12)
            np.testing.assert_allclose(d.op_point[k], data.oMf[fid].translation, rtol=1e-9, atol=1e-12)


def test_continuous_q_plus_2pi_gives_the_same_row(kinova):
    rng = np.random.default_rng(11)
    q = kinova.lower + (kinova.upper - kinova.lower) * rng.random((6, 6))
    shifted = q.copy()
    shifted[:, kinova.continuous] += 2 * np.pi * rng.integers(-2, 3, (6, 3))
    a = evaluate(kinova, q, velocity=True).to_polars()
    b = evaluate(kinova, shifted, velocity=True).to_polars()
    assert a.columns == b.columns
    for col in a.columns:
        x, y = a[col], b[col]
        if x.dtype in (pl.Float64, pl.Float32):
            np.testing.assert_allclose(y.to_numpy(), x.to_numpy(), rtol=1e-9, atol=1e-9, err_msg=col)
        elif x.dtype == pl.List(pl.Float64):
            np.testing.assert_allclose(
                np.concatenate(y.to_list()), np.concatenate(x.to_list()), rtol=1e-9, atol=1e-9, err_msg=col
            )
        elif x.dtype in (pl.Boolean, pl.Int32, pl.Int64, pl.Utf8):
            assert x.to_list() == y.to_list(), col
    assert b["within_limits"].all()


def test_wrap_is_half_open():
    v = wrap_angle(np.array([np.pi, -np.pi, 3 * np.pi, 0.5, -0.5 + 4 * np.pi, 7.0]))
    assert np.all(v >= -np.pi) and np.all(v < np.pi)
    np.testing.assert_allclose(v, [-np.pi, -np.pi, -np.pi, 0.5, -0.5, 7.0 - 2 * np.pi], rtol=0, atol=1e-12)


def test_continuous_angles_exempt_from_limits_but_revolute_checked(kinova):
    q = np.zeros((2, 6))
    q[:, [1, 2, 4]] = 3.0  # the revolute joints 2, 3, 5 within their limits
    q[0, 0] = 40.0  # continuous
    q[1, 1] = 6.0  # revolute beyond its upper limit 5.46 rad
    assert kinova.within_limits(q).tolist() == [True, False]


def test_inspect_wraps_continuous_angles(tmp_path, capsys):
    import json

    spec = arm_toml(tmp_path, KINOVA, "j2s6s200_end_effector", 6)
    code, out, err = run_cli(["inspect", spec, "--q", "7,3,3,0,3,-4", "--json"], capsys)
    assert code == 0, err
    q = json.loads(out)["q"]
    np.testing.assert_allclose(q, [7 - 2 * np.pi, 3, 3, 0, 3, -4 + 2 * np.pi], rtol=0, atol=1e-12)


def test_file_grid_with_continuous_angles_maps_wrapped(tmp_path):
    from pipeline.jobs.mapping import MapOptions
    from pipeline.jobs.maps import run_map

    q = np.array([[0.3, 3.0, 3.0, 0.2, 3.0, 0.1], [0.3 + 2 * np.pi, 3.0, 3.0, 0.2 - 4 * np.pi, 3.0, 0.1 + 2 * np.pi]])
    pl.DataFrame({f"q{i + 1}": q[:, i] for i in range(6)}).write_csv(tmp_path / "grid.csv")
    spec = arm_toml(tmp_path, KINOVA, "j2s6s200_end_effector", 6, grid='\n[grid]\nkind = "file"\npath = "grid.csv"\n')
    out = tmp_path / "out"
    s = run_map("arm", str(spec), out, options=MapOptions(scheduler="sync", progress=False))
    assert s.outside_limits == 0
    cap = pl.read_parquet(out / "capability").sort("config_id")
    a, b = cap.row(0, named=True), cap.row(1, named=True)
    for key in ("q1", "q4", "q6", "acc_lin_max", "acc_ang_max", "force_max", "alpha_pct"):
        assert b[key] == pytest.approx(a[key], rel=1e-9, abs=1e-12), key


# --- names shared by several frame types --------------------------------------------------------


def test_z1_shared_frame_name_resolves_to_the_link(tmp_path):
    spec = arm_toml(tmp_path, "z1_description/urdf/z1.urdf", "gripperStator", 6, locked="jointGripper = 0.0")
    rob = load_robot(spec)
    f = rob.model.frames[rob.frame_id]
    assert f.name == "gripperStator" and f.type == pin.FrameType.BODY
    spec.write_text(spec.read_text().replace("gear_ratios", 'frame_type = "fixed_joint"\ngear_ratios'))
    rob2 = load_robot(spec)
    assert rob2.model.frames[rob2.frame_id].type == pin.FrameType.FIXED_JOINT
    # the link and the fixed joint that carries it share one placement
    d1, d2 = dyn.compute(rob, np.full((1, 6), 0.3)), dyn.compute(rob2, np.full((1, 6), 0.3))
    np.testing.assert_allclose(d1.op_point, d2.op_point, rtol=1e-12)


def test_frame_type_without_such_frame_is_one_line(tmp_path, capsys):
    spec = arm_toml(
        tmp_path,
        "z1_description/urdf/z1.urdf",
        "gripperStator",
        6,
        locked="jointGripper = 0.0",
        extra='frame_type = "joint"',
    )
    code, _, err = run_cli(["inspect", spec, "--q", "0,0,0,0,0,0"], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert err.startswith("error: ") and "robot.frame_type" in err and "fixed_joint" in err


def test_ambiguous_frame_name_is_one_error():
    model = pin.buildModelFromUrdf(str(ERD / "so_arm_description/urdf/so100.urdf"))
    for kind in (pin.FrameType.OP_FRAME, pin.FrameType.SENSOR):  # no link of that name: nothing to prefer
        model.addFrame(pin.Frame("tcp", 6, 0, pin.SE3.Identity(), kind))
    with pytest.raises(RobotSpecError, match=r"'tcp' names 2 frames \(op, sensor\); set robot.frame_type"):
        resolve_frame(model, "tcp", None, "spec.toml")


def test_so100_gripper_locked_and_shared_name(tmp_path):
    spec = arm_toml(
        tmp_path, "so_arm_description/urdf/so100.urdf", "gripper", 5, locked="gripper = 0.0", task='["x", "y", "z"]'
    )
    rob = load_robot(spec)
    assert rob.n == 5 and "gripper" not in rob.joint_names
    assert rob.model.frames[rob.frame_id].type == pin.FrameType.BODY
    # independent: Pinocchio's own reduction of the model with the gripper joint renamed by hand
    full = pin.buildModelFromUrdf(str(ERD / "so_arm_description/urdf/so100.urdf"))
    q = np.array([0.1, -0.4, 0.8, 0.3, -0.2])
    red = reduce_model(full, [full.getJointId("gripper")], pin.neutral(full))
    data = red.createData()
    np.testing.assert_allclose(
        dyn.compute(rob, q[None]).gravity[0], pin.computeGeneralizedGravity(red, data, q), rtol=1e-9, atol=1e-12
    )
