"""The campaign's local worker processes: each a one-process pool of its
own, replaced by a fresh process after `TASKS_PER_WORKER` tasks (pydrake's
retained diagrams, `memory`), a dead worker's task run again
(`restarting_pool`), the workers forked from a server that has imported
the campaign's modules on Linux, spawned elsewhere (`worker_context`)."""

from __future__ import annotations

import collections
import multiprocessing
import signal
import sys
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool

from pfs_drake.campaign.memory import TASKS_PER_WORKER

MAX_POOL_RESTARTS = 3


def error_text(e: BaseException) -> str:
    """`e` as one line of at most 500 characters: "Type: message"."""
    return f"{type(e).__name__}: {e}".replace("\n", " ")[:500]


def _ignore_sigint():
    # Ctrl-C is the main process's to handle (it writes the partial results).
    signal.signal(signal.SIGINT, signal.SIG_IGN)


class WorkerPoolError(RuntimeError):
    """Worker processes kept dying (more than `MAX_POOL_RESTARTS` deaths):
    the finished scenarios' rows are in results.csv, the others are not run."""


def restarting_pool(
    fn, tasks: dict, workers: int, on_error, tasks_per_worker: int | None = None
):
    """Yield fn(*args) for each {key: args} of `tasks` from `workers`
    worker processes (`worker_context`), in completion order; a task's own
    exception yields on_error(key, exception) instead.

    Each worker is a one-process pool of its own that runs one task at a
    time, taken in submission order as soon as it is free, and is replaced
    by a fresh process after `tasks_per_worker` tasks (default
    `TASKS_PER_WORKER`) without waiting for the other workers: pydrake pins
    every diagram of Python systems (builder and diagram are ref-cycle peers
    held by a pybind11 keep-alive), ~29 MB per scenario of the shipped
    campaign (VmRSS), so recycled workers bound the memory
    (docs/campaigns.md; Python 3.11's `max_tasks_per_child` deadlocked).
    (One pool of all the workers, replaced whole, left all but one worker
    idle at the tail of every generation and while the new pool imported.)

    A worker process that dies (killed, out of memory, a crash in native
    code) breaks its pool: its task then fails with BrokenProcessPool,
    whatever its own work. That is not the task's error: a fresh worker runs
    it again, up to MAX_POOL_RESTARTS deaths in all, then WorkerPoolError
    (the caller keeps what was yielded; a resume runs the rest). On Ctrl-C
    (or the consumer closing the generator) the running tasks are stopped,
    not waited for."""
    ctx = worker_context()
    per_worker = TASKS_PER_WORKER if tasks_per_worker is None else tasks_per_worker
    if per_worker < 1:
        raise ValueError(f"tasks_per_worker must be >= 1, got {per_worker}")
    queue = collections.deque(tasks)  # keys not yet submitted, in order
    unfinished = len(queue)
    slots = [_Worker() for _ in range(max(1, workers))]
    restarts = 0

    def feed():
        for w in slots:
            if w.future is None and queue:
                if w.pool is None or w.used >= per_worker:
                    _stop(w.pool)
                    w.pool, w.used = _one_process_pool(ctx), 0
                w.key = queue.popleft()
                w.future = w.pool.submit(fn, *tasks[w.key])
                w.used += 1

    try:
        feed()
        while unfinished:
            running = [w.future for w in slots if w.future is not None]
            done, _ = wait(running, return_when=FIRST_COMPLETED)
            results, retry, died = [], [], None
            for w in slots:
                if w.future is None or w.future not in done:
                    continue
                fut, key, w.future = w.future, w.key, None
                try:
                    results.append(fut.result())
                except BrokenProcessPool as e:
                    _stop(w.pool)
                    w.pool, died = None, e
                    restarts += 1
                    retry.append(key)
                except Exception as e:  # pickling and the like: this task's
                    results.append(on_error(key, e))
            queue.extendleft(reversed(retry))  # first again, in their order
            if restarts <= MAX_POOL_RESTARTS:
                # The free workers take their next tasks before the consumer
                # handles these results.
                feed()
            for res in results:
                unfinished -= 1
                yield res
            if restarts > MAX_POOL_RESTARTS:  # the finished ones yielded first
                raise WorkerPoolError(
                    f"worker processes died {restarts} times (last: "
                    f"{error_text(died)}); {unfinished} tasks were not run and "
                    "have no rows; rerun with --resume (with --workers 1 "
                    "--in-process a task that kills its process shows its "
                    "traceback)"
                ) from died
    finally:
        for w in slots:
            _stop(w.pool)


# What a campaign's task imports (`run_scenario`, the soak's): the worker
# processes are forked from a server process that imported these once, so a
# fresh worker starts in ~0.1 s instead of importing them (~1.5-2 s of CPU,
# ~3 s near idle, at each of the shipped campaign's ~14 worker starts).
WORKER_PRELOAD = (
    "pfs_drake.campaign.runner",
    "pfs_drake.campaign.families",
    "pfs_drake.campaign.reference",
    "pfs_drake.campaign.soak",
    "pfs_drake.sim.simulate",
    "pfs_drake.control.baselines",
    "pfs_drake.outputs",
)


def worker_start_method() -> str:
    """The workers' start method: "forkserver" on Linux (where the platform
    has it), "spawn" elsewhere. On macOS a fork of a server that has
    imported pydrake and numpy (Accelerate, libdispatch) is the fork-safety
    hazard for which CPython made spawn the default there; on Linux the
    server's only other threads are numpy's and scipy's idle OpenBLAS pools,
    which OpenBLAS's fork handlers take care of."""
    if sys.platform.startswith("linux") and (
        "forkserver" in multiprocessing.get_all_start_methods()
    ):
        return "forkserver"
    return "spawn"


def worker_context():
    """The multiprocessing context of the campaign's workers
    (`worker_start_method`): with "forkserver", each worker is a fork of a
    server that has imported `WORKER_PRELOAD` (a new process with the
    modules loaded and nothing of the caller's state), else spawned.

    The forkserver is process-wide, shared with every other user of the
    "forkserver" context in this process (Dask's workers with its
    multiprocessing-method set to forkserver, say), and starts with the
    preload list set last before its first use. The list is set here once
    per process, so that repeated calls do not overwrite another user's list
    set since; either list is only a speed-up: a worker imports what its
    task needs whatever the server preloaded."""
    global _preload_set
    ctx = multiprocessing.get_context(worker_start_method())
    if ctx.get_start_method() == "forkserver" and not _preload_set:
        ctx.set_forkserver_preload(list(WORKER_PRELOAD))
        _preload_set = True
    return ctx


_preload_set = False  # `worker_context` has set the forkserver's preload


class _Worker:
    """One worker of `restarting_pool`: its one-process pool, the tasks
    that process has taken, and the task it is running."""

    def __init__(self):
        self.pool, self.used, self.future, self.key = None, 0, None, None


def _one_process_pool(ctx):
    return ProcessPoolExecutor(
        max_workers=1, mp_context=ctx, initializer=_ignore_sigint
    )


def _stop(pool) -> None:
    """Shut `pool` down without waiting for a running task (Ctrl-C): our
    own worker, terminated. The process list is taken first: shutdown()
    forgets it."""
    if pool is None:
        return
    procs = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        p.terminate()
