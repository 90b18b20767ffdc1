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
import glob
import os
import sys
import time

import numpy as np
from _baseline import positive_int

from pfs_drake.build import (
    build_estimator_params,
    build_obstacle_motion,
    build_sensor_params,
    build_st_planner_params,
)
from pfs_drake.config import SensorConfig, StPlannerConfig, effective_random_seed
from pfs_drake.estimation.tracking import SimulateBankTracking
from pfs_drake.estimator_config import MOTION_MODELS, EstimatorConfig
from pfs_drake.model.obstacle import TrajectoryMotion
from pfs_drake.prediction.calibration import (
    OccupancyPredictor,
    conformal_prior,
    coverage,
    track_predictions,
)

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
HORIZON = 4.0  # s: the target horizon
REPORT_AT = (1.0, 2.0, 4.0)  # s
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
# The occupancies compared per scene and per step: before / after the
# scaled warm-up, and the scaled one calibrated at 96 % (occupancy_alpha
# 0.04: the budget left for the first predictions of a recording, made
# before any score exists); and the steps the page's table shows (the CSV
# has all).
PER_SCENE = (
    ("pooled", dict(OCCUPANCIES)["calibrated, measured, pooled"]),
    ("scaled", dict(OCCUPANCIES)["calibrated, measured, scaled"]),
    (
        "scaled, alpha 0.04",
        {**dict(OCCUPANCIES)["calibrated, measured, scaled"], "occupancy_alpha": 0.04},
    ),
)
# The per-scene occupancies with a calibration prior carried across
# recordings (`occupancy_prior`): each scene's warm-up takes at least the
# radii `conformal_prior` learns from the other scenes' prediction errors
# (leave-one-scene-out: nothing of the scene itself).
PRIOR_SCENE = (
    ("scaled + prior", dict(OCCUPANCIES)["calibrated, measured, scaled"]),
    ("scaled + prior, alpha 0.04", dict(PER_SCENE)["scaled, alpha 0.04"]),
    # And every step at least each shorter calibrated step's radius grown
    # in proportion to the horizon (`occupancy_envelope`: a step's own
    # scores are t_h old, the shorter steps' fresher).
    (
        "scaled + prior + envelope",
        {
            **dict(OCCUPANCIES)["calibrated, measured, scaled"],
            "occupancy_envelope": True,
        },
    ),
    (
        "scaled + prior + envelope, alpha 0.04",
        {**dict(PER_SCENE)["scaled, alpha 0.04"], "occupancy_envelope": True},
    ),
)
TABLE_STEPS = (0.1, 0.2, 0.3, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0)  # s
RADIUS_AT = (0.1, 1.0, 2.0, 4.0)  # s
SETTLED = 1.0  # s: the age of a "settled" track
# estimator.initial_velocity_sigma for road traffic [m/s] (the default 1 m/s
# gates every measurement of a fast car: estimator_config.py).
ROAD_VELOCITY_SIGMA = 40.0
# The models whose predicted set `velocity_cover` covers (covering.py).
COVERING_MODELS = ("constant_acceleration", "constant_velocity")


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


