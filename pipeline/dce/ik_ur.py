"""Closed-form IK of 6-joint arms of the Universal Robots' geometry (UR3/UR5/UR10, e-series), batched.

**Geometry required**, read from the kinematic structure at q = 0 (:func:`ur_of`; not from the
robot's name) and then validated on random configurations within the limits (an arm that fails
either check gets the numeric IK of :mod:`pipeline.dce.ik`):

- six revolute joints in a chain and a 6-D pose task;
- axes 2, 3 and 4 parallel (direction u2, which q1 alone turns), axis 1 not parallel to them;
- axes 5 and 6 meet at a point P (then P = p + R c, c constant in the operational frame).

Axes 4, 5, 6 do not meet (an offset wrist), so Pieper's form (:mod:`pipeline.dce.ik_pieper`) does
not apply. Derived here from the product of exponentials T(q) = g1(q1) ⋯ g6(q6) T(0), gi the
rotation about joint i's axis line at q = 0 (world frame), in the spirit of K. Hawkins, "Analytic
inverse kinematics for the Universal Robots UR-5/UR-10 arms" (2013):

1. **q1** (shoulder left/right). Joints 2–4 turn about lines parallel to u2, which keeps the
   u2-component of every point of link 4, P among them: (P* − O1)·Rot(u1, q1) u2 = h, constant
   (P* = p* + R* c) — two roots.
2. **q5** (wrist up/down). Joints 2–4 and 6 leave u2·z6 unchanged (z6 = R a6, axis 6):
   u2·Rot(u5, q5) u6 = u2(q1)·(R* a6), of the form A5 + B5 cos q5 + C5 sin q5 — two roots per q1.
3. **q6**. R(q)ᵀ u2(q1) does not depend on q2…q4 (rotations about u2): q6 turns
   Rot(u5, q5) R(0) R*ᵀ u2(q1) onto u2 about Rot(u5, q5) u6 (Paden–Kahan subproblem 1).
4. **q3** (elbow up/down). With q5, q6 known, link 4's pose follows from the target: joint 4's
   origin O4 is at Y* = p* + R* y, y = T(0)⁻¹ g6⁻¹ g5⁻¹ O4. Brought back by g1⁻¹, its distance to
   O2 (on axis 2) depends on q3 alone: |Y − O2|² = A3 + B3 cos q3 + C3 sin q3 — two roots.
5. **q2** by subproblem 1 about axis 2 (g3(O4) onto Y), and **q4** from the total turn θ about u2
   (Rot(u2, θ) = Rot(u1, −q1) R* M(q5, q6)ᵀ): θ = q2 + s3 q3 + s4 q4, s_i = ±1 the sense of axis i
   along u2.

At most 8 candidates per target (q1 × q5 × q3 roots), all targets at once; each is then checked
by forward kinematics like a numeric solution (reached at 1e-6 m / 1e-6 rad, shifted by 2π into
the joint limits, branches told apart modulo 2π: :mod:`pipeline.dce.ik`). Where the model's
geometry departs from the ideal structure by more than :data:`GEOMETRY_TOL` but less than
:data:`STRUCTURE_TOL` (a URDF's rounding, a calibrated arm), the candidates are approximate and
:mod:`pipeline.dce.ik` polishes them with its damped least squares (``exact`` False).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from pipeline.dce.ik_pieper import _closest_point, _sub1, frames, shoulder_roots
from pipeline.dce.ik_pose import pose_error

if TYPE_CHECKING:  # pipeline.dce.ik imports this module
    from pipeline.dce.ik import Kinematics

#: Departure from the ideal structure below which the closed form is exact [m, rad].
GEOMETRY_TOL = 1e-9
#: Largest departure for which the closed form still seeds the polish [m, rad].
STRUCTURE_TOL = 1e-3
#: Largest candidate error (‖Δp‖ + ∠ΔR, m + rad) that the polish of an approximate form starts from.
POLISH_RESIDUAL = 0.05


@dataclass(frozen=True)
class URArm:
    """Constants of the closed form: joint origins o (6, 3) [m] and unit axes u (6, 3) at q = 0
    (world frame), the operational frame's pose p0 [m], R0 at q = 0, c [m] and a6 (the point P and
    axis 6 in the operational frame), h [m], the q3 and q5 equations' (A, B, C) and the senses s3,
    s4 of axes 3, 4 along u2; ``exact``: the structure holds to :data:`GEOMETRY_TOL`."""

    o: np.ndarray
    u: np.ndarray
    p0: np.ndarray
    R0: np.ndarray
    c: np.ndarray
    a6: np.ndarray
    h: float
    abc3: tuple[float, float, float]
    abc5: tuple[float, float, float]
    s3: float
    s4: float
    exact: bool


def _rot(u: np.ndarray, t: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rot(u, t) v (Rodrigues), batched: u (…, 3) unit, t (…) [rad], v (…, 3), broadcast."""
    c, s = np.cos(t)[..., None], np.sin(t)[..., None]
    return v * c + np.cross(u, v) * s + u * (np.sum(u * v, axis=-1, keepdims=True) * (1 - c))


