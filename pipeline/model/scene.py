"""The ``[scene]`` table and the robot's base pose: typed, frozen records, validated once.

::

    [robot]
    base_position = [0.0, 0.0, 0.8]   # m, the robot's root frame in the world frame (default 0)
    base_rpy = [0.0, 0.0, 0.0]        # rad, roll-pitch-yaw (URDF convention, R = Rz Ry Rx)

    [scene]
    margin = 0.005                    # m, a clearance below this counts as a collision (default 0)
    floor = true                      # the half-space z <= 0 of the world frame (default false)
    meshes = "convex"                 # "convex" (meshes as their convex hulls, default) or "exact"
    srdf = "ur5.srdf"                 # optional; its <disable_collisions reason="Adjacent"> pairs are dropped
    srdf_all_reasons = false          # true: every <disable_collisions> of that SRDF is dropped

    [[scene.objects]]
    name = "table"
    shape = "box"                     # box (size: full extents, m), sphere (radius), cylinder and
    size = [1.0, 1.0, 0.05]           #   capsule (radius, length along z), halfspace (the side z <= 0
    position = [0.0, 0.0, -0.025]     #   of the object frame), mesh (file, relative to the config)
    rpy = [0.0, 0.0, 0.0]             # rad

Every bad key is one :class:`~pipeline.errors.ConfigError` line naming it. A mesh object's file
must exist here (its vertices travel with the job: workers open no file).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.errors import ConfigError
from pipeline.model.fields import table

MESH_MODES = ("convex", "exact")
SHAPES = ("box", "sphere", "cylinder", "capsule", "halfspace", "mesh")
#: the size keys each shape takes (besides name, shape, position, rpy)
SHAPE_KEYS = {
    "box": ("size",),
    "sphere": ("radius",),
    "cylinder": ("radius", "length"),
    "capsule": ("radius", "length"),
    "halfspace": (),
    "mesh": ("file", "scale"),
}
SCENE_KEYS = frozenset({"margin", "floor", "meshes", "objects", "srdf", "srdf_all_reasons"})


@dataclass(frozen=True, kw_only=True)
class Pose:
    """A rigid placement: position (3,) [m] and roll-pitch-yaw (3,) [rad], R = Rz(y) Ry(p) Rx(r)."""

    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def matrix(self) -> np.ndarray:
        """The 4 × 4 homogeneous transform (lengths in m)."""
        r, p, y = self.rpy
        cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
        T = np.eye(4)
        T[:3, :3] = [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
        T[:3, 3] = self.position
        return T

    @property
    def identity(self) -> bool:
        return not any(self.position) and not any(self.rpy)


@dataclass(frozen=True, kw_only=True)
class SceneObject:
    """One object of the scene, in the world frame. ``size`` (m): box full extents (3,), or
    (radius,) for a sphere, (radius, length) for a cylinder or capsule (axis z of the object
    frame), () for a half-space (the side z <= 0 of its frame); ``file`` and ``scale`` for a mesh."""

    name: str
    shape: str
    size: tuple[float, ...]
    pose: Pose
    file: str | None = None
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)


@dataclass(frozen=True, kw_only=True)
class Scene:
    """The validated ``[scene]`` table (see the module docstring) and the robot's base pose."""

    margin: float = 0.0
    floor: bool = False
    meshes: str = "convex"
    objects: tuple[SceneObject, ...] = ()
    srdf: str | None = None
    srdf_all_reasons: bool = False
    base: Pose = Pose()
    #: False: no ``[scene]`` table (the self pairs are still checked when the model has geometry)
    declared: bool = False


def _vec(v: object, n: int, src: str, key: str, *, positive: bool = False) -> tuple[float, ...]:
    ok = isinstance(v, list) and len(v) == n
    vals = [x for x in v if isinstance(x, (int, float)) and not isinstance(x, bool)] if isinstance(v, list) else []
    if not ok or len(vals) != n or not all(math.isfinite(x) for x in vals):
        raise ConfigError(f"expected {n} finite numbers, got {v!r}", src, key)
    if positive and min(vals) <= 0:
        raise ConfigError(f"expected {n} numbers > 0, got {v!r}", src, key)
    return tuple(float(x) for x in vals)


