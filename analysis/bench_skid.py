"""Benchmark: the v_skid profile (one SOCP per grid point) on the case-study path.

Measures, in one run, the wall time of the whole 1,000-point profile with the
program built once and updated per point (what `pfs-drake profile` does)
against a baseline that builds a fresh `MathematicalProgram` at every point.
Reports medians over repeated runs and their ratio; writes a JSON.
"""

import argparse
import json
import os
import statistics
import time

import numpy as np

from pfs_drake.offline.skid import SkidBoundProgram
from pfs_drake.scenario import build_path, build_robot, load_scenario

HERE = os.path.dirname(os.path.abspath(__file__))
CASE_STUDY = os.path.join(HERE, "..", "diagrams", "scenarios", "kyriakopoulos1993.yaml")


def run(
    *,
    scenario: str = CASE_STUDY,
    grid_points: int = 1000,
    repeats: int = 7,
    baseline_points: int = 100,
    out_dir: str | None = None,
) -> dict:
    """Time the profile; the baseline runs on `baseline_points` points and is
    scaled per point (it is ~linear in the number of points)."""
    sc = load_scenario(scenario)
    path, robot = build_path(sc.path), build_robot(sc.robot)
    s = np.linspace(0.0, path.length, grid_points)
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
    # Same answers either way (Clarabel's tolerance ~1e-8 on sigma).
    np.testing.assert_allclose(
        v_rebuilt, SkidBoundProgram(path, robot).profile(s_small), rtol=1e-6
    )
    result = {
        "grid_points": grid_points,
        "repeats": repeats,
        "updated_median_s": statistics.median(updated),
        "rebuilt_median_s_scaled": statistics.median(rebuilt),
        "speedup": statistics.median(rebuilt) / statistics.median(updated),
        "per_point_us": statistics.median(updated) / grid_points * 1e6,
        "v_skid_min": float(v.min()),
    }
    if out_dir:
        os.makedirs(out_dir, exist_ok=True)
        with open(os.path.join(out_dir, "bench_skid.json"), "w") as f:
            json.dump(result, f, indent=2)
    return result


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--scenario", default=CASE_STUDY)
    parser.add_argument("--grid-points", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--out", default="out/bench")
    args = parser.parse_args()
    r = run(
        scenario=args.scenario,
        grid_points=args.grid_points,
        repeats=args.repeats,
        out_dir=args.out,
    )
    print(f"v_skid profile, {r['grid_points']} points, median of {r['repeats']}:")
    print(
        f"  built once, updated per point: {r['updated_median_s'] * 1e3:8.1f} ms "
        f"({r['per_point_us']:.0f} us/point)"
    )
    print(
        f"  rebuilt per point (baseline):  {r['rebuilt_median_s_scaled'] * 1e3:8.1f} ms"
    )
    print(f"  speedup: {r['speedup']:.2f}x")


if __name__ == "__main__":
    main()
