"""The short-horizon reachability guard of the s-t planner
(`st_planner.reach_acceleration`, `reach_horizon`; issue 23's falsified
crossing, docs/results/st_planner_robust.md).

The planner predicts each obstacle by extrapolating its estimate (p + v t
by default). An obstacle whose acceleration is not zero leaves that line:
with |a| <= a_max its position at time t is within

    r(t) = a_max t^2 / 2

of the extrapolation (the displacement of x'' = a(t), x(0) = x'(0) = 0,
integrated twice: |x(t)| <= int_0^t int_0^tau |a| = a_max t^2 / 2, reached
by a constant acceleration of size a_max in a fixed direction). The set of
positions the obstacle can reach by time t is the extrapolated footprint
grown by r(t) (a Minkowski sum with a disc), and a robot footprint farther
than r(t) from the extrapolated footprint cannot be touched at t by any
motion inside the bound.

The falsifier's worst crossing was such an obstacle: it decelerated at
0.094 m/s^2, stopped just past the path and came back along its line into
the robot, which had pulled up behind it and waited at rest 0.2-0.3 m from
where the constant-velocity prediction held it. `acceleration_bound` widens
the inflated set by the same r(t), but the inflated set is a price the
plans may pay, so the robot parked in it. The guard makes the reachable
set a *hard* level near the robot in time: a cell of knot t <=
`reach_horizon` whose robot footprint is closer than r(t) to an obstacle's
predicted footprint (`reachable_mask`) counts as a clearance cell (the
plans keep out of it as they keep the clearance), and the DP prices
crossing it at `_REACH` (ten clearance transitions; the sum over the guard
stays below the price that makes a replan brake, `params._REACH`).

It holds only while braking at the limit keeps out of it (the replan's
fail-safe manoeuvre; `StPlanner.plan`): a robot the guard has grown over
(it never reverses: at rest beside an obstacle that may come back) has no
plan that keeps out, and priced there the guard drove it forwards, past
the obstacle, to leave the ring sooner (measured: a 6 s guard turned a
-0.23 m contact into -0.40 m). Then the replan is the plain one.

Beyond `reach_horizon` the prediction is the plain one: the radius grows
with t^2 (3.2 m at 8 s for 0.1 m/s^2), and over the whole horizon it would
hold every robot back from every crossing (the `acceleration_bound`
measurement, the results page). Inside it, a plan that keeps out of the
guard stays clear of every obstacle motion within the bound for
`reach_horizon`, from a state that can brake out of it; the default 4 s is
longer than the robot's stopping time (1.8 s from 1.8 m/s on the campaigns'
robot, U2 / m = 1 m/s^2). No finite horizon makes a robot that never
reverses safe against an obstacle that may come back at any later time:
the guard keeps it back from where one can within reach_horizon.

Units: m, s.
"""

from __future__ import annotations

import numpy as np

from pfs_drake.control.st_planner.near import near_pairs
from pfs_drake.control.st_planner.occupancy import (
    _BLOCK,
    _BROAD_MARGIN,
    _block_cells,
)
from pfs_drake.prediction.covering import block_sigma
from pfs_drake.prediction.occupancy import pose_footprints


def reach_radius(times, a_max: float, horizon: float) -> np.ndarray:
    """r(t) = a_max t^2 / 2 [m] at `times` (n_t,) [s] up to `horizon` [s],
    -inf after it (no cell is guarded there) (module docstring)."""
    t = np.asarray(times, dtype=float)
    r = 0.5 * float(a_max) * t * t
    return np.where(t <= horizon + 1e-9, r, -np.inf)


def reachable_mask(
    robot_grid, footprints, predicted, radius: np.ndarray, i_lo: int, blocks=None
) -> np.ndarray:
    """(n_t, n_s) bool: the cells (from cell i_lo on) whose robot footprint
    (`robot_grid`, n_s posed footprints) is closer than radius[k] [m] to some
    obstacle's predicted footprint at knot k: `footprints` the obstacles'
    `ConvexPolygon`s (body frame), `predicted` per obstacle None (unknown)
    or (poses (n_t, 3) [x, y, yaw], ...) as `_StOccupancy._predict_all`.
    Only the knots with radius > 0 are evaluated (the others, t = 0 and
    those past the guard's horizon, are False: the contact set covers
    t = 0). `blocks`: the grid's block discs (`_StOccupancy._robot_blocks`)
    for the broad phase (`_guard_cells`), or None: every pair evaluated
    (the same cells either way)."""
    radius = np.asarray(radius, dtype=float)
    out = np.zeros((len(radius), len(robot_grid)), dtype=bool)
    for footprint, pred in zip(footprints, predicted):
        if pred is not None:
            _or_track(out, robot_grid, footprint, pred[0], radius, i_lo, blocks)
    return out


