"""The numpy dynamics engine against the Pinocchio engine, and the whole evaluation on both.

The Pinocchio engine (crba, gravity, frame Jacobian, and 2n Coriolis-matrix / Jacobian-time-
variation calls per configuration) is the reference: the numpy engine (pipeline.dce.rigid)
shares no formula with it. Evaluations on the two engines must agree in every float to
1e-10 · max(1, cond J) relative; limiting rows may differ only at ties (both choices give the
same intercept or scale), which happen where a margin is structurally symmetric (e.g. the
PUMA's joint 1 has g_1 ≡ 0, so its upper and lower rows tie).
"""

from __future__ import annotations

from dataclasses import fields, is_dataclass, replace
from functools import partial

import numpy as np
import pinocchio as pin
import pytest

from pipeline.dce import capability, dynamics, rigid
from pipeline.dce.linalg import batch_first, norm1, norm_last
from pipeline.dce.matrices import dce_matrices
from pipeline.dce.velocity import coriolis_forms
from pipeline.model import load_robot
from pipeline.model.actuators import ActuatorSet
from pipeline.model.levels import Level, PerformancePoint
from tests.helpers.reference import coriolis_forms_matmul

FIELDS = ("mass_matrix", "gravity", "jacobian", "op_point", "christoffel", "jacobian_derivative")


def _q(robot, n: int, seed: int) -> np.ndarray:
    """Random configurations within the joint limits, plus exact grid angles (structural zeros)."""
    rng = np.random.default_rng(seed)
    q = robot.lower + (robot.upper - robot.lower) * rng.random((n, robot.n))
    grid = np.deg2rad(rng.choice([0.0, 45.0, 90.0, -90.0, 180.0], size=(8, robot.n)))
    return np.concatenate([q, grid, np.zeros((1, robot.n))])


def _close(a: np.ndarray, b: np.ndarray, rtol: float) -> None:
    """|a − b| <= rtol · max|b| per configuration (leading axis), the scale floored at 1e-3 of
    the batch's (some configurations make a whole tensor vanish, up to round-off)."""
    N = b.shape[0]
    scale = np.abs(b.reshape(N, -1)).max(axis=1)
    scale = np.maximum(scale, 1e-3 * scale.max())
    err = np.abs((a - b).reshape(N, -1)).max(axis=1)
    assert np.all(err <= rtol * scale), f"max rel err {np.max(err / scale):.2e}"


def test_numpy_engine_matches_pinocchio_engine(robot):
    q = _q(robot, 300, seed=11)
    a = dynamics.compute(robot, q, velocity=True, engine="numpy")
    b = dynamics.compute(robot, q, velocity=True, engine="pinocchio")
    for f in FIELDS:
        assert getattr(a, f).shape == getattr(b, f).shape, f
        _close(getattr(a, f), getattr(b, f), 1e-12)


def test_numpy_engine_with_motor_masses(puma):
    heavy = ActuatorSet("heavy", tuple(replace(a, mass=2.0) for a in puma.actuators.actuators))
    q = _q(puma, 100, seed=12)
    a = dynamics.compute(puma, q, heavy, velocity=True)
    b = dynamics.compute(puma, q, heavy, velocity=True, engine="pinocchio")
    for f in FIELDS:
        _close(getattr(a, f), getattr(b, f), 1e-12)
    assert not np.allclose(a.gravity, dynamics.compute(puma, q).gravity)


def _synthetic_tree() -> tuple[pin.Model, int]:
    """A branching tree of every joint kind the numpy engine covers: aligned and unaligned
    revolute and prismatic joints, rotated joint placements, off-axis centres of mass, and an
    operational frame on a middle body of one branch."""
    rng = np.random.default_rng(5)
    model = pin.Model()
    kinds = [
        pin.JointModelRZ(),
        pin.JointModelRevoluteUnaligned(np.array([0.3, -0.5, 0.81]) / np.linalg.norm([0.3, -0.5, 0.81])),
        pin.JointModelPX(),
        pin.JointModelRY(),
        pin.JointModelPrismaticUnaligned(np.array([0.6, 0.0, 0.8])),
        pin.JointModelRX(),
        pin.JointModelRZ(),
    ]
    parents = [0, 1, 2, 3, 4, 2, 6]  # depth-first (as Pinocchio requires): joint 6 branches off joint 2
    for i, (jm, parent) in enumerate(zip(kinds, parents, strict=True), start=1):
        placement = pin.SE3(pin.exp3(rng.normal(size=3)), rng.normal(size=3) * 0.3)
        jid = model.addJoint(parent, jm, placement, f"j{i}")
        A = rng.normal(size=(3, 3))
        inertia = pin.Inertia(float(rng.uniform(0.5, 3.0)), rng.normal(size=3) * 0.2, A @ A.T * 0.05 + 0.01 * np.eye(3))
        model.appendBodyToJoint(jid, inertia, pin.SE3.Identity())
    frame = model.addFrame(
        pin.Frame(
            "tool", 4, 0, pin.SE3(pin.exp3(rng.normal(size=3)), np.array([0.1, -0.2, 0.3])), pin.FrameType.OP_FRAME
        )
    )
    return model, frame


