<?xml version="1.0"?>
<!-- A payload with a three-level chain of fixed links hanging below a 0.5 x 0.5 x 0.01 m plate
     (0.15 kg): payload -> link_a (0.05 kg) -> link_b (0.04 kg, products of inertia, a rotated
     <inertial>) -> link_c (a 0.06 kg point mass). Each joint turns about another axis, so every
     placement composes rotations. Three drones on the plate. Written by hand (docs/urdf.md). -->
<robot name="chain_3">
  <link name="payload">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.15"/>
      <inertia ixx="0.00312625" ixy="0" ixz="0" iyy="0.00312625" iyz="0" izz="0.00625"/>
    </inertial>
    <visual>
      <geometry><box size="0.5 0.5 0.01"/></geometry>
      <material name="plate"><color rgba="0.85 0.55 0.2 1"/></material>
    </visual>
  </link>

  <joint name="a_joint" type="fixed">
    <parent link="payload"/>
    <child link="link_a"/>
    <origin xyz="0.1 0 -0.05" rpy="0 0 0.5"/>
  </joint>
  <link name="link_a">
    <inertial>
      <origin xyz="0.01 0 0" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="1e-05" ixy="0" ixz="0" iyy="2e-05" iyz="0" izz="3e-05"/>
    </inertial>
    <visual>
      <geometry><cylinder radius="0.01" length="0.05"/></geometry>
    </visual>
  </link>

  <joint name="b_joint" type="fixed">
    <parent link="link_a"/>
    <child link="link_b"/>
    <origin xyz="0 0.05 -0.03" rpy="0.3 0 0"/>
  </joint>
  <link name="link_b">
    <inertial>
      <origin xyz="0 0.01 0" rpy="0 0.2 0"/>
      <mass value="0.04"/>
      <inertia ixx="4e-05" ixy="1e-06" ixz="0" iyy="5e-05" iyz="2e-06" izz="6e-05"/>
    </inertial>
    <visual>
      <geometry><box size="0.03 0.03 0.03"/></geometry>
    </visual>
  </link>

  <joint name="c_joint" type="fixed">
    <parent link="link_b"/>
    <child link="link_c"/>
    <origin xyz="0.02 0 -0.04" rpy="0 0.4 0"/>
  </joint>
  <link name="link_c">
    <inertial>
      <origin xyz="0 0 -0.01" rpy="0 0 0"/>
      <mass value="0.06"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.01" rpy="0 0 0"/>
      <geometry><sphere radius="0.012"/></geometry>
      <material name="ballast"><color rgba="0.3 0.3 0.35 1"/></material>
    </visual>
  </link>

  <!-- drone 1 -->
  <joint name="drone_1_mount" type="fixed">
    <parent link="payload"/>
    <child link="drone_1"/>
    <origin xyz="0.25 -0.25 0" rpy="0 0 0"/>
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
    <origin xyz="0.25 0.25 0" rpy="0 0 0"/>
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
    <origin xyz="-0.25 0 0" rpy="0 0 0"/>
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
