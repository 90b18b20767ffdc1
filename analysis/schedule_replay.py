"""Replay a campaign's task times on N workers under two ways of recycling them.

    python analysis/schedule_replay.py RESULTS.csv [--workers 2]
        [--tasks-per-worker 15] [--startup 3.0] [--startup-forked 0.1]
        [--scenarios 200] [--task-seconds S] [--seed 0]

A campaign task is one scenario (its off-line plan, reference search and
every controller's run); its time here is the sum of its rows'
`plan_wall_time_s`, `reference_wall_time_s` (once per scenario) and
`sim_wall_time_s` (the per-run overhead outside `AdvanceTo`, ~1-3 % of a run,
is not in results.csv and is left out). The tasks are replayed in index
order (with `--scenarios` larger than the file's count: drawn with
replacement, seeded) by the two schedules `runner.restarting_pool` has had:

* "generations" (80db26f and before): one pool of all the workers takes at
  most workers x tasks-per-worker tasks; its workers start together (each
  pays `--startup` seconds of imports), the next pool starts when the last
  task of this one has ended, so the other workers idle at every pool's tail;
* "per worker": each worker takes the next task as soon as it is free
  and, after tasks-per-worker tasks, is replaced alone (it pays the start-up,
  the others go on);
* "per worker, forked" (now): the same with each worker forked from a server
  that imported the modules once: `--startup-forked` per worker start, and
  `--startup` once for the server before the first.

A free worker takes the next task in all three (a process pool's queue).
`--task-seconds` scales the task times to that sum (e.g. the worker time
of a campaign measured near idle, where these times come from a loaded
run). Prints each schedule's makespan [s] and the workers' idle time; the
start-up costs are inputs (measured: ~3 s of imports for a spawned worker
of this package near idle, ~0.1-0.2 s for a forked one), not results.
"""

from __future__ import annotations

import argparse
import csv
import heapq
import sys

import numpy as np


def task_times(filename: str) -> list[float]:
    """Per scenario of `filename` (a campaign's results.csv), in index order:
    plan + reference + the sum of its runs' simulation wall times [s]. Rows
    without a simulation time (errors) count 0 for their run."""
    with open(filename, newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise ValueError(f"{filename}: no rows")
    missing = {"index", "plan_wall_time_s", "reference_wall_time_s"}
    missing |= {"sim_wall_time_s"}
    missing -= set(rows[0])
    if missing:
        raise ValueError(f"{filename}: no column(s) {', '.join(sorted(missing))}")

    def number(text):
        return float(text) if text else 0.0

    tasks = {}
    for r in rows:
        i = int(r["index"])
        if i not in tasks:
            tasks[i] = number(r["plan_wall_time_s"]) + number(
                r["reference_wall_time_s"]
            )
        tasks[i] += number(r["sim_wall_time_s"])
    return [tasks[i] for i in sorted(tasks)]


def makespan_generations(
    times: list[float], workers: int, per_worker: int, startup: float
) -> tuple[float, float]:
    """(makespan [s], idle worker time [s]) of `times` [s] run by pools of
    `workers` processes that take `workers * per_worker` tasks each, one pool
    after the other; each process pays `startup` [s] when its pool starts."""
    _check(times, workers, per_worker, startup)
    t, busy = 0.0, sum(times)
    chunk = workers * per_worker
    for start in range(0, len(times), chunk):
        free = [t + startup] * workers
        heapq.heapify(free)
        for x in times[start : start + chunk]:
            heapq.heappush(free, heapq.heappop(free) + x)
        t = max(free)
    return t, workers * t - busy


def makespan_per_worker(
    times: list[float],
    workers: int,
    per_worker: int,
    startup: float,
    first_at: float = 0.0,
) -> tuple[float, float]:
    """(makespan [s], idle worker time [s], start-ups included) of `times`
    [s] run by `workers` processes, each replaced alone after `per_worker`
    tasks (paying `startup` [s] at its start and at every replacement); no
    worker starts before `first_at` [s] (a fork server's own start)."""
    _check(times, workers, per_worker, startup)
    if not first_at >= 0.0:
        raise ValueError(f"first_at must be >= 0 s, got {first_at}")
    # (time the worker is free, worker number, tasks its process has run)
    free = [(first_at + startup, w, 0) for w in range(workers)]
    heapq.heapify(free)
    end = 0.0
    for x in times:
        at, w, used = heapq.heappop(free)
        if used == per_worker:
            at, used = at + startup, 0
        at += x
        end = max(end, at)
        heapq.heappush(free, (at, w, used + 1))
    return end, workers * end - sum(times)


def _check(times, workers, per_worker, startup) -> None:
    if workers < 1 or per_worker < 1:
        raise ValueError(
            f"workers and tasks per worker must be >= 1, got {workers}, {per_worker}"
        )
    if not startup >= 0.0:
        raise ValueError(f"startup must be >= 0 s, got {startup}")
    if any(not x >= 0.0 for x in times):
        raise ValueError("task times must be >= 0 s")


def run(
    *,
    results: str,
    workers: int = 2,
    tasks_per_worker: int = 15,
    startup: float = 3.0,
    startup_forked: float = 0.1,
    scenarios: int | None = None,
    task_seconds: float | None = None,
    seed: int = 0,
) -> dict:
    """The three schedules' (makespan, idle) [s] for the tasks of `results`
    (resampled with replacement to `scenarios` tasks, seeded, when given;
    scaled to sum to `task_seconds` [s] when given)."""
    times = task_times(results)
    measured = len(times)
    if scenarios is not None:
        rng = np.random.default_rng(seed)
        times = [times[i] for i in rng.integers(0, measured, size=scenarios)]
    if task_seconds is not None:
        if not task_seconds > 0.0 or sum(times) <= 0.0:
            raise ValueError(f"task_seconds must be > 0 s, got {task_seconds}")
        times = [x * task_seconds / sum(times) for x in times]
    args = (times, workers, tasks_per_worker)
    return {
        "measured_tasks": measured,
        "tasks": len(times),
        "task_seconds": sum(times),
        "generations": makespan_generations(*args, startup),
        "per_worker": makespan_per_worker(*args, startup),
        "per_worker_forked": makespan_per_worker(
            *args, startup_forked, first_at=startup
        ),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results", help="a campaign's results.csv")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--tasks-per-worker", type=int, default=15)
    parser.add_argument("--startup", type=float, default=3.0, help="[s]")
    parser.add_argument("--startup-forked", type=float, default=0.1, help="[s]")
    parser.add_argument("--scenarios", type=int, default=None)
    parser.add_argument("--task-seconds", type=float, default=None, help="[s]")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    try:
        out = run(
            results=args.results,
            workers=args.workers,
            tasks_per_worker=args.tasks_per_worker,
            startup=args.startup,
            startup_forked=args.startup_forked,
            scenarios=args.scenarios,
            task_seconds=args.task_seconds,
            seed=args.seed,
        )
    except (OSError, ValueError) as e:
        parser.exit(2, f"{parser.prog}: error: {e}\n")
    print(
        f"{out['tasks']} tasks ({out['measured_tasks']} measured), "
        f"{out['task_seconds']:.1f} s of tasks, {args.workers} workers, "
        f"{args.tasks_per_worker} tasks per worker process, start-up "
        f"{args.startup} s spawned, {args.startup_forked} s forked"
    )
    base = out["generations"][0]
    for name in ("generations", "per_worker", "per_worker_forked"):
        span, idle = out[name]
        print(
            f"{name:18s} makespan {span:8.1f} s ({100.0 * (span / base - 1):+.1f} %)"
            f"  idle worker time {idle:7.1f} s"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
