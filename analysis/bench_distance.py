"""Timing of the distance kernels of pfs_drake.prediction.distance (spec 2.4).

Reports the median time per call (timeit, microseconds) of the closed-form
fast path `polygon_distance` on quadrilaterals (apart and overlapping), of
`distance_derivatives`, of the two separating-axis implementations at several
polygon sizes (the basis of `_NUMPY_SAT_MIN_PAIRS`), and of the reference
`DistanceProgram` for the three norms. The per-obstacle per-tick budget of
the alarm classifier (alarm + distance + derivatives) is 30 us.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import timeit
from pathlib import Path

import numpy as np

from pfs_drake.model.geometry import ConvexPolygon
from pfs_drake.prediction.distance import (
    DistanceProgram,
    _sat_numpy,
    _sat_python,
    distance_derivatives,
    polygon_distance,
)

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _baseline  # noqa: E402


def _median_us(function, number: int, repeat: int = 7) -> float:
    times = timeit.repeat(function, number=number, repeat=repeat)
    return float(np.median(times) / number * 1e6)


def _regular(n: int, radius: float) -> ConvexPolygon:
    angles = 2 * np.pi * np.arange(n) / n
    points = radius * np.column_stack([np.cos(angles), np.sin(angles)])
    return ConvexPolygon.from_vertices(points)


def run(*, number: int = 5000, out_dir: Path | None = None) -> dict:
    """Measure; return {name: microseconds per call}; write JSON to out_dir."""
    robot = ConvexPolygon.from_box(1.0, 0.6).posed(0.3, [0.1, 0.2])
    apart = ConvexPolygon.from_box(0.8, 0.8).posed(-0.5, [2.0, 1.0])
    overlapping = ConvexPolygon.from_box(0.8, 0.8).posed(-0.5, [0.5, 0.3])
    result = polygon_distance(robot, apart)
    timings = {
        "polygon_distance_4x4_apart": _median_us(
            lambda: polygon_distance(robot, apart), number
        ),
        "polygon_distance_4x4_overlapping": _median_us(
            lambda: polygon_distance(robot, overlapping), number
        ),
        "distance_derivatives": _median_us(
            lambda: distance_derivatives(
                result,
                path_point=(0.1, 0.2),
                path_tangent=(0.955, 0.296),
                yaw_per_length=0.25,
                obstacle_velocity=(0.3, -0.1),
                obstacle_yaw_rate=0.2,
                obstacle_center=(2.0, 1.0),
            ),
            number,
        ),
    }
    for n in (4, 6, 8, 12):
        p = _regular(n, 0.5)
        q = _regular(n, 0.5).posed(0.1, [2.0, 0.5])
        args = (p.A.tolist(), p.b.tolist(), p.vertices.tolist(),
                q.A.tolist(), q.b.tolist(), q.vertices.tolist())  # fmt: skip
        timings[f"sat_python_{n}x{n}"] = _median_us(lambda: _sat_python(*args), number)
        timings[f"sat_numpy_{n}x{n}"] = _median_us(lambda: _sat_numpy(p, q), number)
        timings[f"polygon_distance_{n}x{n}"] = _median_us(
            lambda: polygon_distance(p, q), number
        )
    for norm in (2, 1, np.inf):
        program = DistanceProgram(4, 4, norm)
        timings[f"DistanceProgram_norm_{norm}"] = _median_us(
            lambda: program.Solve(robot, apart), max(number // 100, 5), repeat=3
        )
    if out_dir is not None:
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / "bench_distance.json").write_text(json.dumps(timings, indent=2))
    return timings


# The page `--markdown` writes, and `--quick`'s settings.
TITLE = "Benchmark: the distance and its derivatives"
QUICK = {"number": 500}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--number", type=int, default=5000, help="calls per timing")
    parser.add_argument("--out-dir", type=Path, default=None, help="write JSON here")
    _baseline.add_report_arguments(parser)
    args = _baseline.parse(parser, argv, QUICK)
    with _baseline.report(args, "bench_distance", TITLE):
        for name, us in run(number=args.number, out_dir=args.out_dir).items():
            print(f"{name:40s} {us:10.2f} us")


if __name__ == "__main__":
    main()
