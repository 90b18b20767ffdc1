# The fault campaign (issue 14 item 4): the shipped campaign's families, base
# scenario and controllers, every generated scenario run under each of the
# twelve faults of the fault table (docs/reliability.md) (pfs_drake/verification/faults.py
# FAULTS: the same names and levels), all starting at 0.25 T. Two scenarios
# per family (k = 0 with the time-optimal nominal, k = 1 stretched by 1.6):
# 12 scenarios x 12 faults x 6 controllers = 864 runs (docs/reliability.md's table has
# the first five: st_planner was added to the campaign after; `--resume` into
# the same folder runs only its rows). The wheel allocation is
# off: it is logged only and does not change a run (skid_ticks stay empty).
# Run by `pfs-drake campaign diagrams/campaigns/faults.yaml --out out/faults`;
# analysis/fault_study.py --campaign out/faults/results.csv tabulates it per
# fault and controller.
name: faults
description: >-
  Six scenario families under sensor faults (dropouts, drops, 10-sigma
  outliers, stalls, 5 and 10 cm noise) and obstacle model mismatch (an
  acceleration step of +-0.3 m/s^2 mid-run).
seed: 19930201
controllers: [nominal, pfs, pfs_retime, stop_and_go, cbf_filter, st_planner]
faults:
  - {name: none}
  - {name: dropout_1s, dropout: 1.0}
  - {name: dropout_2s, dropout: 2.0}
  - {name: drop_p0.5, drop_probability: 0.5}
  - {name: outliers_1hz, outlier_rate_hz: 1.0, outlier_sigmas: 10.0}
  - {name: outliers_5hz, outlier_rate_hz: 5.0, outlier_sigmas: 10.0}
  - {name: stall_1s, stall: 1.0}
  - {name: stall_2s, stall: 2.0}
  - {name: accel_+0.3, acceleration_change: 0.3}
  - {name: accel_-0.3, acceleration_change: -0.3}
  - {name: noise_5cm, sigma_xy: 0.05}
  - {name: noise_10cm, sigma_xy: 0.10}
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
  - {family: crossing, count: 2, nominal_stretch: [1.0, 1.6], shape: mixed,
     size: [0.2, 0.5], t_c_fraction: [0.3, 0.7], angle_deg: [45.0, 135.0],
     speed: [0.3, 1.2], acceleration: [-0.1, 0.1]}
  - {family: two_crossings, count: 2, nominal_stretch: [1.0, 1.6], shape: mixed,
     size: [0.2, 0.5], t_c_fraction: [0.25, 0.75], angle_deg: [45.0, 135.0],
     speed: [0.3, 1.2], acceleration: [-0.1, 0.1]}
  - {family: head_on, count: 2, nominal_stretch: [1.0, 1.6], shape: mixed,
     size: [0.2, 0.5], t_c_fraction: [0.3, 0.7], speed: [0.3, 1.2]}
  - {family: slower_ahead, count: 2, nominal_stretch: [1.0, 1.6], shape: mixed,
     size: [0.2, 0.5], t_c_fraction: [0.3, 0.7], speed_fraction: [0.2, 0.6]}
  - {family: stationary, count: 2, nominal_stretch: [1.0, 1.6], shape: mixed,
     size: [0.2, 0.5], t_c_fraction: [0.3, 0.7]}
  - {family: near_miss, count: 2, nominal_stretch: [1.0, 1.6], shape: mixed,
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
    allocation_formulation: none
  simulator:
    integration_scheme: runge_kutta3
    accuracy: 1.0e-6
    max_step_size: 0.01
    time_limit: 30.0
    arrival_tolerance_s: 0.02
    arrival_tolerance_v: 0.02
