"""`pfs-drake verify`: the paper's Lyapunov claims checked numerically
(lyapunov.json, derivatives_*.csv, figures/)."""

from __future__ import annotations

import dataclasses
import json
import os
import sys

from pfs_drake.outputs import OutputDir, versions, write_csv, write_scenario


def effective_options(args, file):
    """The `VerifyConfig` a run uses: each flag given, else the file's value
    (`file`: the scenario's verify section, or the defaults)."""
    from pfs_drake.config import VerifyConfig

    return VerifyConfig(
        **{
            name: getattr(file, name)
            if getattr(args, name) is None
            else getattr(args, name)
            for name in ("map_time", "chatter_rate", "stationary_duration", "strict")
        }
    )


def cmd_verify(args) -> int:
    """`pfs-drake verify`: the Lyapunov checks; returns the exit code (0, 1 or 2)."""
    from pfs_drake.config import VerifyConfig
    from pfs_drake.scenario import ScenarioError, load_scenario, plan_offline
    from pfs_drake.verification import lyapunov

    try:
        scenario = load_scenario(args.scenario)
        # The checks are of the PFS controller's claims: a scenario naming
        # another (a simulate folder's scenario.yaml) would not be what runs.
        if scenario.controller_name not in (None, "pfs"):
            raise ValueError(
                f"{args.scenario}: controller_name: verify checks the pfs "
                f"controller, the scenario "
                f"names {scenario.controller_name!r} (remove it or set it to pfs)"
            )
        # The flags override the file's verify section; the folder's
        # scenario.yaml records the choices made, so that it repeats the run.
        chosen = effective_options(args, scenario.verify or VerifyConfig())
        scenario = dataclasses.replace(scenario, controller_name="pfs", verify=chosen)
        options = lyapunov.VerifyOptions(
            map_time=chosen.map_time,
            chatter_rate=chosen.chatter_rate,
            strict=chosen.strict,
            stationary_duration=chosen.stationary_duration,
        )
        if (
            chosen.map_time is not None
            and chosen.map_time > scenario.simulator.time_limit
        ):
            name = "--map-time" if args.map_time is not None else "verify.map_time"
            raise ValueError(
                f"{name} {chosen.map_time} s is after simulator.time_limit = "
                f"{scenario.simulator.time_limit} s"
            )
        offline = plan_offline(scenario)
        # A map time inside the time limit but after the arrival is found
        # only by the run: still a bad input, and still nothing is written.
        report = lyapunov.verify(scenario, offline, options)
    except (ScenarioError, ValueError) as e:
        print(f"pfs-drake verify: error: {e}", file=sys.stderr)
        return 2
    with OutputDir(args.out) as out:
        write_scenario(out, scenario)
        doc = report.to_json()
        doc["versions"] = versions()
        with open(out.path("lyapunov.json"), "w", encoding="utf-8") as f:
            json.dump(doc, f, indent=2)
        for series in report.artifacts.get("series", []):
            name = (
                "pfs" if series.record.label.endswith("diagram") else "forced_alarming"
            )
            write_csv(
                out.path(f"derivatives_{name}.csv"),
                lyapunov.TICK_COLUMNS,
                lyapunov.tick_table(series),
            )
        lyapunov.write_figures(report, os.path.dirname(out.path("figures", "x")))
    print(lyapunov.format_summary(report))
    print(f"wrote {args.out}/lyapunov.json, derivatives_*.csv, figures/")
    return 0 if report.status == lyapunov.PASS else 1
