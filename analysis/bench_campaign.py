"""Benchmark: campaign throughput and where its time goes (issues 10, 11 item 5).

    python analysis/bench_campaign.py [--scenarios 14] [--workers 2] [--rounds 1]
        [--shipped-per-family 1] [--before REV | --no-before] [--out out/bench]

Two measurements, each of this tree ("now") and of commit `--before` ("before",
by default `BASELINE`, main before the campaign pipeline work of this
benchmark) in the same run, alternating round by round (`_baseline`):

1. **Throughput** (issue 11, target 5: >= 400 scenario-controller runs per
   minute on 2 cores with `allocation_formulation: none`):
   diagrams/campaigns/crossings.yaml with the allocation off and its family
   counts scaled to about `--scenarios` (same families, same seed, every
   controller of the spec), run by `runner.run_campaign` on `--workers`
   local processes, then its summary and figures (`report`), in a fresh
   interpreter. Runs per minute of the whole (imports, worker start-up,
   campaign, report), and per controller.
2. **The shipped campaign's projection** (issue 10: <= 5 min for the 200
   scenarios with all controllers and the reference): `--shipped-per-family`
   scenarios of each family with the spec exactly as shipped (the SOCP
   allocation every 10th tick), timed by part; the projection is the fixed
   costs (imports, worker start-up, report) plus each family's mean scenario
   cost x its full count / workers.

The breakdown comes from the tasks' own timers (`run_scenario`'s timing and
the rows' wall-time columns): off-line plan (generation and `plan_offline`,
once per scenario), reference search (once per scenario), simulation (the
Simulator's `AdvanceTo`, `sim_wall_time_s`), per-run overhead (diagram
build, log collection, row: the run's task time minus its simulation), and
the campaign's overhead (workers x wall minus the tasks' time: imports and
start-up of the workers, pickling, results writing, idle workers at the
tail). Medians per run or per scenario; runs per minute from the means (a
throughput is a sum). The machine may be shared: the load average is
printed; compare "now" with "before" of the same run.
"""

from __future__ import annotations

import argparse
import inspect
import json
import os
import statistics
import sys
import tempfile
import time

import yaml

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

import _baseline  # noqa: E402

SPEC = os.path.join(_baseline.ROOT, "diagrams", "campaigns", "crossings.yaml")
# main before this benchmark's campaign-pipeline work (the reference search's
# merge, the figures' shared computations): the campaign did not exist at
# _baseline.BASELINE.
BASELINE = "bbe8ea1"
TARGET_RUNS_PER_MINUTE = 400.0
TARGET_SHIPPED_S = 300.0


def scaled_spec(scenarios: int | None, per_family: int | None, allocation: bool):
    """crossings.yaml as a dict: with `allocation` False the allocation off;
    family counts scaled to about `scenarios` in total, or `per_family` each."""
    with open(SPEC, encoding="utf-8") as f:
        spec = yaml.safe_load(f)
    if not allocation:
        spec["base"]["controller"]["allocation_formulation"] = "none"
        spec["base"]["controller"].pop("allocation_period", None)
    total = sum(family["count"] for family in spec["families"])
    for family in spec["families"]:
        family["full_count"] = family["count"]
        if per_family is not None:
            family["count"] = min(family["count"], per_family)
        else:
            family["count"] = max(1, round(family["count"] * scenarios / total))
    spec["name"] = f"{spec['name']}_bench"
    return spec


