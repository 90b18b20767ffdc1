"""Benchmark: the off-line stage and the `pfs-drake` commands (issue 11, items 3-4).

* `plan_offline` on the case study (1,000 grid points), in-process, median of
  repeated runs, and the skid-bound profile's part of it; also its first call
  in a fresh interpreter (imports done, so this is first-call overhead: the
  solver's and numpy's first uses);
* `pfs-drake profile diagrams/scenarios/kyriakopoulos1993.yaml --out DIR` as a
  command (a fresh interpreter: imports, planning, profiles.csv, summary.json,
  the two figures in PNG and SVG), wall time;
* `pfs-drake --help`, wall time;
* the first two again with `plan.skid_solver: active_set` (the programs at
  every 16th point, their optimality conditions elsewhere), in the trees
  that have it.

The commands are also timed in CPU seconds (user + system of the child), which
other processes on a shared machine disturb less than the wall time.

"before" is the same measurement of commit `_baseline.BASELINE` (the code
before the performance work) in the same run, alternating with "now" round by
round; commands are started the same way for both (`python -c` calling the
tree's `console_main`, with the tree first on `sys.path`). Targets:
plan_offline <= 0.15 s, the profile command <= 2.0 s, --help < 0.5 s.

    python analysis/bench_offline.py [--rounds 3] [--repeats 3] [--before REV]
"""

from __future__ import annotations

import dataclasses
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

import _baseline  # noqa: E402

SCENARIO = os.path.join("diagrams", "scenarios", "kyriakopoulos1993.yaml")
LAUNCH = (
    "import sys; from pfs_drake.app.cli import console_main; "
    "sys.argv[0] = 'pfs-drake'; console_main()"
)


def _cpu_children() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _command_s(tree: str, args: list[str]) -> tuple[float, float]:
    """(wall, CPU) seconds of one command."""
    env = dict(os.environ, PYTHONPATH=tree, MPLBACKEND="Agg")
    cpu = _cpu_children()
    start = time.perf_counter()
    subprocess.run(
        [sys.executable, "-c", LAUNCH, *args],
        check=True,
        capture_output=True,
        env=env,
        cwd=tree,
    )
    return time.perf_counter() - start, _cpu_children() - cpu


def worker(tree: str, repeats: int) -> dict:
    """One round in the current tree."""
    try:
        from pfs_drake.scenario import plan_offline
    except ImportError:  # a tree before the build layer (_baseline.py)
        from pfs_drake.offline.plan import plan_offline
    from pfs_drake.scenario import load_scenario

    scenario = load_scenario(SCENARIO)
    start = time.perf_counter()
    plan_offline(scenario)  # first call; the repeats below are warm
    first = time.perf_counter() - start
    plan, skid = [], []
    for _ in range(repeats):
        start = time.perf_counter()
        offline = plan_offline(scenario)
        plan.append(time.perf_counter() - start)
        skid.append(offline.skid_time_s)
    # The same with `plan.skid_solver: active_set` where the tree has it.
    fast_plan, fast_skid, fast_profile = [], [], []
    fast_yaml = None
    try:
        fast = dataclasses.replace(
            scenario, plan=dataclasses.replace(scenario.plan, skid_solver="active_set")
        )
        plan_offline(fast)
    except ValueError:
        fast = None
    if fast is not None:
        for _ in range(repeats):
            start = time.perf_counter()
            offline = plan_offline(fast)
            fast_plan.append(time.perf_counter() - start)
            fast_skid.append(offline.skid_time_s)
        with open(os.path.join(tree, SCENARIO), encoding="utf-8") as f:
            text = f.read()
        assert "skid_solver: clarabel" in text
        fast_yaml = tempfile.NamedTemporaryFile(
            "w", suffix=".yaml", delete=False, encoding="utf-8"
        )
        fast_yaml.write(
            text.replace("skid_solver: clarabel", "skid_solver: active_set")
        )
        fast_yaml.close()
    profile, help_ = [], []
    with tempfile.TemporaryDirectory() as folder:
        for k in range(repeats):
            out = os.path.join(folder, f"run{k}")
            profile.append(_command_s(tree, ["profile", SCENARIO, "--out", out]))
            help_.append(_command_s(tree, ["--help"]))
            if fast_yaml is not None:
                fast_out = os.path.join(folder, f"fast{k}")
                fast_profile.append(
                    _command_s(tree, ["profile", fast_yaml.name, "--out", fast_out])
                )
    if fast_yaml is not None:
        os.unlink(fast_yaml.name)
    return {
        "plan_offline_first_s": [first],
        "plan_offline_s": plan,
        "skid_s": skid,
        "profile_s": [w for w, _ in profile],
        "profile_cpu_s": [c for _, c in profile],
        "help_s": [w for w, _ in help_],
        "help_cpu_s": [c for _, c in help_],
        "active_set_plan_offline_s": fast_plan,
        "active_set_skid_s": fast_skid,
        "active_set_profile_s": [w for w, _ in fast_profile],
        "active_set_profile_cpu_s": [c for _, c in fast_profile],
    }


