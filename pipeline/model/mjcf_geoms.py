"""The collision geoms of an MJCF file as URDF ``<collision>`` elements (issue 35), so that an arm
brought as MJCF is collision-checked like one brought as URDF.

- **Which geoms.** Every geom of a body (and of the ``<worldbody>``, on the URDF's ``world``
  link) that collides in MuJoCo: ``contype`` and ``conaffinity`` not both 0, each resolved through
  MuJoCo's defaults (its ``class``, else the nearest ``childclass``, else ``main``) as the importer
  resolves joints. A Menagerie ``visual`` class (``contype="0" conaffinity="0"``) is left out.
- **Shapes** (MJCF ``size`` → URDF): ``box`` half extents (a, b, c) → ``<box size="2a 2b 2c">``;
  ``sphere`` r; ``cylinder`` (r, h half-length) → ``<cylinder radius="r" length="2h">``;
  ``capsule`` (r, h) → the same cylinder named in the link's
  ``<collision_checking><capsule name=…/></collision_checking>``: standard URDF has no capsule
  (urdfdom refuses ``<capsule>``), and this is Pinocchio's extension that turns the named cylinder
  into a coal ``Capsule`` (radius r, cylinder part 2h, half-spheres at both ends). A tool that
  ignores the extension sees the cylinder without its caps. ``fromto`` (capsule, cylinder, box)
  gives the centre (the midpoint), the z axis (MuJoCo's: along p1 − p2, the minimal rotation) and
  h = half the segment (a box's x and y half extents are then both ``size[0]``, as MuJoCo
  compiles it). ``mesh``: the asset's file resolved against ``<compiler meshdir>`` (else
  ``assetdir``, else the MJCF's folder), absolute in the URDF, with the asset's ``scale``; MuJoCo
  keeps the file's coordinates in the geom frame, so the geom's pose is the mesh's.
- **Where**: on the URDF link named after the geom's body (``world`` for the worldbody). A body
  welded to the world in another body tree (an obstacle: Pinocchio's parser reads only the first
  tree) becomes a link fixed to ``world`` at its pose composed from the worldbody down.
- **Pose**: the geom's ``pos`` and ``quat``, ``euler`` or ``axisangle`` in its body (as for sites).
- **Left out with a note**: planes (give ``[scene] floor = true``), ellipsoids, height fields,
  SDFs, a mesh given by inline vertices or whose file is missing (a missing mesh does not stop
  ``init``: the arm is then checked without that geom), geoms of unnamed bodies.
- **``<contact><exclude body1 body2>``** becomes ``<disable_collisions link1 link2
  reason="MJCF exclude"/>`` in the URDF itself (urdfdom ignores the element); the collision loader
  applies those of its own URDF always (:func:`pipeline.model.collision_geometry.urdf_excluded`):
  they are the model author's statement, not a sampled guess. ``<contact><pair>`` is not read.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import quoteattr as _q

import numpy as np
import pinocchio as pin

from pipeline.errors import RobotSpecError
from pipeline.model.collision_geometry import URDF_EXCLUDE as MJCF_EXCLUDE

#: Resolves an element's attributes through the defaults: (element, childclass) -> attributes.
AttrsOf = Callable[[ET.Element, str | None], dict[str, str]]

#: Geom types converted (MuJoCo's default type is sphere).
KINDS = ("box", "sphere", "cylinder", "capsule", "mesh")


def nums(text: str | None, count: int, src: str, key: str) -> tuple[float, ...] | None:
    """``count`` (or more) finite numbers of an MJCF attribute; None when absent."""
    if text is None:
        return None
    try:
        vals = tuple(float(x) for x in text.split())
    except ValueError:
        vals = ()
    if len(vals) < count or not all(math.isfinite(v) for v in vals):
        raise RobotSpecError(f"expected {count} finite number(s), got {text!r}", src, key)
    return vals


def _rotation(attrs: Mapping[str, str], degrees: bool, src: str, key: str) -> np.ndarray:
    """R of ``quat`` (w x y z), ``euler`` (MuJoCo's default xyz intrinsic: R = Rx Ry Rz) or
    ``axisangle`` (axis, angle), angles in the compiler's unit; identity if none."""
    unit = math.pi / 180 if degrees else 1.0
    if attrs.get("quat") is not None:
        w, x, y, z = (nums(attrs.get("quat"), 4, src, f"{key}: quat") or (1.0, 0.0, 0.0, 0.0))[:4]
        return np.asarray(pin.Quaternion(w, x, y, z).normalized().matrix())
    if attrs.get("euler") is not None:
        a = np.array((nums(attrs.get("euler"), 3, src, f"{key}: euler") or (0.0, 0.0, 0.0))[:3]) * unit
        return np.asarray(pin.utils.rotate("x", a[0]) @ pin.utils.rotate("y", a[1]) @ pin.utils.rotate("z", a[2]))
    if attrs.get("axisangle") is not None:
        v = np.array((nums(attrs.get("axisangle"), 4, src, f"{key}: axisangle") or (0.0, 0.0, 1.0, 0.0))[:4])
        n = float(np.linalg.norm(v[:3]))
        if n == 0:
            raise RobotSpecError("axisangle: expected a nonzero axis", src, key)
        return np.asarray(pin.exp3(v[:3] / n * v[3] * unit))
    if any(attrs.get(k) is not None for k in ("xyaxes", "zaxis")):
        raise RobotSpecError("orientation: give quat, euler or axisangle (xyaxes, zaxis are not read)", src, key)
    return np.eye(3)


def local_pose(attrs: Mapping[str, str], degrees: bool, src: str, key: str) -> pin.SE3:
    """An element's placement in its body from ``pos`` [m] and its orientation (:func:`_rotation`)."""
    pos = np.array(nums(attrs.get("pos", "0 0 0"), 3, src, f"{key}: pos") or (0.0, 0.0, 0.0))[:3]
    return pin.SE3(_rotation(attrs, degrees, src, key), pos)


def _fromto(attrs: Mapping[str, str], src: str, key: str) -> tuple[pin.SE3, float] | None:
    """(pose, half-length [m]) of a ``fromto`` segment p1 → p2: centre ½(p1 + p2), z along p1 − p2
    by the minimal rotation (MuJoCo's compiled frame, measured against ``geom_xmat``)."""
    ft = nums(attrs.get("fromto"), 6, src, f"{key}: fromto")
    if ft is None:
        return None
    a, b = np.array(ft[:3]), np.array(ft[3:6])
    length = float(np.linalg.norm(b - a))
    if length == 0:
        raise RobotSpecError("fromto: expected two distinct points", src, key)
    R = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), (a - b) / length).matrix()
    return pin.SE3(np.asarray(R), 0.5 * (a + b)), 0.5 * length


