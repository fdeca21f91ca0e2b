<?xml version="1.0"?>
<!-- servo-robot broken fixture: a planar joint (slide_joint) lies between the root and the only leaf -->
<robot name="broken">
  <link name="base_link"/>
  <link name="carriage"/>
  <link name="tool"/>
  <joint name="slide_joint" type="planar">
    <parent link="base_link"/>
    <child link="carriage"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
  </joint>
  <joint name="tool_joint" type="revolute">
    <parent link="carriage"/>
    <child link="tool"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="10" velocity="1"/>
  </joint>
</robot>