def step_scores(dataset: Dataset, model: str) -> dict:
    """The first step's (one sensor period) residuals on `dataset`: per
    sample of each track, |p_hat(t + dt) - c| (the estimate-based score),
    |z(t + dt) - c| (the measurement-based one) and |p(t + dt) - c| (the
    truth's), c the model's prediction from the estimate at t; split by
    whether the estimator coasted (its innovation gate rejected the
    measurement at t + dt). Also the estimate's error |p_hat - p| over its
    worst-axis sigma. Medians and 95th percentiles [m]."""
    from pfs_drake.prediction.occupancy import predict_poses

    rows = []  # (coasting, score_est, score_meas, truth error, error / sigma)
    for case in dataset.cases:
        tr = _tracks(case, model)
        dt = tr.times[1] - tr.times[0]
        truth_at = _truth(case.motions)
        for j in range(len(case.motions)):
            st = tr.status[j]
            truth = truth_at(j, tr.times)
            for i in range(len(tr.times) - 2):
                same_track = st[i + 1, 5] == st[i, 5]  # no re-initialization
                if not (st[i, 0] > 0.5 and st[i + 1, 0] > 0.5 and same_track):
                    continue
                # The sensor's output logged at a sample is the previous
                # sample's measurement (its stamp says so).
                z = tr.measurement[j, i + 2]
                fresh = abs(z[4] - tr.times[i + 1]) < 0.25 * dt
                if not (fresh and z[3] > 0.5 and np.all(np.isfinite(truth[i : i + 2]))):
                    continue
                est, cov = tr.estimate[j, i], tr.covariance[j, i]
                c, sig = predict_poses(est, cov, [0.0, dt], model)
                c = c[1, :2]
                rows.append(
                    (
                        st[i + 1, 6] > 0,
                        np.hypot(*(tr.estimate[j, i + 1, :2] - c)),
                        np.hypot(*(z[:2] - c)),
                        np.hypot(*(truth[i + 1] - c)),
                        np.hypot(*(est[:2] - truth[i])) / max(sig[0], 1e-12),
                    )
                )
    a = np.array(rows, float).reshape(-1, 5)
    out = {}
    for name, keep in (
        ("all", np.ones(len(a), bool)),
        ("coasting", a[:, 0] > 0.5),
        ("updated", a[:, 0] < 0.5),
    ):
        sel = a[keep]
        out[name] = {
            "n": int(len(sel)),
            **{
                key: (np.median(sel[:, col]), np.percentile(sel[:, col], 95))
                if len(sel)
                else (np.nan, np.nan)
                for key, col in (
                    ("estimate score", 1),
                    ("measurement score", 2),
                    ("truth error", 3),
                    ("estimate error / sigma_0", 4),
                )
            },
        }
    return out


PHASE_AT = (0.1, 0.5, 1.0)  # s


def phase_split(centres, radii, truth, calibrated, data, model, label) -> dict:
    """Coverage at `PHASE_AT` split by the step's phase (`evaluate`)."""
    error = np.hypot(*(truth - centres).transpose(2, 0, 1))
    out = {"data": data, "model": model, "occupancy": label, "cells": []}
    for at in PHASE_AT:
        h = int(round(at / 0.1))
        valid = np.isfinite(error[:, h])
        cell = []
        for phase in (True, False):
            keep = valid & (calibrated[:, h] == phase)
            inside = error[keep, h] <= radii[keep, h]
            cell.append((float(inside.mean()) if keep.any() else np.nan, keep.sum()))
        out["cells"].append(cell)
    return out


def phase_table(rows) -> str:
    """The markdown table of `phase_split` rows."""
    head = "| data | model | occupancy | " + " | ".join(
        f"{at:g} s calibrated (n) | {at:g} s warm-up (n)" for at in PHASE_AT
    )
    lines = [head + " |", "|---" * (3 + 2 * len(PHASE_AT)) + "|"]
    for r in rows:
        cells = [
            f"{100 * c:.1f} % ({n})" if n else "- (0)"
            for cell in r["cells"]
            for c, n in cell
        ]
        lines.append(
            f"| {r['data']} | {r['model']} | {r['occupancy']} | "
            + " | ".join(cells)
            + " |"
        )
    return "\n".join(lines) + "\n"


def score_table(rows) -> str:
    """The markdown table of `step_scores` per model."""
    keys = ("estimate score", "measurement score", "truth error")
    lines = [
        "| model | samples | n | "
        + " | ".join(f"{k} [m]" for k in keys)
        + " | estimate error / sigma_0 |",
        "|---|---|---|---|---|---|---|",
    ]
    for model, parts in rows:
        for name, d in parts.items():
            cells = [f"{d[k][0]:.3f} / {d[k][1]:.3f}" for k in keys]
            ratio = d["estimate error / sigma_0"]
            lines.append(
                f"| {model} | {name} | {d['n']} | "
                + " | ".join(cells)
                + f" | {ratio[0]:.1f} / {ratio[1]:.1f} |"
            )
    return "\n".join(lines) + "\n"


