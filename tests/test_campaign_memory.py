"""A campaign's memory: what one worker process keeps per scenario.

pydrake keeps every diagram of Python systems alive after its run (drake
issues 22515 and 23161; `pfs_drake.campaign.memory`), so a process that runs
many scenarios grows; the campaign empties the leaked systems' Python
attributes after each run (`release_systems`) and replaces its worker
processes every `TASKS_PER_WORKER` scenarios. The test runs scenarios in one
worker process (forked from the preloaded server) exactly as `--workers 1`
does (`runner.restarting_pool` of `runner.run_scenario`) and reads the
worker's own VmRSS (/proc/self/status) after each.
"""

from __future__ import annotations

import copy
import os

import pytest

from pfs_drake.campaign import memory, runner
from pfs_drake.campaign.spec import check_campaign, load_campaign

SHIPPED = os.path.join(
    os.path.dirname(__file__), "..", "diagrams", "campaigns", "crossings.yaml"
)
N = 10  # scenarios run by the one worker
FIRST = 4  # growth is measured from after run FIRST (imports and first-use
# caches of pydrake, scipy and the planner settle in the first few runs)
# Bound on the growth from run FIRST to run N: (N - FIRST) runs x 5 MB, 1.5x
# the ~3.3 MB per run measured with `release_systems` (the C++ diagrams and
# contexts that pydrake keeps), plus 10 MB for glibc's arenas, which take and
# return memory in steps of ~1-8 MB (the noise between identical runs).
# Measured when written (VmRSS after runs 1..10): with release 194, 200, 203,
# 205, 207, 209, 212, 218, 220, 225 MB (+20 MB from run 4); without it (the
# leak present) 207, 219, 232, 245, 256, 268, 280, 296, 308, 322 MB (+77 MB,
# ~12.8 MB per run), which `test_the_bound_sees_the_leak` checks.
BOUND_MB = (N - FIRST) * 5.0 + 10.0

# One xdist worker runs the whole file (the addopts' --dist loadgroup): the
# module fixture would otherwise run once per worker, two pydrake campaigns
# and a Dask cluster at once on a small machine. (pytest-timeout is not a
# dependency: the Dask waits are bounded by `dask_results` itself.)
pytestmark = [
    pytest.mark.skipif(
        not os.path.isfile("/proc/self/status"),
        reason="reads VmRSS from /proc (Linux)",
    ),
    pytest.mark.xdist_group("campaign_memory"),
]


def memory_spec():
    """crossings.yaml's families on short paths, a coarse grid, no wheel
    allocation, controllers pfs and st_planner: N scenarios."""
    spec = copy.deepcopy(load_campaign(SHIPPED))
    spec.controllers = ["pfs", "st_planner"]
    spec.base.plan.grid_points = 150
    spec.base.controller.allocation_formulation = "none"
    spec.base.controller.allocation_period = None
    spec.path.length = [5.0, 6.0]
    for f in spec.families:
        f.count = 2
    check_campaign(spec)
    return spec


def leaky_run_scenario(spec, index, controllers, runs_dir):
    """`run_scenario` without `release_systems` (the leak as pydrake has it)."""
    runner.release_systems = lambda diagram: 0
    return runner.run_scenario(spec, index, controllers, runs_dir)


def worker_resident_sets(fn) -> tuple[list[float], set[int]]:
    """VmRSS [MB] of the one worker after each of N scenarios run by `fn`
    in `restarting_pool` with one worker, and the worker pids seen."""
    spec = memory_spec()
    tasks = {i: (fn, spec, i, spec.controllers, None) for i in range(N)}

    def failed(index, e):
        raise AssertionError(f"scenario {index}: {e}")

    results = list(
        runner.restarting_pool(memory.with_count, tasks, 1, failed, tasks_per_worker=N)
    )
    for res, _ in results:
        assert not any(r["error"] for r in res["rows"]), res["rows"]
    infos = sorted((info for _, info in results), key=lambda info: info["task"])
    assert [info["task"] for info in infos] == list(range(1, N + 1))
    return [info["rss_mb"] for info in infos], {info["pid"] for info in infos}


@pytest.fixture(scope="module")
def released():
    return worker_resident_sets(runner.run_scenario)


def test_a_worker_keeps_little_per_scenario(released):
    rss, pids = released
    assert len(pids) == 1 and os.getpid() not in pids  # one worker process
    growth = rss[-1] - rss[FIRST - 1]
    assert growth < BOUND_MB, f"VmRSS after each run [MB]: {rss}"


