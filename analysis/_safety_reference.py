"""The safety sets' code as of 80db26f (before issue 22's sixth round made
them cheap), kept as the oracle: `bench_safety_sets.py` and
tests/test_st_safety_exact.py check the package's `return_mask`,
`reachable_mask`, `guard_mask` and `held_guard` against these replan for
replan (the same cells, hence the same plans). Not used by the package.

Units: m, s.
"""

from __future__ import annotations

import math

import numpy as np

from pfs_drake.control.st_planner.reach import reach_radius, track_bound
from pfs_drake.control.st_planner.returns import (
    STEP,
    ReturnSets,
    heading_state,
    return_interval,
)
from pfs_drake.prediction.occupancy import (
    PosedFootprints,
    occupancy_levels_from_posed,
    pose_footprints,
)


def return_mask(
    robot_grid,
    footprint,
    estimate,
    covariance,
    a_m: float,
    times,
    clearance: float,
    i_lo: int = 0,
    step: float = STEP,
    bounds=None,
) -> np.ndarray:
    """(n_t, n_s) bool: the cells (from cell i_lo on) whose robot footprint
    (`robot_grid`, n_s posed footprints) is closer than clearance [m] (up
    to step / 2 more, module docstring) to the obstacle's `footprint`
    (`ConvexPolygon`, body frame) at the estimate's position and yaw,
    swept along its heading over `return_interval` at each of `times`
    [s]. `bounds` is ignored (the package's narrow phase takes it)."""
    if not step > 0:
        raise ValueError(f"step must be positive [m], got {step}")
    e, u, _, _, _ = heading_state(estimate, covariance)
    x = np.asarray(estimate, dtype=float)
    p, yaw = x[0:2], float(x[6])
    n_s = len(robot_grid)
    lo, hi = return_interval(u, a_m, times)
    out = np.zeros((len(lo), n_s), dtype=bool)
    if i_lo >= n_s:
        return out
    # Only the copies whose disc can come within the threshold of a cell's
    # disc: along e, the cells' centres' span grown by both discs and the
    # threshold; across e, cells farther than that are never near.
    reach = robot_grid.radius + float(np.sqrt((footprint.vertices**2).sum(1)).max())
    reach += clearance + step
    rel = robot_grid.centres[i_lo:] - p
    along = rel @ e
    across = rel @ np.array([-e[1], e[0]])
    close = np.abs(across) <= reach
    if not np.any(close):
        return out
    x_min = max(float(lo.min()), float(along[close].min()) - reach)
    x_max = min(float(hi.max()), float(along[close].max()) + reach)
    if x_min > x_max + step:
        return out
    j0 = math.floor(x_min / step)
    xs = (j0 + np.arange(math.ceil(x_max / step) - j0 + 1)) * step
    copies = pose_footprints(
        footprint, p[0] + xs * e[0], p[1] + xs * e[1], np.full(len(xs), yaw)
    )
    threshold = clearance + 0.5 * step
    g = robot_grid
    sub = PosedFootprints(
        g.vertices[i_lo:],
        g.normals[i_lo:],
        g.offsets[i_lo:],
        g.centres[i_lo:],
        g.radius,
    )
    # Only the (copy, cell) pairs of the close cells whose centres lie
    # within `reach` along e: every other pair's centres are farther apart
    # than both discs and the threshold (a road car's interval spans
    # hundreds of copies, the path hundreds of cells).
    rows = np.flatnonzero(close)
    first = np.maximum(np.floor((along[rows] - reach) / step).astype(int) - j0, 0)
    last = np.minimum(
        np.ceil((along[rows] + reach) / step).astype(int) - j0, len(xs) - 1
    )
    n = np.maximum(last - first + 1, 0)
    starts = np.repeat(np.cumsum(n) - n, n)
    t_idx = np.arange(int(n.sum())) - starts + np.repeat(first, n)
    s_idx = np.repeat(rows, n)
    near = occupancy_levels_from_posed(
        sub, copies, threshold, threshold, cells=(t_idx, s_idx)
    )[0]
    # The interval's own ends, at every knot: with the grid's copies
    # inside it no point of it is farther than step / 2 from a copy.
    knots = (np.repeat(np.arange(len(lo)), len(rows)), np.tile(rows, len(lo)))
    for end in (lo, hi):
        at = pose_footprints(
            footprint, p[0] + end * e[0], p[1] + end * e[1], np.full(len(end), yaw)
        )
        out[:, i_lo:] |= occupancy_levels_from_posed(
            sub, at, threshold, threshold, cells=knots
        )[0]
    # Prefix counts over the copies: knot k holds cell s when a copy with
    # x_j in [lo_k, hi_k] is near it.
    count = np.vstack([np.zeros((1, near.shape[1]), int), np.cumsum(near, axis=0)])
    j_lo = np.clip(np.ceil(lo / step - 1e-9).astype(int) - j0, 0, None)
    j_hi = np.minimum(np.floor(hi / step + 1e-9).astype(int) - j0, len(xs) - 1)
    for k in np.flatnonzero(j_hi >= j_lo):
        out[k, i_lo:] |= count[j_hi[k] + 1] > count[j_lo[k]]
    return out


