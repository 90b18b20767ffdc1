"""`pfs-drake falsify`: the worst obstacle of a family for one controller
(falsify.json, worst.yaml, history.csv, figures/st_graph.png: the worst
case's s-t graph)."""

from __future__ import annotations

import csv
import dataclasses
import json
import os

from pfs_drake.app.cli.common import CONTROLLER_NAMES
from pfs_drake.outputs import OutputDir, versions

# A simulation per evaluation (~0.5-2 s each): 100,000 is a day on 2 cores.
MAX_FALSIFY_BUDGET = 100_000


def cmd_falsify(args) -> int:
    """`pfs-drake falsify`: the worst obstacle of a family for one controller
    (DIR/falsify.json, DIR/worst.yaml that `pfs-drake simulate` reruns,
    DIR/history.csv, DIR/figures/st_graph.png/.svg: the worst run's s-t graph)."""
    from pfs_drake.app import st_graph
    from pfs_drake.campaign.falsify import falsify
    from pfs_drake.campaign.spec import dump_scenario, load_campaign
    from pfs_drake.scenario import ScenarioError

    spec = load_campaign(args.spec)
    if args.controller not in CONTROLLER_NAMES:
        raise ScenarioError(
            f"--controller: unknown {args.controller!r}; one of {CONTROLLER_NAMES}"
        )
    if not 1 <= args.budget <= MAX_FALSIFY_BUDGET:
        raise ScenarioError(
            f"--budget must be in [1, {MAX_FALSIFY_BUDGET}] simulations, got "
            f"{args.budget}"
        )
    if args.seed is not None and not 0 <= args.seed < 2**32:
        raise ScenarioError(f"--seed must be in [0, 2**32), got {args.seed}")
    names = [f.family for f in spec.families]
    if args.family is not None and args.family not in names:
        raise ScenarioError(
            f"--family: {args.family!r} is not in the spec's families {names}"
        )
    family = args.family or names[0]
    count = spec.families[names.index(family)].count
    if not 0 <= args.scenario < count:
        raise ScenarioError(
            f"--scenario must be in [0, {count}) (the family's count), got "
            f"{args.scenario}"
        )
    with OutputDir(args.out) as out:
        try:
            result = falsify(
                spec,
                args.controller,
                args.budget,
                family=family,
                scenario_index=args.scenario,
                seed=args.seed,
            )
        except ValueError as e:
            # The spec's family cannot be searched (every range a single
            # value) or its scenario cannot be drawn: bad input, not a bug.
            raise ScenarioError(f"{args.spec}: {e}") from None
        summary = {
            **result.summary(),
            # What reproduces this search: the same spec file and these.
            "command": {
                "spec": os.path.abspath(args.spec),
                "controller": args.controller,
                "family": family,
                "scenario": args.scenario,
                "budget": args.budget,
                "seed": args.seed,
            },
            "versions": versions(),
        }
        with open(out.path("falsify.json"), "w", encoding="utf-8") as f:
            json.dump(summary, f, indent=2)
        with open(out.path("worst.yaml"), "w", encoding="utf-8") as f:
            # It names the controller searched: `pfs-drake simulate
            # DIR/worst.yaml` alone reruns the worst case.
            worst = dataclasses.replace(
                result.scenario, controller_name=args.controller
            )
            f.write(dump_scenario(worst))
        with open(out.path("history.csv"), "w", newline="", encoding="utf-8") as f:
            w = csv.writer(f)
            w.writerow(["evaluation", "robustness"])
            w.writerows((k, repr(rho)) for k, rho in result.history)
        st_graph.write_st_graph(
            os.path.dirname(out.path("figures", "x")),
            result.scenario,
            result.worst_columns,
            result.worst_log,
            f"falsify {args.controller} on {family}: worst case, rho = "
            f"{result.robustness:+.3f} m (s-t graph)",
            controller=args.controller,
        )
        out.publish()
    avoidable = {True: "avoidable", False: "unavoidable", None: "avoidability unknown"}[
        summary["avoidable"]
    ]
    print(
        f"falsify {args.controller} on {family}: worst robustness "
        f"{result.robustness:+.4f} m ({result.method}) after {result.evaluations} "
        f"simulations; min distance {result.min_distance:.4f} m, "
        f"{'collided' if result.collided else 'no contact'}, {avoidable} "
        f"(optimal reference)"
    )
    print(
        f"wrote {args.out}/falsify.json, worst.yaml, history.csv, "
        "figures/st_graph.png (the worst case's s-t graph)"
    )
    return 0
