"""Benchmark: the case study's real-time factor, full diagram against a bare one.

For every controller of `pfs_drake.sim.diagram.CONTROLLERS` and the wheel
allocation off (`allocation_formulation: none`) and on (`socp`, at the control
rate), the real-time factor of `simulate()` on
diagrams/scenarios/kyriakopoulos1993.yaml (simulated time / wall time of
`Simulator.Initialize` + `AdvanceTo`, as `summary.json`'s `real_time_factor`),
next to a bare diagram measured in the same process: the path dynamics
(`PathDynamics`) and a 100 Hz discrete tracking law, nothing else, with the
scenario's integrator settings, over the same simulated time. The bare
diagram is the floor of a Python diagram on this machine.

"before" is the same measurement of commit `_baseline.BASELINE` (the code
before the performance work), run alternately with "now" round by round so
that the load of other processes falls on both; each figure is the median
over rounds and repeats. Targets (issue 11): >= 50x real time without
allocation, >= 15x with the SOCP allocation, full diagram (allocation none)
within 3x of the bare one. One more row: `pfs` without allocation with the
fixed-step midpoint rule at the tick (`integrator: runge_kutta2`, `max_step`
= the control period), the faster integrator a scenario may choose.

`--clock cpu` times the same spans (`Simulator.Initialize` + `AdvanceTo`)
in CPU time of the process (`time.process_time`) instead of wall time: on a
shared machine whose load average exceeds its cores, a process waits for a
core for most of its wall time, and that wait, not the code, sets the wall
figures (measured: the bare diagram at 21x with load 10 against 142x idle).
The figures are then "simulated time / CPU time"; CPU time still grows under
load (shared caches, hyper-threads), so compare now with before of the same
run.

    python analysis/bench_simulate.py [--rounds 3] [--repeats 2] [--before REV]
        [--clock wall|cpu]
"""

from __future__ import annotations

import dataclasses
import json
import os
import statistics
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

import _baseline  # noqa: E402

SCENARIO = os.path.join("diagrams", "scenarios", "kyriakopoulos1993.yaml")
ALLOCATIONS = ("none", "socp")


def _bare_diagram(offline, scenario):
    """Path dynamics + a discrete tracking law (57) at the control period."""
    from pydrake.systems.framework import DiagramBuilder, LeafSystem

    from pfs_drake.model.dynamics import PathDynamics, path_coefficients

    path, robot, plan = offline.path, offline.robot, offline.nominal
    K_p, K_v = scenario.controller.K_p, scenario.controller.K_v

    class TrackingLaw(LeafSystem):
        def __init__(self):
            super().__init__()
            self._x = self.DeclareVectorInputPort("state", 2)
            self._u = self.DeclareDiscreteState(1)
            self.DeclarePeriodicDiscreteUpdateEvent(
                scenario.controller.period, 0.0, self.Update
            )
            self.DeclareStateOutputPort("u", self._u)

        def Update(self, context, discrete_state):
            s, v = self._x.Eval(context)
            t = context.get_time()
            s_n, v_n, vdot_n = plan.s_n(t), plan.v_n(t), plan.vdot_n(t)
            M, a, gz = path_coefficients(path, robot, float(s))
            u = -K_p * (s - s_n) - K_v * (v - v_n) + a * v * v_n + M * vdot_n + gz
            discrete_state.get_mutable_vector(self._u).SetAtIndex(0, float(u))

    builder = DiagramBuilder()
    plant = builder.AddSystem(
        PathDynamics(path, robot, s0=0.0, v0=scenario.plan.v_start)
    )
    law = builder.AddSystem(TrackingLaw())
    builder.Connect(plant.GetOutputPort("state"), law.get_input_port(0))
    builder.Connect(law.get_output_port(0), plant.GetInputPort("u"))
    return builder.Build()


CLOCKS = {"wall": time.perf_counter, "cpu": time.process_time}


def _simulate_bare(offline, scenario, t_final: float, clock=time.perf_counter):
    """Time [s] by `clock` of Initialize + AdvanceTo(t_final) of the bare
    diagram."""
    from pydrake.systems.analysis import ResetIntegratorFromFlags, Simulator

    cfg = scenario.simulator
    simulator = Simulator(_bare_diagram(offline, scenario))
    ResetIntegratorFromFlags(simulator, cfg.integration_scheme, cfg.max_step_size)
    simulator.get_mutable_integrator().set_target_accuracy(cfg.accuracy)
    start = clock()
    simulator.Initialize()
    simulator.AdvanceTo(t_final)
    return clock() - start


