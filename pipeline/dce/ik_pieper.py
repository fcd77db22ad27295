"""Closed-form IK of 6-joint arms of the PUMA 560's geometry (Pieper's condition), batched.

Geometry required, checked numerically at q = 0 (:func:`pieper_of`) and then validated on random
configurations (an arm that fails either check gets the numeric IK of :mod:`pipeline.dce.ik`):

- axes 1 and 2 meet at the shoulder point S; axes 2 and 3 are parallel;
- axes 4, 5, 6 meet at the wrist centre W, a fixed point c of the operational frame
  (W = p + R c).

Then |W − S|² = A + B cos q3 + C sin q3 depends on q3 alone (two roots); the offset of W along
axis 2 is a constant h, so x·Rot(u1, q1) u2 = h gives two q1; q2 rotates W about axis 2 into
place (Paden–Kahan subproblem 1); (q4, q5) put axis 6 on R z6 (subproblem 2, two roots); q6 by
subproblem 1. At most 8 candidates per target, evaluated for all targets at once with the
numpy forward kinematics (:func:`pipeline.dce.ik_pose.pose_jacobian`); every candidate is then
checked by forward kinematics like a numeric solution (reached at 1e-6 m / 1e-6 rad, shifted by
2π into the joint limits, branches told apart modulo 2π).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from pipeline.dce import rigid
from pipeline.dce.ik_pose import pose_error, pose_jacobian

if TYPE_CHECKING:  # pipeline.dce.ik imports this module
    from pipeline.dce.ik import Kinematics

#: Geometry tolerance of :func:`pieper_of` [m, rad].
GEOMETRY_TOL = 1e-9


@dataclass(frozen=True)
class Pieper:
    """Constants of the closed form (world frame at q = 0; lengths in m)."""

    S: np.ndarray  # (3,) shoulder
    u1: np.ndarray  # (3,) axis 1
    u2: np.ndarray  # (3,) axis 2 at q = 0
    c: np.ndarray  # (3,) wrist centre in the operational frame
    A: float
    B: float
    C: float
    h: float


def _closest_point(points: np.ndarray, axes: np.ndarray) -> tuple[np.ndarray, float]:
    """The point nearest to the lines (point, unit axis) in the least-squares sense, and its
    largest distance to them [m]."""
    M = np.zeros((3, 3))
    v = np.zeros(3)
    for o, a in zip(points, axes):
        P = np.eye(3) - np.outer(a, a)
        M += P
        v += P @ o
    x = np.linalg.lstsq(M, v, rcond=None)[0]
    dist = max(float(np.linalg.norm((np.eye(3) - np.outer(a, a)) @ (x - o))) for o, a in zip(points, axes))
    return x, dist


def frames(kin: Kinematics, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(p (N, 3), R (N, 3, 3), axes (N, 6, 3), origins (N, 6, 3)) at q (N, 6)."""
    qT = np.ascontiguousarray(q.T)
    p, R, J = pose_jacobian(kin, qT)
    _, o, _ = rigid.forward_kinematics(kin.tree, qT)
    return p.T, np.moveaxis(R, -1, 0), np.moveaxis(J[3:], -1, 0).swapaxes(1, 2), np.moveaxis(o, -1, 0).swapaxes(1, 2)


def pieper_of(kin: Kinematics, checks: int = 32) -> Pieper | None:
    """The closed form's constants, or None when the arm does not have the geometry (module
    docstring) or when the closed form fails to reproduce the poses of ``checks`` random
    configurations within the limits (to 1e-8 m and rad)."""
    pp = _constants(kin)
    if pp is None:
        return None
    q = kin.lower + (kin.upper - kin.lower) * np.random.default_rng(12345).random((checks, 6))
    p, R, _, _ = frames(kin, q)
    cand = candidates(kin, pp, p, R).reshape(-1, 6)
    _, pe, re, _ = pose_error(
        kin, np.ascontiguousarray(cand.T), np.repeat(p, 8, axis=0).T, np.moveaxis(np.repeat(R, 8, axis=0), 0, -1)
    )
    best = np.min((pe + re).reshape(checks, 8), axis=1)
    return pp if np.all(best < 1e-8) else None


def _constants(kin: Kinematics) -> Pieper | None:
    """:func:`pieper_of`'s constants from the geometry at q = 0."""
    tree = kin.tree
    if (
        tree.n != 6
        or any(tree.prismatic)
        or list(kin.rows) != list(range(6))
        or list(tree.parent) != [-1, 0, 1, 2, 3, 4]
    ):
        return None
    p, R, ax, o = frames(kin, np.zeros((1, 6)))
    p, R, ax, o = p[0], R[0], ax[0], o[0]
    S, d12 = _closest_point(o[:2], ax[:2])
    W, d456 = _closest_point(o[3:], ax[3:])
    if d12 > GEOMETRY_TOL or d456 > GEOMETRY_TOL or np.linalg.norm(np.cross(ax[1], ax[2])) > GEOMETRY_TOL:
        return None
    c = R.T @ (W - p)
    z = np.zeros((3, 6))
    z[1, 2], z[2, 2] = np.pi / 2, np.pi
    pw, Rw, _, _ = frames(kin, z)
    f = np.sum((pw + np.einsum("nij,j->ni", Rw, c) - S) ** 2, axis=1)
    A, B, C = (f[0] + f[2]) / 2, (f[0] - f[2]) / 2, f[1] - (f[0] + f[2]) / 2
    return Pieper(S, ax[0], ax[1], c, float(A), float(B), float(C), float((W - S) @ ax[1]))


