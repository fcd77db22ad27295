"""Collision geometry as plain data: the arm's ``<collision>`` shapes, the scene's objects and the
pairs to check, resolved once on the client and sent with the job (workers open no file).

- **Shapes.** The URDF's collision elements are loaded by Pinocchio (``pin.buildGeomFromUrdfString``,
  meshes read by coal). Each becomes a :class:`Shape`: a primitive (``box`` full extents,
  ``sphere`` radius, ``cylinder``/``capsule`` radius and length along z, ``halfspace``: the side
  z <= 0 of its frame), a ``convex`` hull (its vertices; ``[scene] meshes = "convex"``) or an exact
  ``mesh`` (vertices and triangles; ``"exact"``), placed in the frame of the joint that carries its
  link (joint 0: the robot's root; -1: the world, for scene objects). Lengths in m.
- **Pairs** (:func:`pairs_to_check`): every pair of shapes that can move relative to each other,
  minus the pairs of adjacent bodies (one moving joint apart: links fused by fixed or locked joints
  are one body) and the SRDF's ``<disable_collisions>`` with ``reason="Adjacent"`` (every entry with
  ``[scene] srdf_all_reasons = true``), and the URDF's own ``<disable_collisions reason="MJCF
  exclude">`` (an MJCF's ``<contact><exclude>``, written by ``init --mjcf``). Shapes of the root
  body are not paired with the scene (they do not move relative to it).
- **Bounding spheres** (:attr:`Shape.spheres`): the shape's box (its own, or the axis-aligned box of
  its vertices, in the shape frame) cut into k <= 4 slabs along its longest side, each slab's
  circumscribed sphere: their union covers the shape (k = 1 for a sphere: itself; none for a
  half-space). For the broad phase of :mod:`pipeline.dce.collision`.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import os
import warnings
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from pipeline.errors import ConfigError, RobotSpecError
from pipeline.model.scene import Scene, SceneObject

if TYPE_CHECKING:
    from pipeline.model.robot import Robot

WORLD = -1


def package_dirs() -> list[Path]:
    """Folders holding ROS packages: ``$ROS_PACKAGE_PATH`` entries, then example-robot-data's share folder."""
    dirs = [Path(p) for p in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if p]
    try:
        dirs.append(Path(str(importlib.metadata.distribution("example-robot-data").locate_file("cmeel.prefix/share"))))
    except importlib.metadata.PackageNotFoundError:
        pass
    return dirs


@dataclass(frozen=True, eq=False, kw_only=True)
class Shape:
    """One collision shape. ``joint``: the joint (of the robot's model) whose frame carries it, 0 the
    root, -1 the world; ``placement`` (4, 4) in that frame [m]; ``params`` as the module docstring
    says; ``vertices`` (V, 3) [m] and ``triangles`` (T, 3) for hulls and meshes."""

    name: str
    joint: int
    placement: np.ndarray
    kind: str
    params: tuple[float, ...] = ()
    vertices: np.ndarray | None = None
    triangles: np.ndarray | None = None

    @cached_property
    def spheres(self) -> np.ndarray:
        """(K, 4) spheres [x, y, z, r] in the shape frame [m] whose union covers the shape (module
        docstring); (0, 4) for a half-space."""
        if self.kind == "halfspace":
            return np.zeros((0, 4))
        if self.kind == "sphere":
            return np.array([[0.0, 0.0, 0.0, self.params[0]]])
        if self.kind in ("cylinder", "capsule"):
            r, length = self.params
            h = 0.5 * length + (r if self.kind == "capsule" else 0.0)
            lo, hi = np.array([-r, -r, -h]), np.array([r, r, h])
        elif self.kind == "box":
            hi = 0.5 * np.asarray(self.params, dtype=float)
            lo = -hi
        else:
            assert self.vertices is not None
            lo, hi = self.vertices.min(axis=0), self.vertices.max(axis=0)
        return _slab_spheres(lo, hi)

    @property
    def is_mesh(self) -> bool:
        """A hull or mesh from a mesh file (not a primitive)."""
        return self.kind in ("convex", "mesh")


