"""Benchmark: per-call cost of the wheel-force allocation formulations (spec 3.6).

Workload: the case-study scenario's nominal plan (the time-optimal plan
stretched to the paper's T = 12.1753 s), or with `--plan optimal` the
time-optimal plan itself (with its U1 = 140 N full-thrust and U2 braking
phases), sampled at the control period (10 ms by default). At each tick the
state is the plan's (s_n, v_n) and the generalized force the one that
realises it, u = M(s) vdot_n + a(s) v_n^2 + m g z'(s) (what the tracking law
(57) commands on the plan), clamped to [-U2, U1] as the saturation (80) does:
the plan's interpolated vdot_n overshoots the limits by up to ~0.01 N, beyond
what four 35 N wheels can produce on a straight (the allocation would rightly
call those ticks infeasible). The ticks are solved in order, so the NLP is
warm-started from the previous tick as in a simulation.

Formulations timed, each on its own `AllocationProgram` (built once, updated
per call):

* socp/clarabel, the convex surrogate;
* nlp/snopt and nlp/ipopt, the paper's program (82), warm-started (the
  default: a negative warm-started optimum is re-solved from the static
  guess, `retry_cold`), warm-started without that retry, and started cold at
  every call, to show what the warm start and the retry cost;
* the balance assembly `ContactModel.balance(s)` alone (shared by all), and
  one `WheelAllocation` tick (forced discrete update) for the system overhead.

Also timed: the friction limits of `saturation: friction`
(`FrictionLimits.limits`, two SOCPs per call) on the same ticks.

Reported per formulation: median, 90th percentile and largest wall time per
call, the number of infeasible and skidding ticks and the smallest margin. The
effect on a simulation's real-time factor is estimated as (cost per tick) x
(ticks per simulated second): at a 10 ms period 100 ticks per simulated
second, so a 1 ms call adds 0.1 s of wall time per simulated second.

It is also measured (`--rtf-runs`, default 3; 0 skips it): `simulate` on the
scenario (PFS controller) with `allocation_formulation` none / socp / nlp
(SNOPT) / nlp (IPOPT), under the default saturation and under
`saturation: friction`, each run `--rtf-runs` times; reported are the median
wall time, the real-time factor (simulated / wall seconds) and the added wall
time per control tick against the same saturation without allocation. The
off-line plan is computed once and shared, so only the simulation is timed.
Timings depend on the machine's load (the cores may be shared).

Writes `bench_allocation.json` to `out_dir`.
"""

import argparse
import dataclasses
import json
import os
import sys
import time

import numpy as np

from pfs_drake.control.allocation import AllocationProgram, WheelAllocation
from pfs_drake.model.contact import ContactModel, FrictionLimits
from pfs_drake.model.dynamics import path_coefficients
from pfs_drake.scenario import load_scenario, plan_offline
from pfs_drake.sim.simulate import simulate

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import _baseline  # noqa: E402

CASE_STUDY = os.path.join(HERE, "..", "diagrams", "scenarios", "kyriakopoulos1993.yaml")

# (formulation, solver, warm start from the previous tick, retry_cold)
VARIANTS = [
    ("socp", "clarabel", True, True),
    ("nlp", "snopt", True, True),
    ("nlp", "snopt", True, False),
    ("nlp", "snopt", False, True),
    ("nlp", "ipopt", True, True),
    ("nlp", "ipopt", True, False),
    ("nlp", "ipopt", False, True),
]

# (saturation, allocation_formulation, allocation_solver) simulated for the
# measured real-time factor.
SIM_VARIANTS = [
    ("near_edge", "none", None),
    ("near_edge", "socp", None),
    ("near_edge", "nlp", "snopt"),
    ("near_edge", "nlp", "ipopt"),
    ("friction", "none", None),
    ("friction", "socp", None),
]


def plan_ticks(scenario: str, period: float, stride: int, which: str = "nominal"):
    """(s, v, u) at every `stride`-th control tick of the scenario's plan
    (`which`: "nominal" or "optimal")."""
    offline = plan_offline(load_scenario(scenario))
    path, robot = offline.path, offline.robot
    plan = offline.nominal if which == "nominal" else offline.optimal
    t = np.arange(0.0, plan.final_time, period)[::stride]
    s, v, vdot = plan.s_n(t), plan.v_n(t), plan.vdot_n(t)
    M, a, gz = path_coefficients(path, robot, s)
    u = np.clip(M * vdot + a * v**2 + gz, -robot.U2, robot.U1)
    return path, robot, np.column_stack([s, v, u])


def _stats(times: list[float]) -> dict:
    ts = np.array(times)
    return {
        "median_us": float(np.median(ts) * 1e6),
        "p90_us": float(np.percentile(ts, 90) * 1e6),
        "max_us": float(ts.max() * 1e6),
        "calls": len(ts),
    }


