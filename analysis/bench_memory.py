"""Benchmark: a campaign's memory against its number of scenarios (issue 22).

    python analysis/bench_memory.py [--scenarios 12,48] [--workers 1,2]
        [--before REV] [--before-workers 1] [--no-before] [--jobs 2] [--quick]
        [--markdown docs/results/bench_memory.md] [--out out/bench]

For each configuration (`--workers` N for each value, and `--in-process`)
and each scenario count, `pfs-drake campaign` runs
diagrams/campaigns/crossings.yaml with the controllers pfs and st_planner,
the allocation off and the family counts scaled to about N
(`bench_campaign.scaled_spec`), in a fresh process; every `PERIOD` seconds the
resident set (VmRSS, read from /proc: Linux only) of the command and of each
of its descendants (the pool's workers) is sampled. Reported per
configuration: the peak resident set of any one process, and the growth of
that peak from the smallest to the largest N; "now" is this tree, "before"
the same commands of commit `--before` (default `BEFORE`: main before the
memory work of issue 22 item 2, where `--workers 1` ran in the calling
process and kept every run's systems) in the same run, for the
`--before-workers` values (default 1). `--jobs` measurements run at once
(default 2).

Why it grows: pydrake keeps every diagram built of Python systems alive
after its run (`pfs_drake/campaign/memory.py`). Now the campaign empties
those systems' Python attributes after each run (what is the project's:
~20 -> ~5.5 MB kept per scenario here) and runs every scenario in worker
processes replaced every `TASKS_PER_WORKER` scenarios, `--workers 1`
included; `--in-process` (debugging) keeps the calling process and so its
growth (pydrake's own part). Targets (issue 22): peak <= 1 GB and growth
from 12 to 48 scenarios <= 150 MB, whatever `--workers`.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from concurrent.futures import ThreadPoolExecutor

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

import _baseline  # noqa: E402
import bench_campaign  # noqa: E402

# The sampling period [s]: a worker's resident set moves by ~22 MB per
# scenario of a few seconds, so 0.2 s misses no peak that matters.
PERIOD = 0.2
TARGET_PEAK_MB = 1024.0
TARGET_GROWTH_MB = 150.0
CONTROLLERS = ["pfs", "st_planner"]

# The page `--markdown` writes, and `--quick`'s settings (make bench-quick).
TITLE = "Benchmark: campaign memory"
QUICK = {"scenarios": [6], "workers": [2], "no_before": True}
# main before `release_systems` and the recycled --workers 1 (the commit that
# added this benchmark): its --workers 1 is in-process, without release.
BEFORE = "b6f5cd1"
IN_PROCESS = 0  # the configuration `--in-process` among the worker counts


def _counts(text: str) -> list[int]:
    """argparse type: comma-separated counts, each >= 1, increasing."""
    try:
        values = [int(v) for v in text.split(",")]
    except ValueError:
        message = f"{text!r} is not a list of integers"
        raise argparse.ArgumentTypeError(message) from None
    if any(v < 1 for v in values):
        raise argparse.ArgumentTypeError(f"every count must be >= 1, got {text!r}")
    if values != sorted(set(values)):
        raise argparse.ArgumentTypeError(f"counts must increase, got {text!r}")
    return values


def _children() -> dict[int, list[int]]:
    """{parent pid: [child pids]} of every process in /proc."""
    tree: dict[int, list[int]] = {}
    for name in os.listdir("/proc"):
        if not name.isdigit():
            continue
        try:
            with open(f"/proc/{name}/stat") as f:
                stat = f.read()
        except OSError:
            continue  # ended meanwhile
        # The command name is in parentheses and may hold spaces.
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        tree.setdefault(ppid, []).append(int(name))
    return tree


def resident_sets(root: int) -> dict[int, float]:
    """{pid: VmRSS [MB]} of `root` and its descendants (the ones alive)."""
    tree, todo, out = _children(), [root], {}
    while todo:
        pid = todo.pop()
        todo += tree.get(pid, [])
        try:
            with open(f"/proc/{pid}/status") as f:
                for line in f:
                    if line.startswith("VmRSS:"):
                        out[pid] = int(line.split()[1]) / 1024.0
        except OSError:
            continue
    return out


def measure(spec_file: str, workers: int, folder: str, tree: str) -> dict:
    """Run the campaign of `spec_file` with the pfs_drake of `tree` on
    `workers` (`IN_PROCESS`: --in-process) and sample its memory:
    {"peak_mb" (any one process), "processes" (seen), "wall_s"}."""
    where = ["--in-process"] if workers == IN_PROCESS else ["--workers", str(workers)]
    command = [sys.executable, "-m", "pfs_drake.app.cli", "campaign", spec_file]
    command += ["--out", folder, *where]
    env = {**os.environ, "MPLBACKEND": "Agg", "PYTHONPATH": tree}
    start = time.perf_counter()
    # cwd = the tree: `python -m` puts the working folder first on sys.path.
    proc = subprocess.Popen(
        command,
        env=env,
        cwd=tree,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    peaks: dict[int, float] = {}
    done = threading.Event()

    def sample():
        while not done.is_set():
            for pid, mb in resident_sets(proc.pid).items():
                peaks[pid] = max(peaks.get(pid, 0.0), mb)
            done.wait(PERIOD)

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    _, err = proc.communicate()
    done.set()
    sampler.join()
    if proc.returncode != 0:
        message = f"the campaign failed (exit {proc.returncode}): {err.strip()}"
        _baseline.fail(message, 1)
    return {
        "peak_mb": max(peaks.values(), default=float("nan")),
        "processes": len(peaks),
        "wall_s": time.perf_counter() - start,
    }


def main(argv=None) -> int:
    parser = _baseline.OneLineParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", type=_counts, default=[12, 48])
    parser.add_argument("--workers", type=_counts, default=[1, 2])
    parser.add_argument("--before", default=BEFORE)
    # The --workers values also measured on the before tree (default 1: the
    # path whose process changed, from in-process to a recycled worker).
    parser.add_argument("--before-workers", type=_counts, default=[1])
    parser.add_argument("--no-before", action="store_true")
    # Measurements at once (one per core by default: each is its own process
    # tree, so the resident sets do not depend on it; the wall times do).
    parser.add_argument("--jobs", type=_baseline.positive_int, default=2)
    parser.add_argument("--out", default=_baseline.OUT)
    _baseline.add_report_arguments(parser)
    args = _baseline.parse(parser, argv, QUICK)
    if not os.path.isdir("/proc/self"):
        _baseline.fail("bench_memory reads /proc: Linux only")
    with _baseline.report(args, "bench_memory", TITLE):
        return _report(args)


def _label(workers: int) -> str:
    return "--in-process" if workers == IN_PROCESS else f"--workers {workers}"


def _report(args) -> int:
    trees = {"now": _baseline.ROOT}
    if not args.no_before:
        trees["before"] = _baseline.export_tree(args.before)
    # --in-process is this tree's (the before tree ran --workers 1 in-process).
    configs = [*args.workers, IN_PROCESS]
    before_workers = args.before_workers
    rows, result = [], {"load": None, "runs": []}
    load_start = _baseline.load_average()
    with tempfile.TemporaryDirectory(prefix="bench-memory-") as scratch:
        specs = {}  # n -> (spec file, scenarios it has)
        for n in args.scenarios:
            spec = bench_campaign.scaled_spec(n, None, allocation=False)
            spec["controllers"] = CONTROLLERS
            n_real = sum(f["count"] for f in spec["families"])
            specs[n] = (bench_campaign._write_spec(scratch, f"s{n}.yaml", spec), n_real)
        jobs = [
            (side, workers, n)
            for workers in configs
            for n in args.scenarios
            for side in trees
            if side == "now" or workers in before_workers
        ]

        def run(job):
            side, workers, n = job
            folder = os.path.join(scratch, f"{side}_w{workers}_n{n}")
            return measure(specs[n][0], workers, folder, trees[side])

        # Each measurement is its own process tree: running some at once
        # changes their wall times, not their resident sets.
        with ThreadPoolExecutor(max_workers=args.jobs) as pool:
            measured = dict(zip(jobs, pool.map(run, jobs)))
    for workers in configs:
        sizes = [specs[n][1] for n in args.scenarios]
        peaks = {side: [] for side in trees}
        for n in args.scenarios:
            cells = {}
            for side in trees:
                m = measured.get((side, workers, n))
                if m is None:
                    continue
                peaks[side].append(m["peak_mb"])
                result["runs"].append(
                    {"tree": side, "config": _label(workers), "scenarios": specs[n][1]}
                    | m
                )
                cells[side] = (
                    f"{m['peak_mb']:.0f} MB ({m['processes']} proc., "
                    f"{m['wall_s']:.0f} s)"
                )
            rows.append(
                (
                    f"{_label(workers)}, {specs[n][1]} scenarios: peak of a process",
                    cells["now"],
                    cells.get("before", "-"),
                    f"<= {TARGET_PEAK_MB:.0f} MB",
                )
            )
        if len(sizes) > 1:
            growth = {side: f"{p[-1] - p[0]:+.0f} MB" for side, p in peaks.items() if p}
            rows.append(
                (
                    f"{_label(workers)}: growth {sizes[0]} -> {sizes[-1]} scenarios",
                    growth["now"],
                    growth.get("before", "-"),
                    f"<= {TARGET_GROWTH_MB:.0f} MB",
                )
            )
    result["load"] = f"{load_start} at start, {_baseline.load_average()} at end"
    before = "" if args.no_before else f"; before: {args.before}"
    before += f"; {args.jobs} measurements at a time"
    print(
        f"crossings.yaml scaled, controllers {', '.join(CONTROLLERS)} + the "
        f"reference, allocation none; VmRSS sampled every {PERIOD} s; "
        f"{result['load']}{before}"
    )
    print(_baseline.table(rows))
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "bench_memory.json"), "w") as f:
        json.dump(result, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
