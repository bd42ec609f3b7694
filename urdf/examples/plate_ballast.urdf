<?xml version="1.0"?>
<!-- A payload of two links: a 0.6 x 0.4 x 0.01 m plate (0.3 kg, uniform) and a 0.15 kg ballast
     sphere (radius 0.02 m) fixed below it, off centre. Four 1 kg drones at the plate's corners,
     drone 2 yawed by 90 degrees. Written by hand (docs/urdf.md); twins: plate_ballast.urdf.xacro
     (xacro) and plate_ballast.xml (MJCF). -->
<robot name="plate_ballast">
  <link name="payload">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.3"/>
      <!-- uniform box: m (b^2 + c^2) / 12 about each axis -->
      <inertia ixx="0.0040025" ixy="0" ixz="0" iyy="0.0090025" iyz="0" izz="0.013"/>
    </inertial>
    <visual>
      <geometry><box size="0.6 0.4 0.01"/></geometry>
      <material name="plate"><color rgba="0.85 0.55 0.2 1"/></material>
    </visual>
  </link>

  <joint name="ballast_joint" type="fixed">
    <parent link="payload"/>
    <child link="ballast"/>
    <origin xyz="0.12 0.06 -0.02" rpy="0 0 0"/>
  </joint>
  <link name="ballast">
    <inertial>
      <mass value="0.15"/>
      <!-- solid sphere: 2 m r^2 / 5 -->
      <inertia ixx="2.4e-05" ixy="0" ixz="0" iyy="2.4e-05" iyz="0" izz="2.4e-05"/>
    </inertial>
    <visual>
      <geometry><sphere radius="0.02"/></geometry>
      <material name="ballast"><color rgba="0.3 0.3 0.35 1"/></material>
    </visual>
  </link>

  <!-- drone 1 -->
  <joint name="drone_1_mount" type="fixed">
    <parent link="payload"/>
    <child link="drone_1"/>
    <origin xyz="0.3 -0.2 0" rpy="0 0 0"/>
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

  <!-- drone 2, yawed by 90 degrees -->
  <joint name="drone_2_mount" type="fixed">
    <parent link="payload"/>
    <child link="drone_2"/>
    <origin xyz="0.3 0.2 0" rpy="0 0 1.5707963267948966"/>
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
    <parent link="payload"/>
    <child link="drone_3"/>
    <origin xyz="-0.3 0.2 0" rpy="0 0 0"/>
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

  <!-- drone 4 -->
  <joint name="drone_4_mount" type="fixed">
    <parent link="payload"/>
    <child link="drone_4"/>
    <origin xyz="-0.3 -0.2 0" rpy="0 0 0"/>
  </joint>
  <link name="drone_4">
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
  <joint name="drone_4_ft_joint" type="fixed">
    <parent link="drone_4"/>
    <child link="drone_4_ft"/>
  </joint>
  <link name="drone_4_ft"/>
  <joint name="drone_4_rotor_1_joint" type="fixed">
    <parent link="drone_4"/><child link="drone_4_rotor_1"/>
    <origin xyz="0.12 0 0"/><axis xyz="0 0 -1"/>
  </joint>
  <link name="drone_4_rotor_1"/>
  <joint name="drone_4_rotor_2_joint" type="fixed">
    <parent link="drone_4"/><child link="drone_4_rotor_2"/>
    <origin xyz="0 0.12 0"/><axis xyz="0 0 1"/>
  </joint>
  <link name="drone_4_rotor_2"/>
  <joint name="drone_4_rotor_3_joint" type="fixed">
    <parent link="drone_4"/><child link="drone_4_rotor_3"/>
    <origin xyz="-0.12 0 0"/><axis xyz="0 0 -1"/>
  </joint>
  <link name="drone_4_rotor_3"/>
  <joint name="drone_4_rotor_4_joint" type="fixed">
    <parent link="drone_4"/><child link="drone_4_rotor_4"/>
    <origin xyz="0 -0.12 0"/><axis xyz="0 0 1"/>
  </joint>
  <link name="drone_4_rotor_4"/>
</robot>
