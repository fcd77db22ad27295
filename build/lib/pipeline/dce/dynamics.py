"""The dynamics layer: the only place that calls Pinocchio, batched over configurations.

For q of shape (N, n) it returns the quantities the DCE need (seed 000 eq. 1–2, seed 001
eq. A.1–A.7), all SI, world-frame (Pinocchio ``LOCAL_WORLD_ALIGNED``) for task quantities:

- ``mass_matrix`` A(q), (N, n, n) [kg·m² for revolute joints], links + payload + the reflected
  rotor inertia Gᵀ diag(I_rotor) G of the actuator set;
- ``gravity`` g(q), (N, n) [N·m], joint side, payload included;
- ``jacobian`` J(q), (N, n, n), the task rows of the operational frame's Jacobian [m/rad; rad/rad];
- ``op_point`` (N, 3) [m], the operational point in the world frame;
- with ``velocity=True``: ``christoffel`` Γ, (N, n, n, n), b_k(q̇) = Σ_ij Γ[k, i, j] q̇_i q̇_j
  [kg·m²] (symmetric in i, j), so that b = C(q, q̇) q̇ is the Coriolis/centrifugal joint torque;
  and ``jacobian_derivative`` D, (N, n, n, n) with D[:, a, j, i] = ∂J[a, j]/∂q_i, so that the
  task-space drift is J̇ q̇ = Σ_ij D[a, j, i] q̇_j q̇_i [m/s², rad/s²].

Both are exact (no finite differences): Γ[:, :, i, :] is Pinocchio's Christoffel-consistent
Coriolis matrix C(q, e_i), and D[..., i] is the frame-Jacobian time variation for q̇ = e_i (J̇ is
linear in q̇, J̇(e_i) = ∂J/∂q_i). Rotor inertia is constant, so it adds no Coriolis terms.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from pipeline.model.actuators import ActuatorSet
from pipeline.model.robot import Robot

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@dataclass(frozen=True)
class Dynamics:
    """Batched dynamics of one robot and actuator set; see the module docstring for units."""

    q: np.ndarray
    mass_matrix: np.ndarray
    gravity: np.ndarray
    jacobian: np.ndarray
    op_point: np.ndarray
    christoffel: np.ndarray | None = None
    jacobian_derivative: np.ndarray | None = None

    @property
    def n(self) -> int:
        return self.q.shape[1]


def reflected_rotor_inertia(transmission: np.ndarray, rotor_inertia: np.ndarray) -> np.ndarray:
    """Gᵀ diag(I_rotor) G, (n, n) [kg·m²]: the rotors' kinetic energy ½ (G q̇)ᵀ I (G q̇)."""
    return transmission.T @ (rotor_inertia[:, None] * transmission)


def compute(robot: Robot, q: np.ndarray, actuators: ActuatorSet | None = None, *, velocity: bool = False) -> Dynamics:
    """Evaluate the dynamics at every row of ``q`` (N, n) [rad] for one actuator set.

    The per-configuration loop holds the Pinocchio calls only; everything else is numpy.
    """
    actuators = actuators or robot.actuators
    q = np.ascontiguousarray(q, dtype=float)
    N, n = q.shape
    model = robot.model_for(actuators)
    data = model.createData()
    fid = robot.frame_id
    rows = list(robot.task_rows)
    M = np.empty((N, n, n))
    g = np.empty((N, n))
    J6 = np.empty((N, 6, n))
    p = np.empty((N, 3))
    crba, grav, jac = pin.crba, pin.computeGeneralizedGravity, pin.computeFrameJacobian
    frame = data.oMf[fid]  # a reference into data: computeFrameJacobian updates it
    for k, qk in enumerate(q):
        M[k] = crba(model, data, qk)
        g[k] = grav(model, data, qk)
        J6[k] = jac(model, data, qk, fid, LWA)
        p[k] = frame.translation
    J = J6 if rows == list(range(6)) else np.ascontiguousarray(J6[:, rows])
    # crba fills the upper triangle only: mirror it.
    lo = np.tril_indices(n, -1)
    M[:, lo[0], lo[1]] = M[:, lo[1], lo[0]]
    M += reflected_rotor_inertia(robot.transmission, actuators.rotor_inertia)
    gam = dj = None
    if velocity:
        gam, dj = _velocity_terms(model, data, q, fid, rows)
    return Dynamics(q, M, g, J, p, gam, dj)


def _velocity_terms(model, data, q, fid, rows) -> tuple[np.ndarray, np.ndarray]:
    N, n = q.shape
    cor_i = np.empty((N, n, n, n))  # [k, i] = C(q_k, e_i)
    dj_i = np.empty((N, n, 6, n))  # [k, i] = J̇(q_k, e_i), all six spatial rows
    eye = np.eye(n)
    cor, jtv, fjtv = pin.computeCoriolisMatrix, pin.computeJointJacobiansTimeVariation, pin.getFrameJacobianTimeVariation
    for k, qk in enumerate(q):
        ck, dk = cor_i[k], dj_i[k]
        for i in range(n):
            ck[i] = cor(model, data, qk, eye[i])
            jtv(model, data, qk, eye[i])
            dk[i] = fjtv(model, data, fid, LWA)
    # Γ[k, a, i, j] = C(e_i)[a, j];  D[k, a, j, i] = J̇(e_i)[a, j]
    gam = cor_i.transpose(0, 2, 1, 3)
    dj = dj_i[:, :, rows].transpose(0, 2, 3, 1)
    # C(q, e_i)[a, j] = Γ_aij is symmetric in (i, j) in exact arithmetic; remove round-off.
    gam = 0.5 * (gam + np.swapaxes(gam, 2, 3))
    return gam, dj
