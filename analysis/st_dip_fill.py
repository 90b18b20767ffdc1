"""What riding through the dips of v_max(s) would cost the time-optimal
nominal (issue 23, docs/results/st_planner_sticky.md, "The nominal's dips").

    python analysis/st_dip_fill.py SPEC [--budgets 0.01 0.02 0.05] [--limit N]

For every generated scenario of the campaign SPEC, its time-optimal plan
(`offline.optimal`, the profile `st_planner` re-times and tracks where
nothing is in the way) on its own grid, and the same plan with its dips
filled (`pfs_drake.control.st_planner.dips`, the planner's `dip_budget`):
a dip is an interior local minimum v_m of the plan's speed that it
re-accelerates from; filling it holds v_m - margin from where the plan first
reaches that before the dip (below the plan, so inside the band; a = 0
there) and leaves it at full thrust. The
dips are filled cheapest first while the added time stays within `budget`
x T_opt; `all` fills every one.

The input of each profile is the one its exact tracking needs,
`SigmaSteps.interval_force` (the plans' own constant force per grid
interval, `NominalPlan.interval_force`), and its sign changes are counted
as the metric counts them (`pfs_drake.sim.metrics.sign_changes`, 1 N dead
band) over the grid's intervals. Prints per budget the median (p90) of the
sign changes and of T / T_opt, over the campaign's scenarios.
"""

from __future__ import annotations

import argparse
import statistics

import numpy as np

from pfs_drake.campaign.families import generate, scenario_list
from pfs_drake.campaign.spec import load_campaign
from pfs_drake.control.st_planner.dips import dips, filled, profile_time
from pfs_drake.offline.band import SigmaSteps
from pfs_drake.sim.metrics import sign_changes


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("spec")
    ap.add_argument("--budgets", type=float, nargs="+", default=[0.01, 0.02, 0.05])
    ap.add_argument("--limit", type=int, default=None)
    ap.add_argument(
        "--margin",
        type=float,
        default=0.1,
        help="hold each dip this far below its lowest speed [m/s] "
        "(st_planner.dip_margin)",
    )
    args = ap.parse_args()
    spec = load_campaign(args.spec)
    entries = scenario_list(spec)[: args.limit]
    budgets = [0.0, *args.budgets, float("inf")]
    changes = {b: [] for b in budgets}
    ratios = {b: [] for b in budgets}
    n_dips = []
    for index, (fi, k, sid) in enumerate(entries):
        g = generate(spec, fi, k, index, sid)
        plan = g.offline.optimal
        steps = SigmaSteps(plan.profile)
        sigma = plan.v_grid**2
        forward = (steps.forward_gain, steps.forward_offset(plan.profile.U1))
        t_opt = profile_time(steps.h, sigma)
        n_dips.append(len(dips(sigma)))
        for b in budgets:
            prof = filled(steps.h, sigma, b, args.margin, forward) if b > 0 else sigma
            force = steps.interval_force(prof[:-1], prof[1:])
            changes[b].append(sign_changes(force))
            ratios[b].append(profile_time(steps.h, prof) / t_opt)
    print(f"{len(entries)} scenarios of {args.spec}; dips of the time-optimal")
    print(f"plan per scenario: median {statistics.median(n_dips)}, max {max(n_dips)}")
    print(
        "| dips filled within | median u sign changes (p90) | T / T_opt median (p90) |"
    )
    print("| --- | --- | --- |")
    for b in budgets:
        label = "none" if b == 0 else ("all" if b == float("inf") else f"{b:.0%} of T")
        c, r = np.array(changes[b]), np.array(ratios[b])
        print(
            f"| {label} | {np.median(c):g} ({np.quantile(c, 0.9):g}) | "
            f"{np.median(r):.3f} ({np.quantile(r, 0.9):.3f}) |"
        )


if __name__ == "__main__":
    main()
