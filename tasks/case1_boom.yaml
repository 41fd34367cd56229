# Case 1 of the paper: a quadrotor without an arm, camera on a fixed boom pitched 0.3 rad down.
# The only reachable tool orientations are Rz(ψ)·R_bt with R_bt = Ry(0.3), i.e. rpy [0, 0.3, ψ];
# the tool sits 0.38 m ahead of and 0.05 m below the base. Draft geometry: tune once IK runs.
name: case1_boom
plant: ../plants/quad_boom.yaml
rate_hz: 20
start:
  base_position: [0.0, 0.0, 1.5]
  yaw: 0.0
limits:
  corridor: {lo: [-2.0, -2.0, 0.8], hi: [5.0, 5.0, 4.0]}
waypoints:
  - name: view_east
    position: [2.0, 0.0, 1.6]
    rpy: [0.0, 0.3, 0.0]
    hold_s: 1.0
  - name: view_north
    position: [2.0, 2.0, 1.8]
    rpy: [0.0, 0.3, 1.5708]
    hold_s: 1.0
  - name: view_west
    position: [0.0, 2.0, 1.8]
    rpy: [0.0, 0.3, 3.1416]
    hold_s: 1.0
  - name: home
    position: [0.38, 0.0, 1.45]
    rpy: [0.0, 0.3, 0.0]
    hold_s: 0.5
