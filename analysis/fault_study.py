"""Faults on the case study and on a campaign sample (issue 14 item 4).

    .venv/bin/python analysis/fault_study.py --out out/fault_study \
        [--per-family 1] [--controllers pfs stop_and_go cbf_filter]

For each fault of `pfs_drake.verification.faults.FAULTS` (times at 0.25 T):

* estimator: the paper's obstacle through the faulted sensor and the
  estimator alone (12 s, seed 0): largest position error after 1 s, largest
  squared Mahalanobis distance of it under the estimator's own covariance
  (the stated bound: chi-square(2) 0.9999 quantile 18.4), samples gated and
  rejected as stale, and for the acceleration changes the re-convergence
  time against a same-noise run without the change
  (`verification.faults.reconvergence_time`);
* the case study under `pfs` (collided, smallest true distance d);
* the first `--per-family` scenarios of every family of
  diagrams/campaigns/crossings.yaml under each controller: collisions (and
  how many of those the optimal reference, with perfect knowledge of the
  faulted truth, could avoid) and the smallest clearance.

The wheel allocation is off (it is logged only and does not change the run).
Writes DIR/faults.csv (one row per fault x run) and DIR/faults.md (tables).
"""

import argparse
import copy
import csv
import os
import time

import numpy as np
import scipy.stats

from pfs_drake.campaign.families import generate, scenario_list
from pfs_drake.campaign.reference import optimal_reference
from pfs_drake.campaign.spec import load_campaign
from pfs_drake.estimation.estimator import EstimatorParams, SimulateObstacleTracking
from pfs_drake.offline.plan import plan_offline
from pfs_drake.scenario import (
    build_obstacle_motion,
    build_obstacles,
    build_sensor_params,
    load_scenario,
)
from pfs_drake.sim.simulate import simulate
from pfs_drake.verification.faults import (
    FAULTS,
    apply_fault,
    reconvergence_time,
    tracking_errors,
)

CASE_STUDY = "diagrams/scenarios/kyriakopoulos1993.yaml"
SPEC = "diagrams/campaigns/crossings.yaml"
BOUND = scipy.stats.chi2.ppf(0.9999, df=2)


def estimator_row(scenario, fault, T):
    faulted = apply_fault(scenario, fault, T)
    sensor = build_sensor_params(faulted.sensor)
    sigma = max(faulted.sensor.sigma_xy, 1e-4)
    params = EstimatorParams(
        rate_hz=faulted.sensor.rate_hz,
        sigma_x=sigma,
        sigma_y=sigma,
        sigma_yaw=max(faulted.sensor.sigma_yaw, 1e-4),
        reject_repeats=faulted.sensor.sigma_xy > 0,
    )
    motion = build_obstacle_motion(faulted.obstacles[0])
    log = SimulateObstacleTracking(motion, sensor, params, t_end=12.0, seed=0)
    err = tracking_errors(log)
    status = log.status[-1]
    row = {
        "est_max_position_error_m": float(err.position.max()),
        "est_max_nees": float(err.nees.max()),
        "est_within_bound": bool(err.nees.max() < BOUND),
        "est_gated": int(status[3]),
        "est_stale": int(status[7]),
        "est_reinitialized": int(status[5]),
        "reconvergence_s": "",
    }
    if motion.switch_time is not None:
        clean = SimulateObstacleTracking(
            build_obstacle_motion(scenario.obstacles[0]),
            sensor,
            params,
            t_end=12.0,
            seed=0,
        )
        rt, peak_p, peak_v = reconvergence_time(log, clean, motion.switch_time)
        row.update(
            reconvergence_s=rt,
            peak_excess_position_m=peak_p,
            peak_excess_velocity=peak_v,
        )
    return row


