"""Shared cases of the placement tests: configs with a [place] table, task files made by forward
kinematics from a known base, and the independent recomputation of a candidate's margin (IK of
each pose from the candidate base, then ``pipeline.evaluate``; Pinocchio's FK checks each branch)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pinocchio as pin
import polars as pl

import pipeline as dc
from pipeline.dce import ik
from pipeline.model.levels import PayloadCapacity, PerformancePoint
from tests.helpers.collision_reference import brute_force
from tests.helpers.paths import ROOT


def place_config(tmp: Path, robot: str, place: str, extra: str = "") -> Path:
    """configs/<robot>.toml with absolute paths, its [grid] kept, and ``place`` appended."""
    src = (ROOT / "configs" / f"{robot}.toml").read_text()
    src = re.sub(r'urdf = "urdf/', f'urdf = "{ROOT / "configs" / "urdf"}/', src)
    src = src.replace('"../catalogs/', f'"{ROOT / "catalogs"}/')
    p = tmp / f"{robot}_place.toml"
    p.write_text(src + "\n" + extra + "\n[place]\n" + place + "\n")
    return p


def rz(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def fk_world(robot, q: np.ndarray, base: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pinocchio FK of the operational frame at q (N, n), placed at base (x, y, z, yaw): world
    positions (N, 3) [m], rotations (N, 3, 3)."""
    data = robot.model.createData()
    pos, rot = [], []
    R0 = rz(base[3])
    for qk in q:
        pin.framesForwardKinematics(robot.model, data, qk)
        f = data.oMf[robot.frame_id]
        pos.append(base[:3] + R0 @ f.translation)
        rot.append(R0 @ f.rotation)
    return np.array(pos), np.array(rot)


def write_task(path: Path, pos: np.ndarray, rot: np.ndarray | None, extra: dict | None = None) -> Path:
    cols = {"x": pos[:, 0], "y": pos[:, 1], "z": pos[:, 2]}
    if rot is not None:
        quat = np.array([pin.Quaternion(R).coeffs() for R in rot])  # x, y, z, w
        cols.update(qx=quat[:, 0], qy=quat[:, 1], qz=quat[:, 2], qw=quat[:, 3])
    cols.update(extra or {})
    pl.DataFrame(cols).write_csv(path)
    return path


def pose_margin(cap, kind: str, m_req: float) -> np.ndarray:
    if kind == "point":
        return cap.point_results[0].scale
    iv = cap.payload["hold"]
    return np.where(np.isfinite(iv.m_max) & (iv.m_min <= m_req), np.nan_to_num(iv.m_max) / m_req, 0.0)


def exact_margin(cfg, base: np.ndarray, pos: np.ndarray, rot: np.ndarray | None, reqs: list) -> tuple[float, int]:
    """min over the poses of the best branch's margin from ``base`` (x, y, z, yaw), and the
    limiting pose; reqs[i]: PerformancePoint, ("payload", m_req) or None. -inf: a pose unreached.
    A branch counts when the arm's own body is clear there (Pinocchio's ``computeDistances`` on
    every pair, :func:`tests.helpers.collision_reference.brute_force`), for a model with
    collision geometry; the configs here have no ``[scene]``."""
    rob, acts = cfg.robot, cfg.actuator_sets[0]
    kin = ik.Kinematics.of(rob)
    Rt = rz(base[3]).T
    p_b = (pos - base[:3]) @ Rt.T
    R_b = None if rot is None else np.einsum("ij,kjl->kil", Rt, rot)
    sol = ik.solve(kin, p_b, R_b, seeds=16, rng=np.random.default_rng(7))
    data = rob.model.createData()
    best = []
    for i, r in enumerate(reqs):
        qs = sol.q[(sol.target == i) & sol.reached]
        if len(qs) and cfg.collision() is not None:  # the arm's own body (no scene): clear branches only
            _, touch, _ = brute_force(rob.description.file, qs, "convex", scene=False, margin=0.0)
            qs = qs[~touch]
        if len(qs) == 0:
            return -np.inf, i
        for qk in qs:  # each branch is at its target (Pinocchio FK)
            pin.framesForwardKinematics(rob.model, data, qk)
            f = data.oMf[rob.frame_id]
            assert np.linalg.norm(f.translation - p_b[i]) < 1e-5
            if R_b is not None:
                assert np.linalg.norm(pin.log3(f.rotation.T @ R_b[i])) < 1e-5
        if r is None:
            best.append(np.inf)
        elif isinstance(r, PerformancePoint):
            best.append(float(np.max(pose_margin(dc.evaluate(rob, qs, acts, points=(r,)), "point", 0.0))))
        else:
            cap = dc.evaluate(rob, qs, acts, velocity=False, payload_capacity=PayloadCapacity())
            best.append(float(np.max(pose_margin(cap, "payload", r[1]))))
    return float(np.min(best)), int(np.argmin(best))
