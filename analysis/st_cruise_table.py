"""`st_planner`'s sign changes of u and arrival times by nominal, for
campaign folders side by side (issue 23, docs/results/st_planner_sticky.md,
"Riding a nominal's slack at a capped speed").

    python analysis/st_cruise_table.py LABEL=DIR [LABEL=DIR ...]

Each DIR is a `pfs-drake campaign ... --keep-runs` folder. Per folder, for
all runs and separately for the time-optimal (`nominal_stretch` 1) and the
stretched nominals: the median and the sum of `u_sign_changes` (the public
metric: sign changes of the applied u between rows with |u| >= 1 N), the
same counted with a 10 N dead band from the kept log.csv (a second count,
to tell holding flips of a few N from reversals of the actuator; the metric
itself is unchanged), the runs with at most 3 and 5, the median T/T* of the
time-optimal nominals that arrived and the median |T/T_nom - 1| of the
stretched ones that arrived.
"""

from __future__ import annotations

import argparse
import csv
import statistics
from pathlib import Path

import numpy as np

from pfs_drake.sim.metrics import sign_changes

# The second count's dead band [N]: 1/6 of U2 and 1/14 of U1 on the
# campaign's robot (0.17 m/s^2 on 60 kg), above the few-N holding inputs.
WIDE_DEADBAND = 10.0


def _rows(folder: Path) -> list[dict]:
    with open(folder / "results.csv", newline="", encoding="utf-8") as f:
        return [
            r
            for r in csv.DictReader(f)
            if r["controller"] == "st_planner" and not r["error"]
        ]


def _wide(folder: Path, sid: str) -> int:
    log = folder / "runs" / sid / "st_planner" / "log.csv"
    with open(log, newline="", encoding="utf-8") as f:
        u = [float(r["u"]) for r in csv.DictReader(f)]
    return sign_changes(np.asarray(u), WIDE_DEADBAND)


def cells(folder: Path, rows: list[dict]) -> list[str]:
    """The table's cells of one group of rows."""
    n = [int(r["u_sign_changes"]) for r in rows]
    wide = [_wide(folder, r["scenario_id"]) for r in rows]
    arrived = [r for r in rows if r["arrived"] == "True"]
    star = [
        float(r["final_time"]) / float(r["T_star"])
        for r in arrived
        if float(r["nominal_stretch"]) == 1.0 and r["T_star"] not in ("", "nan")
    ]
    nom = [
        abs(float(r["final_time"]) / float(r["T_nominal"]) - 1.0)
        for r in arrived
        if float(r["nominal_stretch"]) > 1.0
    ]
    return [
        f"{statistics.median(n):g} / {sum(n)}",
        f"{statistics.median(wide):g} / {sum(wide)}",
        f"{sum(k <= 3 for k in n)} / {sum(k <= 5 for k in n)} of {len(n)}",
        f"{statistics.median(star):.3f} ({len(star)})" if star else "-",
        f"{100 * statistics.median(nom):.1f} % ({len(nom)})" if nom else "-",
    ]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folders", nargs="+", metavar="LABEL=DIR")
    args = ap.parse_args()
    print(
        "| | nominals | u sign changes: median / sum | with a 10 N dead band | "
        "runs with <= 3 / <= 5 | T/T* (time-optimal, arrived) | "
        "abs(T/T_nom - 1) (stretched, arrived) |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for item in args.folders:
        label, _, path = item.partition("=")
        folder = Path(path)
        rows = _rows(folder)
        groups = (
            ("all", rows),
            ("time-optimal", [r for r in rows if float(r["nominal_stretch"]) == 1]),
            ("stretched", [r for r in rows if float(r["nominal_stretch"]) > 1]),
        )
        for name, group in groups:
            print(f"| {label} | {name} | " + " | ".join(cells(folder, group)) + " |")


if __name__ == "__main__":
    main()
