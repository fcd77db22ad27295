"""The ``[scene]``'s objects in a Rerun recording: ``scene/<name>``, static, in the robot's root
frame (the world pose P of each object seen from the base: B⁻¹ · P, lengths in m).

Boxes, spheres (``Ellipsoids3D``), cylinders and capsules are drawn as themselves; the floor (a
half-space) as a 3 m × 3 m plate 1 cm thick just below z = 0 of the world; a mesh object as its
triangles (exact mode) or its hull's vertices (convex mode)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from pipeline.model.collision_geometry import WORLD, CollisionModel, Shape

if TYPE_CHECKING:
    from pipeline.viz.stream import Stream

SCENE = "scene"
#: grey-blue, half transparent: the scene stays readable behind the arm
COLOR = (120, 140, 170, 140)
FLOOR_HALF = (1.5, 1.5, 0.005)  # m


def _quat(R: np.ndarray) -> list[float]:
    """(x, y, z, w) of a rotation matrix (3, 3)."""
    import pinocchio as pin

    return [float(x) for x in pin.Quaternion(np.asarray(R, dtype=float)).coeffs()]


def _archetype(s: Shape, T: np.ndarray) -> Any:
    """The Rerun archetype of shape ``s`` at pose T (4, 4) in the root frame."""
    import rerun as rr

    R, t = T[:3, :3], T[:3, 3]
    q = rr.Quaternion(xyzw=_quat(R))
    if s.kind == "box":
        return rr.Boxes3D(half_sizes=[[p / 2 for p in s.params]], centers=[t], quaternions=[q], colors=[COLOR])
    if s.kind == "sphere":
        return rr.Ellipsoids3D(half_sizes=[[s.params[0]] * 3], centers=[t], colors=[COLOR])
    if s.kind == "cylinder":
        return rr.Cylinders3D(lengths=[s.params[1]], radii=[s.params[0]], centers=[t], quaternions=[q], colors=[COLOR])
    if s.kind == "capsule":  # Rerun's capsule starts at its first sphere's centre and runs along +z
        start = t - R[:, 2] * s.params[1] / 2
        return rr.Capsules3D(lengths=[s.params[1]], radii=[s.params[0]], translations=[start], quaternions=[q],
                             colors=[COLOR])  # fmt: skip
    if s.kind == "halfspace":
        centre = t - R[:, 2] * FLOOR_HALF[2]
        return rr.Boxes3D(half_sizes=[FLOOR_HALF], centers=[centre], quaternions=[q], colors=[COLOR])
    assert s.vertices is not None
    V = s.vertices @ R.T + t
    if s.triangles is None:
        return rr.Points3D(V, colors=[COLOR], radii=0.002)
    return rr.Mesh3D(vertex_positions=V, triangle_indices=s.triangles, vertex_colors=[COLOR] * len(V))


def log_scene(stream: Stream, cm: CollisionModel | None, root: str) -> list[str]:
    """Log every scene object of ``cm`` (static) in the frame ``root`` (the arm's root link);
    returns the entity paths (none without a scene)."""
    import rerun as rr

    if cm is None:
        return []
    base_inv = np.linalg.inv(cm.base)
    paths = []
    for s in cm.shapes:
        if s.joint != WORLD:
            continue
        path = f"{SCENE}/{s.name}"
        stream.log(path, _archetype(s, base_inv @ s.placement), static=True)
        stream.rec.log(path, rr.CoordinateFrame(root), static=True)
        paths.append(path)
    return paths
