"""A campaign's tasks on Dask: the client, and results whose workers are
restarted after `TASKS_PER_WORKER` tasks each (pydrake's diagrams of Python
systems never die: `memory`)."""

from __future__ import annotations

import time

from pfs_drake.campaign.memory import TASKS_PER_WORKER, with_count
from pfs_drake.campaign.pool import WorkerPoolError

DASK_CONNECT_TIMEOUT = "20s"
# No task finishing for this long means a worker hangs or never came back
# (a scenario of the shipped campaign takes seconds to a few minutes).
DASK_RESULT_TIMEOUT = 3600.0  # s
# A nanny's restart (a fresh process importing pydrake: ~3-10 s loaded).
DASK_RESTART_TIMEOUT = 120.0  # s


class DaskWorkerError(WorkerPoolError):
    """A Dask worker did not come back from a restart, or no task finished
    within the result timeout: the finished scenarios' rows are in
    results.csv, the others are not run (the CLI's exit 1, as for the local
    pool's `WorkerPoolError`)."""


class CampaignSetupError(ValueError):
    """The campaign cannot start (a Dask scheduler that cannot be reached, a
    results.csv that --resume cannot use): nothing has been written."""


def dask_client(address=None, local_workers=None):
    """(client, cluster or None): connected to the scheduler at `address`, or
    to a new LocalCluster of `local_workers` single-threaded processes.
    CampaignSetupError if Dask is missing or the scheduler cannot be reached."""
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise CampaignSetupError(
            "--dask: Dask is not installed: pip install -e '.[dask]'"
        ) from None
    if address is None:
        cluster = LocalCluster(
            n_workers=local_workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
        )
        return Client(cluster), cluster
    try:
        return Client(address, timeout=DASK_CONNECT_TIMEOUT), None
    except (OSError, ValueError, TypeError) as e:  # also asyncio's TimeoutError
        raise CampaignSetupError(
            f"--dask {address}: cannot connect to a scheduler there "
            f"({type(e).__name__}: {e})"
        ) from None


def counted_task(fn, *args):
    """(fn(*args), {"pid", "task", "rss_mb", "worker", "nanny"}): the task
    run on a Dask worker, with the count of tasks its process has run and
    the worker's and its nanny's addresses (None without a nanny)."""
    result, info = with_count(fn, *args)
    try:
        from dask.distributed import get_worker

        worker = get_worker()
        info.update(worker=worker.address, nanny=worker.nanny)
    except (ImportError, ValueError):  # not on a worker (called directly)
        info.update(worker=None, nanny=None)
    return result, info


