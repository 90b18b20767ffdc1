# A recorded crossing: the case study's path and robot with an obstacle that
# follows a tabulated trajectory (recorded_crossing.csv, 10 Hz, as a
# CommonRoad recording is sampled) instead of the paper's constant
# acceleration. The obstacle appears at t = 4.0 s (its first sample), 2 m
# from the path, turns left through 130 degrees on a 2 m arc at 0.9 m/s
# (its yaw wraps through +-pi in the file), crosses the nominal path where the
# robot is at t = 6.5 s, and vanishes at t = 9.0 s (its last sample).
# Generated: x, y on the circle of centre (4.9153, 5.3887) m, radius 2 m,
# angle 0.49 + 0.45 (t - 6.5) rad, rounded to 0.1 mm; yaw = angle + pi/2.
name: recorded_crossing
description: >-
  The case study's robot and path; one 0.40 m x 0.25 m obstacle follows a
  recorded, turning trajectory from a CSV file: present from 4.0 s to 9.0 s.
path:
  waypoints: [[0.5, 0.5], [2.9, 2.3], [5.3, 5.3], [8.91, 7.11], [12.51, 7.71]]
  end_curvature: zero
  terrain:
    type: flat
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
  grid_points: 1000
  v_start: 0.0
  v_goal: 0.0
  nominal_final_time: 12.1753
  skid_solver: clarabel
  v_max_mode: controllable
obstacles:
  - name: recorded
    footprint: [[-0.2, -0.125], [0.2, -0.125], [0.2, 0.125], [-0.2, 0.125]]
    trajectory_file: recorded_crossing.csv
    trajectory_interpolation: cubic_hermite
# Sensor, gains and simulator settings are not in the paper ([choice]); the gains
# were picked from analysis/gain_sweep.py (docs/case_study.md): a strong goal attraction
# K_p makes the robot pass in front of the obstacle and arrive before the nominal T.
sensor:
  rate_hz: 20.0
  sigma_xy: 0.02
  sigma_yaw: 0.02
  seed: 0
  track_timeout: 2.5
controller:
  K_p: 80.0
  K_v: 20.0
  c: 0.5
  k_G: 50.0
  D: 1.5
  d_0: 0.1
  safety_distance: 0.05
  period: 0.01
  lambda_alarm: 4.0
  mu_alarm: 4.0
  alarm_mode: paper
  alarm_method: closed_form
  derivatives: exact
  saturation: near_edge
  saturation_margin: 0.05
  resume: nominal
  # Wheel-force allocation (81)-(82), logged only: the convex surrogate at the control rate.
  allocation_formulation: socp
  allocation_period: 0.01
# The input u is held over each 10 ms control tick and the path dynamics are
# smooth between ticks, so the error-controlled RK3 takes one step per tick
# (its error estimate stays far below the accuracy); max_step only bounds the
# step when no tick does (it was 0.01, which split steps at ticks by
# rounding). Trajectories agree with accuracy 1e-10 to ~2e-9 m
# (tests/test_integrator.py).
simulator:
  integration_scheme: runge_kutta3
  accuracy: 1.0e-6
  max_step_size: 0.1
  time_limit: 30.0
  arrival_tolerance_s: 0.02
  arrival_tolerance_v: 0.02
