"""`pfs-drake export RUN_DIR --format commonroad --out FILE.xml`: a run of an
imported scene as a CommonRoad solution (the mapping's rules are in
`pfs_drake.scenes.commonroad_export`)."""

from __future__ import annotations

import os


def cmd_export(args) -> int:
    """`pfs-drake export`: returns the exit code (0; bad input raises
    `ScenarioError`, which `main` turns into one line and exit 2)."""
    from pfs_drake.app.replay import read_log
    from pfs_drake.build import build_path, build_robot
    from pfs_drake.scenario import ScenarioError, load_scenario
    from pfs_drake.scenes.commonroad_export import (
        check_source,
        ego_states,
        run_date,
        write_solution,
    )
    from pfs_drake.scenes.commonroad_import import SceneError, require_extra

    run = args.run_dir
    scenario_file = os.path.join(run, "scenario.yaml")
    log_file = os.path.join(run, "log.csv")
    for name in (scenario_file, log_file):
        if not os.path.isfile(name):
            raise ScenarioError(
                f"{run}: no {os.path.basename(name)} (not a run folder)"
            )
    out = args.out_file
    if not out.endswith(".xml") or os.path.isdir(out):
        raise ScenarioError(f"--out {out}: must name an .xml file")
    if not os.path.isdir(os.path.dirname(os.path.abspath(out))):
        raise ScenarioError(f"--out {out}: its folder does not exist")
    try:
        require_extra()
    except SceneError as e:
        raise ScenarioError(str(e)) from None
    scenario = load_scenario(scenario_file)
    check_source(scenario, scenario_file)
    columns, rows = read_log(log_file)
    col = {name: rows[:, i] for i, name in enumerate(columns)}
    path, robot = build_path(scenario.path), build_robot(scenario.robot)
    states = ego_states(scenario, path, robot, col["t"], col["s"], col["v"])
    write_solution(scenario, states, out, run_date(log_file))
    src = scenario.source
    print(
        f"wrote {out}: planning problem {src.planning_problem} of "
        f"{src.benchmark_id}, {len(states)} states (time steps "
        f"{int(states[0, 0])}..{int(states[-1, 0])}, dt {src.time_step:g} s)"
    )
    return 0
