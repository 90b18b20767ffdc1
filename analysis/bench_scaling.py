"""Benchmark: the cost of each obstacle, pfs and st_planner (issue 22).

The case study (diagrams/scenarios/kyriakopoulos1993.yaml, allocation none)
plus N - 1 extra 0.28 m boxes moving near the path, for N in 1, 5, 10, 20,
50: box k starts beside the path at a uniformly drawn arc length, 0.8 to
2.5 m to either side, and drifts at up to 0.12 m/s in a uniformly drawn
direction (`numpy.random.default_rng(SEED)`, the same boxes for every N: the
scene of N + 1 obstacles is the scene of N plus one). A box may cross the
path, so the simulated time grows with N (the robot waits or detours).

Per N and controller: the wall time of `Simulator.Initialize` + `AdvanceTo`
(`summary.json`'s `sim_wall_time_s`), the simulated time, the real-time
factor, and the wall time per control tick; the marginal cost of an obstacle
is the least-squares slope of the wall time per tick against N [us per
obstacle per tick]; and the process CPU time of the whole `simulate` call
(diagram built, run, log; time.process_time) with its slope per tick, the
figure to compare at high load. "before" is the same measurement of commit `--before`
(by default the code before this work), run alternately with "now" round by
round (`_baseline.interleaved`) so that the load of other processes falls on
both; each figure is the median over rounds and repeats. Targets (issue 22):
slope pfs <= 10 us, st_planner <= 20 us; 50 obstacles pfs >= 20x real time,
st_planner >= 10x.

    python analysis/bench_scaling.py [--rounds 3] [--repeats 2] [--before REV]
        [--no-before] [--quick] [--markdown docs/results/bench_scaling.md]
        [--controllers pfs,st_planner]

`--quick`: N in 1, 10 (or `--counts`), one round of one repeat and no
"before" tree (a smoke run).
`--profile N`: instead, cProfile one run of N obstacles per controller in
this tree and print the top functions by internal and cumulative time.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import statistics
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

import _baseline  # noqa: E402

SCENARIO = os.path.join("diagrams", "scenarios", "kyriakopoulos1993.yaml")
CONTROLLERS = ("pfs", "st_planner")
COUNTS = (1, 5, 10, 20, 50)
QUICK_COUNTS = (1, 10)
SEED = 22
# The commit this work started from (main with worker recycling and the
# trajectory obstacles): "before" of the same-run comparison.
BEFORE = "537607b"
TARGET_SLOPE_US = {"pfs": 10.0, "st_planner": 20.0}
TARGET_RTF_50 = {"pfs": 20.0, "st_planner": 10.0}


def extra_boxes(path, template, count: int, seed: int = SEED) -> list:
    """`count` ObstacleConfig boxes beside `path` (see the module docstring);
    `template` is the case study's obstacle (footprint, name)."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(count):
        s = rng.uniform(0.15, 0.95) * path.length
        side = rng.choice([-1.0, 1.0])
        offset = side * rng.uniform(0.8, 2.5)
        speed = rng.uniform(0.0, 0.12)
        heading = rng.uniform(0.0, 2.0 * np.pi)
        p = path.position(s)[:2]
        t = path.derivative(s)[:2]
        normal = np.array([-t[1], t[0]]) / np.linalg.norm(t[:2])
        centre = p + offset * normal
        out.append(
            dataclasses.replace(
                template,
                name=f"box_{k}",
                position=[float(centre[0]), float(centre[1])],
                velocity=[speed * np.cos(heading), speed * np.sin(heading)],
                acceleration=[0.0, 0.0],
            )
        )
    return out


def scene(base, offline, n: int):
    """The case study with allocation none and n obstacles in all."""
    extras = extra_boxes(offline.path, base.obstacles[0], n - 1)
    return dataclasses.replace(
        base,
        obstacles=[base.obstacles[0], *extras],
        controller=dataclasses.replace(base.controller, allocation_formulation="none"),
    )


def _controllers(text: str) -> list[str]:
    """argparse type: controllers "pfs,st_planner", each of `CONTROLLERS`."""
    values = [c.strip() for c in text.split(",")]
    unknown = [c for c in values if c not in CONTROLLERS]
    if unknown or len(set(values)) != len(values):
        raise argparse.ArgumentTypeError(
            f"expected distinct names of {list(CONTROLLERS)}, got {text!r}"
        )
    return [c for c in CONTROLLERS if c in values]


