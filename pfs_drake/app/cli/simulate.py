"""`pfs-drake simulate`: one run of the PFS diagram and its outputs (log.csv,
summary.json, diagram.dot/.svg, the figures, replay.html, the animation)."""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import sys

import numpy as np

from pfs_drake.app.cli.common import effective_controller, load_and_plan
from pfs_drake.app.cli.profile import write_profile_outputs
from pfs_drake.outputs import OutputDir, versions, write_log, write_scenario


def write_diagram_graphviz(out: OutputDir, diagram) -> str | None:
    """diagram.dot, and diagram.svg if Graphviz's `dot` is installed; returns a
    note when it is not (said once per run)."""
    import subprocess

    dot_file = out.path("diagram.dot")
    with open(dot_file, "w", encoding="utf-8") as f:
        f.write(diagram.GetGraphvizString(max_depth=1))
    dot = shutil.which("dot")
    if dot is None:
        return (
            "note: Graphviz 'dot' is not installed (Debian package 'graphviz'); "
            "wrote diagram.dot only"
        )
    subprocess.run([dot, "-Tsvg", dot_file, "-o", out.path("diagram.svg")], check=True)
    return None


def cmd_simulate(args) -> int:
    """`pfs-drake simulate`: one run of the PFS diagram; returns the exit code."""
    from pfs_drake.app import plots
    from pfs_drake.scenario import ScenarioError, budget_note, build_obstacles
    from pfs_drake.sim.figure_style import controller_language
    from pfs_drake.sim.simulate import empty_columns, simulate

    if not (args.replay_rate > 0 and np.isfinite(args.replay_rate)):
        raise ScenarioError(f"--replay-rate must be positive, got {args.replay_rate}")
    if not (args.realtime_rate >= 0 and np.isfinite(args.realtime_rate)):
        raise ScenarioError(f"--realtime-rate must be >= 0, got {args.realtime_rate}")
    scenario, offline = load_and_plan(args, "simulate")
    # The folder's scenario.yaml records the controller used, so that it
    # repeats this run without the flag.
    controller = effective_controller(args.controller, scenario)
    scenario = dataclasses.replace(scenario, controller_name=controller)
    note = budget_note(scenario)
    if note:
        print(note, flush=True)
    meshcat, period = None, None
    if args.meshcat:
        from pfs_drake.sim.meshcat_view import publish_period, start_meshcat

        meshcat = start_meshcat()
        period = publish_period(args.replay_rate, scenario.controller.period)
        print(
            f"pfs-drake simulate: Meshcat live at {meshcat.web_url()} "
            f"(published every {period:g} s, real-time rate {args.realtime_rate:g})",
            flush=True,
        )
        if sys.stdin.isatty():
            input("open it in a browser, then press Enter to start ")
    result = simulate(
        scenario,
        controller=controller,
        offline=offline,
        meshcat=meshcat,
        meshcat_period=period or 0.04,
        realtime_rate=args.realtime_rate if meshcat is not None else None,
    )
    with OutputDir(args.out) as out:
        write_scenario(out, scenario)
        logs = write_log(
            os.path.dirname(out.path("log.csv")),
            result.columns,
            result.log,
            empty=empty_columns(result.columns),
        )
        profile_summary = write_profile_outputs(out, scenario, offline)
        summary = dict(result.summary)
        summary["versions"] = versions()
        summary["profile"] = {
            k: v for k, v in profile_summary.items() if k != "versions"
        }
        with open(out.path("summary.json"), "w", encoding="utf-8") as f:
            json.dump(summary, f, indent=2)
        note = write_diagram_graphviz(out, result.diagram)
        obstacles = build_obstacles(scenario)
        figures = os.path.dirname(out.path("figures", "x"))
        name = f"{scenario.name} ({controller})"
        language = controller_language(controller)
        plots.save(
            plots.fig7(result, obstacles, f"{name}: paths and footprints (Fig. 7)"),
            figures,
            "fig7_paths",
        )
        plots.save(
            plots.fig8(result, f"{name}: velocity profile (Fig. 8)"),
            figures,
            "fig8_velocity",
        )
        plots.save(
            plots.fig9(result, f"{name}: time functions (Fig. 9)"), figures, "fig9_time"
        )
        plots.save(
            plots.traces(result, f"{name}: {language.traces_subject()}"),
            figures,
            "traces",
        )
        plots.save(
            plots.wheels(
                result,
                f"{name}: wheel forces and friction margins\n"
                f"({scenario.controller.allocation_formulation} allocation, "
                f"{scenario.controller.saturation} saturation)",
            ),
            figures,
            "wheels",
        )
        write_run_views(out, args, scenario, result, name, meshcat)
        if controller == "st_planner":
            plots.save(
                plots.st_planner_figure(
                    result,
                    list(zip(result.handles.obstacle_polygons, result.handles.motions)),
                    f"{name}: s-t plane (occupancy, corridors, replans, s(t))",
                ),
                figures,
                "st_planner",
            )
    if note:
        print(note)
    s = result.summary
    print(
        f"{scenario.name} [{controller}{plant_label(scenario)}]: "
        f"arrived={s['arrived']} at "
        f"{s['final_time']:.4f} s (nominal {s['nominal_final_time']:.4f} s), "
        f"collided={s['collided']}, min distance {_number(s['min_distance'], 'm')}, "
        f"alarm ticks {s['alarm_ticks']}, saturated ticks {s['saturated_ticks']}, "
        f"wall {s['sim_wall_time_s']:.2f} s"
    )
    extra = "".join(
        [
            ", replay.html" if args.replay else "",
            ", figures/fig7.gif" if args.animate else "",
        ]
    )
    print(
        f"wrote {args.out}/{', '.join(logs)}, profiles.csv, summary.json, diagram.dot, "
        f"figures/ (with st_graph){extra}"
    )
    if meshcat is not None and sys.stdin.isatty():
        input(f"the recording plays at {meshcat.web_url()}; press Enter to quit ")
    return 0


