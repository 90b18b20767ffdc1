"""`pfs-drake profile`: the off-line stage's outputs (profiles.csv, the
summary, the path and velocity-band figures), also written by `simulate`."""

from __future__ import annotations

import json
import os

import numpy as np

from pfs_drake.app.cli.common import load_and_plan
from pfs_drake.outputs import (
    PROFILE_COLUMNS,
    OutputDir,
    profile_rows,
    versions,
    write_csv,
    write_scenario,
)


def write_profile_outputs(out: OutputDir, scenario, offline) -> dict:
    """profiles.csv, the profile part of the summary, and the two figures."""
    from pfs_drake.app import plots
    from pfs_drake.scenario import build_obstacles

    write_csv(out.path("profiles.csv"), PROFILE_COLUMNS, profile_rows(offline))
    obstacles = build_obstacles(scenario)
    figures = os.path.dirname(out.path("figures", "x"))
    plots.save(
        plots.path_figure(
            offline, obstacles, f"{scenario.name}: path and nominal motion"
        ),
        figures,
        "path",
    )
    plots.save(
        plots.velocity_band_figure(offline, f"{scenario.name}: feasible velocity band"),
        figures,
        "velocity_band",
    )
    cap = offline.band.cap_active
    return {
        "scenario": scenario.name,
        "path_length": offline.path.length,
        "time_optimal_final_time": offline.optimal.final_time,
        "nominal_final_time": offline.nominal.final_time,
        "grid_points": int(len(offline.profile.s)),
        "v_skid_min": float(offline.profile.v_skid.min()),
        "v_skid_binds_in_time_optimal": bool(
            np.any(
                np.isclose(offline.optimal.v_grid, offline.profile.v_skid, rtol=1e-9)
                & (offline.profile.v_skid < offline.robot.top_speed)
            )
        ),
        "skid_cap_active_points": int(np.count_nonzero(cap)),
        "skid_profile_time_s": offline.skid_time_s,
        "U1": offline.robot.U1,
        "U2": offline.robot.U2,
        "versions": versions(),
    }


def cmd_profile(args) -> int:
    """`pfs-drake profile`: the off-line stage; returns the exit code."""
    scenario, offline = load_and_plan(args, "profile")
    with OutputDir(args.out) as out:
        write_scenario(out, scenario)
        summary = write_profile_outputs(out, scenario, offline)
        with open(out.path("summary.json"), "w", encoding="utf-8") as f:
            json.dump(summary, f, indent=2)
    print(
        f"{scenario.name}: path length {summary['path_length']:.3f} m, "
        f"T_opt {summary['time_optimal_final_time']:.4f} s, nominal T "
        f"{summary['nominal_final_time']:.4f} s, v_skid profile "
        f"{summary['skid_profile_time_s'] * 1e3:.1f} ms for "
        f"{summary['grid_points']} points"
    )
    print(
        f"wrote {args.out}/profiles.csv, summary.json, figures/path.png, "
        "figures/velocity_band.png"
    )
    return 0
