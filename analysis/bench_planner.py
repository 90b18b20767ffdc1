"""Wall time of the time-optimal planner against toppra on the same problem.

Problem: the S-curve test profile (case-study robot, m = 60 kg, I_zz = 32 kg m^2,
U1 = 140 N, U2 = 60 N, V_max = 8 m/s, eta = 0.12, length 14.6 m, curvature
f = 0.5 sin(2 pi s / L) 1/m), on one 1,000-point arc-length grid. Both planners
run in the same process, alternately, `repeats` times each; the table reports
the medians and their ratio, and a JSON with the same numbers is written to
`out_dir/bench_planner.json`.

What is timed, from the sampled problem to the minimum time:
* ours: `pfs_drake.planning.time_optimal_plan` (band, forward pass, times, and
  the Drake PiecewisePolynomial);
* toppra: building the two constraints and the TOPPRA instance on the
  1-dof path q(s) = s, then `compute_parameterization(0, 0)` and the
  constant-acceleration duration.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from pfs_drake.band import PathProfile
from pfs_drake.planning import time_optimal_plan

MASS, INERTIA, ETA, G = 60.0, 32.0, 0.12, 9.81  # kg, kg m^2, -, m/s^2
U1, U2, V_MAX, LENGTH = 140.0, 60.0, 8.0, 14.6  # N, N, m/s, m
KAPPA = 0.5  # peak curvature [1/m]
N_GRID = 1000


def s_curve(s):
    """(M [kg], a [kg/m], m g z' [N], v_skid [m/s]) of the flat S-curve at s [m]."""
    s = np.asarray(s, dtype=float)
    w = 2.0 * np.pi / LENGTH
    f, f_prime = KAPPA * np.sin(w * s), KAPPA * w * np.cos(w * s)
    with np.errstate(divide="ignore", over="ignore"):  # f = 0: only V_max limits
        v_skid = np.minimum(V_MAX, np.sqrt(ETA * G / np.abs(f)))
    return MASS + INERTIA * f**2, INERTIA * f * f_prime, np.zeros_like(s), v_skid


def s_curve_profile(n: int = N_GRID) -> PathProfile:
    """The S-curve sampled on an n-point uniform grid."""
    s = np.linspace(0.0, LENGTH, n)
    M, a, gz, v_skid = s_curve(s)
    return PathProfile(s=s, M=M, a=a, gravity_force=gz, v_skid=v_skid, U1=U1, U2=U2)


def toppra_minimum_time(gridpoints: np.ndarray) -> float:
    """Minimum time [s] by toppra on the S-curve with the given gridpoints [m]."""
    import toppra
    import toppra.algorithm
    import toppra.constraint

    path = toppra.SplineInterpolator([0.0, LENGTH], [[0.0], [LENGTH]])

    def inv_dyn(q, qd, qdd):
        M, a, gz, _ = s_curve(q)
        return M * qdd + a * qd**2 + gz

    def velocity_limit(q):
        v = float(s_curve(np.atleast_1d(q))[3][0])
        return np.array([[-v, v]])

    constraints = [
        toppra.constraint.JointTorqueConstraint(
            inv_dyn, [[-U2, U1]], [0.0],
            discretization_scheme=toppra.constraint.DiscretizationType.Interpolation),
        toppra.constraint.JointVelocityConstraintVarying(velocity_limit),
    ]
    instance = toppra.algorithm.TOPPRA(constraints, path, gridpoints=gridpoints,
                                       parametrizer="ParametrizeConstAccel")
    instance.compute_parameterization(0.0, 0.0)
    sd = instance.problem_data.sd_vec
    if sd is None:
        raise RuntimeError(f"toppra failed: {instance.problem_data.return_code}")
    return float(np.sum(2.0 * np.diff(gridpoints) / (sd[:-1] + sd[1:])))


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
    print(f"ratio ours / toppra: {summary['ratio_ours_over_toppra']:.4f}; "
          f"minimum times differ by {summary['minimum_time_relative_difference']:.2e}")
    return summary


def main():
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=20,
                        help="timed runs per planner")
    parser.add_argument("--out-dir", type=Path, default=Path("analysis/out"),
                        help="directory for bench_planner.json")
    args = parser.parse_args()
    run(repeats=args.repeats, out_dir=args.out_dir)


if __name__ == "__main__":
    main()