def dask_results(
    client,
    fn,
    tasks: dict,
    on_error,
    tasks_per_worker=None,
    result_timeout: float = DASK_RESULT_TIMEOUT,
    restart_timeout: float = DASK_RESTART_TIMEOUT,
):
    """Yield fn(*args) for each {key: args} of `tasks` run on the Dask
    `client`'s workers, in completion order; a task's own exception yields
    on_error(key, exception) instead. The caller, who connected the client,
    closes it.

    At most as many tasks are in flight as the cluster has threads. A
    worker with a nanny that has run `tasks_per_worker` tasks (default
    `TASKS_PER_WORKER`) is then restarted by its nanny, a fresh process,
    once the scheduler has forgotten the finished tasks' results (a result
    still wanted when its worker leaves is computed again elsewhere) and
    the worker runs none of the other tasks (a worker of several threads:
    it takes no new task until its last one has finished). A worker
    without a nanny is never restarted (restarting it would only close it):
    its memory is then bounded by whoever deploys it.

    Every wait is bounded: DaskWorkerError if no task finishes for
    `result_timeout` s (a worker that hangs or never comes back), or if a
    restart does not bring the worker back within `restart_timeout` s."""
    # `wait` waits through the default client: the one `dask_client` made.
    from dask.distributed import wait

    per_worker = TASKS_PER_WORKER if tasks_per_worker is None else tasks_per_worker
    if per_worker < 1:
        raise ValueError(f"tasks_per_worker must be >= 1, got {per_worker}")
    pending = list(tasks.items())
    in_flight = {}  # future -> task key: the only references to the futures
    # worker -> its task count: due for a restart, but running another of
    # our tasks when it was due (tried again whenever a task finishes)
    draining = {}

    def fill():
        threads = client.nthreads()
        for w in set(draining) - set(threads):  # a worker that left is gone
            del draining[w]
        free = [w for w in threads if w not in draining]
        slots = max(1, sum(threads.values()))
        # A due worker gets no new task (it would never be free to restart);
        # loosely: should the free ones leave, a task may go anywhere.
        where = dict(workers=free, allow_other_workers=True) if draining else {}
        while pending and len(in_flight) < slots and (free or not draining):
            key, args = pending.pop(0)
            fut = client.submit(counted_task, fn, *args, pure=False, **where)
            in_flight[fut] = key

    fill()
    try:
        while in_flight:
            try:
                done, _ = wait(
                    list(in_flight),
                    timeout=result_timeout,
                    return_when="FIRST_COMPLETED",
                )
            except TimeoutError:
                raise DaskWorkerError(
                    f"--dask: no task finished in {result_timeout:g} s; "
                    f"{len(in_flight)} running, {len(pending)} not started "
                    f"(workers: {sorted(client.nthreads())}); the finished "
                    "scenarios' rows are in results.csv, rerun with --resume"
                ) from None
            results, to_restart = [], dict(draining)
            released = {fut.key for fut in done}
            for fut in done:
                key = in_flight.pop(fut)
                info = None
                try:
                    res, info = fut.result()
                except Exception as e:
                    res = on_error(key, e)
                fut.release()  # the scheduler may forget the result now
                results.append(res)
                if info and info["nanny"] and info["task"] >= per_worker:
                    to_restart[info["worker"]] = info["task"]
            for worker, count in to_restart.items():
                if _restart(
                    client, worker, count, released, in_flight, restart_timeout
                ):
                    draining.pop(worker, None)
                else:
                    draining[worker] = count
            fill()
            yield from results
    finally:
        for fut in in_flight:
            fut.cancel()


def _restart(client, worker, count, released, in_flight, timeout) -> bool:
    """Restart `worker` (its nanny starts a fresh process) after its `count`
    tasks, once the scheduler has forgotten the `released` results (keys);
    False, not restarted, while it holds a task of `in_flight` (that would
    run again).
    DaskWorkerError if the scheduler keeps a released result, the restart
    is not "OK" or the worker is not back within `timeout` s."""
    ours = {fut.key for fut in in_flight}
    deadline = time.monotonic() + timeout
    while True:
        held = set(client.has_what([worker]).get(worker, ()))
        held |= set(client.processing([worker]).get(worker, ()))
        if held & ours:
            return False  # restarted after its last task of ours
        if not held & released:
            break
        if time.monotonic() > deadline:
            raise DaskWorkerError(
                f"--dask: the scheduler kept {sorted(held & released)} on "
                f"worker {worker} for {timeout:g} s after it was released; "
                "not restarting it (the task would run again)"
            )
        time.sleep(0.02)  # the release travels on the client's batched stream
    n_workers = len(client.nthreads())
    status = client.restart_workers([worker], timeout=timeout, raise_for_error=False)
    if status.get(worker) != "OK":
        raise DaskWorkerError(
            f"--dask: restarting worker {worker} after its {count} tasks: "
            f"{status.get(worker, 'no status')} (of {status}); the finished "
            "scenarios' rows are in results.csv, rerun with --resume"
        )
    try:
        client.wait_for_workers(n_workers, timeout=timeout)
    except TimeoutError:
        raise DaskWorkerError(
            f"--dask: after restarting worker {worker}, fewer than {n_workers} "
            f"workers within {timeout:g} s ({len(client.nthreads())} now); "
            "rerun with --resume"
        ) from None
    return True
