<?xml version="1.0"?>
<!-- Franka Emika Panda (7-DOF), written from the maker's kinematic parameters.

     Source of the numbers: Franka Emika, Franka Control Interface (FCI) documentation,
     "Robot and interface specifications": the Denavit-Hartenberg parameters in Craig's
     (modified) convention, and the limits in joint space. Metres and radians:
       joint   a        d       alpha
       1       0        0.333   0
       2       0        0      -pi/2
       3       0        0.316   pi/2
       4       0.0825   0       pi/2
       5      -0.0825   0.384  -pi/2
       6       0        0       pi/2
       7       0.088    0       pi/2
       flange  0        0.107   0
     A modified D-H row is Rot_x(alpha) Trans_x(a) Rot_z(q) Trans_z(d), so the origin of
     joint i in the frame of link i - 1 is xyz = "a  -d sin(alpha)  d cos(alpha)",
     rpy = "alpha 0 0".
       q_min   (-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973) rad
       q_max   ( 2.8973,  1.7628,  2.8973, -0.0698,  2.8973,  3.7525,  2.8973) rad
       dq_max  ( 2.1750,  2.1750,  2.1750,  2.1750,  2.6100,  2.6100,  2.6100) rad/s
       ddq_max ( 15,      7.5,     10,      12.5,    15,      20,      20    ) rad/s^2
       tau_max ( 87,      87,      87,      87,      12,      12,      12    ) N m
     The tool point is the flange (panda_link8), without a hand. Links are drawn as
     cylinders, not the maker's meshes. -->
<robot name="Franka Emika Panda" xmlns:dragteach="urn:dragteach:urdf:1">
  <link name="panda_link0">
    <visual>
      <origin xyz="0 0 0.07" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.14"/></geometry>
      <material name="panda_white"><color rgba="0.92 0.92 0.92 1"/></material>
    </visual>
  </link>
  <joint name="panda_joint1" type="revolute">
    <origin xyz="0 0 0.333" rpy="0 0 0"/>
    <parent link="panda_link0"/>
    <child link="panda_link1"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="87" velocity="2.175"/>
  </joint>
  <link name="panda_link1">
    <visual>
      <origin xyz="0 0 -0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.19"/></geometry>
      <material name="panda_white"><color rgba="0.92 0.92 0.92 1"/></material>
    </visual>
  </link>
  <joint name="panda_joint2" type="revolute">
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
    <parent link="panda_link1"/>
    <child link="panda_link2"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.7628" upper="1.7628" effort="87" velocity="2.175"/>
  </joint>
  <link name="panda_link2">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.12"/></geometry>
      <material name="panda_white"><color rgba="0.92 0.92 0.92 1"/></material>
    </visual>
    <visual>
      <origin xyz="0 -0.158 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.055" length="0.2"/></geometry>
      <material name="panda_white"><color rgba="0.92 0.92 0.92 1"/></material>
    </visual>
  </link>
  <joint name="panda_joint3" type="revolute">
    <origin xyz="0 -0.316 0" rpy="1.5707963267948966 0 0"/>
    <parent link="panda_link2"/>
    <child link="panda_link3"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="87" velocity="2.175"/>
  </joint>
  <link name="panda_link3">
    <visual>
      <origin xyz="0 0 -0.06" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.12"/></geometry>
      <material name="panda_white"><color rgba="0.92 0.92 0.92 1"/></material>
    </visual>
    <visual>
      <origin xyz="0.04125 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.05" length="0.0825"/></geometry>
      <material name="panda_white"><color rgba="0.92 0.92 0.92 1"/></material>
    </visual>
  </link>
  <joint name="panda_joint4" type="revolute">
    <origin xyz="0.0825 0 0" rpy="1.5707963267948966 0 0"/>
    <parent link="panda_link3"/>
    <child link="panda_link4"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0718" upper="-0.0698" effort="87" velocity="2.175"/>
  </joint>
  <link name="panda_link4">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.12"/></geometry>
      <material name="panda_dark"><color rgba="0.25 0.25 0.27 1"/></material>
    </visual>
    <visual>
      <origin xyz="-0.04125 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.05" length="0.0825"/></geometry>
      <material name="panda_white"><color rgba="0.92 0.92 0.92 1"/></material>
    </visual>
    <visual>
      <origin xyz="-0.0825 0.192 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.05" length="0.3"/></geometry>
      <material name="panda_white"><color rgba="0.92 0.92 0.92 1"/></material>
    </visual>
  </link>
  <joint name="panda_joint5" type="revolute">
    <origin xyz="-0.0825 0.384 0" rpy="-1.5707963267948966 0 0"/>
    <parent link="panda_link4"/>
    <child link="panda_link5"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="12" velocity="2.61"/>
  </joint>
  <link name="panda_link5">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.1"/></geometry>
      <material name="panda_white"><color rgba="0.92 0.92 0.92 1"/></material>
    </visual>
  </link>
  <joint name="panda_joint6" type="revolute">
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
    <parent link="panda_link5"/>
    <child link="panda_link6"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.0175" upper="3.7525" effort="12" velocity="2.61"/>
  </joint>
  <link name="panda_link6">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.1"/></geometry>
      <material name="panda_dark"><color rgba="0.25 0.25 0.27 1"/></material>
    </visual>
    <visual>
      <origin xyz="0.044 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.045" length="0.088"/></geometry>
      <material name="panda_white"><color rgba="0.92 0.92 0.92 1"/></material>
    </visual>
  </link>
  <joint name="panda_joint7" type="revolute">
    <origin xyz="0.088 0 0" rpy="1.5707963267948966 0 0"/>
    <parent link="panda_link6"/>
    <child link="panda_link7"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="12" velocity="2.61"/>
  </joint>
  <link name="panda_link7">
    <visual>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.1"/></geometry>
      <material name="panda_white"><color rgba="0.92 0.92 0.92 1"/></material>
    </visual>
  </link>
  <joint name="panda_joint8" type="fixed">
    <origin xyz="0 0 0.107" rpy="0 0 0"/>
    <parent link="panda_link7"/>
    <child link="panda_link8"/>
  </joint>
  <link name="panda_link8">
    <visual>
      <origin xyz="0 0 -0.005" rpy="0 0 0"/>
      <geometry><cylinder radius="0.032" length="0.01"/></geometry>
      <material name="panda_dark"><color rgba="0.25 0.25 0.27 1"/></material>
    </visual>
  </link>
  <dragteach:limits joint="panda_joint1" max_acceleration="15"/>
  <dragteach:limits joint="panda_joint2" max_acceleration="7.5"/>
  <dragteach:limits joint="panda_joint3" max_acceleration="10"/>
  <dragteach:limits joint="panda_joint4" max_acceleration="12.5"/>
  <dragteach:limits joint="panda_joint5" max_acceleration="15"/>
  <dragteach:limits joint="panda_joint6" max_acceleration="20"/>
  <dragteach:limits joint="panda_joint7" max_acceleration="20"/>
  <dragteach:tool link="panda_link8"/>
  <!-- Franka's "ready" pose. -->
  <dragteach:home q="0 -0.7853981633974483 0 -2.356194490192345 0 1.5707963267948966 0.7853981633974483"/>
</robot>
