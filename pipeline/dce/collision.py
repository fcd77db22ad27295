"""Collision checking of N configurations: a batched broad phase in numpy, coal's narrow phase for
the pairs it cannot decide.

For each configuration the world pose of every shape (:mod:`pipeline.model.collision_geometry`) is
W_s = B · ⁰M_j(q) · P_s (B the robot's base pose, ⁰M_j the pose of joint j carrying shape s, P_s its
placement) or W_s = P_s for a scene object. Each shape lies in a sphere of centre c_s = W_s c̄_s and
radius r_s, so the signed distance of a pair is bounded below by

    L_ab = ‖c_a − c_b‖ − r_a − r_b          (bounded shapes)
    L_ah = n_h · (c_a − o_h) − r_a          (shape a against half-space h: normal n_h, origin o_h)

(separating the spheres separates the shapes, so a penetration depth is at most r_a + r_b − ‖c_a − c_b‖).
L (N, P) is computed for every pair at once. Then per configuration, pairs in increasing L go to
coal's ``distance`` (signed for convex shapes and primitives: negative in penetration; 0 for
overlapping exact meshes, so a mesh pair's distance is clipped at 0) while L_p <= max(d_best, margin):
every pair that can be within the margin is computed, and so is the closest pair (branch and bound:
the others have d >= L > d_best). Hence, with margin μ [m]:

- ``collision_free``: every checked pair has d > μ (hulls contain their meshes: clear hulls prove
  the meshes clear);
- ``colliding``: some pair of exact shapes (primitives, or meshes in "exact" mode) has d <= μ;
- neither: only hulls are within μ (a hull's contact proves nothing about its mesh);
- ``min_distance`` [m]: min over the checked pairs of d; ``closest_pair``: its index (-1: no pair).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from pipeline.dce.rigid import _joint_axis
from pipeline.model.collision_geometry import WORLD, CollisionModel, Shape

if TYPE_CHECKING:
    from pipeline.dce.ik import Solutions


@dataclass(frozen=True, eq=False, kw_only=True)
class Collisions:
    """Collision flags of N configurations (see the module docstring): collision_free, colliding
    (N,) bool; min_distance (N,) [m] (inf without pairs); closest_pair (N,) int, index into
    ``names`` ("a|b"), -1 without pairs."""

    collision_free: np.ndarray
    colliding: np.ndarray
    min_distance: np.ndarray
    closest_pair: np.ndarray
    names: tuple[str, ...]

    def rows(self, b: slice | np.ndarray) -> Collisions:
        """The rows ``b`` (a slice or an index/boolean array)."""
        return Collisions(
            collision_free=self.collision_free[b],
            colliding=self.colliding[b],
            min_distance=self.min_distance[b],
            closest_pair=self.closest_pair[b],
            names=self.names,
        )

    def pair_names(self) -> list[str | None]:
        """(N,) the closest pair's names per row, None without pairs."""
        return [self.names[p] if p >= 0 else None for p in self.closest_pair]


def _coal_shape(s: Shape) -> object:
    import coal

    if s.kind == "box":
        return coal.Box(*s.params)
    if s.kind == "sphere":
        return coal.Sphere(s.params[0])
    if s.kind == "cylinder":
        return coal.Cylinder(s.params[0], s.params[1])
    if s.kind == "capsule":
        return coal.Capsule(s.params[0], s.params[1])
    if s.kind == "halfspace":
        return coal.Halfspace(np.array([0.0, 0.0, 1.0]), 0.0)
    assert s.vertices is not None
    if s.kind == "convex":
        pts = coal.StdVec_Vec3s()
        for v in s.vertices:
            pts.append(v)
        return coal.Convex.convexHull(pts, False, None)
    bvh = coal.BVHModelOBBRSS()
    bvh.beginModel(0, 0)
    bvh.addVertices(np.asarray(s.vertices, dtype=float))
    bvh.addTriangles(np.asarray(s.triangles, dtype=np.int64))
    bvh.endModel()
    return bvh


#: configurations whose broad phase is computed at once (bounds the (N, P, K, K) temporaries)
BLOCK = 512
_COAL: dict[str, list] = {}  # per process: CollisionModel.key -> its coal geometries


