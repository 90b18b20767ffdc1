# The smallest scenario that runs: only the required fields, every other
# one takes its default (docs/scenario.md). Units are SI, angles in radians.
name: minimal
path:
  waypoints: [[0.0, 0.0], [4.0, 1.0], [8.0, 0.0]]
robot:
  footprint: [[-0.3, -0.2], [0.3, -0.2], [0.3, 0.2], [-0.3, 0.2]]
  wheels:
    - {position: [0.2, 0.15]}
    - {position: [0.2, -0.15]}
    - {position: [-0.2, 0.15]}
    - {position: [-0.2, -0.15]}
obstacles:
  - name: crossing box
    footprint: [[-0.2, -0.2], [0.2, -0.2], [0.2, 0.2], [-0.2, 0.2]]
    position: [4.0, -3.0]
    velocity: [0.0, 0.8]