def measure(
    spec_file: str, workers: int, report: bool, tasks_per_worker: int | None = None
) -> dict:
    """Run the campaign of `spec_file` with this interpreter's pfs_drake (the
    tree first on sys.path); its timers as JSON-able lists. `tasks_per_worker`:
    the tasks a worker process runs before a fresh one replaces it (the
    tree's `runner.TASKS_PER_WORKER` replaced; None keeps it): a few
    scenarios then cross as many worker generations as the 200 of the shipped
    campaign do."""
    start = time.perf_counter()
    from pfs_drake.campaign import report as campaign_report
    from pfs_drake.campaign import runner
    from pfs_drake.campaign.families import scenario_list
    from pfs_drake.campaign.spec import load_campaign

    if tasks_per_worker is not None:
        runner.TASKS_PER_WORKER = tasks_per_worker

    spec = load_campaign(spec_file)
    imports = time.perf_counter() - start
    with tempfile.TemporaryDirectory() as out:
        start = time.perf_counter()
        result = runner.run_campaign(spec, out, workers=workers, progress=False)
        wall = time.perf_counter() - start
        start = time.perf_counter()
        if report:
            campaign_report.write_summary(out, result["rows"], spec)
            kwargs = {}
            if "traces" in inspect.signature(campaign_report.write_figures).parameters:
                kwargs["traces"] = result.get("traces")  # as the command does
            campaign_report.write_figures(out, result["rows"], spec, **kwargs)
        report_s = time.perf_counter() - start
    families = {
        i: spec.families[fi].family for i, (fi, _, _) in enumerate(scenario_list(spec))
    }
    sim = {}
    for r in result["rows"]:
        if r["sim_wall_time_s"]:
            sim.setdefault(r["controller"], {})[r["index"]] = float(
                r["sim_wall_time_s"]
            )
    scenarios = []
    for t, first in zip(result["timings"], _first_rows(result["rows"])):
        if not t or not all(k in t for k in ("plan", "reference", "sim")):
            continue  # a crashed worker: no timers
        index = int(first["index"])
        scenarios.append(
            {
                "family": families[index],
                "plan": t["plan"],
                "reference": t["reference"],
                "task": {c: x for c, x in t["sim"].items()},
                "sim": {c: sim.get(c, {}).get(first["index"]) for c in t["sim"]},
            }
        )
    errors = [r["error"] for r in result["rows"] if r["error"]]
    return {
        "controllers": spec.controllers,
        "workers": workers,
        "imports_s": imports,
        "campaign_s": wall,
        "report_s": report_s,
        "scenarios": scenarios,
        "errors": errors[:5],
        "error_count": len(errors),
    }


def _first_rows(rows):
    # run_campaign's timings are in completion order, one per scenario, like
    # its rows (one block of rows per finished scenario).
    seen = []
    for r in rows:
        if not seen or seen[-1]["index"] != r["index"]:
            seen.append(r)
    return seen


def breakdown(m: dict) -> dict:
    """Medians and throughputs of one measurement (see the module docstring)."""
    controllers, workers = m["controllers"], m["workers"]
    scen = m["scenarios"]
    runs = sum(len(s["task"]) for s in scen)
    task_total = sum(s["plan"] + s["reference"] + sum(s["task"].values()) for s in scen)
    campaign_overhead = max(0.0, workers * m["campaign_s"] - task_total)
    per_controller = {}
    for c in controllers:
        task = [s["task"][c] for s in scen if c in s["task"]]
        sim = [s["sim"][c] for s in scen if s["sim"].get(c) is not None]
        over = [
            s["task"][c] - s["sim"][c]
            for s in scen
            if c in s["task"] and s["sim"].get(c) is not None
        ]
        per_controller[c] = {
            "simulation_median_s": statistics.median(sim) if sim else None,
            "overhead_median_s": statistics.median(over) if over else None,
            # This controller's runs alone, its task time only (the plan and
            # the reference are shared by the controllers of a scenario).
            "runs_per_minute": 60.0 * workers / statistics.mean(task) if task else None,
        }
    whole = m["imports_s"] + m["campaign_s"] + m["report_s"]
    sims = [x for s in scen for x in s["sim"].values() if x is not None]
    return {
        "scenarios": len(scen),
        "runs": runs,
        "runs_per_minute": runs / whole * 60.0,
        "runs_per_minute_campaign_only": runs / m["campaign_s"] * 60.0,
        "whole_s": whole,
        "plan_median_s": statistics.median(s["plan"] for s in scen),
        "reference_median_s": statistics.median(s["reference"] for s in scen),
        "simulation_median_s": statistics.median(sims) if sims else None,
        "shares": {
            "plan": sum(s["plan"] for s in scen) / (workers * m["campaign_s"]),
            "reference": sum(s["reference"] for s in scen)
            / (workers * m["campaign_s"]),
            "simulation": sum(sims) / (workers * m["campaign_s"]),
            "per_run_overhead": sum(
                s["task"][c] - s["sim"][c]
                for s in scen
                for c in s["task"]
                if s["sim"].get(c) is not None
            )
            / (workers * m["campaign_s"]),
            "campaign_overhead": campaign_overhead / (workers * m["campaign_s"]),
        },
        "imports_s": m["imports_s"],
        "report_s": m["report_s"],
        "per_controller": per_controller,
        "errors": m["error_count"],
    }


