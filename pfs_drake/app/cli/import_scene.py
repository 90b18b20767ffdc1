"""`pfs-drake import SCENARIO.xml --out DIR`: a CommonRoad scene as a
scenario folder (scenario.yaml, trajectories/*.csv); the mapping's rules
are in `pfs_drake.scenes.commonroad_import`."""

from __future__ import annotations

from pfs_drake.outputs import OutputDir


def _check_loads(scene, filename: str, smooth: int | None) -> None:
    """Load `scene`'s scenario with every check of `load_scenario`: an import
    either gives a scenario that runs or exits 2 with the loader's one line
    (nothing is written to --out); a recorded acceleration above the bound
    without `--smooth` names the option."""
    from pfs_drake.scenario import ScenarioError
    from pfs_drake.scenes.commonroad_import import load_imported

    try:
        load_imported(scene)
    except ScenarioError as e:
        message = str(e).split(": ", 1)[-1]  # without "scenario.yaml: "
        if smooth is None and "m/s^2 between the segments" in message:
            message += " (recording jitter? --smooth smooths the positions)"
        raise ScenarioError(
            f"{filename}: the imported scene does not load: {message}"
        ) from None


def cmd_import(args) -> int:
    """`pfs-drake import`: returns the exit code (0; bad input raises
    `ScenarioError`, which `main` turns into one line and exit 2)."""
    from pfs_drake.scenario import ScenarioError
    from pfs_drake.scenes.commonroad_import import (
        SceneError,
        import_commonroad,
        write_scene,
    )

    try:
        scene = import_commonroad(
            args.scenario,
            planning_problem=args.planning_problem,
            vehicle=args.vehicle,
            smooth_window=args.smooth,
        )
    except SceneError as e:
        raise ScenarioError(str(e)) from None
    _check_loads(scene, args.scenario, args.smooth)
    with OutputDir(args.out) as out:
        write_scene(scene, out.path, final=args.out)
    for line in scene.report.lines():
        print(line)
    print(
        f"wrote {args.out}/scenario.yaml and {len(scene.trajectories)} "
        "trajectories/*.csv"
    )
    return 0