def table(rows) -> str:
    """The markdown table of `rows` (dicts of `summarize`)."""
    head = (
        "| data | tracks | model | occupancy | predictions "
        "| median error 1 / 2 / 4 s [m] | coverage 1 / 2 / 4 s "
        "| lowest coverage 0.1-4 s (at) | median radius 4 s [m] |\n"
        "|---|---|---|---|---|---|---|---|---|\n"
    )
    lines = []
    for r in rows:
        lines.append(
            f"| {r['data']} | {r['tracks']} | {r['model']} | {r['occupancy']} | "
            f"{r['n']} | "
            + " / ".join(f"{x:.2f}" for x in r["error"])
            + " | "
            + " / ".join(f"{100 * x:.1f} %" for x in r["coverage"])
            + f" | {100 * r['worst']:.1f} % ({r['worst_at']:.1f} s) | "
            f"{r['radius']:.2f} |"
        )
    return head + "\n".join(lines) + "\n"


def summarize(centres, radii, truth, **labels) -> dict:
    """One row: `coverage` at `REPORT_AT`, its lowest over the steps
    0.1 .. 4 s, the median errors and the median radius at 4 s."""
    cov, err = coverage(centres, radii, truth)
    idx = [int(round(t / 0.1)) for t in REPORT_AT]
    worst = int(np.nanargmin(cov[1:])) + 1
    return dict(
        labels,
        n=len(centres),
        error=[err[i] for i in idx],
        coverage=[cov[i] for i in idx],
        worst=cov[worst],
        worst_at=worst * 0.1,
        radius=float(np.nanmedian(radii[:, idx[-1]])) if len(radii) else np.nan,
    )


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


def scene_errors(dataset: Dataset, model: str) -> list:
    """Per case of `dataset` the (n, n_h) prediction errors |truth - centre|
    [m] of its predictions (nan: no truth then; the predicted centres do not
    depend on the occupancy settings)."""
    errors = []
    for case in dataset.cases:
        c, _, y, _ = evaluate(
            Dataset(dataset.name, [case]), model, {"occupancy": "calibrated"}
        )
        errors.append(np.hypot(*(y - c).transpose(2, 0, 1)))
    return errors


def prior_of(errors: list, alpha: float) -> list:
    """The `occupancy_prior` that `conformal_prior` learns from the stacked
    `errors` (a list of (n, n_h)): radii [m] of the steps 0.1, 0.2, ... s, up
    to the last step before the first without enough errors."""
    r = conformal_prior(np.concatenate(errors), alpha)[1:]
    n = len(r) if np.all(np.isfinite(r)) else int(np.argmin(np.isfinite(r)))
    return [float(x) for x in r[:n]]


def loo_priors(dataset: Dataset, model: str, alpha: float) -> list:
    """Per case of `dataset` the `occupancy_prior` learned on the other
    cases' prediction errors alone (leave-one-scene-out, `prior_of`)."""
    errors = scene_errors(dataset, model)
    return [
        prior_of([e for k, e in enumerate(errors) if k != i], alpha)
        for i in range(len(errors))
    ]


def write_priors(path: str, dataset: Dataset, models, alpha: float) -> dict:
    """Writes `path` (YAML): per model the `occupancy_prior` learned on every
    case of `dataset` (`prior_of`), the prior for a recording not among
    them (st_planner.occupancy_prior, with that estimator.model); returns
    the dict written."""
    import yaml

    priors = {
        m: [round(r, 3) for r in prior_of(scene_errors(dataset, m), alpha)]
        for m in models
    }
    names = ", ".join(c.name for c in dataset.cases)
    with open(path, "w") as f:
        f.write(
            f"# st_planner.occupancy_prior per estimator.model [m, steps of 0.1 s:\n"
            f"# the planners' dt_plan; st_planner.occupancy_prior_step: 0.1],\n"
            f"# learned by analysis/coverage.py --write-prior at alpha {alpha:g}\n"
            f"# on the {dataset.name}: {names}\n"
        )
        yaml.safe_dump(priors, f, default_flow_style=None, width=1000)
    return priors