def _sub1(w: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Paden–Kahan subproblem 1, batched (…, 3): θ about unit w with Rot(w, θ) x = y."""
    xp = x - w * np.sum(w * x, axis=-1, keepdims=True)
    yp = y - w * np.sum(w * y, axis=-1, keepdims=True)
    return np.arctan2(np.sum(w * np.cross(xp, yp), axis=-1), np.sum(xp * yp, axis=-1))


def _sub2(w1: np.ndarray, w2: np.ndarray, p: np.ndarray, q: np.ndarray, sign: float) -> tuple[np.ndarray, np.ndarray]:
    """Paden–Kahan subproblem 2, batched: (θ1, θ2) with Rot(w1, θ1) Rot(w2, θ2) p = q, the root of
    ``sign`` (±1); the discriminant is clipped at 0 (the nearest solution where none exists)."""
    c = np.sum(w1 * w2, axis=-1)
    den = np.where(np.abs(c * c - 1) < 1e-12, -1e-12, c * c - 1)
    a = (c * np.sum(w2 * p, axis=-1) - np.sum(w1 * q, axis=-1)) / den
    b = (c * np.sum(w1 * q, axis=-1) - np.sum(w2 * p, axis=-1)) / den
    n = np.cross(w1, w2)
    g2 = (np.sum(p * p, axis=-1) - a * a - b * b - 2 * a * b * c) / np.maximum(np.sum(n * n, axis=-1), 1e-300)
    g = sign * np.sqrt(np.maximum(g2, 0.0))
    z = a[..., None] * w1 + b[..., None] * w2 + g[..., None] * n
    return _sub1(w1, z, q), _sub1(w2, p, z)


def shoulder_roots(x: np.ndarray, u1: np.ndarray, u2: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """The two q1 = base ± acos with x·Rot(u1, q1) u2 = h, batched: x (…, 3) [m], u1, u2 (3,) unit
    axes at q = 0, h [m]; the arccos argument is clipped to [−1, 1] (the nearest solution where
    none exists)."""
    ux, u12 = x @ u1, u1 @ u2
    a, b, c = x @ u2 - ux * u12, x @ np.cross(u1, u2), ux * u12
    r1 = (h - c) / np.maximum(np.hypot(a, b), 1e-300)
    return np.arctan2(b, a), np.arccos(np.clip(r1, -1, 1))


def candidates(kin: Kinematics, pp: Pieper, p_t: np.ndarray, R_t: np.ndarray) -> np.ndarray:
    """The 8 closed-form candidates (P, 8, 6) [rad] for targets p_t (P, 3), R_t (P, 3, 3)."""
    P = len(p_t)
    W = p_t + np.einsum("nij,j->ni", R_t, pp.c)
    x = W - pp.S
    r3 = (np.sum(x * x, axis=1) - pp.A) / np.hypot(pp.B, pp.C)
    base3 = np.arctan2(pp.C, pp.B)
    acos3 = np.arccos(np.clip(r3, -1, 1))
    base1, acos1 = shoulder_roots(x, pp.u1, pp.u2, pp.h)
    q = np.zeros((P, 2, 2, 2, 6))
    for i, s3 in enumerate((1.0, -1.0)):
        for j, s1 in enumerate((1.0, -1.0)):
            q[:, i, j, :, 2] = (base3 + s3 * acos3)[:, None]
            q[:, i, j, :, 0] = (base1 + s1 * acos1)[:, None]
    flat = q.reshape(-1, 6)
    pa, Ra, ax, _ = frames(kin, flat)
    Wa = pa + np.einsum("nij,j->ni", Ra, pp.c)
    Wt = np.repeat(W, 8, axis=0)
    flat[:, 1] = _sub1(ax[:, 1], Wa - pp.S, Wt - pp.S)
    _, R0, ax, _ = frames(kin, flat)
    z6 = np.einsum("nji,nj->ni", R0, ax[:, 5])  # axis 6 in the operational frame
    Rt = np.repeat(R_t, 8, axis=0)
    sign = np.tile(np.array([1.0, -1.0]), len(flat) // 2)  # the last axis of q: the wrist root
    goal = np.einsum("nij,nj->ni", Rt, z6)
    u4, u5 = _sub2(ax[:, 3], ax[:, 4], ax[:, 5], goal, 1.0)
    t4, t5 = _sub2(ax[:, 3], ax[:, 4], ax[:, 5], goal, -1.0)
    flat[:, 3] = np.where(sign > 0, u4, t4)
    flat[:, 4] = np.where(sign > 0, u5, t5)
    _, Rb, ax, _ = frames(kin, flat)
    e = np.cross(z6, np.eye(3)[np.argmin(np.abs(z6), axis=1)])
    e /= np.linalg.norm(e, axis=1, keepdims=True)
    flat[:, 5] = _sub1(ax[:, 5], np.einsum("nij,nj->ni", Rb, e), np.einsum("nij,nj->ni", Rt, e))
    return flat.reshape(P, 8, 6)
