"""Soak test of a campaign (issue 14 item 5): every generated scenario x
controller run in-process, each log checked, nothing written per run.

For each scenario: generate it (`families.generate`), check it like a
scenario file (`scenario.check_scenario`: envelope, consistency and the
resource budget `check_budget`), search the optimal reference
(`reference.optimal_reference`), then simulate every controller with the
shared off-line plan and check its log:

* an exception anywhere (generation, check, reference, simulation) is counted
  with its text, never raised;
* NaN: any NaN in any column of any log, except the wheel-allocation
  columns of a run with `controller.allocation_formulation: none` (they hold
  no data then, by configuration). Infinities are legitimate in three
  columns and counted apart (`d_est` is +inf before the estimator's first
  measurement; `lambda_max`, `mu_max` are -inf when the swept set is empty
  and +inf when unbounded, `prediction.classifier`); an infinity anywhere
  else counts as non-finite;
* budget: a scenario that fails `check_budget`, or a run that simulates more
  control ticks than its `simulator.time_limit / controller.period` + 1.

`DIR/soak.csv` has one row per scenario x controller; `DIR/soak.json` the
totals, the rows with a problem, and the wall times (median, 90th percentile,
largest) of the simulations.
"""

from __future__ import annotations

import csv
import json
import math
import multiprocessing
import os
import time
from concurrent.futures import ProcessPoolExecutor, as_completed

import numpy as np

INF_COLUMNS = ("d_est", "lambda_max", "mu_max")
SOAK_COLUMNS = [
    "index",
    "scenario_id",
    "family",
    "controller",
    "error",
    "nan_values",
    "nonfinite_values",
    "ticks",
    "tick_budget",
    "over_budget",
    "collided",
    "min_clearance",
    "arrived",
    "sim_wall_time_s",
]


def _error_text(where: str, e: BaseException) -> str:
    return f"{where}: {type(e).__name__}: {e}".replace("\n", " ")[:300]


def allocation_columns(columns) -> list[str]:
    """The log columns of the wheel allocation (margin_min, w{i}_*, alloc_*)."""
    return [
        c
        for c in columns
        if c in ("margin_min", "alloc_status", "alloc_t")
        or (c[:1] == "w" and c[1:2].isdigit())
    ]


def check_log(columns, log: np.ndarray, allocation: bool = True) -> tuple[int, int]:
    """(NaN values, non-finite values outside INF_COLUMNS) of one run's log;
    without `allocation` its columns (all NaN then) are not counted."""
    log = np.asarray(log, dtype=float)
    skip = set() if allocation else set(allocation_columns(columns))
    checked = [i for i, c in enumerate(columns) if c not in skip]
    nan = int(np.count_nonzero(np.isnan(log[:, checked])))
    keep = [i for i in checked if columns[i] not in INF_COLUMNS]
    nonfinite = int(np.count_nonzero(np.isinf(log[:, keep])))
    return nan, nonfinite


def soak_scenario(spec, index: int, controllers: list[str]) -> list[dict]:
    """The soak rows of scenario `index` of `spec` (never raises)."""
    from pfs_drake.campaign.families import generate, scenario_list
    from pfs_drake.campaign.reference import optimal_reference
    from pfs_drake.scenario import build_obstacles, check_budget, check_scenario
    from pfs_drake.sim.simulate import simulate

    fi, k, sid = scenario_list(spec)[index]
    base = {"index": index, "scenario_id": sid, "family": spec.families[fi].family}
    try:
        g = generate(spec, fi, k, index, sid)
    except Exception as e:
        return [
            {**base, "controller": c, "error": _error_text("generate", e)}
            for c in controllers
        ]
    scenario, offline = g.scenario, g.offline
    problems, over = [], False
    try:
        check_budget(scenario)
    except ValueError as e:
        over = True
        problems.append(_error_text("budget", e))
    try:
        check_scenario(scenario)
    except ValueError as e:
        problems.append(_error_text("check_scenario", e))
    try:
        optimal_reference(
            offline,
            build_obstacles(scenario),
            scenario.simulator.time_limit,
            spec.reference,
            arrival_tolerance_s=scenario.simulator.arrival_tolerance_s,
            arrival_tolerance_v=scenario.simulator.arrival_tolerance_v,
            v_start=scenario.plan.v_start,
        )
    except Exception as e:
        problems.append(_error_text("reference", e))
    budget = math.floor(scenario.simulator.time_limit / scenario.controller.period) + 1
    rows = []
    for c in controllers:
        row = {**base, "controller": c, "tick_budget": budget, "over_budget": over}
        errors = list(problems)
        start = time.perf_counter()
        try:
            result = simulate(scenario, controller=c, offline=offline)
            allocation = scenario.controller.allocation_formulation != "none"
            nan, nonfinite = check_log(result.columns, result.log, allocation)
            d = result.column("d")
            ticks = int(result.log.shape[0])
            row.update(
                nan_values=nan,
                nonfinite_values=nonfinite,
                ticks=ticks,
                over_budget=over or ticks > budget,
                collided=bool(result.summary["collided"]),
                min_clearance=float(np.min(d)) if len(d) else float("nan"),
                arrived=bool(result.summary["arrived"]),
            )
        except Exception as e:
            errors.append(_error_text("simulate", e))
        row["sim_wall_time_s"] = time.perf_counter() - start
        row["error"] = "; ".join(errors)
        rows.append(row)
    return rows


