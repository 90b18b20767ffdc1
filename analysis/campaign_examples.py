"""s-t figures of typical campaign runs (for the README's account of PFS).

    .venv/bin/python analysis/campaign_examples.py [--campaign out/campaign]
        [--spec diagrams/campaigns/crossings.yaml] [--controller pfs]

From a finished campaign's results.csv, picks for `--controller` (first by
scenario index, so the choice is reproducible, not hand-picked):

* `collided_time_optimal`: an avoidable crossing on a time-optimal nominal
  where it collided;
* `avoided_stretched`: an avoidable crossing on a stretched nominal where it
  did not;
* `collided_stretched`: one on a stretched nominal where it collided;
* `stationary`: the first stationary-obstacle scenario;

re-simulates each (runs are seeded) and writes
`CAMPAIGN/figures/example_<controller>_<kind>.png/.svg`.
"""

from __future__ import annotations

import argparse
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from pfs_drake.app.plots import save  # noqa: E402
from pfs_drake.campaign.report import st_figure, typed  # noqa: E402
from pfs_drake.campaign.runner import read_results  # noqa: E402
from pfs_drake.campaign.spec import load_campaign  # noqa: E402


def pick(rows, controller):
    mine = [r for r in rows if r["controller"] == controller and r["ok"]]
    avoidable_crossing = [
        r
        for r in mine
        if r["family"] in ("crossing", "two_crossings") and r["unavoidable"] is False
    ]
    choices = {
        "collided_time_optimal": [
            r
            for r in avoidable_crossing
            if r["collided"] and r["nominal_kind"] == "time_optimal"
        ],
        "avoided_stretched": [
            r
            for r in avoidable_crossing
            if not r["collided"] and r["nominal_kind"] != "time_optimal"
        ],
        "collided_stretched": [
            r
            for r in avoidable_crossing
            if r["collided"] and r["nominal_kind"] != "time_optimal"
        ],
        "stationary": [r for r in mine if r["family"] == "stationary"],
    }
    return {k: min(v, key=lambda r: r["index"]) for k, v in choices.items() if v}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--campaign", default="out/campaign")
    parser.add_argument("--spec", default="diagrams/campaigns/crossings.yaml")
    parser.add_argument("--controller", default="pfs")
    args = parser.parse_args(argv)
    spec = load_campaign(args.spec)
    rows = typed(read_results(os.path.join(args.campaign, "results.csv")))
    folder = os.path.join(args.campaign, "figures")
    for kind, row in pick(rows, args.controller).items():
        fig = st_figure(spec, row["index"], args.controller)
        name = f"example_{args.controller}_{kind}"
        save(fig, folder, name)
        print(
            f"{name}: {row['scenario_id']} (min clearance {row['min_clearance']:.3f} m)"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