def test_the_bound_sees_the_leak(released):
    # The same runs with the leaked systems' attributes kept: the bound above
    # fails. (If this starts failing after a drake upgrade, pydrake no longer
    # leaks diagrams of Python systems: see `memory`.)
    rss, _ = worker_resident_sets(leaky_run_scenario)
    growth = rss[-1] - rss[FIRST - 1]
    assert growth > BOUND_MB, f"VmRSS after each run [MB]: {rss}"
    assert growth > 2 * (released[0][-1] - released[0][FIRST - 1])


def test_release_systems_empties_every_system_of_a_diagram():
    from pydrake.systems.framework import DiagramBuilder, LeafSystem

    class Payload(LeafSystem):
        def __init__(self):
            super().__init__()
            self.table = list(range(1000))
            self.DeclareVectorOutputPort("y", 1, self.CalcY)

        def CalcY(self, context, output):
            output.SetAtIndex(0, len(self.table))

    inner = DiagramBuilder()
    inner.AddSystem(Payload())
    builder = DiagramBuilder()
    builder.AddSystem(inner.Build())
    outer_leaf = builder.AddSystem(Payload())
    diagram = builder.Build()
    inner_leaf = diagram.GetSystems()[0].GetSystems()[0]
    assert inner_leaf.table == outer_leaf.table == list(range(1000))
    dut = memory.release_systems
    assert dut(diagram) >= 2  # the Payloads (and what pybind11 put on diagrams)
    for system in (diagram, inner_leaf, outer_leaf, *diagram.GetSystems()):
        assert system.__dict__ == {}
    assert dut(diagram) == 0  # nothing left


def test_dask_workers_are_restarted_after_their_tasks():
    # One single-threaded worker, one task per process: every task runs in a
    # fresh process (its nanny restarted it), and the results all come back.
    pytest.importorskip("dask.distributed")
    from pfs_drake.campaign.dask_pool import dask_client, dask_results

    client, cluster = dask_client(local_workers=1)
    try:
        tasks = {k: () for k in range(3)}

        def failed(key, e):
            raise AssertionError(f"task {key}: {e}")

        dut = dask_results(client, os.getpid, tasks, failed, tasks_per_worker=1)
        pids = list(dut)
    finally:
        client.close()
        cluster.close()
    assert len(pids) == 3 and len(set(pids)) == 3
    assert os.getpid() not in pids


def test_dask_tasks_run_once_across_worker_restarts(tmp_path, monkeypatch):
    # Each task appends its key to a file: 4 tasks on one worker restarted
    # every 2 tasks run 4 times in all. (Restarting a worker while the client
    # still held a finished task's future made the scheduler recompute that
    # task on the fresh worker: 7 runs.)
    pytest.importorskip("dask.distributed")
    import subprocess

    from pfs_drake.campaign.dask_pool import DaskWorkerError, dask_client, dask_results

    log = tmp_path / "runs.txt"
    tasks = {k: (["sh", "-c", f"echo {k} >> {log}"],) for k in range(4)}

    def failed(key, e):
        raise AssertionError(f"task {key}: {e}")

    client, cluster = dask_client(local_workers=1)
    try:
        dut = dask_results(client, subprocess.run, tasks, failed, tasks_per_worker=2)
        done = list(dut)
        assert sorted(r.returncode for r in done) == [0] * 4
        assert sorted(log.read_text().split()) == ["0", "1", "2", "3"]
        # Every wait is bounded: a restart that is not "OK" names the worker,
        worker = next(iter(client.nthreads()))
        monkeypatch.setattr(
            client, "restart_workers", lambda ws, **kw: {ws[0]: "timed out"}
        )
        dut = dask_results(client, subprocess.run, tasks, failed, tasks_per_worker=1)
        with pytest.raises(DaskWorkerError, match=f"restarting worker {worker} "):
            list(dut)
        # and a task that does not finish in time is an error, not a hang.
        slow = {0: (["sleep", "5"],)}
        dut = dask_results(client, subprocess.run, slow, failed, result_timeout=0.5)
        with pytest.raises(DaskWorkerError, match="no task finished in 0.5 s"):
            list(dut)
    finally:
        client.close()
        cluster.close()


