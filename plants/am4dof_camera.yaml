# The paper's Task 1 vehicle (Wei et al. 2023, Fig. 2): a 500-class quadrotor carrying a 4-DoF arm
# with an Intel RealSense D435i depth camera as tool. Total mass 3.2 kg.
# Numbers: base = frame, 4S battery, PX4 Cube Orange, companion computer (2.70 kg, inertia of a
# 0.5 m X frame); rotors ~1.8 kgf max each (MN3508-class motor, 12-13" props); servos are
# DYNAMIXEL MX-64 (6.0 N·m stall) at shoulder/elbow and MX-28 (2.5 N·m) at the wrist,
# ~5.5 rad/s no-load speed. Arm link inertias are slender-rod estimates about each link CoM.
name: am4dof_camera
description: Quadrotor + 4-DoF arm (3 pitch joints, wrist roll) + D435i camera
base:
  mass: 2.70
  inertia: [0.030, 0.030, 0.052]
  com: [-0.04, 0.0, 0.0]     # battery slid aft to balance the arm at its nominal pose
  size: [0.22, 0.22, 0.14]   # central box: frame plates, battery, Cube, companion computer
rotors:
  layout: x
  count: 4
  arm_length: 0.25
  max_thrust: 18.0        # N per rotor
  moment_ratio: 0.016     # c_m / c_f, m
  time_constant: 0.03     # s, motor + prop thrust lag
  first_spin: ccw
  prop_radius: 0.16        # 12.6" propellers
body_torque_max: [1.5, 1.5, 0.15]  # N·m, the attitude controller's torque authority budget
arm:
  joints:
    - name: shoulder_pitch
      type: revolute
      axis: [0, 1, 0]
      origin: {xyz: [0.05, 0.0, -0.08]}
      limits: {lower: -1.6, upper: 1.6, velocity: 5.5, effort: 6.0}
      link: {name: upper_arm, radius: 0.03, mass: 0.16, com: [0.075, 0, 0], inertia: [5.0e-5, 3.0e-4, 3.0e-4]}
    - name: elbow_pitch
      type: revolute
      axis: [0, 1, 0]
      origin: {xyz: [0.15, 0.0, 0.0]}
      limits: {lower: -2.0, upper: 2.0, velocity: 5.5, effort: 6.0}
      link: {name: forearm, radius: 0.03, mass: 0.14, com: [0.075, 0, 0], inertia: [4.0e-5, 2.7e-4, 2.7e-4]}
    - name: wrist_pitch
      type: revolute
      axis: [0, 1, 0]
      origin: {xyz: [0.15, 0.0, 0.0]}
      limits: {lower: -1.8, upper: 1.8, velocity: 5.5, effort: 2.5}
      link: {name: wrist, radius: 0.025, mass: 0.09, com: [0.03, 0, 0], inertia: [2.0e-5, 4.0e-5, 4.0e-5]}
    - name: wrist_roll
      type: revolute
      axis: [1, 0, 0]
      origin: {xyz: [0.06, 0.0, 0.0]}
      limits: {lower: -2.6, upper: 2.6, velocity: 5.5, effort: 2.5}
      link: {name: camera_mount, radius: 0.025, mass: 0.11, com: [0.03, 0, 0], inertia: [1.2e-4, 3.0e-5, 1.2e-4]}
tool:
  name: camera
  kind: camera
  parent: wrist_roll
  origin: {xyz: [0.05, 0.0, 0.0], rpy: [0, 0, 0]}   # tool x = optical axis
  size: [0.025, 0.09, 0.025]   # D435i: 90 × 25 × 25 mm, optical axis x
d_am: [0.51, 0.50, 0.54]   # the paper's enclosing ellipsoid (informational: the corridor is checked on the solids above)
