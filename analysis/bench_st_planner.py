"""Replanning time of the s-t planner with two obstacles, against baselines.

Problem: the case study (diagrams/scenarios/kyriakopoulos1993.yaml) with its
obstacle and a second 0.28 m box crossing the path perpendicularly where the
nominal plan is at 9 s, so that both conflict with the nominal and every
replan runs the DP and the QP (the nominal check fails). Replans are taken
from states on the nominal plan every 0.1 s over [0, 6] s, with the true
obstacle states and a tiny covariance (a converged filter), default
`StPlannerParams` (horizon 8 s, dt_plan 0.1 s, DP grid ds 0.1 m, dv 0.15 m/s,
layers every 0.2 s).

Measured in the same run:
* `planner`: `StPlanner.plan` as the controller calls it (occupancy, nominal
  check, vectorised DP, forward pass, corridor, QP built once and updated);
* `dp_loops`: the same replans with the DP's backward recursion done state by
  state in plain Python (`dp_backward_loops`, identical values: tested), on
  `--baseline-replans` of them;
* `qp_rebuilt`: the same replans with the piecewise-jerk QP constructed anew
  at every replan (MathematicalProgram, constraints, cost, solver).

Writes out/bench/st_planner.json and prints medians and 99th percentiles [ms]
and the per-phase medians of the planner.
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from pfs_drake.control.st_planner import PLAN_STATUS_NAMES, PiecewiseJerkQp, StPlanner
from pfs_drake.model.obstacle import ObstacleMotion
from pfs_drake.scenario import (
    build_estimator_params,
    build_obstacle_motion,
    build_obstacle_polygon,
    build_st_planner_params,
    load_scenario,
    plan_offline,
)

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _baseline  # noqa: E402


def setup():
    scenario = load_scenario(str(ROOT / "diagrams/scenarios/kyriakopoulos1993.yaml"))
    offline = plan_offline(scenario)
    box = build_obstacle_polygon(scenario.obstacles[0], "obstacles[0]")
    motions = [build_obstacle_motion(scenario.obstacles[0])]
    # Second obstacle: crossing the path at the nominal position at 9 s,
    # perpendicular to it, at 0.3 m/s.
    t_c = 9.0
    s_c = float(offline.nominal.s_n(t_c))
    q = offline.path.point(s_c)
    normal = np.array([-q.ty, q.tx])
    centre = np.array([q.x, q.y]) - normal * 0.3 * t_c
    motions.append(ObstacleMotion(position=centre, velocity=0.3 * normal))
    params = build_st_planner_params(
        scenario.st_planner,
        scenario.estimator.model,
        scenario.estimator.initial_velocity_sigma,
        build_estimator_params(scenario.sensor, scenario.estimator),
    )
    planner = StPlanner(
        offline.path,
        offline.robot,
        offline.band,
        offline.optimal,
        offline.nominal,
        [box, box],
        params,
        clearance=scenario.controller.safety_distance,
    )
    return offline, motions, planner


def replan_inputs(offline, motions, times):
    cov = np.eye(8) * 1e-8
    for t in times:
        yield (
            float(t),
            float(offline.nominal.s_n(t)),
            float(offline.nominal.v_n(t)),
            float(offline.nominal.vdot_n(t)),
            [m.state_at(t) for m in motions],
            [cov, cov],
        )


def timed_plan(planner, args):
    start = time.perf_counter()
    plan = planner.plan(*args)
    return (time.perf_counter() - start) * 1e3, plan


def run(replans: int, baseline_replans: int, repeats: int) -> dict:
    offline, motions, planner = setup()
    times = np.arange(replans) * 0.1
    inputs = list(replan_inputs(offline, motions, times))
    planner_ms, phases, statuses = [], {}, []
    rebuilt_ms = []
    original_qp = planner.qp
    for _ in range(repeats):
        for args in inputs:
            # Alternate planner / rebuilt-QP baseline on the same replan.
            planner.qp = original_qp
            ms, plan = timed_plan(planner, args)
            planner_ms.append(ms)
            statuses.append(PLAN_STATUS_NAMES[plan.status])
            for k, v in (plan.timings or {}).items():
                phases.setdefault(k, []).append(v)
            start = time.perf_counter()
            planner.qp = PiecewiseJerkQp(
                original_qp.N, original_qp.dt, planner.params, original_qp.sub
            )
            planner.plan(*args)
            rebuilt_ms.append((time.perf_counter() - start) * 1e3)
    planner.qp = original_qp
    # Unvectorised DP on a subset (it takes seconds per replan).
    loops_ms, vector_ms = [], []
    vectorised = planner.dp_backward
    for args in inputs[:: max(1, len(inputs) // baseline_replans)][:baseline_replans]:
        ms, _ = timed_plan(planner, args)
        vector_ms.append(ms)
        planner.dp_backward = lambda occ, ref, pen=None, s_min=0.0, **_: (
            planner.dp_backward_loops(occ, ref, s_min)
        )
        ms, _ = timed_plan(planner, args)
        loops_ms.append(ms)
        planner.dp_backward = vectorised

    def stats(x):
        x = np.asarray(x)
        return {
            "median_ms": float(np.median(x)),
            "p99_ms": float(np.percentile(x, 99)),
            "n": len(x),
        }

    result = {
        "problem": "case study + a second crossing obstacle, default StPlannerParams",
        "grid": {
            "states": planner.num_states,
            "accelerations": planner.params.num_accelerations,
            "dp_layers": planner.N // planner.params.dp_substeps,
            "qp_knots": planner.qp.n,
            "qp_constraint_points": planner.qp.m,
        },
        "planner": stats(planner_ms),
        "planner_phases_median_ms": {k: float(np.median(v)) for k, v in phases.items()},
        "statuses": {s: statuses.count(s) for s in set(statuses)},
        "qp_rebuilt": stats(rebuilt_ms),
        "dp_loops": stats(loops_ms),
        "planner_on_dp_loops_subset": stats(vector_ms),
        "ratio_qp_rebuilt_over_planner": float(
            np.median(rebuilt_ms) / np.median(planner_ms)
        ),
        "ratio_dp_loops_over_planner": float(
            np.median(loops_ms) / np.median(vector_ms)
        ),
        "note": "2-core machine shared with other jobs: absolute times are under load; "
        "the ratios are same-run",
    }
    out = ROOT / "out" / "bench"
    out.mkdir(parents=True, exist_ok=True)
    (out / "st_planner.json").write_text(json.dumps(result, indent=2))
    return result


# The page `--markdown` writes, and `--quick`'s settings.
TITLE = "Benchmark: the s-t planner's replan"
QUICK = {"replans": 10, "repeats": 1, "baseline_replans": 1}


def main(argv=None):
    parser = _baseline.OneLineParser(description=__doc__.split("\n")[0])
    parser.add_argument(
        "--replans",
        type=_baseline.positive_int,
        default=60,
        help="replan states (0.1 s apart)",
    )
    parser.add_argument(
        "--repeats",
        type=_baseline.positive_int,
        default=3,
        help="passes over the replans",
    )
    parser.add_argument(
        "--baseline-replans",
        type=_baseline.positive_int,
        default=3,
        help="replans for the DP-loops baseline",
    )
    _baseline.add_report_arguments(parser)
    args = _baseline.parse(parser, argv, QUICK)
    with _baseline.report(args, "bench_st_planner", TITLE):
        r = run(args.replans, args.baseline_replans, args.repeats)
        print(json.dumps(r, indent=2))
        pl, qp, dp = r["planner"], r["qp_rebuilt"], r["dp_loops"]
        print(
            f"planner: median {pl['median_ms']:.2f} ms, p99 {pl['p99_ms']:.2f} ms "
            f"over {pl['n']} replans; QP rebuilt every replan: median "
            f"{qp['median_ms']:.2f} ms (x{r['ratio_qp_rebuilt_over_planner']:.2f}); "
            f"DP in Python loops: median {dp['median_ms']:.0f} ms "
            f"(x{r['ratio_dp_loops_over_planner']:.0f})"
        )


if __name__ == "__main__":
    main()
