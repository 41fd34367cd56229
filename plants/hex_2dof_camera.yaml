# A hexarotor inspection vehicle: six 11 N rotors on a 0.66 m x frame carrying a 2-DoF arm
# (shoulder pitch, wrist roll) with a camera. With six rotors the allocation matrix D (4 × 6)
# has a two-dimensional null space: a wrench [f_t, τ_b] has many rotor allocations, and the
# planner and verify's controller use one within [0, f_max] whenever one exists
# (amplan/vehicle/allocation.py), not only the minimum-norm D⁺[f_t, τ_b].
# Numbers: 3.6 kg base (frame, 6S battery, autopilot, companion computer), 11 N per rotor
# (~1.1 kgf, 10" propellers on 2810-class motors), DYNAMIXEL XM540-class shoulder (8 N·m),
# XM430-class wrist (3 N·m). The body-torque budget is the attitude controller's.
name: hex_2dof_camera
description: Hexarotor (x) + 2-DoF arm (shoulder pitch, wrist roll) + camera
base:
  mass: 3.6
  inertia: [0.060, 0.060, 0.110]
  com: [-0.06, 0.0, 0.0]      # battery aft: the arm's pitch moment does not cancel
  size: [0.24, 0.24, 0.14]    # central box: frame plates, battery, electronics
rotors:
  layout: x
  count: 6
  arm_length: 0.33
  max_thrust: 11.0            # N per rotor
  moment_ratio: 0.016         # c_m / c_f, m
  time_constant: 0.03
  prop_radius: 0.127          # 10" propellers
body_torque_max: [2.0, 2.0, 0.25]
arm:
  joints:
    - name: shoulder_pitch
      type: revolute
      axis: [0, 1, 0]
      origin: {xyz: [0.06, 0.0, -0.08]}
      limits: {lower: -1.5, upper: 1.5, velocity: 4.0, effort: 8.0}
      link: {name: boom, radius: 0.03, mass: 0.30, com: [0.10, 0, 0], inertia: [1.0e-4, 1.1e-3, 1.1e-3]}
    - name: wrist_roll
      type: revolute
      axis: [1, 0, 0]
      origin: {xyz: [0.22, 0.0, 0.0]}
      limits: {lower: -2.6, upper: 2.6, velocity: 4.5, effort: 3.0}
      link: {name: camera_mount, radius: 0.025, mass: 0.15, com: [0.03, 0, 0], inertia: [1.5e-4, 5.0e-5, 1.5e-4]}
tool:
  name: camera
  kind: camera
  parent: wrist_roll
  origin: {xyz: [0.06, 0.0, 0.0]}
  size: [0.025, 0.09, 0.025]   # optical axis x