def test_numpy_engine_on_a_branching_tree_with_prismatic_and_unaligned_joints():
    model, fid = _synthetic_tree()
    tree = rigid.tree_from_model(model, fid)
    assert tree is not None and tree.prismatic == (False, False, True, False, True, False, False)
    assert tree.on_path.tolist() == [True, True, True, True, False, False, False]
    q = np.random.default_rng(6).uniform(-2, 2, size=(50, model.nv))
    rows = [0, 1, 2, 3, 4, 5]
    st = rigid.static_terms(tree, np.ascontiguousarray(q.T))
    M, g, J, p = dynamics._static_pinocchio(model, q, fid, rows)
    _close(batch_first(st.M), M, 1e-12)
    _close(batch_first(st.g), g, 1e-12)
    _close(batch_first(st.J), J, 1e-12)
    _close(batch_first(st.p), p, 1e-12)
    gam, D = rigid.velocity_terms(tree, st, rows)
    gam_ref, D_ref = dynamics._velocity_terms(model, model.createData(), q, fid, rows)
    _close(batch_first(gam), gam_ref, 1e-12)
    _close(batch_first(D), D_ref, 1e-12)
    # Joints off the frame's branch do not move it: zero Jacobian columns and derivatives.
    off = [i for i in range(model.nv) if not tree.on_path[i]]
    assert off and np.all(batch_first(st.J)[:, :, off] == 0) and np.all(batch_first(D)[:, :, off] == 0)


