"""The campaign's decision-stability table (summary.json `stability`, a table
of summary.md): per controller, the median and maximum of each metric of
`pfs_drake.sim.metrics` over the runs without an error, the runs with
`CHATTER_COUNT` or more mode switches (decision flips) within 1 s, and the
brake fallback's share of all ticks."""

from __future__ import annotations

import math

import numpy as np

from pfs_drake.sim.metrics import METRIC_COLUMNS

# Issue 23's count of "chattering": this many switches (flips) in one second.
CHATTER_COUNT = 4


def _values(rows: list[dict], name: str) -> np.ndarray:
    x = [float(r[name]) for r in rows if r.get(name, "") not in ("", None)]
    return np.asarray(x, dtype=float)


def stability_stats(rows: list[dict]) -> dict:
    """Per metric {median, max, runs} over the `rows` (results.csv rows,
    typed or not) without an error, where the metric has a value; and
    `runs_switches_1s_ge4`, `runs_flips_1s_ge4`, `brake_tick_share`."""
    ok = [r for r in rows if not r.get("error")]
    out = {}
    for name in METRIC_COLUMNS:
        x = _values(ok, name)
        out[name] = {
            "median": float(np.median(x)) if len(x) else math.nan,
            "max": float(np.max(x)) if len(x) else math.nan,
            "runs": int(len(x)),
        }
    sw, fl = _values(ok, "max_switches_1s"), _values(ok, "max_flips_1s")
    out["runs_switches_1s_ge4"] = int(np.count_nonzero(sw >= CHATTER_COUNT))
    out["runs_flips_1s_ge4"] = (
        int(np.count_nonzero(fl >= CHATTER_COUNT)) if len(fl) else None
    )
    with_brake = [r for r in ok if r.get("brake_ticks", "") not in ("", None)]
    ticks = sum(float(r["ticks"]) for r in with_brake)
    out["brake_tick_share"] = (
        sum(float(r["brake_ticks"]) for r in with_brake) / ticks if ticks else None
    )
    return out


def _cell(stat: dict, digits: int = 0) -> str:
    median = stat["median"]  # None once summary.json's NaNs are nulls
    if not stat["runs"] or median is None or not math.isfinite(median):
        return "-"
    return f"{stat['median']:.{digits}f} / {stat['max']:.{digits}f}"


def stability_table(groups: dict) -> list[str]:
    """summary.md's lines of the table of `stability_stats` per controller."""
    lines = [
        "Median / maximum per run; `>= 4 in 1 s`: runs with at least "
        f"{CHATTER_COUNT} mode switches (decision flips) within one second; "
        "jerk in m/s^3; `-`: not applicable to the controller.",
        "",
        "| controller | mode switches | switches in 1 s | >= 4 in 1 s | "
        "decision flips | flips in 1 s | >= 4 in 1 s | u sign changes | "
        "RMS jerk | brake ticks (share) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for c, g in groups.items():
        share = g["brake_tick_share"]
        flips = g["runs_flips_1s_ge4"]
        lines.append(
            f"| {c} | {_cell(g['mode_switches'])} | {_cell(g['max_switches_1s'])} | "
            f"{g['runs_switches_1s_ge4']} | {_cell(g['decision_flips'])} | "
            f"{_cell(g['max_flips_1s'])} | {'-' if flips is None else flips} | "
            f"{_cell(g['u_sign_changes'])} | {_cell(g['rms_jerk'], 1)} | "
            f"{_cell(g['brake_ticks'])}"
            + ("" if share is None else f" ({100 * share:.1f} %)")
            + " |"
        )
    return lines
