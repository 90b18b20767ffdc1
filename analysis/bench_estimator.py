"""Obstacle estimator on the paper's obstacle (spec section 4): accuracy and cost.

Runs `AddObstacleSensor` -> `ObstacleEstimator` at 20 Hz with 2 cm / 0.02 rad
noise over several seeds and reports the velocity error after a settling time
(RMS and max of |v_est - v_true|, in m/s) against the filter's own claimed RMS
sqrt(trace P_v); then times one estimator update and one whole 15 s run.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from pfs_drake.estimation.estimator import (
    EstimatorParams,
    ObstacleEstimator,
    SensorParams,
    SimulateObstacleTracking,
)

# The test suite's fixtures are shared with this benchmark.
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
sys.path.insert(0, str(Path(__file__).resolve().parent))
import _baseline  # noqa: E402

from paper_case import PAPER_OBSTACLE_MOTION


def _velocity_stats(log, settling_time: float) -> dict:
    after = log.times >= settling_time
    error = np.linalg.norm((log.estimate - log.truth)[after][:, 2:4], axis=1)
    P_v = log.covariance[after][:, 2:4, 2:4]
    return {
        "rms": float(np.sqrt(np.mean(error**2))),
        "max": float(error.max()),
        "claimed_rms": float(np.sqrt(np.mean(np.trace(P_v, axis1=1, axis2=2)))),
    }


def _update_cost(params: EstimatorParams, steps: int = 2000) -> float:
    """Mean wall time of one estimator update [s], inputs fixed."""
    dut = ObstacleEstimator(params)
    context = dut.CreateDefaultContext()
    port = dut.GetInputPort("measurement")
    state = context.get_mutable_discrete_state()
    start = time.perf_counter()
    for k in range(steps):
        t = k * params.period
        port.FixValue(context, [*PAPER_OBSTACLE_MOTION.pose_at(t), 1.0, t])
        state.SetFrom(dut.EvalUniquePeriodicDiscreteUpdate(context))
    return (time.perf_counter() - start) / steps


def run(
    *,
    seeds: int = 30,
    settling_time: float = 2.0,
    t_end: float = 15.0,
    out_dir: Path | None = None,
) -> dict:
    """Returns (and writes to out_dir/bench_estimator.json) the statistics."""
    sensor, params = SensorParams(), EstimatorParams()
    per_seed = []
    start = time.perf_counter()
    for seed in range(seeds):
        log = SimulateObstacleTracking(
            PAPER_OBSTACLE_MOTION, sensor, params, t_end=t_end, seed=seed
        )
        per_seed.append(_velocity_stats(log, settling_time))
    run_time = (time.perf_counter() - start) / seeds
    rms = np.array([s["rms"] for s in per_seed])
    worst = np.array([s["max"] for s in per_seed])
    result = {
        "scenario": "paper obstacle, 20 Hz, sigma 2 cm / 0.02 rad",
        "settling_time_s": settling_time,
        "t_end_s": t_end,
        "seeds": seeds,
        "velocity_rms_mps": [float(rms.min()), float(rms.mean()), float(rms.max())],
        "velocity_max_mps": [float(worst.min()), float(worst.max())],
        "claimed_rms_mps": float(np.mean([s["claimed_rms"] for s in per_seed])),
        "update_cost_us": 1e6 * _update_cost(params),
        "simulation_s_per_run": run_time,
    }
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / "bench_estimator.json").write_text(json.dumps(result, indent=2))
    return result


# The page `--markdown` writes, and `--quick`'s settings.
TITLE = "Benchmark: the obstacle estimator"
QUICK = {"seeds": 5}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seeds", type=int, default=30)
    parser.add_argument("--settling-time", type=float, default=2.0, help="s")
    parser.add_argument("--out-dir", type=Path, default=None)
    _baseline.add_report_arguments(parser)
    args = _baseline.parse(parser, argv, QUICK)
    with _baseline.report(args, "bench_estimator", TITLE):
        result = run(
            seeds=args.seeds, settling_time=args.settling_time, out_dir=args.out_dir
        )
        for key, value in result.items():
            print(f"{key}: {value}")


if __name__ == "__main__":
    main()
