"""Benchmark: per-tick cost of the alarm classifier (issue 3).

In one run, on the case-study path and obstacle footprints, median of many
calls of `AlarmClassifier.evaluate` (alarm + distance + derivatives for every
obstacle) for:
  * the fast path (closed forms),
  * the program path (the paper's LPs and the distance QP, built once, updated),
  * the program path rebuilt every tick (new `AlarmLp` and `DistanceProgram`),
with 1 and 4 obstacles, so that the per-obstacle cost (slope) is separated from
the per-tick robot-pose cost (intercept). Also the cost of evaluating the
`obstacles` output port of the LeafSystem (Drake overhead included).
"""

import argparse
import json
import os
import statistics
import time

import numpy as np

from pfs_drake.prediction.classifier import AlarmClassifier, AlarmParams
from pfs_drake.scenario import (
    build_obstacle_polygon,
    build_path,
    build_robot,
    load_scenario,
)

HERE = os.path.dirname(os.path.abspath(__file__))
CASE_STUDY = os.path.join(HERE, "..", "diagrams", "scenarios", "kyriakopoulos1993.yaml")


def _median_us(fn, calls: int, repeats: int) -> float:
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(calls):
            fn()
        samples.append((time.perf_counter() - start) / calls * 1e6)
    return statistics.median(samples)


def run(*, calls: int = 300, repeats: int = 9, out_dir: str | None = None) -> dict:
    """Medians in microseconds per tick; see the module docstring."""
    sc = load_scenario(CASE_STUDY)
    path, robot = build_path(sc.path), build_robot(sc.robot)
    square = build_obstacle_polygon(sc.obstacles[0])
    rng = np.random.default_rng(1)
    states = [(float(s), 1.5) for s in rng.uniform(1.0, path.length - 1.0, 64)]
    estimates = [
        [float(x), float(y), 0.1, -0.1, 0, 0, 0.0, 0.0]
        for x, y in rng.uniform([2, 2], [10, 7], (4, 2))
    ]
    result = {}
    for n in (1, 4):
        for method in ("closed_form", "program"):
            dut = AlarmClassifier(
                path, robot.footprint_polygon, [square] * n, AlarmParams(method=method)
            )
            k = iter(range(10**9))

            def tick():
                s, v = states[next(k) % 64]
                dut.evaluate(s, v, estimates[:n])

            result[f"{method}_{n}"] = _median_us(tick, calls, repeats)

        def rebuilt():
            # What a naive controller would do: new programs every tick.
            dut = AlarmClassifier(
                path,
                robot.footprint_polygon,
                [square] * n,
                AlarmParams(method="program"),
            )
            dut.evaluate(*states[0], estimates[:n])

        result[f"rebuilt_{n}"] = _median_us(rebuilt, max(calls // 10, 10), repeats)
    for method in ("closed_form", "program", "rebuilt"):
        result[f"{method}_per_obstacle_us"] = (
            result[f"{method}_4"] - result[f"{method}_1"]
        ) / 3
        result[f"{method}_per_tick_overhead_us"] = (
            result[f"{method}_1"] - result[f"{method}_per_obstacle_us"]
        )
    dut = AlarmClassifier(path, robot.footprint_polygon, [square], AlarmParams())
    context = dut.CreateDefaultContext()
    dut.GetInputPort("obstacle_0").FixValue(context, estimates[0])
    port = dut.GetOutputPort("obstacles")
    state_port = dut.GetInputPort("state")
    k = iter(range(10**9))

    def port_eval():
        state_port.FixValue(context, states[next(k) % 64])
        port.Eval(context)

    result["leafsystem_eval_1_us"] = _median_us(port_eval, calls, repeats)
    result["speedup_vs_rebuilt_1"] = result["rebuilt_1"] / result["closed_form_1"]
    result["speedup_vs_program_1"] = result["program_1"] / result["closed_form_1"]
    if out_dir:
        os.makedirs(out_dir, exist_ok=True)
        with open(os.path.join(out_dir, "bench_alarm_classifier.json"), "w") as f:
            json.dump(result, f, indent=2)
    return result


def main():
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--calls", type=int, default=300)
    parser.add_argument("--repeats", type=int, default=9)
    parser.add_argument("--out", default="out/bench")
    args = parser.parse_args()
    r = run(calls=args.calls, repeats=args.repeats, out_dir=args.out)
    print(
        "alarm classifier per tick, median [us]   1 obstacle   4 obstacles"
        "   per obstacle"
    )
    for method in ("closed_form", "program", "rebuilt"):
        print(
            f"  {method:12s}                          {r[method + '_1']:9.1f}   "
            f"{r[method + '_4']:11.1f}   {r[method + '_per_obstacle_us']:12.1f}"
        )
    print(
        "  per-tick robot pose overhead (fast path): "
        f"{r['closed_form_per_tick_overhead_us']:.1f} us"
    )
    print(f"  LeafSystem output Eval, 1 obstacle: {r['leafsystem_eval_1_us']:.1f} us")
    print(
        f"  fast path vs rebuilt programs: {r['speedup_vs_rebuilt_1']:.1f}x; "
        f"vs built-once programs: {r['speedup_vs_program_1']:.1f}x"
    )


if __name__ == "__main__":
    main()
