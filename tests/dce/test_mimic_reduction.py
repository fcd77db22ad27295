"""``<mimic>`` joints on the chain: the reduced dynamics against the full model.

The reference is Pinocchio's model of the same URDF with every follower an independent joint
(``mimic=False``) and S, c rebuilt from the URDF text (tests.helpers.mimic_arms.selection):
M_r = Sᵀ M S, g_r = Sᵀ g(S q_r + c), J_r = J S, b_r = Sᵀ b(S q_r + c, S q̇_r) (RNEA at zero
acceleration minus gravity), J̇_r q̇_r = J̇ S q̇_r, at 20 random configurations and velocities, for
both engines, on three arms (a follower on the chain, a second one off it carried along, a
prismatic follower of a revolute leader); motor masses and a payload on the full model's bodies;
collision shapes on the follower's link. The capability (the isotropic acceleration x_intercept) is checked against a
brute-force search over directions of the n_r actuators' torque box, whose torques come from the
full model's RNEA contracted with S (virtual work), never from pipeline.dce.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from pipeline.dce.capability import evaluate
from pipeline.dce.dynamics import compute
from pipeline.errors import RobotSpecError
from pipeline.model import load_robot
from tests.helpers.mimic_arms import branch_mimic_urdf, planar_mimic_urdf, selection, slide_mimic_urdf, spec_text
from tests.independent import directions
from tests.tolerance import assert_close

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
#: name -> (URDF text, task rows, independent joints in the order of q1..qn, followers)
ARMS = {
    "planar": (planar_mimic_urdf, ["x", "z"], ["joint1", "joint2"], ["joint3"]),
    "branch": (branch_mimic_urdf, ["x", "z"], ["joint1", "joint2"], ["joint3", "joint4"]),
    "slide": (slide_mimic_urdf, ["x", "y", "z"], ["j1", "j2", "j4"], ["j3"]),
}


def _robot(tmp, name: str, text: str | None = None, rotor: float = 0.0):
    make, task, free, _ = ARMS[name]
    urdf = tmp / f"{name}.urdf"
    urdf.write_text(text if text is not None else make())
    spec = tmp / f"{name}.toml"
    spec.write_text(spec_text(urdf, task, len(free), rotor))
    return load_robot(spec)


@pytest.fixture(params=sorted(ARMS))
def arm(request, tmp_path):
    make, task, free, followers = ARMS[request.param]
    robot = _robot(tmp_path, request.param)
    full = pin.buildModelFromXML(make())  # every follower an independent joint
    names = list(full.names)[1:]
    S, c = selection(make(), names, free)
    return robot, full, S, c, free, followers


def _full_terms(full, fid, rows, q, v):
    """M, g, J (task rows), b = C(q, v) v and the drift J̇ v of the full model by Pinocchio."""
    data = full.createData()
    M = pin.crba(full, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    zero = np.zeros(full.nv)
    g = pin.rnea(full, data, q, zero, zero)
    b = pin.rnea(full, data, q, v, zero) - g
    J = pin.computeFrameJacobian(full, data, q, fid, LWA)[rows]
    pin.computeJointJacobiansTimeVariation(full, data, q, v)
    drift = pin.getFrameJacobianTimeVariation(full, data, fid, LWA)[rows] @ v
    return M, g, J, b, drift


def test_the_model_has_one_coordinate_per_independent_joint(arm):
    robot, full, S, _, free, followers = arm
    assert robot.n == len(free) == S.shape[1]
    assert robot.joint_names == free
    assert robot.posed_joint_names == list(full.names)[1:]
    assert len(robot.actuators.peak_torque) == len(free)
    assert all(any(f"joint {f} follows" in n for n in robot.notes) for f in followers)


@pytest.mark.parametrize("engine", ["numpy", "pinocchio"])
def test_reduced_dynamics_equal_the_full_model_contracted_with_s(arm, engine):
    robot, full, S, c, free, _ = arm
    rng = np.random.default_rng(32)
    qr = rng.uniform(-1.2, 1.2, size=(20, len(free)))
    vr = rng.uniform(-2.0, 2.0, size=(20, len(free)))
    d = compute(robot, qr, velocity=True, engine=engine)
    rows = list(robot.task_rows)
    fid = full.getFrameId("tip")
    for k in range(len(qr)):
        M, g, J, b, drift = _full_terms(full, fid, rows, S @ qr[k] + c, S @ vr[k])
        assert_close(d.mass_matrix[k], S.T @ M @ S, floor=1)
        assert_close(d.gravity[k], S.T @ g, floor=1)
        assert_close(d.jacobian[k], J @ S, floor=1)
        assert d.christoffel is not None and d.jacobian_derivative is not None
        b_r = np.einsum("kij,i,j->k", d.christoffel[k], vr[k], vr[k])
        assert_close(b_r, S.T @ b, floor=1)
        drift_r = np.einsum("aji,j,i->a", d.jacobian_derivative[k], vr[k], vr[k])
        assert_close(drift_r, drift, floor=1)
        p = full.createData()
        pin.framesForwardKinematics(full, p, S @ qr[k] + c)
        assert_close(d.op_point[k], p.oMf[fid].translation, floor=1)


def test_rotor_inertia_is_added_on_the_reduced_coordinates(tmp_path):
    """G = I, rotor inertia 0.3 kg·m² on each of the n_r motors: M_r gains 0.3 I (n_r × n_r)."""
    bare, rotor = _robot(tmp_path, "planar"), _robot(tmp_path, "planar", rotor=0.3)
    q = np.random.default_rng(3).uniform(-1, 1, size=(4, 2))
    assert_close(compute(rotor, q).mass_matrix, compute(bare, q).mass_matrix + 0.3 * np.eye(2), floor=1)


def _reference_torque_map(robot, full, S, c, qr):
    """E (n_r, m): motor torque per unit task acceleration at rest, and the gravity torque g_r,
    from the full model's RNEA at q = S q_r + c and q̈ = S q̈_r, contracted with Sᵀ (G = I)."""
    data = full.createData()
    q, zero = S @ qr + c, np.zeros(full.nv)
    g = S.T @ pin.rnea(full, data, q, zero, zero)
    J = (pin.computeFrameJacobian(full, data, q, full.getFrameId("tip"), LWA) @ S)[list(robot.task_rows)]
    cols = []
    for k in range(robot.n_task):
        qdd_r = np.linalg.solve(J, np.eye(robot.n_task)[k])
        cols.append(S.T @ pin.rnea(full, data, q, zero, S @ qdd_r) - g)
    return np.array(cols).T, g


