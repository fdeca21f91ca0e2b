<?xml version="1.0"?>
<!-- servo-robot broken fixture: link forearm draws a mesh file that does not exist -->
<robot name="broken">
  <link name="base_link"/>
  <link name="forearm">
    <visual name="forearm_shell">
      <geometry><mesh filename="meshes/forearm_shell.stl"/></geometry>
    </visual>
  </link>
  <joint name="elbow_joint" type="revolute">
    <parent link="base_link"/>
    <child link="forearm"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="10" velocity="1"/>
  </joint>
</robot>