def coal_shapes(cm: CollisionModel) -> list:
    """The coal geometry of each shape of ``cm``, built once per process."""
    key = cm.key
    if key not in _COAL:
        if len(_COAL) >= 4:
            _COAL.clear()
        _COAL[key] = [_coal_shape(s) for s in cm.shapes]
    return _COAL[key]


def _pinocchio_joint_poses(model: pin.Model, q: np.ndarray) -> np.ndarray:
    data = model.createData()
    out = np.empty((len(q), model.njoints, 4, 4))
    for n, qn in enumerate(q):
        pin.forwardKinematics(model, data, qn)
        for j in range(model.njoints):
            out[n, j] = data.oMi[j].homogeneous
    return out


def _motion(axis: np.ndarray, prismatic: bool, qj: np.ndarray) -> np.ndarray:
    """(N, 4, 4) joint motion: translation qj·a, or rotation exp(qj [a]×) = I + sin qj K + (1 − cos qj) K²."""
    T = np.zeros((len(qj), 4, 4))
    T[:, 3, 3] = 1.0
    if prismatic:
        T[:, :3, :3] = np.eye(3)
        T[:, :3, 3] = qj[:, None] * axis
        return T
    K = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    T[:, :3, :3] = np.eye(3) + np.sin(qj)[:, None, None] * K + (1.0 - np.cos(qj))[:, None, None] * (K @ K)
    return T


def joint_poses(model: pin.Model, q: np.ndarray) -> np.ndarray:
    """(N, njoints, 4, 4) world poses ⁰M_j of the joint frames of ``model`` at q (N, nq) [rad or m]:
    ⁰M_j = ⁰M_parent(j) · X_j · exp(q_j S_j), batched over N for one-DoF joints with a fixed axis
    (:func:`pipeline.dce.rigid._joint_axis`); else one Pinocchio call per configuration."""
    axes = [_joint_axis(model, j) for j in range(1, model.njoints)]
    if any(a is None for a in axes):
        return _pinocchio_joint_poses(model, q)
    out = np.empty((len(q), model.njoints, 4, 4))
    out[:, 0] = np.eye(4)
    for j in range(1, model.njoints):
        axis, prismatic = axes[j - 1]  # type: ignore[misc]
        base = out[:, model.parents[j]] @ model.jointPlacements[j].homogeneous
        out[:, j] = base @ _motion(np.asarray(axis, dtype=float), prismatic, q[:, model.joints[j].idx_q])
    return out


def shape_poses(cm: CollisionModel, model: pin.Model, q: np.ndarray, base: np.ndarray | None = None) -> np.ndarray:
    """(N, S, 4, 4) world poses W_s of every shape (module docstring), the robot's root at
    ``base`` (4, 4) in the world (None: ``cm.base``)."""
    M = joint_poses(model, q)
    joints = np.array([max(s.joint, 0) for s in cm.shapes])
    P = np.stack([s.placement for s in cm.shapes])
    W = (cm.base if base is None else base) @ M[:, joints] @ P
    world = np.array([s.joint == WORLD for s in cm.shapes])
    W[:, world] = P[world]
    return W


@dataclass(frozen=True, eq=False)
class _SphereTable:
    """The broad phase's constant data: every sphere (centre (Q, 3) in its shape frame, radius (Q,),
    shape (Q,)); for the bounded pairs, the sphere pairs (i, j) (T,) grouped by pair (``start`` of
    each group, (P_b,)) and the columns ``bounded`` (P_b,) of L they fill; the half-space pairs as
    (column, half-space shape, other shape)."""

    center: np.ndarray
    radius: np.ndarray
    shape: np.ndarray
    i: np.ndarray
    j: np.ndarray
    start: np.ndarray
    bounded: np.ndarray
    halfspace: tuple[tuple[int, int, int], ...]


