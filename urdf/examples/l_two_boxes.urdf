<?xml version="1.0"?>
<!-- An L-shaped payload made of two box links: the bar (link payload, 0.6 x 0.2 x 0.02 m,
     0.2 kg) and the leg (0.4 x 0.2 x 0.02 m along its own x, 0.15 kg), fixed to the bar's end
     with a 90 degree yaw so that it points along +y. Drones 1 and 2 sit on the bar, drone 3 on
     the leg (its mount's parent is the link leg, with the opposite yaw, so its axes are B's).
     Written by hand (docs/urdf.md). -->
<robot name="l_two_boxes">
  <link name="payload">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.2"/>
      <inertia ixx="0.000673333333333333" ixy="0" ixz="0" iyy="0.00600666666666667" iyz="0" izz="0.00666666666666667"/>
    </inertial>
    <visual>
      <geometry><box size="0.6 0.2 0.02"/></geometry>
      <material name="bar"><color rgba="0.85 0.55 0.2 1"/></material>
    </visual>
  </link>

  <joint name="leg_joint" type="fixed">
    <parent link="payload"/>
    <child link="leg"/>
    <origin xyz="-0.2 0.1 0" rpy="0 0 1.5707963267948966"/>
  </joint>
  <link name="leg">
    <inertial>
      <!-- the leg's centre, 0.2 m along its own x from the joint -->
      <origin xyz="0.2 0 0" rpy="0 0 0"/>
      <mass value="0.15"/>
      <inertia ixx="0.000505" ixy="0" ixz="0" iyy="0.002005" iyz="0" izz="0.0025"/>
    </inertial>
    <visual>
      <origin xyz="0.2 0 0" rpy="0 0 0"/>
      <geometry><box size="0.4 0.2 0.02"/></geometry>
      <material name="leg"><color rgba="0.75 0.45 0.15 1"/></material>
    </visual>
  </link>

  <!-- drone 1 -->
  <joint name="drone_1_mount" type="fixed">
    <parent link="payload"/>
    <child link="drone_1"/>
    <origin xyz="0.25 0 0" rpy="0 0 0"/>
  </joint>
  <link name="drone_1">
    <inertial>
      <mass value="1.0"/>
      <inertia ixx="0.0078" ixy="0" ixz="0" iyy="0.0078" iyz="0" izz="0.01476"/>
    </inertial>
    <visual>
      <geometry>
        <mesh filename="package://example-robot-data/robots/hector_description/meshes/quadrotor/quadrotor_base.dae" scale="0.387 0.387 0.387"/>
      </geometry>
    </visual>
  </link>
  <joint name="drone_1_ft_joint" type="fixed">
    <parent link="drone_1"/>
    <child link="drone_1_ft"/>
  </joint>
  <link name="drone_1_ft"/>
  <joint name="drone_1_rotor_1_joint" type="fixed">
    <parent link="drone_1"/><child link="drone_1_rotor_1"/>
    <origin xyz="0.12 0 0"/><axis xyz="0 0 -1"/>
  </joint>
  <link name="drone_1_rotor_1"/>
  <joint name="drone_1_rotor_2_joint" type="fixed">
    <parent link="drone_1"/><child link="drone_1_rotor_2"/>
    <origin xyz="0 0.12 0"/><axis xyz="0 0 1"/>
  </joint>
  <link name="drone_1_rotor_2"/>
  <joint name="drone_1_rotor_3_joint" type="fixed">
    <parent link="drone_1"/><child link="drone_1_rotor_3"/>
    <origin xyz="-0.12 0 0"/><axis xyz="0 0 -1"/>
  </joint>
  <link name="drone_1_rotor_3"/>
  <joint name="drone_1_rotor_4_joint" type="fixed">
    <parent link="drone_1"/><child link="drone_1_rotor_4"/>
    <origin xyz="0 -0.12 0"/><axis xyz="0 0 1"/>
  </joint>
  <link name="drone_1_rotor_4"/>

  <!-- drone 2 -->
  <joint name="drone_2_mount" type="fixed">
    <parent link="payload"/>
    <child link="drone_2"/>
    <origin xyz="-0.25 -0.05 0" rpy="0 0 0"/>
  </joint>
  <link name="drone_2">
    <inertial>
      <mass value="1.0"/>
      <inertia ixx="0.0078" ixy="0" ixz="0" iyy="0.0078" iyz="0" izz="0.01476"/>
    </inertial>
    <visual>
      <geometry>
        <mesh filename="package://example-robot-data/robots/hector_description/meshes/quadrotor/quadrotor_base.dae" scale="0.387 0.387 0.387"/>
      </geometry>
    </visual>
  </link>
  <joint name="drone_2_ft_joint" type="fixed">
    <parent link="drone_2"/>
    <child link="drone_2_ft"/>
  </joint>
  <link name="drone_2_ft"/>
  <joint name="drone_2_rotor_1_joint" type="fixed">
    <parent link="drone_2"/><child link="drone_2_rotor_1"/>
    <origin xyz="0.12 0 0"/><axis xyz="0 0 -1"/>
  </joint>
  <link name="drone_2_rotor_1"/>
  <joint name="drone_2_rotor_2_joint" type="fixed">
    <parent link="drone_2"/><child link="drone_2_rotor_2"/>
    <origin xyz="0 0.12 0"/><axis xyz="0 0 1"/>
  </joint>
  <link name="drone_2_rotor_2"/>
  <joint name="drone_2_rotor_3_joint" type="fixed">
    <parent link="drone_2"/><child link="drone_2_rotor_3"/>
    <origin xyz="-0.12 0 0"/><axis xyz="0 0 -1"/>
  </joint>
  <link name="drone_2_rotor_3"/>
  <joint name="drone_2_rotor_4_joint" type="fixed">
    <parent link="drone_2"/><child link="drone_2_rotor_4"/>
    <origin xyz="0 -0.12 0"/><axis xyz="0 0 1"/>
  </joint>
  <link name="drone_2_rotor_4"/>

  <!-- drone 3 -->
  <joint name="drone_3_mount" type="fixed">
    <parent link="leg"/>
    <child link="drone_3"/>
    <origin xyz="0.35 0 0" rpy="0 0 -1.5707963267948966"/>
  </joint>
  <link name="drone_3">
    <inertial>
      <mass value="1.0"/>
      <inertia ixx="0.0078" ixy="0" ixz="0" iyy="0.0078" iyz="0" izz="0.01476"/>
    </inertial>
    <visual>
      <geometry>
        <mesh filename="package://example-robot-data/robots/hector_description/meshes/quadrotor/quadrotor_base.dae" scale="0.387 0.387 0.387"/>
      </geometry>
    </visual>
  </link>
  <joint name="drone_3_ft_joint" type="fixed">
    <parent link="drone_3"/>
    <child link="drone_3_ft"/>
  </joint>
  <link name="drone_3_ft"/>
  <joint name="drone_3_rotor_1_joint" type="fixed">
    <parent link="drone_3"/><child link="drone_3_rotor_1"/>
    <origin xyz="0.12 0 0"/><axis xyz="0 0 -1"/>
  </joint>
  <link name="drone_3_rotor_1"/>
  <joint name="drone_3_rotor_2_joint" type="fixed">
    <parent link="drone_3"/><child link="drone_3_rotor_2"/>
    <origin xyz="0 0.12 0"/><axis xyz="0 0 1"/>
  </joint>
  <link name="drone_3_rotor_2"/>
  <joint name="drone_3_rotor_3_joint" type="fixed">
    <parent link="drone_3"/><child link="drone_3_rotor_3"/>
    <origin xyz="-0.12 0 0"/><axis xyz="0 0 -1"/>
  </joint>
  <link name="drone_3_rotor_3"/>
  <joint name="drone_3_rotor_4_joint" type="fixed">
    <parent link="drone_3"/><child link="drone_3_rotor_4"/>
    <origin xyz="0 -0.12 0"/><axis xyz="0 0 1"/>
  </joint>
  <link name="drone_3_rotor_4"/>
</robot>
