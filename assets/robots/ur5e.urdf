<?xml version="1.0"?>
<!-- Universal Robots UR5e (6-DOF), written from the maker's kinematic parameters.

     Source of the numbers: Universal Robots, "DH parameters for calculations of kinematics
     and dynamics" (support article on universal-robots.com), the UR5e row, in standard
     (distal) Denavit-Hartenberg form, metres and radians:
       joint  d        a        alpha
       1      0.1625   0        pi/2
       2      0       -0.425    0
       3      0       -0.3922   0
       4      0.1333   0        pi/2
       5      0.0997   0       -pi/2
       6      0.0996   0        0
     A standard D-H row is Rot_z(q) Trans_z(d) Trans_x(a) Rot_x(alpha), so the origin of joint
     i + 1 in the frame of link i is xyz = "a_i 0 d_i", rpy = "alpha_i 0 0", and tool0 (the
     tool flange) sits at row 6's d. The base frame is the D-H frame 0 (z up along the base
     joint), which is turned by pi about z from the base_link of Universal Robots' own ROS
     description.

     Limits: +-360 degrees on every joint and 180 degrees/s (UR5e technical specifications,
     e-Series); the elbow kept to +-180 degrees and the joint torques (150 N m for the base,
     shoulder and elbow, 28 N m for the wrists) as in Universal Robots' ROS description
     (ur5e joint_limits.yaml). No acceleration limits are published: dragteach's default
     applies (the speed limit reached in 0.2 s). Links are drawn as cylinders, not the maker's
     meshes. -->
<robot name="Universal Robots UR5e" xmlns:dragteach="urn:dragteach:urdf:1">
  <link name="base_link">
    <visual>
      <origin xyz="0 0 0.045" rpy="0 0 0"/>
      <geometry><cylinder radius="0.075" length="0.09"/></geometry>
      <material name="ur_grey"><color rgba="0.55 0.57 0.6 1"/></material>
    </visual>
  </link>
  <joint name="shoulder_pan_joint" type="revolute">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="base_link"/>
    <child link="shoulder_link"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="150" velocity="3.141592653589793"/>
  </joint>
  <link name="shoulder_link">
    <visual>
      <origin xyz="0 0 0.125" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.075"/></geometry>
      <material name="ur_blue"><color rgba="0.3 0.55 0.8 1"/></material>
    </visual>
  </link>
  <joint name="shoulder_lift_joint" type="revolute">
    <origin xyz="0 0 0.1625" rpy="1.5707963267948966 0 0"/>
    <parent link="shoulder_link"/>
    <child link="upper_arm_link"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="150" velocity="3.141592653589793"/>
  </joint>
  <link name="upper_arm_link">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.14"/></geometry>
      <material name="ur_blue"><color rgba="0.3 0.55 0.8 1"/></material>
    </visual>
    <visual>
      <origin xyz="-0.2125 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.045" length="0.425"/></geometry>
      <material name="ur_grey"><color rgba="0.55 0.57 0.6 1"/></material>
    </visual>
  </link>
  <joint name="elbow_joint" type="revolute">
    <origin xyz="-0.425 0 0" rpy="0 0 0"/>
    <parent link="upper_arm_link"/>
    <child link="forearm_link"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="150" velocity="3.141592653589793"/>
  </joint>
  <link name="forearm_link">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.12"/></geometry>
      <material name="ur_blue"><color rgba="0.3 0.55 0.8 1"/></material>
    </visual>
    <visual>
      <origin xyz="-0.1961 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.038" length="0.3922"/></geometry>
      <material name="ur_grey"><color rgba="0.55 0.57 0.6 1"/></material>
    </visual>
  </link>
  <joint name="wrist_1_joint" type="revolute">
    <origin xyz="-0.3922 0 0" rpy="0 0 0"/>
    <parent link="forearm_link"/>
    <child link="wrist_1_link"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28" velocity="3.141592653589793"/>
  </joint>
  <link name="wrist_1_link">
    <visual>
      <origin xyz="0 0 0.06665" rpy="0 0 0"/>
      <geometry><cylinder radius="0.038" length="0.1333"/></geometry>
      <material name="ur_blue"><color rgba="0.3 0.55 0.8 1"/></material>
    </visual>
  </link>
  <joint name="wrist_2_joint" type="revolute">
    <origin xyz="0 0 0.1333" rpy="1.5707963267948966 0 0"/>
    <parent link="wrist_1_link"/>
    <child link="wrist_2_link"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28" velocity="3.141592653589793"/>
  </joint>
  <link name="wrist_2_link">
    <visual>
      <origin xyz="0 0 0.04985" rpy="0 0 0"/>
      <geometry><cylinder radius="0.038" length="0.0997"/></geometry>
      <material name="ur_blue"><color rgba="0.3 0.55 0.8 1"/></material>
    </visual>
  </link>
  <joint name="wrist_3_joint" type="revolute">
    <origin xyz="0 0 0.0997" rpy="-1.5707963267948966 0 0"/>
    <parent link="wrist_2_link"/>
    <child link="wrist_3_link"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28" velocity="3.141592653589793"/>
  </joint>
  <link name="wrist_3_link">
    <visual>
      <origin xyz="0 0 0.0498" rpy="0 0 0"/>
      <geometry><cylinder radius="0.032" length="0.0996"/></geometry>
      <material name="ur_grey"><color rgba="0.55 0.57 0.6 1"/></material>
    </visual>
  </link>
  <joint name="flange_joint" type="fixed">
    <origin xyz="0 0 0.0996" rpy="0 0 0"/>
    <parent link="wrist_3_link"/>
    <child link="tool0"/>
  </joint>
  <link name="tool0"/>
  <dragteach:tool link="tool0"/>
  <!-- Upright, elbow up, the flange pointing down: away from every singularity. -->
  <dragteach:home q="0 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 -1.5707963267948966 0"/>
</robot>