def test_acceleration_capability_against_brute_force_over_the_torque_box(arm):
    """The worst-direction acceleration x_intercept [m/s²]: the smallest over task directions u
    of the largest s with s·E u inside the box [−τ_max − g_r, τ_max − g_r] (n_r actuators)."""
    robot, full, S, c, free, _ = arm
    q = np.random.default_rng(5).uniform(-1.0, 1.0, size=(4, len(free)))
    cap = evaluate(robot, q)
    U = directions(robot.n_linear, 20000)
    tmax = robot.actuators.peak_torque
    checked = 0
    for k in range(len(q)):
        if cap.dce.singular[k] or not cap.dce.gravity_feasible[k]:
            continue
        E, g = _reference_torque_map(robot, full, S, c, q[k])
        up, lo = tmax - g, tmax + g
        tau = U @ E.T  # (directions, n_r): torque per unit acceleration along u
        s = 1.0 / np.maximum(tau / up, -tau / lo).max(axis=1)
        x = cap.acc.x_intercept[k]
        assert x <= s.min() * (1 + 1e-9)
        assert s.min() <= x * (1 + 3e-3)
        checked += 1
    assert checked >= 3


def test_follower_limits_narrow_the_leader_range(tmp_path):
    """joint3 in [-0.4, 0.5] with q3 = 0.5 q2 + 0.1: q2 in [-1, 0.8] (within its own ±2.5)."""
    text = planar_mimic_urdf().replace(
        '<limit lower="-2.5" upper="2.5" effort="40" velocity="2"/><mimic',
        '<limit lower="-0.4" upper="0.5" effort="40" velocity="2"/><mimic',
    )
    robot = _robot(tmp_path, "planar", text)
    assert_close(robot.lower, [-2.5, -1.0])
    assert_close(robot.upper, [2.5, 0.8])


@pytest.mark.parametrize(
    ("edit", "expected"),
    [
        (  # joint3 follows joint2, and joint2 follows joint1: a follower of a follower
            ('<joint name="joint2" type="revolute">', "</joint>", '<mimic joint="joint1"/></joint>'),
            "mimic: expected the name of a moving joint that mimics no other",
        ),
        (  # the follower's limits leave joint2 no range
            ('<limit lower="-2.5" upper="2.5" effort="40" velocity="2"/><mimic', None, None),
            "joint joint3: its limits [3, 4] leave its leader joint2 no range",
        ),
        (  # multiplier 0
            ('multiplier="0.5"', None, None),
            "joint joint3: a <mimic> multiplier 0",
        ),
    ],
)
def test_couplings_that_cannot_be_reduced_are_refused_in_one_line(tmp_path, edit, expected):
    text = planar_mimic_urdf()
    anchor, close, new = edit
    if close is not None:
        head, tail = text.split(anchor, 1)
        body, rest = tail.split(close, 1)
        text = head + anchor + body + new + rest
    elif anchor.startswith("<limit"):
        text = text.replace(anchor, '<limit lower="3" upper="4" effort="40" velocity="2"/><mimic')
    else:
        text = text.replace(anchor, 'multiplier="0"')
    with pytest.raises(RobotSpecError) as exc:
        _robot(tmp_path, "planar", text)
    line = str(exc.value)
    assert expected in line and "\n" not in line, line