def run_row(scenario, offline, controller):
    sc = copy.deepcopy(scenario)
    sc.controller.allocation_formulation = "none"
    sc.controller.allocation_period = None
    start = time.perf_counter()
    r = simulate(sc, controller=controller, offline=offline)
    d = r.column("d")
    return {
        "collided": bool(r.summary["collided"]),
        "min_distance_m": float(np.min(d)),
        "arrived": bool(r.summary["arrived"]),
        "final_time_s": r.summary["final_time"],
        "wall_s": time.perf_counter() - start,
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/fault_study")
    ap.add_argument("--per-family", type=int, default=1)
    ap.add_argument(
        "--controllers", nargs="+", default=["pfs", "stop_and_go", "cbf_filter"]
    )
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    case = load_scenario(CASE_STUDY)
    case_offline = plan_offline(case)
    T_case = case_offline.nominal.final_time
    spec = load_campaign(SPEC)
    sample = []
    for i, (fi, k, sid) in enumerate(scenario_list(spec)):
        if k < args.per_family:
            sample.append(generate(spec, fi, k, i, sid))
    rows = []
    for fault in FAULTS:
        est = estimator_row(case, fault, T_case)
        faulted = apply_fault(case, fault, T_case)
        rows.append(
            {
                "fault": fault,
                "run": "case_study",
                "controller": "pfs",
                **est,
                **run_row(faulted, case_offline, "pfs"),
            }
        )
        for g in sample:
            T = g.offline.nominal.final_time
            sc = apply_fault(g.scenario, fault, T)
            ref = optimal_reference(
                g.offline,
                build_obstacles(sc),
                sc.simulator.time_limit,
                spec.reference,
                arrival_tolerance_s=sc.simulator.arrival_tolerance_s,
                arrival_tolerance_v=sc.simulator.arrival_tolerance_v,
                v_start=sc.plan.v_start,
            )
            for c in args.controllers:
                rows.append(
                    {
                        "fault": fault,
                        "run": g.scenario_id,
                        "controller": c,
                        "unavoidable": bool(ref.unavoidable),
                        **run_row(sc, g.offline, c),
                    }
                )
        print(f"{fault}: done ({len(rows)} rows)", flush=True)
    columns = sorted(
        {k for r in rows for k in r},
        key=lambda k: (k not in ("fault", "run", "controller"), k),
    )
    with open(os.path.join(args.out, "faults.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=columns)
        w.writeheader()
        w.writerows(rows)
    lines = [
        "| fault | estimator: max pos. error [m] / max NEES (bound 18.4) / gated / "
        "stale / re-init | re-convergence [s] | case study (pfs): collided, "
        "min d [m] | "
        + " | ".join(
            f"campaign {c}: collisions (avoidable), min d [m]" for c in args.controllers
        )
        + " |",
        "|" + "---|" * (4 + len(args.controllers)),
    ]
    for fault in FAULTS:
        case_row = next(
            r for r in rows if r["fault"] == fault and r["run"] == "case_study"
        )
        rc = case_row["reconvergence_s"]
        cells = [
            fault,
            f"{case_row['est_max_position_error_m']:.3f} / "
            f"{case_row['est_max_nees']:.1f}"
            f" / {case_row['est_gated']} / {case_row['est_stale']} / "
            f"{case_row['est_reinitialized']}",
            f"{rc:.2f}" if rc != "" else "",
            f"{'yes' if case_row['collided'] else 'no'}, "
            f"{case_row['min_distance_m']:.3f}",
        ]
        for c in args.controllers:
            sub = [
                r
                for r in rows
                if r["fault"] == fault
                and r["controller"] == c
                and r["run"] != "case_study"
            ]
            coll = sum(r["collided"] for r in sub)
            avoidable = sum(r["collided"] and not r["unavoidable"] for r in sub)
            cells.append(
                f"{coll}/{len(sub)} ({avoidable}), "
                f"{min(r['min_distance_m'] for r in sub):.3f}"
            )
        lines.append("| " + " | ".join(cells) + " |")
    text = "\n".join(lines) + "\n"
    with open(os.path.join(args.out, "faults.md"), "w") as f:
        f.write(text)
    print(text)


if __name__ == "__main__":
    main()