@dataclass(frozen=True)
class MeshAsset:
    """A mesh asset: its file (resolved) and scale (3,)."""

    file: Path | None
    scale: tuple[float, float, float]


def mesh_assets(root: ET.Element, path: Path, attrs_of: AttrsOf, src: str) -> dict[str, MeshAsset]:
    """{mesh name: :class:`MeshAsset`}: files against ``meshdir`` (else ``assetdir``) relative to
    the MJCF's folder; the name defaults to the file's stem, as in MuJoCo. ``attrs_of`` resolves
    defaults (``Defaults.attrs``)."""
    comp = root.find("compiler")
    folder = (comp.get("meshdir") or comp.get("assetdir") or "") if comp is not None else ""
    base = path.parent / folder
    out = {}
    for asset in root.findall("asset"):
        for m in asset.findall("mesh"):
            a = attrs_of(m, None)
            f = a.get("file")
            name = a.get("name") or (Path(f).stem if f else "")
            sc = (nums(a.get("scale", "1 1 1"), 3, src, f"mesh {name}: scale") or (1.0, 1.0, 1.0))[:3]
            out[name] = MeshAsset(None if f is None else (base / f).resolve(), (sc[0], sc[1], sc[2]))
    return out


def _fmt(v: object) -> str:
    return " ".join(repr(float(x)) for x in np.ravel(np.asarray(v, dtype=float)))


@dataclass(frozen=True)
class GeomContext:
    """What a geom's conversion needs: angle unit, mesh assets, the source name for errors."""

    degrees: bool
    meshes: dict[str, MeshAsset]
    src: str


def collides(attrs: Mapping[str, str], src: str, key: str) -> bool:
    """The geom collides in MuJoCo's sense used here: ``contype`` and ``conaffinity`` not both 0."""
    masks = [nums(attrs.get(k, "1"), 1, src, f"{key}: {k}") or (1.0,) for k in ("contype", "conaffinity")]
    return any(m[0] != 0 for m in masks)


