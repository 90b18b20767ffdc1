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

The datasets and the evaluation are in _coverage_data.py, the per-scene
section (--per-scene, --write-prior) in coverage_scenes.py.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
from _baseline import positive_int
from _coverage_data import (
    _TRACKS,
    OCCUPANCIES,
    ROAD_VELOCITY_SIGMA,
    ROOT,
    Case,
    Dataset,
    _tracks,
    _truth,
    evaluate,
    generated_dataset,
    per_step,
    recorded_dataset,
)
from coverage_scenes import (
    PER_SCENE,
    PRIOR_SCENE,
    SCENE_HEADING,
    loo_priors,
    run_scenes,
    scene_rows,
    scene_section,
    write_priors,
    write_steps_csv,
)

from pfs_drake.config import StPlannerConfig
from pfs_drake.estimator_config import MOTION_MODELS
from pfs_drake.prediction.calibration import coverage

# The script's names as before the split (tests/test_analysis_cli.py
# reads several), re-exported from the two modules it was split into.
__all__ = [
    "Case",
    "Dataset",
    "OCCUPANCIES",
    "PER_SCENE",
    "PRIOR_SCENE",
    "ROAD_VELOCITY_SIGMA",
    "SCENE_HEADING",
    "evaluate",
    "generated_dataset",
    "loo_priors",
    "per_step",
    "recorded_dataset",
    "run",
    "run_scenes",
    "scene_rows",
    "scene_section",
    "step_scores",
    "summarize",
    "write_priors",
    "write_steps_csv",
]
REPORT_AT = (1.0, 2.0, 4.0)  # s
SETTLED = 1.0  # s: the age of a "settled" track
# The models whose predicted set `velocity_cover` covers (covering.py).
COVERING_MODELS = ("constant_acceleration", "constant_velocity")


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
