# The case study (kyriakopoulos1993.yaml, every field the same but the name)
# on the multibody robot: the diagram's plant is a Drake MultibodyPlant with
# four steered, driven wheels in contact with the ground (docs/multibody.md).
# tests/test_multibody_diagram.py checks that it stays the case study's copy.
#
# The case study of Kyriakopoulos & Saridis (Automatica 29(2), 1993), Section 4.
#
# Paper data (spec section 4): footprints, obstacle motion, mass, inertia, U1, U2,
# V_max, eta, boundary speeds, nominal final time 12.1753 s.
# RECONSTRUCTED (not legible or not given in the paper; see docs/case_study.md):
#   - the path shape (Fig. 7 is not legible): five waypoints from A = (0.5, 0.5)
#     to B = (12.51, 7.71), length 14.600 m, curved so that v_skid binds, and
#     crossed by the obstacle while the nominal plan passes (the paper's premise);
#   - the wheel layout: four driven, steered wheels at (+-0.20, +-0.12) m;
#   - the per-wheel limits (35 N / 15 N, so that U1 = 140 N, U2 = 60 N by (25)-(26)),
#     the CoG height l = 0.15 m and the wheel radius 0.05 m.
name: kyriakopoulos1993_multibody
description: >-
  Paper's case study: a 60 kg robot (0.52 m x 0.30 m) on a 14.60 m path from A to B,
  one 0.28 m square obstacle moving with constant acceleration across it.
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
  - name: obstacle
    footprint: [[-0.14, -0.14], [0.14, -0.14], [0.14, 0.14], [-0.14, 0.14]]
    position: [4.0, 7.0]
    velocity: [0.04, -0.075]
    acceleration: [0.094, -0.041]
    yaw: 0.0
    yaw_rate: 0.0
# Sensor, gains and simulator settings are not in the paper ([choice]); the gains
# were picked from analysis/gain_sweep.py (docs/case_study.md): a strong goal attraction
# K_p makes the robot pass in front of the obstacle and arrive before the nominal T.
sensor:
  rate_hz: 20.0
  sigma_xy: 0.02
  sigma_yaw: 0.02
  seed: 0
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
# (its error estimate stays far below the accuracy); max_step_size only bounds the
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
plant:
  model: multibody
