"""``<mimic>`` joints on the chain, modelled by reduced coordinates.

A URDF follower f with ``<mimic joint="L" multiplier="a" offset="b"/>`` moves as
q_f = a · q_L + b. With the followers free, the n_f joints of the full model are driven by the
n_r independent (leader and unconstrained) coordinates q_r:

    q = S q_r + c,   q̇ = S q̇_r,   q̈ = S q̈_r        (S (n_f, n_r) constant, c (n_f,) [rad or m])

S has a 1 in (i, column of i) for every independent joint i, a in (f, column of L) for every
follower f, and c_f = b. The kinetic energy ½ q̇ᵀ M q̇ = ½ q̇_rᵀ (Sᵀ M S) q̇_r and the virtual work
τᵀ δq = (Sᵀ τ)ᵀ δq_r give the reduced equations of motion (one actuator per independent joint)::

    M_r = Sᵀ M(S q_r + c) S,   g_r = Sᵀ g(S q_r + c),   J_r = J(S q_r + c) S,
    b_r(q_r, q̇_r) = Sᵀ b(S q_r + c, S q̇_r),
    Γ_r[k, i, j] = Σ_abc S[a, k] Γ[a, b, c] S[b, i] S[c, j],
    ∂J_r[:, j]/∂q_r,i = Σ_bc ∂J[:, b]/∂q_c S[b, j] S[c, i].

The robot's Pinocchio model (:attr:`pipeline.model.robot.Robot.model`) is the mimic model
(``pin.transformJointIntoMimic``: nq = nv = n_r; its forward kinematics, frame Jacobians, mass
matrix and gravity are the reduced ones). Pinocchio 4.1's Coriolis matrix and Jacobian time
variation are not (checked against the full model), so :mod:`pipeline.dce.dynamics` evaluates
the full model (:func:`full_model`) at S q_r + c and contracts with S (:func:`reduce_terms`):
both engines then apply, the numpy engine included.

A follower's own drive is not modelled: its effort and velocity limits and any rotor are left
out (one actuator per independent joint); its position limits narrow its leader's range
(:func:`couple`). Refused in one line naming the joint: a follower of a follower, a mimic on
another joint type than revolute, continuous or prismatic, a multiplier 0 (lock the joint
instead), a limited follower of a continuous leader, and limits that leave the leader no range.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from pipeline.errors import RobotSpecError
from pipeline.model.urdf_load import UrdfInfo, UrdfJoint


@dataclass(frozen=True)
class Follower:
    """A free follower: q_name = multiplier · q_leader + offset [rad or m]."""

    name: str
    leader: str
    multiplier: float
    offset: float

    def note(self) -> str:
        """The line ``init`` and the manifest show for it."""
        return (
            f"joint {self.name} follows {self.leader}: q = {self.multiplier:g}*q_{self.leader} + {self.offset:g}, "
            "reduced (one actuator on the leader; the follower's own drive and rotor are not modelled)"
        )


@dataclass(frozen=True, eq=False)
class Mimic:
    """The reduction of a model with free followers (module docstring).

    Attributes:
        full: the model with every follower an independent joint (its inertias are a template:
            :func:`full_model` takes them from the mimic model).
        followers: the free followers.
        S: (n_f, n_r) q = S q_r + c (dimensionless, or m/rad for a prismatic follower of a
            revolute leader).
        c: (n_f,) [rad or m].
    """

    full: pin.Model
    followers: tuple[Follower, ...]
    S: np.ndarray
    c: np.ndarray

    def expand(self, q: np.ndarray) -> np.ndarray:
        """q (N, n_f) = q_r S ᵀ + c of q_r (N, n_r) [rad or m]."""
        return np.asarray(q, dtype=float) @ self.S.T + self.c

    @property
    def notes(self) -> tuple[str, ...]:
        return tuple(f.note() for f in self.followers)


def _refuse_zero(j: UrdfJoint, info: UrdfInfo) -> None:
    """One line for a follower ``j`` with multiplier 0 (it does not move: lock it). The other
    couplings are refused before: a follower of a follower by
    :func:`pipeline.model.urdf_load.parse_urdf`, a multi-DoF follower on the chain by the one-DoF
    rule of :func:`pipeline.model.robot.urdf_model` (both name the joint)."""
    assert j.mimic is not None
    if j.mimic[1] == 0:
        raise RobotSpecError(
            "a <mimic> multiplier 0: the joint does not move; lock it instead", info.source, f"joint {j.name}"
        )


def _leader_range(j: UrdfJoint, leader: UrdfJoint, lo: float, hi: float, src: str) -> tuple[float, float]:
    """The leader's range [lo, hi] narrowed to where the follower ``j`` stays within its limits."""
    assert j.mimic is not None
    _, a, b = j.mimic
    limited = j.kind != "continuous" and j.lower is not None and j.upper is not None
    if leader.kind == "continuous" and (limited or a != round(a)):
        raise RobotSpecError(
            f"follows the continuous joint {leader.name} with {'limits' if limited else f'a multiplier {a:g}'}: its "
            "angle would change when the leader's is wrapped by 2*pi; give the leader limits",
            src,
            f"joint {j.name}",
        )
    if not limited:
        return lo, hi
    assert j.lower is not None and j.upper is not None
    ends = sorted(((j.lower - b) / a, (j.upper - b) / a))
    new = max(lo, ends[0]), min(hi, ends[1])
    if new[0] > new[1]:
        raise RobotSpecError(
            f"its limits [{j.lower:g}, {j.upper:g}] leave its leader {leader.name} no range within [{lo:g}, {hi:g}]",
            src,
            f"joint {j.name}",
        )
    return new


