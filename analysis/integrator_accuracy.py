"""Accuracy of every accepted Drake integrator on the case study (docs/benchmarks.md).

The case study (`pfs`, allocation none) is simulated with each scheme at its
documented max_step and the scenario's accuracy 1e-6, and compared row by row
with the same run at RK3 accuracy 1e-10: max |s - s_ref| [m], max
|v - v_ref| [m/s], the arrival time [s] and the minimum distance [m].

    .venv/bin/python analysis/integrator_accuracy.py [--markdown FILE]

prints the table; `--markdown docs/results/integrator_accuracy.md` also
writes it there (the page the docs link to).
"""

from __future__ import annotations

import argparse
import dataclasses
import os

import numpy as np

from pfs_drake.scenario import load_scenario, plan_offline
from pfs_drake.sim.simulate import simulate

CASE_STUDY = os.path.join(
    os.path.dirname(os.path.abspath(__file__)),
    "..",
    "diagrams",
    "scenarios",
    "kyriakopoulos1993.yaml",
)
# (scheme, max_step [s]): the fixed-step ones at the 10 ms tick.
SCHEMES = [
    ("runge_kutta3", 0.1),
    ("bogacki_shampine3", 0.1),
    ("runge_kutta5", 0.1),
    ("radau3", 0.1),
    ("runge_kutta2", 0.01),
    ("implicit_euler", 0.1),
    ("radau1", 0.1),
    ("explicit_euler", 0.01),
    ("semi_explicit_euler", 0.01),
]


def with_simulator(scenario, **changes):
    return dataclasses.replace(
        scenario, simulator=dataclasses.replace(scenario.simulator, **changes)
    )


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--markdown", metavar="FILE", help="also write the table")
    args = parser.parse_args(argv)
    lines = []

    def emit(line: str) -> None:
        print(line, flush=True)
        lines.append(line)

    base = load_scenario(CASE_STUDY)
    base = dataclasses.replace(
        base,
        controller=dataclasses.replace(base.controller, allocation_formulation="none"),
    )
    offline = plan_offline(base)
    ref = simulate(with_simulator(base, accuracy=1e-10), "pfs", offline=offline)
    emit(
        "| `simulator.integration_scheme` (max_step_size) | s [m] | v [m/s] "
        "| arrival [s] "
        "| d_min [m] |"
    )
    emit("| --- | --- | --- | --- | --- |")
    for scheme, max_step in SCHEMES:
        run = simulate(
            with_simulator(base, integration_scheme=scheme, max_step_size=max_step),
            "pfs",
            offline=offline,
        )
        n = min(len(run.log), len(ref.log))
        ds = np.max(np.abs(run.column("s")[:n] - ref.column("s")[:n]))
        dv = np.max(np.abs(run.column("v")[:n] - ref.column("v")[:n]))
        emit(
            f"| `{scheme}` ({max_step:g}) | {ds:.2g} | {dv:.2g} | "
            f"{run.summary['final_time']:.2f} | {np.min(run.column('d')):.4f} |"
        )
    if args.markdown:
        head = [
            "# Integrator accuracy on the case study",
            "",
            "`python analysis/integrator_accuracy.py --markdown "
            f"{args.markdown}`: the case study (`pfs`, allocation none) with each",
            "scheme at the scenario's accuracy 1e-6, against the same run with RK3 at",
            "accuracy 1e-10: max |s - s_ref|, max |v - v_ref|, the arrival time and",
            "the minimum true distance.",
            "",
        ]
        with open(args.markdown, "w", encoding="utf-8") as f:
            f.write("\n".join(head + lines) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
