"""Benchmark: per-tick cost of the alarm classifier (issue 11, item 2).

On the case-study path and obstacle footprint, the median cost of
`AlarmClassifier.evaluate` (alarm + distance + derivatives for every obstacle)
with 1, 4 and 16 obstacles, for the fast path (closed forms) and, with 1 and
4 obstacles, for the paper's programs (LPs and distance QP, built once and
updated), the reference. A least-squares line through the fast path's three
points separates the per-obstacle cost (slope) from the fixed per-tick cost
(intercept: the robot pose plus, from 2 obstacles on where the fast path is
vectorised over obstacles, numpy's per-call overhead); the robot pose, which
the LeafSystem computes once per tick in a cache entry, is also timed alone.
Also the cost of evaluating the classifier's `obstacles` output port (Drake's
overhead included).

"before" is the same measurement of commit `_baseline.BASELINE`, alternating
with "now" round by round. Targets: <= 10 us per obstacle per tick and
<= 10 us per tick for the robot pose.

    python analysis/bench_alarm_classifier.py [--rounds 3] [--calls 300]
"""

from __future__ import annotations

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
COUNTS = (1, 4, 16)


def _median_us(fn, calls: int, repeats: int) -> float:
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(calls):
            fn()
        samples.append((time.perf_counter() - start) / calls * 1e6)
    return statistics.median(samples)


def worker(calls: int, repeats: int) -> dict:
    """Medians [us per tick] in the current tree."""
    from pfs_drake.prediction.classifier import AlarmClassifier, AlarmParams
    from pfs_drake.scenario import (
        build_obstacle_polygon,
        build_path,
        build_robot,
        load_scenario,
    )

    sc = load_scenario(SCENARIO)
    path, robot = build_path(sc.path), build_robot(sc.robot)
    square = build_obstacle_polygon(sc.obstacles[0])
    rng = np.random.default_rng(1)
    states = [(float(s), 1.5) for s in rng.uniform(1.0, path.length - 1.0, 64)]
    estimates = [
        [float(x), float(y), 0.1, -0.1, 0.0, 0.0, 0.0, 0.0]
        for x, y in rng.uniform([2, 2], [10, 7], (max(COUNTS), 2))
    ]
    out = {}
    for n in COUNTS:
        for method in ("closed_form", "program"):
            if method == "program" and n > 4:
                continue
            dut = AlarmClassifier(
                path, robot.footprint_polygon, [square] * n, AlarmParams(method=method)
            )
            k = iter(range(10**9))

            def tick(dut=dut, n=n, k=k):
                s, v = states[next(k) % 64]
                dut.evaluate(s, v, estimates[:n])

            reps = calls if method == "closed_form" else max(calls // 10, 10)
            out[f"{method}_{n}"] = _median_us(tick, reps, repeats)
    dut = AlarmClassifier(path, robot.footprint_polygon, [square], AlarmParams())
    k = iter(range(10**9))
    out["robot_pose"] = _median_us(
        lambda: dut.robot_pose(states[next(k) % 64][0]), calls, repeats
    )
    context = dut.CreateDefaultContext()
    dut.GetInputPort("obstacle_0").FixValue(context, estimates[0])
    port, state_port = dut.GetOutputPort("obstacles"), dut.GetInputPort("state")
    k = iter(range(10**9))

    def port_eval():
        state_port.FixValue(context, states[next(k) % 64])
        port.Eval(context)

    out["leafsystem_eval_1"] = _median_us(port_eval, calls, repeats)
    return out


def _fit(medians: dict) -> tuple[float, float]:
    """(per-tick intercept, per-obstacle slope) [us] of the fast path."""
    slope, intercept = np.polyfit(
        COUNTS, [medians[f"closed_form_{n}"] for n in COUNTS], 1
    )
    return float(intercept), float(slope)


# The page `--markdown` writes, and `--quick`'s settings (make bench-quick).
TITLE = "Benchmark: the alarm classifier"
QUICK = {"rounds": 1, "repeats": 1, "calls": 50, "no_before": True}


def main(argv=None) -> int:
    parser = _baseline.OneLineParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=_baseline.positive_int, default=300)
    parser.add_argument("--repeats", type=_baseline.positive_int, default=5)
    _baseline.add_arguments(parser)
    args = _baseline.parse(parser, argv, QUICK)
    if args.measure:
        print(json.dumps(worker(args.calls, args.repeats)))
        return 0
    with _baseline.report(args, "bench_alarm_classifier", TITLE):
        return _report(args)


def _report(args) -> int:
    """Measure (now, and before unless --no-before) and print the report."""
    trees = _baseline.trees(args)
    load_start = _baseline.load_average()
    raw = _baseline.interleaved(
        trees,
        os.path.abspath(__file__),
        ["--calls", str(args.calls), "--repeats", str(args.repeats)],
        args.rounds,
    )
    result = {
        name: {key: statistics.median([r[key] for r in rounds]) for key in rounds[0]}
        for name, rounds in raw.items()
    }
    for name in result:
        result[name]["pose_us"], result[name]["per_obstacle_us"] = _fit(result[name])
    result["load"] = f"{load_start} at start, {_baseline.load_average()} at end"
    result["before_commit"] = None if args.no_before else args.before
    now, before = result["now"], result.get("before")

    def row(figure, key, target):
        b = f"{before[key]:.1f} us" if before else "-"
        return (figure, f"{now[key]:.1f} us", b, target)

    rows = [
        row("fast path, per obstacle per tick (slope)", "per_obstacle_us", "<= 10"),
        row("fast path, per tick: fit intercept", "pose_us", "-"),
        row("robot pose (Path.point + posing), per tick", "robot_pose", "<= 10"),
    ]
    rows += [
        row(f"fast path, {n} obstacle(s), per tick", f"closed_form_{n}", "-")
        for n in COUNTS
    ]
    rows += [
        row(f"programs (reference), {n} obstacle(s)", f"program_{n}", "-")
        for n in (1, 4)
    ]
    rows.append(row("LeafSystem output Eval, 1 obstacle", "leafsystem_eval_1", "-"))
    print(
        f"alarm classifier, medians of {args.rounds} rounds ({_baseline.sides(args)})"
        f" of {args.repeats} x {args.calls} calls; "
        f"{result['load']}"
    )
    print(_baseline.table(rows))
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "bench_alarm_classifier.json"), "w") as f:
        json.dump(result, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