def reachable_mask(
    robot_grid, footprints, predicted, radius: np.ndarray, i_lo: int
) -> np.ndarray:
    """(n_t, n_s) bool: the cells (from cell i_lo on) whose robot footprint
    (`robot_grid`, n_s posed footprints) is closer than radius[k] [m] to some
    obstacle's predicted footprint at knot k: `footprints` the obstacles'
    `ConvexPolygon`s (body frame), `predicted` per obstacle None (unknown)
    or (poses (n_t, 3) [x, y, yaw], ...) as `_StOccupancy._predict_all`.
    Only the knots with radius > 0 are evaluated (the others, t = 0 and
    those past the guard's horizon, are False: the contact set covers
    t = 0)."""
    n_s = len(robot_grid)
    radius = np.asarray(radius, dtype=float)
    out = np.zeros((len(radius), n_s), dtype=bool)
    rows = np.flatnonzero(radius > 0)
    if len(rows) == 0 or i_lo >= n_s:
        return out
    # Every (knot, cell) pair from i_lo on: the disc culling inside
    # `occupancy_levels_from_posed` drops the far ones before any polygon
    # distance is computed.
    t_idx = np.repeat(np.arange(len(rows)), n_s - i_lo)
    s_idx = np.tile(np.arange(i_lo, n_s), len(rows))
    for footprint, pred in zip(footprints, predicted):
        if pred is None:
            continue
        poses = np.asarray(pred[0], dtype=float)[rows]
        posed = pose_footprints(footprint, poses[:, 0], poses[:, 1], poses[:, 2])
        _, near = occupancy_levels_from_posed(
            robot_grid, posed, 0.0, radius[rows], cells=(t_idx, s_idx)
        )
        out[rows] |= near
    return out


def guard_mask(
    planner, estimates, covariances, s0: float, keep_out_of=None
) -> np.ndarray | None:
    """The guard's cells (N+1, n_s) of a `StPlanner` replan from s0 [m]
    (`reachable_mask` about its own prediction at its knots, from the
    robot's cell on), or None with the guard off or no known obstacle.
    With `reach_bound: estimate` each track's a_max is `track_bound`, and
    with keep_out_of (a profile's s [m] at the knots) a track whose cells
    that profile touches is left out: one fast track's large ring does not
    drop the others' guard (`held_guard`)."""
    p = planner.params
    if not p.guard_on or all(e is None for e in estimates):
        return None
    radius = reach_radius(planner.tau, p.reach_acceleration, p.reach_held)
    # Only the guarded knots are predicted (the rest are never evaluated).
    rows = np.flatnonzero(planner.tau <= p.reach_held + 1e-9)
    predicted = planner._predict_all(estimates, covariances, planner.tau[rows])
    full = [
        None if x is None else (_spread(x[0], rows, len(radius)),) for x in predicted
    ]
    i_lo = min(max(int(s0 / planner._ds), 0), len(planner.s_grid) - 1)
    if p.reach_bound == "fixed":
        return reachable_mask(planner.robot_grid, planner.obstacles, full, radius, i_lo)
    out = None
    for j, pred in enumerate(full):
        if pred is None:
            continue
        a = max(p.reach_acceleration, track_bound(estimates[j], covariances[j]))
        r = reach_radius(planner.tau, a, p.reach_held)
        m = reachable_mask(planner.robot_grid, [planner.obstacles[j]], [pred], r, i_lo)
        if keep_out_of is not None and planner.profile_blocked(m, keep_out_of):
            continue
        out = m if out is None else out | m
    return out


def held_guard(planner, estimates, covariances, s0: float, v0: float):
    """`guard_mask` of a replan from (s0 [m], v0 [m/s]) while braking at the
    limit keeps out of it (module docstring), else None. With `reach_bound:
    fixed` the union is held or dropped whole (the guard as first built);
    with `estimate` each track's cells are held or dropped on their own (a
    profile touches a union of masks exactly when it touches one of them,
    so the cells kept are the largest held set)."""
    p = planner.params
    if not p.guard_on or all(e is None for e in estimates):
        return None
    brake = planner.brake_profile(s0, v0)[0]
    if p.reach_bound == "estimate":
        return guard_mask(planner, estimates, covariances, s0, keep_out_of=brake)
    reach = guard_mask(planner, estimates, covariances, s0)
    if reach is not None and planner.profile_blocked(reach, brake):
        return None
    return reach


def _spread(poses, rows, n_t: int) -> np.ndarray:
    """poses (len(rows), 3) at the knots `rows` of n_t, as (n_t, 3) (the
    other knots' rows zero: never read, their radius is not positive)."""
    out = np.zeros((n_t, 3))
    out[rows] = poses
    return out


def return_masks(robot_grid, tracks, times, clearance, i_lo=0, step=STEP):
    """The 80db26f `return_mask` of each track (footprint, estimate,
    covariance, a_m, bounds), one by one (as `ReturnSets.mask` then)."""
    return [
        return_mask(robot_grid, f, est, cov, a_m, times, clearance, i_lo, step)
        for f, est, cov, a_m, _ in tracks
    ]


class ReferenceReturnSets(ReturnSets):
    """`ReturnSets` whose per-track set is the 80db26f `return_mask`."""

    _return_masks = staticmethod(return_masks)
