"""MJCF test models (issue 34), shared by the MJCF tests: text as written, checked against
MuJoCo's own compiler (``mujoco``) where the tests use them; :func:`write_colarm` writes the
collision arm with its mesh."""

from __future__ import annotations

from pathlib import Path

from tests.helpers.mujoco_reference import write_l_mesh

#: Defaults: a joint with its own class (a sibling of the body's childclass), a slide range under
#: angle="degree", an unlimited hinge, every actuator form (the joint each drives: limit).
FORMS = """<mujoco model="forms">
  <compiler angle="degree"/>
  <default>
    <joint damping="1" armature="0.1"/>
    <default class="arm"><joint actuatorfrcrange="-50 50" damping="3" armature="0.05"/></default>
    <default class="other"><joint actuatorfrcrange="-7 9" armature="0.02"/></default>
    <default class="servo"><position kp="200" forcerange="-11 13"/></default>
  </default>
  <worldbody>
    <body name="b1" childclass="arm" pos="0 0 0.1">
      <inertial pos="0 0 0.1" mass="2" diaginertia="0.01 0.02 0.015"/>
      <joint name="j1" axis="0 0 1" range="-90 90"/>
      <body name="b2" pos="0.1 0 0.2" quat="0.9 0.1 0.2 0.3">
        <inertial pos="0.1 0 0" mass="1" fullinertia="0.01 0.02 0.015 0.001 0 0.002"/>
        <joint name="j2" class="other" axis="0 1 0" pos="0.05 0 0"/>
        <body name="b3" pos="0.3 0 0" euler="10 20 30">
          <inertial pos="0 0 0.05" mass="0.5" diaginertia="0.002 0.001 0.0015"/>
          <joint name="s3" type="slide" axis="1 0 0" range="-0.1 0.1"/>
          <body name="b4" pos="0 0.1 0.1">
            <inertial pos="0.02 0 0.05" mass="0.4" diaginertia="0.001 0.001 0.0012"/>
            <joint name="j4" axis="1 0 0" range="-120 120" actuatorfrcrange="-1000 1000"/>
            <body name="b5" pos="0.1 0 0">
              <inertial pos="0.03 0 0" mass="0.3" diaginertia="0.0008 0.0009 0.001"/>
              <joint name="j5" axis="0 0 1" range="-60 45" actuatorfrclimited="false"/>
              <site name="tip" pos="0.05 0 0.02"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position name="a1" joint="j1" class="servo"/>
    <motor name="a2" joint="j2" gear="50" ctrlrange="-1 2"/>
    <general name="a4" joint="j4" gear="-3" gainprm="4" ctrlrange="-2.5 3"/>
    <general name="a4b" joint="j4" gear="2" forcerange="-1 1"/>
    <position name="a5" joint="j5" kp="10"/>
  </actuator>
</mujoco>
"""

#: Three hinges with torque limits (actuatorfrcrange, a motor's gear x ctrlrange) and a tip site.
ARM3 = """<mujoco model="arm3">
  <compiler angle="radian"/>
  <default><joint armature="0.01" actuatorfrcrange="-30 30"/></default>
  <worldbody>
    <body name="l1" pos="0 0 0.1">
      <inertial pos="0 0 0.15" mass="2" diaginertia="0.02 0.02 0.004"/>
      <joint name="j1" axis="0 0 1" range="-3 3"/>
      <body name="l2" pos="0 0 0.3">
        <inertial pos="0.2 0 0" mass="1.5" diaginertia="0.002 0.02 0.02"/>
        <joint name="j2" axis="0 1 0" range="-2 2"/>
        <body name="l3" pos="0.4 0 0">
          <inertial pos="0.15 0 0" mass="0.8" diaginertia="0.001 0.006 0.006"/>
          <joint name="j3" axis="0 1 0" range="-2.5 2.5"/>
          <site name="tip" pos="0.3 0 0"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator><motor name="m3" joint="j3" gear="20" ctrlrange="-1 1"/></actuator>
</mujoco>
"""

INERTIA = 'mass="1" diaginertia="0.01 0.01 0.01"'
EXCLUDE = '<contact><exclude body1="l1" body2="l3"/></contact>'

#: The collision arm of tests/model/test_mjcf_collisions.py (its docstring describes it): a base
#: box, three hinges with capsule, box and mesh geoms, a visual-class sphere, an obstacle body
#: welded to the world, a worldbody ball and one exclude.
COLARM = f"""<mujoco model="colarm">
  <compiler angle="radian" meshdir="assets"/>
  <default>
    <default class="visual"><geom contype="0" conaffinity="0" group="2"/></default>
    <default class="arm"><geom type="capsule" size="0.03"/></default>
  </default>
  <asset><mesh name="L" file="L.stl" scale="0.5 0.5 0.5"/></asset>
  <worldbody>
    <geom name="ball" type="sphere" pos="-0.3 0 0.35" size="0.06"/>
    <body name="base">
      <inertial pos="0 0 0" {INERTIA}/>
      <geom type="box" pos="0 0 0.05" size="0.1 0.1 0.05"/>
      <body name="l1" pos="0 0 0.1">
        <inertial pos="0 0 0" {INERTIA}/>
        <joint name="j1" axis="0 0 1" range="-3 3"/>
        <geom type="capsule" fromto="0 0 0.06 0 0 0.26" size="0.04"/>
        <body name="l2" pos="0 0 0.3">
          <inertial pos="0 0 0" {INERTIA}/>
          <joint name="j2" axis="0 1 0" range="-2.8 2.8"/>
          <geom type="box" fromto="0 0 0 0.03 0.01 0.3" size="0.03"/>
          <geom class="visual" type="sphere" size="0.3"/>
          <body name="l3" pos="0 0 0.3" childclass="arm">
            <inertial pos="0 0 0" {INERTIA}/>
            <joint name="j3" axis="0 1 0" range="-2.8 2.8"/>
            <geom fromto="0 0 0.04 0 0 0.25"/>
            <geom type="mesh" mesh="L" pos="0 0 0.2" axisangle="0 0 1 0.5"/>
            <geom type="sphere" pos="0.02 0 0.28" size="0.04"/>
            <site name="tip" pos="0 0 0.3"/>
          </body>
        </body>
      </body>
    </body>
    <body name="obstacle" pos="0.35 0 0.3" euler="0 0 0.3">
      <geom type="box" size="0.05 0.2 0.1"/>
      <geom type="cylinder" pos="0 0.12 -0.2" euler="0.2 0 0" size="0.03 0.1"/>
    </body>
  </worldbody>
  {EXCLUDE}
  <actuator>
    <motor joint="j1" ctrlrange="-5 5"/><motor joint="j2" ctrlrange="-5 5"/><motor joint="j3" ctrlrange="-5 5"/>
  </actuator>
</mujoco>
"""


def write_colarm(tmp: Path, text: str = COLARM) -> Path:
    """``tmp/arm.xml`` (``text``) with its mesh ``tmp/assets/L.stl``; the MJCF's path."""
    (tmp / "assets").mkdir(exist_ok=True)
    write_l_mesh(tmp / "assets" / "L.stl")
    (tmp / "arm.xml").write_text(text)
    return tmp / "arm.xml"
