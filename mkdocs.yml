# The documentation site: `make docs` (or `.venv/bin/mkdocs build --strict`).
# `--strict` (in .ci/run) turns every warning into a failure: broken links
# and anchors between the pages, and pages missing from the nav.
site_name: pfs-drake
site_description: >-
  Kyriakopoulos & Saridis (1993) collision prediction and avoidance (PFS)
  along a fixed path, as pydrake systems
docs_dir: docs
site_dir: out/site
theme:
  name: mkdocs
markdown_extensions:
  - toc:
      permalink: false
  - tables
validation:
  nav:
    omitted_files: warn
    not_found: warn
    absolute_links: warn
  links:
    not_found: warn
    absolute_links: warn
    unrecognized_links: warn
    anchors: warn
nav:
  - Home: index.md
  - Usage: usage.md
  - Writing a scenario: scenario_guide.md
  - Scenario file reference: scenario.md
  - Campaign spec reference: campaign_spec.md
  - Case study: case_study.md
  - Controllers: controllers.md
  - The multibody robot: multibody.md
  - Campaigns: campaigns.md
  - Recorded scenes: real_scenes.md
  - Prediction models: prediction.md
  - Verification: verification.md
  - Reliability: reliability.md
  - Benchmarks: benchmarks.md
  - Known limitations: limitations.md
  - Dependencies and layout: dependencies.md
  - Derivations:
      - Equations: equations.md
      - Wheel-force allocation: allocation.md
      - Alarm function: alarm_function.md
      - Lyapunov verification: lyapunov.md
  - Numerics:
      - Numerics: numerics.md
      - Reference sensitivity: results/reference_sensitivity.md
  - Results:
      - The shipped campaign: results/campaign_crossings.md
      - "st_planner: sticky decisions": results/st_planner_sticky.md
      - "PFS: alarm off-delay": results/pfs_dwell.md
      - "st_planner: robust to noise": results/st_planner_robust.md
      - Prediction coverage: results/coverage.md
      - Integrator accuracy: results/integrator_accuracy.md
      - Benchmarks:
          - Simulation speed: results/bench_simulate.md
          - Off-line stage: results/bench_offline.md
          - Campaign throughput: results/bench_campaign.md
          - Skid programs: results/bench_skid.md
          - Planner against toppra: results/bench_planner.md
          - Alarm classifier: results/bench_alarm_classifier.md
          - Wheel allocation: results/bench_allocation.md
          - s-t planner replan: results/bench_st_planner.md
          - Replay and views: results/bench_replay.md
          - Alarm function: results/bench_alarm.md
          - Distance kernels: results/bench_distance.md
          - Estimator: results/bench_estimator.md
          - Scaling with obstacles: results/bench_scaling.md
          - Campaign memory: results/bench_memory.md
          - st_planner's safety sets: results/bench_safety_sets.md
      - The case study on the multibody robot: results/multibody_case_study.md
