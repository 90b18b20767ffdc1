"""The case study with the obstacle sensor silent for a while.

The sensor delivers nothing during `[t_start, t_end)` (the scenario's
`sensor.dropouts`); the estimator then predicts the obstacle with its
constant-acceleration model and its covariance grows until measurements
return. The default dropout, 2.5-4.0 s, covers the alarm's onset in the
case study (3.28 s). `case_study.run` builds, simulates and plots it.

    python diagrams/sensor_dropout.py --out out/diagrams/sensor_dropout
"""

from __future__ import annotations

import argparse
import dataclasses

from case_study import SCENARIO, run

from pfs_drake.scenario import Scenario, check_scenario, load_scenario


def with_dropout(scenario: Scenario, t_start: float, t_end: float) -> Scenario:
    """`scenario` whose sensor gives no measurement in [t_start, t_end) [s]."""
    sensor = dataclasses.replace(
        scenario.sensor, dropouts=[*scenario.sensor.dropouts, [t_start, t_end]]
    )
    out = dataclasses.replace(scenario, name=f"{scenario.name}+dropout", sensor=sensor)
    check_scenario(out)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--scenario", default=str(SCENARIO), help="base scenario YAML")
    parser.add_argument("--start", type=float, default=2.5, help="dropout start [s]")
    parser.add_argument("--end", type=float, default=4.0, help="dropout end [s]")
    parser.add_argument(
        "--out", default="out/diagrams/sensor_dropout", help="output folder"
    )
    args = parser.parse_args()
    scenario = with_dropout(load_scenario(args.scenario), args.start, args.end)
    result = run(scenario=scenario, out_dir=args.out)
    print(
        f"arrived={result['arrived']} at {result['final_time']:.3f} s, "
        f"min distance {result['min_distance']:.3f} m; wrote {args.out}/run.png"
    )


if __name__ == "__main__":
    main()
