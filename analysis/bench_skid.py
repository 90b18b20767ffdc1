"""Benchmark: the v_skid profile (one SOCP per grid point) on the case-study path.

Measures the wall time of the whole 1,000-point profile with the program built
once and updated per point (what `plan_offline` does), its cost per point, and,
for scale, a profile that builds a fresh `MathematicalProgram` at every point
(timed on 100 points and scaled). "before" is the same measurement of commit
`_baseline.BASELINE` in the same run, alternating with "now" round by round;
medians over rounds and repeats. Prints the table (figure, now, before,
target) and writes out/bench/bench_skid.json.

    python analysis/bench_skid.py [--rounds 3] [--repeats 5] [--before REV]
"""

from __future__ import annotations

import json
import os
import statistics
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

import _baseline  # noqa: E402

SCENARIO = os.path.join("diagrams", "scenarios", "kyriakopoulos1993.yaml")


def worker(grid_points: int, repeats: int, baseline_points: int) -> dict:
    """One round in the current tree: lists of seconds."""
    from pfs_drake.offline.skid import SkidBoundProgram
    from pfs_drake.scenario import build_path, build_robot, load_scenario

    sc = load_scenario(SCENARIO)
    path, robot = build_path(sc.path), build_robot(sc.robot)
    s = np.linspace(0.0, path.length, grid_points)
    SkidBoundProgram(path, robot).profile(s[:10])  # first use of the solver
    updated = []
    for _ in range(repeats):
        start = time.perf_counter()
        v = SkidBoundProgram(path, robot).profile(s)
        updated.append(time.perf_counter() - start)
    s_small = np.linspace(0.0, path.length, baseline_points)
    rebuilt = []
    for _ in range(repeats):
        start = time.perf_counter()
        v_rebuilt = np.array(
            [SkidBoundProgram(path, robot).solve(float(x))[0] for x in s_small]
        )
        rebuilt.append((time.perf_counter() - start) * grid_points / baseline_points)
    # Same answers either way to Clarabel's tolerance (the two programs hold
    # the same data in a different order: measured 1.2e-7 relative).
    np.testing.assert_allclose(
        v_rebuilt, SkidBoundProgram(path, robot).profile(s_small), rtol=1e-6
    )
    return {
        "updated_s": updated,
        "per_point_us": [t / grid_points * 1e6 for t in updated],
        "rebuilt_s": rebuilt,
        "v_skid_min": [float(v.min())],
    }


# The page `--markdown` writes, and `--quick`'s settings (make bench-quick).
TITLE = "Benchmark: the skid programs"
QUICK = {
    "rounds": 1,
    "repeats": 1,
    "grid_points": 200,
    "baseline_points": 20,
    "no_before": True,
}


def main(argv=None) -> int:
    parser = _baseline.OneLineParser(description=__doc__.splitlines()[0])
    parser.add_argument("--grid-points", type=_baseline.positive_int, default=1000)
    parser.add_argument("--repeats", type=_baseline.positive_int, default=5)
    parser.add_argument("--baseline-points", type=_baseline.positive_int, default=100)
    _baseline.add_arguments(parser)
    args = _baseline.parse(parser, argv, QUICK)
    if args.measure:
        print(json.dumps(worker(args.grid_points, args.repeats, args.baseline_points)))
        return 0
    with _baseline.report(args, "bench_skid", TITLE):
        return _report(args)


def _report(args) -> int:
    """Measure (now, and before unless --no-before) and print the report."""
    trees = _baseline.trees(args)
    load_start = _baseline.load_average()
    child_args = [
        "--grid-points",
        str(args.grid_points),
        "--repeats",
        str(args.repeats),
        "--baseline-points",
        str(args.baseline_points),
    ]
    raw = _baseline.interleaved(
        trees, os.path.abspath(__file__), child_args, args.rounds
    )
    result = {
        name: {
            key: statistics.median([x for r in rounds for x in r[key]])
            for key in rounds[0]
        }
        for name, rounds in raw.items()
    }
    result["load"] = f"{load_start} at start, {_baseline.load_average()} at end"
    result["before_commit"] = None if args.no_before else args.before
    now, before = result["now"], result.get("before")

    def row(figure, key, fmt, target="-"):
        b = fmt(before[key]) if before else "-"
        return (figure, fmt(now[key]), b, target)

    ms = lambda x: f"{x * 1e3:.1f} ms"  # noqa: E731
    us = lambda x: f"{x:.0f} us"  # noqa: E731
    rows = [
        row(f"v_skid profile, {args.grid_points} points, built once", "updated_s", ms),
        row("  per grid point", "per_point_us", us),
        row("  rebuilt at every point (scaled)", "rebuilt_s", ms),
    ]
    print(
        f"v_skid profile, medians of {args.rounds} rounds x {args.repeats} repeats, "
        f"{_baseline.sides(args)}; {result['load']}"
    )
    print(_baseline.table(rows))
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "bench_skid.json"), "w") as f:
        json.dump(result, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