def _sphere_table(cm: CollisionModel) -> _SphereTable:
    first = np.cumsum([0] + [len(s.spheres) for s in cm.shapes])
    half = [s.kind == "halfspace" for s in cm.shapes]
    i: list[int] = []
    j: list[int] = []
    start: list[int] = []
    bounded: list[int] = []
    hs: list[tuple[int, int, int]] = []
    for col, (a, b) in enumerate(cm.pairs.tolist()):
        if half[a] or half[b]:
            hs.append((col, a, b) if half[a] else (col, b, a))
            continue
        start.append(len(i))
        bounded.append(col)
        ka, kb = np.arange(first[a], first[a + 1]), np.arange(first[b], first[b + 1])
        i += np.repeat(ka, len(kb)).tolist()
        j += np.tile(kb, len(ka)).tolist()
    sph = np.concatenate([s.spheres for s in cm.shapes])
    owner = np.repeat(np.arange(len(cm.shapes)), np.diff(first))
    return _SphereTable(
        sph[:, :3],
        sph[:, 3],
        owner,
        np.array(i, int),
        np.array(j, int),
        np.array(start, int),
        np.array(bounded, int),
        tuple(hs),
    )


_TABLES: dict[str, _SphereTable] = {}


def lower_bounds(cm: CollisionModel, W: np.ndarray) -> np.ndarray:
    """(N, P) lower bounds L of the pairs' signed distances [m] (module docstring): the minimum
    over each pair's sphere pairs."""
    N = len(W)
    if not len(cm.pairs):
        return np.zeros((N, 0))
    tab = _TABLES.get(cm.key)
    if tab is None:
        if len(_TABLES) >= 4:  # bounded, as _COAL
            _TABLES.clear()
        tab = _TABLES[cm.key] = _sphere_table(cm)
    Ws = W[:, tab.shape]  # (N, Q, 4, 4)
    C = np.matmul(Ws[:, :, :3, :3], tab.center[None, :, :, None])[..., 0] + Ws[:, :, :3, 3]  # (N, Q, 3)
    L = np.empty((N, len(cm.pairs)))
    if len(tab.bounded):
        gap = np.sqrt(np.square(C[:, tab.i] - C[:, tab.j]).sum(axis=-1)) - (tab.radius[tab.i] + tab.radius[tab.j])
        L[:, tab.bounded] = np.minimum.reduceat(gap, tab.start, axis=1)
    for col, h, o in tab.halfspace:
        mine = tab.shape == o
        normal, origin = W[:, h, :3, 2], W[:, h, :3, 3]
        L[:, col] = (np.einsum("ni,nki->nk", normal, C[:, mine] - origin[:, None]) - tab.radius[mine]).min(axis=-1)
    return L


class _Narrow:
    """The narrow phase of one collision model, reused over configurations: coal geometries and
    one transform per shape, the pairs and their flags as Python lists (per-pair work is Python)."""

    def __init__(self, cm: CollisionModel) -> None:
        import coal

        self.coal = coal
        self.geoms = coal_shapes(cm)
        self.tfs = [coal.Transform3s() for _ in cm.shapes]
        self.pairs = [(int(a), int(b)) for a, b in cm.pairs]
        self.exact = cm.exact.tolist()
        self.mesh = [s.kind == "mesh" for s in cm.shapes]
        self.margin = cm.margin
        self.req, self.res = coal.DistanceRequest(), coal.DistanceResult()

    def run(self, R: np.ndarray, t: np.ndarray, L: list[float], order: list[int]) -> tuple[bool, bool, float, int]:
        """(collision_free, colliding, min_distance, closest pair) of one configuration: shape
        rotations R (S, 3, 3) and origins t (S, 3) [m], bounds L (P,), pairs in increasing L."""
        geoms, tfs, res, margin = self.geoms, self.tfs, self.res, self.margin
        posed: set[int] = set()
        best, best_p, free, colliding = np.inf, -1, True, False
        for p in order:
            if L[p] > best and L[p] > margin:
                break
            a, b = self.pairs[p]
            for s in (a, b):
                if s not in posed:
                    tfs[s].setTransform(R[s], t[s])
                    posed.add(s)
            res.clear()
            d = self.coal.distance(geoms[a], tfs[a], geoms[b], tfs[b], self.req, res)
            if self.mesh[a] or self.mesh[b]:
                d = max(d, 0.0)  # coal: 0 for overlapping meshes (unsigned)
            if d < best:
                best, best_p = d, p
            if d <= margin:
                free = False
                colliding = colliding or self.exact[p]
        return free, colliding, float(best), best_p


