# st_planner's falsified crossing (issue 23, docs/results/st_planner_robust.md):
# the obstacle decelerates, stops just past the path and comes back along
# its line. With the reachability guard on (reach_acceleration 0.1 m/s^2,
# reach_horizon 4 s) the robot keeps clear; with reach_acceleration 0 it is
# hit at rest (-0.227 m). Written from falsify.yaml's crossing scenario 0.
# The return set and the guard's bound from the estimate (the defaults
# since) are pinned off: the numbers above are the fixed guard's.
name: decel_return
description: 'Scenario 0 of the falsify spec''s crossing family with the obstacle
  of st_planner''s falsified crossing (issue 23): 47 deg, 0.31 m/s at 0.43 T, -0.094
  m/s^2 along its motion, a 0.35 m box through the robot''s nominal position; it stops
  just past the path and comes back along its line.'
controller_name: st_planner
path:
  waypoints:
  - [0.0, 0.0]
  - [-2.9490037813911254, 2.553507786945995]
  - [-5.837195942619065, 5.175600722079011]
  - [-9.06572982469035, 7.365028568108815]
  - [-11.618656705512908, 10.314535249204248]
  end_curvature: zero
  theta_offset: 0.0
  terrain:
    type: flat
    slope_x: 0.0
    slope_y: 0.0
    z0: 0.0
    grid_x: []
    grid_y: []
    grid_z: []
robot:
  mass: 60.0
  inertia_zz: 32.0
  inertia: []
  footprint:
  - [-0.26, -0.15]
  - [0.26, -0.15]
  - [0.26, 0.15]
  - [-0.26, 0.15]
  wheels:
  - position: [0.2, 0.12]
    radius: 0.05
    driven: true
    steerable: true
    steer_angle: 0.0
  - position: [0.2, -0.12]
    radius: 0.05
    driven: true
    steerable: true
    steer_angle: 0.0
  - position: [-0.2, 0.12]
    radius: 0.05
    driven: true
    steerable: true
    steer_angle: 0.0
  - position: [-0.2, -0.12]
    radius: 0.05
    driven: true
    steerable: true
    steer_angle: 0.0
  cog_height: 0.15
  friction: 0.12
  wheel_force_max: 35.0
  wheel_brake_max: 15.0
  U1: 140.0
  U2: 60.0
  c1: 1.0
  top_speed: 8.0
plan:
  grid_points: 500
  v_start: 0.0
  v_goal: 0.0
  skid_solver: clarabel
  skid_sdd_free: false
  v_max_mode: controllable
  band_limits: actuator
  friction_utilisation: 1.0
obstacles:
- name: crossing
  footprint:
  - [-0.175, -0.175]
  - [0.175, -0.175]
  - [0.175, 0.175]
  - [-0.175, 0.175]
  position: [-4.711276615431277, 5.637828840160505]
  velocity: [-0.5847104815482067, -0.12683809922361602]
  acceleration: [0.09186346834525153, 0.01992744799468741]
  yaw: -2.9279776374225177
  yaw_rate: 0.0
  acceleration_after: []
  trajectory: []
  trajectory_interpolation: cubic_hermite
sensor:
  rate_hz: 20.0
  sigma_xy: 0.02
  sigma_yaw: 0.02
  seed: 1146335819
  dropouts: []
  drop_probability: 0.0
  outlier_rate_hz: 0.0
  outlier_sigmas: 10.0
  stalls: []
  track_timeout: 2.5
estimator:
  model: constant_acceleration
  acceleration_psd: 0.1
  initial_velocity_sigma: 1.0
  imm_stay_probability: 0.95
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
  alarm_off_delay: 0.0
  alarm_off_distance: 0.0
  cbf_alpha_1: 1.0
  cbf_alpha_2: 1.0
  allocation_formulation: none
  allocation_timing: with_tick
st_planner:
  horizon: 8.0
  dt_plan: 0.1
  replan_period: 0.1
  ds: 0.1
  dv: 0.15
  dp_substeps: 2
  num_accelerations: 7
  k_sigma: 2.0
  inflation_max: 0.5
  occupancy: inflated
  prediction: constant_velocity
  acceleration_bound: 0.0
  occupancy_alpha: 0.05
  occupancy_acceleration: 1.0
  occupancy_scores: estimate
  occupancy_warmup: bound
  w_time: 1.0
  w_nominal: 1.0
  w_acc: 0.05
  w_jerk: 0.002
  w_keep: 2.0
  resume_speed_tol: 0.1
  qp_jerk_max: 30.0
  final_braking: 0.8
  final_speed_gain: 4.0
  qp_solver: clarabel
  yield_on_delay: 0.3
  pass_on_delay: 1.0
  w_hold: 20.0
  decision_rule: first
  commit_pass: true
  failsafe: true
  stitch_ds: 0.1
  stitch_dv: 0.2
  jerk_max: 10.0
  drive_on_force: 20.0
  depart_distance: 0.0
  occupancy_floor: false
  lookahead_levels: graded
  velocity_cover: true
  settle_sigma_v: 0.1
  obstacle_speed_max: 0.0
  unmeasured_velocity: cover
  stitch_da: 0.0
  dip_budget: 0.0
  side_memory: 1.0
  dip_margin: 0.1
  stop_sigma_v: 0.4
  arc_entry: any
  side_clearance: 0.0
  return_set: false
  reach_bound: fixed
  reach_acceleration: 0.1
  reach_horizon: 4.0
simulator:
  integration_scheme: runge_kutta3
  max_step_size: 0.01
  accuracy: 1.0e-06
  use_error_control: true
  target_realtime_rate: 0.0
  publish_every_time_step: false
  time_limit: 19.26568500892968
  arrival_tolerance_s: 0.02
  arrival_tolerance_v: 0.02
