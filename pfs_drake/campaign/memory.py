"""What a campaign's process keeps after each run, and how it is bounded.

Measured on drake 1.51.1 (a loop that builds a diagram of Python
`LeafSystem`s, simulates it and drops every reference): every Python system
that was added to a `DiagramBuilder`, or that declared a port or event with
one of its own bound methods as the callback, stays alive forever (drake
issues 22515 and 23161: the pybind11 keep-alives that tie a builder, its
diagram and their systems form cycles that Python's `gc` cannot see). What
a leaked system holds then leaks with it: the project's systems hold the
scenario's off-line plan, the path's tables, the planner's graphs and their
caches, ~15 MB per scenario of crossings.yaml with pfs and st_planner.

`release_systems` empties the Python attributes of every system of a
diagram once its run has been read: what the project's systems hold goes,
and a system without callbacks of its own is then freed (a system whose
callbacks are its bound methods stays, empty; `analysis/pydrake_leak.py`
is the minimal reproduction): on crossings.yaml (pfs, st_planner, allocation none, 14
scenarios in one process, VmRSS after each) the growth fell from ~20 MB to
~5.5 MB per scenario. The rest is pydrake's own (the C++ diagrams, their
contexts and caches): it is bounded by running the scenarios in worker
processes that are replaced every `TASKS_PER_WORKER` tasks
(`runner.restarting_pool`, also for `--workers 1`; `--in-process` runs in
the calling process, for debugging) and, under Dask, by restarting each
worker (through its nanny) after as many tasks (`dask_pool`).
"""

from __future__ import annotations

import os

# Tasks (scenarios) a worker process runs before a fresh one replaces it. On
# the shipped campaign (six controllers and the reference per scenario) a
# worker grew from ~370 MB to 1.10 GB over 25 scenarios before
# `release_systems` (~29 MB retained per scenario): 15 keep it near 0.8 GB,
# under the 1 GB target; a new process (a fork of the preloaded server,
# `pool.worker_context`) starts in ~0.1 s, where a spawned one imported for
# ~3 s (~5 % of 15 tasks).
TASKS_PER_WORKER = 15

_tasks_run = 0  # tasks this process has run (`count_task`)


def resident_mb(pid: int | str = "self") -> float:
    """The resident set (VmRSS) of process `pid` [MB = 2**20 bytes], read
    from /proc (Linux); NaN where /proc has no such process."""
    try:
        with open(f"/proc/{pid}/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return float("nan")


def count_task() -> dict:
    """Count one more task run by this process; {"pid", "task" (1 for the
    first task of the process), "rss_mb" (VmRSS now)}."""
    global _tasks_run
    _tasks_run += 1
    return {"pid": os.getpid(), "task": _tasks_run, "rss_mb": resident_mb()}


def with_count(fn, *args):
    """(fn(*args), `count_task()` after it): a task that reports its process
    and that process's resident set (picklable for a process pool)."""
    result = fn(*args)
    return result, count_task()


def _systems(diagram):
    """Every system of `diagram`, nested diagrams and their systems included."""
    for system in diagram.GetSystems():
        yield system
        if hasattr(system, "GetSystems"):
            yield from _systems(system)


def release_systems(diagram) -> int:
    """Empty the Python attributes (`__dict__`) of `diagram` and of every
    system in it, nested diagrams included; returns how many were emptied.

    For a diagram whose run has been read and that nothing will use again
    (its simulator and context dropped): pydrake keeps such diagrams of
    Python systems alive (see the module docstring), and this lets go of
    what the project's systems hold. Calling any of them afterwards raises
    AttributeError."""
    emptied = 0
    for system in [diagram, *_systems(diagram)]:
        attributes = getattr(system, "__dict__", None)
        if attributes:
            attributes.clear()
            emptied += 1
    return emptied


def memory_profile(samples: list[dict], window: int) -> dict:
    """The resident set of a run of many tasks against the number of tasks.

    `samples`: one per task in completion order, {"pid", "task", "rss_mb"}
    (`count_task` after the task). `window`: tasks per window (a pool's
    generation: workers x `TASKS_PER_WORKER`; the workers are replaced one
    by one, so a window holds about one generation). Returns {"tasks",
    "processes", "peak_mb", "window_peaks_mb" (the largest resident set of
    each window of `window` tasks), "slope_mb_per_1000_tasks" (least squares
    of the window peaks against the window's middle task: ~0 when memory is
    bounded, NaN with fewer than two windows), "within_process_mb_per_task"
    (least squares of the resident set against a process's own task count,
    one intercept per process: what a process retains per task)}."""
    import numpy as np

    if window < 1:
        raise ValueError(f"window must be >= 1, got {window}")
    rss = np.array([s["rss_mb"] for s in samples], dtype=float)
    n = len(rss)
    peaks, middles = [], []
    for start in range(0, n, window):
        chunk = rss[start : start + window]
        if np.isfinite(chunk).any():
            peaks.append(float(np.nanmax(chunk)))
            middles.append(start + len(chunk) / 2.0)
    slope = float("nan")
    if len(peaks) >= 2:
        slope = float(np.polyfit(middles, peaks, 1)[0]) * 1000.0
    # Pooled within-process slope: centre each process's tasks and resident
    # sets on their own means, then one least-squares slope over all.
    dx, dy = [], []
    for pid in {s["pid"] for s in samples}:
        mine = [(s["task"], s["rss_mb"]) for s in samples if s["pid"] == pid]
        mine = [(t, r) for t, r in mine if np.isfinite(r)]
        if len(mine) >= 2:
            t, r = np.array(mine, dtype=float).T
            dx.extend(t - t.mean())
            dy.extend(r - r.mean())
    dx, dy = np.array(dx), np.array(dy)
    within = float(dx @ dy / (dx @ dx)) if len(dx) and dx @ dx > 0 else float("nan")
    return {
        "tasks": n,
        "processes": len({s["pid"] for s in samples}),
        "peak_mb": float(np.nanmax(rss)) if np.isfinite(rss).any() else float("nan"),
        "window": window,
        "window_peaks_mb": peaks,
        "slope_mb_per_1000_tasks": slope,
        "within_process_mb_per_task": within,
    }
