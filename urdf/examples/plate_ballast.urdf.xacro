<?xml version="1.0"?>
<!-- The xacro twin of plate_ballast.urdf: the same assembly written with macros, the ballast's
     mass and position as arguments (a scenario sets them with urdf_args; docs/urdf.md). With
     ballast_mass 0.15, ballast_x 0.12 and ballast_y 0.06 it expands to the same model as
     plate_ballast.urdf. -->
<robot name="plate_ballast" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:arg name="ballast_mass" default="0.1"/>
  <xacro:arg name="ballast_x" default="0.0"/>
  <xacro:arg name="ballast_y" default="0.0"/>

  <xacro:property name="plate_mass" value="0.3"/>
  <xacro:property name="plate_x" value="0.6"/>
  <xacro:property name="plate_y" value="0.4"/>
  <xacro:property name="plate_t" value="0.01"/>
  <xacro:property name="ballast_mass" value="$(arg ballast_mass)"/>
  <xacro:property name="ballast_r" value="0.02"/>
  <xacro:property name="arm" value="0.12"/>
  <xacro:property name="hector_mesh"
    value="package://example-robot-data/robots/hector_description/meshes/quadrotor/quadrotor_base.dae"/>

  <xacro:macro name="rotor" params="i k x y spin">
    <joint name="drone_${i}_rotor_${k}_joint" type="fixed">
      <parent link="drone_${i}"/><child link="drone_${i}_rotor_${k}"/>
      <origin xyz="${x} ${y} 0"/><axis xyz="0 0 ${spin}"/>
    </joint>
    <link name="drone_${i}_rotor_${k}"/>
  </xacro:macro>

  <!-- A 1 kg quadrotor with its F/T sensor at the mount and rotors spinning (-1, +1, -1, +1). -->
  <xacro:macro name="drone" params="i x y yaw:=0">
    <joint name="drone_${i}_mount" type="fixed">
      <parent link="payload"/>
      <child link="drone_${i}"/>
      <origin xyz="${x} ${y} 0" rpy="0 0 ${yaw}"/>
    </joint>
    <link name="drone_${i}">
      <inertial>
        <mass value="1.0"/>
        <inertia ixx="0.0078" ixy="0" ixz="0" iyy="0.0078" iyz="0" izz="0.01476"/>
      </inertial>
      <visual>
        <geometry><mesh filename="${hector_mesh}" scale="0.387 0.387 0.387"/></geometry>
      </visual>
    </link>
    <joint name="drone_${i}_ft_joint" type="fixed">
      <parent link="drone_${i}"/>
      <child link="drone_${i}_ft"/>
    </joint>
    <link name="drone_${i}_ft"/>
    <xacro:rotor i="${i}" k="1" x="${arm}" y="0" spin="-1"/>
    <xacro:rotor i="${i}" k="2" x="0" y="${arm}" spin="1"/>
    <xacro:rotor i="${i}" k="3" x="${-arm}" y="0" spin="-1"/>
    <xacro:rotor i="${i}" k="4" x="0" y="${-arm}" spin="1"/>
  </xacro:macro>

  <link name="payload">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="${plate_mass}"/>
      <inertia ixx="${plate_mass * (plate_y**2 + plate_t**2) / 12}" ixy="0" ixz="0"
               iyy="${plate_mass * (plate_x**2 + plate_t**2) / 12}" iyz="0"
               izz="${plate_mass * (plate_x**2 + plate_y**2) / 12}"/>
    </inertial>
    <visual>
      <geometry><box size="${plate_x} ${plate_y} ${plate_t}"/></geometry>
      <material name="plate"><color rgba="0.85 0.55 0.2 1"/></material>
    </visual>
  </link>

  <joint name="ballast_joint" type="fixed">
    <parent link="payload"/>
    <child link="ballast"/>
    <origin xyz="$(arg ballast_x) $(arg ballast_y) -0.02" rpy="0 0 0"/>
  </joint>
  <link name="ballast">
    <xacro:property name="i_ballast" value="${2 * ballast_mass * ballast_r**2 / 5}"/>
    <inertial>
      <mass value="${ballast_mass}"/>
      <inertia ixx="${i_ballast}" ixy="0" ixz="0" iyy="${i_ballast}" iyz="0" izz="${i_ballast}"/>
    </inertial>
    <visual>
      <geometry><sphere radius="${ballast_r}"/></geometry>
      <material name="ballast"><color rgba="0.3 0.3 0.35 1"/></material>
    </visual>
  </link>

  <xacro:drone i="1" x="${plate_x / 2}" y="${-plate_y / 2}"/>
  <xacro:drone i="2" x="${plate_x / 2}" y="${plate_y / 2}" yaw="${pi / 2}"/>
  <xacro:drone i="3" x="${-plate_x / 2}" y="${plate_y / 2}"/>
  <xacro:drone i="4" x="${-plate_x / 2}" y="${-plate_y / 2}"/>
</robot>