# The page `--markdown` writes, and `--quick`'s settings (make bench-quick).
TITLE = "Benchmark: the off-line stage"
QUICK = {"rounds": 1, "repeats": 1, "no_before": True}


def main(argv=None) -> int:
    parser = _baseline.OneLineParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=_baseline.positive_int, default=3)
    _baseline.add_arguments(parser)
    args = _baseline.parse(parser, argv, QUICK)
    if args.measure:
        print(json.dumps(worker(args.tree, args.repeats)))
        return 0
    with _baseline.report(args, "bench_offline", TITLE):
        return _report(args)


def _report(args) -> int:
    """Measure (now, and before unless --no-before) and print the report."""
    trees = _baseline.trees(args)
    load_start = _baseline.load_average()
    raw = _baseline.interleaved(
        trees, os.path.abspath(__file__), ["--repeats", str(args.repeats)], args.rounds
    )
    result = {
        name: {
            key: (
                statistics.median(values)
                if (values := [x for r in rounds for x in r[key]])
                else None
            )
            for key in rounds[0]
        }
        for name, rounds in raw.items()
    }
    result["load"] = f"{load_start} at start, {_baseline.load_average()} at end"
    result["before_commit"] = None if args.no_before else args.before
    now, before = result["now"], result.get("before")

    def fmt(value):
        return "-" if value is None else f"{value:.3f} s"

    def row(figure, key, target):
        return (
            figure,
            fmt(now.get(key)),
            fmt(before.get(key)) if before else "-",
            target,
        )

    rows = [
        row("plan_offline (case study, 1,000 points)", "plan_offline_s", "<= 0.15 s"),
        row("  of which the v_skid profile (1,000 SOCPs)", "skid_s", "-"),
        row("plan_offline, first call in a process", "plan_offline_first_s", "-"),
        row("pfs-drake profile (command, figures included)", "profile_s", "<= 2.0 s"),
        row("  the same, CPU time", "profile_cpu_s", "-"),
        row("pfs-drake --help (command)", "help_s", "< 0.5 s"),
        row("  the same, CPU time", "help_cpu_s", "-"),
        row(
            "plan_offline, skid_solver: active_set",
            "active_set_plan_offline_s",
            "<= 0.15 s",
        ),
        row("  of which the v_skid profile", "active_set_skid_s", "-"),
        row(
            "pfs-drake profile, skid_solver: active_set",
            "active_set_profile_s",
            "<= 2.0 s",
        ),
        row("  the same, CPU time", "active_set_profile_cpu_s", "-"),
    ]
    ratio = [
        (f"now / before, {key}", f"{now[key] / before[key]:.2f}", "-", "-")
        for key in ("plan_offline_s", "profile_s", "profile_cpu_s", "help_s")
        if before
    ]
    rows += ratio
    print(
        f"medians of {args.rounds} rounds x {args.repeats} repeats, "
        f"{_baseline.sides(args)}; {result['load']}"
    )
    print(_baseline.table(rows))
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "bench_offline.json"), "w") as f:
        json.dump(result, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
