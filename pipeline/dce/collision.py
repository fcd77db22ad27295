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

import numpy as np
import pinocchio as pin

from pipeline.model.collision_geometry import WORLD, CollisionModel, Shape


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


_COAL: dict[str, list] = {}  # per process: CollisionModel.key -> its coal geometries


def coal_shapes(cm: CollisionModel) -> list:
    """The coal geometry of each shape of ``cm``, built once per process."""
    key = cm.key
    if key not in _COAL:
        if len(_COAL) >= 4:
            _COAL.clear()
        _COAL[key] = [_coal_shape(s) for s in cm.shapes]
    return _COAL[key]


def joint_poses(model: pin.Model, q: np.ndarray) -> np.ndarray:
    """(N, njoints, 4, 4) world poses ⁰M_j of the joint frames of ``model`` at q (N, nq) [rad or m]
    (one Pinocchio forward-kinematics call per configuration)."""
    data = model.createData()
    out = np.empty((len(q), model.njoints, 4, 4))
    for n, qn in enumerate(q):
        pin.forwardKinematics(model, data, qn)
        for j in range(model.njoints):
            out[n, j] = data.oMi[j].homogeneous
    return out


def shape_poses(cm: CollisionModel, model: pin.Model, q: np.ndarray) -> np.ndarray:
    """(N, S, 4, 4) world poses W_s of every shape (module docstring)."""
    M = joint_poses(model, q)
    joints = np.array([max(s.joint, 0) for s in cm.shapes])
    P = np.stack([s.placement for s in cm.shapes])
    W = cm.base @ M[:, joints] @ P
    world = np.array([s.joint == WORLD for s in cm.shapes])
    W[:, world] = P[world]
    return W


def lower_bounds(cm: CollisionModel, W: np.ndarray) -> np.ndarray:
    """(N, P) lower bounds L of the pairs' signed distances [m] (module docstring)."""
    if not len(cm.pairs):
        return np.zeros((len(W), 0))
    center = np.stack([s.center for s in cm.shapes])
    radius = np.array([s.radius for s in cm.shapes])
    c = np.einsum("nsij,sj->nsi", W[:, :, :3, :3], center) + W[:, :, :3, 3]
    a, b = cm.pairs[:, 0], cm.pairs[:, 1]
    half = np.array([s.kind == "halfspace" for s in cm.shapes])
    L = np.linalg.norm(c[:, a] - c[:, b], axis=-1) - np.where(half[a] | half[b], 0.0, radius[a] + radius[b])
    for col in np.flatnonzero(half[a] | half[b]):
        h, o = (a[col], b[col]) if half[a[col]] else (b[col], a[col])
        normal, origin = W[:, h, :3, 2], W[:, h, :3, 3]
        L[:, col] = np.einsum("ni,ni->n", normal, c[:, o] - origin) - radius[o]
    return L


def _narrow(cm: CollisionModel, geoms: list, W: np.ndarray, L: np.ndarray) -> tuple[bool, bool, float, int]:
    """(collision_free, colliding, min_distance, closest pair) of one configuration: W (S, 4, 4), L (P,)."""
    import coal

    req, res = coal.DistanceRequest(), coal.DistanceResult()
    tfs: dict[int, object] = {}
    exact, mesh = cm.exact, np.array([s.kind == "mesh" for s in cm.shapes])

    def tf(s: int) -> object:
        if s not in tfs:
            tfs[s] = coal.Transform3s(W[s, :3, :3], W[s, :3, 3])
        return tfs[s]

    best, best_p, free, colliding = np.inf, -1, True, False
    for p in np.argsort(L, kind="stable"):
        if L[p] > max(best, cm.margin):
            break
        a, b = cm.pairs[p]
        res.clear()
        d = coal.distance(geoms[a], tf(a), geoms[b], tf(b), req, res)
        if mesh[a] or mesh[b]:
            d = max(d, 0.0)  # coal: 0 for overlapping meshes (unsigned)
        if d < best:
            best, best_p = d, int(p)
        if d <= cm.margin:
            free = False
            colliding = colliding or bool(exact[p])
    return free, colliding, float(best), best_p


def check_collisions(cm: CollisionModel, model: pin.Model, q: np.ndarray) -> Collisions:
    """The :class:`Collisions` of configurations q (N, nq) of the robot ``model`` (the one whose
    joints the shapes of ``cm`` are placed on)."""
    q = np.atleast_2d(np.asarray(q, dtype=float))
    W = shape_poses(cm, model, q)
    L = lower_bounds(cm, W)
    geoms = coal_shapes(cm)
    out = [_narrow(cm, geoms, W[n], L[n]) for n in range(len(q))]
    free, coll, dist, pair = (np.array(x) for x in zip(*out)) if out else (np.zeros(0),) * 4
    return Collisions(
        collision_free=free.astype(bool),
        colliding=coll.astype(bool),
        min_distance=dist.astype(float),
        closest_pair=pair.astype(np.int64),
        names=tuple(cm.pair_names(p) for p in range(len(cm.pairs))),
    )
