"""Pose, pose Jacobian and pose error of the operational frame for a batch of configurations
(configuration axis last, as :mod:`pipeline.dce.rigid`): what both inverse kinematics solvers,
the damped least squares of :mod:`pipeline.dce.ik` and the closed form of
:mod:`pipeline.dce.ik_pieper`, evaluate. ``kin`` is a :class:`pipeline.dce.ik.Kinematics`."""

from __future__ import annotations

from typing import Any

import numpy as np

from pipeline.dce import rigid


def pose_jacobian(kin: Any, qT: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Operational frame position p (3, N) [m], rotation R (3, 3, N) and task Jacobian J
    (6, n, N) (LOCAL_WORLD_ALIGNED: rows [v; ω]) at configurations qT (n, N)."""
    tree = kin.tree
    R, o, p = rigid.forward_kinematics(tree, qT)
    f = tree.frame_joint
    Rf = (
        np.einsum("abN,bc->acN", R[:, :, f], kin.frame_rotation)
        if f >= 0
        else np.repeat(kin.frame_rotation[:, :, None], qT.shape[1], axis=2)
    )
    z = R[:, 2]
    on = tree.on_path[:, None]
    rev = kin.revolute[:, None]
    w = np.where(rev, z, 0.0) * on
    v = np.where(rev, rigid.cross(z, p[:, None] - o), z) * on
    return p, Rf, np.concatenate([v, w])


def rotation_log(R: np.ndarray) -> np.ndarray:
    """The rotation vectors (3, N) [rad] of rotation matrices R (3, 3, N): angle θ ∈ [0, π] times
    the unit axis (exact near 0 and near π)."""
    vee = 0.5 * np.stack([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])  # sin θ · u
    c = np.clip(0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0), -1.0, 1.0)
    s = np.linalg.norm(vee, axis=0)
    th = np.arctan2(s, c)
    small = s < 1e-7
    scale = np.where(small, 1.0 + th * th / 6.0, th / np.where(small, 1.0, s))
    out = vee * scale
    near_pi = (c < -0.99) & ~small
    near_pi |= small & (c < 0)
    if near_pi.any():  # u uᵀ = (R + I)/2 at θ = π: the column of the largest diagonal
        Rp = R[:, :, near_pi]
        B = 0.5 * (Rp + np.eye(3)[:, :, None])
        k = np.argmax(np.stack([B[0, 0], B[1, 1], B[2, 2]]), axis=0)
        col = B[:, k, np.arange(len(k))]
        u = col / np.sqrt(np.maximum(B[k, k, np.arange(len(k))], 1e-300))
        u *= np.where(np.sum(u * vee[:, near_pi], axis=0) < 0, -1.0, 1.0)  # the sign of sin θ · u
        out[:, near_pi] = u * th[near_pi]
    return out


def pose_error(
    kin: Any, qT: np.ndarray, p_t: np.ndarray, R_t: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(error e (6, N) world [m; rad], position error (N,) m, rotation angle (N,) rad, J (6, n, N))."""
    p, R, J = pose_jacobian(kin, qT)
    e = np.zeros((6, qT.shape[1]))
    e[:3] = p_t - p
    if R_t is not None:
        e[3:] = rotation_log(np.einsum("abN,cbN->acN", R_t, R))
    return e, np.linalg.norm(e[:3], axis=0), np.linalg.norm(e[3:], axis=0), J