def projection(m: dict, spec: dict) -> float:
    """The shipped campaign's wall time [s] from a sample of its scenarios:
    fixed costs plus each family's mean scenario cost x its full count over
    the workers (the campaign's own overhead scaled per scenario)."""
    workers, scen = m["workers"], m["scenarios"]
    task_total = sum(s["plan"] + s["reference"] + sum(s["task"].values()) for s in scen)
    idle = max(0.0, workers * m["campaign_s"] - task_total) / len(scen)
    work = 0.0
    for family in spec["families"]:
        costs = [
            s["plan"] + s["reference"] + sum(s["task"].values())
            for s in scen
            if s["family"] == family["family"]
        ]
        if costs:
            work += family["full_count"] * statistics.mean(costs)
    n_full = sum(f["full_count"] for f in spec["families"])
    return m["imports_s"] + m["report_s"] + (work + idle * n_full) / workers


PER_CONTROLLER_HEADER = (
    "controller",
    "runs/min now",
    "before",
    "simulation now",
    "before",
    "overhead now",
    "before",
)


def _text_table(header, rows) -> str:
    widths = [max(len(str(r[i])) for r in [header, *rows]) for i in range(len(header))]
    lines = ["  ".join(str(c).ljust(w) for c, w in zip(header, widths))]
    lines.append("  ".join("-" * w for w in widths))
    lines += ["  ".join(str(c).ljust(w) for c, w in zip(r, widths)) for r in rows]
    return "\n".join(lines)


def _write_spec(folder: str, name: str, spec: dict) -> str:
    path = os.path.join(folder, name)
    clean = {
        **spec,
        "families": [
            {k: v for k, v in f.items() if k != "full_count"} for f in spec["families"]
        ],
    }
    with open(path, "w", encoding="utf-8") as f:
        yaml.safe_dump(clean, f, sort_keys=False)
    return path


# The page `--markdown` writes, and `--quick`'s settings (make bench-quick).
TITLE = "Benchmark: campaign throughput"
QUICK = {"scenarios": 4, "shipped_per_family": 0, "no_before": True}


def main(argv=None) -> int:
    parser = _baseline.OneLineParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", type=_baseline.positive_int, default=14)
    parser.add_argument("--workers", type=_baseline.positive_int, default=2)
    parser.add_argument(
        "--shipped-per-family",
        type=_baseline.non_negative_int,
        default=1,
        help="scenarios per family for the shipped campaign's projection (0 skips)",
    )
    parser.add_argument(
        "--tasks-per-worker",
        type=_baseline.positive_int,
        default=None,
        help="scenarios a worker runs before it is replaced, in both trees "
        "(default: each tree's TASKS_PER_WORKER; e.g. 2 with 14 scenarios: "
        "about as many worker generations as the shipped campaign's 200)",
    )
    parser.add_argument("--spec-file", help=argparse.SUPPRESS)
    parser.add_argument("--no-report", action="store_true", help=argparse.SUPPRESS)
    _baseline.add_arguments(parser)
    parser.set_defaults(rounds=1, before=BASELINE)
    args = _baseline.parse(parser, argv, QUICK)
    if args.measure:
        print(
            json.dumps(
                measure(
                    args.spec_file,
                    args.workers,
                    not args.no_report,
                    args.tasks_per_worker,
                )
            )
        )
        return 0
    with _baseline.report(args, "bench_campaign", TITLE):
        return _report(args)