def _totals(rows: list[dict], wall_s: float) -> dict:
    def count(key):
        return int(sum(bool(r.get(key)) for r in rows))

    walls = np.array([r["sim_wall_time_s"] for r in rows if "sim_wall_time_s" in r])
    bad = [
        r
        for r in rows
        if r.get("error")
        or r.get("nan_values")
        or r.get("nonfinite_values")
        or r.get("over_budget")
    ]
    return {
        "scenarios": len({r["index"] for r in rows}),
        "runs": len(rows),
        "controllers": sorted({r["controller"] for r in rows}),
        "families": sorted({r["family"] for r in rows}),
        "exceptions": count("error"),
        "runs_with_nan": count("nan_values"),
        "nan_values": int(sum(r.get("nan_values") or 0 for r in rows)),
        "runs_with_nonfinite": count("nonfinite_values"),
        "runs_over_budget": count("over_budget"),
        "collisions": count("collided"),
        "sim_wall_time_s": {
            "median": float(np.median(walls)) if len(walls) else None,
            "p90": float(np.percentile(walls, 90)) if len(walls) else None,
            "max": float(walls.max()) if len(walls) else None,
            "total": float(walls.sum()),
        },
        "wall_time_s": wall_s,
        "problems": [
            {
                k: r.get(k)
                for k in (
                    "scenario_id",
                    "controller",
                    "error",
                    "nan_values",
                    "nonfinite_values",
                    "ticks",
                    "tick_budget",
                )
            }
            for r in bad[:50]
        ],
    }


def _write_csv(filename: str, rows: list[dict]) -> None:
    tmp = filename + ".tmp"
    with open(tmp, "w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=SOAK_COLUMNS, extrasaction="ignore")
        w.writeheader()
        for r in sorted(rows, key=lambda r: (r["index"], r["controller"])):
            w.writerow({c: r.get(c, "") for c in SOAK_COLUMNS})
    os.replace(tmp, filename)


def run_soak(
    spec,
    out: str | None = None,
    *,
    workers: int = 1,
    round_robin: bool = False,
    log=None,
) -> dict:
    """Soak every scenario of `spec` with all its controllers (with
    `round_robin`, scenario i with controller i mod len(controllers) only: a
    quick soak that still runs every controller and family); returns the
    totals (see the module docstring) and writes DIR/soak.csv and soak.json
    when `out` is given. `log(text)` receives a progress line per ~5 %."""
    from pfs_drake.campaign.families import scenario_list

    n = len(scenario_list(spec))
    names = list(spec.controllers)

    def controllers(i):
        return [names[i % len(names)]] if round_robin else names

    rows: list[dict] = []
    start = time.perf_counter()
    step = max(1, n // 20)

    def collect(result, done):
        rows.extend(result)
        if log and (done % step == 0 or done == n):
            bad = sum(1 for r in rows if r.get("error"))
            log(
                f"soak: {done}/{n} scenarios, {time.perf_counter() - start:.0f} s, "
                f"{bad} runs with errors"
            )
        if out and (done % step == 0 or done == n):
            _write_csv(os.path.join(out, "soak.csv"), rows)

    if out:
        os.makedirs(out, exist_ok=True)
    # Families interleaved (scenario k of every family, then k + 1, ...), so
    # that a soak stopped early has covered every family evenly.
    listing = scenario_list(spec)
    order = sorted(range(n), key=lambda i: (listing[i][1], listing[i][0]))
    if workers <= 1:
        for done, i in enumerate(order, 1):
            collect(soak_scenario(spec, i, controllers(i)), done)
    else:
        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
            futures = {
                pool.submit(soak_scenario, spec, i, controllers(i)): i for i in order
            }
            for done, fut in enumerate(as_completed(futures), 1):
                try:
                    result = fut.result()
                except Exception as e:  # a crashed worker is a result too
                    i = futures[fut]
                    result = [
                        {
                            "index": i,
                            "scenario_id": str(i),
                            "family": "",
                            "controller": c,
                            "error": _error_text("worker", e),
                        }
                        for c in controllers(i)
                    ]
                collect(result, done)
    totals = _totals(rows, time.perf_counter() - start)
    if out:
        _write_csv(os.path.join(out, "soak.csv"), rows)
        with open(os.path.join(out, "soak.json"), "w", encoding="utf-8") as f:
            json.dump(totals, f, indent=2)
    return totals
