# Task 1 (recon): a camera on a 4-DoF arm inspects a 1 m × 1 m × 3 m pillar centred at (3, 0).
# The camera tool sits ~0.4 m ahead of the base (arm straight); tool x = optical axis, so each
# view points the tool at the pillar with a small pitch down (+pitch = nose down in FLU/ZYX).
# The pillar occupies x ∈ [2.5, 3.5], y ∈ [−0.5, 0.5]; the segments that go around it use box
# sequences (L-shaped paths) 0.3–0.7 m clear of it, which hold the whole vehicle (rotors, arm,
# camera).
# Draft geometry: positions to be tuned once IK runs.
name: recon_4dof
plant: ../plants/am4dof_camera.yaml
rate_hz: 20
start:
  base_position: [0.0, 0.0, 1.5]
  yaw: 0.0
  joints: [0.0, 0.6, -0.3, 0.0]
limits:
  corridor: {lo: [-1.0, -3.0, 0.8], hi: [6.0, 3.0, 3.5]}
  base_velocity: 1.0
  body_rate: [2.0, 2.0, 1.0]
  tilt: 0.35
planner:
  mode: optimal
  order: 9
  hover_derivatives: 4
  weights: {position: 1.0, yaw: 0.1, joints: 0.5}
waypoints:
  - name: west_face            # looking east at the pillar's west face
    position: [1.7, 0.0, 1.5]
    rpy: [0.0, 0.2, 0.0]
    hold_s: 2.0
    corridor: {lo: [-1.0, -3.0, 0.8], hi: [2.2, 3.0, 3.0]}
  - name: south_face           # around the south-west corner: west strip, then south strip
    position: [3.0, -1.5, 1.5]
    rpy: [0.0, 0.2, 1.5708]
    hold_s: 2.0
    corridor:
      - {lo: [-1.0, -3.0, 0.8], hi: [2.2, 1.0, 3.0]}
      - {lo: [0.5, -3.0, 0.8], hi: [5.5, -1.2, 3.0]}
  - name: east_face            # south strip, then east strip
    position: [4.5, 0.0, 1.5]
    rpy: [0.0, 0.2, 3.1416]
    hold_s: 2.0
    corridor:
      - {lo: [0.5, -3.0, 0.8], hi: [5.5, -1.2, 3.0]}
      - {lo: [3.8, -3.0, 0.8], hi: [6.0, 3.0, 3.0]}
  - name: north_face           # east strip, then north strip
    position: [3.0, 1.5, 1.8]
    rpy: [0.0, 0.3, -1.5708]
    hold_s: 2.0
    corridor:
      - {lo: [3.8, -3.0, 0.8], hi: [6.0, 3.0, 3.0]}
      - {lo: [0.5, 1.2, 0.8], hi: [5.5, 3.0, 3.0]}
  - name: home                 # north strip, then back down the west strip
    position: [0.4, 0.0, 1.5]
    rpy: [0.0, 0.0, 0.0]
    hold_s: 1.0
    corridor:
      - {lo: [0.5, 1.2, 0.8], hi: [5.5, 3.0, 3.0]}
      - {lo: [-1.0, -3.0, 0.8], hi: [2.2, 3.0, 3.0]}
