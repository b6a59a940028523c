<?xml version="1.0"?>
<!-- SCHUNK modular arm, joints 4 and 6 locked (4-DOF redundant)
     Source: Table 1 of 'Research on Human-Redundant Robot Interaction and Configuration Optimization'; l1 = l2 = l3 = 0.3 m, l4 = 0.2 m -->
<!-- Written by dragteach from its kinematic model: every joint moves about (or along) the z axis of its frame; the dragteach elements hold what URDF has no place for. -->
<robot name="SCHUNK modular arm, joints 4 and 6 locked (4-DOF redundant)" xmlns:dragteach="urn:dragteach:urdf:1">
  <link name="base_link">
    <visual>
      <origin xyz="0 0 0.15" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.022" length="0.3"/>
      </geometry>
      <material name="base_link_0">
        <color rgba="0.62 0.64 0.68 1"/>
      </material>
    </visual>
  </link>
  <joint name="q1" type="revolute">
    <origin xyz="0 0 0.3" rpy="0 0 0"/>
    <parent link="base_link"/>
    <child link="link1"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="0" velocity="2"/>
  </joint>
  <link name="link1">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.0352" length="0.0792"/>
      </geometry>
      <material name="link1_0">
        <color rgba="0.95 0.55 0.15 1"/>
      </material>
    </visual>
  </link>
  <joint name="q2" type="revolute">
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
    <parent link="link1"/>
    <child link="link2"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.5707963267948966" upper="1.5707963267948966" effort="0" velocity="2"/>
  </joint>
  <link name="link2">
    <visual>
      <origin xyz="0.15 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry>
        <cylinder radius="0.022" length="0.3"/>
      </geometry>
      <material name="link2_0">
        <color rgba="0.62 0.64 0.68 1"/>
      </material>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.0352" length="0.0792"/>
      </geometry>
      <material name="link2_1">
        <color rgba="0.95 0.55 0.15 1"/>
      </material>
    </visual>
  </link>
  <joint name="q3" type="revolute">
    <origin xyz="0.3 0 0" rpy="0 0 0"/>
    <parent link="link2"/>
    <child link="link3"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.5707963267948966" upper="1.5707963267948966" effort="0" velocity="2"/>
  </joint>
  <link name="link3">
    <visual>
      <origin xyz="0.15 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry>
        <cylinder radius="0.022" length="0.3"/>
      </geometry>
      <material name="link3_0">
        <color rgba="0.62 0.64 0.68 1"/>
      </material>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.0352" length="0.0792"/>
      </geometry>
      <material name="link3_1">
        <color rgba="0.95 0.55 0.15 1"/>
      </material>
    </visual>
  </link>
  <joint name="q4" type="revolute">
    <origin xyz="0.3 0 0" rpy="0 0 0"/>
    <parent link="link3"/>
    <child link="link4"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="0" velocity="2"/>
  </joint>
  <link name="link4">
    <visual>
      <origin xyz="0.1 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry>
        <cylinder radius="0.022" length="0.2"/>
      </geometry>
      <material name="link4_0">
        <color rgba="0.62 0.64 0.68 1"/>
      </material>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.0352" length="0.0792"/>
      </geometry>
      <material name="link4_1">
        <color rgba="0.95 0.55 0.15 1"/>
      </material>
    </visual>
  </link>
  <joint name="tool_joint" type="fixed">
    <origin xyz="0.2 0 0" rpy="0 0 0"/>
    <parent link="link4"/>
    <child link="tool"/>
  </joint>
  <link name="tool"/>
  <dragteach:limits joint="q1" max_acceleration="10" max_jerk="100"/>
  <dragteach:limits joint="q2" max_acceleration="10" max_jerk="100"/>
  <dragteach:limits joint="q3" max_acceleration="10" max_jerk="100"/>
  <dragteach:limits joint="q4" max_acceleration="10" max_jerk="100"/>
  <dragteach:tool link="tool"/>
  <dragteach:home q="0 0.8 -0.5 -1.2"/>
</robot>
