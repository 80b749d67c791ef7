<?xml version="1.0"?>
<robot name="tri">
  <link name="base"/>
  <link name="upper">
    <inertial><origin xyz="0 0 0.2"/><mass value="2.0"/>
      <inertia ixx="0.03" iyy="0.03" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <link name="forearm">
    <inertial><origin xyz="0.15 0 0"/><mass value="1.0"/>
      <inertia ixx="0.004" iyy="0.01" izz="0.01" ixy="0.001" ixz="0" iyz="0"/></inertial>
  </link>
  <link name="slider">
    <inertial><origin xyz="0.02 0 0"/><mass value="0.5"/>
      <inertia ixx="0.001" iyy="0.002" izz="0.002" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <link name="tool"/>
  <joint name="shoulder" type="revolute">
    <parent link="base"/><child link="upper"/><origin xyz="0 0 0.1"/><axis xyz="0 1 0"/>
    <limit lower="-2.0" upper="2.0" velocity="2.0" effort="80"/>
  </joint>
  <joint name="wrist" type="continuous">
    <parent link="upper"/><child link="forearm"/><origin xyz="0 0 0.4" rpy="0.3 0 0"/><axis xyz="0 0 1"/>
    <limit velocity="3.0" effort="20"/>
  </joint>
  <joint name="slide" type="prismatic">
    <parent link="forearm"/><child link="slider"/><origin xyz="0.3 0 0"/><axis xyz="1 0 0"/>
    <limit lower="0.0" upper="0.3" velocity="0.5" effort="100"/>
  </joint>
  <joint name="tool_joint" type="fixed">
    <parent link="slider"/><child link="tool"/><origin xyz="0.05 0 0"/>
  </joint>
</robot>