def test_a_dask_worker_of_two_threads_is_restarted_between_its_tasks(tmp_path):
    # One worker of 2 threads, restarted every 2 tasks: it is never
    # restarted while it runs a task (that task would run again), and it
    # is restarted between the tasks (it takes no new task while it is due;
    # it ran at most 3 tasks per process, so at least 2 restarts). Each of
    # the 6 tasks (of 0.2 s and 0.5 s in turn, so that they overlap) runs
    # once.
    pytest.importorskip("dask.distributed")
    import subprocess

    from dask.distributed import Client, LocalCluster

    from pfs_drake.campaign.dask_pool import dask_results

    log = tmp_path / "runs.txt"
    cmd = "sleep {t}; echo {k} >> {log}"
    tasks = {
        k: (["sh", "-c", cmd.format(t=(0.2, 0.5)[k % 2], k=k, log=log)],)
        for k in range(6)
    }

    def failed(key, e):
        raise AssertionError(f"task {key}: {e}")

    cluster = LocalCluster(
        n_workers=1, threads_per_worker=2, processes=True, dashboard_address=None
    )
    client = Client(cluster)
    restarts = []
    real = client.restart_workers

    def restart_workers(workers, **kw):
        restarts.append(workers)
        return real(workers, **kw)

    client.restart_workers = restart_workers
    try:
        done = list(dask_results(client, subprocess.run, tasks, failed, 2))
    finally:
        client.close()
        cluster.close()
    assert sorted(r.returncode for r in done) == [0] * 6
    assert sorted(log.read_text().split()) == [str(k) for k in range(6)]
    assert len(restarts) >= 2, restarts  # the worker's memory stays bounded


def test_memory_profile_of_recycled_and_of_growing_processes():
    # Recycled: a fresh process every 5 tasks, 100 MB + 2 MB per task of its
    # own: window peaks constant (slope 0), 2 MB per task within a process.
    recycled = [
        {"pid": k // 5, "task": k % 5 + 1, "rss_mb": 100.0 + 2.0 * (k % 5 + 1)}
        for k in range(40)
    ]
    dut = memory.memory_profile(recycled, window=5)
    assert dut["tasks"] == 40 and dut["processes"] == 8
    assert dut["window_peaks_mb"] == [110.0] * 8 and dut["peak_mb"] == 110.0
    assert dut["slope_mb_per_1000_tasks"] == pytest.approx(0.0, abs=1e-9)
    assert dut["within_process_mb_per_task"] == pytest.approx(2.0, rel=1e-12)
    # One process growing 3 MB per task: window peaks 3 MB x window apart,
    # so the slope is 3 MB per task = 3000 MB per 1,000 tasks.
    growing = [{"pid": 1, "task": k + 1, "rss_mb": 50.0 + 3.0 * k} for k in range(40)]
    dut = memory.memory_profile(growing, window=10)
    assert dut["slope_mb_per_1000_tasks"] == pytest.approx(3000.0, rel=1e-9)
    assert dut["within_process_mb_per_task"] == pytest.approx(3.0, rel=1e-12)
    with pytest.raises(ValueError, match="window must be >= 1"):
        memory.memory_profile(growing, window=0)


@pytest.mark.parametrize(
    "flags, message",
    [
        (["--workers", "2"], "--in-process runs here: not with --workers 2"),
        (["--dask-local", "1"], "--in-process runs here: not with --dask"),
    ],
)
def test_in_process_with_workers_or_dask_is_refused(tmp_path, capsys, flags, message):
    from pfs_drake.app.cli import main

    out = tmp_path / "out"
    assert main(["campaign", SHIPPED, "--out", str(out), "--in-process", *flags]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()  # refused before anything is written


def test_memory_of_soak_rows_orders_each_process_by_its_tasks():
    # soak.csv is sorted by scenario, not by completion: the profile orders
    # the scenarios by (process, its task count), one sample per scenario
    # (the rows of its other controllers carry the same sample).
    from pfs_drake.campaign.soak import memory_of_rows

    rows = []
    for index in range(20):
        pid, task = 100 + index % 2 * 1 + index // 10 * 2, index // 2 % 5 + 1
        for c in ("pfs", "nominal"):
            rss = 100.0 + 2.0 * task
            rows.append(
                {"index": index, "controller": c, "worker_pid": pid}
                | {"worker_task": task, "rss_mb": rss}
            )
    rows.reverse()
    dut = memory_of_rows(rows, window=10)
    assert dut["tasks"] == 20 and dut["processes"] == 4
    assert dut["window_peaks_mb"] == [110.0, 110.0]
    assert dut["within_process_mb_per_task"] == pytest.approx(2.0, rel=1e-12)


def test_the_minimal_reproduction_frees_released_systems():
    # analysis/pydrake_leak.py: a plain system dropped from a simulated
    # diagram stays alive (pydrake's leak) unless its diagram was released.
    import importlib.util

    path = os.path.join(os.path.dirname(__file__), "..", "analysis", "pydrake_leak.py")
    spec = importlib.util.spec_from_file_location("pydrake_leak", path)
    leak = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(leak)
    assert leak.run("alone_plain", 3)[0] == 0
    assert leak.run("released", 3)[0] == 0
    assert leak.run("diagram", 3)[0] == 3  # drake 1.51.1 (issue 23161)
