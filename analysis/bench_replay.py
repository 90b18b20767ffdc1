"""Benchmark: what seeing a run costs, against the simulation itself.

On the case study, in one run: the simulation (`simulate`, the baseline), the
Meshcat recording saved as replay.html (`write_replay`), the s-t graph's data
and figure (`st_graph_data`, `write_st_graph`), the simulation with the live
visualizer in the diagram (`--meshcat`, flat out), and, with `--gif`, the
animation (`write_fig7_gif`, once: it is slow). Medians over `--repeats`
runs and their ratios to the simulation; writes out/bench/replay.json.
"""

import json
import os
import statistics
import sys
import tempfile
import time

from pfs_drake.app import replay, st_graph
from pfs_drake.scenario import (
    build_obstacle_polygon,
    build_path,
    build_robot,
    load_scenario,
    plan_offline,
)
from pfs_drake.sim.meshcat_view import start_meshcat
from pfs_drake.sim.simulate import simulate

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import _baseline  # noqa: E402

CASE_STUDY = os.path.join(HERE, "..", "diagrams", "scenarios", "kyriakopoulos1993.yaml")


def _median(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def run(*, scenario=CASE_STUDY, repeats=3, gif=False, out_dir=None) -> dict:
    sc = load_scenario(scenario)
    offline = plan_offline(sc)
    result = simulate(sc, offline=offline)
    cols, log = result.columns, result.log
    path = build_path(sc.path)
    robot = build_robot(sc.robot).footprint_polygon
    polygons = [build_obstacle_polygon(o) for o in sc.obstacles]
    # The written files are only timed and measured: removed at the end,
    # whatever happens.
    with tempfile.TemporaryDirectory(prefix="bench-replay-") as tmp:
        meshcat = start_meshcat()
        out = {
            "repeats": repeats,
            "simulate_s": _median(lambda: simulate(sc, offline=offline), repeats),
            "simulate_with_meshcat_s": _median(
                lambda: simulate(sc, offline=offline, meshcat=meshcat), repeats
            ),
            "replay_html_s": _median(
                lambda: replay.write_replay(os.path.join(tmp, "r.html"), sc, cols, log),
                repeats,
            ),
            "st_data_s": _median(
                lambda: st_graph.st_graph_data(
                    cols, log, path, robot, polygons, sc.controller.mu_alarm
                ),
                repeats,
            ),
            "st_figure_s": _median(
                lambda: st_graph.write_st_graph(tmp, sc, cols, log, "bench"), repeats
            ),
            "replay_html_bytes": os.path.getsize(os.path.join(tmp, "r.html")),
        }
        if gif:
            from pfs_drake.app.animation import write_fig7_gif

            gif_file = os.path.join(tmp, "fig7.gif")
            out["gif_s"] = _median(
                lambda: write_fig7_gif(gif_file, sc, cols, log, "bench"), 1
            )
            out["gif_bytes"] = os.path.getsize(gif_file)
    base = out["simulate_s"]
    for key in [k for k in out if k.endswith("_s")]:
        out[key.replace("_s", "_ratio_to_simulate")] = out[key] / base
    if out_dir:
        os.makedirs(out_dir, exist_ok=True)
        with open(os.path.join(out_dir, "replay.json"), "w") as f:
            json.dump(out, f, indent=2)
    return out


# The page `--markdown` writes, and `--quick`'s settings.
TITLE = "Benchmark: replay, s-t graph, visualizer and GIF"
QUICK = {"repeats": 1}


def main(argv=None):
    parser = _baseline.OneLineParser(description=__doc__)
    parser.add_argument("--scenario", default=CASE_STUDY)
    parser.add_argument("--repeats", type=_baseline.positive_int, default=3)
    parser.add_argument("--gif", action="store_true", help="also time the GIF")
    parser.add_argument("--out", default=_baseline.OUT)
    _baseline.add_report_arguments(parser)
    args = _baseline.parse(parser, argv, QUICK)
    with _baseline.report(args, "bench_replay", TITLE):
        res = run(
            scenario=args.scenario, repeats=args.repeats, gif=args.gif, out_dir=args.out
        )
        for key, value in res.items():
            print(
                f"{key}: {value:.4g}" if isinstance(value, float) else f"{key}: {value}"
            )


if __name__ == "__main__":
    main()
