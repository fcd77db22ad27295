"""A minimal URDF writer for serial arms of revolute joints.

Used by the generators of the built-in models (PUMA 560 from its modified-DH parameters, planar
arms) so that every URDF in ``configs/urdf/`` can be regenerated from published numbers.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from xml.sax.saxutils import quoteattr

import numpy as np
import numpy.typing as npt


@dataclass(frozen=True)
class Visual:
    """A visual primitive of a link, for viewers only (no effect on the dynamics).

    ``kind`` ``cylinder`` (size = (radius, length) [m], axis = local z), ``box`` (size = full
    extents (x, y, z) [m]) or ``sphere`` (size = (radius,) [m]); placed at ``xyz`` [m] / ``rpy``
    [rad] in the link frame; ``rgba`` in [0, 1]."""

    kind: str
    size: tuple[float, ...]
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rgba: tuple[float, float, float, float] = (0.7, 0.7, 0.7, 1.0)


def segment(
    p0: npt.ArrayLike, p1: npt.ArrayLike, radius: float, rgba: tuple[float, float, float, float] = (0.7, 0.7, 0.7, 1.0)
) -> Visual | None:
    """A cylinder of ``radius`` [m] from point ``p0`` to ``p1`` [m] (link frame); None if they coincide.

    Its rpy turns the cylinder's z axis onto u = (p1 - p0) / |p1 - p0|: pitch = atan2(√(ux² + uy²), uz)
    about y, then yaw = atan2(uy, ux) about z (URDF rpy = fixed-axis x, y, z: R = Rz(yaw) Ry(pitch))."""
    d = np.asarray(p1, float) - np.asarray(p0, float)
    length = float(np.linalg.norm(d))
    if length < 1e-9:
        return None
    u = d / length
    pitch = float(np.arctan2(np.hypot(u[0], u[1]), u[2]))
    yaw = float(np.arctan2(u[1], u[0])) if np.hypot(u[0], u[1]) > 1e-12 else 0.0
    c = np.asarray(p0, float) + d / 2
    mid = (_clean(c[0]), _clean(c[1]), _clean(c[2]))
    return Visual("cylinder", (radius, length), mid, (0.0, _clean(pitch), _clean(yaw)), rgba)


def _clean(x: float) -> float:
    """Round away float residue (|x| < 1e-12 -> 0; else 12 significant digits)."""
    return 0.0 if abs(x) < 1e-12 else float(f"{x:.12g}")


@dataclass(frozen=True)
class Link:
    """A rigid link: mass [kg], centre of mass [m] and inertia about it [kg·m²], in the link frame."""

    name: str
    mass: float = 0.0
    com: tuple[float, float, float] = (0.0, 0.0, 0.0)
    inertia: tuple[float, float, float, float, float, float] = (0.0,) * 6  # ixx iyy izz ixy ixz iyz
    visuals: tuple[Visual, ...] = ()  # viewer geometry only


@dataclass(frozen=True)
class Joint:
    """A joint from ``parent`` to ``child`` at ``xyz`` [m] / ``rpy`` [rad] in the parent frame."""

    name: str
    parent: str
    child: str
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    kind: str = "revolute"  # revolute | fixed
    axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    lower: float = -np.pi  # rad
    upper: float = np.pi  # rad
    effort: float = 0.0  # N·m, joint side (informative)
    velocity: float = 0.0  # rad/s, joint side (informative)


@dataclass
class Urdf:
    name: str
    links: list[Link] = field(default_factory=list)
    joints: list[Joint] = field(default_factory=list)
    comment: str = ""

    def to_xml(self) -> str:
        f = _fmt
        out = ['<?xml version="1.0"?>']
        if self.comment:
            out.append(f"<!-- {self.comment} -->")
        out.append(f"<robot name={quoteattr(self.name)}>")
        for link in self.links:
            out.append(f"  <link name={quoteattr(link.name)}>")
            ixx, iyy, izz, ixy, ixz, iyz = link.inertia
            out.append("    <inertial>")
            out.append(f'      <origin xyz="{f(link.com)}" rpy="0 0 0"/>')
            out.append(f'      <mass value="{_num(link.mass)}"/>')
            out.append(
                f'      <inertia ixx="{_num(ixx)}" ixy="{_num(ixy)}" ixz="{_num(ixz)}" '
                f'iyy="{_num(iyy)}" iyz="{_num(iyz)}" izz="{_num(izz)}"/>'
            )
            out.append("    </inertial>")
            for k, v in enumerate(link.visuals):
                out.append("    <visual>")
                out.append(f'      <origin xyz="{f(v.xyz)}" rpy="{f(v.rpy)}"/>')
                out.append(f"      <geometry>{_geometry(v)}</geometry>")
                out.append(f'      <material name="{link.name}_{k}"><color rgba="{f(v.rgba)}"/></material>')
                out.append("    </visual>")
            out.append("  </link>")
        for j in self.joints:
            out.append(f"  <joint name={quoteattr(j.name)} type={quoteattr(j.kind)}>")
            out.append(f"    <parent link={quoteattr(j.parent)}/>")
            out.append(f"    <child link={quoteattr(j.child)}/>")
            out.append(f'    <origin xyz="{f(j.xyz)}" rpy="{f(j.rpy)}"/>')
            if j.kind != "fixed":
                out.append(f'    <axis xyz="{f(j.axis)}"/>')
                out.append(
                    f'    <limit lower="{_num(j.lower)}" upper="{_num(j.upper)}" '
                    f'effort="{_num(j.effort)}" velocity="{_num(j.velocity)}"/>'
                )
            out.append("  </joint>")
        out.append("</robot>")
        return "\n".join(out) + "\n"


def _geometry(v: Visual) -> str:
    if v.kind == "cylinder":
        return f'<cylinder radius="{_num(v.size[0])}" length="{_num(v.size[1])}"/>'
    if v.kind == "box":
        return f'<box size="{_fmt(v.size)}"/>'
    if v.kind == "sphere":
        return f'<sphere radius="{_num(v.size[0])}"/>'
    raise ValueError(f"unknown visual kind {v.kind!r}")


def _num(x: float) -> str:
    return repr(float(x)) if x != 0 else "0"


def _fmt(v: Iterable[float]) -> str:
    return " ".join(_num(x) for x in v)