@dataclass(frozen=True, eq=False, kw_only=True)
class CollisionModel:
    """Everything the collision check needs, picklable: shapes, pairs (P, 2) of shape indices,
    the margin [m], the mesh mode, the robot's base pose (4, 4) in the world and the notes."""

    shapes: tuple[Shape, ...]
    pairs: np.ndarray
    margin: float
    meshes: str
    base: np.ndarray
    notes: tuple[str, ...] = ()

    @cached_property
    def key(self) -> str:
        """sha256 of the whole geometry (shapes, pairs, margin, mode, base): in the fingerprint."""
        h = hashlib.sha256()
        h.update(repr((self.margin, self.meshes)).encode())
        for arr in (self.pairs, self.base):
            h.update(np.ascontiguousarray(arr).tobytes())
        for s in self.shapes:
            h.update(repr((s.name, s.joint, s.kind, s.params)).encode())
            for a in (s.placement, s.vertices, s.triangles):
                if a is not None:
                    h.update(np.ascontiguousarray(a).tobytes())
        return h.hexdigest()

    def pair_names(self, p: int) -> str:
        """``"a|b"``: the shapes of pair p (link names, or scene object names)."""
        a, b = self.pairs[p]
        return f"{self.shapes[a].name}|{self.shapes[b].name}"

    @property
    def exact(self) -> np.ndarray:
        """(P,) bool: the pair's shapes are exact (primitives, or meshes in "exact" mode), so
        that a contact proves a collision."""
        hull = np.array([s.kind == "convex" for s in self.shapes], dtype=bool)
        return ~(hull[self.pairs[:, 0]] | hull[self.pairs[:, 1]]) if len(self.pairs) else np.zeros(0, bool)


#: at most this many bounding spheres per shape
MAX_SPHERES = 4


