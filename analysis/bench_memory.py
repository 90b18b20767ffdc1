"""Benchmark: a campaign's memory against its number of scenarios (issue 22).

    python analysis/bench_memory.py [--scenarios 12,48] [--workers 1,2]
        [--quick] [--markdown docs/results/bench_memory.md] [--out out/bench]

For each `--workers` value and each scenario count N, `pfs-drake campaign`
runs diagrams/campaigns/crossings.yaml with the controllers pfs and
st_planner, the allocation off and the family counts scaled to about N
(`bench_campaign.scaled_spec`), in a fresh process; every `PERIOD` seconds the
resident set (VmRSS, read from /proc: Linux only) of the command and of each
of its descendants (the pool's workers) is sampled. Reported per
configuration: the peak resident set of any one process, and the growth of
that peak from the smallest to the largest N.

Why it grows: pydrake keeps every diagram built of Python systems alive after
its run (the builder and the diagram are reference-cycle peers that a
pybind11 keep-alive pins), ~22 MB per scenario with these two controllers
(~29 MB with the shipped campaign's six); the
process pool replaces its workers every `TASKS_PER_WORKER` scenarios each
(`pfs_drake/campaign/runner.py`), `--workers 1` runs in the calling process
and is not recycled. Targets (issue 22): peak <= 1 GB and growth from 12 to
48 scenarios <= 150 MB, whatever `--workers`.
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
QUICK = {"scenarios": [6], "workers": [2]}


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


def measure(spec_file: str, workers: int, folder: str) -> dict:
    """Run the campaign of `spec_file` on `workers` and sample its memory:
    {"peak_mb" (any one process), "processes" (seen), "wall_s"}."""
    command = [
        os.path.join(os.path.dirname(sys.executable), "pfs-drake"),
        "campaign",
        spec_file,
        "--out",
        folder,
        "--workers",
        str(workers),
    ]
    env = {**os.environ, "MPLBACKEND": "Agg"}
    start = time.perf_counter()
    proc = subprocess.Popen(
        command, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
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
    parser.add_argument("--out", default=_baseline.OUT)
    _baseline.add_report_arguments(parser)
    args = _baseline.parse(parser, argv, QUICK)
    if not os.path.isdir("/proc/self"):
        _baseline.fail("bench_memory reads /proc: Linux only")
    with _baseline.report(args, "bench_memory", TITLE):
        return _report(args)


def _report(args) -> int:
    rows, result = [], {"load": None, "runs": []}
    load_start = _baseline.load_average()
    with tempfile.TemporaryDirectory(prefix="bench-memory-") as scratch:
        for workers in args.workers:
            peaks, sizes = [], []
            for n in args.scenarios:
                spec = bench_campaign.scaled_spec(n, None, allocation=False)
                spec["controllers"] = CONTROLLERS
                n_real = sum(f["count"] for f in spec["families"])
                spec_file = bench_campaign._write_spec(scratch, f"spec_{n}.yaml", spec)
                folder = os.path.join(scratch, f"w{workers}_n{n}")
                m = measure(spec_file, workers, folder)
                peaks.append(m["peak_mb"])
                sizes.append(n_real)
                result["runs"].append({"workers": workers, "scenarios": n_real, **m})
                rows.append(
                    (
                        f"--workers {workers}, {n_real} scenarios: peak of a process",
                        f"{m['peak_mb']:.0f} MB ({m['processes']} processes, "
                        f"{m['wall_s']:.0f} s)",
                        f"<= {TARGET_PEAK_MB:.0f} MB",
                    )
                )
            if len(peaks) > 1:
                rows.append(
                    (
                        f"--workers {workers}: growth {sizes[0]} -> "
                        f"{sizes[-1]} scenarios",
                        f"{peaks[-1] - peaks[0]:+.0f} MB",
                        f"<= {TARGET_GROWTH_MB:.0f} MB",
                    )
                )
    result["load"] = f"{load_start} at start, {_baseline.load_average()} at end"
    print(
        f"crossings.yaml scaled, controllers {', '.join(CONTROLLERS)} + the "
        f"reference, allocation none; VmRSS sampled every {PERIOD} s; "
        f"{result['load']}"
    )
    # The benchmarks' common table: no "before" tree here ("-").
    print(_baseline.table([(f, now, "-", target) for f, now, target in rows]))
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "bench_memory.json"), "w") as f:
        json.dump(result, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
