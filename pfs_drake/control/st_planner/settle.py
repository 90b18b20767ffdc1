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

The wall is a clearance price, so a robot that no plan (jerk-limited, on
the grid) keeps short of it is planned through it, and beyond the wall
every cell costs the same: the DP then takes the fastest profile. On
head_on-010 of the shipped campaign the robot leaves on the nominal at t =
0 (no track yet), and at 0.2 s, 0.41 m/s, the young track's wall stands at
0.20 m, the plans reach past it, and the robot stopped at 0.36 m inside
the true sweep (contact from 0.30 m), where braking at the limit at 0.2 s
stops at 0.13 m. `st_planner.stop_sigma_v` is the stop at the wall
(`stops_at_wall`): a young track whose velocity has been measured (sigma_v
below `stop_sigma_v`) holds the robot to its wall: a replan whose plan
reaches the wall brakes at the limit instead, when braking stops short of
it (a robot at rest stays at rest). A track's first estimate carries the
estimator's prior velocity spread (`estimator.initial_velocity_sigma`, 1
m/s; it has seen one position): its set touches the robot's own cell in
every scenario, and a stop there would brake every run. Its first update
brings sigma_v to ~0.49 m/s and the replan at 0.2 s sees 0.28 m/s (the
shipped sensor); the default `stop_sigma_v` is 0.4 m/s, clear of both (a
threshold at 0.5 would decide one-update tracks by the last percent of the
sensor's noise or rate): the stop waits for a velocity measurement, the
same rule as the controllers' (an obstacle is ignored until it is
measured), applied to its velocity. An absent obstacle has no track and
holds nothing.

**Following the sensor** (`st_planner.settle_factor` > 0, what the import
writes for recorded scenes). A fixed settle_sigma_v is a statement about
one sensor: a settled track's velocity sigma is 0.038 m/s on the shipped
one (20 Hz, 2 cm, the paper's process noise; the predicted covariance,
just before an update: 0.035 m/s just after one) and 0.53 m/s on the 54-car
US-101 scene's (10 Hz, the recording's process noise), where every track
stayed young for its whole life. With the factor a track is young while
its sigma_v is above settle_factor x the estimator's settled sigma_v (the
steady state of the Riccati recursion of its model, rate and noise:
`estimation.process_noise.steady_velocity_sigma`; 2.6 x 0.038 m/s is the
shipped 0.1 m/s). The stop's "velocity measured" is then the
estimator's update count, at least `STOP_UPDATES` updates since the
track's birth or re-initialization: the shipped stop_sigma_v (0.4 m/s)
lies between a track's first update (0.49 m/s) and its second (0.27 m/s;
20 Hz, 2 cm: 0.49, 0.27, 0.18, 0.14 m/s after updates 1-4), i.e. it waits
for the second; the count says so on any sensor.

Units: m, s.
"""

from __future__ import annotations

import numpy as np

from pfs_drake.estimation.models import worst_axis_sigma


def velocity_sigmas(covariances, rows) -> np.ndarray:
    """`covering.block_sigma(covariances[j], "velocity")` [m/s] of the
    obstacles `rows` (known covariances: 8x8 or 64-vectors), in one call:
    the covariances stacked and `worst_axis_sigma` of their velocity
    blocks, the same elementwise operations per obstacle as one
    `block_sigma` each, so the same values (one call per replan instead of
    one per obstacle: ~2 us each, ~5 % of a 50-obstacle replan)."""
    if len(rows) == 0:
        return np.zeros(0)
    P = np.stack([np.asarray(covariances[j], dtype=float).reshape(8, 8) for j in rows])
    return worst_axis_sigma(P[:, 2:4, 2:4])


def young(covariances, settle_sigma_v: float) -> np.ndarray:
    """Per obstacle whether its track is young: a known covariance (not
    None) whose velocity sigma_v [m/s] is above `settle_sigma_v` (0: none
    is young, the rule off)."""
    out = np.zeros(len(covariances), dtype=bool)
    if settle_sigma_v <= 0:
        return out
    rows = [j for j, cov in enumerate(covariances) if cov is not None]
    out[rows] = velocity_sigmas(covariances, rows) > settle_sigma_v
    return out


# The updates since a track's birth after which the stop counts its
# velocity as measured (module docstring, "Following the sensor").
STOP_UPDATES = 2


def measured(covariances, stop_sigma_v: float, updates=None) -> np.ndarray:
    """Per obstacle whether its track's velocity counts as measured for the
    stop at the wall: a known covariance (not None) whose sigma_v [m/s] is
    below `stop_sigma_v` (0: none, the stop off); with `updates` (per
    obstacle the estimator's update count, None where unknown) a count of
    at least `STOP_UPDATES` instead."""
    out = np.zeros(len(covariances), dtype=bool)
    if stop_sigma_v <= 0:
        return out
    by_sigma = []
    for j, cov in enumerate(covariances):
        if cov is None:
            continue
        if updates is not None and updates[j] is not None:
            out[j] = updates[j] >= STOP_UPDATES
        else:
            by_sigma.append(j)
    out[by_sigma] = velocity_sigmas(covariances, by_sigma) < stop_sigma_v
    return out


def stops_at_wall(s_prof: np.ndarray, s_brake: np.ndarray, s_wall: float) -> bool:
    """Whether a replan brakes at the wall at s_wall [m] (module docstring):
    the profile's positions s_prof [m] reach s_wall and the braking
    profile's s_brake [m] (maximum braking, then rest) stays below it."""
    return bool(np.max(s_prof) >= s_wall and np.max(s_brake) < s_wall)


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


__all__ = [
    "STOP_UPDATES",
    "measured",
    "stops_at_wall",
    "velocity_sigmas",
    "wall_cell",
    "young",
]