def scene_rows(dataset: Dataset, model: str) -> list:
    """`per_step` of each scene of `dataset` and of all of them, for the
    `PER_SCENE` occupancies and the `PRIOR_SCENE` ones with each scene's
    leave-one-scene-out prior (`loo_priors`): (scene, occupancy, per_step
    dict)."""
    rows = []
    variants = [(label, settings, None) for label, settings in PER_SCENE]
    if len(dataset.cases) > 1:
        for label, settings in PRIOR_SCENE:
            # The prior at the variant's own miscoverage target.
            alpha = settings.get("occupancy_alpha", StPlannerConfig().occupancy_alpha)
            variants.append((label, settings, loo_priors(dataset, model, alpha)))
    for label, settings, prior in variants:
        parts = []
        for i, case in enumerate(dataset.cases):
            own = (
                settings if prior is None else {**settings, "occupancy_prior": prior[i]}
            )
            out = evaluate(Dataset(dataset.name, [case]), model, own)
            parts.append(out)
            rows.append((case.name, label, per_step(*out[:3])))
        stacked = [np.concatenate([p[i] for p in parts]) for i in range(3)]
        rows.append(("all scenes", label, per_step(*stacked)))
    return rows


def scene_table(rows) -> str:
    """The markdown table of (model, `scene_rows`) pairs."""
    idx = [int(round(t / 0.1)) for t in TABLE_STEPS]
    rad = [int(round(t / 0.1)) for t in RADIUS_AT]
    lines = [
        "| scene | model | warm-up | predictions 0.1 s | "
        + " | ".join(f"{t:g} s" for t in TABLE_STEPS)
        + " | lowest 0.1-4 s (at) | median radius "
        + " / ".join(f"{t:g}" for t in RADIUS_AT)
        + " s [m] |",
        "|---" * (6 + len(TABLE_STEPS)) + "|",
    ]
    for model, scenes in rows:
        for scene, label, d in scenes:
            cov = d["coverage"]
            cells = [f"{100 * cov[i]:.1f}" if d["n"][i] else "-" for i in idx]
            worst = int(np.nanargmin(cov[1:])) + 1
            lines.append(
                f"| {scene} | {model} | {label} | {d['n'][1]} | "
                + " | ".join(cells)
                + f" | {100 * cov[worst]:.1f} ({0.1 * worst:.1f} s) | "
                + " / ".join(f"{d['radius'][i]:.1f}" if d["n"][i] else "-" for i in rad)
                + " |"
            )
    return "\n".join(lines) + "\n"


def write_steps_csv(path: str, data: str, rows) -> None:
    """Every step 0.1 .. 4 s of (model, `scene_rows`) pairs as CSV."""
    import csv

    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(
            [
                "data",
                "scene",
                "model",
                "occupancy",
                "step_s",
                "predictions",
                "coverage",
                "median_radius_m",
                "median_error_m",
            ]
        )
        for model, scenes in rows:
            for scene, label, d in scenes:
                for h in range(1, len(d["n"])):
                    w.writerow(
                        [
                            data,
                            scene,
                            model,
                            label,
                            f"{0.1 * h:.1f}",
                            int(d["n"][h]),
                            f"{d['coverage'][h]:.4f}",
                            f"{d['radius'][h]:.3f}",
                            f"{d['error'][h]:.3f}",
                        ]
                    )


SCENE_HEADING = "\n## Per scene and per horizon step\n\n"


def scene_section(name: str, per_scene) -> str:
    """The page's per-scene section (heading, text and `scene_table`) of the
    dataset `name`."""
    return (
        SCENE_HEADING + f"The {name}, every track: coverage [%] "
        "per scene at the steps shown (every step 0.1 .. 4 s in "
        "[coverage_steps.csv](coverage_steps.csv), with the median radius "
        "and error), the `pooled` warm-up (before) and the `scaled` one "
        "(after), both with measurement scores, and the scaled one with "
        "`occupancy_alpha: 0.04` (calibrated at 96 %: the first predictions "
        "of a recording, made before any score exists, miss about 1 % of "
        "all), and both scaled ones with a calibration prior carried across "
        "recordings (`+ prior`: `occupancy_prior`, the radii per step that "
        "`conformal_prior` learns from the other four scenes' prediction "
        "errors, leave-one-scene-out, at the row's alpha; the warm-up of a "
        "step without its own scores takes at least it), and those with "
        "`+ envelope` (`occupancy_envelope`: every step at least each shorter "
        "calibrated step's radius grown in proportion to the horizon); '-': "
        "no prediction reaches "
        "that step (the recording ends first). The set's size: the median "
        "radius at 0.1 / 1 / 2 / 4 s over the predictions whose truth exists "
        "then (the table above takes every prediction's).\n\n" + scene_table(per_scene)
    )


