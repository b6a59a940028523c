<?xml version="1.0"?>
<!-- SCHUNK modular arm with all six joints free (6-DOF).

     Source: "Research on Human-Redundant Robot Interaction and Configuration Optimization",
     section 2.1 and Table 1. The paper's 4-DOF arm (assets/robots/schunk_4dof.json) is this
     arm with joints 4 and 6 locked at zero, "regarded as connecting rods": joints 1, 2, 3 and 5
     are the paper's q1, q2, q3 and q4, and the lengths are the paper's, l1 = l2 = l3 = 0.3 m,
     l4 = 0.2 m. Joints 4 and 6 roll about the forearm and about the last link; the paper's
     planar chain stays planar only when they are at zero, which is what locking them means.
     Where along its link a roll joint sits does not change where the tool goes; they are
     placed at the elbow and at the wrist, as on SCHUNK's two-axis arm modules.

     Limits: q1 and the wrist pitch in [-pi, pi], q2 and q3 in [-pi/2, pi/2] (the paper's
     eq. 27-29); the paper gives none for the two rolls: [-pi, pi]. Speeds and accelerations
     as in schunk_4dof.json. At q = 0 the arm is stretched along x at the shoulder's height. -->
<robot name="SCHUNK modular arm, all six joints free (6-DOF)" xmlns:dragteach="urn:dragteach:urdf:1">
  <link name="base_link">
    <visual>
      <origin xyz="0 0 0.14" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.28"/></geometry>
      <material name="base_grey"><color rgba="0.35 0.37 0.4 1"/></material>
    </visual>
  </link>
  <joint name="joint1" type="revolute">
    <origin xyz="0 0 0.3" rpy="0 0 0"/>
    <parent link="base_link"/>
    <child link="link1"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="0" velocity="2"/>
  </joint>
  <link name="link1">
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.06" length="0.13"/></geometry>
      <material name="module_blue"><color rgba="0.2 0.35 0.6 1"/></material>
    </visual>
  </link>
  <joint name="joint2" type="revolute">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="link1"/>
    <child link="link2"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-1.5707963267948966" upper="1.5707963267948966" effort="0" velocity="2"/>
  </joint>
  <link name="link2">
    <visual>
      <origin xyz="0.15 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.04" length="0.3"/></geometry>
      <material name="tube_grey"><color rgba="0.75 0.76 0.78 1"/></material>
    </visual>
  </link>
  <joint name="joint3" type="revolute">
    <origin xyz="0.3 0 0" rpy="0 0 0"/>
    <parent link="link2"/>
    <child link="link3"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-1.5707963267948966" upper="1.5707963267948966" effort="0" velocity="2"/>
  </joint>
  <link name="link3">
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.05" length="0.11"/></geometry>
      <material name="module_blue"><color rgba="0.2 0.35 0.6 1"/></material>
    </visual>
  </link>
  <joint name="joint4" type="revolute">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="link3"/>
    <child link="link4"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="0" velocity="2"/>
  </joint>
  <link name="link4">
    <visual>
      <origin xyz="0.15 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.035" length="0.3"/></geometry>
      <material name="tube_grey"><color rgba="0.75 0.76 0.78 1"/></material>
    </visual>
  </link>
  <joint name="joint5" type="revolute">
    <origin xyz="0.3 0 0" rpy="0 0 0"/>
    <parent link="link4"/>
    <child link="link5"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="0" velocity="2"/>
  </joint>
  <link name="link5">
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.045" length="0.1"/></geometry>
      <material name="module_blue"><color rgba="0.2 0.35 0.6 1"/></material>
    </visual>
  </link>
  <joint name="joint6" type="revolute">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="link5"/>
    <child link="link6"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="0" velocity="2"/>
  </joint>
  <link name="link6">
    <visual>
      <origin xyz="0.1 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.03" length="0.2"/></geometry>
      <material name="tube_grey"><color rgba="0.75 0.76 0.78 1"/></material>
    </visual>
  </link>
  <joint name="tool_joint" type="fixed">
    <origin xyz="0.2 0 0" rpy="0 0 0"/>
    <parent link="link6"/>
    <child link="tool"/>
  </joint>
  <link name="tool">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.02"/></geometry>
      <material name="tool_orange"><color rgba="0.95 0.55 0.15 1"/></material>
    </visual>
  </link>
  <dragteach:limits joint="joint1" max_acceleration="10"/>
  <dragteach:limits joint="joint2" max_acceleration="10"/>
  <dragteach:limits joint="joint3" max_acceleration="10"/>
  <dragteach:limits joint="joint4" max_acceleration="10"/>
  <dragteach:limits joint="joint5" max_acceleration="10"/>
  <dragteach:limits joint="joint6" max_acceleration="10"/>
  <dragteach:tool link="tool"/>
  <!-- The paper arm's home pose, the rolls at zero. -->
  <dragteach:home q="0 0.8 -0.5 0 -1.2 0"/>
</robot>