@pytest.mark.parametrize("joint", [pin.JointModelRUBZ(), pin.JointModelHZ(0.1), pin.JointModelSpherical()])
def test_numpy_engine_declines_other_joints(joint):
    model = pin.Model()
    j1 = model.addJoint(0, pin.JointModelRZ(), pin.SE3.Identity(), "a")
    model.appendBodyToJoint(j1, pin.Inertia.Random(), pin.SE3.Identity())
    j2 = model.addJoint(j1, joint, pin.SE3.Random(), "b")
    model.appendBodyToJoint(j2, pin.Inertia.Random(), pin.SE3.Identity())
    fid = model.addFrame(pin.Frame("tool", j2, 0, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    assert rigid.tree_from_model(model, fid) is None


def test_tree_cache_follows_the_model_object_and_the_motor_masses(puma):
    t1 = rigid.tree_of(puma.model, puma.frame_id)
    assert rigid.tree_of(puma.model, puma.frame_id) is t1
    copy = puma.model.copy()
    t2 = rigid.tree_of(copy, puma.frame_id)
    assert t2 is not t1 and np.array_equal(t2.mass, t1.mass)
    heavy = ActuatorSet("heavy", tuple(replace(a, mass=2.0) for a in puma.actuators.actuators))
    t3 = rigid.tree_of(puma.model, puma.frame_id, lambda _: puma.model_for(heavy), heavy.mass.tobytes())
    assert t3 is not t1 and t3.mass.sum() == pytest.approx(t1.mass.sum() + 2.0 * 5)
    assert rigid.tree_of(puma.model, puma.frame_id, lambda _: puma.model_for(heavy), heavy.mass.tobytes()) is t3


def test_coriolis_forms_match_the_matmul_formula(puma):
    q = _q(puma, 200, seed=13)
    for engine in ("numpy", "pinocchio"):  # component-major views, and plain N-first arrays
        d = dynamics.compute(puma, q, velocity=True, engine=engine)
        dce = dce_matrices(
            d.mass_matrix, d.gravity, d.jacobian, puma.transmission, puma.actuators.peak_torque, puma.n_linear
        )
        H = coriolis_forms(d.christoffel, d.jacobian_derivative, d.mass_matrix, dce.J_inv, puma.transmission)
        ref = coriolis_forms_matmul(d.christoffel, d.jacobian_derivative, d.mass_matrix, dce.J_inv, puma.transmission)
        ok = ~dce.singular
        _close(H[ok], ref[ok], 1e-12 * np.maximum(1.0, dce.cond_j[ok]).max())


def test_norm_helpers_give_numpys_numbers():
    rng = np.random.default_rng(14)
    for k in range(8):
        x = rng.normal(size=(50, 6, 9))[:, :, :k] * 10.0 ** rng.integers(-3, 4, size=(50, 6, 1))
        assert np.array_equal(norm_last(x), np.linalg.norm(x, axis=-1))
    A = rng.normal(size=(50, 6, 6))
    assert np.array_equal(norm1(A), np.abs(A).sum(axis=1).max(axis=1))


# --- the whole evaluation on both engines ---------------------------------------------------


def _arrays(obj, prefix: str = "") -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    if isinstance(obj, np.ndarray):
        out[prefix] = obj
    elif is_dataclass(obj):
        for f in fields(obj):
            if f.name not in ("robot", "actuators", "levels", "points"):
                out.update(_arrays(getattr(obj, f.name), f"{prefix}.{f.name}"))
    elif isinstance(obj, (tuple, list)):
        for i, o in enumerate(obj):
            out.update(_arrays(o, f"{prefix}[{i}]"))
    elif isinstance(obj, dict):
        for k, o in obj.items():
            out.update(_arrays(o, f"{prefix}.{k}"))
    return out


#: limiting-row arrays -> the float they select, which must agree where the rows differ.
TIES = {"x_row": "x_intercept", "y_row": "y_intercept", "row": "scale"}
#: worst directions follow a limiting row.
WORST = {
    "worst_acc_lin": ".acc.x_row",
    "worst_acc_ang": ".acc.y_row",
    "worst_force": ".force_curve.x_row",
    "worst_moment": ".force_curve.y_row",
}


@pytest.mark.parametrize("name", ["puma560", "ur5", "planar3"])
def test_evaluate_agrees_on_both_engines(name, monkeypatch):
    robot = load_robot(name)
    q = _q(robot, 400, seed=15)
    levels = (Level(vel_lin=0.1), Level(vel_ang=2.0, force=1.0), Level(vel_lin=0.05, vel_ang=0.3))
    points = (
        PerformancePoint(acc_lin=9.8),
        PerformancePoint(acc_ang=20.0, vel_lin=0.5),
        PerformancePoint(vel_lin=0.1, vel_ang=0.2),
    )
    new = capability.evaluate(robot, q, levels=levels, points=points)
    monkeypatch.setattr(dynamics, "compute", partial(dynamics.compute, engine="pinocchio"))
    old = capability.evaluate(robot, q, levels=levels, points=points)
    a, b = _arrays(new), _arrays(old)
    assert a.keys() == b.keys()
    n = robot.n
    cond = np.maximum(1.0, np.where(np.isfinite(b[".dce.cond_j"]), b[".dce.cond_j"], 1.0))
    for key, y in b.items():
        x = a[key]
        assert x.shape == y.shape, key
        leaf = key.rsplit(".", 1)[-1]
        if leaf in WORST:  # compare where both chose the same limiting row
            same = a[WORST[leaf]] == b[WORST[leaf]]
            x, y, c = x[same], y[same], cond[same]
        else:
            c = cond
        if y.dtype.kind == "f":
            N = len(y)
            xx, yy = x.reshape(N, -1), y.reshape(N, -1)
            assert np.array_equal(np.isnan(xx), np.isnan(yy)) and np.array_equal(np.isinf(xx), np.isinf(yy)), key
            assert np.array_equal(xx[np.isinf(xx)], yy[np.isinf(yy)]), key
            fin = np.isfinite(yy)
            scale = np.where(fin, np.abs(yy), 0.0).max(axis=1, initial=0.0)
            err = np.abs(np.where(fin, xx, 0.0) - np.where(fin, yy, 0.0)).max(axis=1, initial=0.0)
            assert np.all(err <= 1e-10 * c * np.maximum(scale, 1e-300)), (
                f"{key}: {np.max(err / c / np.maximum(scale, 1e-300)):.1e}"
            )
        elif leaf in ("seg_row",) + tuple(TIES):
            differ = x != y
            # a tie: the two rows are the upper and lower bound of one actuator, and what they
            # limit is the same number (checked on the floats above)
            assert np.all((x[differ] % n) == (y[differ] % n)), key
            if leaf in TIES:
                parent = key.rsplit(".", 1)[0]
                i = np.flatnonzero(differ)
                assert np.allclose(
                    a[f"{parent}.{TIES[leaf]}"][i], b[f"{parent}.{TIES[leaf]}"][i], rtol=1e-10, atol=0
                ), key
        else:
            assert np.array_equal(x, y), key
