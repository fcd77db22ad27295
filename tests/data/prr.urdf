<?xml version="1.0"?>
<!-- A test-only vertical-plane arm with a prismatic first joint: a lift along z (m), then two
     revolute joints about y (rad). Slender-rod links; used by tests/e2e/test_feature_matrix.py. -->
<robot name="prr">
  <link name="base_link">
    <inertial><origin xyz="0 0 0"/><mass value="0"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>
  </link>
  <link name="carriage">
    <inertial><origin xyz="0 0 0"/><mass value="3.0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
  </link>
  <link name="link1">
    <inertial><origin xyz="0.2 0 0"/><mass value="2.0"/><inertia ixx="0" ixy="0" ixz="0" iyy="0.02667" iyz="0" izz="0.02667"/></inertial>
  </link>
  <link name="link2">
    <inertial><origin xyz="0.15 0 0"/><mass value="1.0"/><inertia ixx="0" ixy="0" ixz="0" iyy="0.0075" iyz="0" izz="0.0075"/></inertial>
  </link>
  <link name="tip"/>
  <joint name="lift" type="prismatic">
    <parent link="base_link"/><child link="carriage"/>
    <origin xyz="0 0 0.2"/><axis xyz="0 0 1"/>
    <limit lower="0.0" upper="0.6" effort="300.0" velocity="1.0"/>
  </joint>
  <joint name="shoulder" type="revolute">
    <parent link="carriage"/><child link="link1"/>
    <origin xyz="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.5" upper="2.5" effort="40.0" velocity="3.0"/>
  </joint>
  <joint name="elbow" type="revolute">
    <parent link="link1"/><child link="link2"/>
    <origin xyz="0.4 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.5" upper="2.5" effort="15.0" velocity="3.0"/>
  </joint>
  <joint name="tip_joint" type="fixed">
    <parent link="link2"/><child link="tip"/>
    <origin xyz="0.3 0 0"/>
  </joint>
</robot>
