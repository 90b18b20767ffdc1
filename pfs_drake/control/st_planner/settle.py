"""The start rule of the s-t planner for young tracks (`st_planner.settle_sigma_v`,
issue 23's grazing head-on lines, docs/results/st_planner_robust.md).

A track is *young* while the longest semi-axis of its velocity's 1-sigma
ellipse, sigma_v (`pfs_drake.prediction.covering.block_sigma`), is above
`settle_sigma_v` [m/s]: its velocity is still converging (on the shipped
sensor sigma_v is ~1 m/s at a track's first replan, 0.28 m/s at 0.2 s, 0.14
m/s at 0.5 s, 0.04 m/s settled), so where its predicted set lies along the
path moves by metres from one replan to the next. The robot does not move
towards what such a track may sweep: the *wall* is the lowest cell ahead
of the robot that a young track's predicted set (the inflated occupancy,
with `velocity_cover` the covering one) touches at any knot of the horizon,
and every cell from it on counts as occupied at the clearance level at
every knot. The plans then keep the robot able to stop short of the wall
(a plan that stays below it does so), and commit to moving past it only
once the track has settled (or where nothing else is left: the wall costs
what a clearance cell costs, not a contact).

An obstacle without a track (no estimate yet) makes no wall: it may be one
that is not there yet (a recorded scene's car), and the controllers ignore
an absent obstacle until its first measurement
(tests/test_trajectory_obstacle.py). Holding a robot at rest at t = 0,
before the first measurements, avoided one more head-on collision of the
shipped campaign (head_on-010), but it made such an obstacle hold the
robot: not done.

The wall never takes the robot's own cell or the next one: a position in
[s_i, s_{i+1}] touches both cells (`StPlanner.profile_blocked`), and a
robot may always stay where it is.

Units: m, s.
"""

from __future__ import annotations

import numpy as np

from pfs_drake.prediction.covering import block_sigma


def young(covariances, settle_sigma_v: float) -> np.ndarray:
    """Per obstacle whether its track is young: a known covariance (not
    None) whose velocity sigma_v [m/s] is above `settle_sigma_v` (0: none
    is young, the rule off)."""
    out = np.zeros(len(covariances), dtype=bool)
    if settle_sigma_v <= 0:
        return out
    for j, cov in enumerate(covariances):
        if cov is not None:
            out[j] = block_sigma(cov, "velocity") > settle_sigma_v
    return out


def wall_cell(occupancies, is_young, s_grid: np.ndarray, s0: float) -> int | None:
    """The first cell index of the wall (module docstring) for a robot at
    s0 [m], or None when no young track's occupancy ((n_t, n_s) bool per
    obstacle) touches a cell ahead of it. At least the cell after the one
    after the robot's."""
    i0 = int(np.clip(np.searchsorted(s_grid, s0, side="right") - 1, 0, len(s_grid) - 1))
    first = None
    for occ, y in zip(occupancies, is_young):
        if not y:
            continue
        cols = np.flatnonzero(occ.any(axis=0)[i0:])
        if len(cols):
            j = i0 + int(cols[0])
            first = j if first is None else min(first, j)
    if first is None:
        return None
    first = max(first, i0 + 2)
    return first if first < len(s_grid) else None


__all__ = ["wall_cell", "young"]