def _time_simulators(clock):
    """Makes `simulate` build Simulators that add the `clock` time of their
    Initialize and AdvanceTo calls to the returned list's last entry (the
    same spans as `summary.json`'s `sim_wall_time_s`), in this tree or the
    baseline's (both build it as `pfs_drake.sim.simulate.Simulator`)."""
    import pfs_drake.sim.simulate as simulate_module

    spans = [0.0]
    base = simulate_module.Simulator

    class TimedSimulator(base):
        def Initialize(self, *args):
            start = clock()
            try:
                return base.Initialize(self, *args)
            finally:
                spans[-1] += clock() - start

        def AdvanceTo(self, *args):
            start = clock()
            try:
                return base.AdvanceTo(self, *args)
            finally:
                spans[-1] += clock() - start

    simulate_module.Simulator = TimedSimulator
    return spans


def worker(repeats: int, clock_name: str = "wall") -> dict:
    """One round in the current tree: times (by `clock_name` of `CLOCKS`)
    of every configuration."""
    try:
        from pfs_drake.scenario import plan_offline
    except ImportError:  # a tree before the build layer (_baseline.py)
        from pfs_drake.offline.plan import plan_offline
    from pfs_drake.scenario import load_scenario
    from pfs_drake.sim.diagram import CONTROLLERS
    from pfs_drake.sim.simulate import simulate

    base = load_scenario(SCENARIO)
    offline = plan_offline(base)
    clock = CLOCKS[clock_name]
    spans = _time_simulators(clock) if clock_name != "wall" else None

    def sim_time(result) -> float:
        # The run's span: wall from its summary, else the timed Simulator's.
        return result.summary["sim_wall_time_s"] if spans is None else spans[-1]

    out = {"runs": {}, "bare": [], "failed": {}, "clock": clock_name}
    t_final = None
    for allocation in ALLOCATIONS:
        scenario = dataclasses.replace(
            base,
            controller=dataclasses.replace(
                base.controller, allocation_formulation=allocation
            ),
        )
        for controller in CONTROLLERS:
            walls, totals = [], []
            try:
                for _ in range(repeats):
                    if spans is not None:
                        spans.append(0.0)
                    start = clock()
                    result = simulate(scenario, controller=controller, offline=offline)
                    totals.append(clock() - start)
                    walls.append(sim_time(result))
            except Exception as error:  # a controller's failure is a result
                out["failed"][f"{controller}/{allocation}"] = (
                    f"{type(error).__name__}: {error}"
                )
                continue
            final = result.summary["final_time"]
            if controller == "pfs" and allocation == "none":
                t_final = final
            out["runs"][f"{controller}/{allocation}"] = {
                "final_time": final,
                "sim_wall_s": walls,
                "simulate_call_s": totals,
            }
    # The faster integrator a scenario may choose (tests/test_integrator.py
    # bounds its error): the fixed-step midpoint rule, one step per tick.
    midpoint = dataclasses.replace(
        base,
        controller=dataclasses.replace(base.controller, allocation_formulation="none"),
        simulator=dataclasses.replace(
            base.simulator,
            integration_scheme="runge_kutta2",
            max_step_size=base.controller.period,
        ),
    )
    out["midpoint"] = []
    for _ in range(repeats):
        try:
            if spans is not None:
                spans.append(0.0)
            result = simulate(midpoint, controller="pfs", offline=offline)
            out["midpoint"].append(sim_time(result))
        except RuntimeError as error:
            # The baseline's simulate() asks every integrator for error
            # control, which the fixed-step ones refuse.
            out["failed"]["pfs/none, runge_kutta2"] = f"RuntimeError: {error}"
        out["bare"].append(_simulate_bare(offline, base, t_final, clock))
    out["bare_final_time"] = t_final
    sim = base.simulator
    out["integrator"] = f"{sim.integration_scheme}, accuracy {sim.accuracy:g}, " + (
        f"max_step_size {sim.max_step_size:g} s"
    )
    return out


def _rtf(final_time: float, walls: list[float]) -> float:
    return final_time / statistics.median(walls)


