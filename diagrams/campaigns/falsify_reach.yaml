# falsify.yaml with st_planner's reachability guard on (issue 23,
# st_planner.reach_acceleration 0.1 m/s^2, reach_horizon 4 s;
# docs/results/st_planner_robust.md): the same families, ranges and seed, so
# a search here and one on falsify.yaml draw the same first generation.
# The falsification spec (issue 14 item 6, `pfs-drake falsify`): the shipped
# campaign (crossings.yaml) with one more declared range per family,
# `offset: [0.0, 0.4]` m, the obstacle's distance beside the robot's nominal
# position at t_c (0: through it; 0.4 m: the robot's half width 0.15 m plus
# the largest obstacle half size 0.25 m, a graze). Everything else is
# crossings.yaml's, so scenario k of a family has the same path and nominal
# plan as there. falsify searches t_c, angle, side, speed, acceleration, the
# box or polygon footprint and the offset inside these ranges.
name: falsify_reach
description: >-
  The shipped campaign's families with an off-path offset declared, for the
  falsifier's search.
seed: 19930201
controllers: [nominal, pfs, pfs_retime, stop_and_go, cbf_filter]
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
  - {family: crossing, count: 60, offset: [0.0, 0.4],
     nominal_stretch: [1.0, 1.6], shape: mixed,
     size: [0.2, 0.5], t_c_fraction: [0.3, 0.7], angle_deg: [45.0, 135.0],
     speed: [0.3, 1.2], acceleration: [-0.1, 0.1]}
  - {family: two_crossings, count: 40, offset: [0.0, 0.4],
     nominal_stretch: [1.0, 1.6], shape: mixed,
     size: [0.2, 0.5], t_c_fraction: [0.25, 0.75], angle_deg: [45.0, 135.0],
     speed: [0.3, 1.2], acceleration: [-0.1, 0.1]}
  - {family: head_on, count: 25, offset: [0.0, 0.4],
     nominal_stretch: [1.0, 1.6], shape: mixed,
     size: [0.2, 0.5], t_c_fraction: [0.3, 0.7], speed: [0.3, 1.2]}
  - {family: slower_ahead, count: 25, offset: [0.0, 0.4],
     nominal_stretch: [1.0, 1.6], shape: mixed,
     size: [0.2, 0.5], t_c_fraction: [0.3, 0.7], speed_fraction: [0.2, 0.6]}
  - {family: stationary, count: 25, offset: [0.0, 0.4],
     nominal_stretch: [1.0, 1.6], shape: mixed,
     size: [0.2, 0.5], t_c_fraction: [0.3, 0.7]}
  - {family: near_miss, count: 25, offset: [0.0, 0.4],
     nominal_stretch: [1.0, 1.6], shape: mixed,
     size: [0.2, 0.5], t_c_fraction: [0.3, 0.7], angle_deg: [45.0, 135.0],
     speed: [0.3, 1.2], acceleration: [-0.1, 0.1], time_offset: [1.0, 3.0],
     min_nominal_clearance: 0.3}
base:
  # the reachability guard on (docs/results/st_planner_robust.md)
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
    # The wheel allocation is logged only and does not change a run: off, to
    # spend the search's budget on simulations.
    allocation_formulation: none
  simulator:
    integration_scheme: runge_kutta3
    accuracy: 1.0e-6
    max_step_size: 0.01
    time_limit: 30.0
    arrival_tolerance_s: 0.02
    arrival_tolerance_v: 0.02