def _or_track(out, robot_grid, footprint, poses, radius, i_lo: int, blocks) -> bool:
    """out |= one track's `reachable_mask` (poses (n_t, 3), radius (n_t,)
    [m]); whether it has any cell."""
    n_s = len(robot_grid)
    rows = np.flatnonzero(radius > 0)
    if len(rows) == 0 or i_lo >= n_s:
        return False
    poses = np.asarray(poses, dtype=float)[rows]
    cells = _guard_cells(poses, radius[rows], footprint, i_lo, n_s, blocks)
    if cells is None:
        return False
    posed = pose_footprints(footprint, poses[:, 0], poses[:, 1], poses[:, 2])
    t, s = near_pairs(robot_grid, posed, radius[rows], *cells)
    out[rows[t], s] = True
    return len(t) > 0


def _guard_cells(poses, radius, footprint, i_lo: int, n_s: int, blocks):
    """(knot, cell) pairs to evaluate for one track, poses (n, 3) and radius
    (n,) [m] at its guarded knots, or None when none can be within radius:
    with `blocks` (first cells, disc centres, disc radii) only the cells of
    the blocks whose disc comes within radius[k] of the footprint's
    enclosing disc at knot k (a cell's own disc gap in `near_pairs` is at
    least its block's, by the triangle inequality; `_BROAD_MARGIN` covers
    the rounding, and a non-finite pose keeps its blocks), else all cells
    from i_lo on."""
    n = len(radius)
    if blocks is None:
        return np.repeat(np.arange(n), n_s - i_lo), np.tile(np.arange(i_lo, n_s), n)
    first, centres, radii = blocks
    keep = first + _BLOCK > i_lo
    first, centres, radii = first[keep], centres[keep], radii[keep]
    r_obs = float(np.sqrt((footprint.vertices**2).sum(axis=1)).max())
    dx = poses[:, 0:1] - centres[None, :, 0]
    dy = poses[:, 1:2] - centres[None, :, 1]
    gap = np.sqrt(dx * dx + dy * dy) - radii - r_obs - _BROAD_MARGIN
    k, b = np.nonzero(~(gap >= radius[:, None]))
    if len(k) == 0:
        return None
    return _block_cells(k, first[b], i_lo, n_s)


def guard_mask(
    planner, estimates, covariances, s0: float, keep_out_of=None
) -> np.ndarray | None:
    """The guard's cells (N+1, n_s) of a `StPlanner` replan from s0 [m]
    (`reachable_mask` about its own prediction at its knots, from the
    robot's cell on), or None with the guard off or no known obstacle.
    With `reach_bound: estimate` each track's a_max is `track_bound`, and
    with keep_out_of (a profile's s [m] at the knots) a track whose cells
    that profile touches is left out: one fast track's large ring does not
    drop the others' guard (`held_guard`). The tracks whose ring cannot
    reach the path's blocks are skipped by the broad phase
    (`_guard_cells`): the same cells as evaluating every pair."""
    p = planner.params
    if not p.guard_on or all(e is None for e in estimates):
        return None
    radius = reach_radius(planner.tau, p.reach_acceleration, p.reach_held)
    # Only the guarded knots are predicted (the rest are never evaluated).
    rows = np.flatnonzero(planner.tau <= p.reach_held + 1e-9)
    predicted = planner._predict_all(estimates, covariances, planner.tau[rows])
    i_lo = min(max(int(s0 / planner._ds), 0), len(planner.s_grid) - 1)
    blocks = planner._robot_blocks()
    shape = (len(radius), len(planner.s_grid))
    out = np.zeros(shape, dtype=bool) if p.reach_bound == "fixed" else None
    for j, pred in enumerate(predicted):
        if pred is None:
            continue
        poses = _spread(pred[0], rows, len(radius))
        if p.reach_bound == "fixed":
            _or_track(
                out,
                planner.robot_grid,
                planner.obstacles[j],
                poses,
                radius,
                i_lo,
                blocks,
            )
            continue
        a = max(p.reach_acceleration, track_bound(estimates[j], covariances[j]))
        r = reach_radius(planner.tau, a, p.reach_held)
        m = np.zeros(shape, dtype=bool)
        # A track without a cell is held and adds nothing.
        if _or_track(
            m, planner.robot_grid, planner.obstacles[j], poses, r, i_lo, blocks
        ):
            if keep_out_of is not None and planner.profile_blocked(m, keep_out_of):
                continue
            out = m if out is None else out | m
        elif out is None:
            out = m
    return out


def track_bound(estimate, covariance) -> float:
    """A track's own acceleration bound [m/s^2] (`reach_bound: estimate`):
    the norm of its estimated acceleration plus the acceleration block's
    worst-axis standard deviation (`covering.block_sigma`); 0 for a track
    without a finite estimate (no cell is guarded for it)."""
    x = np.asarray(estimate, dtype=float)
    bound = float(np.hypot(x[4], x[5])) + block_sigma(covariance, "acceleration")
    return bound if np.isfinite(bound) else 0.0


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


__all__ = [
    "guard_mask",
    "held_guard",
    "reach_radius",
    "reachable_mask",
    "track_bound",
]
