"""The data of analysis/coverage.py (split from it): the datasets (the
shipped recorded scenes, a generated family of crossings), their cases,
and the evaluation of a motion model's predicted sets on them
(`evaluate`, `per_step`), shared by the page's tables (coverage.py) and
its per-scene section (coverage_scenes.py). Units: m, s.
"""

from __future__ import annotations

import dataclasses
import glob
import os
import sys

import numpy as np

from pfs_drake.build import (
    build_estimator_params,
    build_obstacle_motion,
    build_sensor_params,
    build_st_planner_params,
)
from pfs_drake.config import SensorConfig, StPlannerConfig, effective_random_seed
from pfs_drake.estimation.tracking import SimulateBankTracking
from pfs_drake.estimator_config import EstimatorConfig
from pfs_drake.model.obstacle import TrajectoryMotion
from pfs_drake.prediction.calibration import (
    OccupancyPredictor,
    coverage,
    track_predictions,
)

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
HORIZON = 4.0  # s: the target horizon
# (label, st_planner settings): the inflated default, the calibrated set
# scored against later estimates (bounded-acceleration warm-up), against
# later measurements, and against measurements with the pooled warm-up.
OCCUPANCIES = (
    # k_sigma sigma(t) capped at inflation_max (velocity_cover off: the set
    # these rows have measured since before velocity_cover, which is defined
    # for straight-line models only).
    ("inflated", {"occupancy": "inflated", "velocity_cover": False}),
    # The planner's default set since issue 23 (velocity_cover: the
    # position term capped, plus k_sigma sigma_v t): straight-line models
    # only (`COVERING_MODELS`).
    ("covering", {"occupancy": "inflated", "velocity_cover": True}),
    ("calibrated", {"occupancy": "calibrated"}),
    (
        "calibrated, measured",
        {"occupancy": "calibrated", "occupancy_scores": "measurement"},
    ),
    (
        "calibrated, measured, pooled",
        {
            "occupancy": "calibrated",
            "occupancy_scores": "measurement",
            "occupancy_warmup": "pooled",
        },
    ),
    (
        "calibrated, measured, scaled",
        {
            "occupancy": "calibrated",
            "occupancy_scores": "measurement",
            "occupancy_warmup": "scaled",
        },
    ),
)
# estimator.initial_velocity_sigma for road traffic [m/s] (the default 1 m/s
# gates every measurement of a fast car: estimator_config.py).
ROAD_VELOCITY_SIGMA = 40.0


@dataclasses.dataclass
class Case:
    """One scenario's obstacles to predict: their true motions, the sensor
    (a `SensorConfig`), the planner's section, the seed and the span [s]."""

    name: str
    motions: list
    sensor: SensorConfig
    st_planner: StPlannerConfig
    seed: int
    t_end: float
    estimator: EstimatorConfig = dataclasses.field(default_factory=EstimatorConfig)


@dataclasses.dataclass
class Dataset:
    """A name and its `Case`s."""

    name: str
    cases: list


def recorded_dataset(
    pattern: str, velocity_sigma: float | None = None, process_noise: bool = False
) -> Dataset:
    """Every dynamic obstacle of the CommonRoad files `pattern`, its whole
    recorded trajectory (`obstacle_samples`, cubic Hermite as the import
    makes it), sensed at the scene's time step with the import's 2 cm /
    0.02 rad noise. Read directly, not through `pfs-drake import`: the
    import keeps the obstacles of a planning problem's run (3.1 s on
    US101-3_3) and refuses USA_Peach-4_8 for one car's 48 m/s^2 glitch
    (docs/real_scenes.md): here only that car is left out (named on
    stderr), the scene's other obstacles are kept. `velocity_sigma`: the
    estimator's `initial_velocity_sigma` [m/s] (None: its default).
    `process_noise`: each scene's estimator takes the process noise the
    import writes (`scenes.traffic.recorded_process_noise` of its
    samples), else the defaults."""
    from pfs_drake.scenes.traffic import recorded_process_noise

    estimator = EstimatorConfig()
    if velocity_sigma is not None:
        estimator.initial_velocity_sigma = velocity_sigma
    from commonroad.prediction.prediction import TrajectoryPrediction

    from pfs_drake.scenes.commonroad_import import obstacle_samples, read_commonroad

    cases = []
    for filename in sorted(glob.glob(pattern)):
        scenario, _ = read_commonroad(filename)
        dt = float(scenario.dt)
        motions, tables = [], []
        for obstacle in scenario.dynamic_obstacles:
            if not isinstance(obstacle.prediction, TrajectoryPrediction):
                continue
            samples = obstacle_samples(obstacle, 0, dt, (0.0, 0.0))
            if len(samples) < 3:
                continue
            try:
                motions.append(TrajectoryMotion(samples))
                tables.append(samples)
            except ValueError as e:  # a recording TrajectoryMotion refuses
                print(
                    f"coverage: {os.path.basename(filename)} obstacle "
                    f"{obstacle.obstacle_id} left out: {e}",
                    file=sys.stderr,
                )
        if motions:
            cases.append(
                Case(
                    os.path.basename(filename),
                    motions,
                    SensorConfig(rate_hz=1.0 / dt),
                    StPlannerConfig(),
                    0,
                    max(m.lifetime[1] for m in motions),
                    dataclasses.replace(
                        estimator,
                        **(recorded_process_noise(tables, dt) if process_noise else {}),
                    ),
                )
            )
    prior = estimator.initial_velocity_sigma
    noise = ", recorded process noise" if process_noise else ""
    return Dataset(f"recorded scenes, v prior {prior:g} m/s{noise}", cases)