def run(
    *,
    out: str,
    recorded: str,
    generated: str | None,
    count: int,
    models=MOTION_MODELS,
    process_noise: bool = True,
):
    """Evaluates every model x occupancy on the datasets; writes `out`
    (markdown) and returns the rows: every prediction, and those of tracks
    at least `SETTLED` s old. `generated`: None leaves the family out.
    `process_noise`: also the recorded scenes with the import's process
    noise (`recorded_dataset`), which the per-scene tables then show."""
    start = time.time()
    datasets = [
        recorded_dataset(recorded),
        recorded_dataset(recorded, ROAD_VELOCITY_SIGMA),
    ]
    if process_noise:
        datasets.append(recorded_dataset(recorded, ROAD_VELOCITY_SIGMA, True))
    # The recorded scenes as the import writes them (the road-user prior,
    # and its process noise when evaluated).
    road = datasets[-1]
    if generated is not None:
        datasets.append(generated_dataset(generated, count))
    rows, phase_rows, score_rows, per_scene = [], [], [], []
    for data in datasets:
        for model in models:
            for label, settings in OCCUPANCIES:
                if label == "covering" and model not in COVERING_MODELS:
                    continue
                calibrated = settings["occupancy"] == "calibrated"
                c, r, y, age, *ph = evaluate(data, model, settings, calibrated)
                for tracks, keep in (
                    ("all", np.ones(len(age), bool)),
                    (f">= {SETTLED:g} s", age >= SETTLED - 1e-9),
                ):
                    row = summarize(
                        c[keep],
                        r[keep],
                        y[keep],
                        data=data.name,
                        tracks=tracks,
                        model=model,
                        occupancy=label,
                    )
                    rows.append(row)
                    print(table([row]).splitlines()[-1], flush=True)
                if calibrated and data is road:
                    phase_rows.append(
                        phase_split(c, r, y, ph[0], data.name, model, label)
                    )
            if data is road:
                score_rows.append((model, step_scores(data, model)))
                per_scene.append((model, scene_rows(data, model)))
        _TRACKS.clear()
    names = ", ".join(f"{len(d.cases)} {d.name}" for d in datasets)
    text = (
        "# Prediction coverage per motion model\n\n"
        "Generated by `analysis/coverage.py` (docs/prediction.md explains the "
        "models, the sets and the calibration). Data: "
        f"{names} ({count} per family); every tracked obstacle predicted every "
        "0.1 s at 0.1 .. 4 s by the planner's predictor, scored against the "
        "true position. Coverage: the fraction of true positions inside the "
        "predicted set (radius around the predicted centre; `inflated`: "
        "min(2 sigma, 0.5 m); `covering`: the planner's default set "
        "(`velocity_cover`: min(2 sigma_p, 0.5 m) + 2 sigma_v t, "
        "straight-line models); `calibrated`: adaptive "
        "conformal, target 95 %, scored against later estimates; `measured`: "
        "against later measurements (`occupancy_scores: measurement`); "
        "`pooled`: a step's warm-up radius floored by the shorter steps' "
        "calibrated ones (`occupancy_warmup: pooled`); `scaled`: also the "
        "largest of a step's few scores and the longest calibrated step's "
        "radius grown in proportion to the horizon (`occupancy_warmup: "
        "scaled`)). "
        "The lowest coverage "
        "is over every 0.1 s "
        f"step up to 4 s. Tracks `>= {SETTLED:g} s`: predictions from tracks "
        f"born at least {SETTLED:g} s before (the velocity of a fresh track is "
        "still converging from its zero prior). Run time "
        f"{time.time() - start:.0f} s.\n\n"
        "<!-- docs-test: skip (minutes of filtering) -->\n"
        "```bash\nPYTHONPATH=. python analysis/coverage.py\n```\n\n"
        + table(rows)
        + "\n## The first steps on recorded traffic\n\n"
        "Coverage at the steps 0.1 / 0.5 / 1 s of the calibrated sets split by "
        "the radius the step had when the prediction was made: its own "
        "calibrated one (>= 20 scores) or the warm-up radius; n: predictions.\n\n"
        + phase_table(phase_rows)
        + f"\nThe first sensor period (0.1 s) on the {road.name}, every "
        "sample of every track: the estimate-based score "
        "|p_hat(t + dt) - c|, the measurement-based one |z(t + dt) - c| and "
        "the truth's error |p(t + dt) - c| (c: the model's prediction from "
        "the estimate at t), split by whether the estimator coasted (its gate "
        "rejected the measurement at t + dt), and the estimate's error over "
        "its own worst-axis sigma; median / 95th percentile.\n\n"
        + score_table(score_rows)
        + scene_section(road.name, per_scene)
    )
    os.makedirs(os.path.dirname(out), exist_ok=True)
    write_steps_csv(
        os.path.join(os.path.dirname(out), "coverage_steps.csv"), road.name, per_scene
    )
    with open(out, "w") as f:
        f.write(text)
    return rows


