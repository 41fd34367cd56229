# Task 2 (pick and place): a 3-DoF arm with a prismatic gripper picks an object from a shelf at
# (2, 0, ~1.2 m) and drops it on a second shelf at (4, 2). Tool x = approach direction; pointing
# down is pitch ≈ +π/2 (rpy [0, 1.57, yaw]). The shoulder range is [−0.5, 2.0] rad, so the arm
# can hang below the base. Joint order: shoulder_pitch, elbow_pitch, wrist_roll, gripper_finger
# (the gripper opening, open 0.04 m, closed 0.005 m). Draft geometry: tune once IK runs.
name: pick_place_3dof
plant: ../plants/am3dof_gripper.yaml
rate_hz: 20
start:
  base_position: [0.0, 0.0, 1.8]
  yaw: 0.0
  joints: [1.2, 0.3, 0.0, 0.04]
limits:
  corridor: {lo: [-1.5, -2.0, 1.0], hi: [6.0, 4.0, 3.5]}
  base_velocity: 1.0
  body_rate: [2.0, 2.0, 1.0]
  tilt: 0.35
planner:
  mode: optimal
  order: 9
  hover_derivatives: 4
  weights: {position: 1.0, yaw: 0.1, joints: [0.5, 0.5, 0.5, 1.0]}
waypoints:
  - name: approach             # above the object, gripper open
    position: [2.0, 0.0, 1.5]
    rpy: [0.0, 1.57, 0.0]
    hold_s: 0.5
    gripper: open
  - name: pick                 # descend and close on the object
    position: [2.0, 0.0, 1.25]
    rpy: [0.0, 1.57, 0.0]
    hold_s: 1.0
    gripper: closed
  - name: lift
    position: [2.0, 0.0, 1.6]
    rpy: [0.0, 1.57, 0.0]
    hold_s: 0.5
  - name: carry                # above the drop shelf
    position: [4.0, 2.0, 1.6]
    rpy: [0.0, 1.57, 0.0]
    hold_s: 0.5
    corridor: {lo: [0.5, -1.5, 1.2], hi: [5.5, 3.5, 3.0]}
  - name: drop                 # descend and release
    position: [4.0, 2.0, 1.3]
    rpy: [0.0, 1.57, 0.0]
    hold_s: 1.0
    gripper: open
  - name: retreat
    position: [4.0, 2.0, 1.7]
    rpy: [0.0, 1.57, 0.0]
    hold_s: 0.5
