"""Gain sweep of the PFS case study: final time, minimum distance, and whether
the robot passes in front of or behind the obstacle, per gain setting.

"In front" means the robot crosses the obstacle's track before the obstacle's
centre crosses the path (the crossing point is where the obstacle's true
centre track meets the path); "behind" the other way round. Writes a CSV and
a JSON table and prints it.
"""

import argparse
import csv
import dataclasses
import itertools
import json
import os

import numpy as np

from pfs_drake.model.obstacle import ObstacleMotion
from pfs_drake.scenario import build_obstacle_motion, load_scenario, plan_offline
from pfs_drake.sim.simulate import simulate

HERE = os.path.dirname(os.path.abspath(__file__))
CASE_STUDY = os.path.join(HERE, "..", "diagrams", "scenarios", "kyriakopoulos1993.yaml")
COLUMNS = [
    "k_G",
    "K_p",
    "K_v",
    "D",
    "d_0",
    "c",
    "resume",
    "arrived",
    "final_time",
    "min_distance",
    "collided",
    "kept_safety_distance",
    "passes",
    "alarm_ticks",
    "saturated_ticks",
]


def crossing(offline, motion: ObstacleMotion, t_max: float):
    """(s_cross [m], t_obstacle [s]): where and when the obstacle's centre track
    crosses the path (closest approach of the centre to the path)."""
    s = np.linspace(0, offline.path.length, 1500)
    xy = offline.path.position(s)[:, :2]
    best = (np.inf, None, None)
    for t in np.linspace(0, t_max, 1500):
        c = motion.pose_at(t)[:2]
        dist = np.linalg.norm(xy - c, axis=1)
        i = int(np.argmin(dist))
        if dist[i] < best[0]:
            best = (dist[i], s[i], t)
    return best[1], best[2]


def passes(result, s_cross: float, t_obstacle: float) -> str:
    """'front' or 'behind' (see the module docstring)."""
    s, t = result.column("s"), result.column("t")
    if s.max() < s_cross:
        return "behind"
    t_robot = float(np.interp(s_cross, np.maximum.accumulate(s), t))
    return "front" if t_robot < t_obstacle else "behind"


def run(
    *, grid: dict, scenario: str = CASE_STUDY, out_dir: str | None = None
) -> list[dict]:
    """Simulate every combination of `grid` (name -> values of controller fields)."""
    base = load_scenario(scenario)
    offline = plan_offline(base)
    o = base.obstacles[0]
    motion = build_obstacle_motion(o)
    s_cross, t_obstacle = crossing(offline, motion, base.simulator.time_limit)
    names = list(grid)
    rows = []
    for values in itertools.product(*(grid[n] for n in names)):
        cfg = dataclasses.replace(base.controller, **dict(zip(names, values)))
        sc = dataclasses.replace(base, controller=cfg)
        try:
            result = simulate(sc, controller="pfs", offline=offline)
        except ValueError as e:  # e.g. c violating (61) for these K_p, K_v
            print(f"skipped {dict(zip(names, values))}: {e}")
            continue
        s = result.summary
        rows.append(
            {
                "k_G": cfg.k_G,
                "K_p": cfg.K_p,
                "K_v": cfg.K_v,
                "D": cfg.D,
                "d_0": cfg.d_0,
                "c": cfg.c,
                "resume": cfg.resume,
                "arrived": s["arrived"],
                "final_time": s["final_time"],
                "min_distance": s["min_distance"],
                "collided": s["collided"],
                "kept_safety_distance": s["kept_safety_distance"],
                "passes": passes(result, s_cross, t_obstacle),
                "alarm_ticks": s["alarm_ticks"],
                "saturated_ticks": s["saturated_ticks"],
            }
        )
        print(
            " ".join(
                f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}"
                for k, v in rows[-1].items()
            ),
            flush=True,
        )
    if out_dir:
        os.makedirs(out_dir, exist_ok=True)
        with open(os.path.join(out_dir, "gain_sweep.csv"), "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=COLUMNS)
            writer.writeheader()
            writer.writerows(rows)
        with open(os.path.join(out_dir, "gain_sweep.json"), "w") as f:
            json.dump(
                {"s_cross": s_cross, "t_obstacle_crossing": t_obstacle, "rows": rows},
                f,
                indent=2,
            )
    return rows


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--k-G", type=float, nargs="+", default=[50, 200, 800])
    parser.add_argument("--K-p", type=float, nargs="+", default=[5, 10, 20])
    parser.add_argument("--K-v", type=float, nargs="+", default=[10, 20, 40])
    parser.add_argument("--D", type=float, nargs="+", default=None)
    parser.add_argument("--d-0", type=float, nargs="+", default=None)
    parser.add_argument(
        "--resume", nargs="+", default=None, choices=["nominal", "retime"]
    )
    parser.add_argument("--out", default="out/gain_sweep")
    args = parser.parse_args()
    grid = {"k_G": args.k_G, "K_p": args.K_p, "K_v": args.K_v}
    if args.D:
        grid["D"] = args.D
    if args.d_0:
        grid["d_0"] = args.d_0
    if args.resume:
        grid["resume"] = args.resume
    run(grid=grid, out_dir=args.out)


if __name__ == "__main__":
    main()
