"""Wall time of the time-optimal planner against toppra on the same problem.

Problem: the S-curve test profile (case-study robot, m = 60 kg, I_zz = 32 kg m^2,
U1 = 140 N, U2 = 60 N, V_max = 8 m/s, eta = 0.12, length 14.6 m, curvature
f = 0.5 sin(2 pi s / L) 1/m), on one 1,000-point arc-length grid. Both planners
run in the same process, alternately, `repeats` times each; the table reports
the medians and their ratio, and a JSON with the same numbers is written to
`out_dir/bench_planner.json`.

What is timed, from the sampled problem to the minimum time:
* ours: `pfs_drake.offline.planner.time_optimal_plan` (band, forward pass, times, and
  the Drake PiecewisePolynomial);
* toppra: building the two constraints and the TOPPRA instance on the
  1-dof path q(s) = s, then `compute_parameterization(0, 0)` and the
  constant-acceleration duration.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from pfs_drake.offline.band import PathProfile
from pfs_drake.offline.planner import time_optimal_plan

# The test suite's fixtures are shared with this benchmark.
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
sys.path.insert(0, str(Path(__file__).resolve().parent))
import _baseline  # noqa: E402

from profile_oracles import N_GRID, make_profile, toppra_duration


def s_curve_profile(n: int = N_GRID) -> PathProfile:
    """The flat S-curve test profile sampled on an n-point uniform grid."""
    return make_profile("s_curve", n=n)


def toppra_minimum_time(gridpoints: np.ndarray) -> float:
    """Minimum time [s] by toppra on the S-curve with the given gridpoints [m]."""
    return toppra_duration("s_curve", gridpoints)


def run(*, repeats: int, out_dir: Path) -> dict:
    """Time both planners `repeats` times each; write and return the summary.

    Returns a dict with the medians [s], their ratio (ours / toppra), both
    minimum times [s] and their relative difference.
    """
    if repeats < 1:
        raise ValueError(f"repeats: must be >= 1, got {repeats}")
    profile = s_curve_profile()
    # Warm-up: imports, Drake's first PiecewisePolynomial, toppra's Cython module.
    ours_time = time_optimal_plan(profile).final_time
    toppra_time = toppra_minimum_time(profile.s)
    ours, theirs = [], []
    for _ in range(repeats):
        # Alternate so that load from other processes hits both alike.
        start = time.perf_counter()
        time_optimal_plan(profile)
        ours.append(time.perf_counter() - start)
        start = time.perf_counter()
        toppra_minimum_time(profile.s)
        theirs.append(time.perf_counter() - start)
    summary = {
        "problem": "s_curve",
        "grid_points": profile.num_points,
        "repeats": repeats,
        "ours_median_s": float(np.median(ours)),
        "toppra_median_s": float(np.median(theirs)),
        "ratio_ours_over_toppra": float(np.median(ours) / np.median(theirs)),
        "ours_minimum_time_s": ours_time,
        "toppra_minimum_time_s": toppra_time,
        "minimum_time_relative_difference": (ours_time - toppra_time) / toppra_time,
    }
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "bench_planner.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(f"S-curve, {profile.num_points} grid points, median of {repeats} runs")
    print(f"{'planner':<10} {'median [ms]':>12} {'T_min [s]':>12}")
    print(f"{'ours':<10} {1e3 * summary['ours_median_s']:>12.3f} {ours_time:>12.6f}")
    theirs_ms = 1e3 * summary["toppra_median_s"]
    print(f"{'toppra':<10} {theirs_ms:>12.3f} {toppra_time:>12.6f}")
    print(
        f"ratio ours / toppra: {summary['ratio_ours_over_toppra']:.4f}; "
        f"minimum times differ by {summary['minimum_time_relative_difference']:.2e}"
    )
    return summary


# The page `--markdown` writes, and `--quick`'s settings (make bench-quick).
TITLE = "Benchmark: the nominal planner against toppra"
QUICK = {"repeats": 3}


def main(argv=None):
    parser = _baseline.OneLineParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--repeats",
        type=_baseline.positive_int,
        default=20,
        help="timed runs per planner",
    )
    parser.add_argument(
        "--out-dir",
        type=Path,
        default=Path(_baseline.OUT),
        help="directory for bench_planner.json",
    )
    _baseline.add_report_arguments(parser)
    args = _baseline.parse(parser, argv, QUICK)
    with _baseline.report(args, "bench_planner", TITLE):
        run(repeats=args.repeats, out_dir=args.out_dir)


if __name__ == "__main__":
    main()
