"""The paper's case study as a Drake diagram, built, simulated and plotted by hand.

This is what `pfs-drake simulate` does, without its bookkeeping: build the PFS
diagram of a scenario with `MakePfsDiagram`, log two of its exported outputs
with `LogVectorOutput`, seed its noise with `SetRandomContext`, run it with
Drake's `Simulator` configured by `ApplySimulatorConfig`, and plot the speed
along the path and the true robot-obstacle distance. `two_obstacles.py` and
`sensor_dropout.py` run variants of the same scenario through `run` below.

    python diagrams/case_study.py --out out/diagrams/case_study
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from pydrake.common import RandomGenerator  # noqa: E402
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator  # noqa: E402
from pydrake.systems.framework import DiagramBuilder  # noqa: E402
from pydrake.systems.primitives import LogVectorOutput  # noqa: E402

from pfs_drake.scenario import (  # noqa: E402
    Scenario,
    effective_random_seed,
    load_scenario,
    plan_offline,  # noqa: E402
)
from pfs_drake.sim.diagram import MakePfsDiagram  # noqa: E402
from pfs_drake.sim.monitors import ArrivalMonitor  # noqa: E402

SCENARIO = Path(__file__).resolve().parent / "scenarios" / "kyriakopoulos1993.yaml"


def run(*, scenario: Scenario, out_dir: str, controller: str = "pfs") -> dict:
    """Simulate `scenario` under `controller` until it arrives or reaches its
    time limit, and write `out_dir/run.png` (v(s) [m/s] against the nominal
    v_n(s), and the true distance d(t) [m] per obstacle). Returns t [s], s [m],
    v [m/s] and the distances [m] (rows: the smallest, then one per obstacle)
    at the control ticks, the smallest distance over the run [m], whether it
    arrived and when [s]."""
    offline = plan_offline(scenario)
    pfs, _ = MakePfsDiagram(scenario, controller=controller, offline=offline)
    # The PFS diagram is a subsystem of a diagram that also holds the loggers.
    builder = DiagramBuilder()
    builder.AddNamedSystem("pfs", pfs)
    period = scenario.controller.period
    state_log = LogVectorOutput(pfs.GetOutputPort("state"), builder, period)
    distance_log = LogVectorOutput(pfs.GetOutputPort("true_distance"), builder, period)
    diagram = builder.Build()

    simulator = Simulator(diagram)
    ApplySimulatorConfig(scenario.simulator.drake_config(), simulator)
    context = simulator.get_mutable_context()
    diagram.SetRandomContext(context, RandomGenerator(effective_random_seed(scenario)))
    # Stop at the goal, as `pfs-drake simulate` does (the scenario's tolerances).
    plant = pfs.GetSubsystemByName("path_dynamics")
    sim = scenario.simulator
    monitor, arrived = ArrivalMonitor(
        diagram,
        plant,
        offline.path.length,
        sim.arrival_tolerance_s,
        sim.arrival_tolerance_v,
    )
    simulator.set_monitor(monitor)
    simulator.Initialize()
    simulator.AdvanceTo(scenario.simulator.time_limit)

    states = state_log.FindLog(context)
    distances = distance_log.FindLog(context)
    t, (s, v) = states.sample_times(), states.data()
    d = distances.data()

    os.makedirs(out_dir, exist_ok=True)
    fig, (ax_v, ax_d) = plt.subplots(2, 1, figsize=(7, 6), constrained_layout=True)
    ax_v.plot(s, v, label=f"{controller}: v(s)")
    ax_v.plot(
        offline.profile.s,
        offline.nominal.v_of_s(offline.profile.s),
        ":",
        label="nominal v_n(s)",
    )
    ax_v.plot(offline.profile.s, offline.band.v_max, "--", label="v_max(s)")
    ax_v.set(xlabel="s [m]", ylabel="v [m/s]")
    for j in range(1, d.shape[0]):
        ax_d.plot(distances.sample_times(), d[j], label=f"obstacle {j - 1}")
    ax_d.axhline(
        scenario.controller.safety_distance,
        color="k",
        lw=0.8,
        ls="--",
        label="safety distance d^0",
    )
    ax_d.set(xlabel="t [s]", ylabel="true distance d [m]")
    for ax in (ax_v, ax_d):
        ax.grid(True, alpha=0.3)
        ax.legend()
    fig.suptitle(f"{scenario.name}: {controller}")
    fig.savefig(os.path.join(out_dir, "run.png"), dpi=120)
    plt.close(fig)
    return {
        "t": t,
        "s": s,
        "v": v,
        "d": d,
        "min_distance": float(d[0].min()),
        "arrived": arrived(),
        "final_time": context.get_time(),
    }


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--scenario", default=str(SCENARIO), help="scenario YAML file")
    parser.add_argument("--controller", default="pfs", help="a registered controller")
    parser.add_argument(
        "--out", default="out/diagrams/case_study", help="output folder"
    )
    args = parser.parse_args()
    result = run(
        scenario=load_scenario(args.scenario),
        out_dir=args.out,
        controller=args.controller,
    )
    print(
        f"arrived={result['arrived']} at {result['final_time']:.3f} s, "
        f"min distance {result['min_distance']:.3f} m; wrote {args.out}/run.png"
    )


if __name__ == "__main__":
    main()