def run_scenes(*, out: str, recorded: str, models=MOTION_MODELS) -> list:
    """Only the per-scene rows (`scene_rows`) of the recorded scenes with the
    import's prior and process noise: replaces the per-scene section of the
    page `out` (written by `run`) and its coverage_steps.csv; returns the
    rows."""
    with open(out) as f:
        text = f.read()
    if SCENE_HEADING not in text:
        raise ValueError(f"{out} has no per-scene section: run without --per-scene")
    road = recorded_dataset(recorded, ROAD_VELOCITY_SIGMA, True)
    per_scene = [(model, scene_rows(road, model)) for model in models]
    text = text[: text.index(SCENE_HEADING)] + scene_section(road.name, per_scene)
    write_steps_csv(
        os.path.join(os.path.dirname(out), "coverage_steps.csv"), road.name, per_scene
    )
    with open(out, "w") as f:
        f.write(text)
    return per_scene


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument(
        "--out", default=os.path.join(ROOT, "docs", "results", "coverage.md")
    )
    parser.add_argument(
        "--recorded",
        default=os.path.join(ROOT, "diagrams", "scenes", "*.xml"),
        help="CommonRoad files (a glob pattern)",
    )
    parser.add_argument(
        "--generated",
        default=os.path.join(ROOT, "diagrams", "campaigns", "crossings.yaml"),
    )
    parser.add_argument(
        "--count", type=positive_int, default=5, help="scenarios per family"
    )
    parser.add_argument(
        "--models", nargs="+", choices=MOTION_MODELS, default=list(MOTION_MODELS)
    )
    parser.add_argument(
        "--write-prior",
        metavar="FILE",
        help="only write FILE (YAML): per model the occupancy_prior learned on "
        "every recorded scene (the import's prior and process noise)",
    )
    parser.add_argument(
        "--prior-alpha",
        type=float,
        default=StPlannerConfig().occupancy_alpha,
        help="--write-prior: the miscoverage target of the prior",
    )
    parser.add_argument(
        "--no-process-noise",
        action="store_true",
        help="leave out the recorded scenes with the import's process noise",
    )
    parser.add_argument(
        "--per-scene",
        action="store_true",
        help="only the per-scene section of --out (recomputed in place) and its "
        "coverage_steps.csv",
    )
    args = parser.parse_args()
    if args.per_scene:
        run_scenes(out=args.out, recorded=args.recorded, models=args.models)
        return
    if args.write_prior:
        if not 0.0 < args.prior_alpha < 1.0:
            parser.error(f"--prior-alpha must be in (0, 1), got {args.prior_alpha}")
        road = recorded_dataset(args.recorded, ROAD_VELOCITY_SIGMA, True)
        write_priors(args.write_prior, road, args.models, args.prior_alpha)
        return
    run(
        out=args.out,
        recorded=args.recorded,
        generated=args.generated,
        count=args.count,
        models=args.models,
        process_noise=not args.no_process_noise,
    )


if __name__ == "__main__":
    main()