def plant_label(scenario) -> str:
    """ ", multibody plant" for a run of the MultibodyPlant robot, "" for the
    paper's path dynamics (whose console line stays as it was)."""
    if scenario.plant is not None and scenario.plant.model == "multibody":
        return f", multibody plant (step {scenario.plant.time_step:g} s)"
    return ""


def write_run_views(out: OutputDir, args, scenario, result, name: str, meshcat):
    """The s-t figure (every run), replay.html (`--replay`) and the animation
    (`--animate`) of a simulation, into the staging folder `out`."""
    from pfs_drake.app import replay, st_graph

    figures = os.path.dirname(out.path("figures", "x"))
    st_graph.write_st_graph(
        figures,
        scenario,
        result.columns,
        result.log,
        f"{name}: s-t graph (path occupancy of the obstacles)",
        controller=result.summary["controller"],  # the one the run used
    )
    if args.replay:
        title = f"pfs-drake replay: {name}"
        if meshcat is not None:
            # The diagram's visualizer recorded the run: save that recording.
            modes = result.handles.visualizer.geometry.modes
            with open(out.path("replay.html"), "w", encoding="utf-8") as f:
                f.write(replay.static_html(meshcat, title, modes))
        else:
            replay.write_replay(
                out.path("replay.html"),
                scenario,
                result.columns,
                result.log,
                rate=args.replay_rate,
                title=title,
                controller=scenario.controller_name,
            )
    if args.animate:
        from pfs_drake.app import animation

        animation.write_fig7_gif(
            out.path("figures", "fig7.gif"),
            scenario,
            result.columns,
            result.log,
            f"{name} (Fig. 7 over time)",
            controller=scenario.controller_name,
        )


def _number(value, unit: str) -> str:
    """`value` with 4 decimals and its unit, or "n/a" (None: e.g. no obstacles)."""
    return "n/a" if value is None else f"{value:.4f} {unit}"
