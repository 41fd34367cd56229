# The whole-vehicle URDF hexa_3dof_arm.urdf as an amplan vehicle: the URDF's root link (the
# frame, the rotors and the mount: 2.6 kg) is added to this base (the battery, 0.3 kg).
name: hexa_3dof
base: {mass: 0.3, inertia: [0.004, 0.004, 0.007]}
rotors: {layout: x, count: 6, arm_length: 0.3, height: 0.05, max_thrust: 10.0, moment_ratio: 0.016}
body_torque_max: [1.5, 1.5, 0.2]
arm: {urdf: hexa_3dof_arm.urdf}
tool: {name: gripper, kind: gripper, parent: joint3, origin: {xyz: [0.08, 0, 0]}}
