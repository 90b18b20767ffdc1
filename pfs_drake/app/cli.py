"""The `pfs-drake` command line.

    pfs-drake profile SCENARIO --out DIR    off-line stage: v_skid, band, nominal plan
    pfs-drake simulate SCENARIO [--controller pfs|nominal] --out DIR
                       [--replay] [--meshcat] [--animate]
                                            the PFS diagram in Drake's Simulator
    pfs-drake replay RUN_DIR                replay.html (Meshcat recording) of a
                                            simulate output folder
    pfs-drake verify SCENARIO --out DIR     the paper's Lyapunov claims, checked
                                            numerically (exit 1 when one fails)
    pfs-drake campaign SPEC --out DIR [--workers N] [--dask ADDRESS | --dask-local N]
                       [--keep-runs] [--resume]
                                            scenario families x controllers with
                                            the optimal reference
    pfs-drake falsify SPEC --controller C --budget N --out DIR [--family F]
                                            search a family's envelope for the
                                            smallest STL robustness of
                                            "always d >= safety_distance"

Exit codes: 0 success, 2 bad input (one line naming the field or option;
nothing is written to DIR), 1 other failure (one line; rerun with --debug
for the traceback).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import platform
import shutil
import sys
import tempfile
import traceback
from importlib import metadata

import numpy as np

# The names of `sim.diagram.CONTROLLERS`, spelled out here so that `--help`
# does not import pydrake (tests/test_campaign.py checks they agree).
CONTROLLER_NAMES = [
    "pfs",
    "nominal",
    "pfs_retime",
    "stop_and_go",
    "cbf_filter",
    "st_planner",
]

PROFILE_COLUMNS = [
    "s",
    "x",
    "y",
    "z",
    "heading",
    "curvature",
    "f",
    "M",
    "a",
    "v_skid",
    "v_max",
    "v_min",
    "v_nominal",
    "t_nominal",
]


def versions() -> dict:
    """Versions of this package, Python and the numerical dependencies."""
    out = {"python": platform.python_version()}
    for dist in ("pfs-drake", "drake", "numpy", "scipy", "matplotlib"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = None
    return out


def write_csv(filename: str, columns: list[str], rows: np.ndarray) -> None:
    """Write `rows` (n, len(columns)) with a header, full float precision."""
    with open(filename, "w", newline="", encoding="utf-8") as f:
        writer = csv.writer(f)
        writer.writerow(columns)
        for row in rows:
            writer.writerow([repr(float(v)) for v in row])


class BadOutput(Exception):
    """The `--out` folder cannot receive the outputs (exit 2, before any work)."""


def _existing_ancestor(path: str) -> str:
    """The nearest existing ancestor of the absolute `path` (itself if it exists)."""
    while not os.path.lexists(path):
        parent = os.path.dirname(path)
        if parent == path:
            break
        path = parent
    return path


def check_output_dir(out: str) -> None:
    """Raise `BadOutput` unless the outputs can later be published into `out`.

    Called before any work: `out` must be non-empty; if it exists it must be a
    folder we can write in; otherwise its nearest existing ancestor must be a
    writable folder. Writability is probed by creating (and at once removing)
    a temporary folder, which also catches read-only file systems and /proc.
    Nothing is left behind.
    """
    if not out or not out.strip():
        raise BadOutput("--out: the output folder name is empty")
    path = os.path.abspath(out)
    ancestor = _existing_ancestor(path)
    if ancestor == path and not os.path.isdir(path):
        raise BadOutput(f"--out {out}: exists and is not a folder")
    if not os.path.isdir(ancestor):
        raise BadOutput(f"--out {out}: {ancestor} is a file, not a folder")
    try:
        probe = tempfile.mkdtemp(prefix=".pfs-drake-probe-", dir=ancestor)
        os.rmdir(probe)
    except OSError as e:
        raise BadOutput(f"--out {out}: cannot write in {ancestor}: {e.strerror}")


class OutputDir:
    """Write into a temporary folder; publish into `out` only on success, so a
    failed run leaves neither `out` nor the staging folder behind.

    The staging folder lives in the nearest existing ancestor of `out` (so the
    final moves stay on one file system and no folder is created before the
    run succeeded).
    """

    def __init__(self, out: str):
        check_output_dir(out)
        self.out = os.path.abspath(out)
        self.tmp = tempfile.mkdtemp(
            prefix=".pfs-drake-", dir=_existing_ancestor(self.out)
        )

    def path(self, *parts: str) -> str:
        """A file path inside the staging folder (its folders are created)."""
        p = os.path.join(self.tmp, *parts)
        os.makedirs(os.path.dirname(p), exist_ok=True)
        return p

    def publish(self) -> None:
        """Move every staged file into `out` (replacing same-named files); the
        staging folder is removed even if a move fails."""
        try:
            for root, _, files in os.walk(self.tmp):
                rel = os.path.relpath(root, self.tmp)
                target = os.path.normpath(os.path.join(self.out, rel))
                os.makedirs(target, exist_ok=True)
                for name in files:
                    os.replace(os.path.join(root, name), os.path.join(target, name))
        finally:
            shutil.rmtree(self.tmp, ignore_errors=True)

    def discard(self) -> None:
        """Delete the staging folder; `out` is left as it was."""
        shutil.rmtree(self.tmp, ignore_errors=True)

    def __enter__(self) -> OutputDir:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        # Publish only what a run finished writing; anything else is dropped.
        if exc_type is None:
            self.publish()
        else:
            self.discard()


def write_scenario(out: OutputDir, scenario) -> None:
    """scenario.yaml: the effective scenario (defaults filled in) by Drake's
    `yaml_dump_typed`, so that a run can be repeated from its folder alone
    (`pfs-drake simulate OUT/scenario.yaml` gives the same log.csv)."""
    from pydrake.common.yaml import yaml_dump_typed

    with open(out.path("scenario.yaml"), "w", encoding="utf-8") as f:
        f.write(yaml_dump_typed(scenario))


def profile_rows(offline) -> np.ndarray:
    """The rows of profiles.csv for an `OfflinePlan`, columns `PROFILE_COLUMNS`."""
    path, profile, band, nominal = (
        offline.path,
        offline.profile,
        offline.band,
        offline.nominal,
    )
    s = profile.s
    p = path.position(s)
    return np.column_stack(
        [
            s,
            p[:, 0],
            p[:, 1],
            p[:, 2],
            path.heading(s),
            path.curvature(s),
            path.f(s),
            profile.M,
            profile.a,
            profile.v_skid,
            band.v_max,
            band.v_min,
            nominal.v_of_s(s),
            nominal.t_of_s(s),
        ]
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


def load_and_plan(args, command: str):
    """(scenario, offline plan) of `args.scenario`.

    Raises `ScenarioError` for bad input (`main` prints it on one line and
    exits with code 2): the scenario's own errors, and the off-line stage's
    `ValueError`s, which are about the scenario's values (a requested final
    time below the time-optimal one, a plan that stalls).
    """
    from pfs_drake.offline.plan import plan_offline
    from pfs_drake.scenario import ScenarioError, load_scenario

    scenario = load_scenario(args.scenario)
    try:
        return scenario, plan_offline(scenario)
    except ValueError as e:
        raise ScenarioError(f"{args.scenario}: {e}") from None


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
    from pfs_drake.sim.simulate import simulate

    if not (args.replay_rate > 0 and np.isfinite(args.replay_rate)):
        raise ScenarioError(f"--replay-rate must be positive, got {args.replay_rate}")
    if not (args.realtime_rate >= 0 and np.isfinite(args.realtime_rate)):
        raise ScenarioError(f"--realtime-rate must be >= 0, got {args.realtime_rate}")
    scenario, offline = load_and_plan(args, "simulate")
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
        controller=args.controller,
        offline=offline,
        meshcat=meshcat,
        meshcat_period=period or 0.04,
        realtime_rate=args.realtime_rate if meshcat is not None else 0.0,
    )
    with OutputDir(args.out) as out:
        write_scenario(out, scenario)
        write_csv(out.path("log.csv"), result.columns, result.log)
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
        name = f"{scenario.name} ({args.controller})"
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
            plots.traces(result, f"{name}: distance, alarm, input, Lyapunov function"),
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
        if args.controller == "st_planner":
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
        f"{scenario.name} [{args.controller}]: arrived={s['arrived']} at "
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
        f"wrote {args.out}/log.csv, profiles.csv, summary.json, diagram.dot, "
        f"figures/ (with st_graph){extra}"
    )
    if meshcat is not None and sys.stdin.isatty():
        input(f"the recording plays at {meshcat.web_url()}; press Enter to quit ")
    return 0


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
                controller=args.controller,
            )
    if args.animate:
        from pfs_drake.app import animation

        animation.write_fig7_gif(
            out.path("figures", "fig7.gif"),
            scenario,
            result.columns,
            result.log,
            f"{name} (Fig. 7 over time)",
            controller=args.controller,
        )


def cmd_replay(args) -> int:
    """`pfs-drake replay RUN_DIR`: replay.html of a simulate output folder."""
    from pfs_drake.app import replay
    from pfs_drake.scenario import ScenarioError

    if not (args.rate > 0 and np.isfinite(args.rate)):
        raise ScenarioError(f"--rate must be positive, got {args.rate}")
    try:
        scenario, columns, rows = replay.load_run(args.run_dir)
    except (FileNotFoundError, ValueError) as e:
        # Bad input (exit 2): a missing file, an unreadable log.
        raise ScenarioError(str(e)) from None
    target = os.path.join(args.run_dir, "replay.html")
    # Written beside and renamed: no half-written replay.html on a failure.
    tmp = target + ".tmp"
    try:
        frames = replay.write_replay(
            tmp,
            scenario,
            columns,
            rows,
            rate=args.rate,
            title=f"pfs-drake replay: {scenario.name}",
            controller=replay.run_controller(args.run_dir),
        )
        os.replace(tmp, target)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
    print(f"wrote {target} ({frames} frames at {args.rate:g} Hz)")
    return 0


def cmd_verify(args) -> int:
    """`pfs-drake verify`: the Lyapunov checks; returns the exit code (0, 1 or 2)."""
    from pfs_drake.offline.plan import plan_offline
    from pfs_drake.scenario import ScenarioError, load_scenario
    from pfs_drake.verification import lyapunov

    try:
        scenario = load_scenario(args.scenario)
        options = lyapunov.VerifyOptions(
            map_time=args.map_time,
            chatter_rate=args.chatter_rate,
            strict=args.strict,
            stationary_duration=args.stationary_duration,
        )
        if args.map_time is not None and args.map_time > scenario.simulator.time_limit:
            raise ValueError(
                f"--map-time {args.map_time} s is after simulator.time_limit = "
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


def _number(value, unit: str) -> str:
    """`value` with 4 decimals and its unit, or "n/a" (None: e.g. no obstacles)."""
    return "n/a" if value is None else f"{value:.4f} {unit}"


def cmd_campaign(args) -> int:
    """`pfs-drake campaign`: many generated scenarios x controllers; exit code
    0 (done), 2 (bad input: nothing written), 1 (worker processes kept
    dying), 130 (interrupted; in both, results.csv holds the finished
    scenarios: rerun with --resume)."""
    from pfs_drake.campaign import report, runner
    from pfs_drake.campaign.spec import load_campaign
    from pfs_drake.scenario import ScenarioError

    def bad(message: str) -> int:
        print(f"pfs-drake campaign: error: {message}", file=sys.stderr)
        return 2

    try:
        spec = load_campaign(args.spec)
    except ScenarioError as e:
        return bad(str(e))
    if args.workers is not None and args.workers < 1:
        return bad(f"--workers must be >= 1, got {args.workers}")
    if args.dask_local is not None and args.dask_local < 1:
        return bad(f"--dask-local must be >= 1, got {args.dask_local}")
    out = args.out
    if not out:
        return bad("--out must name a folder")
    if os.path.exists(out) and not os.path.isdir(out):
        return bad(f"--out {out} exists and is not a folder")
    workers = args.workers or os.cpu_count() or 1
    try:
        result = runner.run_campaign(
            spec,
            out,
            workers=workers,
            dask_address=args.dask,
            dask_local=args.dask_local,
            keep_runs=args.keep_runs,
            resume=args.resume,
        )
    except runner.CampaignSetupError as e:
        return bad(str(e))
    except runner.WorkerPoolError as e:
        print(f"pfs-drake campaign: error: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        rows = runner.read_results(os.path.join(out, "results.csv"))
        print(
            f"\npfs-drake campaign: interrupted; {out}/results.csv holds {len(rows)} "
            "rows of finished scenarios; rerun with --resume to complete it",
            file=sys.stderr,
        )
        return 130
    rows = result["rows"]
    summary = report.write_summary(out, rows, spec)
    figures = report.write_figures(out, rows, spec, traces=result.get("traces"))
    print(report.summary_markdown(summary).split("\n## Nominal")[0].strip())
    print(
        f"wrote {out}/results.csv ({len(rows)} rows), summary.json, summary.md, "
        f"figures/ ({', '.join(figures)})" + (", runs/" if args.keep_runs else "")
    )
    return 0


# A simulation per evaluation (~0.5-2 s each): 100,000 is a day on 2 cores.
MAX_FALSIFY_BUDGET = 100_000


def cmd_falsify(args) -> int:
    """`pfs-drake falsify`: the worst obstacle of a family for one controller
    (DIR/falsify.json, DIR/worst.yaml that `pfs-drake simulate` reruns,
    DIR/history.csv)."""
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
            f.write(dump_scenario(result.scenario))
        with open(out.path("history.csv"), "w", newline="", encoding="utf-8") as f:
            w = csv.writer(f)
            w.writerow(["evaluation", "robustness"])
            w.writerows((k, repr(rho)) for k, rho in result.history)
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
    print(f"wrote {args.out}/falsify.json, worst.yaml, history.csv")
    return 0


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line on stderr (exit 2),
    as every other error of the command: the usage is one `--help` away."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the `pfs-drake` command and its subcommands."""
    parser = OneLineParser(
        prog="pfs-drake",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--debug",
        action="store_true",
        help="print the Python traceback of an internal error (may also be "
        "given after the subcommand)",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser(
        "profile", help="off-line stage: skid bound, velocity band, nominal plan"
    )
    p.add_argument("scenario", help="scenario YAML file")
    p.add_argument("--out", required=True, help="output folder")
    p.set_defaults(func=cmd_profile)
    p = sub.add_parser(
        "simulate", help="simulate the PFS diagram (or the nominal baseline)"
    )
    p.add_argument("scenario", help="scenario YAML file")
    p.add_argument(
        "--controller",
        choices=CONTROLLER_NAMES,
        default="pfs",
        help="pfs: switch on the alarm; nominal: tracking law only (baseline); "
        "pfs_retime: pfs with resume: retime; stop_and_go: brake to rest on alarm; "
        "cbf_filter: tracking law through a control-barrier-function filter; "
        "st_planner: the predictive s-t speed planner (writes figures/st_planner)",
    )
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument(
        "--replay",
        action="store_true",
        help="also write replay.html: the run recorded with Meshcat, one "
        "self-contained file that plays offline in a browser",
    )
    p.add_argument(
        "--meshcat",
        action="store_true",
        help="serve the run live in Meshcat on a local port (URL printed); "
        "the diagram gets a Meshcat visualizer system",
    )
    p.add_argument(
        "--replay-rate",
        type=float,
        default=25.0,
        help="frames per second of replay.html and of the live view [Hz] "
        "(the live view publishes every whole number of control periods)",
    )
    p.add_argument(
        "--realtime-rate",
        type=float,
        default=1.0,
        help="with --meshcat: pace the simulation (1 = real time, 0 = flat out)",
    )
    p.add_argument(
        "--animate",
        action="store_true",
        help="also write figures/fig7.gif (Fig. 7 over time, with the "
        "distance and alarm traces)",
    )
    p.set_defaults(func=cmd_simulate)
    p = sub.add_parser(
        "replay",
        help="write RUN_DIR/replay.html from a simulate output folder "
        "(reads RUN_DIR/log.csv and RUN_DIR/scenario.yaml)",
    )
    p.add_argument("run_dir", help="output folder of pfs-drake simulate")
    p.add_argument("--rate", type=float, default=25.0, help="frames per second [Hz]")
    p.set_defaults(func=cmd_replay)
    p = sub.add_parser(
        "verify",
        help="check the paper's Lyapunov claims numerically "
        "(exit 0: all hold, 1: one fails, 2: bad input)",
    )
    p.add_argument("scenario", help="scenario YAML file")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument(
        "--map-time",
        type=float,
        default=None,
        help="time of the frozen obstacle pose for the decrease maps [s] "
        "(default: the alarming tick nearest the obstacle)",
    )
    p.add_argument(
        "--chatter-rate",
        type=float,
        default=5.0,
        help="more mode switches than this in any 1 s window is chattering [1/s]",
    )
    p.add_argument(
        "--stationary-duration",
        type=float,
        default=40.0,
        help="length of the stationary-obstacle runs [s]",
    )
    p.add_argument(
        "--strict",
        action="store_true",
        help="also fail when the derived decrease conditions do not cover "
        "every alarming state of the run",
    )
    p.set_defaults(func=cmd_verify)
    p = sub.add_parser(
        "campaign",
        help="generated scenario families x controllers, with the optimal "
        "reference (results.csv, summary.json, summary.md, figures/)",
    )
    p.add_argument("spec", help="campaign spec YAML file")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        help="local worker processes (default: the number of cores; 1 runs "
        "in this process)",
    )
    where = p.add_mutually_exclusive_group()
    where.add_argument(
        "--dask", metavar="ADDRESS", help="submit to this Dask scheduler"
    )
    where.add_argument(
        "--dask-local",
        type=int,
        metavar="N",
        help="start a Dask LocalCluster of N single-threaded workers",
    )
    p.add_argument(
        "--keep-runs",
        action="store_true",
        help="write each scenario file and its runs' log.csv/summary.json "
        "under DIR/runs/",
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="keep the rows already in DIR/results.csv and run the rest",
    )
    p.set_defaults(func=cmd_campaign)
    p = sub.add_parser(
        "falsify",
        help="search a family's declared obstacle envelope for the smallest STL "
        "robustness of 'always d >= safety_distance' (differential evolution)",
    )
    p.add_argument("spec", help="campaign spec YAML file (families, base scenario)")
    p.add_argument("--controller", required=True, help="controller to falsify")
    p.add_argument(
        "--budget", type=int, required=True, help="at most this many simulations"
    )
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument(
        "--family", default=None, help="family to search (default: the first)"
    )
    p.add_argument(
        "--scenario",
        type=int,
        default=0,
        help="which generated scenario of the family gives the path and plan",
    )
    p.add_argument(
        "--seed", type=int, default=None, help="optimiser seed (default: spec seed)"
    )
    p.set_defaults(func=cmd_falsify)
    return parser