def _slab_spheres(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(k, 4) the circumscribed spheres of the box [lo, hi] [m] cut into k equal slabs along its
    longest side, k = ⌈longest / second longest⌉ clipped to 1 … :data:`MAX_SPHERES`."""
    e = hi - lo
    a = int(np.argmax(e))
    second = np.sort(e)[-2]
    k = int(np.clip(np.ceil(e[a] / second) if second > 0 else MAX_SPHERES, 1, MAX_SPHERES))
    out = np.empty((k, 4))
    out[:, :3] = 0.5 * (lo + hi)
    out[:, a] = lo[a] + (np.arange(k) + 0.5) * e[a] / k
    side = e.copy()
    side[a] = e[a] / k
    out[:, 3] = 0.5 * np.linalg.norm(side)
    return out


def _mesh_shape(name: str, joint: int, placement: np.ndarray, V: np.ndarray, T: np.ndarray, meshes: str) -> Shape:
    """A mesh's shape: its convex hull's vertices (qhull, through coal) in "convex" mode, else the
    mesh itself (vertices (V, 3) [m], triangles (T, 3))."""
    if meshes == "convex":
        import coal

        pts = coal.StdVec_Vec3s()
        for v in V:
            pts.append(v)
        hull = np.array(coal.Convex.convexHull(pts, False, None).points(), dtype=float)
        return Shape(name=name, joint=joint, placement=placement, kind="convex", vertices=hull)
    return Shape(
        name=name, joint=joint, placement=placement, kind="mesh", vertices=V, triangles=np.asarray(T, dtype=np.int64)
    )


def _from_coal(name: str, joint: int, placement: np.ndarray, geo: object, meshes: str) -> Shape:
    """A :class:`Shape` of a coal geometry loaded by Pinocchio (meshes scaled already)."""
    kind = type(geo).__name__
    g: Any = geo  # a coal geometry (untyped bindings)
    if kind == "Box":
        params: tuple[float, ...] = tuple(float(x) for x in 2.0 * np.asarray(g.halfSide, dtype=float))
        return Shape(name=name, joint=joint, placement=placement, kind="box", params=params)
    if kind == "Sphere":
        params = (float(g.radius),)
        return Shape(name=name, joint=joint, placement=placement, kind="sphere", params=params)
    if kind in ("Cylinder", "Capsule"):
        params = (float(g.radius), 2.0 * float(g.halfLength))
        k = kind.lower()
        return Shape(name=name, joint=joint, placement=placement, kind=k, params=params)
    if kind.startswith("BVHModel") or kind.startswith("Convex"):
        V = np.array(g.vertices() if kind.startswith("BVH") else g.points(), dtype=float)
        T = np.zeros((0, 3), dtype=np.int64)
        if kind.startswith("BVH"):
            T = np.array([[g.tri_indices(i)[k] for k in range(3)] for i in range(g.num_tris)], dtype=np.int64)
        return _mesh_shape(name, joint, placement, V, T, meshes)
    raise RobotSpecError(
        f"collision geometry of type {kind} is not supported (box, sphere, cylinder, capsule, mesh)",
        None,
        f"collision {name}",
    )


def robot_shapes(model: pin.Model, xml: str, urdf: str, packages: list[Path], meshes: str) -> tuple[Shape, ...]:
    """The URDF's collision shapes, each on the joint of ``model`` (the robot's, locked joints
    removed) that carries its link; a mesh that cannot be read is one error naming it."""
    full = pin.buildModelFromXML(xml)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            geom = pin.buildGeomFromUrdfString(full, xml, pin.COLLISION, [str(p) for p in packages])
    except (ValueError, RuntimeError, OSError) as exc:
        raise RobotSpecError(
            f"cannot load the collision geometry ({' '.join(str(exc).split())[:200]}); set "
            "ROS_PACKAGE_PATH to the folder holding its package",
            urdf,
            "link/collision",
        ) from None
    out = []
    for o in geom.geometryObjects:
        f = full.frames[o.parentFrame]
        local = f.placement.inverse() * o.placement  # shape in its link's frame
        fid = model.getFrameId(f.name, pin.FrameType.BODY)
        if fid >= len(model.frames):
            continue
        fr = model.frames[fid]
        placement = (fr.placement * local).homogeneous
        out.append(_from_coal(f.name, int(fr.parentJoint), placement, o.geometry, meshes))
    return tuple(out)


def _mesh_object(o: SceneObject, meshes: str) -> Shape:
    import coal

    try:
        bvh = coal.MeshLoader().load(str(o.file), np.array(o.scale))
    except (ValueError, RuntimeError, OSError) as exc:
        raise ConfigError(f"cannot read the mesh {o.file!r} ({exc})", None, f"scene.objects.{o.name}.file") from None
    return _from_coal(o.name, WORLD, o.pose.matrix, bvh, meshes)  # a BVHModelOBBRSS, as Pinocchio loads meshes


def scene_shapes(scene: Scene) -> tuple[Shape, ...]:
    """The scene's objects (and the floor: the half-space z <= 0 of the world frame) as shapes."""
    out = []
    if scene.floor:
        out.append(Shape(name="floor", joint=WORLD, placement=np.eye(4), kind="halfspace"))
    for o in scene.objects:
        if o.shape == "mesh":
            out.append(_mesh_object(o, scene.meshes))
        else:
            out.append(Shape(name=o.name, joint=WORLD, placement=o.pose.matrix, kind=o.shape, params=o.size))
    return tuple(out)


def srdf_disabled(path: str | None, all_reasons: bool) -> set[frozenset[str]]:
    """The link pairs an SRDF's ``<disable_collisions>`` drop: those with ``reason="Adjacent"``, or
    every entry when ``all_reasons``."""
    if path is None:
        return set()
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError) as exc:
        raise ConfigError(f"cannot read the SRDF ({exc})", path, "scene.srdf") from None
    out = set()
    for e in root.iterfind("disable_collisions"):
        if all_reasons or e.get("reason") == "Adjacent":
            out.add(frozenset((e.get("link1", ""), e.get("link2", ""))))
    return out


