<!-- The MJCF twin of plate_ballast.urdf, read through Pinocchio's MJCF parser (docs/urdf.md):
     bodies nest where URDF has fixed joints, the F/T sensors and rotors are sites, and each
     rotor's <motor> gear '0 0 1 0 0 G' gives its thrust axis (+z) and, by the sign of G, its
     spin (G < 0: spinning about +z, the URDF axis '0 0 1'). The payload's pose in <worldbody>
     is where MuJoCo would start it; ct-pin starts it at the scenario's initial_state. -->
<mujoco model="plate_ballast">
  <compiler angle="radian"/>
  <worldbody>
    <body name="payload" pos="0 0 0.5">
      <freejoint name="payload_free"/>
      <inertial pos="0 0 0" mass="0.3" fullinertia="0.0040025 0.0090025 0.013 0 0 0"/>
      <geom type="box" size="0.3 0.2 0.005" rgba="0.85 0.55 0.2 1"/>
      <body name="ballast" pos="0.12 0.06 -0.02">
        <inertial pos="0 0 0" mass="0.15" diaginertia="2.4e-05 2.4e-05 2.4e-05"/>
        <geom type="sphere" size="0.02" rgba="0.3 0.3 0.35 1"/>
      </body>
      <body name="drone_1" pos="0.3 -0.2 0" euler="0 0 0">
        <inertial pos="0 0 0" mass="1" diaginertia="0.0078 0.0078 0.01476"/>
        <geom type="box" size="0.12 0.012 0.008" rgba="0.2 0.2 0.25 1" contype="0" conaffinity="0"/>
        <geom type="box" size="0.012 0.12 0.008" rgba="0.2 0.2 0.25 1" contype="0" conaffinity="0"/>
        <site name="drone_1_ft"/>
        <site name="drone_1_rotor_1" pos="0.12 0 0"/>
        <site name="drone_1_rotor_2" pos="0 0.12 0"/>
        <site name="drone_1_rotor_3" pos="-0.12 0 0"/>
        <site name="drone_1_rotor_4" pos="0 -0.12 0"/>
      </body>
      <body name="drone_2" pos="0.3 0.2 0" euler="0 0 1.5707963267948966">
        <inertial pos="0 0 0" mass="1" diaginertia="0.0078 0.0078 0.01476"/>
        <geom type="box" size="0.12 0.012 0.008" rgba="0.2 0.2 0.25 1" contype="0" conaffinity="0"/>
        <geom type="box" size="0.012 0.12 0.008" rgba="0.2 0.2 0.25 1" contype="0" conaffinity="0"/>
        <site name="drone_2_ft"/>
        <site name="drone_2_rotor_1" pos="0.12 0 0"/>
        <site name="drone_2_rotor_2" pos="0 0.12 0"/>
        <site name="drone_2_rotor_3" pos="-0.12 0 0"/>
        <site name="drone_2_rotor_4" pos="0 -0.12 0"/>
      </body>
      <body name="drone_3" pos="-0.3 0.2 0" euler="0 0 0">
        <inertial pos="0 0 0" mass="1" diaginertia="0.0078 0.0078 0.01476"/>
        <geom type="box" size="0.12 0.012 0.008" rgba="0.2 0.2 0.25 1" contype="0" conaffinity="0"/>
        <geom type="box" size="0.012 0.12 0.008" rgba="0.2 0.2 0.25 1" contype="0" conaffinity="0"/>
        <site name="drone_3_ft"/>
        <site name="drone_3_rotor_1" pos="0.12 0 0"/>
        <site name="drone_3_rotor_2" pos="0 0.12 0"/>
        <site name="drone_3_rotor_3" pos="-0.12 0 0"/>
        <site name="drone_3_rotor_4" pos="0 -0.12 0"/>
      </body>
      <body name="drone_4" pos="-0.3 -0.2 0" euler="0 0 0">
        <inertial pos="0 0 0" mass="1" diaginertia="0.0078 0.0078 0.01476"/>
        <geom type="box" size="0.12 0.012 0.008" rgba="0.2 0.2 0.25 1" contype="0" conaffinity="0"/>
        <geom type="box" size="0.012 0.12 0.008" rgba="0.2 0.2 0.25 1" contype="0" conaffinity="0"/>
        <site name="drone_4_ft"/>
        <site name="drone_4_rotor_1" pos="0.12 0 0"/>
        <site name="drone_4_rotor_2" pos="0 0.12 0"/>
        <site name="drone_4_rotor_3" pos="-0.12 0 0"/>
        <site name="drone_4_rotor_4" pos="0 -0.12 0"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <!-- drag torque per newton of thrust: +0.016 N m/N for rotors 1 and 3 (spin about -z),
         -0.016 for rotors 2 and 4 (spin about +z); ct-pin takes the sign, the scenario's
         rotors.drag_coefficient the size -->
    <motor site="drone_1_rotor_1" gear="0 0 1 0 0 0.016" ctrlrange="0 8"/>
    <motor site="drone_1_rotor_2" gear="0 0 1 0 0 -0.016" ctrlrange="0 8"/>
    <motor site="drone_1_rotor_3" gear="0 0 1 0 0 0.016" ctrlrange="0 8"/>
    <motor site="drone_1_rotor_4" gear="0 0 1 0 0 -0.016" ctrlrange="0 8"/>
    <motor site="drone_2_rotor_1" gear="0 0 1 0 0 0.016" ctrlrange="0 8"/>
    <motor site="drone_2_rotor_2" gear="0 0 1 0 0 -0.016" ctrlrange="0 8"/>
    <motor site="drone_2_rotor_3" gear="0 0 1 0 0 0.016" ctrlrange="0 8"/>
    <motor site="drone_2_rotor_4" gear="0 0 1 0 0 -0.016" ctrlrange="0 8"/>
    <motor site="drone_3_rotor_1" gear="0 0 1 0 0 0.016" ctrlrange="0 8"/>
    <motor site="drone_3_rotor_2" gear="0 0 1 0 0 -0.016" ctrlrange="0 8"/>
    <motor site="drone_3_rotor_3" gear="0 0 1 0 0 0.016" ctrlrange="0 8"/>
    <motor site="drone_3_rotor_4" gear="0 0 1 0 0 -0.016" ctrlrange="0 8"/>
    <motor site="drone_4_rotor_1" gear="0 0 1 0 0 0.016" ctrlrange="0 8"/>
    <motor site="drone_4_rotor_2" gear="0 0 1 0 0 -0.016" ctrlrange="0 8"/>
    <motor site="drone_4_rotor_3" gear="0 0 1 0 0 0.016" ctrlrange="0 8"/>
    <motor site="drone_4_rotor_4" gear="0 0 1 0 0 -0.016" ctrlrange="0 8"/>
  </actuator>
</mujoco>
