# The reachability guard (issue 23, st_planner.reach_acceleration,
# docs/results/st_planner_robust.md): the shipped campaign (crossings.yaml:
# its base scenario, shipped sensor noise, seed, path and reference
# settings) with st_planner only, on the first scenarios of every family
# (8 crossing, 6 two-crossing, 10 head-on, 6 slower-ahead, 5 stationary, 5
# near-miss: each the shipped campaign's own, the families in their places).
# The guard on: reach_acceleration 0.1 m/s^2, reach_horizon 4 s.
name: st_reach_subset
description: >-
  The first scenarios of every family of the shipped campaign, st_planner with the reachability guard (a_max 0.1 m/s^2, 4 s).
seed: 19930201
controllers: [st_planner]
time_limit_factor: 2.0
time_limit_margin: 5.0
path:
  length: [10.0, 20.0]
  segments: 4
  max_turn_deg: 30.0
reference:
  layer_dt: 0.05
  substeps: 5
  ds: 0.1
  dv: 0.2
  controls: 5
  occupancy_ds: 0.02
families:
  - {family: crossing, count: 8, nominal_stretch: [1.0, 1.6], shape: mixed,
     size: [0.2, 0.5], t_c_fraction: [0.3, 0.7], angle_deg: [45.0, 135.0],
     speed: [0.3, 1.2], acceleration: [-0.1, 0.1]}
  - {family: two_crossings, count: 6, nominal_stretch: [1.0, 1.6], shape: mixed,
     size: [0.2, 0.5], t_c_fraction: [0.25, 0.75], angle_deg: [45.0, 135.0],
     speed: [0.3, 1.2], acceleration: [-0.1, 0.1]}
  - {family: head_on, count: 10, nominal_stretch: [1.0, 1.6], shape: mixed,
     size: [0.2, 0.5], t_c_fraction: [0.3, 0.7], speed: [0.3, 1.2]}
  - {family: slower_ahead, count: 6, nominal_stretch: [1.0, 1.6], shape: mixed,
     size: [0.2, 0.5], t_c_fraction: [0.3, 0.7], speed_fraction: [0.2, 0.6]}
  - {family: stationary, count: 5, nominal_stretch: [1.0, 1.6], shape: mixed,
     size: [0.2, 0.5], t_c_fraction: [0.3, 0.7]}
  - {family: near_miss, count: 5, nominal_stretch: [1.0, 1.6], shape: mixed,
     size: [0.2, 0.5], t_c_fraction: [0.3, 0.7], angle_deg: [45.0, 135.0],
     speed: [0.3, 1.2], acceleration: [-0.1, 0.1], time_offset: [1.0, 3.0],
     min_nominal_clearance: 0.3}
base:
  st_planner: {reach_acceleration: 0.1, reach_horizon: 4.0, arc_entry: any, side_clearance: 0.0, return_set: false, reach_bound: fixed}
  name: base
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
    grid_points: 500
    v_start: 0.0
    v_goal: 0.0
    skid_solver: clarabel
    v_max_mode: controllable
  sensor:
    rate_hz: 20.0
    sigma_xy: 0.02
    sigma_yaw: 0.02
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
    cbf_alpha_1: 1.0
    cbf_alpha_2: 1.0
    # Skidding is counted from the wheel allocation; every 10th tick keeps its
    # cost small (the case study allocates every tick).
    allocation_formulation: socp
    allocation_period: 0.1
  simulator:
    integration_scheme: runge_kutta3
    accuracy: 1.0e-6
    max_step_size: 0.01
    time_limit: 30.0
    arrival_tolerance_s: 0.02
    arrival_tolerance_v: 0.02