def simulation_rtf(
    scenario: str,
    runs: int,
    time_limit: float | None = None,
    variants=tuple(SIM_VARIANTS),
) -> dict:
    """Measured wall time and real-time factor of `simulate` per variant
    (`SIM_VARIANTS` layout; median of `runs`); `time_limit` [s] shortens the
    runs (tests). Each saturation needs its "none" variant as the reference."""
    base = load_scenario(scenario)
    if time_limit is not None:
        base = dataclasses.replace(
            base, simulator=dataclasses.replace(base.simulator, time_limit=time_limit)
        )
    offline = plan_offline(base)
    table = {}
    for saturation, formulation, solver in variants:
        sc = dataclasses.replace(
            base,
            controller=dataclasses.replace(
                base.controller,
                saturation=saturation,
                allocation_formulation=formulation,
                allocation_solver=solver,
            ),
        )
        walls, summary = [], None
        for _ in range(runs):
            summary = simulate(sc, controller="pfs", offline=offline).summary
            walls.append(summary["sim_wall_time_s"])
        wall = float(np.median(walls))
        name = f"{saturation}/{formulation}" + (f"/{solver}" if solver else "")
        table[name] = {
            "saturation": saturation,
            "allocation": formulation,
            "solver": solver,
            "runs": runs,
            "wall_s": wall,
            "wall_s_all": walls,
            "sim_time_s": summary["final_time"],
            "ticks": summary["ticks"],
            "real_time_factor": summary["final_time"] / wall,
            "allocation_ticks": summary["allocation_ticks"],
            "allocation_failed_ticks": summary["allocation_failed_ticks"],
            "min_friction_margin": summary["min_friction_margin"],
            "skid_ticks": summary["skid_ticks"],
            "final_time": summary["final_time"],
        }
    for entry in table.values():
        ref = table[f"{entry['saturation']}/none"]
        entry["added_us_per_tick"] = (
            (entry["wall_s"] - ref["wall_s"]) / entry["ticks"] * 1e6
        )
    return table


def run(
    *,
    scenario: str = CASE_STUDY,
    period: float = 0.01,
    stride: int = 1,
    plan: str = "nominal",
    out_dir: str | None = None,
    rtf_runs: int = 0,
    rtf_time_limit: float | None = None,
    rtf_variants=tuple(SIM_VARIANTS),
) -> dict:
    """Time every variant on the plan's ticks, and with `rtf_runs` > 0 measure
    the simulation's real-time factor (`simulation_rtf`); returns (and
    writes) the table."""
    if plan not in ("nominal", "optimal"):
        raise ValueError(f"plan must be 'nominal' or 'optimal', got {plan!r}")
    if stride < 1 or period <= 0:
        raise ValueError(f"stride must be >= 1 and period > 0, got {stride}, {period}")
    if rtf_runs < 0:
        raise ValueError(f"rtf_runs must be >= 0, got {rtf_runs}")
    path, robot, ticks = plan_ticks(scenario, period, stride, plan)
    ticks_per_second = 1.0 / period
    result = {
        "scenario": os.path.basename(scenario),
        "plan": plan,
        "period_s": period,
        "stride": stride,
        "ticks": len(ticks),
        "variants": {},
    }

    model = ContactModel(path, robot)
    times = []
    for s, _, _ in ticks:
        start = time.perf_counter()
        model.balance(float(s))
        times.append(time.perf_counter() - start)
    result["balance_only"] = _stats(times)

    for formulation, solver, warm, retry in VARIANTS:
        program = AllocationProgram(path, robot, formulation, solver, retry_cold=retry)
        times, margins, infeasible, skids, solves, errors = [], [], 0, 0, 0, []
        for s, v, u in ticks:
            start = time.perf_counter()
            try:
                r = program.solve(float(s), float(v), float(u), warm_start=warm)
            except RuntimeError as e:  # AllocationError: count it, keep timing
                times.append(time.perf_counter() - start)
                errors.append(str(e))
                continue
            times.append(time.perf_counter() - start)
            solves += r.solves
            if not r.feasible:
                infeasible += 1
                continue
            skids += r.skids
            margins.append(r.margin_min)
        name = f"{formulation}/{solver}" + (
            ""
            if formulation == "socp"
            # Clarabel does not warm start
            else "/cold"
            if not warm
            else "/warm"
            if retry
            else "/warm-noretry"
        )
        entry = _stats(times)
        entry.update(
            {
                "infeasible_ticks": infeasible,
                "skidding_ticks": int(skids),
                "solver_errors": len(errors),
                "first_error": errors[0] if errors else "",
                "solver_calls": solves,
                "margin_min": float(min(margins)) if margins else float("nan"),
                "margin_mean": float(np.mean(margins)) if margins else float("nan"),
                "margin_unit": "N^2" if formulation == "nlp" else "N",
                "added_wall_s_per_sim_s": entry["median_us"] * 1e-6 * ticks_per_second,
            }
        )
        result["variants"][name] = entry

    system = WheelAllocation(path, robot, period=period)
    context = system.CreateDefaultContext()
    times = []
    for s, v, u in ticks:
        system.GetInputPort("state").FixValue(context, [s, v])
        system.GetInputPort("u").FixValue(context, [u])
        start = time.perf_counter()
        system.CalcForcedDiscreteVariableUpdate(
            context, context.get_mutable_discrete_state()
        )
        times.append(time.perf_counter() - start)
    result["system_tick_socp"] = _stats(times)

    friction = FrictionLimits(path, robot)
    times = []
    for s, v, _ in ticks:
        start = time.perf_counter()
        friction.limits(float(s), float(v))
        times.append(time.perf_counter() - start)
    result["friction_limits"] = _stats(times)

    if rtf_runs:
        result["simulation"] = simulation_rtf(
            scenario, rtf_runs, rtf_time_limit, rtf_variants
        )

    if out_dir:
        os.makedirs(out_dir, exist_ok=True)
        with open(os.path.join(out_dir, "bench_allocation.json"), "w") as f:
            json.dump(result, f, indent=2)
    return result


