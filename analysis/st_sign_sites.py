"""Where the s-t planner's applied force changes sign (issue 23,
docs/results/st_planner_sticky.md): each counted sign change of a kept run
classified by what was tracked and why u turned.

    python analysis/st_sign_sites.py DIR [DIR ...] [--controller st_planner]

Each DIR is a `pfs-drake campaign ... --keep-runs` output folder. A sign
change is the metric's (`pfs_drake.sim.metrics.sign_changes`: consecutive
rows with |u| >= 1 N of opposite sign); it is attributed to the row where
the new sign appears, and classified by

- `status`: the `plan_status` there (nominal, qp, dp, brake, failsafe;
  `-` for a controller without a planner) and `mode`;
- `cause`: `rest` when the robot is at rest (v < 0.01 m/s: a waiting
  robot inched on and stopped again), `small` when the swing is small (both
  the new and the previous counted u within 5 N, a few 0.01 m/s^2 on the
  campaign's 60 kg robot: holding a speed), `large` otherwise. The log's
  `vdot_n` is the nominal's, not the tracked plan's, so the cause is read
  off u itself (the planner's own reference is in the controller's
  `tick` output, not in log.csv).

Prints the totals per status and cause, per family, and the runs with the
most changes.
"""

from __future__ import annotations

import argparse
import collections
import csv
from pathlib import Path

import numpy as np

from pfs_drake.control.st_planner.params import PLAN_STATUS_NAMES
from pfs_drake.sim.metrics import U_DEADBAND

_REST = 0.01  # m/s
# A swing within this [N] is holding a speed (a few 0.01 m/s^2).
_SMALL = 5.0


def _load(log: Path) -> dict:
    with open(log, newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    names = ("t", "u", "v", "mode", "plan_status")
    return {
        k: np.array([float(r[k]) if r.get(k, "") != "" else np.nan for r in rows])
        for k in names
        if k in rows[0]
    }


def sites(col: dict) -> list[tuple[str, str]]:
    """(status, cause) of each counted sign change of one run's columns."""
    u = col["u"]
    idx = np.flatnonzero(np.abs(u) >= U_DEADBAND)
    signs = np.sign(u[idx])
    out = []
    for k in np.flatnonzero(signs[1:] != signs[:-1]) + 1:
        i, i0 = idx[k], idx[k - 1]
        st = col.get("plan_status")
        status = PLAN_STATUS_NAMES.get(int(st[i]), "?") if st is not None else "-"
        if col["v"][i] < _REST:
            cause = "rest"
        elif max(abs(u[i]), abs(u[i0])) < _SMALL:
            cause = "small"
        else:
            cause = "large"
        out.append((status, cause))
    return out


def run(*, folder: Path, controller: str = "st_planner") -> dict:
    """The sign changes of the kept runs of one campaign folder: {"total":
    Counter of (status, cause), "family": {family: Counter of cause},
    "runs": [(count, scenario, Counter of (status, cause))]}."""
    total = collections.Counter()
    family = collections.defaultdict(collections.Counter)
    runs = []
    for log in sorted((folder / "runs").glob(f"*/{controller}/log.csv")):
        scenario = log.parent.parent.name
        found = sites(_load(log))
        total.update(found)
        family[scenario.rsplit("-", 1)[0]].update(c for _, c in found)
        runs.append((len(found), scenario, collections.Counter(found)))
    return {"total": total, "family": dict(family), "runs": runs}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("dirs", nargs="+", type=Path)
    ap.add_argument("--controller", default="st_planner")
    args = ap.parse_args()
    for folder in args.dirs:
        out = run(folder=folder, controller=args.controller)
        runs = out["runs"]
        print(f"== {folder} ({args.controller}, {len(runs)} runs)")
        counts = sorted(n for n, _, _ in runs)
        print(f"median sign changes {np.median(counts) if counts else 'n/a'}")
        for key, n in out["total"].most_common():
            print(f"  {key[0]:9s} {key[1]:9s} {n}")
        for fam, c in sorted(out["family"].items()):
            print(f"  family {fam:14s} " + ", ".join(f"{k} {v}" for k, v in c.items()))
        for n, scenario, c in sorted(runs, reverse=True)[:6]:
            print(
                f"  {scenario:18s} {n:3d} "
                + ", ".join(f"{k} {v}" for k, v in c.items())
            )


if __name__ == "__main__":
    main()
