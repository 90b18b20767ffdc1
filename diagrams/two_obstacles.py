"""The case study with a second obstacle, crossing the path later.

The paper's obstacle is kept; a second 0.28 m box crosses the path at right
angles, at 0.5 m/s, so that it would reach the path where the nominal plan
puts the robot at t_c = 9 s. The diagram is the same `MakePfsDiagram` with two
estimator chains and two alarm-classifier inputs; `case_study.run` builds,
simulates and plots it.

    python diagrams/two_obstacles.py --out out/diagrams/two_obstacles
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np
from case_study import SCENARIO, run

from pfs_drake.scenario import (
    ObstacleConfig,
    Scenario,
    check_scenario,
    load_scenario,
    plan_offline,
)

T_CROSS = 9.0  # when the second obstacle reaches the path [s]
SPEED = 0.5  # its speed [m/s], perpendicular to the path


def with_second_obstacle(scenario: Scenario) -> Scenario:
    """`scenario` plus a box that reaches the robot's nominal position at
    T_CROSS [s], coming from the left of the path at SPEED [m/s]."""
    offline = plan_offline(scenario)
    s_c = float(offline.nominal.s_n(T_CROSS))
    crossing = offline.path.position(np.array([s_c]))[0, :2]
    heading = float(offline.path.heading(np.array([s_c]))[0])
    left = np.array([-np.sin(heading), np.cos(heading)])
    start = crossing + left * SPEED * T_CROSS
    second = ObstacleConfig(
        name="second",
        footprint=[[-0.14, -0.14], [0.14, -0.14], [0.14, 0.14], [-0.14, 0.14]],
        position=start.tolist(),
        velocity=(-SPEED * left).tolist(),
    )
    out = dataclasses.replace(
        scenario,
        name=f"{scenario.name}+second",
        obstacles=[*scenario.obstacles, second],
    )
    check_scenario(out)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--scenario", default=str(SCENARIO), help="base scenario YAML")
    parser.add_argument("--controller", default="pfs", help="a registered controller")
    parser.add_argument(
        "--out", default="out/diagrams/two_obstacles", help="output folder"
    )
    args = parser.parse_args()
    scenario = with_second_obstacle(load_scenario(args.scenario))
    result = run(scenario=scenario, out_dir=args.out, controller=args.controller)
    print(
        f"arrived={result['arrived']} at {result['final_time']:.3f} s, "
        f"min distance {result['min_distance']:.3f} m; wrote {args.out}/run.png"
    )


if __name__ == "__main__":
    main()