def _report(args) -> int:
    """Measure (now, and before unless --no-before) and print the report."""
    trees = _baseline.trees(args)
    load_start = _baseline.load_average()
    script = os.path.abspath(__file__)
    throughput_spec = scaled_spec(args.scenarios, None, allocation=False)
    shipped_spec = scaled_spec(None, args.shipped_per_family, allocation=True)
    results = {name: {"throughput": [], "shipped": []} for name in trees}
    with tempfile.TemporaryDirectory() as folder:
        specs = {
            "throughput": _write_spec(folder, "throughput.yaml", throughput_spec),
            "shipped": _write_spec(folder, "shipped.yaml", shipped_spec),
        }
        for r in range(args.rounds):
            for kind in ("throughput", "shipped"):
                if kind == "shipped" and (r > 0 or args.shipped_per_family == 0):
                    continue  # one sample of the shipped spec per tree (0: none)
                for name, tree in trees.items():
                    extra = ["--workers", str(args.workers), "--spec-file", specs[kind]]
                    if args.tasks_per_worker is not None:
                        extra += ["--tasks-per-worker", str(args.tasks_per_worker)]
                    try:
                        results[name][kind].append(
                            _baseline.measure(tree, script, extra)
                        )
                    except Exception as e:  # e.g. a spec the older tree cannot read
                        print(f"{name} {kind}: failed ({e})", file=sys.stderr)
    load = f"{load_start} at start, {_baseline.load_average()} at end"
    summary = {"load": load, "before_commit": None if args.no_before else args.before}
    for name in trees:
        rounds = [breakdown(m) for m in results[name]["throughput"]]
        shipped = [projection(m, shipped_spec) for m in results[name]["shipped"]]
        summary[name] = {
            "throughput_rounds": rounds,
            "runs_per_minute": statistics.median(x["runs_per_minute"] for x in rounds)
            if rounds
            else None,
            "shipped_projection_s": shipped[0] if shipped else None,
            "shipped_breakdown": breakdown(results[name]["shipped"][0])
            if results[name]["shipped"]
            else None,
        }
    now, before = summary["now"], summary.get("before")
    n_ctrl = len(throughput_spec["controllers"])
    n_scen = sum(f["count"] for f in throughput_spec["families"])
    print(
        f"campaign benchmark: {n_scen} scenarios x {n_ctrl} controllers "
        f"(allocation none), {args.workers} workers, {args.rounds} round(s)"
        + (
            f", {args.tasks_per_worker} tasks per worker process"
            if args.tasks_per_worker is not None
            else ""
        )
        + "; "
        f"{_baseline.sides(args)}; {load}"
    )

    def fmt(d, key, unit, digits=0, scale=1.0):
        if not d or d.get(key) is None:
            return "-"
        return f"{d[key] * scale:.{digits}f}{unit}"

    def first(d):
        return d["throughput_rounds"][0] if d and d["throughput_rounds"] else None

    rows = [
        (
            "runs/min, allocation none (whole: imports, campaign, report)",
            fmt(now, "runs_per_minute", ""),
            fmt(before, "runs_per_minute", ""),
            f">= {TARGET_RUNS_PER_MINUTE:.0f}",
        ),
        (
            "shipped campaign (200 scenarios, as shipped), projected",
            fmt(now, "shipped_projection_s", " min", 1, 1 / 60),
            fmt(before, "shipped_projection_s", " min", 1, 1 / 60),
            f"<= {TARGET_SHIPPED_S / 60:.0f} min",
        ),
    ]
    bn, bb = first(now), first(before)
    for key, label in (
        ("plan_median_s", "off-line plan per scenario (median)"),
        ("reference_median_s", "reference search per scenario (median)"),
        ("simulation_median_s", "simulation per run (median)"),
        ("report_s", "summary + figures"),
        ("imports_s", "imports (main process)"),
    ):
        rows.append((label, fmt(bn, key, " s", 3), fmt(bb, key, " s", 3), "-"))
    for part in (
        "plan",
        "reference",
        "simulation",
        "per_run_overhead",
        "campaign_overhead",
    ):
        rows.append(
            (
                f"share of worker time: {part.replace('_', ' ')}",
                fmt(bn and bn["shares"], part, " %", 1, 100),
                fmt(bb and bb["shares"], part, " %", 1, 100),
                "-",
            )
        )
    per_controller = []
    for c in throughput_spec["controllers"]:
        pn = bn["per_controller"].get(c) if bn else None
        pb = bb["per_controller"].get(c) if bb else None
        per_controller.append(
            (
                c,
                fmt(pn, "runs_per_minute", ""),
                fmt(pb, "runs_per_minute", ""),
                fmt(pn, "simulation_median_s", " s", 3),
                fmt(pb, "simulation_median_s", " s", 3),
                fmt(pn, "overhead_median_s", " s", 3),
                fmt(pb, "overhead_median_s", " s", 3),
            )
        )
    print(_baseline.table(rows))
    print(
        "\nper controller: runs/min of its runs alone on the workers (task time: "
        "build, simulation, log, row; the plan and the reference are shared), "
        "median simulation (AdvanceTo) and median per-run overhead"
    )
    print(_text_table(PER_CONTROLLER_HEADER, per_controller))
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "bench_campaign.json"), "w") as f:
        json.dump(summary, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