def couple(model: pin.Model, info: UrdfInfo) -> tuple[pin.Model, Mimic | None]:
    """The mimic model of ``model`` (locked joints already removed) and its :class:`Mimic`, or
    ``model`` and None when no follower is free. Every free follower must have a free leader
    (:func:`pipeline.model.robot.check_mimic` refuses the rest); the leaders' position limits are
    narrowed to the followers' (:func:`_leader_range`)."""
    free = set(list(model.names)[1:])
    followers = [j for j in info.joints.values() if j.mimic is not None and j.name in free]
    if not followers:
        return model, None
    out = model
    lo, hi = np.array(model.lowerPositionLimit), np.array(model.upperPositionLimit)
    for j in followers:
        assert j.mimic is not None
        leader, a, b = j.mimic
        _refuse_zero(j, info)
        i = model.joints[model.getJointId(leader)].idx_q
        lo[i], hi[i] = _leader_range(j, info.joints[leader], float(lo[i]), float(hi[i]), info.source)
        out = pin.transformJointIntoMimic(out, out.getJointId(leader), out.getJointId(j.name), a, b)
    out.lowerPositionLimit, out.upperPositionLimit = _reduced(lo, model, out), _reduced(hi, model, out)
    recs = tuple(Follower(j.name, *j.mimic) for j in followers if j.mimic is not None)
    return out, Mimic(model, recs, *_selection(model, out, recs))


def _reduced(x: np.ndarray, full: pin.Model, reduced: pin.Model) -> np.ndarray:
    """The entries of the full model's (nq,) vector ``x`` that belong to the reduced model's
    independent joints, in its order."""
    out = np.empty(reduced.nq)
    for jid in dof_joint_ids(reduced):
        out[reduced.joints[jid].idx_q] = x[full.joints[full.getJointId(reduced.names[jid])].idx_q]
    return out


def _selection(full: pin.Model, reduced: pin.Model, followers: tuple[Follower, ...]) -> tuple[np.ndarray, np.ndarray]:
    """S (n_f, n_r) and c (n_f,) of the module docstring."""
    S, c = np.zeros((full.nv, reduced.nv)), np.zeros(full.nv)
    for jid in dof_joint_ids(reduced):
        S[full.joints[full.getJointId(reduced.names[jid])].idx_v, reduced.joints[jid].idx_v] = 1.0
    for f in followers:
        row = full.joints[full.getJointId(f.name)].idx_v
        S[row, reduced.joints[reduced.getJointId(f.leader)].idx_v] = f.multiplier
        c[row] = f.offset
    return S, c


def dof_joint_ids(model: pin.Model) -> list[int]:
    """Ids of the joints that carry degrees of freedom (the mimic joints have none), in the order
    of their velocity index."""
    ids = [j for j in range(1, model.njoints) if model.joints[j].nv > 0]
    return sorted(ids, key=lambda j: model.joints[j].idx_v)


def dof_joint_names(model: pin.Model) -> list[str]:
    """Names of the joints that carry degrees of freedom (:func:`dof_joint_ids`): q1..qn's joints."""
    return [model.names[j] for j in dof_joint_ids(model)]


def full_model(mimic: Mimic, model: pin.Model) -> pin.Model:
    """The full model of ``mimic`` with the inertias and gravity of ``model`` (the mimic model,
    perhaps with payload or motor masses added: they change inertias only; the joint ids of the
    two models are the same)."""
    full = mimic.full.copy()
    for j in range(model.njoints):
        full.inertias[j] = model.inertias[j]
    full.gravity = model.gravity
    return full


def reduce_terms(
    S: np.ndarray, M: np.ndarray, g: np.ndarray, J: np.ndarray, gam: np.ndarray | None, dj: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
    """The reduced M_r (N, n_r, n_r), g_r (N, n_r), J_r (N, m, n_r), Γ_r (N, n_r, n_r, n_r) and
    D_r (N, m, n_r, n_r) of the full model's M, g, J, Γ and D (module docstring; units unchanged)."""
    M_r = np.einsum("ak,Nab,bi->Nki", S, M, S, optimize=True)
    g_r = g @ S
    J_r = J @ S
    gam_r = None if gam is None else np.einsum("ak,Nabc,bi,cj->Nkij", S, gam, S, S, optimize=True)
    dj_r = None if dj is None else np.einsum("Nxbc,bj,ci->Nxji", dj, S, S, optimize=True)
    return M_r, g_r, J_r, gam_r, dj_r


def no_ik(mimic: Mimic | None) -> str | None:
    """Why the IK (task-space grids, ``place``) refuses an arm with mimic followers, or None: its
    solvers work on independent joints with a numpy tree of its own, which has no coupling."""
    if mimic is None:
        return None
    f = mimic.followers[0]
    return (
        f"the IK of task-space maps does not model <mimic> joints (joint {f.name} follows {f.leader}): map the "
        "joint space instead (a [grid] of joint ranges)"
    )