def generated_dataset(campaign: str, count: int) -> Dataset:
    """The first `count` scenarios of each family of `campaign`
    (crossings.yaml), with its shipped sensor noise and seeds."""
    from pfs_drake.campaign.families import generate, scenario_entry
    from pfs_drake.campaign.spec import load_campaign

    spec = load_campaign(campaign)
    cases, index = [], 0
    for fi, fam in enumerate(spec.families):
        for k in range(min(count, fam.count)):
            sid = scenario_entry(spec, index + k)[2]
            scenario = generate(spec, fi, k, index + k, sid).scenario
            cases.append(
                Case(
                    sid,
                    [build_obstacle_motion(o) for o in scenario.obstacles],
                    scenario.sensor,
                    scenario.st_planner,
                    effective_random_seed(scenario),
                    float(scenario.simulator.time_limit),
                )
            )
        index += fam.count
    return Dataset(f"generated ({os.path.basename(campaign)})", cases)


def _truth(motions):
    def truth_at(j, t):
        state = motions[j].state_at(np.asarray(t, float))
        xy = state[..., :2].reshape(-1, 2).copy()
        present = getattr(motions[j], "present_at", None)
        if present is not None:
            xy[~np.atleast_1d(present(t))] = np.nan
        return xy

    return truth_at


_TRACKS: dict = {}  # (case name, model) -> tracks: simulated once per run


def _tracks(case: Case, model: str):
    key = (case.name, id(case), model)
    if key not in _TRACKS:
        _TRACKS[key] = _simulate(case, model)
    return _TRACKS[key]


def _simulate(case: Case, model: str):
    sensor = build_sensor_params(case.sensor)
    estimator = build_estimator_params(
        case.sensor, dataclasses.replace(case.estimator, model=model)
    )
    return SimulateBankTracking(
        case.motions, sensor, estimator, t_end=case.t_end, seed=case.seed
    )


def evaluate(dataset: Dataset, model: str, settings: dict, phases: bool = False):
    """(centres, radii, truth, ages) of every prediction of `dataset` with
    `model` and the st_planner `settings` (`track_predictions`), all cases
    stacked; with `phases` also (k, n_h) bool: the step's radius was the
    calibrated one (False: the warm-up) when the prediction was made."""
    parts = []
    for case in dataset.cases:
        # The estimator's own model's prediction (the planner's default is
        # constant velocity: st_planner.prediction).
        planner = dataclasses.replace(
            case.st_planner, horizon=HORIZON, prediction="estimator", **settings
        )
        params = build_st_planner_params(
            planner,
            model,
            case.estimator.initial_velocity_sigma,
            build_estimator_params(
                case.sensor, dataclasses.replace(case.estimator, model=model)
            ),
        )
        tracks = _tracks(case, model)
        predictor = OccupancyPredictor(params)
        calibrated = []
        if phases:
            predict = predictor.predict

            def recorded(*args, predict=predict, predictor=predictor):
                calibrated.append(np.isfinite(predictor.calibration.radii))
                return predict(*args)

            predictor.predict = recorded
        out = track_predictions(
            tracks.times,
            tracks.estimate,
            tracks.covariance,
            tracks.status[:, :, 0] > 0.5,
            _truth(case.motions),
            predictor,
            params.replan_period,
            tracks.measurement,
        )
        if phases:
            out = (*out, np.array(calibrated).reshape(len(out[0]), -1))
        parts.append(out)
    return tuple(np.concatenate([p[i] for p in parts]) for i in range(len(parts[0])))


def per_step(centres, radii, truth) -> dict:
    """Every step's predictions, coverage, median radius and median error
    (`coverage`; the step 0 left out)."""
    cov, err = coverage(centres, radii, truth)
    error = np.hypot(*(truth - centres).transpose(2, 0, 1))
    valid = np.isfinite(error)
    n = valid.sum(axis=0)
    radius = np.array(
        [np.median(radii[valid[:, h], h]) if n[h] else np.nan for h in range(len(n))]
    )
    return {"n": n, "coverage": cov, "radius": radius, "error": err}
