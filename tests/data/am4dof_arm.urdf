<?xml version="1.0"?>
<!-- Hand-written URDF of the 4-DoF camera arm of plants/am4dof_camera.yaml (test data).
     Written deliberately differently from the YAML, with the same physics:
     * the root link arm_mount carries 0.1 kg (merged into the base by arm_from_urdf;
       tests/data/am4dof_urdf.yaml lowers the base so the sum equals the plant's base),
     * a fixed bracket link sits between the root and the shoulder joint,
     * upper_arm's inertia is given in an inertial frame yawed by +pi/2,
     * wrist_roll's joint frame is yawed by +pi/2 with axis -y (= +x of the YAML joint frame),
       so camera_mount's inertial data are expressed in that rotated frame,
     * camera_mount (0.11 kg) is split in two halves of 0.055 kg, 2 cm apart, the second on a
       fixed child link "camera" whose frame is the YAML tool frame. -->
<robot name="am4dof_arm">
  <link name="arm_mount">
    <inertial>
      <origin xyz="0 0 -0.026" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/>
    </inertial>
  </link>
  <link name="shoulder_bracket"/>
  <joint name="bracket_fixed" type="fixed">
    <parent link="arm_mount"/>
    <child link="shoulder_bracket"/>
    <origin xyz="0.05 0 -0.05" rpy="0 0 0"/>
  </joint>

  <link name="upper_arm">
    <inertial>
      <origin xyz="0.075 0 0" rpy="0 0 1.5707963267948966"/>
      <mass value="0.16"/>
      <inertia ixx="3e-4" ixy="0" ixz="0" iyy="5e-5" iyz="0" izz="3e-4"/>
    </inertial>
  </link>
  <joint name="shoulder_pitch" type="revolute">
    <parent link="shoulder_bracket"/>
    <child link="upper_arm"/>
    <origin xyz="0 0 -0.03" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.6" upper="1.6" velocity="5.5" effort="6.0"/>
  </joint>

  <link name="forearm">
    <inertial>
      <origin xyz="0.075 0 0" rpy="0 0 0"/>
      <mass value="0.14"/>
      <inertia ixx="4e-5" ixy="0" ixz="0" iyy="2.7e-4" iyz="0" izz="2.7e-4"/>
    </inertial>
  </link>
  <joint name="elbow_pitch" type="revolute">
    <parent link="upper_arm"/>
    <child link="forearm"/>
    <origin xyz="0.15 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.0" upper="2.0" velocity="5.5" effort="6.0"/>
  </joint>

  <link name="wrist">
    <inertial>
      <origin xyz="0.03 0 0" rpy="0 0 0"/>
      <mass value="0.09"/>
      <inertia ixx="2e-5" ixy="0" ixz="0" iyy="4e-5" iyz="0" izz="4e-5"/>
    </inertial>
  </link>
  <joint name="wrist_pitch" type="revolute">
    <parent link="forearm"/>
    <child link="wrist"/>
    <origin xyz="0.15 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.8" upper="1.8" velocity="5.5" effort="2.5"/>
  </joint>

  <!-- frame yawed by +pi/2: local x = YAML y, local y = YAML -x -->
  <link name="camera_mount">
    <inertial>
      <origin xyz="0 -0.02 0" rpy="0 0 0"/>
      <mass value="0.055"/>
      <inertia ixx="9.5e-6" ixy="0" ixz="0" iyy="6e-5" iyz="0" izz="5.45e-5"/>
    </inertial>
  </link>
  <joint name="wrist_roll" type="revolute">
    <parent link="wrist"/>
    <child link="camera_mount"/>
    <origin xyz="0.06 0 0" rpy="0 0 1.5707963267948966"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-2.6" upper="2.6" velocity="5.5" effort="2.5"/>
  </joint>

  <link name="camera">
    <inertial>
      <origin xyz="-0.01 0 0" rpy="0 0 0"/>
      <mass value="0.055"/>
      <inertia ixx="6e-5" ixy="0" ixz="0" iyy="9.5e-6" iyz="0" izz="5.45e-5"/>
    </inertial>
  </link>
  <joint name="camera_fixed" type="fixed">
    <parent link="camera_mount"/>
    <child link="camera"/>
    <origin xyz="0 -0.05 0" rpy="0 0 -1.5707963267948966"/>
  </joint>
</robot>
