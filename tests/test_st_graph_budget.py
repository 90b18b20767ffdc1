"""The s-t graph's grid within its cell budget (pfs_drake/app/st_graph.py
`grid_steps`): a recorded scene of dozens of obstacles over hundreds of
metres ran out of memory at the fixed 0.02 s x 0.02 m grid."""

from __future__ import annotations

import pytest

from pfs_drake.app.st_graph import MAX_GRID_CELLS, ST_DS, ST_DT, grid_steps


def cells(duration, length, obstacles, dt, ds):
    return (duration / dt + 1.0) * (length / ds + 1.0) * obstacles


def test_small_runs_keep_the_fine_grid():
    # The case study's size (a few metres, ~10 s, 3 obstacles): unchanged.
    assert grid_steps(12.0, 6.0, 3) == (ST_DT, ST_DS)


@pytest.mark.parametrize(
    "duration, length, obstacles",
    [(16.6, 241.2, 54), (10.0, 24.8, 22), (60.0, 1000.0, 64), (3.1, 56.95, 12)],
)
def test_large_runs_are_coarsened_to_the_budget(duration, length, obstacles):
    dt, ds = grid_steps(duration, length, obstacles)
    assert dt >= ST_DT and ds >= ST_DS
    assert dt / ds == pytest.approx(ST_DT / ST_DS)  # one factor for both
    # Within the budget, and not coarser than needed: the +1 end cells make
    # the count a little below the budget at the chosen factor.
    assert cells(duration, length, obstacles, dt, ds) <= MAX_GRID_CELLS * 1.0001
    if dt > ST_DT:
        assert cells(duration, length, obstacles, dt, ds) > 0.9 * MAX_GRID_CELLS
