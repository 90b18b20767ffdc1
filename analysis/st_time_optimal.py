"""`st_planner` on the time-optimal nominals of a campaign, options against a
kept campaign run (issue 23, docs/results/st_planner_sticky.md, "T/T* and the
sign changes on the time-optimal nominals").

    python analysis/st_time_optimal.py SPEC BASE [--per-family N]
        [--families F ...] [--set KEY=VALUE ...] [--controller-set KEY=VALUE ...]
        [--csv FILE]

The time-optimal nominals are the scenarios whose family's `nominal_stretch`
cycle gives them 1.0 (`crossings.yaml`: the even-numbered ones), the half of
the shipped campaign that issue 23's T/T* target is about. The first N of
them per family are generated again (`families.generate`: the seeds of the
spec) and simulated with `st_planner` in this process, with `--set` overriding
options of the base scenario's `st_planner:` section and `--controller-set`
of its `controller:` section. BASE is a `pfs-drake campaign SPEC` folder run
with the same code (its results.csv: the optimal reference's T* and each
scenario's run without the overrides, the same seeds).

Prints per run the final time T [s], T/T*, the run's u sign changes (the
metric, `pfs_drake.sim.metrics`) and its brake ticks next to BASE's, and over
the runs: the median T/T* of those that arrived without a collision both
times (and BASE's over the same runs), the median and range of T / T_BASE,
the median and the sum of u sign changes (and BASE's), the brake fallback's
share of ticks, and every collision with BASE's `unavoidable` flag.
`--csv` writes the per-run rows.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import statistics
import sys
from pathlib import Path

import yaml

from pfs_drake.campaign.families import (
    entry_family,
    generate,
    scenario_count,
    scenario_entry,
)
from pfs_drake.campaign.spec import load_campaign

FIELDS = (
    "scenario_id",
    "family",
    "arrived",
    "collided",
    "final_time",
    "u_sign_changes",
    "brake_ticks",
    "ticks",
    "min_distance",
)


def overrides(items: list[str], option: str) -> dict:
    """{key: value} of KEY=VALUE items (values read as YAML); a ValueError
    names the option and the item without a '='."""
    out = {}
    for item in items:
        key, eq, value = item.partition("=")
        if not eq or not key:
            raise ValueError(f"{option} {item!r}: expected KEY=VALUE")
        out[key] = yaml.safe_load(value)
    return out


def time_optimal_entries(spec, per_family: int, families=None):
    """[(index, family index, k, scenario id)] of the first `per_family`
    scenarios of each family (of `families`, if given) whose nominal is the
    time-optimal plan (their `nominal_stretch` entry is 1.0), campaign order."""
    seen, out = {}, []
    for index in range(scenario_count(spec)):
        fi, k, sid = scenario_entry(spec, index)
        if fi >= len(spec.families):
            continue  # a recorded scene: no generated nominal
        family = entry_family(spec, fi)
        if families and family not in families:
            continue
        stretches = spec.families[fi].nominal_stretch
        if stretches[k % len(stretches)] != 1.0 or seen.get(family, 0) >= per_family:
            continue
        seen[family] = seen.get(family, 0) + 1
        out.append((index, fi, k, sid))
    return out


def summarize(rows: list[dict], base: dict) -> dict:
    """The summary of the module docstring for run rows (`FIELDS`, strings
    as in a CSV) against BASE's results rows by scenario id."""

    def clean(r):
        return r["arrived"] == "True" and r["collided"] == "False"

    ratio, ratio_base, change = [], [], []
    for r in rows:
        b = base[r["scenario_id"]]
        if clean(r) and clean(b) and b["T_star"] not in ("", "nan"):
            t_star = float(b["T_star"])
            ratio.append(float(r["final_time"]) / t_star)
            ratio_base.append(float(b["final_time"]) / t_star)
            change.append(float(r["final_time"]) / float(b["final_time"]))
    usc = [int(r["u_sign_changes"]) for r in rows]
    usc_base = [int(base[r["scenario_id"]]["u_sign_changes"]) for r in rows]
    median = statistics.median
    return {
        "runs": len(rows),
        "clean": len(ratio),
        "ratio": median(ratio) if ratio else None,
        "ratio_base": median(ratio_base) if ratio else None,
        "change": (median(change), min(change), max(change)) if change else None,
        "usc": (median(usc), sum(usc)) if usc else None,
        "usc_base": (median(usc_base), sum(usc_base)) if usc else None,
        "brake": sum(int(r["brake_ticks"]) for r in rows)
        / max(sum(int(r["ticks"]) for r in rows), 1),
        "collisions": [
            (r["scenario_id"], base[r["scenario_id"]]["unavoidable"])
            for r in rows
            if r["collided"] == "True"
        ],
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("spec")
    ap.add_argument("base", help="a campaign folder of SPEC (its results.csv)")
    ap.add_argument("--per-family", type=int, default=1000)
    ap.add_argument("--families", nargs="*", default=None)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument(
        "--controller-set", action="append", default=[], metavar="KEY=VALUE"
    )
    ap.add_argument("--csv", default=None, help="write the per-run rows here")
    args = ap.parse_args(argv)
    try:
        planner = overrides(args.set, "--set")
        controller = overrides(args.controller_set, "--controller-set")
    except ValueError as e:
        ap.error(str(e))
    if args.per_family < 1:
        ap.error(f"argument --per-family: must be >= 1, got {args.per_family}")
    results = Path(args.base) / "results.csv"
    if not results.is_file():
        ap.error(f"base: no results.csv in {args.base}")
    spec = load_campaign(args.spec)
    with open(results, newline="", encoding="utf-8") as f:
        base = {
            r["scenario_id"]: r
            for r in csv.DictReader(f)
            if r["controller"] == "st_planner" and not r["error"]
        }
    from pfs_drake.sim.simulate import simulate

    rows = []
    for index, fi, k, sid in time_optimal_entries(spec, args.per_family, args.families):
        if sid not in base:
            print(f"{sid}: not in {results}, skipped", file=sys.stderr)
            continue
        g = generate(spec, fi, k, index, sid)
        scenario = g.scenario
        if planner:
            scenario = dataclasses.replace(
                scenario, st_planner=dataclasses.replace(scenario.st_planner, **planner)
            )
        if controller:
            scenario = dataclasses.replace(
                scenario,
                controller=dataclasses.replace(scenario.controller, **controller),
            )
        s = simulate(scenario, controller="st_planner", offline=g.offline).summary
        row = {name: str(s.get(name, "")) for name in FIELDS}
        row["scenario_id"], row["family"] = sid, entry_family(spec, fi)
        rows.append(row)
        b = base[sid]
        t_star = float(b["T_star"]) if b["T_star"] not in ("", "nan") else float("nan")
        print(
            f"{sid:18s} T {s['final_time']:6.2f} (base {float(b['final_time']):6.2f}) "
            f"T/T* {s['final_time'] / t_star:.4f} usc {s['u_sign_changes']} "
            f"(base {b['u_sign_changes']}) brake {s['brake_ticks']} "
            f"(base {b['brake_ticks']}) arrived {s['arrived']} "
            f"collided {s['collided']}",
            flush=True,
        )
    if args.csv:
        with open(args.csv, "w", newline="", encoding="utf-8") as f:
            w = csv.DictWriter(f, fieldnames=FIELDS)
            w.writeheader()
            w.writerows(rows)
    if not rows:
        print("no runs")
        return 0
    out = summarize(rows, base)
    print(
        f"== {out['runs']} runs, --set {planner or 'none'}, --controller-set "
        f"{controller or 'none'}"
    )
    if out["ratio"] is not None:
        lo_hi = f"{out['change'][1]:.3f}-{out['change'][2]:.3f}"
        print(
            f"median T/T* {out['ratio']:.4f} (base {out['ratio_base']:.4f}; "
            f"{out['clean']} arrived clean both times); T / T_base median "
            f"{out['change'][0]:.4f} ({lo_hi})"
        )
    print(
        f"u sign changes median {out['usc'][0]:g}, sum {out['usc'][1]} (base "
        f"{out['usc_base'][0]:g}, {out['usc_base'][1]}); brake fallback "
        f"{100 * out['brake']:.2f} % of ticks; collisions {out['collisions'] or 'none'}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
