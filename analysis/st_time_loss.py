"""Where `st_planner` loses time against the optimal reference T* (issue 23,
docs/results/st_planner_sticky.md, "Where T/T* is lost").

    python analysis/st_time_loss.py SPEC DIR [--family F] [--verbose]

DIR is a `pfs-drake campaign SPEC ... --keep-runs` folder. For every
st_planner run of a time-optimal nominal (`nominal_stretch` 1) that arrived
without a collision and whose reference arrived, the scenario is generated
again (`families.generate`: the same seed) and its optimal reference searched
again (`campaign.reference.scenario_reference`, the campaign's settings: the
same T*), and the robot's lag behind the reference, dt(s) = t_robot(s) -
t_ref(s) [s] (first times at which each reaches arc length s), is read at
checkpoints:

- `start`: at s = 0.5 m (the start: the robot at rest, the tracking law's
  lag behind a full-thrust reference);
- `cruise`: at the start of the reference's final braking, s_b (where the
  reference last has full speed before braking into the goal; the loss
  between `start` and here is what the obstacles' plans, the inflated
  occupancy and the nominal's tracking cost);
- `approach`: at s_f - 0.3 m (the final braking down to there);
- `arrival`: T - T* (the last 0.3 m and the arrival test).

Also `edge`: the time [s] the near-edge saturation's margin costs, summed
over the log's rows flagged `saturated` with the robot within the margin
below v_max(s): dt (v_max(s) / v - 1), the time the row would take at
v_max(s) instead (the reference rides the band's edge exactly; the
saturation holds the robot's sigma gap below it once it is inside the
margin, `controller.saturation_margin`).

Prints per run and the medians (also per family) of the increments, in
seconds and as fractions of T*.
"""

from __future__ import annotations

import argparse
import csv
import statistics
from collections import defaultdict
from pathlib import Path

import numpy as np

from pfs_drake.campaign.families import generate, scenario_list
from pfs_drake.campaign.reference import scenario_reference
from pfs_drake.campaign.spec import load_campaign

CHECKPOINTS = ("start", "cruise", "approach", "arrival")


def first_time(t, s, s_at: float) -> float:
    """The first time [s] at which the monotone-in-time record s(t) [m]
    reaches s_at [m], linearly interpolated between samples; NaN if never."""
    t, s = np.asarray(t, float), np.maximum.accumulate(np.asarray(s, float))
    i = int(np.searchsorted(s, s_at, side="left"))
    if i >= len(s):
        return float("nan")
    if i == 0 or s[i] == s[i - 1]:
        return float(t[i])
    w = (s_at - s[i - 1]) / (s[i] - s[i - 1])
    return float(t[i - 1] + w * (t[i] - t[i - 1]))


def braking_start(t, s, v) -> float:
    """Arc length [m] where the reference's final braking starts: the last
    sample before the goal at which its speed was at least that of every
    later sample (from there on it only slows down)."""
    v = np.asarray(v, float)
    later_max = np.maximum.accumulate(v[::-1])[::-1]
    at = np.flatnonzero(v >= later_max - 1e-9)
    return float(np.asarray(s, float)[at[0]]) if len(at) else float(s[-1])


def _log(folder: Path, sid: str):
    with open(folder / "runs" / sid / "st_planner" / "log.csv", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    return {
        name: np.array([float(r[name]) for r in rows])
        for name in ("t", "s", "v", "saturated")
    }


def edge_time(log: dict, band, margin: float) -> float:
    """The `edge` time [s] of the module docstring."""
    t, s, v = log["t"], log["s"], log["v"]
    v_max = band.v_max_at(np.clip(s, band.s[0], band.s[-1]))
    dt = np.diff(t, append=t[-1])
    near = (log["saturated"] > 0.5) & (v > 0.05) & (v >= v_max - margin - 1e-9)
    return float(np.sum(dt[near] * (v_max[near] / v[near] - 1.0)))


def run_losses(spec, index: int, entry, row: dict, folder: Path) -> dict:
    """Per checkpoint the lag dt [s] of run `row` (see the module docstring)."""
    fi, k, sid = entry
    g = generate(spec, fi, k, index, sid)
    sc = g.scenario
    ref = scenario_reference(sc, g.offline, spec.reference)
    t_r, s_r, v_r = ref.t, ref.s, ref.v
    log = _log(folder, sid)
    t, s = log["t"], log["s"]
    L = g.offline.path.length
    s_b = min(braking_start(t_r, s_r, v_r), L - 0.3)
    lag = {}
    for name, at in (("start", 0.5), ("cruise", s_b), ("approach", L - 0.3)):
        lag[name] = first_time(t, s, at) - first_time(t_r, s_r, at)
    lag["arrival"] = float(row["final_time"]) - float(row["T_star"])
    edge = edge_time(log, g.offline.band, sc.controller.saturation_margin)
    T = float(row["T_star"])
    return {"lag": lag, "T_star": T, "s_b": s_b, "L": L, "edge": edge}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("spec")
    ap.add_argument("folder")
    ap.add_argument("--family", default=None)
    ap.add_argument("--verbose", action="store_true")
    args = ap.parse_args()
    spec = load_campaign(args.spec)
    folder = Path(args.folder)
    entries = {
        sid: (i, (fi, k, sid)) for i, (fi, k, sid) in enumerate(scenario_list(spec))
    }
    with open(folder / "results.csv", newline="", encoding="utf-8") as f:
        rows = [
            r
            for r in csv.DictReader(f)
            if r["controller"] == "st_planner"
            and not r["error"]
            and r["arrived"] == "True"
            and r["collided"] == "False"
            and float(r["nominal_stretch"]) == 1.0
            and r["T_star"] not in ("", "nan")
            and (args.family is None or r["family"] == args.family)
        ]
    increments = defaultdict(lambda: defaultdict(list))
    ratios = []
    for r in rows:
        index, entry = entries[r["scenario_id"]]
        out = run_losses(spec, index, entry, r, folder)
        lag, T = out["lag"], out["T_star"]
        prev = 0.0
        parts = {}
        for name in CHECKPOINTS:
            parts[name] = lag[name] - prev
            prev = lag[name]
        for fam in ("all", r["family"]):
            for name, d in parts.items():
                increments[fam][name].append(d / T)
            increments[fam]["edge"].append(out["edge"] / T)
        ratios.append(float(r["final_time"]) / T)
        if args.verbose:
            cells = " ".join(f"{n} {parts[n]:+.3f}" for n in CHECKPOINTS)
            cells += f" edge {out['edge']:.3f}"
            print(
                f"{r['scenario_id']:18s} T* {T:6.2f} T/T* {ratios[-1]:.3f} "
                f"s_b {out['s_b']:5.2f}/{out['L']:5.2f}  {cells}"
            )
    print(f"{len(rows)} runs, median T/T* {statistics.median(ratios):.4f}")
    print("median increment of the lag behind the reference, fraction of T*:")
    names = (*CHECKPOINTS, "edge")
    print("family          n  " + " ".join(f"{n:>9s}" for n in names))
    for fam, parts in increments.items():
        n = len(parts["start"])
        cells = " ".join(f"{statistics.median(parts[c]):+9.4f}" for c in names)
        print(f"{fam:14s} {n:3d}  {cells}")


if __name__ == "__main__":
    main()
