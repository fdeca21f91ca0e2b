<?xml version="1.0"?>
<!-- servo-robot broken fixture: the <joint> element of elbow_joint is never closed -->
<robot name="broken">
  <link name="base_link"/>
  <link name="forearm"/>
  <joint name="elbow_joint" type="fixed">
    <parent link="base_link"/>
    <child link="forearm"/>
</robot>
