"""The "may return" set of the s-t planner (`st_planner.return_set`; issue
23's falsified crossing, docs/results/st_planner_robust.md).

The falsifier's worst crossings are obstacles that decelerate, stop just
past the path and, their acceleration constant, come back along their line
into the robot waiting beside them. The planner's constant-velocity
prediction holds a stopping obstacle where it would be at its last speed,
and the robot pulled up onto its line; the reachability guard
(`st_planner.reach`) kept it back only while braking could still leave the
guard's ring, and a 4 s ring does not see a return 3-4 s after the stop.

A vehicle moves along its heading e (it does not slide sideways). Along e,
from its along-heading speed u = v . e, an obstacle whose along-heading
acceleration stays within |a| <= a_m is at time t at

    x(t) in [u t - a_m t^2 / 2, u t + a_m t^2 / 2]

from its position p (the displacement of x'' = a(t), x(0) = 0, x'(0) = u:
|x(t) - u t| <= int_0^t int_0^tau |a| = a_m t^2 / 2, each end reached by a
constant acceleration of size a_m). The set is its footprint (at the
estimate's yaw) swept along e over that interval: a stopped obstacle's may
come back over the path, and a cell it reaches at knot t is held as the
clearance is held (`_CLEAR`), at that knot and, the interval growing, every
later one. A robot parked on the obstacle's line is then inside the set at
the later knots, so the plans stop short of the line (their fail-safe stop
outside it), or cross it while the obstacle cannot yet be there (the
interval reaches a cell at distance d along e only after sqrt(2 d / a_m)).
Unlike the guard the set is not dropped when braking is inside it: from
inside it, leaving it before the obstacle can be there is the plan that
keeps out of it.

Which tracks (`returning`): a track that has moved (its estimated
position has left the disc of its footprint's radius, plus k_sigma of its
position sigma, about its first one: a parked obstacle is not one that
stopped, and its velocity estimate's jitter says nothing) and now either
is at rest (|u| <= k_sigma sigma_u) or stops within the horizon by its
own estimated along-heading acceleration alpha (u alpha < 0, |u| <=
|alpha| horizon). The bound a_m = |alpha| +
sigma_alpha is the estimate's: its own deceleration plus one standard
deviation of it along e (the accelerating estimator's; no bound is assumed
for road traffic or the generated families: a car that braked at 3 m/s^2
may come back, or drive on, at that rate).

The swept set is evaluated on copies of the footprint every `step` along e
and at the interval's two ends (a cell is in the set where the robot
footprint is closer than clearance + step / 2 to a copy inside [x_lo,
x_hi]): every point of the swept footprint is within step / 2 of such a
copy, so the set covers the exact one, and exceeds it by at most step / 2.

Units: m, s.
"""

from __future__ import annotations

import math

import numpy as np

from pfs_drake.control.st_planner.near import near_pairs
from pfs_drake.prediction.covering import block_sigma
from pfs_drake.prediction.occupancy import pose_footprints

# The spacing [m] of the footprint copies along the heading (the set's
# excess over the exact swept footprint is at most half of it: 2.5 cm,
# a quarter of the planner's 0.1 m cells).
STEP = 0.05


def heading_state(estimate, covariance):
    """(e, u, alpha, sigma_u, sigma_alpha) of an estimate 8-vector [x, y, vx,
    vy, ax, ay, yaw, yaw_rate] and its 8x8 covariance (or 64-vector): the
    unit heading e (2,) at the estimate's yaw, the speed u [m/s] and the
    acceleration alpha [m/s^2] along it, and their standard deviations."""
    x = np.asarray(estimate, dtype=float)
    P = np.asarray(covariance, dtype=float).reshape(8, 8)
    e = np.array([math.cos(x[6]), math.sin(x[6])])
    var_u = float(e @ P[2:4, 2:4] @ e)
    var_a = float(e @ P[4:6, 4:6] @ e)
    return (
        e,
        float(e @ x[2:4]),
        float(e @ x[4:6]),
        math.sqrt(max(var_u, 0.0)),
        math.sqrt(max(var_a, 0.0)),
    )


def returning(
    estimate, covariance, moved: bool, k_sigma: float, horizon: float
) -> tuple[bool, float]:
    """(flagged, a_m [m/s^2]) of one track (module docstring): whether the
    track, having `moved`, is at rest (|u| <= k_sigma sigma_u) or stops
    within `horizon` [s] by its own estimated acceleration (u alpha < 0,
    |u| <= |alpha| horizon), and its bound a_m = |alpha| + sigma_alpha. A
    non-finite estimate or covariance is never flagged."""
    if estimate is None or covariance is None or not moved:
        return False, 0.0
    if not (np.all(np.isfinite(estimate)) and np.all(np.isfinite(covariance))):
        return False, 0.0
    _, u, alpha, sigma_u, sigma_a = heading_state(estimate, covariance)
    rest = abs(u) <= k_sigma * sigma_u
    stops = u * alpha < 0 and abs(u) <= abs(alpha) * horizon
    return bool(rest or stops), abs(alpha) + sigma_a


