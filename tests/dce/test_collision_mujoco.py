"""MuJoCo's own collision detection (the contacts of ``mj_forward``) agrees with ``collision_free``
on every configuration of a sample, on one arm written twice: as MJCF for MuJoCo and as URDF for
dcmap (``meshes = "convex"``: MuJoCo collides meshes as their convex hulls).

The arm: a base box on a post (fixed), a cylinder, a box and a non-convex L-shaped mesh (an STL
written by the test), on hinges z, y, y; in the world a box obstacle and the floor (MuJoCo's plane
is a half-space, as ``[scene] floor``). The pair filters are the same: MuJoCo leaves out
parent–child bodies except under the world, so the test's ``<exclude body1="base" body2="l1"/>``
is dcmap's adjacency of the base and link 1; static geoms never collide with each other in either.
Configurations within 1e-4 m of contact are left out (the two libraries' tolerances differ there).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pipeline.dce.collision import check_collisions
from pipeline.model.config import load_config
from tests.helpers.collision_reference import three_joint_config
from tests.helpers.mujoco_reference import mujoco_contacts, write_l_mesh

mujoco = pytest.importorskip("mujoco")

BASE_Z = 0.2
OBSTACLE = ((0.32, 0.0, 0.45), (0.05, 0.2, 0.1))  # centre (m), half extents (m)


INERTIA = 'mass="1" diaginertia="0.01 0.01 0.01"'


def mjcf(mesh: Path) -> str:
    (cx, cy, cz), (hx, hy, hz) = OBSTACLE
    return f"""
<mujoco>
  <compiler inertiafromgeom="false"/>
  <asset><mesh name="L" file="{mesh}"/></asset>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 1"/>
    <geom name="obstacle" type="box" pos="{cx} {cy} {cz}" size="{hx} {hy} {hz}"/>
    <body name="base" pos="0 0 {BASE_Z}">
      <inertial pos="0 0 0" {INERTIA}/>
      <geom type="box" pos="0 0 0.05" size="0.1 0.1 0.05"/>
      <body name="l1" pos="0 0 0.1">
        <inertial pos="0 0 0" {INERTIA}/>
        <joint name="j1" type="hinge" axis="0 0 1"/>
        <geom type="cylinder" pos="0 0 0.15" size="0.05 0.15"/>
        <body name="l2" pos="0 0 0.3">
          <inertial pos="0 0 0" {INERTIA}/>
          <joint name="j2" type="hinge" axis="0 1 0"/>
          <geom type="box" pos="0 0 0.175" size="0.03 0.03 0.175"/>
          <body name="l3" pos="0 0 0.35">
            <inertial pos="0 0 0" {INERTIA}/>
            <joint name="j3" type="hinge" axis="0 1 0"/>
            <geom type="mesh" mesh="L"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <contact><exclude body1="base" body2="l1"/></contact>
</mujoco>
"""


def _urdf_joint(name: str, parent: str, child: str, z: float, axis: str) -> str:
    return (
        f'<joint name="{name}" type="revolute"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="0 0 {z}"/><axis xyz="{axis}"/><limit effort="10" velocity="5" lower="-3.2" upper="3.2"/></joint>'
    )


def urdf(mesh: Path) -> str:
    inertial = (
        '<inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>'
    )

    def link(name: str, geometry: str, z: float = 0.0) -> str:
        col = f'<collision><origin xyz="0 0 {z}"/><geometry>{geometry}</geometry></collision>'
        return f'<link name="{name}">{inertial}{col}</link>'

    return (
        '<robot name="mjarm">'
        + link("base", '<box size="0.2 0.2 0.1"/>', 0.05)
        + link("l1", '<cylinder radius="0.05" length="0.3"/>', 0.15)
        + link("l2", '<box size="0.06 0.06 0.35"/>', 0.175)
        + link("l3", f'<mesh filename="{mesh}"/>')
        + '<link name="tip"/>'
        + _urdf_joint("j1", "base", "l1", 0.1, "0 0 1")
        + _urdf_joint("j2", "l1", "l2", 0.3, "0 1 0")
        + _urdf_joint("j3", "l2", "l3", 0.35, "0 1 0")
        + '<joint name="jt" type="fixed"><parent link="l3"/><child link="tip"/><origin xyz="0 0 0.3"/></joint>'
        + "</robot>"
    )


def write_config(tmp: Path, mesh: Path) -> Path:
    (cx, cy, cz), (hx, hy, hz) = OBSTACLE
    scene = f"""[scene]
floor = true
meshes = "convex"
[[scene.objects]]
name = "obstacle"
shape = "box"
size = [{2 * hx}, {2 * hy}, {2 * hz}]
position = [{cx}, {cy}, {cz}]
"""
    return three_joint_config(tmp, "mjarm", urdf(mesh), task='["x", "y", "z"]', base_z=BASE_Z, count=4, rest=scene)


def test_mujoco_contacts_agree_with_collision_free(tmp_path):
    mesh = tmp_path / "L.stl"
    write_l_mesh(mesh)
    cfg = load_config("mjarm", write_config(tmp_path, mesh))
    cm = cfg.collision()
    assert cm is not None and {s.kind for s in cm.shapes} >= {"convex", "box", "cylinder", "halfspace"}
    m = mujoco.MjModel.from_xml_string(mjcf(mesh))
    q = np.random.default_rng(7).uniform(-np.pi, np.pi, (400, 3))
    c = check_collisions(cm, cfg.robot.model, q)
    contact = np.array([bool(p) for p in mujoco_contacts(m, q)])
    clear = np.abs(c.min_distance) > 1e-4
    assert clear.sum() > 300
    assert contact[clear].any() and (~contact[clear]).any()
    assert np.array_equal(c.collision_free[clear], ~contact[clear])