def _mesh_geometry(attrs: Mapping[str, str], ctx: GeomContext, key: str) -> tuple[str | None, str]:
    asset = ctx.meshes.get(attrs.get("mesh", ""))
    if asset is None or asset.file is None:
        return None, f"{key}: mesh {attrs.get('mesh')!r} has no file: left out of the collision geometry"
    if not asset.file.is_file():
        return None, f"{key}: mesh file {str(asset.file)!r} is missing: left out of the collision geometry"
    return f"<mesh filename={_q(str(asset.file))} scale={_q(_fmt(asset.scale))}/>", ""


def geometry(kind: str, attrs: Mapping[str, str], ctx: GeomContext, key: str) -> tuple[str | None, pin.SE3, str]:
    """(URDF ``<geometry>`` content or None, the pose change of ``fromto``, note): module docstring."""
    if kind == "mesh":
        xml, note = _mesh_geometry(attrs, ctx, key)
        return xml, pin.SE3.Identity(), note
    ft = _fromto(attrs, ctx.src, key) if kind in ("capsule", "cylinder", "box") else None
    need = {"sphere": 1, "box": 1 if ft else 3, "capsule": 1 if ft else 2, "cylinder": 1 if ft else 2}[kind]
    size = list(nums(attrs.get("size"), need, ctx.src, f"{key}: size") or ())[:need]
    if not size:
        raise RobotSpecError("expected a size", ctx.src, key)
    pose = pin.SE3.Identity() if ft is None else ft[0]
    if ft is not None:  # a box's x and y half extents are both size[0] (MuJoCo's compiler)
        size += [size[0], ft[1]] if kind == "box" else [ft[1]]
    if min(size) <= 0:
        raise RobotSpecError(f"size: expected sizes > 0 (m), got {attrs.get('size')!r}", ctx.src, key)
    if kind == "sphere":
        return f'<sphere radius="{size[0]!r}"/>', pose, ""
    if kind == "box":
        return f'<box size="{_fmt(2.0 * np.array(size[:3]))}"/>', pose, ""
    return f'<cylinder radius="{size[0]!r}" length="{2.0 * size[1]!r}"/>', pose, ""


def collision_xml(name: str, attrs: Mapping[str, str], ctx: GeomContext, key: str) -> tuple[str, str]:
    """(the ``<collision name=…>`` element of one geom, or "", note or "")."""
    kind = attrs.get("type", "sphere")
    if kind not in KINDS:
        return "", f"{key}: a {kind} geom is not converted (floor: [scene] floor = true)"
    if kind != "mesh" and attrs.get("mesh") is not None:
        return "", f"{key}: a {kind} fitted to a mesh is not converted"
    geo, change, note = geometry(kind, attrs, ctx, key)
    if geo is None:
        return "", note
    M = local_pose(attrs, ctx.degrees, ctx.src, key) * change
    rpy = pin.rpy.matrixToRpy(M.rotation)
    origin = f'<origin xyz="{_fmt(M.translation)}" rpy="{_fmt(rpy)}"/>'
    return f"<collision name={_q(name)}>{origin}<geometry>{geo}</geometry></collision>", ""


def body_collisions(
    body: ET.Element, link: str, cls: str | None, attrs_of: AttrsOf, ctx: GeomContext
) -> tuple[str, list[str]]:
    """(the ``<collision>`` elements, and ``<collision_checking>`` for capsules, of one body's
    colliding geoms on URDF link ``link``; notes). ``cls``: the body's childclass in force."""
    parts, caps, notes = [], [], []
    for k, g in enumerate(body.findall("geom")):
        attrs = attrs_of(g, cls)
        key = f"body {link}: geom {g.get('name') or k}"
        if not collides(attrs, ctx.src, key):
            continue
        name = f"{link}__geom{k}"
        xml, note = collision_xml(name, attrs, ctx, key)
        if note:
            notes.append(f"{ctx.src}: {note}")
        if xml:
            parts.append(xml)
            if attrs.get("type") == "capsule":
                caps.append(f"<capsule name={_q(name)}/>")
    if caps:
        parts.append(f"<collision_checking>{''.join(caps)}</collision_checking>")
    return "".join(parts), notes


def excludes_xml(root: ET.Element) -> str:
    """The ``<contact><exclude>`` pairs as URDF-embedded ``<disable_collisions>`` (module docstring);
    MuJoCo's ``worldbody`` is the URDF's ``world`` link."""
    out = []
    for c in root.findall("contact"):
        for e in c.findall("exclude"):
            a, b = (e.get(k) or "" for k in ("body1", "body2"))
            a, b = ("world" if x == "worldbody" else x for x in (a, b))
            out.append(f"  <disable_collisions link1={_q(a)} link2={_q(b)} reason={_q(MJCF_EXCLUDE)}/>")
    return "\n".join(out)
