"""Benchmark and exactness check of st_planner's safety sets (issue 22's
sixth round): the reachability guard (`st_planner/reach.py`) and the "may
return" set (`st_planner/returns.py`) against their code of 80db26f
(`_safety_reference.py`, the oracle).

Per scene (an imported scenario file, `--scenario`, e.g. the 54-car
USA_US101-22_1_T-1 after `pfs-drake import`, and/or `--boxes N`:
bench_scaling's case study plus N - 1 boxes), in one process:

* `compare`: one st_planner simulation with the defaults in which every
  replan's guard (`held_guard`) and return set (`ReturnSets.mask`) are
  computed by both the reference and the package and must be equal cell
  for cell (else exit 1): the planner's every later step reads only these
  masks, so equal masks are equal plans. The process CPU of each side, per
  replan, summed over the run.
* `rounds` rounds alternating three simulations: `reference` (the planner
  with the 80db26f sets patched in), `defaults` (the package) and `off`
  (`return_set: false`, `reach_bound: fixed`): sim wall and process CPU,
  and per replan the CPU of `StPlanner.plan` (median); each replan's plan
  (status, s, v, a, decisions) hashed, the reference's and the defaults'
  hashes compared replan for replan (exit 1 if they differ).

Prints a table and the load average; writes out/bench/safety_sets.json.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import statistics
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import _baseline  # noqa: E402
import _safety_reference as ref  # noqa: E402

from pfs_drake.control.st_planner import planner as planner_module  # noqa: E402
from pfs_drake.control.st_planner import returns  # noqa: E402
from pfs_drake.control.st_planner.planner import StPlanner  # noqa: E402


def _same(a, b) -> bool:
    if a is None or b is None:
        return a is None and b is None
    return a.shape == b.shape and bool(np.array_equal(a, b))


def compare(scenario) -> dict:
    """One simulation computing both sides of every replan's sets (module
    docstring): {replans, mismatches, guard/returns CPU [s] per side}."""
    from pfs_drake.sim.simulate import simulate

    cpu = {"guard_reference": 0.0, "guard_now": 0.0}
    cpu |= {"returns_reference": 0.0, "returns_now": 0.0}
    counts = {"replans": 0, "mismatches": 0}
    package_guard, package_mask = planner_module.held_guard, returns.ReturnSets.mask
    shadows = {}

    def held_guard(planner, *args):
        t0 = time.process_time()
        old = ref.held_guard(planner, *args)
        t1 = time.process_time()
        new = package_guard(planner, *args)
        cpu["guard_reference"] += t1 - t0
        cpu["guard_now"] += time.process_time() - t1
        counts["replans"] += 1
        counts["mismatches"] += not _same(old, new)
        return new

    def mask(self, planner, *args):
        shadow = shadows.setdefault(id(self), ref.ReferenceReturnSets())
        t0 = time.process_time()
        old = package_mask(shadow, planner, *args)
        t1 = time.process_time()
        new = package_mask(self, planner, *args)
        cpu["returns_reference"] += t1 - t0
        cpu["returns_now"] += time.process_time() - t1
        counts["mismatches"] += not _same(old, new)
        return new

    planner_module.held_guard, returns.ReturnSets.mask = held_guard, mask
    try:
        simulate(scenario, controller="st_planner")
    finally:
        planner_module.held_guard = package_guard
        returns.ReturnSets.mask = package_mask
    return counts | cpu


def _digest(plan) -> str:
    h = hashlib.sha1(str(plan.status).encode())
    for a in (plan.s, plan.v, plan.a, plan.decisions):
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


def simulate_side(scenario, side: str) -> dict:
    """One st_planner simulation of `side` (reference, defaults, off):
    {wall, cpu [s], plan_ms (median CPU per replan), digests, summary}."""
    from pfs_drake.sim.simulate import simulate

    if side == "off":
        st = dataclasses.replace(
            scenario.st_planner, return_set=False, reach_bound="fixed"
        )
        scenario = dataclasses.replace(scenario, st_planner=st)
    plan_cpu, digests = [], []
    package_plan = StPlanner.plan
    package_guard = planner_module.held_guard
    package_sets = returns.ReturnSets._return_masks

    def plan(self, *args, **kwargs):
        t0 = time.process_time()
        out = package_plan(self, *args, **kwargs)
        plan_cpu.append(time.process_time() - t0)
        digests.append(_digest(out))
        return out

    StPlanner.plan = plan
    if side == "reference":
        planner_module.held_guard = ref.held_guard
        returns.ReturnSets._return_masks = staticmethod(ref.return_masks)
    try:
        wall, cpu = time.perf_counter(), time.process_time()
        result = simulate(scenario, controller="st_planner")
        wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    finally:
        StPlanner.plan = package_plan
        planner_module.held_guard = package_guard
        returns.ReturnSets._return_masks = staticmethod(package_sets)
    summary = result.summary
    return {
        "wall_s": wall,
        "cpu_s": cpu,
        "plan_ms": 1e3 * statistics.median(plan_cpu),
        "plan_mean_ms": 1e3 * statistics.fmean(plan_cpu),
        "replans": len(plan_cpu),
        "digests": digests,
        "progress_m": float(summary.get("progress", float("nan"))),
    }


def _scenes(args) -> dict:
    from pfs_drake.scenario import load_scenario

    out = {}
    for path in args.scenario or []:
        out[os.path.splitext(os.path.basename(os.path.dirname(path)))[0]] = (
            load_scenario(path)
        )
    if args.boxes:
        import bench_scaling

        base, offline = bench_scaling._setup()
        out[f"boxes{args.boxes}"] = bench_scaling.scene(base, offline, args.boxes)
    if not out:
        _baseline.fail("give --scenario FILE and/or --boxes N")
    return out


TITLE = "Benchmark: st_planner's safety sets against their 80db26f code"
QUICK = {"boxes": 11, "rounds": 1}


def main(argv=None) -> int:
    parser = _baseline.OneLineParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--scenario", action="append", help="a scenario file (repeatable)"
    )
    parser.add_argument(
        "--boxes",
        type=_baseline.positive_int,
        default=0,
        help="also bench_scaling's case study with this many obstacles",
    )
    parser.add_argument(
        "--rounds",
        type=_baseline.positive_int,
        default=1,
        help="rounds of the sides, alternating",
    )
    parser.add_argument(
        "--no-compare", action="store_true", help="skip the per-replan comparison"
    )
    parser.add_argument(
        "--sides", default="reference,defaults,off", help="of reference,defaults,off"
    )
    parser.add_argument(
        "--out", default=os.path.join(_baseline.OUT, "safety_sets.json")
    )
    _baseline.add_report_arguments(parser)
    args = _baseline.parse(parser, argv, QUICK)
    with _baseline.report(args, "bench_safety_sets", TITLE):
        return _run(args)


def _run(args) -> int:
    sides = [s.strip() for s in args.sides.split(",")]
    if any(s not in ("reference", "defaults", "off") for s in sides):
        _baseline.fail(f"--sides: expected reference, defaults, off; got {args.sides}")
    report, failed = {"load_start": _baseline.load_average()}, False
    for name, scenario in _scenes(args).items():
        row = {}
        if not args.no_compare:
            row["compare"] = c = compare(scenario)
            failed |= c["mismatches"] > 0
            print(
                f"{name}: {c['replans']} replans, {c['mismatches']} mismatching sets; "
                f"CPU reference / now: guard {c['guard_reference']:.2f} / "
                f"{c['guard_now']:.2f} s, return set {c['returns_reference']:.2f} / "
                f"{c['returns_now']:.2f} s"
            )
        runs = {s: [] for s in sides}
        for _ in range(args.rounds):
            for side in sides:
                runs[side].append(simulate_side(scenario, side))
        for side, rs in runs.items():
            print(
                f"{name} {side}: sim wall {[round(r['wall_s'], 2) for r in rs]} s, "
                f"CPU {[round(r['cpu_s'], 2) for r in rs]} s, replan CPU median "
                f"{[round(r['plan_ms'], 1) for r in rs]} ms mean "
                f"{[round(r['plan_mean_ms'], 1) for r in rs]} ms, "
                f"{rs[0]['replans']} replans, progress {rs[0]['progress_m']:.2f} m"
            )
        for side in ("reference", "defaults"):
            if side in runs and "off" in runs:
                ratio = {
                    key: statistics.median(r[key] for r in runs[side])
                    / statistics.median(r[key] for r in runs["off"])
                    for key in ("wall_s", "cpu_s", "plan_mean_ms")
                }
                row[f"{side}_over_off"] = ratio
                print(
                    f"{name} {side} / off: sim wall {ratio['wall_s']:.2f}x, "
                    f"CPU {ratio['cpu_s']:.2f}x, mean replan CPU "
                    f"{ratio['plan_mean_ms']:.2f}x"
                )
        if "reference" in runs and "defaults" in runs:
            same = all(
                r["digests"] == d["digests"]
                for r in runs["reference"]
                for d in runs["defaults"]
            )
            failed |= not same
            print(f"{name}: reference and defaults plans identical: {same}")
        for rs in runs.values():
            for r in rs:
                r.pop("digests")
        row["runs"] = runs
        report[name] = row
    report["load_end"] = _baseline.load_average()
    print(report["load_start"], "->", report["load_end"])
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    with open(args.out, "w", encoding="utf-8") as f:
        json.dump(report, f, indent=1)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
