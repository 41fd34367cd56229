# Case 2 of the paper: a single revolute joint whose axis is not z_b. A hexarotor (+ layout) with
# a 1-DoF pitch arm holding a camera (tilt-only gimbal on a 0.2 m arm), DYNAMIXEL MX-64 servo.
name: quad_1dof
description: Hexarotor with a 1-DoF pitch arm and camera
base:
  mass: 2.90
  inertia: [0.045, 0.045, 0.080]
  size: [0.24, 0.24, 0.14]
rotors:
  layout: plus
  count: 6
  arm_length: 0.30
  max_thrust: 12.0
  moment_ratio: 0.016
  time_constant: 0.03
  prop_radius: 0.13         # 10" propellers
body_torque_max: [1.0, 1.0, 0.2]
arm:
  joints:
    - name: tilt
      type: revolute
      axis: [0, 1, 0]
      origin: {xyz: [0.08, 0.0, -0.06]}
      limits: {lower: -1.2, upper: 1.4, velocity: 4.0, effort: 6.0}
      link: {name: boom, radius: 0.025, mass: 0.25, com: [0.10, 0, 0], inertia: [6.0e-5, 9.0e-4, 9.0e-4]}
tool:
  name: camera
  kind: camera
  parent: tilt
  origin: {xyz: [0.20, 0.0, 0.0]}
  size: [0.03, 0.09, 0.03]
d_am: [0.55, 0.55, 0.30]   # the paper's enclosing ellipsoid (informational: the corridor is checked on the solids above)