def check_collisions(
    cm: CollisionModel, model: pin.Model, q: np.ndarray, *, base: np.ndarray | None = None
) -> Collisions:
    """The :class:`Collisions` of configurations q (N, nq) of the robot ``model`` (the one whose
    joints the shapes of ``cm`` are placed on), its root at ``base`` (4, 4) in the world (None:
    ``cm.base``; ``place`` moves it per candidate and keeps the shapes' cached geometry)."""
    q = np.atleast_2d(np.asarray(q, dtype=float))
    narrow = _Narrow(cm)
    out = []
    for s in range(0, len(q), BLOCK):
        W = shape_poses(cm, model, q[s : s + BLOCK], base)
        L = lower_bounds(cm, W)
        R, t = np.ascontiguousarray(W[:, :, :3, :3]), np.ascontiguousarray(W[:, :, :3, 3])
        order = np.argsort(L, axis=1, kind="stable").tolist()
        Ls = L.tolist()
        out += [narrow.run(R[n], t[n], Ls[n], order[n]) for n in range(len(W))]
    free, coll, dist, pair = (np.array(x) for x in zip(*out)) if out else (np.zeros(0),) * 4
    return Collisions(
        collision_free=free.astype(bool),
        colliding=coll.astype(bool),
        min_distance=dist.astype(float),
        closest_pair=pair.astype(np.int64),
        names=tuple(cm.pair_names(p) for p in range(len(cm.pairs))),
    )


def collision_free_branches(
    cm: CollisionModel | None, model: pin.Model, sol: Solutions, config_id: np.ndarray, n_targets: int
) -> tuple[Solutions, np.ndarray, np.ndarray | None]:
    """A task-space map's IK solutions with only the branches proven ``collision_free`` kept
    ("reached" means reached collision-free): the rows of the other reached branches are dropped,
    and a target left with no row keeps its first one as not reached (branch −1, as a target the IK
    missed). Returns (solutions, config ids (S',), branches dropped per target (n_targets,), None
    without collision geometry: nothing is dropped)."""
    from pipeline.dce.ik import Solutions

    if cm is None:
        return sol, config_id, None
    ok = sol.branch >= 0
    drop = np.zeros(len(ok), dtype=bool)
    if ok.any():
        drop[ok] = ~check_collisions(cm, model, sol.q[ok]).collision_free
    dropped = np.bincount(sol.target[drop], minlength=n_targets)
    kept = np.zeros(n_targets, dtype=bool)
    kept[sol.target[~drop]] = True
    lost = np.flatnonzero(drop & ~kept[sol.target])
    first = lost[np.unique(sol.target[lost], return_index=True)[1]]
    branch, cid = sol.branch.copy(), config_id.copy()
    branch[first], cid[first] = -1, -1
    keep = ~drop
    keep[first] = True
    out = Solutions(sol.target[keep], branch[keep], sol.q[keep], sol.pos_err[keep], sol.rot_err[keep])
    return out, cid[keep], dropped


def pair_distances(cm: CollisionModel, model: pin.Model, q: np.ndarray) -> np.ndarray:
    """(N, P) the distance [m] of every pair at every configuration q (N, nq), no broad phase
    (coal on each pair; exact meshes clipped at 0 as in :func:`check_collisions`): for samples."""
    narrow = _Narrow(cm)
    W = shape_poses(cm, model, np.atleast_2d(np.asarray(q, dtype=float)))
    out = np.empty((len(W), len(cm.pairs)))
    for n in range(len(W)):
        for p, (a, b) in enumerate(narrow.pairs):
            for s in (a, b):
                narrow.tfs[s].setTransform(W[n, s, :3, :3], W[n, s, :3, 3])
            narrow.res.clear()
            d = narrow.coal.distance(
                narrow.geoms[a], narrow.tfs[a], narrow.geoms[b], narrow.tfs[b], narrow.req, narrow.res
            )
            out[n, p] = max(d, 0.0) if narrow.mesh[a] or narrow.mesh[b] else d
    return out


def always_touching(cm: CollisionModel, model: pin.Model, q: np.ndarray) -> list[str]:
    """The pairs ("a|b") within the margin at every configuration of the sample q (N, nq): shapes
    that touch whatever the joints do (a mesh overlapping its neighbour's, a base on the table)."""
    if not len(cm.pairs) or not len(q):
        return []
    d = pair_distances(cm, model, q)
    return list(dict.fromkeys(cm.pair_names(int(p)) for p in np.flatnonzero((d <= cm.margin).all(axis=0))))
