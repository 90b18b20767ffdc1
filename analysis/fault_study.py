"""Faults on the case study and on the fault campaign (issue 14 item 4).

    .venv/bin/pfs-drake campaign diagrams/campaigns/faults.yaml --out out/faults
    .venv/bin/python analysis/fault_study.py --campaign out/faults/results.csv \
        --out out/fault_study

For each fault of `pfs_drake.verification.faults.FAULTS` (times at 0.25 T;
the same names and levels as the `faults` of diagrams/campaigns/faults.yaml):

* estimator: the paper's obstacle through the faulted sensor and the
  estimator alone (12 s, seed 0): largest position error after 1 s, largest
  squared Mahalanobis distance of it under the estimator's own covariance
  (the stated bound: chi-square(2) 0.9999 quantile 18.4), samples gated and
  rejected as stale, track re-initialisations, and for the acceleration
  changes the re-convergence time against a same-noise run without the
  change (`verification.faults.reconvergence_time`);
* the case study under every controller of `--controllers` (collided,
  smallest true distance d);
* with `--campaign`, the fault campaign's results.csv per fault and
  controller: collisions, how many of them the optimal reference (perfect
  knowledge of the faulted truth) avoids, the smallest and the median
  clearance, and arrivals.

Re-convergence after an acceleration step is also measured over step sizes
(`--steps`) and sensor seeds 0-2 on the paper's obstacle.

The wheel allocation is off (it is logged only and does not change a run).
Writes DIR/faults.csv (estimator and case-study rows), DIR/campaign.csv (per
fault x controller), DIR/reconvergence.csv and DIR/faults.md (the tables).
"""

import copy
import csv
import os
import sys
import time

import numpy as np
import scipy.stats

from pfs_drake.estimation.estimator import EstimatorParams, SimulateObstacleTracking
from pfs_drake.scenario import (
    build_obstacle_motion,
    build_sensor_params,
    load_scenario,
    plan_offline,
)
from pfs_drake.sim.simulate import simulate
from pfs_drake.verification.faults import (
    FAULTS,
    apply_fault,
    apply_fault_config,
    fault_configs,
    reconvergence_time,
    tracking_errors,
)

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _baseline  # noqa: E402

CASE_STUDY = "diagrams/scenarios/kyriakopoulos1993.yaml"
CONTROLLERS = [
    "nominal",
    "pfs",
    "pfs_retime",
    "stop_and_go",
    "cbf_filter",
    "st_planner",
]
BOUND = scipy.stats.chi2.ppf(0.9999, df=2)


def _estimator_params(sensor_config):
    sigma = max(sensor_config.sigma_xy, 1e-4)
    return EstimatorParams(
        rate_hz=sensor_config.rate_hz,
        sigma_x=sigma,
        sigma_y=sigma,
        sigma_yaw=max(sensor_config.sigma_yaw, 1e-4),
        reject_repeats=sensor_config.sigma_xy > 0,
    )


def estimator_row(scenario, faulted, seed=0):
    """The estimator alone on `faulted`'s first obstacle (12 s, `seed`), with
    the re-convergence against `scenario`'s obstacle if it changes."""
    sensor = build_sensor_params(faulted.sensor)
    params = _estimator_params(faulted.sensor)
    motion = build_obstacle_motion(faulted.obstacles[0])
    log = SimulateObstacleTracking(motion, sensor, params, t_end=12.0, seed=seed)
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
            seed=seed,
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


def campaign_faults(rows) -> list[str]:
    """The fault names of a campaign's rows: the built-in FAULTS first, in
    their order, then a spec's own names as they first appear."""
    present = list(dict.fromkeys(r["fault"] for r in rows))
    return [f for f in FAULTS if f in present] + [f for f in present if f not in FAULTS]