def _one_line(text: str) -> str:
    """`text` on one line (multi-line messages joined with "; ")."""
    return "; ".join(line.strip() for line in str(text).splitlines() if line.strip())


def main(argv=None) -> int:
    """Entry point of the `pfs-drake` console script; returns the exit code.

    Every failure ends here as one line on stderr: bad input (a
    `ScenarioError` naming the field, or an unusable `--out`) is exit 2 and
    is detected before any work; anything else is an internal error, exit 1,
    with the traceback printed only under `--debug`. Nothing is written to
    `--out` unless the command succeeds (`OutputDir`).
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    # `--debug` anywhere on the line (argparse would accept it only before
    # the subcommand).
    debug = "--debug" in argv
    argv = [a for a in argv if a != "--debug"]
    args = build_parser().parse_args(argv)
    prefix = f"pfs-drake {args.command}"
    from pfs_drake.scenario import ScenarioError

    try:
        if getattr(args, "out", None) is not None:
            check_output_dir(args.out)
        return args.func(args)
    except (ScenarioError, BadOutput) as e:
        print(f"{prefix}: error: {_one_line(e)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{prefix}: interrupted", file=sys.stderr)
        return 130
    except Exception as e:  # every other failure is internal
        if debug:
            traceback.print_exc()
        hint = "" if debug else " (rerun with --debug for the traceback)"
        print(
            f"{prefix}: internal error: {type(e).__name__}: {_one_line(e)}{hint}",
            file=sys.stderr,
        )
        return 1


if __name__ == "__main__":
    sys.exit(main())


def console_main() -> None:
    """Console-script wrapper: exit with `main`'s code."""
    sys.exit(main())
