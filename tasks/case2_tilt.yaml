# Case 2 of the paper: one revolute pitch joint (axis y_b) carrying a camera on a 0.2 m arm.
# Reachable tool orientations are Rz(ψ)·Ry(η) with η ∈ [−1.2, 1.4] rad, i.e. rpy [0, η, ψ]:
# yaw is the vehicle's, pitch the joint's. Draft geometry: tune once IK runs.
name: case2_tilt
plant: ../plants/quad_1dof.yaml
rate_hz: 20
start:
  base_position: [0.0, 0.0, 1.5]
  yaw: 0.0
  joints: [0.0]
limits:
  corridor: {lo: [-2.0, -2.0, 0.8], hi: [5.0, 5.0, 4.0]}
waypoints:
  - name: look_down            # steep view of a ground target ahead
    position: [2.0, 0.0, 1.4]
    rpy: [0.0, 0.9, 0.0]
    hold_s: 1.0
  - name: look_up              # view of an overhang, camera pitched up
    position: [2.0, 2.0, 1.8]
    rpy: [0.0, -0.5, 1.5708]
    hold_s: 1.0
  - name: look_level
    position: [0.0, 2.0, 1.6]
    rpy: [0.0, 0.1, 3.1416]
    hold_s: 1.0
  - name: home
    position: [0.28, 0.0, 1.44]
    rpy: [0.0, 0.0, 0.0]
    hold_s: 0.5
