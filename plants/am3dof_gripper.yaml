# The paper's Task 2 vehicle (Wei et al. 2023, Fig. 1): the same quadrotor with a 3-DoF arm
# (shoulder pitch, elbow pitch, wrist roll) and a 1-DoF prismatic parallel gripper. 3.2 kg total.
# Servos DYNAMIXEL MX-64 (6.0 N·m) at shoulder/elbow, MX-28 (2.5 N·m) at the wrist; the gripper
# finger is a rack driven by an XL330-class servo (~8 N grip force, 0.1 m/s).
name: am3dof_gripper
description: Quadrotor + 3-DoF arm + prismatic gripper
base:
  mass: 2.75
  inertia: [0.030, 0.030, 0.052]
  com: [-0.03, 0.0, 0.0]      # battery slid aft to balance the arm
  size: [0.22, 0.22, 0.14]   # central box: frame plates, battery, electronics
rotors:
  layout: x
  count: 4
  arm_length: 0.25
  max_thrust: 18.0
  moment_ratio: 0.016
  time_constant: 0.03
  prop_radius: 0.16
body_torque_max: [1.5, 1.5, 0.15]
arm:
  joints:
    - name: shoulder_pitch
      type: revolute
      axis: [0, 1, 0]
      origin: {xyz: [0.0, 0.0, -0.07]}
      limits: {lower: -0.5, upper: 2.0, velocity: 5.5, effort: 6.0}
      link: {name: upper_arm, radius: 0.03, mass: 0.16, com: [0.07, 0, 0], inertia: [5.0e-5, 2.8e-4, 2.8e-4]}
    - name: elbow_pitch
      type: revolute
      axis: [0, 1, 0]
      origin: {xyz: [0.14, 0.0, 0.0]}
      limits: {lower: -2.2, upper: 2.2, velocity: 5.5, effort: 6.0}
      link: {name: forearm, radius: 0.03, mass: 0.14, com: [0.07, 0, 0], inertia: [4.0e-5, 2.4e-4, 2.4e-4]}
    - name: wrist_roll
      type: revolute
      axis: [1, 0, 0]
      origin: {xyz: [0.14, 0.0, 0.0]}
      limits: {lower: -2.6, upper: 2.6, velocity: 5.5, effort: 2.5}
      link: {name: gripper_body, radius: 0.03, mass: 0.12, com: [0.04, 0, 0], inertia: [1.0e-4, 6.0e-5, 1.0e-4]}
    - name: gripper_finger
      type: prismatic
      axis: [0, 1, 0]
      origin: {xyz: [0.07, 0.0, 0.0]}
      limits: {lower: 0.0, upper: 0.04, velocity: 0.1, effort: 8.0}
      link: {name: finger, radius: 0.015, mass: 0.03, com: [0.01, 0, 0], inertia: [2.0e-6, 2.0e-6, 2.0e-6]}
tool:
  name: gripper
  kind: gripper
  parent: wrist_roll
  origin: {xyz: [0.09, 0.0, 0.0]}   # grasp centre between the fingers, tool x = approach
  size: [0.08, 0.08, 0.04]   # fingers and the grasped object
gripper:
  joint: gripper_finger
  open: 0.04
  closed: 0.005
d_am: [0.50, 0.50, 0.49]   # the paper's enclosing ellipsoid (informational: the corridor is checked on the solids above)