#: The ``reason`` of a ``<disable_collisions>`` that the URDF itself carries, written by ``init
#: --mjcf`` from the MJCF's ``<contact><exclude>`` (:mod:`pipeline.model.mjcf_geoms`).
URDF_EXCLUDE = "MJCF exclude"


def urdf_excluded(xml: str) -> set[frozenset[str]]:
    """The link pairs of the URDF's own ``<disable_collisions reason="MJCF exclude">`` (children
    of ``<robot>``): always applied, being the model author's exclusions, not a sampled guess."""
    try:
        root = ET.fromstring(xml)
    except ET.ParseError:
        return set()
    return {
        frozenset((e.get("link1", ""), e.get("link2", "")))
        for e in root.iterfind("disable_collisions")
        if e.get("reason") == URDF_EXCLUDE
    }


def pairs_to_check(shapes: tuple[Shape, ...], parents: list[int], disabled: set[frozenset[str]]) -> np.ndarray:
    """(P, 2) shape index pairs a < b: bodies that move relative to each other, not adjacent
    (``parents[j]`` the parent joint of joint j), not disabled; robot shapes on a moving joint
    against every scene shape (see the module docstring)."""
    out = []
    for a in range(len(shapes)):
        for b in range(a + 1, len(shapes)):
            ja, jb = shapes[a].joint, shapes[b].joint
            if ja == WORLD and jb == WORLD:
                continue
            if WORLD in (ja, jb):
                if max(ja, jb) > 0:
                    out.append((a, b))
                continue
            if ja == jb or parents[jb] == ja or parents[ja] == jb:
                continue
            if frozenset((shapes[a].name, shapes[b].name)) in disabled:
                continue
            out.append((a, b))
    return np.array(out, dtype=np.int64).reshape(-1, 2)


def collision_model(model: pin.Model, xml: str, urdf: str, scene: Scene, packages: list[Path]) -> CollisionModel | None:
    """The :class:`CollisionModel` of the robot (``model`` and its URDF text) in ``scene``; None
    when the URDF has no collision geometry (collisions are then not checked)."""
    robot = robot_shapes(model, xml, urdf, packages, scene.meshes)
    if not robot:
        return None
    shapes = robot + scene_shapes(scene)
    disabled = srdf_disabled(scene.srdf, scene.srdf_all_reasons) | urdf_excluded(xml)
    pairs = pairs_to_check(shapes, list(model.parents), disabled)
    return CollisionModel(shapes=shapes, pairs=pairs, margin=scene.margin, meshes=scene.meshes, base=scene.base.matrix)


def collision_of(robot: Robot, scene: Scene) -> CollisionModel | None:
    """:func:`collision_model` of a loaded :class:`~pipeline.model.robot.Robot` (its description's
    URDF text: the URDF file's, or the one derived from its MJCF)."""
    desc = robot.description
    return collision_model(robot.model, desc.text, str(desc.file), scene, package_dirs())


def collision_key(cm: CollisionModel | None) -> str:
    """The fingerprint item of the collision geometry: its :attr:`CollisionModel.key`, or "none"."""
    return "none" if cm is None else cm.key


#: the note of a map without collision geometry (the manifest; ``map`` prints it once)
NOT_CHECKED = "collisions not checked: the URDF has no <collision> geometry (collision_free is null)"


def collision_notes(cm: CollisionModel | None) -> tuple[str, ...]:
    """The manifest's note of the collision check: pairs, mesh mode, margin; or :data:`NOT_CHECKED`."""
    if cm is None:
        return (NOT_CHECKED,)
    scene = sum(s.joint == WORLD for s in cm.shapes)
    return (
        f"collisions: {len(cm.pairs)} pairs of {len(cm.shapes)} shapes ({scene} in the scene) checked, meshes as "
        f"{'convex hulls' if cm.meshes == 'convex' else 'exact meshes'} (meshes = {cm.meshes!r}), "
        f"margin {cm.margin:g} m",
    )