def _positive(v: object, src: str, key: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
        raise ConfigError(f"expected a finite number > 0 (m), got {v!r}", src, key)
    return float(v)


def _pose(t: dict, src: str, key: str, pos: str = "position", rot: str = "rpy") -> Pose:
    p = _vec(t[pos], 3, src, f"{key}.{pos}") if pos in t else (0.0, 0.0, 0.0)
    r = _vec(t[rot], 3, src, f"{key}.{rot}") if rot in t else (0.0, 0.0, 0.0)
    return Pose(position=(p[0], p[1], p[2]), rpy=(r[0], r[1], r[2]))


def _object(t: object, src: str, key: str, base_dir: Path) -> SceneObject:
    """One ``[[scene.objects]]`` entry: its shape and keys checked (:func:`_shape_of`), its name,
    its size (m) and, for a mesh, its file and scale."""
    shape, t = _shape_of(t, src, key)
    name = t.get("name")
    if not isinstance(name, str) or not name or not all(c.isalnum() or c in "_-." for c in name):
        raise ConfigError(f"expected a name of letters, digits, '_', '-', '.', got {name!r}", src, f"{key}.name")
    size: tuple[float, ...] = ()
    if shape == "box":
        size = _vec(t["size"], 3, src, f"{key}.size", positive=True)
    elif shape in ("sphere", "cylinder", "capsule"):
        size = tuple(_positive(t[k], src, f"{key}.{k}") for k in SHAPE_KEYS[shape])
    file, scale = _mesh_file(t, src, key, base_dir) if shape == "mesh" else (None, (1.0, 1.0, 1.0))
    return SceneObject(name=name, shape=shape, size=size, pose=_pose(t, src, key), file=file, scale=scale)


def _shape_of(t: object, src: str, key: str) -> tuple[str, dict]:
    """The shape of an object table, its keys checked (known for that shape, none missing)."""
    if not isinstance(t, dict):
        raise ConfigError("expected a table with name, shape, position (m), rpy (rad)", src, key)
    shape = t.get("shape")
    if shape not in SHAPES:
        raise ConfigError(f"expected a shape among {', '.join(SHAPES)}, got {shape!r}", src, f"{key}.shape")
    known = {"name", "shape", "position", "rpy", *SHAPE_KEYS[shape]}
    extra = sorted(set(t) - known)
    if extra:
        raise ConfigError(f"unknown key(s) {extra} for a {shape}; expected {', '.join(sorted(known))}", src, key)
    missing = [k for k in SHAPE_KEYS[shape] if k not in t and k != "scale"]
    if missing:
        raise ConfigError(f"a {shape} needs {', '.join(missing)}", src, f"{key}.{missing[0]}")
    return str(shape), t


def _mesh_file(t: dict, src: str, key: str, base_dir: Path) -> tuple[str, tuple[float, float, float]]:
    """A mesh object's file (resolved against ``base_dir``; it must exist) and its scale (3 > 0)."""
    if not isinstance(t["file"], str) or not (base_dir / t["file"]).is_file():
        raise ConfigError(f"mesh file not found: {t['file']!r}", src, f"{key}.file")
    scale = (1.0, 1.0, 1.0)
    if "scale" in t:
        s = _vec(t["scale"], 3, src, f"{key}.scale", positive=True)
        scale = (s[0], s[1], s[2])
    return str((base_dir / t["file"]).resolve()), scale


def _objects(items: object, src: str, base_dir: Path) -> tuple[SceneObject, ...]:
    if items is None:
        return ()
    if not isinstance(items, list):
        raise ConfigError("expected an array of tables [[scene.objects]]", src, "scene.objects")
    objs = tuple(_object(t, src, f"scene.objects[{i}]", base_dir) for i, t in enumerate(items))
    names = [o.name for o in objs]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup or "floor" in names:
        raise ConfigError(f"object names must be unique and not 'floor', got {dup or ['floor']}", src, "scene.objects")
    return objs


def scene_from_tables(scene: Any, robot: Any, src: str, base_dir: Path) -> Scene:
    """The :class:`Scene` of a config's ``[scene]`` table (None: absent) and the base pose keys of
    its ``[robot]`` table (``base_position`` m, ``base_rpy`` rad). Files are relative to ``base_dir``."""
    base = _pose(robot if isinstance(robot, dict) else {}, src, "robot", "base_position", "base_rpy")
    if scene is None:
        return Scene(base=base)
    scene = table(scene, "scene", sorted(SCENE_KEYS), src)  # an unknown key: "scene.KEY" named
    margin = scene.get("margin", 0.0)
    if isinstance(margin, bool) or not isinstance(margin, (int, float)) or not 0 <= margin < math.inf:
        raise ConfigError(f"expected a clearance >= 0 (m), got {margin!r}", src, "scene.margin")
    for k in ("floor", "srdf_all_reasons"):
        if not isinstance(scene.get(k, False), bool):
            raise ConfigError(f"expected true or false, got {scene[k]!r}", src, f"scene.{k}")
    meshes = scene.get("meshes", "convex")
    if meshes not in MESH_MODES:
        raise ConfigError(f"expected one of {', '.join(MESH_MODES)}, got {meshes!r}", src, "scene.meshes")
    srdf = scene.get("srdf")
    if srdf is not None and (not isinstance(srdf, str) or not (base_dir / srdf).is_file()):
        raise ConfigError(f"SRDF file not found: {srdf!r}", src, "scene.srdf")
    return Scene(
        margin=float(margin),
        floor=scene.get("floor", False),
        meshes=meshes,
        objects=_objects(scene.get("objects"), src, base_dir),
        srdf=None if srdf is None else str((base_dir / srdf).resolve()),
        srdf_all_reasons=scene.get("srdf_all_reasons", False),
        base=base,
        declared=True,
    )
