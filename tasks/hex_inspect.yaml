# A hexarotor (plants/hex_2dof_camera.yaml) inspects the underside and the side of a girder
# whose box is x ∈ [1.5, 4.5], y ∈ [1.0, 1.6], z ≥ 3.0: climb and look up at its underside,
# then rise beside it for two side views, and come back down. Quick climbs need more than the
# minimum-norm allocation D⁺ gives to the outer rotors: with six rotors another allocation still
# has every rotor within [0, 11] N (amplan/vehicle/allocation.py), and the plan uses it.
name: hex_inspect
plant: ../plants/hex_2dof_camera.yaml
rate_hz: 20
start:
  base_position: [0.0, 0.0, 1.2]
  yaw: 0.0
  joints: [0.0, 0.0]
limits:
  corridor: {lo: [-1.5, -2.0, 0.6], hi: [6.0, 3.5, 4.5]}
  base_velocity: [2.5, 2.5, 1.5]
  body_rate: [3.0, 3.0, 1.5]
  tilt: 0.4
waypoints:
  - name: under_west               # below the girder's west end, camera up at its underside
    position: [2.0, 1.3, 2.6]
    rpy: [0.0, -1.2, 0.0]
    hold_s: 1.0
    corridor: {lo: [-1.5, -2.0, 0.6], hi: [6.0, 3.5, 2.95]}
  - name: under_east
    position: [4.0, 1.3, 2.6]
    rpy: [0.0, -1.2, 0.0]
    hold_s: 1.0
    corridor: {lo: [-1.5, -2.0, 0.6], hi: [6.0, 3.5, 2.95]}
  - name: side_east                # out from under it, then up beside its south face
    position: [4.0, 0.6, 3.4]
    rpy: [0.0, 0.0, 1.5708]
    hold_s: 1.0
    corridor:
      - {lo: [-1.5, -2.0, 0.6], hi: [6.0, 3.5, 2.95]}
      - {lo: [-1.5, -2.0, 0.6], hi: [6.0, 0.95, 4.5]}
  - name: side_west
    position: [2.0, 0.6, 3.4]
    rpy: [0.0, 0.1, 1.5708]
    hold_s: 1.0
    corridor: {lo: [-1.5, -2.0, 0.6], hi: [6.0, 0.95, 4.5]}
  - name: home
    position: [0.4, 0.0, 1.2]
    rpy: [0.0, 0.0, 0.0]
    hold_s: 2.0
    corridor: {lo: [-1.5, -2.0, 0.6], hi: [6.0, 0.95, 4.5]}
