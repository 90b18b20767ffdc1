"""The per-scene section of analysis/coverage.py (split from it; its
--per-scene and --write-prior): per recorded scene and per horizon step
the coverage of the calibrated sets (`scene_rows`), with the calibration
prior carried across recordings (leave-one-scene-out, `loo_priors`), the
page's section (`scene_section`), coverage_steps.csv (`write_steps_csv`)
and the recomputation of that section alone (`run_scenes`). Units: m, s.
"""

from __future__ import annotations

import os

import numpy as np
from _coverage_data import (
    OCCUPANCIES,
    ROAD_VELOCITY_SIGMA,
    Dataset,
    evaluate,
    per_step,
    recorded_dataset,
)

from pfs_drake.config import StPlannerConfig
from pfs_drake.estimator_config import MOTION_MODELS
from pfs_drake.prediction.calibration import (
    conformal_prior,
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
