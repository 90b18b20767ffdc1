"""Campaign throughput: scenarios per minute per controller, with the breakdown.

    .venv/bin/python analysis/bench_campaign_parts.py [--per-family 2] [--workers 2]
        [--spec diagrams/campaigns/crossings.yaml] [--out out/bench]

Runs the first `--per-family` scenarios of every family of the spec (same
seeds as the full campaign) on `--workers` local processes and reports, from
the tasks' own timers:

* per controller: median wall time of one run (diagram build + simulation +
  row), and scenarios per minute on the workers (workers x 60 / mean);
* the off-line plan (generation + planning, once per scenario) and the
  optimal reference search, medians per scenario;
* the whole mini-campaign's wall time and the projection to the full spec
  (its scenario count x the mean scenario cost / workers);
* the same-run baseline for "plan once per path": what planning once per
  controller would add (plan median x (controllers - 1) per scenario).

Writes `OUT/campaign.json`. Timings on a shared machine: compare the ratios.
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from pfs_drake.campaign import runner  # noqa: E402
from pfs_drake.campaign.families import scenario_list  # noqa: E402
from pfs_drake.campaign.spec import load_campaign  # noqa: E402


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--spec", default="diagrams/campaigns/crossings.yaml")
    parser.add_argument("--per-family", type=int, default=2)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", default="out/bench")
    args = parser.parse_args(argv)
    full = load_campaign(args.spec)
    spec = copy.deepcopy(full)
    for fam in spec.families:
        fam.count = min(fam.count, args.per_family)
    n = len(scenario_list(spec))
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        result = runner.run_campaign(
            spec, tmp, workers=args.workers, progress=True, stream=sys.stderr
        )
        wall = time.perf_counter() - start
        timings = result["timings"]
    per_controller = {}
    for c in spec.controllers:
        x = np.array([t["sim"][c] for t in timings if c in t.get("sim", {})])
        per_controller[c] = {
            "median_run_s": float(np.median(x)),
            "mean_run_s": float(np.mean(x)),
            "scenarios_per_minute": float(args.workers * 60.0 / np.mean(x)),
        }
    plan = np.array([t["plan"] for t in timings])
    ref = np.array([t["reference"] for t in timings])
    scenario_cost = np.array(
        [t["plan"] + t["reference"] + sum(t["sim"].values()) for t in timings]
    )
    n_full = len(scenario_list(full))
    report = {
        "spec": args.spec,
        "scenarios": n,
        "workers": args.workers,
        "controllers": spec.controllers,
        "wall_time_s": wall,
        "scenarios_per_minute_all_controllers": n / wall * 60.0,
        "per_controller": per_controller,
        "plan_median_s": float(np.median(plan)),
        "reference_median_s": float(np.median(ref)),
        "reference_max_s": float(np.max(ref)),
        "scenario_cost_mean_s": float(np.mean(scenario_cost)),
        "share": {
            "plan": float(plan.sum() / scenario_cost.sum()),
            "reference": float(ref.sum() / scenario_cost.sum()),
            "simulation": float(1 - (plan.sum() + ref.sum()) / scenario_cost.sum()),
        },
        "full_campaign_projection_s": float(
            n_full * np.mean(scenario_cost) / args.workers
        ),
        "replanning_per_controller_would_add_s_per_scenario": float(
            np.median(plan) * (len(spec.controllers) - 1)
        ),
        "load_average": os.getloadavg(),
    }
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "campaign.json"), "w", encoding="utf-8") as f:
        json.dump(report, f, indent=2)
    print(
        f"{n} scenarios x {len(spec.controllers)} controllers on {args.workers} "
        f"workers: {wall:.1f} s wall "
        f"({report['scenarios_per_minute_all_controllers']:.1f} scenarios/min "
        "with all controllers and the reference)"
    )
    for c, r in per_controller.items():
        print(
            f"  {c:12s} median run {r['median_run_s']:.2f} s, "
            f"{r['scenarios_per_minute']:.0f} scenarios/min"
        )
    print(
        f"  off-line plan median {report['plan_median_s']:.3f} s, reference median "
        f"{report['reference_median_s']:.3f} s "
        f"(max {report['reference_max_s']:.2f} s); "
        f"shares: plan {report['share']['plan']:.1%}, reference "
        f"{report['share']['reference']:.1%}, simulation "
        f"{report['share']['simulation']:.1%}"
    )
    print(
        f"  projection for the full {n_full}-scenario campaign: "
        f"{report['full_campaign_projection_s'] / 60:.1f} min on {args.workers} "
        f"workers; load average {report['load_average']}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
