"""Independent reference computations for the tests: no pipeline.dce.matrices / pipeline.dce.velocity formulas.

E is rebuilt column by column from Pinocchio's RNEA (the torque that produces a unit task
acceleration at rest), rotor inertia added as Gᵀ I G q̈; gravity torques from RNEA at rest.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin


def torque_map(robot, q, actuators=None):
    """(E, g_act): actuator torque per unit task acceleration (n x n) and gravity torque (n,),
    motor side, from RNEA only."""
    actuators = actuators or robot.actuators
    model = robot.model_for(actuators)
    data = model.createData()
    n = robot.n
    J = pin.computeFrameJacobian(model, data, q, robot.frame_id, pin.LOCAL_WORLD_ALIGNED)[list(robot.task_rows)]
    G = robot.transmission
    rotor = G.T @ np.diag(actuators.rotor_inertia) @ G
    zero = np.zeros(n)
    g = pin.rnea(model, data, q, zero, zero)
    cols = []
    for k in range(n):
        qdd = np.linalg.solve(J, np.eye(n)[k])  # at rest the drift J̇q̇ vanishes
        tau = pin.rnea(model, data, q, zero, qdd) - g + rotor @ qdd
        cols.append(np.linalg.solve(G.T, tau))
    return np.array(cols).T, np.linalg.solve(G.T, g), J


def sphere(dim: int, count: int, seed: int = 0) -> np.ndarray:
    """Unit vectors spread over S^{dim-1} (random + both signs of the axes)."""
    if dim == 1:
        return np.array([[1.0], [-1.0]])
    rng = np.random.default_rng(seed)
    u = rng.normal(size=(count, dim))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return np.concatenate([u, np.eye(dim), -np.eye(dim)])


def fibonacci_sphere(count: int) -> np.ndarray:
    i = np.arange(count) + 0.5
    phi = np.arccos(1 - 2 * i / count)
    th = np.pi * (1 + 5**0.5) * i
    return np.stack([np.cos(th) * np.sin(phi), np.sin(th) * np.sin(phi), np.cos(phi)], axis=1)


def directions(dim: int, count: int) -> np.ndarray:
    if dim == 3:
        return fibonacci_sphere(count)
    if dim == 2:
        t = np.linspace(0, 2 * np.pi, count, endpoint=False)
        return np.stack([np.cos(t), np.sin(t)], axis=1)
    return sphere(dim, count)
