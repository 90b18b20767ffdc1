"""Prediction error and coverage of the predicted obstacle sets, per motion
model (`estimator.model`) and occupancy (`st_planner.occupancy`), on the
shipped recorded scenes (diagrams/scenes/*.xml, imported as
`pfs-drake import` does) and on a generated family of crossings
(diagrams/campaigns/crossings.yaml).

For every obstacle the scenario's sensor and the model's estimator bank run
alone (`SimulateBankTracking`, the scenario's noise and seed); every 0.1 s
(the planner's replan period) the planner's predictor
(`OccupancyPredictor`, as `StPlanner.plan` calls it) predicts each tracked
obstacle at the knots 0.1 .. 4 s, and the truth at those times scores it:
coverage = the fraction of true positions within the predicted set's radius,
median error = the median distance from the predicted centre
(`pfs_drake.prediction.calibration.coverage`). Writes docs/results/coverage.md.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time

import numpy as np

from pfs_drake.build import (
    build_estimator_params,
    build_obstacle_motion,
    build_sensor_params,
    build_st_planner_params,
)
from pfs_drake.estimation.tracking import SimulateBankTracking
from pfs_drake.estimator_config import MOTION_MODELS, EstimatorConfig
from pfs_drake.prediction.calibration import (
    OccupancyPredictor,
    coverage,
    track_predictions,
)

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
HORIZON = 4.0  # s: the target horizon
REPORT_AT = (1.0, 2.0, 4.0)  # s
OCCUPANCIES = ("inflated", "calibrated")


@dataclasses.dataclass
class Dataset:
    """Scenarios whose obstacles are predicted: name, and per scenario the
    loaded `Scenario`."""

    name: str
    scenarios: list


def recorded_dataset(campaign: str) -> Dataset:
    """The recorded scenes of `campaign` (recorded.yaml), imported; scenes
    the loader refuses are left out (and named on stderr)."""
    from pfs_drake.campaign.scenes import load_scene
    from pfs_drake.campaign.spec import load_campaign

    spec = load_campaign(campaign)
    scenarios = []
    for k, scene in enumerate(spec.scenes):
        try:
            scenarios.append(load_scene(spec, k)[0])
        except ValueError as e:
            print(f"coverage: {os.path.basename(scene)} left out: {e}", file=sys.stderr)
    return Dataset("recorded scenes", scenarios)


def generated_dataset(campaign: str, count: int) -> Dataset:
    """The first `count` scenarios of each family of `campaign`
    (crossings.yaml), with its shipped sensor noise."""
    from pfs_drake.campaign.families import generate, scenario_entry
    from pfs_drake.campaign.spec import load_campaign

    spec = load_campaign(campaign)
    scenarios, index = [], 0
    for fi, fam in enumerate(spec.families):
        for k in range(min(count, fam.count)):
            sid = scenario_entry(spec, index + k)[2]
            scenarios.append(generate(spec, fi, k, index + k, sid).scenario)
        index += fam.count
    return Dataset(f"generated ({os.path.basename(campaign)})", scenarios)


def _truth(motions):
    def truth_at(j, t):
        state = motions[j].state_at(np.asarray(t, float))
        xy = state[..., :2].reshape(-1, 2).copy()
        present = getattr(motions[j], "present_at", None)
        if present is not None:
            xy[~np.atleast_1d(present(t))] = np.nan
        return xy

    return truth_at


def evaluate(dataset: Dataset, model: str, occupancy: str):
    """(centres, radii, truth) of every prediction of `dataset` with
    `model` and `occupancy` (`track_predictions`), all scenarios stacked."""
    parts = []
    for scenario in dataset.scenarios:
        motions = [build_obstacle_motion(o) for o in scenario.obstacles]
        if not motions:
            continue
        sensor = build_sensor_params(scenario.sensor)
        estimator = build_estimator_params(
            scenario.sensor, EstimatorConfig(model=model)
        )
        planner = dataclasses.replace(
            scenario.st_planner, horizon=HORIZON, occupancy=occupancy
        )
        params = build_st_planner_params(planner, model)
        seed = int(
            scenario.random_seed
            if scenario.random_seed is not None
            else scenario.sensor.seed
        )
        # The recorded obstacles' whole lifetimes (a scene's run is often
        # shorter than its recording: 3.1 s on US101-3_3).
        ends = [
            m.lifetime[1] for m in motions if getattr(m, "lifetime", None) is not None
        ]
        t_end = max([float(scenario.simulator.time_limit), *ends])
        tracks = SimulateBankTracking(
            motions, sensor, estimator, t_end=t_end, seed=seed
        )
        parts.append(
            track_predictions(
                tracks.times,
                tracks.estimate,
                tracks.covariance,
                tracks.status[:, :, 0] > 0.5,
                _truth(motions),
                OccupancyPredictor(params),
                params.replan_period,
            )
        )
    return tuple(np.concatenate([p[i] for p in parts]) for i in range(3))


def table(rows) -> str:
    """The markdown table of `rows` (dicts)."""
    head = (
        "| data | model | occupancy | predictions | median error 1 / 2 / 4 s [m] "
        "| coverage 1 / 2 / 4 s | lowest coverage 0.1-4 s (at) "
        "| median radius 4 s [m] |\n|---|---|---|---|---|---|---|---|\n"
    )
    lines = []
    for r in rows:
        lines.append(
            f"| {r['data']} | {r['model']} | {r['occupancy']} | {r['n']} | "
            + " / ".join(f"{x:.2f}" for x in r["error"])
            + " | "
            + " / ".join(f"{100 * x:.1f} %" for x in r["coverage"])
            + f" | {100 * r['worst']:.1f} % ({r['worst_at']:.1f} s) | "
            f"{r['radius']:.2f} |"
        )
    return head + "\n".join(lines) + "\n"


def run(*, out: str, recorded: str, generated: str, count: int, models=MOTION_MODELS):
    """Evaluates every model x occupancy on both datasets; writes `out`
    (markdown) and returns the rows."""
    start = time.time()
    datasets = [recorded_dataset(recorded), generated_dataset(generated, count)]
    rows = []
    for data in datasets:
        for model in models:
            for occupancy in OCCUPANCIES:
                centres, radii, truth = evaluate(data, model, occupancy)
                cov, err = coverage(centres, radii, truth)
                knots = np.arange(len(cov)) * 0.1
                idx = [int(round(t / 0.1)) for t in REPORT_AT]
                inner = slice(1, len(cov))
                worst = int(np.nanargmin(cov[inner])) + 1
                rows.append(
                    dict(
                        data=data.name,
                        model=model,
                        occupancy=occupancy,
                        n=len(centres),
                        error=[err[i] for i in idx],
                        coverage=[cov[i] for i in idx],
                        worst=cov[worst],
                        worst_at=knots[worst],
                        radius=float(np.nanmedian(radii[:, idx[-1]])),
                        per_step=cov.tolist(),
                    )
                )
                print(
                    f"{data.name} {model} {occupancy}: cov "
                    + " ".join(f"{c:.3f}" for c in rows[-1]["coverage"])
                    + " err "
                    + " ".join(f"{e:.2f}" for e in rows[-1]["error"]),
                    flush=True,
                )
    names = ", ".join(f"{len(d.scenarios)} {d.name}" for d in datasets)
    text = (
        "# Prediction coverage per motion model\n\n"
        "Generated by `analysis/coverage.py` (docs/prediction.md explains the "
        "models, the sets and the calibration). Data: "
        f"{names} ({count} per family); every tracked obstacle predicted every "
        "0.1 s at 0.1 .. 4 s by the planner's predictor, scored against the "
        "true position. Coverage: the fraction of true positions inside the "
        "predicted set (radius around the predicted centre; `inflated`: "
        "min(2 sigma, 0.5 m), the planner's default; `calibrated`: adaptive "
        "conformal, target 95 %). The lowest coverage is over every 0.1 s "
        f"step up to 4 s. Run time {time.time() - start:.0f} s.\n\n"
        "```bash\nPYTHONPATH=. python analysis/coverage.py\n```\n\n" + table(rows)
    )
    os.makedirs(os.path.dirname(out), exist_ok=True)
    with open(out, "w") as f:
        f.write(text)
    return rows


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument(
        "--out", default=os.path.join(ROOT, "docs", "results", "coverage.md")
    )
    parser.add_argument(
        "--recorded",
        default=os.path.join(ROOT, "diagrams", "campaigns", "recorded.yaml"),
    )
    parser.add_argument(
        "--generated",
        default=os.path.join(ROOT, "diagrams", "campaigns", "crossings.yaml"),
    )
    parser.add_argument("--count", type=int, default=5, help="scenarios per family")
    parser.add_argument("--models", nargs="+", default=list(MOTION_MODELS))
    args = parser.parse_args()
    run(
        out=args.out,
        recorded=args.recorded,
        generated=args.generated,
        count=args.count,
        models=args.models,
    )


if __name__ == "__main__":
    main()
