# plants/am4dof_camera.yaml with its arm read from am4dof_arm.urdf (test data).
# The URDF root link carries 0.1 kg at z = -0.026 m (inertia 1e-4 I); this base is chosen so that
# base + root link = the plant's base exactly: 2.7 kg, CoM 0, inertia diag(0.03, 0.03, 0.052).
name: am4dof_camera_urdf
description: am4dof_camera with a URDF arm
base:
  mass: 2.6
  com: [0.0, 0.0, 0.001]
  inertia: [0.0298298, 0.0298298, 0.0519]
rotors:
  layout: x
  count: 4
  arm_length: 0.25
  max_thrust: 18.0
  moment_ratio: 0.016
  time_constant: 0.03
  first_spin: ccw
body_torque_max: [1.5, 1.5, 0.15]
arm:
  urdf: am4dof_arm.urdf
tool:
  name: camera
  kind: camera
  parent: wrist_roll
  # in the URDF wrist_roll joint frame (yawed by +pi/2): the plant's tool frame
  origin: {xyz: [0.0, -0.05, 0.0], rpy: [0, 0, -1.5707963267948966]}
d_am: [0.50, 0.50, 0.30]
