"""Benchmark: campaign throughput (issue 11, item 5).

Runs `pfs-drake campaign` on a copy of diagrams/campaigns/crossings.yaml with
`allocation_formulation: none` and its family counts scaled down to about
`--scenarios` scenarios (same families, same seed; every controller of the
spec), on `--workers` local processes, and reports scenario-controller runs
per minute of wall time, the whole command included (imports, generation,
planning, the spec's reference computations, results). No "before": the
campaign command is new. Target: >= 400 runs per minute on this 2-core
machine.

    python analysis/bench_campaign.py [--scenarios 20] [--workers 2]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import yaml

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

import _baseline  # noqa: E402

SPEC = os.path.join(_baseline.ROOT, "diagrams", "campaigns", "crossings.yaml")
LAUNCH = (
    "import sys; from pfs_drake.app.cli import console_main; "
    "sys.argv[0] = 'pfs-drake'; console_main()"
)


def scaled_spec(scenarios: int) -> dict:
    """crossings.yaml with the allocation off and about `scenarios` scenarios."""
    with open(SPEC, encoding="utf-8") as f:
        spec = yaml.safe_load(f)
    spec["base"]["controller"]["allocation_formulation"] = "none"
    spec["base"]["controller"].pop("allocation_period", None)
    total = sum(family["count"] for family in spec["families"])
    for family in spec["families"]:
        family["count"] = max(1, round(family["count"] * scenarios / total))
    spec["name"] = f"{spec['name']}_bench"
    return spec


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", type=int, default=20)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", default=os.path.join("out", "bench"))
    args = parser.parse_args(argv)
    spec = scaled_spec(args.scenarios)
    n_scenarios = sum(family["count"] for family in spec["families"])
    n_runs = n_scenarios * len(spec["controllers"])
    load_start = _baseline.load_average()
    with tempfile.TemporaryDirectory() as folder:
        spec_file = os.path.join(folder, "spec.yaml")
        with open(spec_file, "w", encoding="utf-8") as f:
            yaml.safe_dump(spec, f, sort_keys=False)
        env = dict(os.environ, PYTHONPATH=_baseline.ROOT, MPLBACKEND="Agg")
        start = time.perf_counter()
        subprocess.run(
            [
                sys.executable,
                "-c",
                LAUNCH,
                "campaign",
                spec_file,
                "--out",
                os.path.join(folder, "out"),
                "--workers",
                str(args.workers),
            ],
            check=True,
            capture_output=True,
            env=env,
            cwd=_baseline.ROOT,
        )
        wall = time.perf_counter() - start
    per_minute = n_runs / wall * 60.0
    result = {
        "scenarios": n_scenarios,
        "controllers": spec["controllers"],
        "runs": n_runs,
        "workers": args.workers,
        "wall_s": wall,
        "runs_per_minute": per_minute,
        "load": f"{load_start} at start, {_baseline.load_average()} at end",
    }
    print(
        f"pfs-drake campaign, {n_scenarios} scenarios x {len(spec['controllers'])} "
        f"controllers, allocation none, {args.workers} workers; {result['load']}"
    )
    print(
        _baseline.table(
            [
                (
                    "campaign throughput (whole command)",
                    f"{per_minute:.0f} runs/min ({n_runs} runs in {wall:.1f} s)",
                    "- (new)",
                    ">= 400 runs/min",
                )
            ]
        )
    )
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "bench_campaign.json"), "w") as f:
        json.dump(result, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
