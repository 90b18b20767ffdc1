"""Time the alarm function: closed form vs the pydrake LPs (spec section 3.1).

Per-obstacle budget of the alarm classifier: 30 us for alarm + distance. Each
figure is the median over `repeat` timeit runs of `number` calls, in microseconds
per call, for random 4-vertex footprints (boxes) with non-parallel velocities.
"""

import argparse
import os
import sys
import timeit

import numpy as np

from pfs_drake.model.geometry import ConvexPolygon
from pfs_drake.prediction.alarm_function import (
    AlarmLp,
    AlarmMode,
    alarm,
    collision_interval,
    swept_maxima,
)

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _baseline  # noqa: E402


def _case(rng):
    robot = ConvexPolygon.from_box(*rng.uniform(0.5, 2.0, 2)).posed(
        rng.uniform(-3, 3), rng.uniform(-1, 1, 2)
    )
    obstacle = ConvexPolygon.from_box(*rng.uniform(0.5, 2.0, 2)).posed(
        rng.uniform(-3, 3), rng.uniform(-3, 3, 2)
    )
    angles = rng.uniform(-np.pi, np.pi, 2)
    vr = 1.2 * np.array([np.cos(angles[0]), np.sin(angles[0])])
    vo = 0.8 * np.array([np.cos(angles[1]), np.sin(angles[1])])
    return robot, vr, obstacle, vo


def _median_us(function, number: int, repeat: int) -> float:
    runs = timeit.repeat(function, number=number, repeat=repeat)
    return float(np.median(runs)) / number * 1e6


def run(*, number: int = 2000, repeat: int = 7, seed: int = 0) -> dict[str, float]:
    """Median microseconds per call of each evaluation, as a dict (also printed)."""
    rng = np.random.default_rng(seed)
    robot, vr, obstacle, vo = _case(rng)
    kw = dict(lambda_alarm=5.0, mu_alarm=5.0)
    args = (robot.A, robot.b, vr, obstacle.A, obstacle.b, vo)
    lp_number = max(number // 20, 10)
    timings = {
        "closed form swept_maxima": _median_us(
            lambda: swept_maxima(robot, vr, obstacle, vo), number, repeat
        ),
        "closed form collision_interval": _median_us(
            lambda: collision_interval(robot, vr, obstacle, vo), number, repeat
        ),
        "closed form alarm (paper)": _median_us(
            lambda: alarm(robot, vr, obstacle, vo, **kw), number, repeat
        ),
        "closed form alarm (time_consistent)": _median_us(
            lambda: alarm(
                robot, vr, obstacle, vo, mode=AlarmMode.TIME_CONSISTENT, **kw
            ),
            number,
            repeat,
        ),
    }
    for solver in ("clarabel", "clp"):
        lp = AlarmLp(4, 4, solver=solver)
        timings[f"{solver}: maxima (update + 2 solves)"] = _median_us(
            lambda: lp.maxima(*args), lp_number, repeat
        )
        timings[f"{solver}: per solve (maxima / 2)"] = (
            timings[f"{solver}: maxima (update + 2 solves)"] / 2
        )
        timings[f"{solver}: collision_interval (update + 2 solves)"] = _median_us(
            lambda: lp.collision_interval(*args), lp_number, repeat
        )
    for name, value in timings.items():
        print(f"{name:48s} {value:8.1f} us")
    return timings


# The page `--markdown` writes, and `--quick`'s settings.
TITLE = "Benchmark: the alarm function"
QUICK = {"number": 200, "repeat": 2}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--number", type=int, default=2000, help="calls per run")
    parser.add_argument("--repeat", type=int, default=7, help="timeit runs")
    parser.add_argument("--seed", type=int, default=0, help="random case seed")
    _baseline.add_report_arguments(parser)
    args = _baseline.parse(parser, argv, QUICK)
    with _baseline.report(args, "bench_alarm", TITLE):
        run(number=args.number, repeat=args.repeat, seed=args.seed)


if __name__ == "__main__":
    main()