def _roots(value: np.ndarray, abc: tuple[float, float, float]) -> np.ndarray:
    """θ (…, 2) with A + B cos θ + C sin θ = value (…): atan2(C, B) ± arccos, the argument clipped
    to [−1, 1] (the nearest solution where none exists)."""
    A, B, C = abc
    r = np.clip((value - A) / max(float(np.hypot(B, C)), 1e-300), -1.0, 1.0)
    return np.arctan2(C, B) + np.arccos(r)[..., None] * np.array([1.0, -1.0])


def _structure(kin: Kinematics) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float] | None:
    """(p, R, axes (6, 3), origins (6, 3) at q = 0, the structure's largest departure [m, rad]),
    or None when the arm is not a 6-joint revolute chain with a 6-D task and the UR's axes."""
    tree = kin.tree
    if tree.n != 6 or any(tree.prismatic) or list(kin.rows) != list(range(6)):
        return None
    if list(tree.parent) != [-1, 0, 1, 2, 3, 4]:
        return None
    p, R, ax, o = (a[0] for a in frames(kin, np.zeros((1, 6))))
    par = max(float(np.linalg.norm(np.cross(ax[1], ax[k]))) for k in (2, 3))
    if min(np.linalg.norm(np.cross(ax[0], ax[1])), np.linalg.norm(np.cross(ax[4], ax[5]))) < 0.1:
        return None  # axis 1 along u2, or axes 5 and 6 parallel: no such closed form
    if np.linalg.norm(np.cross(ax[1], ax[4])) < 0.1:
        return None  # axis 5 along u2: q5 does not turn axis 6 about u2
    _, meet = _closest_point(o[4:], ax[4:])
    dev = max(par, meet)
    return (p, R, ax, o, dev) if dev <= STRUCTURE_TOL else None


def _constants(kin: Kinematics) -> URArm | None:
    """:func:`ur_of`'s constants from the geometry at q = 0."""
    st = _structure(kin)
    if st is None:
        return None
    p, R, u, o, dev = st
    P, _ = _closest_point(o[4:], u[4:])
    d, e = o[3] - o[2], o[2] - o[1]
    dpar = u[2] * (u[2] @ d)
    abc3 = (float(d @ d + e @ e + 2 * e @ dpar), float(2 * e @ (d - dpar)), float(2 * e @ np.cross(u[2], d)))
    a5 = float((u[1] @ u[4]) * (u[4] @ u[5]))
    abc5 = (a5, float(u[1] @ u[5] - a5), float(u[1] @ np.cross(u[4], u[5])))
    if np.hypot(abc5[1], abc5[2]) < 0.1 or np.hypot(abc3[1], abc3[2]) < 1e-6:
        return None
    return URArm(
        o, u, p, R, R.T @ (P - p), R.T @ u[5], float(u[1] @ (P - o[0])), abc3, abc5,
        float(np.sign(u[1] @ u[2])), float(np.sign(u[1] @ u[3])), dev <= GEOMETRY_TOL,
    )  # fmt: skip


