<?xml version="1.0"?>
<!-- servo-robot broken fixture: finger_joint mimics a joint that is not defined -->
<robot name="broken">
  <link name="base_link"/>
  <link name="finger"/>
  <joint name="finger_joint" type="prismatic">
    <parent link="base_link"/>
    <child link="finger"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="10" velocity="1"/>
    <mimic joint="gripper_drive"/>
  </joint>
</robot>
