"""MJCF models shared by the tests of ``init --mjcf``."""

from __future__ import annotations

#: Three hinges with torque limits (actuatorfrcrange, a motor's gear x ctrlrange) and a tip site.
ARM3_MJCF = """<mujoco model="arm3">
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
