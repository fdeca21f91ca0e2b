<?xml version="1.0"?>
<!-- servo-robot broken fixture: link forearm has a negative mass -->
<robot name="broken">
  <link name="base_link"/>
  <link name="forearm">
    <inertial>
      <mass value="-1.5"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
  </link>
  <joint name="elbow_joint" type="revolute">
    <parent link="base_link"/>
    <child link="forearm"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="10" velocity="1"/>
  </joint>
</robot>
