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
import os
import time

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
    # The process that ran the scenario: its pid, how many scenarios it had
    # run (this one included) and its resident set after it [MB].
    "worker_pid",
    "worker_task",
    "rss_mb",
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
    from pfs_drake.campaign.families import generate, scenario_entry
    from pfs_drake.campaign.memory import count_task, release_systems
    from pfs_drake.campaign.reference import scenario_reference
    from pfs_drake.sim.simulate import simulate

    fi, k, sid = scenario_entry(spec, index)
    base = {"index": index, "scenario_id": sid, "family": spec.families[fi].family}
    try:
        # `generate` runs check_scenario (the budget included) on the result.
        g = generate(spec, fi, k, index, sid)
    except Exception as e:
        over = bool(getattr(e, "over_budget", False))
        info = count_task()
        return [
            {
                **base,
                "controller": c,
                "over_budget": over,
                "error": _error_text("budget" if over else "generate", e),
                "worker_pid": info["pid"],
                "worker_task": info["task"],
                "rss_mb": info["rss_mb"],
            }
            for c in controllers
        ]
    scenario, offline = g.scenario, g.offline
    problems, over = [], False
    try:
        scenario_reference(scenario, offline, spec.reference)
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
            release_systems(result.diagram)  # pydrake keeps it alive (`memory`)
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
    info = count_task()
    for row in rows:
        row.update(
            worker_pid=info["pid"], worker_task=info["task"], rss_mb=info["rss_mb"]
        )
    return rows


def _crash_rows(spec, index: int, controllers: list[str], e: BaseException):
    """The rows of a scenario whose task raised outside `soak_scenario`'s own
    handling (e.g. its result could not be returned)."""
    from pfs_drake.campaign.families import scenario_entry

    fi, _, sid = scenario_entry(spec, index)
    return [
        {
            "index": index,
            "scenario_id": sid,
            "family": spec.families[fi].family,
            "controller": c,
            "error": _error_text("worker", e),
        }
        for c in controllers
    ]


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
        "families": sorted({r.get("family", "") for r in rows} - {""}),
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


# soak_memory.csv's columns (after "scenario", the count of scenarios done)
# -> the soak.csv column each comes from.
MEMORY_KEYS = {"pid": "worker_pid", "task": "worker_task", "rss_mb": "rss_mb"}


