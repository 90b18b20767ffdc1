# The shipped campaign (crossings.yaml: every family, count, range, base
# scenario, sensor noise and seed) with st_planner only, for its decision
# stability measurement (issue 23, docs/results/st_planner_sticky.md),
# with the committed side remembered for 1 s (st_planner.side_memory, the
# last line, the default since); st_smooth_full.yaml is the same with
# side_memory 0 (the planner before).
name: st_smooth_memory
description: >-
  Six scenario families (crossing, two crossings, head-on, slower ahead,
  stationary, near miss) on random paths with boxes and random convex polygons.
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
  - {family: crossing, count: 60, nominal_stretch: [1.0, 1.6], shape: mixed,
     size: [0.2, 0.5], t_c_fraction: [0.3, 0.7], angle_deg: [45.0, 135.0],
     speed: [0.3, 1.2], acceleration: [-0.1, 0.1]}
  - {family: two_crossings, count: 40, nominal_stretch: [1.0, 1.6], shape: mixed,
     size: [0.2, 0.5], t_c_fraction: [0.25, 0.75], angle_deg: [45.0, 135.0],
     speed: [0.3, 1.2], acceleration: [-0.1, 0.1]}
  - {family: head_on, count: 25, nominal_stretch: [1.0, 1.6], shape: mixed,
     size: [0.2, 0.5], t_c_fraction: [0.3, 0.7], speed: [0.3, 1.2]}
  - {family: slower_ahead, count: 25, nominal_stretch: [1.0, 1.6], shape: mixed,
     size: [0.2, 0.5], t_c_fraction: [0.3, 0.7], speed_fraction: [0.2, 0.6]}
  - {family: stationary, count: 25, nominal_stretch: [1.0, 1.6], shape: mixed,
     size: [0.2, 0.5], t_c_fraction: [0.3, 0.7]}
  - {family: near_miss, count: 25, nominal_stretch: [1.0, 1.6], shape: mixed,
     size: [0.2, 0.5], t_c_fraction: [0.3, 0.7], angle_deg: [45.0, 135.0],
     speed: [0.3, 1.2], acceleration: [-0.1, 0.1], time_offset: [1.0, 3.0],
     min_nominal_clearance: 0.3}
base:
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
  # pinned: measured before these joined the defaults (side_memory 1.0 s, stop_sigma_v 0.4 m/s, arc_entry braking)
  st_planner: {side_memory: 1.0, stop_sigma_v: 0.0, arc_entry: any, side_clearance: 0.0, return_set: false, reach_bound: fixed}
