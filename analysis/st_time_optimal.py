"""`st_planner` on the time-optimal nominals of a campaign, with options,
against another run of the same scenarios (issue 23,
docs/results/st_planner_sticky.md, "T/T* and the sign changes on the
time-optimal nominals").

    python analysis/st_time_optimal.py SPEC [--per-family N] [--families F ...]
        [--set KEY=VALUE ...] [--controller-set KEY=VALUE ...]
        [--csv FILE] [--against CSV]

The time-optimal nominals are the scenarios whose family's `nominal_stretch`
cycle gives them 1.0 (`crossings.yaml`: the even-numbered ones), the half of
the shipped campaign that issue 23's T/T* target is about. The first N of
them per family are generated again (`families.generate`: the seeds of the
spec), their optimal reference searched (`campaign.reference.
scenario_reference`: the campaign's T* and `unavoidable`) and `st_planner`
simulated in this process, with `--set` overriding options of the base
scenario's `st_planner:` section and `--controller-set` of its `controller:`
section. `--csv` writes one row per run (`FIELDS`); `--against` reads such a
file, or a campaign's results.csv (its `st_planner` rows), of a run of the
same scenarios without the overrides (repeated: the files merged).

Prints per run the final time T [s], T/T*, the u sign changes (the metric,
`pfs_drake.sim.metrics`) and the brake ticks, and over the runs: the median
T/T* of those that arrived without a collision, the median and the sum of
the u sign changes, the brake fallback's share of ticks, the ticks outside
the band (`band_violation_ticks`) and every collision with its `unavoidable`
flag; with `--against`, the same of the other run over
the same scenarios and the median and range of T / T_against.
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
    "band_violation_ticks",
    "T_star",
    "unavoidable",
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


def summarize(rows: list[dict], against: dict | None = None) -> dict:
    """The summary of the module docstring for run rows (`FIELDS`, strings as
    in a CSV; T* their own) and, if given, the other run's rows by scenario
    id (over the scenarios of `rows` it has; T/T* with the rows' T*)."""

    def clean(r):
        return r["arrived"] == "True" and r["collided"] == "False"

    def has_star(r):
        return r["T_star"] not in ("", "nan")

    median = statistics.median
    rows_a = [r for r in rows if against is None or r["scenario_id"] in against]
    ratio = [
        float(r["final_time"]) / float(r["T_star"])
        for r in rows
        if clean(r) and has_star(r)
    ]
    usc = [int(r["u_sign_changes"]) for r in rows]
    out = {
        "runs": len(rows),
        "clean": len(ratio),
        "ratio": median(ratio) if ratio else None,
        "usc": (median(usc), sum(usc)) if usc else None,
        "brake": sum(int(r["brake_ticks"]) for r in rows)
        / max(sum(int(r["ticks"]) for r in rows), 1),
        "band_violations": sum(int(r.get("band_violation_ticks") or 0) for r in rows),
        "collisions": [
            (r["scenario_id"], r["unavoidable"])
            for r in rows
            if r["collided"] == "True"
        ],
    }
    if against is None:
        return out
    both, ratio_a, change = [], [], []
    for r in rows_a:
        a = against[r["scenario_id"]]
        if clean(r) and clean(a) and has_star(r):
            t_star = float(r["T_star"])
            both.append(float(r["final_time"]) / t_star)
            ratio_a.append(float(a["final_time"]) / t_star)
            change.append(float(r["final_time"]) / float(a["final_time"]))
    usc_r = [int(r["u_sign_changes"]) for r in rows_a]
    usc_a = [int(against[r["scenario_id"]]["u_sign_changes"]) for r in rows_a]
    out.update(
        shared=len(rows_a),
        both=len(both),
        ratio_both=median(both) if both else None,
        ratio_against=median(ratio_a) if both else None,
        change=(median(change), min(change), max(change)) if change else None,
        usc_shared=(median(usc_r), sum(usc_r)) if usc_r else None,
        usc_against=(median(usc_a), sum(usc_a)) if usc_a else None,
        brake_against=sum(int(against[r["scenario_id"]]["brake_ticks"]) for r in rows_a)
        / max(sum(int(against[r["scenario_id"]]["ticks"]) for r in rows_a), 1),
    )
    return out


def read_runs(path: str) -> dict:
    """{scenario id: row} of a CSV of this script or a campaign's results.csv
    (its `st_planner` rows without an error)."""
    with open(path, newline="", encoding="utf-8") as f:
        return {
            r["scenario_id"]: r
            for r in csv.DictReader(f)
            if r.get("controller", "st_planner") == "st_planner" and not r.get("error")
        }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("spec")
    ap.add_argument("--per-family", type=int, default=1000)
    ap.add_argument("--families", nargs="*", default=None)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument(
        "--controller-set", action="append", default=[], metavar="KEY=VALUE"
    )
    ap.add_argument("--csv", default=None, help="write the per-run rows here")
    ap.add_argument(
        "--against",
        action="append",
        default=[],
        help="a CSV of the same scenarios (repeatable: the files' rows merged, "
        "a later file's row of a scenario replacing an earlier one's)",
    )
    args = ap.parse_args(argv)
    try:
        planner = overrides(args.set, "--set")
        controller = overrides(args.controller_set, "--controller-set")
    except ValueError as e:
        ap.error(str(e))
    if args.per_family < 1:
        ap.error(f"argument --per-family: must be >= 1, got {args.per_family}")
    for path in args.against:
        if not Path(path).is_file():
            ap.error(f"argument --against: no such file: {path}")
    spec = load_campaign(args.spec)
    against = None
    for path in args.against:
        against = {**(against or {}), **read_runs(path)}
    from pfs_drake.campaign.reference import scenario_reference
    from pfs_drake.sim.simulate import simulate

    rows, out_file, writer = [], None, None
    if args.csv:
        out_file = open(args.csv, "w", newline="", encoding="utf-8")  # noqa: SIM115
        writer = csv.DictWriter(out_file, fieldnames=FIELDS)
        writer.writeheader()
    for index, fi, k, sid in time_optimal_entries(spec, args.per_family, args.families):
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
        ref = scenario_reference(scenario, g.offline, spec.reference)
        s = simulate(scenario, controller="st_planner", offline=g.offline).summary
        row = {name: str(s.get(name, "")) for name in FIELDS}
        row["scenario_id"], row["family"] = sid, entry_family(spec, fi)
        row["T_star"] = str(ref.T_star) if ref.T_star is not None else ""
        row["unavoidable"] = str(bool(ref.unavoidable))
        rows.append(row)
        if writer is not None:
            writer.writerow(row)
            out_file.flush()
        t_star = float(row["T_star"]) if row["T_star"] else float("nan")
        print(
            f"{sid:18s} T {s['final_time']:6.2f} T* {t_star:6.2f} "
            f"T/T* {s['final_time'] / t_star:.4f} usc {s['u_sign_changes']} "
            f"brake {s['brake_ticks']} arrived {s['arrived']} "
            f"collided {s['collided']}",
            flush=True,
        )
    if out_file is not None:
        out_file.close()
    if not rows:
        print("no runs")
        return 0
    report(summarize(rows, against), planner, controller)
    return 0


def report(out: dict, planner: dict, controller: dict) -> None:
    """Print `summarize`'s result."""
    print(
        f"== {out['runs']} runs, --set {planner or 'none'}, --controller-set "
        f"{controller or 'none'}"
    )
    if out["ratio"] is not None:
        print(f"median T/T* {out['ratio']:.4f} ({out['clean']} arrived clean)")
    print(
        f"u sign changes median {out['usc'][0]:g}, sum {out['usc'][1]}; brake "
        f"fallback {100 * out['brake']:.2f} % of ticks; band violations "
        f"{out['band_violations']} ticks; collisions "
        f"{out['collisions'] or 'none'}"
    )
    if "shared" not in out or not out["shared"]:
        return
    if out["change"] is not None:
        lo, hi = out["change"][1], out["change"][2]
        print(
            f"against ({out['shared']} shared, {out['both']} clean both): median "
            f"T/T* {out['ratio_both']:.4f} vs {out['ratio_against']:.4f}; T / "
            f"T_against median {out['change'][0]:.4f} ({lo:.3f}-{hi:.3f})"
        )
    print(
        f"against: u sign changes median {out['usc_shared'][0]:g} vs "
        f"{out['usc_against'][0]:g}, sum {out['usc_shared'][1]} vs "
        f"{out['usc_against'][1]}; brake {100 * out['brake_against']:.2f} % of "
        "ticks against"
    )


if __name__ == "__main__":
    sys.exit(main())