def _write_memory_csv(filename: str, samples: list[dict]) -> None:
    tmp = filename + ".tmp"
    with open(tmp, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(["scenario", *MEMORY_KEYS])
        for k, sample in enumerate(samples, 1):
            w.writerow([k, *(sample[key] for key in MEMORY_KEYS)])
    os.replace(tmp, filename)


def memory_of_rows(rows: list[dict], window: int) -> dict:
    """`memory.memory_profile` of the scenarios of soak.csv rows (one sample
    per scenario), ordered by (worker_pid, worker_task): each process's
    scenarios in the order it ran them, the processes in pid order (the
    order they were started, unless pids wrapped around). For a soak
    resumed or interrupted, whose soak_memory.csv covers one call only."""
    from pfs_drake.campaign.memory import memory_profile

    first = {}
    for r in rows:
        if r.get("rss_mb") is not None and r.get("worker_pid") is not None:
            first.setdefault(r["index"], r)
    ordered = sorted(first.values(), key=lambda r: (r["worker_pid"], r["worker_task"]))
    samples = [{k: r[c] for k, c in MEMORY_KEYS.items()} for r in ordered]
    return memory_profile(samples, window)


_INT_COLUMNS = (
    "index",
    "nan_values",
    "nonfinite_values",
    "ticks",
    "tick_budget",
    "worker_pid",
    "worker_task",
)
_BOOL_COLUMNS = ("over_budget", "collided", "arrived")
_FLOAT_COLUMNS = ("min_clearance", "sim_wall_time_s", "rss_mb")


def read_soak_csv(filename: str) -> list[dict]:
    """The rows of a soak.csv with their types back (ints, booleans, floats;
    empty cells absent), as `soak_scenario` returned them."""
    rows = []
    with open(filename, newline="", encoding="utf-8") as f:
        for raw in csv.DictReader(f):
            row = {}
            for key, text in raw.items():
                if text == "" and key != "error":
                    continue
                if key in _INT_COLUMNS:
                    row[key] = int(text)
                elif key in _BOOL_COLUMNS:
                    row[key] = text == "True"
                elif key in _FLOAT_COLUMNS:
                    row[key] = float(text)
                else:
                    row[key] = text
            rows.append(row)
    return rows


def soak_order(spec) -> list[int]:
    """Scenario indices in soak order: the families interleaved (scenario k
    of every family, then k + 1, ...), so that a soak stopped early, or
    limited to its first N, covers every family evenly."""
    from pfs_drake.campaign.families import scenario_list

    listing = scenario_list(spec)
    return sorted(range(len(listing)), key=lambda i: (listing[i][1], listing[i][0]))


def run_soak(
    spec,
    out: str | None = None,
    *,
    workers: int = 1,
    round_robin: bool = False,
    limit: int | None = None,
    resume: bool = False,
    log=None,
    in_process: bool | None = None,
) -> dict:
    """Soak the scenarios of `spec` with all its controllers (with
    `round_robin`, scenario i with controller i mod len(controllers) only: a
    quick soak that still runs every controller and family); returns the
    totals (see the module docstring) and writes DIR/soak.csv and soak.json
    when `out` is given.

    `limit`: only the first `limit` scenarios of `soak_order`. `resume`:
    keep the rows of an existing DIR/soak.csv (written by a run of the same
    spec: DIR/soak.json's `spec_digest` must match) and run only the
    (scenario, controller) pairs it lacks; the totals count all rows.
    soak.csv is rewritten at least every 10 s, at the end and on Ctrl-C, so
    an interrupted soak resumes where it stopped. `log(text)` receives a
    progress line per ~5 %.

    `in_process`: run the scenarios in this process (default: with
    `workers` <= 1), else in `workers` processes replaced every
    `TASKS_PER_WORKER` scenarios. totals["memory"] is the resident set of
    the processes against the number of scenarios of this call
    (`memory.memory_profile`); DIR/soak_memory.csv holds it per scenario
    (in completion order)."""
    from pfs_drake.campaign.memory import TASKS_PER_WORKER, memory_profile
    from pfs_drake.campaign.runner import check_resume_digest, restarting_pool
    from pfs_drake.campaign.spec import spec_digest

    order = soak_order(spec)
    if limit is not None:
        order = order[:limit]
    names = list(spec.controllers)
    digest = spec_digest(spec)

    def controllers(i):
        return [names[i % len(names)]] if round_robin else names

    rows: list[dict] = []
    samples = []  # per scenario of this call, in completion order
    if out:
        os.makedirs(out, exist_ok=True)
        csv_file = os.path.join(out, "soak.csv")
        json_file = os.path.join(out, "soak.json")
        if resume and os.path.isfile(csv_file):
            # soak.json is written first (the digest), so an interrupted soak
            # has it too.
            check_resume_digest(csv_file, json_file, spec)
            rows = read_soak_csv(csv_file)
        with open(json_file, "w", encoding="utf-8") as f:
            json.dump({"spec_digest": digest, "complete": False}, f, indent=2)
    done_pairs = {(r["index"], r["controller"]) for r in rows}
    tasks = []
    for i in order:
        missing = [c for c in controllers(i) if (i, c) not in done_pairs]
        if missing:
            tasks.append((i, missing))
    n = len(tasks)
    start = time.perf_counter()
    step = max(1, n // 20)
    last_write = [time.perf_counter()]

    def save():
        if out:
            _write_csv(csv_file, rows)
            _write_memory_csv(os.path.join(out, "soak_memory.csv"), samples)
            last_write[0] = time.perf_counter()

    def collect(result, done):
        rows.extend(result)
        if result and "rss_mb" in result[0]:
            samples.append({k: result[0][c] for k, c in MEMORY_KEYS.items()})
        if log and (done % step == 0 or done == n):
            bad = sum(1 for r in rows if r.get("error"))
            elapsed = time.perf_counter() - start
            log(
                f"soak: {done}/{n} scenarios to run, {elapsed:.0f} s, ETA "
                f"{elapsed / done * (n - done):.0f} s, {bad} runs with errors"
            )
        if time.perf_counter() - last_write[0] > 10.0:
            save()

    try:
        if workers <= 1 if in_process is None else in_process:
            for done, (i, cs) in enumerate(tasks, 1):
                collect(soak_scenario(spec, i, cs), done)
        else:
            by_index = dict(tasks)
            for done, result in enumerate(
                restarting_pool(
                    soak_scenario,
                    {i: (spec, i, cs) for i, cs in by_index.items()},
                    max(1, workers),
                    lambda i, e: _crash_rows(spec, i, by_index[i], e),
                ),
                1,
            ):
                collect(result, done)
    finally:
        save()
    totals = _totals(rows, time.perf_counter() - start)
    totals["spec_digest"] = digest
    totals["spec_scenarios"] = len(soak_order(spec))
    totals["complete"] = True
    here = workers <= 1 if in_process is None else in_process
    window = TASKS_PER_WORKER * (1 if here else max(1, workers))
    totals["memory"] = memory_profile(samples, window)
    if out:
        with open(json_file, "w", encoding="utf-8") as f:
            json.dump(totals, f, indent=2)
    return totals
