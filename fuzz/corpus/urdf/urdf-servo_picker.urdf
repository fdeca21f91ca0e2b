<?xml version="1.0"?>
<!-- =================================================================================== -->
<!-- |    servo_picker: a test fixture of servo-robot, written for servo25d in the      | -->
<!-- |    style of a ROS description package (as xacro would have expanded it).         | -->
<!-- |    A 4-DOF picker (turret, lift, telescopic boom, continuous wrist) with a        | -->
<!-- |    parallel gripper whose right finger mimics the left, a camera frame, meshes    | -->
<!-- |    under package:// (COLLADA, ASCII and binary STL) and a relative OBJ.          | -->
<!-- =================================================================================== -->
<robot name="servo_picker" xmlns:xacro="http://www.ros.org/wiki/xacro">

  <material name="picker_grey">
    <color rgba="0.5 0.5 0.5 1.0"/>
  </material>
  <material name="picker_orange">
    <color rgba="1.0 0.45 0.0 1.0"/>
  </material>

  <link name="world"/>

  <joint name="world_joint" type="fixed">
    <parent link="world"/>
    <child link="base_link"/>
    <origin xyz="0.1 -0.2 0.05" rpy="0.0 0.0 0.3"/>
  </joint>

  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.025" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.0014833" ixy="0.0" ixz="0.0" iyy="0.0020833" iyz="0.0" izz="0.0027333"/>
    </inertial>
    <visual name="base_visual">
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry>
        <mesh filename="package://servo_picker_description/meshes/visual/base.dae"/>
      </geometry>
      <material name="picker_grey"/>
    </visual>
    <collision name="base_collision">
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry>
        <mesh filename="package://servo_picker_description/meshes/collision/base.stl"/>
      </geometry>
    </collision>
  </link>

  <joint name="turret_joint" type="revolute">
    <parent link="base_link"/>
    <child link="turret_link"/>
    <origin xyz="0 0 0.05" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0" upper="3.0" effort="40.0" velocity="2.0"/>
    <dynamics damping="0.5" friction="0.1"/>
    <safety_controller soft_lower_limit="-2.9" soft_upper_limit="2.9" k_position="20" k_velocity="10"/>
  </joint>

  <link name="turret_link">
    <inertial>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.00225" ixy="0" ixz="0" iyy="0.00225" iyz="0" izz="0.0012"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.04" length="0.1"/>
      </geometry>
      <material name="turret_inline">
        <color rgba="0.1 0.2 0.3 1.0"/>
      </material>
    </visual>
    <collision>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry>
        <capsule radius="0.04" length="0.02"/>
      </geometry>
    </collision>
  </link>

  <joint name="lift_joint" type="revolute">
    <parent link="turret_link"/>
    <child link="boom_link"/>
    <origin xyz="0 0 0.1" rpy="0.1 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.5" upper="1.5" effort="60.0" velocity="1.5"/>
    <dynamics damping="1.25"/>
  </joint>

  <link name="boom_link">
    <inertial>
      <origin xyz="0.15 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.0002" ixy="0" ixz="0" iyy="0.0076" iyz="0" izz="0.0076"/>
    </inertial>
    <visual>
      <origin xyz="0.15 0 0" rpy="0 0 0"/>
      <geometry>
        <box size="0.3 0.04 0.04"/>
      </geometry>
      <material name="boom_decal">
        <texture filename="package://servo_picker_description/materials/textures/boom_decal.png"/>
      </material>
    </visual>
    <collision>
      <origin xyz="0.15 0 0" rpy="0 0 0"/>
      <geometry>
        <box size="0.3 0.04 0.04"/>
      </geometry>
    </collision>
  </link>

  <joint name="extend_joint" type="prismatic">
    <parent link="boom_link"/>
    <child link="slider_link"/>
    <origin xyz="0.3 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0.0" upper="0.2" effort="100.0" velocity="0.25"/>
  </joint>

  <link name="slider_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.4"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.0001" iyz="0" izz="0.0001"/>
    </inertial>
    <visual>
      <geometry>
        <sphere radius="0.03"/>
      </geometry>
      <material name="picker_orange"/>
    </visual>
    <collision>
      <geometry>
        <sphere radius="0.03"/>
      </geometry>
    </collision>
  </link>

  <!-- a fixed joint between two actuated ones: folded into wrist_joint's origin -->
  <joint name="wrist_mount_joint" type="fixed">
    <parent link="slider_link"/>
    <child link="wrist_mount_link"/>
    <origin xyz="0.05 0 0" rpy="0 1.5707963267948966 0"/>
  </joint>

  <link name="wrist_mount_link"/>

  <joint name="wrist_joint" type="continuous">
    <parent link="wrist_mount_link"/>
    <child link="wrist_link"/>
    <origin xyz="0 0 0.01" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="5.0" velocity="4.0"/>
  </joint>

  <link name="wrist_link">
    <inertial>
      <origin xyz="0 0 0.015" rpy="0 0 0"/>
      <mass value="0.2"/>
      <inertia ixx="0.00004" ixy="0" ixz="0" iyy="0.00004" iyz="0" izz="0.00005"/>
    </inertial>
    <visual>
      <geometry>
        <mesh filename="../meshes/visual/wrist.obj"/>
      </geometry>
      <material name="picker_grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.015" rpy="0 0 0"/>
      <geometry>
        <box size="0.04 0.04 0.03"/>
      </geometry>
    </collision>
  </link>

  <joint name="flange_joint" type="fixed">
    <parent link="wrist_link"/>
    <child link="flange"/>
    <origin xyz="0 0 0.03" rpy="0 0 0"/>
  </joint>

  <link name="flange"/>

  <joint name="tool0_joint" type="fixed">
    <parent link="flange"/>
    <child link="tool0"/>
    <origin xyz="0 0 0.08" rpy="0 0 -0.7853981633974483"/>
  </joint>

  <link name="tool0"/>

  <!-- gripper -->
  <joint name="gripper_mount_joint" type="fixed">
    <parent link="flange"/>
    <child link="gripper_base"/>
    <origin xyz="0 0 0.01" rpy="0 0 0"/>
  </joint>

  <link name="gripper_base">
    <inertial>
      <origin xyz="0 0 0.01" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.0001" iyz="0" izz="0.00015"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.01" rpy="0 0 0"/>
      <geometry>
        <box size="0.06 0.1 0.02"/>
      </geometry>
      <material name="picker_grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.01" rpy="0 0 0"/>
      <geometry>
        <box size="0.06 0.1 0.02"/>
      </geometry>
    </collision>
  </link>

  <joint name="finger_left_joint" type="prismatic">
    <parent link="gripper_base"/>
    <child link="finger_left"/>
    <origin xyz="0 0.01 0.02" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0.0" upper="0.04" effort="20.0" velocity="0.1"/>
    <dynamics damping="2.0" friction="0.5"/>
  </joint>

  <link name="finger_left">
    <inertial>
      <origin xyz="0 0 0.02" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="0.0000083" ixy="0" ixz="0" iyy="0.0000071" iyz="0" izz="0.0000021"/>
    </inertial>
    <visual>
      <geometry>
        <mesh filename="package://servo_picker_description/meshes/visual/finger.stl" scale="0.001 0.001 0.001"/>
      </geometry>
      <material name="picker_orange"/>
    </visual>
    <collision>
      <geometry>
        <mesh filename="package://servo_picker_description/meshes/visual/finger.stl" scale="0.001 0.001 0.001"/>
      </geometry>
    </collision>
  </link>

  <joint name="finger_right_joint" type="prismatic">
    <parent link="gripper_base"/>
    <child link="finger_right"/>
    <origin xyz="0 -0.01 0.02" rpy="0 0 3.141592653589793"/>
    <axis xyz="0 1 0"/>
    <limit lower="0.0" upper="0.04" effort="20.0" velocity="0.1"/>
    <mimic joint="finger_left_joint" multiplier="1.0" offset="0.0"/>
  </joint>

  <link name="finger_right">
    <inertial>
      <origin xyz="0 0 0.02" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="0.0000083" ixy="0" ixz="0" iyy="0.0000071" iyz="0" izz="0.0000021"/>
    </inertial>
    <visual>
      <geometry>
        <mesh filename="package://servo_picker_description/meshes/visual/finger.stl" scale="0.001 0.001 0.001"/>
      </geometry>
      <material name="picker_orange"/>
    </visual>
    <collision>
      <geometry>
        <mesh filename="package://servo_picker_description/meshes/visual/finger.stl" scale="0.001 0.001 0.001"/>
      </geometry>
    </collision>
  </link>

  <!-- camera optical frame on the boom -->
  <joint name="camera_joint" type="fixed">
    <parent link="boom_link"/>
    <child link="camera_link"/>
    <origin xyz="0.1 0 0.03" rpy="-1.5707963267948966 0 -1.5707963267948966"/>
  </joint>

  <link name="camera_link"/>

  <!-- simulator and controller configuration: ignored by servo-robot -->
  <gazebo reference="boom_link">
    <material>Gazebo/Orange</material>
    <mu1>0.2</mu1>
  </gazebo>
  <gazebo reference="camera_link">
    <sensor type="camera" name="boom_camera">
      <update_rate>30.0</update_rate>
      <camera name="boom">
        <horizontal_fov>1.047</horizontal_fov>
        <image><width>640</width><height>480</height><format>R8G8B8</format></image>
      </camera>
      <plugin name="camera_controller" filename="libgazebo_ros_camera.so">
        <cameraName>picker/boom_camera</cameraName>
      </plugin>
    </sensor>
  </gazebo>
  <gazebo>
    <plugin name="gazebo_ros_control" filename="libgazebo_ros_control.so">
      <robotNamespace>/servo_picker</robotNamespace>
    </plugin>
  </gazebo>

  <transmission name="turret_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="turret_joint">
      <hardwareInterface>hardware_interface/PositionJointInterface</hardwareInterface>
    </joint>
    <actuator name="turret_motor">
      <hardwareInterface>hardware_interface/PositionJointInterface</hardwareInterface>
      <mechanicalReduction>50</mechanicalReduction>
    </actuator>
  </transmission>
  <transmission name="finger_left_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="finger_left_joint">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="finger_motor">
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>
</robot>
