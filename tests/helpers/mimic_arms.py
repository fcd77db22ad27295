"""Small arms with ``<mimic>`` joints on the chain, and their reduction rebuilt from the URDF text
alone (xml.etree), independently of :mod:`pipeline.model.mimic`.

- :func:`planar_mimic_urdf`: a planar 3-link arm in the vertical x-z plane (axes along y, gravity
  along −z) whose joint3 follows joint2, q3 = 0.5 q2 + 0.1;
- :func:`branch_mimic_urdf`: the same with a side link whose joint follows joint1, off the chain;
- :func:`slide_mimic_urdf`: a spatial 4-joint arm (z, y, slide along x, y) whose slide ``j3``
  follows ``j2``, q3 = 0.05 q2 + 0.02 [m per rad, m]: a prismatic follower of a revolute leader.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np


def _link(name: str, length: float, mass: float) -> str:
    return (
        f'<link name="{name}"><inertial><origin xyz="{length / 2} 0.01 0.02" rpy="0.1 0.2 0.3"/>'
        f'<mass value="{mass}"/><inertia ixx="0.011" iyy="0.023" izz="0.031" ixy="0.001" ixz="-0.002" '
        'iyz="0.0015"/></inertial></link>'
    )


def _joint(name: str, parent: str, child: str, x: float, axis: str, kind: str = "revolute", extra: str = "") -> str:
    lim = (
        '<limit lower="-0.2" upper="0.3" effort="300" velocity="0.5"/>'
        if kind == "prismatic"
        else ('<limit lower="-2.5" upper="2.5" effort="40" velocity="2"/>')
    )
    return (
        f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="{x} 0 0" rpy="0 0 0"/><axis xyz="{axis}"/>{lim}{extra}</joint>'
    )


def _tip(parent: str, x: float) -> str:
    return (
        f'<link name="tip"/><joint name="tip_joint" type="fixed"><parent link="{parent}"/><child link="tip"/>'
        f'<origin xyz="{x} 0 0"/></joint>'
    )


def _urdf(name: str, links: list[tuple[str, float, float]], joints: list[str], tip: tuple[str, float]) -> str:
    """A URDF of a base link, ``links`` (name, length [m], mass [kg]), ``joints`` and a tip frame."""
    body = "".join(_link(*link) for link in links) + "".join(joints)
    return f'<robot name="{name}"><link name="base"/>{body}{_tip(*tip)}</robot>'


def planar_mimic_urdf() -> str:
    """Planar 3-link arm, joint3 follows joint2: q3 = 0.5 q2 + 0.1 (module docstring)."""
    mimic = '<mimic joint="joint2" multiplier="0.5" offset="0.1"/>'
    joints = [
        _joint("joint1", "base", "link1", 0.0, "0 1 0"),
        _joint("joint2", "link1", "link2", 0.6, "0 1 0"),
        _joint("joint3", "link2", "link3", 0.5, "0 1 0", extra=mimic),
    ]
    return _urdf("mimic3", [("link1", 0.6, 2.0), ("link2", 0.5, 1.5), ("link3", 0.4, 1.0)], joints, ("link3", 0.4))


def branch_mimic_urdf() -> str:
    """:func:`planar_mimic_urdf` with a side link ``link4`` on link2, off the chain to the tip,
    whose joint4 follows joint1: q4 = −1.5 q1 + 0.2 (a follower off the chain, carried along)."""
    side = _link("link4", 0.3, 0.7) + _joint(
        "joint4", "link2", "link4", 0.25, "0 1 0", extra='<mimic joint="joint1" multiplier="-1.5" offset="0.2"/>'
    )
    return planar_mimic_urdf().replace('<link name="tip"/>', side + '<link name="tip"/>')


def slide_mimic_urdf() -> str:
    """Spatial 4-joint arm whose slide j3 follows j2: q3 = 0.05 q2 + 0.02 (module docstring)."""
    mimic = '<mimic joint="j2" multiplier="0.05" offset="0.02"/>'
    joints = [
        _joint("j1", "base", "l1", 0.0, "0 0 1"),
        _joint("j2", "l1", "l2", 0.3, "0 1 0"),
        _joint("j3", "l2", "l3", 0.5, "1 0 0", kind="prismatic", extra=mimic),
        _joint("j4", "l3", "l4", 0.2, "0 1 0"),
    ]
    links = [("l1", 0.3, 3.0), ("l2", 0.5, 2.0), ("l3", 0.2, 0.8), ("l4", 0.4, 1.2)]
    return _urdf("slide4", links, joints, ("l4", 0.4))


def spec_text(urdf: Path, task: list[str], n: int, rotor: float = 0.0) -> str:
    """A ``[robot]`` spec of ``urdf`` (frame ``tip``) with n joint-side drives of 40 N·m, 2 rad/s."""
    acts = ", ".join(
        f'{{name = "a{i}", peak_torque = 40.0, max_speed = 2.0, rotor_inertia = {rotor}, speed_torque = "flat"}}'
        for i in range(n)
    )
    tasks = ", ".join(f'"{t}"' for t in task)
    return (
        f'[robot]\nname = "{urdf.stem}"\nurdf = "{urdf}"\nframe = "tip"\ntask = [{tasks}]\n'
        f"gear_ratios = [{', '.join(['1.0'] * n)}]\nactuators = [{acts}]\n"
    )


def selection(xml: str, names: list[str], independent: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """S (len(names), len(independent)) and c with q = S q_r + c, from the ``<mimic>`` elements of
    the URDF text: ``names`` the rows (the full model's joints in its order), ``independent`` the
    columns."""
    S, c = np.zeros((len(names), len(independent))), np.zeros(len(names))
    for el in ET.fromstring(xml).iter("joint"):
        name = el.get("name")
        if name not in names:
            continue
        row = names.index(name)
        m = el.find("mimic")
        if m is None:
            S[row, independent.index(name)] = 1.0
        else:
            S[row, independent.index(m.get("joint"))] = float(m.get("multiplier", "1"))
            c[row] = float(m.get("offset", "0"))
    return S, c
