# Case 1 of the paper: no arm. A quadrotor with a fixed forward boom carrying an inspection camera
# pitched 0.3 rad down. The boom (0.25 kg at 0.2 m forward) is folded into the base mass
# properties, so the base CoM sits 2 cm ahead of the rotor centre.
name: quad_boom
description: Quadrotor with a fixed camera boom (no arm)
base:
  mass: 2.80
  inertia: [0.031, 0.040, 0.060]
  com: [0.02, 0.0, -0.01]
  size: [0.22, 0.22, 0.14]
rotors:
  layout: x
  count: 4
  arm_length: 0.25
  max_thrust: 18.0
  moment_ratio: 0.016
  time_constant: 0.03
  prop_radius: 0.16
body_torque_max: [1.0, 1.0, 0.15]
tool:
  name: camera
  kind: camera
  parent: base
  origin: {xyz: [0.38, 0.0, -0.05], rpy: [0.0, 0.3, 0.0]}
  size: [0.03, 0.09, 0.03]
d_am: [0.55, 0.45, 0.25]
