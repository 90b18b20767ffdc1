# Recorded traffic: every controller on the shipped CommonRoad scenes
# (diagrams/scenes/, NGSIM US-101 and Peachtree, a SUMO scene, a tutorial),
# each imported on the fly by pfs-drake import's rules (vehicle 2, BMW 320i;
# robot, sensor, controller and time limit from the import; the base
# scenario below is not used). Nothing here is tuned to a controller: the
# scenes are the files as published. Needs pip install -e '.[commonroad]'.
# Results and analysis: docs/real_scenes.md.
name: recorded
description: >-
  PFS, the baselines and the s-t planner on recorded CommonRoad scenes,
  against the optimal reference with the recorded obstacles' lifetimes.
seed: 0
controllers: [nominal, pfs, pfs_retime, stop_and_go, cbf_filter, st_planner]
scenes:
  - ../scenes/*.xml
reference:
  layer_dt: 0.05
  substeps: 5
  ds: 0.1
  dv: 0.2
  controls: 5
  occupancy_ds: 0.02