def test_a_free_follower_of_a_locked_leader_is_refused(tmp_path):
    urdf = tmp_path / "planar.urdf"
    urdf.write_text(planar_mimic_urdf())
    spec = tmp_path / "planar.toml"
    spec.write_text(spec_text(urdf, ["x"], 1).replace("[robot]\n", "[robot]\nlocked_joints = { joint2 = 0.4 }\n"))
    with pytest.raises(RobotSpecError, match=r"joint3: free, but it mimics joint2, locked at 0.4: lock it too, at "):
        load_robot(spec)


def test_collision_shapes_ride_on_the_followers_link(tmp_path):
    """A box on link3 (carried by the follower joint3) and one on link1: their world poses from
    the robot's collision model equal the full model's link placements at S q_r + c times the
    box origin, and coal's check runs on the reduced coordinates."""
    from pipeline.dce.collision import check_collisions, shape_poses
    from pipeline.model.collision_geometry import collision_of
    from pipeline.model.scene import Scene

    box = '<collision><origin xyz="0.2 0 0"/><geometry><box size="0.4 0.05 0.05"/></geometry></collision></link>'
    text = planar_mimic_urdf()
    for link in ("link1", "link3"):
        head, tail = text.split(f'<link name="{link}">', 1)
        body, rest = tail.split("</link>", 1)
        text = head + f'<link name="{link}">' + body + box + rest
    robot = _robot(tmp_path, "planar", text)
    cm = collision_of(robot, Scene())
    assert cm is not None and [s.name for s in cm.shapes] == ["link1", "link3"]
    full = pin.buildModelFromXML(text)
    S, c = selection(text, list(full.names)[1:], ARMS["planar"][2])
    q = np.random.default_rng(8).uniform(-2.0, 2.0, size=(6, 2))
    W = shape_poses(cm, robot.model, q)
    data, offset = full.createData(), pin.SE3(np.eye(3), np.array([0.2, 0.0, 0.0]))
    for k in range(len(q)):
        pin.framesForwardKinematics(full, data, S @ q[k] + c)
        for s, link in enumerate(("link1", "link3")):
            ref = (data.oMf[full.getFrameId(link)] * offset).homogeneous
            assert_close(W[k, s], ref, floor=1)
    assert check_collisions(cm, robot.model, q).colliding.shape == (6,)


def test_motor_masses_and_payload_sit_on_the_full_models_bodies(tmp_path):
    """The slide arm with 1.5 kg motors and a 2 kg point payload 0.05 m along the tip's x: motor
    i on the parent body of independent joint i at its origin (j4's on l3, carried by the follower
    j3), the payload on the tip's body. The reference adds the point masses to the full model."""
    make, _, free, _ = ARMS["slide"]
    urdf = tmp_path / "slide.urdf"
    urdf.write_text(make())
    spec = tmp_path / "slide.toml"
    text = spec_text(urdf, ["x", "y", "z"], 3).replace('speed_torque = "flat"}', 'speed_torque = "flat", mass = 1.5}')
    spec.write_text(text + "[robot.payload]\nmass = 2.0\ncom = [0.05, 0.0, 0.0]\n")
    robot = load_robot(spec)
    full = pin.buildModelFromXML(make())
    for name in free:
        jid = full.getJointId(name)
        lever = full.jointPlacements[jid].translation
        full.inertias[full.parents[jid]] += pin.Inertia(1.5, lever, np.zeros((3, 3)))
    tip = full.frames[full.getFrameId("tip")]
    full.inertias[tip.parentJoint] += pin.Inertia(2.0, tip.placement.act(np.array([0.05, 0.0, 0.0])), np.zeros((3, 3)))
    S, c = selection(make(), list(full.names)[1:], free)
    q = np.random.default_rng(11).uniform(-1.0, 1.0, size=(5, 3))
    for engine in ("numpy", "pinocchio"):
        d = compute(robot, q, engine=engine)
        for k in range(len(q)):
            M, g, *_ = _full_terms(full, full.getFrameId("tip"), [0, 1, 2], S @ q[k] + c, np.zeros(4))
            assert_close(d.mass_matrix[k], S.T @ M @ S, floor=1)
            assert_close(d.gravity[k], S.T @ g, floor=1)