def summarize(rounds: list[dict]) -> dict:
    """Medians over rounds and repeats -> real-time factors."""
    runs = {}
    for key in rounds[0]["runs"]:
        walls = [w for r in rounds for w in r["runs"][key]["sim_wall_s"]]
        calls = [w for r in rounds for w in r["runs"][key]["simulate_call_s"]]
        final = rounds[0]["runs"][key]["final_time"]
        runs[key] = {
            "final_time_s": final,
            "sim_wall_median_s": statistics.median(walls),
            "simulate_call_median_s": statistics.median(calls),
            "real_time_factor": _rtf(final, walls),
        }
    bare = [w for r in rounds for w in r["bare"]]
    final = rounds[0]["bare_final_time"]
    midpoint = [w for r in rounds for w in r.get("midpoint", [])]
    return {
        "runs": runs,
        "midpoint_real_time_factor": _rtf(final, midpoint) if midpoint else None,
        "failed": rounds[0].get("failed", {}),
        "bare_wall_median_s": statistics.median(bare),
        "bare_real_time_factor": _rtf(final, bare),
        "integrator": rounds[0]["integrator"],
    }


# The page `--markdown` writes, and `--quick`'s settings (make bench-quick).
TITLE = "Benchmark: the simulation's real-time factors"
QUICK = {"rounds": 1, "repeats": 1, "no_before": True}


def main(argv=None) -> int:
    parser = _baseline.OneLineParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=_baseline.positive_int, default=2)
    parser.add_argument(
        "--clock",
        choices=sorted(CLOCKS),
        default="wall",
        help="time the simulations in wall time (default) or CPU time",
    )
    _baseline.add_arguments(parser)
    args = _baseline.parse(parser, argv, QUICK)
    if args.measure:
        print(json.dumps(worker(args.repeats, args.clock)))
        return 0
    with _baseline.report(args, "bench_simulate", TITLE):
        return _report(args)


def _report(args) -> int:
    """Measure (now, and before unless --no-before) and print the report."""
    trees = _baseline.trees(args)
    load_before = _baseline.load_average()
    raw = _baseline.interleaved(
        trees,
        os.path.abspath(__file__),
        ["--repeats", str(args.repeats), "--clock", args.clock],
        args.rounds,
    )
    result = {name: summarize(r) for name, r in raw.items()}
    result["load"] = f"{load_before} at start, {_baseline.load_average()} at end"
    result["before_commit"] = None if args.no_before else args.before
    now, before = result["now"], result.get("before")

    def fmt(x, unit="x"):
        return f"{x:.1f}{unit}"

    span = "wall" if args.clock == "wall" else "CPU"

    rows = [
        (
            "bare diagram real-time factor",
            fmt(now["bare_real_time_factor"]),
            fmt(before["bare_real_time_factor"]) if before else "-",
            "(floor)",
        )
    ]
    for key, run in now["runs"].items():
        controller, allocation = key.split("/")
        target = ">= 50x" if allocation == "none" else ">= 15x"
        rows.append(
            (
                f"{controller}, allocation {allocation}: real-time factor",
                fmt(run["real_time_factor"]),
                fmt(before["runs"][key]["real_time_factor"])
                if before and key in before["runs"]
                else "-",
                target,
            )
        )
    for key, run in now["runs"].items():
        if key.endswith("/none"):
            ratio = run["sim_wall_median_s"] / now["bare_wall_median_s"]
            ratio_before = (
                before["runs"][key]["sim_wall_median_s"] / before["bare_wall_median_s"]
                if before and key in before["runs"]
                else None
            )
            rows.append(
                (
                    f"{key.split('/')[0]}, allocation none: {span} / bare {span}",
                    fmt(ratio),
                    fmt(ratio_before) if ratio_before else "-",
                    "<= 3x",
                )
            )
    if now["midpoint_real_time_factor"]:
        rows.append(
            (
                "pfs, allocation none, runge_kutta2 at the tick: real-time factor",
                fmt(now["midpoint_real_time_factor"]),
                fmt(before["midpoint_real_time_factor"])
                if before and before.get("midpoint_real_time_factor")
                else "-",
                ">= 50x",
            )
        )
    print(
        f"case study, {now['runs']['pfs/none']['final_time_s']:.2f} s simulated; "
        f"now: {now['integrator']}"
        + (f"; before ({args.before}): {before['integrator']}" if before else "")
    )
    print(
        f"medians of {args.rounds} rounds x {args.repeats} repeats, "
        f"{_baseline.sides(args)}; {result['load']}"
    )
    if args.clock != "wall":
        print(
            "clock: CPU time of the process (--clock cpu): real-time factor = "
            "simulated time / CPU time of Initialize + AdvanceTo"
        )
    print(_baseline.table(rows))
    for key, error in now["failed"].items():
        print(f"now, {key}: the simulation failed ({error})")
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "bench_simulate.json"), "w") as f:
        json.dump(result, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