def _counts(text: str) -> list[int]:
    """argparse type: obstacle counts "1,5,10", each >= 1, no repeats."""
    values = [_baseline.positive_int(c.strip()) for c in text.split(",")]
    if len(set(values)) != len(values):
        raise argparse.ArgumentTypeError(f"repeated count in {text!r}")
    return sorted(values)


def _setup():
    try:
        from pfs_drake.scenario import plan_offline
    except ImportError:  # a tree before the build layer (_baseline.py)
        from pfs_drake.offline.plan import plan_offline
    from pfs_drake.scenario import load_scenario

    base = load_scenario(SCENARIO)
    base = dataclasses.replace(
        base,
        controller=dataclasses.replace(base.controller, allocation_formulation="none"),
    )
    return base, plan_offline(base)


def worker(counts, repeats: int, controllers=CONTROLLERS) -> dict:
    """One round in the current tree: {controller/N: run figures}."""
    from pfs_drake.sim.simulate import simulate

    base, offline = _setup()
    out = {"runs": {}, "failed": {}, "period": base.controller.period}
    for n in counts:
        scenario = scene(base, offline, n)
        for controller in controllers:
            walls, cpus = [], []
            try:
                for _ in range(repeats):
                    cpu = time.process_time()
                    result = simulate(scenario, controller=controller, offline=offline)
                    cpus.append(time.process_time() - cpu)
                    walls.append(result.summary["sim_wall_time_s"])
            except Exception as error:  # a controller's failure is a result
                out["failed"][f"{controller}/{n}"] = f"{type(error).__name__}: {error}"
                continue
            out["runs"][f"{controller}/{n}"] = {
                "final_time": result.summary["final_time"],
                "ticks": len(result.log),
                "sim_wall_s": walls,
                "sim_cpu_s": cpus,
                "outcome": result.summary.get("outcome"),
            }
    return out


def slope_us(points: list[tuple[int, float]]) -> float | None:
    """Least-squares slope [us] of (N, wall per tick [s]) points."""
    if len({n for n, _ in points}) < 2:
        return None
    n, w = np.array(points, dtype=float).T
    return float(np.polyfit(n, w, 1)[0] * 1e6)


def summarize(rounds: list[dict], counts, controllers=CONTROLLERS) -> dict:
    """Medians over rounds and repeats; slopes per controller."""
    runs, slopes, cpu_slopes = {}, {}, {}
    for controller in controllers:
        points, cpu_points = [], []
        for n in counts:
            key = f"{controller}/{n}"
            if key not in rounds[0]["runs"]:
                continue
            walls = [w for r in rounds for w in r["runs"][key]["sim_wall_s"]]
            first = rounds[0]["runs"][key]
            wall = statistics.median(walls)
            runs[key] = {
                "final_time_s": first["final_time"],
                "ticks": first["ticks"],
                "wall_median_s": wall,
                "real_time_factor": first["final_time"] / wall,
                "wall_per_tick_us": wall / first["ticks"] * 1e6,
                "outcome": first["outcome"],
            }
            points.append((n, wall / first["ticks"]))
            cpus = [c for r in rounds for c in r["runs"][key]["sim_cpu_s"]]
            runs[key]["cpu_median_s"] = cpu = statistics.median(cpus)
            cpu_points.append((n, cpu / first["ticks"]))
        slopes[controller] = slope_us(points)
        cpu_slopes[controller] = slope_us(cpu_points)
    return {
        "runs": runs,
        "slope_us": slopes,
        "cpu_slope_us": cpu_slopes,
        "failed": rounds[0]["failed"],
    }


