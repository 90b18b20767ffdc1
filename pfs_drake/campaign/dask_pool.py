"""A campaign's tasks on Dask: the client, and results whose workers are
restarted after `TASKS_PER_WORKER` tasks each (pydrake's diagrams of Python
systems never die: `memory`)."""

from __future__ import annotations

from pfs_drake.campaign.memory import TASKS_PER_WORKER, with_count

DASK_CONNECT_TIMEOUT = "20s"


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


def dask_results(client, fn, tasks: dict, on_error, tasks_per_worker=None):
    """Yield fn(*args) for each {key: args} of `tasks` run on the Dask
    `client`'s workers, in completion order; a task's own exception yields
    on_error(key, exception) instead. The caller, who connected the client,
    closes it.

    At most as many tasks are in flight as the cluster has threads, so that
    a worker whose task has just finished has no other: a worker with a
    nanny that has run `tasks_per_worker` tasks (default `TASKS_PER_WORKER`)
    is then restarted by its nanny, a fresh process (the scheduler sees it
    leave and come back; a task it held would run again elsewhere). A
    worker without a nanny is never restarted (restarting it would only
    close it): its memory is then bounded by whoever deploys it."""
    from dask.distributed import as_completed

    per_worker = TASKS_PER_WORKER if tasks_per_worker is None else tasks_per_worker
    if per_worker < 1:
        raise ValueError(f"tasks_per_worker must be >= 1, got {per_worker}")
    pending = list(tasks.items())
    running = as_completed()
    keys = {}

    def fill():
        slots = max(1, sum(client.nthreads().values()))
        while pending and running.count() < slots:
            key, args = pending.pop(0)
            fut = client.submit(counted_task, fn, *args, pure=False)
            keys[fut.key] = key
            running.add(fut)

    fill()
    try:
        for fut in running:
            key = keys.pop(fut.key)
            info = None
            try:
                res, info = fut.result()
            except Exception as e:
                res = on_error(key, e)
            if info and info["nanny"] and info["task"] >= per_worker:
                client.restart_workers([info["worker"]], raise_for_error=False)
            fill()
            yield res
    finally:
        for fut in list(running.futures):
            fut.cancel()