def ur_of(kin: Kinematics, checks: int = 32) -> URArm | None:
    """The closed form's constants, or None when the arm does not have the geometry (module
    docstring) or when the closed form fails to reproduce the poses of ``checks`` random
    configurations within the limits (to 1e-8 m + rad; an approximate form to
    :data:`POLISH_RESIDUAL`, what its polish starts from)."""
    ur = _constants(kin)
    if ur is None:
        return None
    q = kin.lower + (kin.upper - kin.lower) * np.random.default_rng(12345).random((checks, 6))
    p, R, _, _ = frames(kin, q)
    cand = candidates(ur, p, R).reshape(-1, 6)
    _, pe, re, _ = pose_error(
        kin, np.ascontiguousarray(cand.T), np.repeat(p, 8, axis=0).T, np.moveaxis(np.repeat(R, 8, axis=0), 0, -1)
    )
    best = np.min((pe + re).reshape(checks, 8), axis=1)
    return ur if np.all(best < (1e-8 if ur.exact else POLISH_RESIDUAL)) else None


def candidates(ur: URArm, p_t: np.ndarray, R_t: np.ndarray) -> np.ndarray:
    """The 8 closed-form candidates (P, 8, 6) [rad] for targets p_t (P, 3) [m], R_t (P, 3, 3):
    axis 1 of the 8 = (q1 root, q5 root, q3 root), 2 × 2 × 2 (module docstring)."""
    P = len(p_t)
    o, u = ur.o, ur.u
    q1 = np.stack(shoulder_roots(p_t + R_t @ ur.c - o[0], u[0], u[1], ur.h), axis=-1) @ np.array([[1, 1], [1, -1]])
    u2q = _rot(u[0], q1, u[1])  # (P, 2, 3): axis 2 at q1
    q5 = _roots(np.einsum("pkj,pj->pk", u2q, R_t @ ur.a6), ur.abc5)  # (P, 2, 2)
    u6q = _rot(u[4], q5, u[5])
    h_t = np.einsum("pji,pkj->pki", R_t, u2q)  # R*ᵀ u2(q1), (P, 2, 3)
    q6 = _sub1(u6q, _rot(u[4], q5, (h_t @ ur.R0.T)[:, :, None]), u[1])
    # joint 4's origin in the operational frame, then at the target, then brought back by g1⁻¹
    X = _rot(u[4], -q5, o[3] - o[4]) + o[4]
    y = (_rot(u[5], -q6, X - o[5]) + o[5] - ur.p0) @ ur.R0
    Yt = p_t[:, None, None] + np.einsum("pij,pabj->pabi", R_t, y)
    Y = _rot(u[0], -q1[:, :, None], Yt - o[0]) + o[0]  # (P, 2, 2, 3)
    q3 = _roots(np.sum((Y - o[1]) ** 2, axis=-1), ur.abc3)  # (P, 2, 2, 2)
    V = _rot(u[2], q3, o[3] - o[2]) + o[2]
    q2 = _sub1(u[1], V - o[1], Y[:, :, :, None] - o[1])
    # θ, the total turn about u2: Rot(u2, θ) w = Rot(u1, −q1) R* M(q5, q6)ᵀ w, w ⊥ u2
    w = np.cross(u[1], np.eye(3)[int(np.argmin(np.abs(u[1])))])
    w /= np.linalg.norm(w)
    m = _rot(u[5], -q6, _rot(u[4], -q5, w)) @ ur.R0
    t = _rot(u[0], -q1[:, :, None], np.einsum("pij,pabj->pabi", R_t, m))
    theta = _sub1(u[1], w, t)[:, :, :, None]
    q = np.empty((P, 2, 2, 2, 6))
    q[..., 0] = q1[:, :, None, None]
    q[..., 1] = q2
    q[..., 2] = q3
    q[..., 3] = ur.s4 * (theta - q2 - ur.s3 * q3)
    q[..., 4] = q5[:, :, :, None]
    q[..., 5] = q6[:, :, :, None]
    return q.reshape(P, 8, 6)
