"""Run a campaign: every scenario x controller, in-process per scenario, in
parallel over scenarios (a local process pool, or Dask), into `results.csv`.

One task per scenario: generate it (`families.generate`), plan off-line once,
search the optimal reference once, then simulate each controller in the same
process with the shared off-line plan. Every task is self-contained and
seeded, so the rows do not depend on the scheduler or the worker count.

`results.csv` is rewritten (to a temporary file, then renamed) as scenarios
finish (at most once a second, and at least 20 rewrite durations apart once
it is large) and at the end, sorted by scenario index and the spec's
controller order: it is a valid, complete-rows file at any moment, holds
every finished scenario after Ctrl-C, and
`--resume` skips the (scenario, controller) rows it already holds. A run
that raises is a row with its `error`; the campaign goes on.

Columns: `RESULT_COLUMNS`. Values are written as text once (floats with
`repr`, booleans True/False, missing values empty) and carried as text, so a
resumed file keeps its earlier rows byte for byte. The wall-time columns
(`WALL_COLUMNS`) are the only ones that differ between two runs of a spec.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import os
import sys
import time

import numpy as np

from pfs_drake.campaign.dask_pool import CampaignSetupError, dask_results
from pfs_drake.campaign.dask_pool import dask_client as _dask_client
from pfs_drake.campaign.memory import release_systems
from pfs_drake.campaign.pool import (  # noqa: F401 (the runner's public names)
    MAX_POOL_RESTARTS,
    WORKER_PRELOAD,
    WorkerPoolError,
    restarting_pool,
    worker_context,
)
from pfs_drake.campaign.pool import error_text as _error_text
from pfs_drake.campaign.spec import CampaignSpec, dump_scenario, spec_digest
from pfs_drake.sim.approach import APPROACH_COLUMNS
from pfs_drake.sim.metrics import METRIC_COLUMNS
from pfs_drake.sim.scoring import SCORE_COLUMNS

RESULT_COLUMNS = [
    # The contract, in its order.
    "index",
    "scenario_id",
    "family",
    "seed",
    "controller",
    "collided",
    "min_clearance",
    "arrived",
    "final_time",
    "T_nominal",
    "T_opt",
    "T_star",
    "unavoidable",
    "alarm_ticks",
    "max_penetration",
    "skid_ticks",
    "sim_wall_time_s",
    "error",
    # More.
    "fault",  # the spec's fault put into the scenario ("" without faults)
    "nominal_stretch",
    "path_length",
    "num_obstacles",
    "nominal_clearance",
    "reference_arrived",
    "first_collision_time",
    "saturated_ticks",
    "band_violation_ticks",
    "cbf_infeasible_ticks",
    "ticks",
    "plan_wall_time_s",
    "reference_wall_time_s",
    *SCORE_COLUMNS,  # recorded traffic (sim/scoring.py), and the reference's:
    "reference_progress",
    *METRIC_COLUMNS,  # decision stability (sim/metrics.py)
    *APPROACH_COLUMNS,  # the finish (sim/approach.py)
]
WALL_COLUMNS = ("sim_wall_time_s", "plan_wall_time_s", "reference_wall_time_s")
# The key of a run's (t, s, d) log trace in `_simulate_row`'s dict (taken out
# of the row by `run_scenario`; not a column).
TRACE_KEY = "_trace"


def fmt(value) -> str:
    """A value as results.csv text (see the module docstring)."""
    if value is None:
        return ""
    if isinstance(value, (bool, np.bool_)):
        return "True" if value else "False"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        return repr(float(value)) if np.isfinite(value) else ""
    return str(value).replace("\n", " ")


def run_scenario(
    spec: CampaignSpec, index: int, controllers: list[str], runs_dir: str | None
) -> dict:
    """Generate scenario `index` of `spec`, search its reference and simulate
    `controllers`. Never raises for a failing run: returns
    {"index", "rows": [dict of column -> text], "timing": {...}, "traces":
    {controller: {"t", "s", "d"} of its log}, "reference_trace": {"t", "s",
    "T_star", "arrived"} or None} (the traces draw the s-t figures of the
    worst runs without simulating them again)."""
    from pfs_drake.campaign.families import (
        entry_family,
        fault_name,
        generate,
        scenario_entry,
        scenario_seed,
    )
    from pfs_drake.campaign.reference import scenario_reference
    from pfs_drake.scenario import build_obstacles

    fi, k, sid = scenario_entry(spec, index)
    family = entry_family(spec, fi)
    base = {"index": fmt(index), "scenario_id": sid, "family": family}
    base["fault"] = fault_name(spec, index)
    # Known before generation, so that a scenario that fails to generate can
    # be looked into (`generate` draws from this seed).
    base["seed"] = fmt(scenario_seed(spec.seed, fi, k))
    timing = {"plan": np.nan, "reference": np.nan, "sim": {}}
    traces, ref_trace = {}, None

    def error_rows(message):
        return [
            {**_blank(), **base, "controller": c, "error": message} for c in controllers
        ]

    start = time.perf_counter()
    try:
        g = generate(spec, fi, k, index, sid)
    except Exception as e:  # a generation failure is a row, not a crash
        return {
            "index": index,
            "rows": error_rows(_error_text(e)),
            "timing": timing,
            "traces": traces,
            "reference_trace": None,
        }
    timing["plan"] = time.perf_counter() - start
    scenario, offline = g.scenario, g.offline
    obstacles = build_obstacles(scenario)
    common = {
        "nominal_stretch": fmt(g.nominal_stretch),
        "path_length": fmt(offline.path.length),
        "num_obstacles": fmt(len(obstacles)),
        "nominal_clearance": fmt(g.nominal_clearance),
        "T_nominal": fmt(offline.nominal.final_time),
        "T_opt": fmt(offline.optimal.final_time),
        "plan_wall_time_s": fmt(timing["plan"]),
    }
    ref_error = ""
    start = time.perf_counter()
    try:
        ref = scenario_reference(scenario, offline, spec.reference, obstacles)
        common.update(
            T_star=fmt(ref.T_star),
            unavoidable=fmt(ref.unavoidable),
            reference_arrived=fmt(ref.arrived),
            reference_progress=fmt(ref.progress),
        )
        ref_trace = {"t": ref.t, "s": ref.s, "T_star": ref.T_star}
        ref_trace["arrived"] = ref.arrived
    except Exception as e:
        ref_error = "reference: " + _error_text(e)
    timing["reference"] = time.perf_counter() - start
    common["reference_wall_time_s"] = fmt(timing["reference"])
    if runs_dir is not None:
        folder = os.path.join(runs_dir, sid)
        os.makedirs(folder, exist_ok=True)
        _write_text(os.path.join(folder, "scenario.yaml"), dump_scenario(scenario))
    rows = []
    for c in controllers:
        row = {**_blank(), **base, **common, "controller": c, "error": ref_error}
        start = time.perf_counter()
        try:
            row.update(_simulate_row(scenario, offline, c, runs_dir, sid))
            trace = row.pop(TRACE_KEY, None)
            if trace is not None:
                traces[c] = trace
        except Exception as e:
            row["error"] = "; ".join(x for x in (ref_error, _error_text(e)) if x)
        timing["sim"][c] = time.perf_counter() - start
        rows.append(row)
    return {
        "index": index,
        "rows": rows,
        "timing": timing,
        "traces": traces,
        "reference_trace": ref_trace,
    }


def _blank() -> dict:
    return {c: "" for c in RESULT_COLUMNS}


def _write_text(filename: str, text: str) -> None:
    tmp = filename + ".tmp"
    with open(tmp, "w", encoding="utf-8") as f:
        f.write(text)
    os.replace(tmp, filename)


def _simulate_row(scenario, offline, controller, runs_dir, sid) -> dict:
    from pfs_drake.sim.simulate import simulate

    result = simulate(scenario, controller=controller, offline=offline)
    try:
        return _row_of(result, scenario, controller, runs_dir, sid)
    finally:
        # pydrake keeps the diagram alive; what its systems hold is ours.
        release_systems(result.diagram)


def _row_of(result, scenario, controller, runs_dir, sid) -> dict:
    from pfs_drake.control.baselines import CBF_INFEASIBLE
    from pfs_drake.sim.simulate import empty_columns

    s = result.summary
    d = result.column("d")
    mode = result.column("mode")
    min_d = float(np.min(d)) if len(d) else np.nan
    if runs_dir is not None:
        from pfs_drake.outputs import versions, write_log

        folder = os.path.join(runs_dir, sid, controller)
        os.makedirs(folder, exist_ok=True)
        write_log(
            folder, result.columns, result.log, empty=empty_columns(result.columns)
        )
        # The controller's own scenario.yaml: `pfs-drake simulate` of it alone
        # repeats this log.csv (the folder above holds the shared scenario).
        named = dataclasses.replace(scenario, controller_name=controller)
        _write_text(os.path.join(folder, "scenario.yaml"), dump_scenario(named))
        _write_text(
            os.path.join(folder, "summary.json"),
            json.dumps({**s, "versions": versions()}, indent=2),
        )
    return {
        TRACE_KEY: {"t": result.column("t"), "s": result.column("s"), "d": d},
        "collided": fmt(s["collided"]),
        "min_clearance": fmt(min_d),
        "arrived": fmt(s["arrived"]),
        "final_time": fmt(s["final_time"]),
        "alarm_ticks": fmt(s["alarm_ticks"]),
        "max_penetration": fmt(max(0.0, -min_d) if np.isfinite(min_d) else np.nan),
        "skid_ticks": fmt(s["skid_ticks"]) if s["allocation_ticks"] else "",
        "sim_wall_time_s": fmt(s["sim_wall_time_s"]),
        "first_collision_time": fmt(s["first_collision_time"]),
        "saturated_ticks": fmt(s["saturated_ticks"]),
        "band_violation_ticks": fmt(s["band_violation_ticks"]),
        "cbf_infeasible_ticks": fmt(int(np.count_nonzero(mode == CBF_INFEASIBLE))),
        "ticks": fmt(s["ticks"]),
        **{k: fmt(s[k]) for k in (*SCORE_COLUMNS, *METRIC_COLUMNS, *APPROACH_COLUMNS)},
    }


def read_results(filename: str) -> list[dict]:
    """The rows of a results.csv (text values)."""
    with open(filename, newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def write_results(filename: str, rows: list[dict], controllers: list[str]) -> None:
    """Write `rows` sorted by (index, controller order), atomically."""
    order = {c: i for i, c in enumerate(controllers)}
    rows = sorted(
        rows, key=lambda r: (int(r["index"]), order.get(r["controller"], 1 << 30))
    )
    tmp = filename + ".tmp"
    with open(tmp, "w", newline="", encoding="utf-8") as f:
        writer = csv.DictWriter(f, fieldnames=RESULT_COLUMNS, extrasaction="ignore")
        writer.writeheader()
        for r in rows:
            writer.writerow({c: r.get(c, "") for c in RESULT_COLUMNS})
    os.replace(tmp, filename)


class Progress:
    """A tqdm bar with ETA on a terminal, else a plain line per ~5 %."""

    def __init__(self, total: int, initial: int = 0, stream=None):
        self.stream = stream or sys.stderr
        self.total, self.done, self.initial = total, initial, initial
        self.start = time.perf_counter()
        self.bar = None
        self._last_line = -1
        if self.stream.isatty():
            from tqdm import tqdm

            self.bar = tqdm(
                total=total, initial=initial, unit="scenario", file=self.stream
            )

    def update(self, note: str = "") -> None:
        self.done += 1
        if self.bar is not None:
            self.bar.set_postfix_str(note, refresh=False)
            self.bar.update(1)
            return
        step = max(1, self.total // 20)
        if self.done == self.total or self.done // step != self._last_line:
            self._last_line = self.done // step
            elapsed = time.perf_counter() - self.start
            rate = (self.done - self.initial) / elapsed if elapsed > 0 else 0
            eta = (self.total - self.done) / rate if rate > 0 else float("nan")
            print(
                f"campaign: {self.done}/{self.total} scenarios, {elapsed:.0f} s "
                f"elapsed, ETA {eta:.0f} s {note}".rstrip(),
                file=self.stream,
                flush=True,
            )

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _local_pool(spec, tasks, workers, runs_dir, in_process=False):
    """Yield task results from `workers` worker processes
    (`pool.restarting_pool`; also for one: a child process replaced every
    `TASKS_PER_WORKER` tasks bounds pydrake's leak), or in this process
    with `in_process` (to debug: a task's traceback, pdb, monkeypatches)."""
    if in_process:
        for index, controllers in tasks:
            yield run_scenario(spec, index, controllers, runs_dir)
        return
    by_index = dict(tasks)
    yield from restarting_pool(
        run_scenario,
        {index: (spec, index, cs, runs_dir) for index, cs in by_index.items()},
        max(1, workers),
        lambda index, e: _crash(spec, index, by_index[index], e),
    )


def _crash(spec, index, controllers, e) -> dict:
    from pfs_drake.campaign.families import entry_family, fault_name, scenario_entry

    fi, _, sid = scenario_entry(spec, index)
    base = {
        "index": fmt(index),
        "scenario_id": sid,
        "family": entry_family(spec, fi),
        "fault": fault_name(spec, index),
    }
    rows = [
        {**_blank(), **base, "controller": c, "error": "worker: " + _error_text(e)}
        for c in controllers
    ]
    return {"index": index, "rows": rows, "timing": {}, "traces": {}}


def run_campaign(
    spec: CampaignSpec,
    out: str,
    *,
    workers: int = 1,
    dask_address: str | None = None,
    dask_local: int | None = None,
    keep_runs: bool = False,
    resume: bool = False,
    progress: bool = True,
    stream=None,
    in_process: bool = False,
) -> dict:
    """Run `spec` into the folder `out`; returns {"rows", "timings", "traces"}
    ("traces": per controller, the log and reference traces of its worst run
    among the runs of this call, for `report.write_figures`).

    The scenarios run in worker processes replaced every `TASKS_PER_WORKER`
    tasks (`workers` of them; under Dask, its workers restarted as often),
    or in this process with `in_process` (and `workers` 1: to debug).
    The caller has validated the spec and `out` (see `prepare_out`).
    KeyboardInterrupt: the finished scenarios' rows are in results.csv, then
    the interrupt propagates.
    """
    from pfs_drake.campaign.families import scenario_count

    results = os.path.join(out, "results.csv")
    rows = resumable_rows(spec, out) if resume else []
    done = {(int(r["index"]), r["controller"]) for r in rows}
    # Connect before writing anything: an unreachable scheduler leaves the
    # folder as it was (an earlier campaign's results included).
    dask = None
    if dask_address is not None or dask_local is not None:
        dask = _dask_client(dask_address, dask_local)
    os.makedirs(out, exist_ok=True)
    if not resume:
        _remove_outputs(out)
    _write_text(
        os.path.join(out, "campaign.json"),
        json.dumps(
            {
                "name": spec.name,
                "spec_digest": spec_digest(spec),
                "controllers": spec.controllers,
                "scenarios": scenario_count(spec),
            },
            indent=2,
        ),
    )
    tasks = []
    n = scenario_count(spec)
    for index in range(n):
        missing = [c for c in spec.controllers if (index, c) not in done]
        if missing:
            tasks.append((index, missing))
    runs_dir = os.path.join(out, "runs") if keep_runs else None
    write_results(results, rows, spec.controllers)
    bar = Progress(n, n - len(tasks), stream=stream) if progress else None
    if dask is not None:
        by_index = dict(tasks)
        source = dask_results(
            dask[0],
            run_scenario,
            {index: (spec, index, cs, runs_dir) for index, cs in by_index.items()},
            lambda index, e: _crash(spec, index, by_index[index], e),
        )
    else:
        source = _local_pool(spec, tasks, workers, runs_dir, in_process)
    timings = []
    worst = {}
    # results.csv is rewritten whole (sorted, atomically); with many rows a rewrite
    # costs tens of ms of a core the workers need, so it waits at least 20 times its
    # last duration (and 1 s). The `finally` writes the last rows, Ctrl-C included.
    last_write, write_cost, written = time.perf_counter(), 0.0, len(rows)
    try:
        for res in source:
            rows.extend(res["rows"])
            timings.append(res["timing"])
            _keep_worst(worst, res)
            now = time.perf_counter()
            if now - last_write >= max(1.0, 20.0 * write_cost):
                write_results(results, rows, spec.controllers)
                last_write = time.perf_counter()
                write_cost, written = last_write - now, len(rows)
            if bar:
                errors = sum(1 for r in res["rows"] if r["error"])
                bar.update(
                    f"{res['rows'][0]['scenario_id']}"
                    + (f" ({errors} errors)" if errors else "")
                )
    finally:
        if hasattr(source, "close"):
            source.close()
        if dask is not None:  # the one owner of the client and the cluster
            dask[0].close()
            if dask[1] is not None:
                dask[1].close()
        if len(rows) != written:
            write_results(results, rows, spec.controllers)
        if bar:
            bar.close()
    return {
        "rows": rows,
        "timings": timings,
        "traces": {c: w for c, (_, w) in worst.items()},
    }


# What a campaign writes into its folder (besides runs/ with --keep-runs).
OUTPUT_FILES = ("results.csv", "summary.json", "summary.md", "campaign.json")


def _remove_outputs(out: str) -> None:
    """Remove an earlier campaign's files from `out`: its results and summary,
    and its figures (an earlier campaign's s-t figures of controllers this one
    does not run would otherwise stay beside the new ones)."""
    for name in OUTPUT_FILES:
        if os.path.isfile(os.path.join(out, name)):
            os.remove(os.path.join(out, name))
    figures = os.path.join(out, "figures")
    if os.path.isdir(figures):
        for name in os.listdir(figures):
            if name.endswith((".png", ".svg")):
                os.remove(os.path.join(figures, name))


def check_resume_digest(data_file: str, meta_file: str, spec: CampaignSpec) -> None:
    """CampaignSetupError unless `meta_file` (written before the first run
    into `data_file`'s folder) records `spec`'s digest: a --resume keeps only
    rows of the same spec, and rows without that record are of unknown
    origin. Shared by the campaign (campaign.json) and the soak (soak.json)."""
    name = os.path.basename(meta_file)
    if not os.path.isfile(meta_file):
        raise CampaignSetupError(
            f"--resume: {data_file} has no {name} beside it, so it cannot be "
            "matched to this spec; use a new --out (or drop --resume)"
        )
    try:
        with open(meta_file, encoding="utf-8") as f:
            old = json.load(f).get("spec_digest")
    except (OSError, ValueError, AttributeError) as e:
        raise CampaignSetupError(f"--resume: {meta_file} is unreadable ({e})") from None
    if old != spec_digest(spec):
        raise CampaignSetupError(
            f"--resume: {os.path.dirname(meta_file) or '.'} holds another spec's "
            f"run (spec digest {old}, this spec {spec_digest(spec)}); use a new --out"
        )


def resumable_rows(spec: CampaignSpec, out: str) -> list[dict]:
    """The rows of `out`/results.csv that --resume keeps (none if there is no
    results.csv). CampaignSetupError, naming the problem, if the folder is not
    this spec's campaign (its campaign.json missing or of another spec) or a
    row is not one of this spec's runs; nothing is written."""
    from pfs_drake.campaign.families import scenario_count

    results = os.path.join(out, "results.csv")
    if not os.path.isfile(results):
        return []
    check_resume_digest(results, os.path.join(out, "campaign.json"), spec)
    try:
        rows = read_results(results)
    except (OSError, UnicodeDecodeError, csv.Error) as e:
        raise CampaignSetupError(f"--resume: {results} is unreadable ({e})") from None
    n = scenario_count(spec)
    for k, r in enumerate(rows, start=2):  # line 1 is the header
        where = f"--resume: {results} line {k}"
        missing = [c for c in ("index", "controller", "scenario_id") if c not in r]
        if missing:
            raise CampaignSetupError(f"{where}: no {missing[0]} column")
        try:
            index = int(r["index"])
        except (TypeError, ValueError):
            raise CampaignSetupError(
                f"{where}: index {r['index']!r} is not an integer"
            ) from None
        if not 0 <= index < n:
            raise CampaignSetupError(
                f"{where}: index {index} is not a scenario of this spec (0..{n - 1})"
            )
        if r["controller"] not in spec.controllers:
            raise CampaignSetupError(
                f"{where}: controller {r['controller']!r} is not in this spec's "
                f"controllers {spec.controllers}"
            )
    return rows


def _keep_worst(worst: dict, res: dict) -> None:
    """Keep in `worst` (controller -> (key, trace)) the traces of each
    controller's worst run so far, chosen as `report.worst_runs` chooses from
    the rows: an avoidable run without error with the smallest finite
    min_clearance, ties to the lowest index."""
    for row in res["rows"]:
        trace = res.get("traces", {}).get(row["controller"])
        if trace is None or row["error"] or row["unavoidable"] != "False":
            continue
        if not row["min_clearance"]:  # not finite (no obstacle)
            continue
        key = (float(row["min_clearance"]), int(row["index"]))
        c = row["controller"]
        if c not in worst or key < worst[c][0]:
            worst[c] = (
                key,
                {
                    "index": key[1],
                    "run": trace,
                    "reference": res.get("reference_trace"),
                },
            )
