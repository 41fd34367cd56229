<?xml version="1.0"?>
<!-- A hexacopter with a 3-DoF arm, written the way public model collections write them: the
     whole vehicle in one URDF (the frame is the root link, six rotor links on fixed joints, the
     arm on a fixed mount), joint frames rotated so that each joint turns about its own z axis
     (rpy="1.5708 1.5708 0", rounded to 4 decimals as CAD exports write it), three parallel pitch
     joints, a massless end link on a fixed joint, package:// meshes (not needed by amplan). -->
<robot name="hexa_3dof">
  <link name="base_link">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="2.2"/><inertia ixx="0.04" ixy="0" ixz="0" iyy="0.04" iyz="0" izz="0.07"/></inertial>
    <visual><geometry><mesh filename="package://hexa_description/meshes/frame.dae"/></geometry></visual>
  </link>
  <link name="rotor_0">
    <inertial><origin xyz="0 0 0"/><mass value="0.05"/><inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="2e-5"/></inertial>
    <visual><geometry><mesh filename="package://hexa_description/meshes/propeller.dae" scale="1 1 1"/></geometry></visual>
  </link>
  <joint name="rotor_0_joint" type="fixed">
    <parent link="base_link"/><child link="rotor_0"/><origin xyz="0.2598 0.1500 0.05" rpy="0 0 0"/>
  </joint>
  <link name="rotor_1">
    <inertial><origin xyz="0 0 0"/><mass value="0.05"/><inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="2e-5"/></inertial>
    <visual><geometry><mesh filename="package://hexa_description/meshes/propeller.dae" scale="1 1 1"/></geometry></visual>
  </link>
  <joint name="rotor_1_joint" type="fixed">
    <parent link="base_link"/><child link="rotor_1"/><origin xyz="0.0000 0.3000 0.05" rpy="0 0 0"/>
  </joint>
  <link name="rotor_2">
    <inertial><origin xyz="0 0 0"/><mass value="0.05"/><inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="2e-5"/></inertial>
    <visual><geometry><mesh filename="package://hexa_description/meshes/propeller.dae" scale="1 1 1"/></geometry></visual>
  </link>
  <joint name="rotor_2_joint" type="fixed">
    <parent link="base_link"/><child link="rotor_2"/><origin xyz="-0.2598 0.1500 0.05" rpy="0 0 0"/>
  </joint>
  <link name="rotor_3">
    <inertial><origin xyz="0 0 0"/><mass value="0.05"/><inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="2e-5"/></inertial>
    <visual><geometry><mesh filename="package://hexa_description/meshes/propeller.dae" scale="1 1 1"/></geometry></visual>
  </link>
  <joint name="rotor_3_joint" type="fixed">
    <parent link="base_link"/><child link="rotor_3"/><origin xyz="-0.2598 -0.1500 0.05" rpy="0 0 0"/>
  </joint>
  <link name="rotor_4">
    <inertial><origin xyz="0 0 0"/><mass value="0.05"/><inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="2e-5"/></inertial>
    <visual><geometry><mesh filename="package://hexa_description/meshes/propeller.dae" scale="1 1 1"/></geometry></visual>
  </link>
  <joint name="rotor_4_joint" type="fixed">
    <parent link="base_link"/><child link="rotor_4"/><origin xyz="-0.0000 -0.3000 0.05" rpy="0 0 0"/>
  </joint>
  <link name="rotor_5">
    <inertial><origin xyz="0 0 0"/><mass value="0.05"/><inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="2e-5"/></inertial>
    <visual><geometry><mesh filename="package://hexa_description/meshes/propeller.dae" scale="1 1 1"/></geometry></visual>
  </link>
  <joint name="rotor_5_joint" type="fixed">
    <parent link="base_link"/><child link="rotor_5"/><origin xyz="0.2598 -0.1500 0.05" rpy="0 0 0"/>
  </joint>
  <link name="arm_mount">
    <inertial><origin xyz="0 0 -0.02"/><mass value="0.1"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial>
  </link>
  <joint name="mount_joint" type="fixed">
    <parent link="base_link"/><child link="arm_mount"/><origin xyz="0.05 0 -0.08" rpy="0 0 0"/>
  </joint>
  <link name="link1">
    <inertial><origin xyz="0.07 0 0" rpy="0 0 0"/><mass value="0.15"/><inertia ixx="5e-05" ixy="0" ixz="0" iyy="0.0003" iyz="0" izz="0.0003"/></inertial>
    <visual><geometry><mesh filename="package://hexa_description/meshes/link1.stl"/></geometry></visual>
    <collision><geometry><mesh filename="package://hexa_description/meshes/link1.stl"/></geometry></collision>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="arm_mount"/><child link="link1"/>
    <origin xyz="0 0 -0.03" rpy="1.5708 1.5708 0"/><axis xyz="0 0 1"/>
    <limit lower="-1.57" upper="1.57" velocity="4.0" effort="6.0"/>
  </joint>
  <link name="link2">
    <inertial><origin xyz="0.07 0 0" rpy="0 0 0"/><mass value="0.12"/><inertia ixx="4e-05" ixy="0" ixz="0" iyy="0.00024" iyz="0" izz="0.00024"/></inertial>
    <visual><geometry><mesh filename="package://hexa_description/meshes/link2.stl"/></geometry></visual>
    <collision><geometry><mesh filename="package://hexa_description/meshes/link2.stl"/></geometry></collision>
  </link>
  <joint name="joint2" type="revolute">
    <parent link="link1"/><child link="link2"/>
    <origin xyz="0.14 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.0" upper="2.0" velocity="4.0" effort="6.0"/>
  </joint>
  <link name="link3">
    <inertial><origin xyz="0.04 0 0" rpy="0 0 0"/><mass value="0.08"/><inertia ixx="2e-05" ixy="0" ixz="0" iyy="6e-05" iyz="0" izz="6e-05"/></inertial>
    <visual><geometry><mesh filename="package://hexa_description/meshes/link3.stl"/></geometry></visual>
    <collision><geometry><mesh filename="package://hexa_description/meshes/link3.stl"/></geometry></collision>
  </link>
  <joint name="joint3" type="revolute">
    <parent link="link2"/><child link="link3"/>
    <origin xyz="0.14 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.0" upper="2.0" velocity="4.0" effort="2.5"/>
  </joint>
  <link name="end_effector"/>
  <joint name="end_effector_joint" type="fixed">
    <parent link="link3"/><child link="end_effector"/><origin xyz="0.08 0 0" rpy="0 0 0"/>
  </joint>
</robot>
