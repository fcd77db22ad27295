"""A minimal URDF writer for serial arms of revolute joints.

Used by the generators of the built-in models (PUMA 560 from its modified-DH parameters, planar
arms) so that every URDF in ``configs/urdf/`` can be regenerated from published numbers.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from xml.sax.saxutils import quoteattr

import numpy as np


@dataclass(frozen=True)
class Link:
    """A rigid link: mass [kg], centre of mass [m] and inertia about it [kg·m²], in the link frame."""

    name: str
    mass: float = 0.0
    com: tuple[float, float, float] = (0.0, 0.0, 0.0)
    inertia: tuple[float, float, float, float, float, float] = (0.0,) * 6  # ixx iyy izz ixy ixz iyz
    visual_radius: float = 0.0  # 0: no visual; >0: a sphere marker (m), for viewers only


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
            if link.visual_radius > 0:
                out.append("    <visual>")
                out.append('      <origin xyz="0 0 0" rpy="0 0 0"/>')
                out.append(f'      <geometry><sphere radius="{_num(link.visual_radius)}"/></geometry>')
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


def _num(x: float) -> str:
    return repr(float(x)) if x != 0 else "0"


def _fmt(v) -> str:
    return " ".join(_num(x) for x in v)