def return_interval(u: float, a_m: float, times) -> tuple[np.ndarray, np.ndarray]:
    """The along-heading interval [u t - a_m t^2 / 2, u t + a_m t^2 / 2] [m]
    at `times` (n_t,) [s] (module docstring): (lo, hi)."""
    t = np.asarray(times, dtype=float)
    half = 0.5 * float(a_m) * t * t
    return u * t - half, u * t + half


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
    [s]. `bounds`: the narrow phase's (rho_robot, rho_obstacle, kappa)
    (`near_pairs`: the same cells with less work), or None."""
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
    # Cells as the grid's own indices (the grid's columns are computed
    # once; the same values as a slice's).
    s_idx = np.repeat(rows, n) + i_lo
    j_near, s_near = near_pairs(g, copies, threshold, t_idx, s_idx, bounds)
    # The interval's own ends, at every knot: with the grid's copies
    # inside it no point of it is farther than step / 2 from a copy.
    n_t = len(lo)
    knots = (np.repeat(np.arange(n_t), len(rows)), np.tile(rows + i_lo, n_t))
    for end in (lo, hi):
        at = pose_footprints(
            footprint, p[0] + end * e[0], p[1] + end * e[1], np.full(n_t, yaw)
        )
        out[near_pairs(g, at, threshold, *knots, bounds)] = True
    _hold_intervals(out, j_near, s_near, lo, hi, j0, len(xs), step)
    return out


def _hold_intervals(out, j_near, s_near, lo, hi, j0: int, n_x: int, step: float):
    """out[k, s] = True where a near pair (copy j_near[i], cell s_near[i])
    has its copy x_j = (j0 + j) step [m] inside knot k's interval [lo_k,
    hi_k]: the copies' index range per knot (j_lo..j_hi, as rounded by the
    set's definition) against each cell's near copies, sorted, by one
    binary search per (knot, cell) (the prefix counts over the dense
    (copies, cells) table, without the table)."""
    if len(j_near) == 0:
        return
    j_lo = np.clip(np.ceil(lo / step - 1e-9).astype(int) - j0, 0, None)
    j_hi = np.minimum(np.floor(hi / step + 1e-9).astype(int) - j0, n_x - 1)
    ks = np.flatnonzero(j_hi >= j_lo)
    if len(ks) == 0:
        return
    # One sorted key per near pair: cell-major, copy-minor (n_x + 1 keeps
    # every cell's keys apart).
    width = n_x + 1
    keys = np.sort(s_near.astype(np.int64) * width + j_near)
    cells = np.unique(s_near).astype(np.int64)
    base = cells[None, :] * width
    lo_keys = base + j_lo[ks][:, None]
    pos = np.searchsorted(keys, lo_keys.ravel()).reshape(lo_keys.shape)
    found = keys[np.minimum(pos, len(keys) - 1)]
    hit = (pos < len(keys)) & (found <= base + j_hi[ks][:, None])
    k_hit, c_hit = np.nonzero(hit)
    out[ks[k_hit], cells[c_hit]] = True


class ReturnSets:
    """The per-track memory of the "may return" set over a run's replans
    (where each track was first estimated, whether it has moved) and the
    set of a replan (`mask`)."""

    # The per-track set (a class attribute: the 80db26f oracle,
    # analysis/_safety_reference.py, swaps in its own).
    _return_mask = staticmethod(return_mask)

    def __init__(self):
        self._origin: dict[int, np.ndarray] = {}
        self._moved: set[int] = set()

    def observe(self, j: int, estimate, covariance, radius: float, k_sigma: float):
        """Track j has moved once its estimated position is farther from its
        first one than its footprint's enclosing radius [m] plus k_sigma of
        its position sigma: a parked obstacle's estimate stays inside (its
        jitter, 2-10 cm with the shipped sensors, against a 0.25 m radius),
        a crossing one leaves it within a second (module docstring)."""
        if j in self._moved or estimate is None or covariance is None:
            return
        x = np.asarray(estimate, dtype=float)[:2]
        if not np.all(np.isfinite(x)):
            return
        origin = self._origin.setdefault(j, x.copy())
        sigma_p = block_sigma(covariance, "position")
        if np.hypot(*(x - origin)) > radius + k_sigma * sigma_p:
            self._moved.add(j)

    def mask(self, planner, estimates, covariances, s0: float) -> np.ndarray | None:
        """The (N+1, n_s) union of the flagged tracks' sets at the knots of
        a `StPlanner` replan from s0 [m], or None when no track is flagged
        (`returning`, module docstring) or `return_set` is off."""
        p = planner.params
        out = None
        if not p.return_set:
            return None
        i_lo = min(max(int(s0 / planner._ds), 0), len(planner.s_grid) - 1)
        rho_robot, rho, kappa = planner._narrow_constants()
        for j, (est, cov) in enumerate(zip(estimates, covariances)):
            radius = float(planner._obstacle_radii[j])
            self.observe(j, est, cov, radius, p.k_sigma)
            flagged, a_m = returning(est, cov, j in self._moved, p.k_sigma, p.horizon)
            if not flagged:
                continue
            m = self._return_mask(
                planner.robot_grid,
                planner.obstacles[j],
                est,
                cov,
                a_m,
                planner.tau,
                planner.clearance,
                i_lo,
                bounds=(rho_robot, float(rho[j]), kappa[j]),
            )
            out = m if out is None else out | m
        return out


__all__ = [
    "STEP",
    "ReturnSets",
    "heading_state",
    "return_interval",
    "return_mask",
    "returning",
]
