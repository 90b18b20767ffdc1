"""How often a scenario's obstacle tracks are at the estimator's velocity
prior (docs/real_scenes.md, "The covering set bounded by physics").

    python analysis/track_priors.py SCENARIO.yaml [--model MODEL]

Runs the scenario's sensor and estimator bank alone on its obstacles
(`SimulateBankTracking`, the scenario's noise, rate and seed; `--model`
replaces `estimator.model`) to the scenario's time limit and prints, per
track: its samples while initialized, the samples whose velocity sigma is
still the prior (`estimator.initial_velocity_sigma`: nothing of the
velocity measured, the tracks `st_planner.unmeasured_velocity: confirm`
covers at their position only), its re-initializations after
`max_consecutive_gated` rejections and its gated and accepted
measurements; then the filter's settled velocity sigma (the steady state
of its model, rate and noise: `steady_velocity_sigma`) and the samples
above `st_planner.settle_factor` times it (young under the settle rule
that follows the sensor; the scenario's factor, else the import's 2.6);
then the velocity sigma's median and 90th percentile over the
initialized samples [m/s] and the totals.
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from pfs_drake.build import (
    build_estimator_params,
    build_obstacle_motion,
    build_sensor_params,
)
from pfs_drake.config import effective_random_seed
from pfs_drake.estimation.estimator import EstimatorStatus
from pfs_drake.estimation.process_noise import steady_velocity_sigma
from pfs_drake.estimation.tracking import SimulateBankTracking
from pfs_drake.estimator_config import MOTION_MODELS
from pfs_drake.prediction.covering import block_sigma
from pfs_drake.scenario import load_scenario
from pfs_drake.scenes.traffic import SETTLE

_FIELDS = EstimatorStatus.get_fields()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scenario", help="scenario YAML file")
    ap.add_argument("--model", choices=MOTION_MODELS, help="estimator.model")
    args = ap.parse_args(argv)
    scenario = load_scenario(args.scenario)
    est_config = scenario.estimator
    if args.model:
        est_config = dataclasses.replace(est_config, model=args.model)
    motions = [build_obstacle_motion(o) for o in scenario.obstacles]
    estimator = build_estimator_params(scenario.sensor, est_config)
    tracks = SimulateBankTracking(
        motions,
        build_sensor_params(scenario.sensor),
        estimator,
        t_end=float(scenario.simulator.time_limit),
        seed=effective_random_seed(scenario),
    )
    prior = est_config.initial_velocity_sigma
    on = tracks.status[:, :, _FIELDS.index("initialized")] >= 0.5
    sigma_v = np.full(on.shape, np.nan)
    for j, k in zip(*np.nonzero(on)):
        sigma_v[j, k] = block_sigma(tracks.covariance[j, k], "velocity")
    # The same relative margin as the planner's rule (covering.py).
    at_prior = on & (sigma_v >= prior * (1.0 - 1e-9))
    last = tracks.status[:, -1, :]
    print(f"{scenario.name}: model {est_config.model}, prior {prior:g} m/s")
    print("track samples at_prior reinitialized gated accepted")
    for j, o in enumerate(scenario.obstacles):
        print(
            o.name,
            int(on[j].sum()),
            int(at_prior[j].sum()),
            int(last[j, _FIELDS.index("reinitialized")]),
            int(last[j, _FIELDS.index("gated")]),
            int(last[j, _FIELDS.index("accepted")]),
        )
    values = sigma_v[on]
    settled = steady_velocity_sigma(estimator)
    factor = scenario.st_planner.settle_factor or SETTLE["settle_factor"]
    print(
        f"settled sigma_v {settled:.3f} m/s; samples above {factor:g} x it "
        f"{int(np.sum(values > factor * settled))} of {int(on.sum())}"
    )
    print(
        f"sigma_v median {np.median(values):.3f} m/s, p90 "
        f"{np.percentile(values, 90):.3f} m/s; samples at the prior "
        f"{int(at_prior.sum())} of {int(on.sum())}; re-initializations "
        f"{int(last[:, _FIELDS.index('reinitialized')].sum())}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