def _rows(
    now: dict, before: dict | None, counts, controllers=CONTROLLERS
) -> list[tuple]:
    rows = []
    for controller in controllers:
        for n in counts:
            key = f"{controller}/{n}"
            run = now["runs"].get(key)
            if run is None:
                continue
            other = before["runs"].get(key) if before else None

            def cell(r):
                return (
                    f"{r['wall_median_s']:.2f} s / {r['final_time_s']:.1f} s "
                    f"({r['real_time_factor']:.1f}x)"
                )

            target = (
                f">= {TARGET_RTF_50[controller]:g}x"
                if n == 50 and controller in TARGET_RTF_50
                else ""
            )
            rows.append(
                (
                    f"{controller}, {n} obstacles: wall / simulated",
                    cell(run),
                    cell(other) if other else "-",
                    target,
                )
            )
            rows.append(
                (
                    f"{controller}, {n} obstacles: process CPU of the run",
                    f"{run['cpu_median_s']:.2f} s",
                    f"{other['cpu_median_s']:.2f} s" if other else "-",
                    "",
                )
            )
        for field, label in (("cpu_slope_us", " (CPU)"), ("slope_us", "")):
            s_now = now[field][controller]
            s_before = before[field][controller] if before else None
            rows.append(
                (
                    f"{controller}: per obstacle per tick{label}",
                    f"{s_now:.1f} us" if s_now is not None else "-",
                    f"{s_before:.1f} us" if s_before is not None else "-",
                    f"<= {TARGET_SLOPE_US[controller]:g} us",
                )
            )
    return rows


def profile(n: int, top: int = 25) -> None:
    """cProfile one run of n obstacles per controller in this tree."""
    import cProfile
    import pstats

    from pfs_drake.sim.simulate import simulate

    base, offline = _setup()
    scenario = scene(base, offline, n)
    for controller in CONTROLLERS:
        profiler = cProfile.Profile()
        profiler.enable()
        result = simulate(scenario, controller=controller, offline=offline)
        profiler.disable()
        print(
            f"== {controller}, {n} obstacles: {len(result.log)} ticks, "
            f"{result.summary['final_time']:.2f} s simulated"
        )
        stats = pstats.Stats(profiler).strip_dirs()
        stats.sort_stats("tottime").print_stats(top)
        stats.sort_stats("cumulative").print_stats(top)


# The page `--markdown` writes, and `--quick`'s settings (make bench-quick).
TITLE = "Benchmark: scaling with the number of obstacles"
QUICK = {
    "rounds": 1,
    "repeats": 1,
    "counts": list(QUICK_COUNTS),
    "no_before": True,
}


def main(argv=None) -> int:
    parser = _baseline.OneLineParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=_baseline.positive_int, default=2)
    parser.add_argument("--profile", type=_baseline.positive_int, metavar="N")
    parser.add_argument(
        "--counts",
        type=_counts,
        help="comma-separated obstacle counts (default 1,5,10,20,50)",
    )
    parser.add_argument(
        "--controllers",
        type=_controllers,
        default=list(CONTROLLERS),
        help="comma-separated controllers (default pfs,st_planner)",
    )
    _baseline.add_arguments(parser)
    parser.set_defaults(before=BEFORE)
    args = _baseline.parse(parser, argv, QUICK)
    if args.profile:
        profile(args.profile)
        return 0
    if args.measure:
        print(json.dumps(worker(args.counts, args.repeats, args.controllers)))
        return 0
    if args.markdown:  # fail on a bad path before the work
        folder = os.path.dirname(os.path.abspath(args.markdown))
        if not os.path.isdir(folder):
            _baseline.fail(f"--markdown {args.markdown}: no folder {folder}")
    with _baseline.report(args, "bench_scaling", TITLE):
        return _report(args)


def _report(args) -> int:
    counts = args.counts or list(COUNTS)
    trees = _baseline.trees(args)
    load_start = _baseline.load_average()
    controllers = args.controllers
    child = ["--repeats", str(args.repeats), "--counts", ",".join(map(str, counts))]
    child += ["--controllers", ",".join(controllers)]
    raw = _baseline.interleaved(trees, os.path.abspath(__file__), child, args.rounds)
    result = {name: summarize(r, counts, controllers) for name, r in raw.items()}
    result["load"] = f"{load_start} at start, {_baseline.load_average()} at end"
    result["before_commit"] = None if args.no_before else args.before
    now, before = result["now"], result.get("before")
    rows = _rows(now, before, counts, controllers)
    header = (
        f"case study + N - 1 boxes (seed {SEED}), allocation none; medians of "
        f"{args.rounds} rounds x {args.repeats} repeats, {_baseline.sides(args)}; "
        f"{result['load']}"
    )
    print(header)
    print(_baseline.table(rows))
    for side in ("now", "before"):
        for key, error in result.get(side, {}).get("failed", {}).items():
            print(f"{side}, {key}: the simulation failed ({error})")
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "bench_scaling.json"), "w") as f:
        json.dump(result, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
