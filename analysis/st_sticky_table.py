"""The s-t planner's decision-stability table of campaign folders (issue 23,
docs/results/st_planner_sticky.md).

    python analysis/st_sticky_table.py LABEL=DIR [LABEL=DIR ...]

Each DIR is a `pfs-drake campaign ... --keep-runs` output folder; its
st_planner rows of results.csv give one column of a markdown table:
collisions where the reference found the scenario avoidable, runs with >= 4
decision flips of one obstacle in 1 s (`max_flips_1s`), the median
`decision_flips` and `u_sign_changes`, the `brake` share of ticks
(`brake_ticks` / `ticks`), the `failsafe` share (plan_status 4 in the kept
runs' log.csv; "-" without logs), the median `rms_jerk` [m/s^3], the median
T/T* of the time-optimal nominals (`nominal_stretch` 1) that arrived and the
median |T / T_nominal - 1| of the stretched ones that arrived.
"""

from __future__ import annotations

import argparse
import csv
import statistics
from pathlib import Path

# The planner's fail-safe status code (pfs_drake.control.st_planner).
FAILSAFE = 4.0


def _rows(folder: Path) -> list[dict]:
    with open(folder / "results.csv", newline="", encoding="utf-8") as f:
        rows = [r for r in csv.DictReader(f) if r["controller"] == "st_planner"]
    return [r for r in rows if not r.get("error")]


def _failsafe_share(folder: Path, rows: list[dict]):
    """Fail-safe ticks over all ticks of the kept logs (None without logs)."""
    n = hits = 0
    for r in rows:
        log = folder / "runs" / r["scenario_id"] / "st_planner" / "log.csv"
        if not log.exists():
            return None
        with open(log, newline="", encoding="utf-8") as f:
            for row in csv.DictReader(f):
                n += 1
                hits += float(row["plan_status"]) == FAILSAFE
    return hits / n if n else None


def column(folder: Path) -> dict:
    """The table's values of one campaign folder."""
    rows = _rows(folder)
    if not rows:
        raise ValueError(f"{folder}: no st_planner rows in results.csv")
    avoidable = [r for r in rows if r["unavoidable"] != "True"]
    collided = [r["scenario_id"] for r in avoidable if r["collided"] == "True"]
    arrived = [r for r in rows if r["arrived"] == "True"]
    optimal = [
        float(r["final_time"]) / float(r["T_star"])
        for r in arrived
        if float(r["nominal_stretch"]) == 1.0 and r["T_star"] not in ("", "nan")
    ]
    stretched = [
        abs(float(r["final_time"]) / float(r["T_nominal"]) - 1.0)
        for r in arrived
        if float(r["nominal_stretch"]) > 1.0
    ]
    ticks = sum(int(r["ticks"]) for r in rows)
    return {
        "runs": len(rows),
        "avoidable": len(avoidable),
        "collided": collided,
        "flips4": sum(int(r["max_flips_1s"]) >= 4 for r in rows),
        "max_flips_1s": max(int(r["max_flips_1s"]) for r in rows),
        "decision_flips": statistics.median(int(r["decision_flips"]) for r in rows),
        "u_sign_changes": statistics.median(int(r["u_sign_changes"]) for r in rows),
        "u_sign_max": max(int(r["u_sign_changes"]) for r in rows),
        "brake_share": sum(int(r["brake_ticks"]) for r in rows) / ticks,
        "failsafe_share": _failsafe_share(folder, rows),
        "rms_jerk": statistics.median(float(r["rms_jerk"]) for r in rows),
        "T_over_Tstar": statistics.median(optimal) if optimal else None,
        "n_optimal": len(optimal),
        "stretched_dev": statistics.median(stretched) if stretched else None,
        "n_stretched": len(stretched),
        "arrived": len(arrived),
    }


def _pct(x) -> str:
    return "-" if x is None else f"{100 * x:.2f} %"


def table(columns: dict[str, dict]) -> str:
    """The markdown table, one column per label."""
    labels = list(columns)
    lines = [
        "| | " + " | ".join(labels) + " |",
        "| --- |" + " --- |" * len(labels),
    ]

    def row(name, fmt):
        lines.append(
            f"| {name} | " + " | ".join(fmt(columns[k]) for k in labels) + " |"
        )

    row(
        "collisions / avoidable",
        lambda c: (
            f"{len(c['collided'])} / {c['avoidable']}"
            + (f" ({', '.join(c['collided'])})" if c["collided"] else "")
        ),
    )
    row(
        "runs with >= 4 flips in 1 s (largest)",
        lambda c: f"{c['flips4']} / {c['runs']} ({c['max_flips_1s']})",
    )
    row("median decision flips", lambda c: f"{c['decision_flips']:g}")
    row(
        "median u sign changes (largest)",
        lambda c: f"{c['u_sign_changes']:g} ({c['u_sign_max']})",
    )
    row("brake fallback, share of ticks", lambda c: _pct(c["brake_share"]))
    row("fail-safe stop, share of ticks", lambda c: _pct(c["failsafe_share"]))
    row("median rms jerk [m/s^3]", lambda c: f"{c['rms_jerk']:.2f}")
    row(
        "time-optimal nominals: median T/T*",
        lambda c: (
            "-"
            if c["T_over_Tstar"] is None
            else f"{c['T_over_Tstar']:.3f} ({c['n_optimal']} arrived)"
        ),
    )
    row(
        "stretched nominals: median abs(T/T_nom - 1)",
        lambda c: (
            "-"
            if c["stretched_dev"] is None
            else f"{100 * c['stretched_dev']:.1f} % ({c['n_stretched']} arrived)"
        ),
    )
    return "\n".join(lines)


def run(*, folders: dict[str, str]) -> str:
    """The table of the labelled campaign folders."""
    return table({label: column(Path(d)) for label, d in folders.items()})


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("folders", nargs="+", help="LABEL=DIR campaign folders")
    args = parser.parse_args()
    folders = {}
    for item in args.folders:
        label, sep, folder = item.partition("=")
        if not sep or not label or not folder:
            parser.error(f"expected LABEL=DIR, got {item!r}")
        folders[label] = folder
    print(run(folders=folders))


if __name__ == "__main__":
    main()
