<?xml version="1.0"?>
<!-- servo-robot broken fixture: the origin of elbow_joint has an infinite coordinate -->
<robot name="broken">
  <link name="base_link"/>
  <link name="forearm"/>
  <joint name="elbow_joint" type="revolute">
    <parent link="base_link"/>
    <child link="forearm"/>
    <origin xyz="0 inf 0.1" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="10" velocity="1"/>
  </joint>
</robot>
