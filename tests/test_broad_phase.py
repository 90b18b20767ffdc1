"""The s-t planner's occupancy broad phase (control/st_planner/occupancy.py,
issue 22) against the grid it skips.

Oracle: the occupancy of every obstacle computed on the whole grid
(`occupancy_levels_from_posed` without candidate cells, as before the broad
phase). Random obstacles, near the path and far from it, moving and at
rest, with finite and unknown (+inf) covariances: the three masks must be
equal bit for bit, and the broad phase must actually cull (else the test
would pass vacuously).
"""

import dataclasses

import numpy as np
import pytest

from pfs_drake.prediction.occupancy import (
    occupancy_levels_from_posed,
    pose_footprints,
    predict_poses,
)
from pfs_drake.sim.diagram import MakePfsDiagram

NUM_OBSTACLES = 12


@pytest.fixture(scope="module")
def planner(case_study):
    scenario, offline = case_study
    box = scenario.obstacles[0]
    extra = [
        dataclasses.replace(box, name=f"b{k}", position=[20.0 + k, -10.0])
        for k in range(NUM_OBSTACLES - 1)
    ]
    sc = dataclasses.replace(scenario, obstacles=[box, *extra])
    diagram, _ = MakePfsDiagram(sc, controller="st_planner", offline=offline)
    return diagram.GetSubsystemByName("pfs_controller").planner


def _brute_force(planner, estimates, covariances, times, s_min):
    """`occupancy_levels` without the broad phase (its loop as it was)."""
    n_s = len(planner.s_grid)
    i_lo = min(max(int(s_min / planner._ds), 0), n_s - 2)
    robot = planner.robot_grid.take(np.arange(i_lo, n_s))
    out = ([], [], [])
    for polygon, est, cov in zip(planner.obstacles, estimates, covariances):
        if est is None:
            for o in out:
                o.append(np.zeros((len(times), n_s), dtype=bool))
            continue
        # The planner's predicted set (its radius is tested on its own:
        # tests/test_st_robust.py, tests/test_st_graze.py).
        poses, inflation = planner.prediction.predict(est, cov, times)
        posed = pose_footprints(polygon, poses[:, 0], poses[:, 1], poses[:, 2])
        c, h, s = occupancy_levels_from_posed(
            robot, posed, planner.clearance, planner.clearance + inflation, core=0.0
        )
        pad = np.zeros((len(times), i_lo), bool)
        for o, x in zip(out, (s, h, c)):
            o.append(np.concatenate([pad, x], axis=1))
    return out


def _random_scene(planner, rng):
    path_xy = planner.robot_grid.centres
    estimates, covariances = [], []
    for j in range(NUM_OBSTACLES):
        kind = j % 4
        if kind == 3 and j > 3:
            estimates.append(None)  # unknown obstacle
            covariances.append(None)
            continue
        centre = path_xy[rng.integers(len(path_xy))]
        offset = rng.uniform(0.0, 1.5) if kind < 2 else rng.uniform(3.0, 8.0)
        angle = rng.uniform(0, 2 * np.pi)
        est = np.zeros(8)
        est[:2] = centre + offset * np.array([np.cos(angle), np.sin(angle)])
        est[2:4] = rng.normal(0.0, 0.3, 2) * (kind != 1)
        est[4:6] = rng.normal(0.0, 0.05, 2)
        est[6], est[7] = rng.uniform(-3, 3), rng.normal(0.0, 0.5)
        cov = np.diag(rng.uniform(1e-4, 1e-2, 8))
        if j == 2:
            cov = np.diag(np.full(8, np.inf))  # unbounded spread
        estimates.append(est)
        covariances.append(cov)
    return estimates, covariances


@pytest.mark.parametrize("seed", range(6))
def test_broad_phase_changes_no_cell(planner, seed):
    rng = np.random.default_rng(seed)
    estimates, covariances = _random_scene(planner, rng)
    s_min = float(rng.uniform(0.0, 0.8 * planner.s_f)) if seed % 2 else 0.0
    for times in (planner.tau, planner.tau[-1] + np.array([0.5, 1.0])):
        got = planner.occupancy_levels(estimates, covariances, times, s_min=s_min)
        want = _brute_force(planner, estimates, covariances, times, s_min)
        for g_level, w_level in zip(got, want):
            for g, w in zip(g_level, w_level):
                np.testing.assert_array_equal(g, w)


def test_broad_phase_culls_far_obstacles_and_cells(planner):
    rng = np.random.default_rng(0)
    estimates, covariances = _random_scene(planner, rng)
    predicted = [
        None if e is None else planner.prediction.predict(e, c, planner.tau)
        for e, c in zip(estimates, covariances)
    ]
    gaps = planner._block_gaps(predicted, 0)
    culled = [g is None for g, e in zip(gaps, estimates) if e is not None]
    assert any(culled) and not all(culled)
    # Of a kept obstacle, only some blocks' cells are evaluated.
    kept = next(j for j, g in enumerate(gaps) if g is not None)
    t_idx, _ = planner._candidate_cells(
        gaps[kept], np.full(len(planner.tau), planner.clearance), 0, len(planner.s_grid)
    )
    assert 0 < len(t_idx) < len(planner.tau) * len(planner.s_grid) / 4


def test_occupancy_candidate_cells_must_cover_the_occupied_ones(planner):
    """`cells` restricts the evaluation: a cell left out stays free (the
    caller's broad phase must be conservative; this shows it matters)."""
    est = np.zeros(8)
    est[:2] = planner.robot_grid.centres[100]
    poses, _ = predict_poses(est, np.eye(8) * 1e-4, planner.tau[:3])
    posed = pose_footprints(planner.obstacles[0], *poses.T)
    full = occupancy_levels_from_posed(planner.robot_grid, posed, 0.05, 0.1)
    none = occupancy_levels_from_posed(
        planner.robot_grid,
        posed,
        0.05,
        0.1,
        cells=(np.zeros(0, int), np.zeros(0, int)),
    )
    assert full[1].any() and not none[1].any()


@pytest.mark.parametrize("seed", range(3))
def test_row_extents_memo_seeded_for_culled_obstacles(planner, seed):
    """Within a replan (`row_extents`' memo active) the occupancy records
    the culled and unknown obstacles' masks as empty: every seeded entry is
    what `_row_extents` computes from the mask, and every obstacle's
    `row_extents` (seeded or not) equals it."""
    from pfs_drake.control.st_planner.occupancy import _row_extents

    rng = np.random.default_rng(seed)
    estimates, covariances = _random_scene(planner, rng)
    planner._extents = {}
    try:
        soft, hard, contact, further = planner.occupancy_graded(
            estimates, covariances, planner.tau, 0.0, (1.0, 0.5)
        )
        seeded = dict(planner._extents)
        assert seeded  # some obstacle was culled or unknown
        for occ, extents in seeded.values():
            assert not occ.any()
            for a, b in zip(extents, _row_extents(occ)):
                np.testing.assert_array_equal(a, b)
                assert a.dtype == b.dtype
        for masks in (soft, hard, contact, *further):
            for occ in masks:
                for a, b in zip(planner.row_extents(occ), _row_extents(occ)):
                    np.testing.assert_array_equal(a, b)
    finally:
        planner._extents = None