def campaign_table(results_csv, controllers):
    """[{fault, controller, runs, collisions, avoidable, arrived, errors,
    min_clearance, median_clearance}] from a fault campaign's results.csv, in
    the order of FAULTS then `controllers`."""
    with open(results_csv, newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    out = []
    for fault in campaign_faults(rows):
        for c in controllers:
            sub = [r for r in rows if r["fault"] == fault and r["controller"] == c]
            if not sub:
                continue
            ok = [r for r in sub if not r["error"]]
            clear = np.array([float(r["min_clearance"]) for r in ok])
            out.append(
                {
                    "fault": fault,
                    "controller": c,
                    "runs": len(sub),
                    "errors": len(sub) - len(ok),
                    "collisions": sum(r["collided"] == "True" for r in ok),
                    "avoidable": sum(
                        r["collided"] == "True" and r["unavoidable"] == "False"
                        for r in ok
                    ),
                    "arrived": sum(r["arrived"] == "True" for r in ok),
                    "min_clearance": float(clear.min()) if len(clear) else np.nan,
                    "median_clearance": float(np.median(clear))
                    if len(clear)
                    else np.nan,
                }
            )
    return out


def reconvergence_sweep(case, T, steps, seeds=(0, 1, 2)):
    """Re-convergence [s] of the estimator on the paper's obstacle after an
    acceleration step of each size in `steps` [m/s^2] at 0.25 T, per seed."""
    rows = []
    for step in steps:
        (config,) = fault_configs(["none"])
        config.acceleration_change = float(step)
        faulted = apply_fault_config(case, config, T)
        for seed in seeds:
            r = estimator_row(case, faulted, seed=seed)
            rows.append(
                {
                    "step_m_s2": step,
                    "seed": seed,
                    "reconvergence_s": r["reconvergence_s"],
                    "gated": r["est_gated"],
                    "reinitialized": r["est_reinitialized"],
                    "max_nees": r["est_max_nees"],
                }
            )
    return rows


def campaign_lines(args):
    """The fault campaign table of `args.campaign` (markdown lines)."""
    table = campaign_table(args.campaign, args.controllers)
    _write_csv(os.path.join(args.out, "campaign.csv"), table)
    n = table[0]["runs"] if table else 0
    lines = [
        f"Fault campaign ({args.campaign}, {n} scenarios per fault): "
        "collisions (of them avoidable by the optimal reference), smallest / "
        "median clearance [m]:",
        "",
        "| fault | " + " | ".join(f"`{c}`" for c in args.controllers) + " |",
        "|" + "---|" * (1 + len(args.controllers)),
    ]
    for fault in list(dict.fromkeys(r["fault"] for r in table)):
        cells = []
        for c in args.controllers:
            r = next(
                (r for r in table if r["fault"] == fault and r["controller"] == c),
                None,
            )
            if r is None:
                cells.append("")
                continue
            err = f", {r['errors']} errors" if r["errors"] else ""
            cells.append(
                f"{r['collisions']} ({r['avoidable']}), "
                f"{r['min_clearance']:.3f} / {r['median_clearance']:.3f}{err}"
            )
        if any(cells):
            lines.append(f"| {fault} | " + " | ".join(cells) + " |")
    return lines


def _write_csv(filename, rows):
    columns = []
    for r in rows:
        columns += [k for k in r if k not in columns]
    with open(filename, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=columns)
        w.writeheader()
        w.writerows(rows)


def main():
    ap = _baseline.OneLineParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/fault_study")
    ap.add_argument("--campaign", default=None, help="a fault campaign's results.csv")
    ap.add_argument("--controllers", nargs="+", default=CONTROLLERS)
    ap.add_argument("--steps", nargs="+", type=float, default=[-0.9, -0.3, 0.3, 0.9])
    ap.add_argument(
        "--campaign-only",
        action="store_true",
        help="only the campaign table (DIR/campaign.csv, DIR/campaign.md)",
    )
    args = ap.parse_args()
    from pfs_drake.sim.diagram import CONTROLLERS as REGISTERED

    unknown = [c for c in args.controllers if c not in REGISTERED]
    if unknown:
        _baseline.fail(
            f"--controllers: unknown {unknown}; registered: {sorted(REGISTERED)}"
        )
    if args.campaign_only and args.campaign is None:
        _baseline.fail(
            "--campaign-only needs --campaign (a fault campaign's results.csv)"
        )
    if args.campaign is not None:
        try:
            with open(args.campaign, newline="", encoding="utf-8") as f:
                header = next(csv.reader(f), [])
        except (OSError, UnicodeDecodeError) as e:
            _baseline.fail(f"--campaign: cannot read {args.campaign} ({e})")
        missing = [c for c in ("fault", "controller", "collided") if c not in header]
        if missing:
            _baseline.fail(
                f"--campaign: {args.campaign} is not a campaign's results.csv "
                f"(no {missing[0]} column)"
            )
    os.makedirs(args.out, exist_ok=True)
    if args.campaign_only:
        text = "\n".join(campaign_lines(args)) + "\n"
        with open(os.path.join(args.out, "campaign.md"), "w") as f:
            f.write(text)
        print(text)
        return
    case = load_scenario(CASE_STUDY)
    case_offline = plan_offline(case)
    T_case = case_offline.nominal.final_time
    rows = []
    for fault in FAULTS:
        faulted = apply_fault(case, fault, T_case)
        est = estimator_row(case, faulted)
        for c in args.controllers:
            rows.append(
                {
                    "fault": fault,
                    "run": "case_study",
                    "controller": c,
                    **est,
                    **run_row(faulted, case_offline, c),
                }
            )
        print(f"{fault}: case study done", flush=True)
    _write_csv(os.path.join(args.out, "faults.csv"), rows)
    sweep = reconvergence_sweep(case, T_case, args.steps)
    _write_csv(os.path.join(args.out, "reconvergence.csv"), sweep)

    lines = [
        "Estimator (paper's obstacle, 12 s, seed 0) and the case study:",
        "",
        "| fault | max position error [m] / max NEES (bound 18.4) / gated / stale "
        "/ re-init | re-convergence [s] | "
        + " | ".join(f"`{c}`: collided, min d [m]" for c in args.controllers)
        + " |",
        "|" + "---|" * (3 + len(args.controllers)),
    ]
    for fault in FAULTS:
        sub = [r for r in rows if r["fault"] == fault]
        e = sub[0]
        rc = e["reconvergence_s"]
        cells = [
            fault,
            f"{e['est_max_position_error_m']:.3f} / {e['est_max_nees']:.1f} / "
            f"{e['est_gated']} / {e['est_stale']} / {e['est_reinitialized']}",
            f"{rc:.2f}" if rc != "" else "",
        ]
        for c in args.controllers:
            r = next(r for r in sub if r["controller"] == c)
            cells.append(
                f"{'**yes**' if r['collided'] else 'no'}, {r['min_distance_m']:.3f}"
            )
        lines.append("| " + " | ".join(cells) + " |")
    lines += [
        "",
        "Re-convergence after an acceleration step at 0.25 T (paper's obstacle):",
        "",
        "| step [m/s^2] | re-convergence [s], seeds 0 / 1 / 2 | gated | re-init |",
        "|---|---|---|---|",
    ]
    for step in args.steps:
        sub = [r for r in sweep if r["step_m_s2"] == step]
        lines.append(
            f"| {step:+.1f} | "
            + " / ".join(f"{r['reconvergence_s']:.2f}" for r in sub)
            + f" | {' / '.join(str(r['gated']) for r in sub)} | "
            + f"{' / '.join(str(r['reinitialized']) for r in sub)} |"
        )
    if args.campaign:
        lines += [""] + campaign_lines(args)
    text = "\n".join(lines) + "\n"
    with open(os.path.join(args.out, "faults.md"), "w") as f:
        f.write(text)
    print(text)


if __name__ == "__main__":
    main()
