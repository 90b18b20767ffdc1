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
predicted footprint (`guard_mask`) counts as a clearance cell (the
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

What is evaluated (issue 22's sixth round; the same cells as evaluating
every pair, tests/test_st_safety_exact.py against the code of 80db26f):
all tracks at once, a block broad phase over the grid's 16-cell blocks
(blocks whose disc cannot come within the ring are skipped, blocks wholly
inside it by the footprints' inner discs are guarded whole), the rest
through one sparse narrow phase over the stacked footprints
(`near.near_pairs`).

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
from pfs_drake.prediction.narrow_phase import classification_margin
from pfs_drake.prediction.occupancy import pose_footprints_stack


def reach_radius(times, a_max: float, horizon: float) -> np.ndarray:
    """r(t) = a_max t^2 / 2 [m] at `times` (n_t,) [s] up to `horizon` [s],
    -inf after it (no cell is guarded there) (module docstring)."""
    t = np.asarray(times, dtype=float)
    r = 0.5 * float(a_max) * t * t
    return np.where(t <= horizon + 1e-9, r, -np.inf)


def _guard_blocks(poses, radius, r_obs, i_lo: int, blocks):
    """The block broad phase: (rows, first cells, centre distances [m],
    spreads [m]) of the (row, block) pairs whose block disc (`blocks`:
    first cells, disc centres, disc radii) comes within radius[k] of the
    footprint's enclosing disc at row k (a cell's own disc gap in
    `near_pairs` is at least its block's, by the triangle inequality;
    `_BROAD_MARGIN` covers the rounding, and a non-finite pose keeps its
    blocks; rows whose radius is not positive guard nothing), with the
    distance of the footprint's origin to the block disc's centre and the
    largest distance of the block's cell centres from it (its disc radius
    less the robot footprint's)."""
    first, centres, radii = blocks
    keep = first + _BLOCK > i_lo
    first, centres, radii = first[keep], centres[keep], radii[keep]
    dx = poses[:, 0:1] - centres[None, :, 0]
    dy = poses[:, 1:2] - centres[None, :, 1]
    r_obs = np.reshape(r_obs, (-1, 1))
    centre = np.sqrt(dx * dx + dy * dy)
    gap = centre - radii - r_obs - _BROAD_MARGIN
    k, b = np.nonzero(~(gap >= radius[:, None]) & (radius[:, None] > 0))
    return k, first[b], centre[k, b], radii[b]


def guard_mask(
    planner, estimates, covariances, s0: float, keep_out_of=None
) -> np.ndarray | None:
    """The guard's cells (N+1, n_s) of a `StPlanner` replan from s0 [m]
    (the cells within r(t) of its own prediction at its knots, from the
    robot's cell on), or None with the guard off or no known obstacle.
    With `reach_bound: estimate` each track's a_max is `track_bound`, and
    with keep_out_of (a profile's s [m] at the knots) a track whose cells
    that profile touches is left out: one fast track's large ring does not
    drop the others' guard (`held_guard`). All tracks at once: the block
    broad phase (`_guard_blocks`) over every track and knot, then one
    sparse narrow phase (`near_pairs`) over the stacked footprints of the
    tracks it keeps: per track the cells closer than its r(t) to its
    predicted footprint (the same cells as evaluating every pair)."""
    p = planner.params
    if not p.guard_on or all(e is None for e in estimates):
        return None
    tau = planner.tau
    # Only the guarded knots are predicted (the rest are never evaluated).
    rows = np.flatnonzero(tau <= p.reach_held + 1e-9)
    predicted = planner._predict_all(estimates, covariances, tau[rows])
    i_lo = min(max(int(s0 / planner._ds), 0), len(planner.s_grid) - 1)
    fixed = p.reach_bound == "fixed"
    known = [j for j, x in enumerate(predicted) if x is not None]
    out = np.zeros((len(tau), len(planner.s_grid)), dtype=bool)
    if not known:
        return out if fixed else None
    a = [
        p.reach_acceleration
        if fixed
        else max(p.reach_acceleration, track_bound(estimates[j], covariances[j]))
        for j in known
    ]
    # (k, n_rows): each known track's radius and poses at the guarded knots.
    radius = np.stack([reach_radius(tau, a_j, p.reach_held)[rows] for a_j in a])
    poses = np.stack([np.asarray(predicted[j][0], dtype=float) for j in known])
    hits = _stacked_hits(planner, known, poses, radius, i_lo)
    blocked = np.zeros(len(known), dtype=bool)
    if keep_out_of is not None and not fixed and len(hits[0]):
        touched = _touched(planner, keep_out_of)[rows[hits[1]], hits[2]]
        blocked[np.unique(hits[0][touched])] = True
        if blocked.all():
            return None
    track, knot, cell = hits
    ok = ~blocked[track]
    out[rows[knot[ok]], cell[ok]] = True
    return out


def _stacked_hits(planner, known, poses, radius, i_lo: int):
    """(track, knot, cell) of every guard cell of the `known` tracks (track
    the index into known, knot into the guarded knots): poses (k, n_rows,
    3), radius (k, n_rows) [m]. The (knot, block) pairs the block broad
    phase keeps (`_guard_blocks`), by vertex count (`pose_footprints_stack`
    stacks equal counts: the same poses as `pose_footprints`): a block
    whose every cell's centre is within radius - margin of the footprint's
    inner discs (the upper bound of `narrow_phase`'s classification: centre
    distance less both inradii) is guarded whole, the others' cells go
    through one `near_pairs` per count (the same cells as evaluating every
    pair)."""
    n_s = len(planner.s_grid)
    k, n_rows = radius.shape
    grid = planner.robot_grid
    row, first, centre, disc = _guard_blocks(
        poses.reshape(-1, 3),
        radius.ravel(),
        np.repeat(planner._obstacle_radii[known], n_rows),
        i_lo,
        planner._robot_blocks(),
    )
    empty = np.zeros(0, dtype=np.intp)
    if len(row) == 0:
        return empty, empty, empty
    rho_robot, rho, kappa = planner._narrow_constants()
    footprints = [planner.obstacles[j] for j in known]
    counts = np.array([len(f.vertices) for f in footprints])
    out = []
    for count in np.unique(counts[np.unique(row // n_rows)]):
        group = np.flatnonzero(counts == count)
        local = np.full(k, -1)
        local[group] = np.arange(len(group))
        sel = local[row // n_rows] >= 0
        t = local[row[sel] // n_rows] * n_rows + row[sel] % n_rows
        g = poses[group]
        posed = pose_footprints_stack(
            [footprints[r] for r in group], g[:, :, 0], g[:, :, 1], g[:, :, 2]
        )
        kj = [known[r] for r in group]
        rho_rows = np.repeat(rho[kj], n_rows)
        kappa_g = min(kappa[j] for j in kj)
        outer = radius[group].ravel()
        margin = classification_margin(grid, posed, kappa_g) + _BROAD_MARGIN
        with np.errstate(invalid="ignore", over="ignore"):
            upper = centre[sel] + (disc[sel] - grid.radius) - (rho_robot + rho_rows[t])
            whole = upper + margin < outer[t]
        t_in, s_in = _block_cells(t[whole], first[sel][whole], i_lo, n_s)
        t_c, s_c = _block_cells(t[~whole], first[sel][~whole], i_lo, n_s)
        bounds = (rho_robot, rho_rows, kappa_g)
        t_c, s_c = near_pairs(grid, posed, outer, t_c, s_c, bounds=bounds)
        t, s = np.concatenate([t_in, t_c]), np.concatenate([s_in, s_c])
        out.append((group[t // n_rows], t % n_rows, s))
    if not out:
        return empty, empty, empty
    return tuple(np.concatenate(parts) for parts in zip(*out))


def _touched(planner, s_prof) -> np.ndarray:
    """(N+1, n_s) bool: the cells `profile_blocked` reads for the profile
    s_prof [m] at the knots (the cells bracketing s_k at knots k >= 1 and
    k+1, and s_{k+1} at knot k): a mask blocks the profile exactly when it
    holds one of them."""
    fi = np.clip(s_prof / planner._ds, 0.0, len(planner.s_grid) - 1.000001)
    i0 = fi.astype(int)
    k = np.arange(len(s_prof))
    out = np.zeros((len(planner.tau), len(planner.s_grid)), dtype=bool)
    for knots, cells in ((k[1:], i0[1:]), (k[1:], i0[:-1]), (k[:-1], i0[1:])):
        out[knots, cells] = True
        out[knots, cells + 1] = True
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


__all__ = [
    "guard_mask",
    "held_guard",
    "reach_radius",
    "track_bound",
]
