# A user's scenario of issue 24: an S-shaped path with two boxes crossing it.
#
# Under st_planner (before the final braking arc, b67a4ae) the robot yields
# to both boxes, falls behind its re-timed reference, stops 1.66 m short of
# the goal when the reference brakes ahead of it, rolls back at up to
# -0.24 m/s (137 reversing ticks) and is pulled in by the tracking law's
# spring in 6.4 s. tests/test_approach.py runs it: no reversing tick, the
# last 0.3 m on the braking arc. Everything not given is the default
# (docs/scenario.md); the robot is the case study's.
name: s_two_boxes
description: >-
  S-shaped 10.29 m path, two 0.4 m boxes crossing it at 0.4 m/s from either side.
path:
  waypoints: [[0.0, 0.0], [2.0, 1.5], [4.0, 0.0], [6.0, -1.5], [8.0, 0.0]]
  end_curvature: zero
robot:
  mass: 60.0
  inertia_zz: 32.0
  footprint: [[-0.26, -0.15], [0.26, -0.15], [0.26, 0.15], [-0.26, 0.15]]
  wheels:
    - {position: [0.20, 0.12]}
    - {position: [0.20, -0.12]}
    - {position: [-0.20, 0.12]}
    - {position: [-0.20, -0.12]}
  cog_height: 0.15
  friction: 0.12
  wheel_force_max: 35.0
  wheel_brake_max: 15.0
  U1: 140.0
  U2: 60.0
  top_speed: 8.0
plan:
  nominal_final_time: 12.0
obstacles:
  - name: box1
    footprint: [[-0.2, -0.2], [0.2, -0.2], [0.2, 0.2], [-0.2, 0.2]]
    position: [2.5, 3.5]
    velocity: [0.0, -0.4]
  - name: box2
    footprint: [[-0.2, -0.2], [0.2, -0.2], [0.2, 0.2], [-0.2, 0.2]]
    position: [6.0, -4.0]
    velocity: [0.0, 0.4]
