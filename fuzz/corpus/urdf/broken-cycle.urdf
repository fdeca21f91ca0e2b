<?xml version="1.0"?>
<!-- servo-robot broken fixture: links loop_a and loop_b form a cycle detached from the root -->
<robot name="broken">
  <link name="base_link"/>
  <link name="upper_arm"/>
  <link name="loop_a"/>
  <link name="loop_b"/>
  <joint name="shoulder_joint" type="revolute">
    <parent link="base_link"/>
    <child link="upper_arm"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="10" velocity="1"/>
  </joint>
  <joint name="a_to_b" type="fixed">
    <parent link="loop_a"/>
    <child link="loop_b"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/>
    </joint>
  <joint name="b_to_a" type="fixed">
    <parent link="loop_b"/>
    <child link="loop_a"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/>
    </joint>
</robot>