# The page `--markdown` writes, and `--quick`'s settings (make bench-quick):
# every 20th tick of the plan, no simulations (the real-time factors).
TITLE = "Benchmark: the wheel-force allocation"
QUICK = {"stride": 20, "rtf_runs": 0}


def main(argv=None):
    parser = _baseline.OneLineParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--scenario", default=CASE_STUDY)
    parser.add_argument(
        "--period",
        type=_baseline.positive_float,
        default=0.01,
        help="control period [s]",
    )
    parser.add_argument(
        "--stride", type=_baseline.positive_int, default=1, help="use every n-th tick"
    )
    parser.add_argument("--plan", choices=["nominal", "optimal"], default="nominal")
    parser.add_argument("--out", default=_baseline.OUT)
    parser.add_argument(
        "--rtf-runs",
        type=_baseline.non_negative_int,
        default=3,
        help="simulations per variant for the measured real-time factor "
        "(median; 0 skips)",
    )
    _baseline.add_report_arguments(parser)
    args = _baseline.parse(parser, argv, QUICK)
    with _baseline.report(args, "bench_allocation", TITLE):
        _report(args)


def _report(args) -> None:
    """Measure the allocation and print the report."""
    from pfs_drake.scenario import ScenarioError

    try:
        load_scenario(args.scenario)
    except (OSError, ScenarioError) as e:
        _baseline.fail(f"--scenario: {e}")
    r = run(
        scenario=args.scenario,
        period=args.period,
        stride=args.stride,
        plan=args.plan,
        out_dir=args.out,
        rtf_runs=args.rtf_runs,
    )
    print(
        f"allocation per call on {r['scenario']}'s {r['plan']} plan, "
        f"{r['ticks']} ticks "
        f"at {r['period_s'] * 1e3:g} ms (median / p90 / max, us):"
    )
    b = r["balance_only"]
    print(
        f"  {'balance (11)-(12) assembly only':34s} {b['median_us']:8.0f} "
        f"{b['p90_us']:8.0f} "
        f"{b['max_us']:8.0f}"
    )
    for name, e in r["variants"].items():
        print(
            f"  {name:34s} {e['median_us']:8.0f} {e['p90_us']:8.0f} {e['max_us']:8.0f}"
            f"   +{e['added_wall_s_per_sim_s']:.3f} s wall per sim s; "
            f"{e['infeasible_ticks']} infeasible, {e['skidding_ticks']} skidding, "
            f"{e['solver_errors']} errors, margin min {e['margin_min']:.4g} / mean "
            f"{e['margin_mean']:.4g} {e['margin_unit']}"
        )
    t = r["system_tick_socp"]
    print(
        f"  {'WheelAllocation tick (socp)':34s} {t['median_us']:8.0f} "
        f"{t['p90_us']:8.0f} "
        f"{t['max_us']:8.0f}"
    )
    t = r["friction_limits"]
    print(
        f"  {'friction limits (2 SOCPs)':34s} {t['median_us']:8.0f} {t['p90_us']:8.0f} "
        f"{t['max_us']:8.0f}"
    )
    print(
        "Real-time factor effect (estimate): cost per tick x "
        f"{1 / r['period_s']:g} ticks per simulated second = added wall seconds per "
        "simulated second."
    )
    if "simulation" in r:
        print(
            "Measured: simulate (pfs) on the scenario, median wall time of "
            f"{next(iter(r['simulation'].values()))['runs']} runs:"
        )
        for name, e in r["simulation"].items():
            margin = e["min_friction_margin"]
            print(
                f"  {name:28s} wall {e['wall_s']:6.2f} s for {e['sim_time_s']:.3f} s: "
                f"real-time factor {e['real_time_factor']:5.2f}, "
                f"+{e['added_us_per_tick']:6.0f} us per tick vs no allocation; "
                f"min margin {'-' if margin is None else f'{margin:.3f} N'}, "
                f"{e['skid_ticks']} skid ticks, "
                f"{e['allocation_failed_ticks']} solver failures"
            )


if __name__ == "__main__":
    main()
