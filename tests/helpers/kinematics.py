"""The independent forward kinematics of the task-space tests: Pinocchio's frame placement."""

from __future__ import annotations

import numpy as np
import pinocchio as pin


def fk(robot, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pinocchio's operational frame position (N, 3) and rotation (N, 3, 3): the independent FK."""
    data = robot.model.createData()
    P, R = np.empty((len(q), 3)), np.empty((len(q), 3, 3))
    for i, qi in enumerate(q):
        pin.framesForwardKinematics(robot.model, data, qi)
        P[i], R[i] = data.oMf[robot.frame_id].translation, data.oMf[robot.frame_id].rotation
    return P, R


def rot_angle(Ra: np.ndarray, Rb: np.ndarray) -> np.ndarray:
    """Angle of Ra Rbᵀ per row [rad], by Pinocchio's log3."""
    return np.array([np.linalg.norm(pin.log3(a @ b.T)) for a, b in zip(Ra, Rb)])
