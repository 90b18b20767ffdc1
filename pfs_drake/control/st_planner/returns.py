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

What is evaluated (issue 22's sixth round; the same cells as evaluating
every copy against every cell, tests/test_st_safety_exact.py against the
code of 80db26f): only the cells whose robot footprint comes within the
threshold of the copies' common projection across e, and per cell only
the copies within it along e and within both discs (separating axes and
discs: lower bounds on the distance); the (copy, cell) pairs sparse
(`near.near_pairs`, its verdicts those of the dense occupancy); every
eighth copy first, then per cell only the copies in the ranges of the
knots that pass left open there.

Units: m, s.
"""

from __future__ import annotations

import math

import numpy as np

from pfs_drake.control.st_planner.near import near_pairs
from pfs_drake.prediction.covering import block_sigma
from pfs_drake.prediction.occupancy import PosedFootprints, pose_footprints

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
    track = (footprint, estimate, covariance, a_m, bounds)
    return return_masks(robot_grid, [track], times, clearance, i_lo, step)[0]


def return_masks(
    robot_grid, tracks, times, clearance: float, i_lo: int = 0, step: float = STEP
) -> list:
    """`return_mask` of several tracks, each (footprint, estimate,
    covariance, a_m [m/s^2], bounds), with their pairs evaluated together:
    one `near_pairs` per pass and footprint vertex count for all of them
    (per pair the same verdict as alone), so a replan with many stopping
    tracks pays the narrow phase's fixed cost once per pass, not per track."""
    if not step > 0:
        raise ValueError(f"step must be positive [m], got {step}")
    threshold = clearance + 0.5 * step
    prepared = [
        _prepare(robot_grid, *track[:4], times, clearance, i_lo, step, track[4])
        for track in tracks
    ]
    live = [sweep for _, sweep in prepared if sweep is not None]
    # Two passes: the ends and every _SAMPLE-th copy first, then, per cell,
    # only the copies inside the hull of the ranges of the knots still open
    # there (out[k, s] False): no other copy can set a cell.
    for stage in (0, 1):
        pairs = [sweep.pairs(stage) for sweep in live]
        for sweep, (t, c) in zip(
            live, _near_batched(robot_grid, live, pairs, threshold)
        ):
            sweep.hold(t, c)
        live = [sweep for sweep in live if sweep.n_c > 0]
    return [out for out, _ in prepared]


class _Sweep:
    """One track's prepared set (`_prepare`): its mask `out`, its posed
    copies (n_c copies j_min.., then the ends at each knot, lo then hi), the
    close cells and per cell the copy window first..last, the knots'
    ranges, the ends' (knot, cell row) pairs, and the narrow phase's
    bounds."""

    def __init__(
        self, out, copies, n_c, j0, j_min, ranges, cells, window, ends, bounds
    ):
        self.out, self.copies, self.n_c, self.j0, self.j_min = (
            out,
            copies,
            n_c,
            j0,
            j_min,
        )
        self.ranges, self.cells, self.window, self.ends = ranges, cells, window, ends
        self.bounds = bounds

    def pairs(self, stage: int):
        """(pose, cell) pairs of a pass (pose indices into `copies`)."""
        if self.n_c == 0:
            t = r = np.zeros(0, dtype=int)
        else:
            first, last = self.window
            if stage:
                lo_hull, hi_hull = _open_hull(self.out, self.ranges, self.cells)
                first, last = np.maximum(first, lo_hull), np.minimum(last, hi_hull)
            j, r = _range_pairs(first, last)
            keep = ((j + self.j0) % _SAMPLE == 0) != bool(stage)
            t, r = j[keep] - self.j_min, r[keep]
        if stage == 0:
            k_end, r_end = self.ends
            t = np.concatenate([t, self.n_c + k_end])
            r = np.concatenate([r, r_end])
        return t, self.cells[r]

    def hold(self, t, c):
        """The near pairs (pose t, cell c) into `out`: an end sets its knot,
        a copy every knot whose range holds it (`_hold_intervals`)."""
        n_t = self.out.shape[0]
        end = t >= self.n_c
        self.out[(t[end] - self.n_c) % n_t, c[end]] = True
        _hold_intervals(self.out, t[~end] + self.j_min, c[~end], self.ranges)


def _near_batched(robot_grid, sweeps, pairs, threshold: float) -> list:
    """Per sweep the near pairs (pose, cell) of its `pairs`, through one
    `near_pairs` per footprint vertex count over the sweeps' copies
    stacked (each pose's arrays as posed; per pose its own footprint's
    radius and inner radius; kappa the least of the group's: a lower bound
    for each, so the same verdicts)."""
    out = [None] * len(sweeps)
    counts = [sw.copies.vertices.shape[1] for sw in sweeps]
    for count in sorted(set(counts)):
        group = [i for i, c in enumerate(counts) if c == count]
        sizes = np.array([len(sweeps[i].copies) for i in group])
        offset = np.concatenate([[0], np.cumsum(sizes)])
        cat = [sweeps[i].copies for i in group]
        stacked = PosedFootprints(
            np.concatenate([c.vertices for c in cat]),
            np.concatenate([c.normals for c in cat]),
            np.concatenate([c.offsets for c in cat]),
            np.concatenate([c.centres for c in cat]),
            np.repeat([c.radius for c in cat], sizes),
        )
        t = np.concatenate([pairs[i][0] + offset[n] for n, i in enumerate(group)])
        s = np.concatenate([pairs[i][1] for i in group])
        bounds = [sweeps[i].bounds for i in group]
        if any(b is None for b in bounds):
            bounds = None
        else:
            rho = np.repeat([b[1] for b in bounds], sizes)
            bounds = (bounds[0][0], rho, min(b[2] for b in bounds))
        t, s = near_pairs(robot_grid, stacked, threshold, t, s, bounds)
        which = np.searchsorted(offset, t, side="right") - 1
        for n, i in enumerate(group):
            mine = which == n
            out[i] = (t[mine] - offset[n], s[mine])
    return out


def _prepare(
    robot_grid,
    footprint,
    estimate,
    covariance,
    a_m: float,
    times,
    clearance: float,
    i_lo: int,
    step: float,
    bounds,
):
    """(out, sweep): a track's empty mask and its `_Sweep`, or None when no
    cell can be in its set (`return_mask`'s geometry)."""
    e, u, _, _, _ = heading_state(estimate, covariance)
    x = np.asarray(estimate, dtype=float)
    p, yaw = x[0:2], float(x[6])
    n_s = len(robot_grid)
    lo, hi = return_interval(u, a_m, times)
    out = np.zeros((len(lo), n_s), dtype=bool)
    if i_lo >= n_s:
        return out, None
    # Only the copies whose disc can come within the threshold of a cell's
    # disc: along e, the cells' centres' span grown by both discs and the
    # threshold; across e, cells farther than that are never near.
    radii = robot_grid.radius + float(np.sqrt((footprint.vertices**2).sum(1)).max())
    reach = radii + clearance + step
    rel = robot_grid.centres[i_lo:] - p
    along = rel @ e
    across = rel @ np.array([-e[1], e[0]])
    close = np.abs(across) <= reach
    if not np.any(close):
        return out, None
    x_min = max(float(lo.min()), float(along[close].min()) - reach)
    x_max = min(float(hi.max()), float(along[close].max()) + reach)
    if x_min > x_max + step:
        return out, None
    j0 = math.floor(x_min / step)
    xs = (j0 + np.arange(math.ceil(x_max / step) - j0 + 1)) * step
    n_x = len(xs)
    threshold = clearance + 0.5 * step
    g = robot_grid
    rows = np.flatnonzero(close)
    cells = rows + i_lo  # the grid's own indices (its columns computed once)
    # Separating axes across and along e (a projected gap is a lower bound
    # on the polygons' distance; 1e-6 m over the threshold covers the
    # rounding): the copies are translates of one footprint along e, so
    # across e all project onto one interval, and a cell whose gap to it is
    # at least the threshold is never near; along e copy x projects onto
    # the body's interval shifted by x, so only the x in (x_lo, x_hi) can
    # be near a cell. And the discs: along e within sqrt(R^2 - across^2) of
    # the cell's centre, R both discs and the threshold (every other pair
    # fails the disc test of `near_pairs`).
    body = pose_footprints(footprint, p[0:1], p[1:2], [yaw]).vertices[0] - p
    nrm = np.array([-e[1], e[0]])
    rv = g.vertices[cells] - p
    r_n, r_e = rv @ nrm, rv @ e
    b_n, b_e = body @ nrm, body @ e
    sep = np.maximum(r_n.min(axis=1) - b_n.max(), b_n.min() - r_n.max(axis=1))
    keep = sep < threshold + 1e-6
    if not np.any(keep):
        return out, None
    rows, cells, r_e = rows[keep], cells[keep], r_e[keep]
    disc = radii + threshold
    half = np.sqrt(np.maximum(disc * disc - across[rows] ** 2, 0.0)) + 1e-6
    x_lo = np.maximum(along[rows] - half, r_e.min(axis=1) - b_e.max() - threshold)
    x_hi = np.minimum(along[rows] + half, r_e.max(axis=1) - b_e.min() + threshold)
    x_lo -= 1e-6
    x_hi += 1e-6
    # The copies of those cells inside some knot's range.
    ranges = _knot_ranges(lo, hi, j0, n_x, step)
    first = last = None
    if len(ranges[0]):
        first = np.floor(x_lo / step).astype(int) - j0
        last = np.ceil(x_hi / step).astype(int) - j0
        first = np.maximum(first, int(ranges[1].min()))
        last = np.minimum(last, int(ranges[2].max()))
    j_min = int(first.min()) if len(ranges[0]) else 0
    j_max = int(last.max()) if len(ranges[0]) else -1
    # One posing (per pose the same values as apart): the copies that can
    # be near (j_min..j_max), then the interval's ends at each knot (lo,
    # then hi).
    x_all = np.concatenate([xs[j_min : j_max + 1], lo, hi])
    copies = pose_footprints(
        footprint, p[0] + x_all * e[0], p[1] + x_all * e[1], np.full(len(x_all), yaw)
    )
    n_c = max(j_max + 1 - j_min, 0)
    # The interval's own ends, at every knot: with the grid's copies
    # inside it no point of it is farther than step / 2 from a copy.
    ends = np.concatenate([lo, hi])
    k_end, r_end = np.nonzero((ends[:, None] >= x_lo) & (ends[:, None] <= x_hi))
    sweep = _Sweep(
        out,
        copies,
        n_c,
        j0,
        j_min,
        ranges,
        cells,
        (first, last),
        (k_end, r_end),
        bounds,
    )
    return out, sweep


# Every _SAMPLE-th copy is evaluated in `return_mask`'s first pass.
_SAMPLE = 8


def _knot_ranges(lo, hi, j0: int, n_x: int, step: float):
    """(knots, j_lo, j_hi): the knots whose interval [lo_k, hi_k] [m] holds
    a copy x_j = (j0 + j) step [m], j in 0..n_x - 1, and the copies' index
    range at each of them (rounded as the set's definition)."""
    j_lo = np.clip(np.ceil(lo / step - 1e-9).astype(int) - j0, 0, None)
    j_hi = np.minimum(np.floor(hi / step + 1e-9).astype(int) - j0, n_x - 1)
    ks = np.flatnonzero(j_hi >= j_lo)
    return ks, j_lo[ks], j_hi[ks]


def _open_hull(out, ranges, cells):
    """Per cell of `cells` the hull (lo, hi) of the copy ranges of the
    knots still open there (out[k, s] False), (1, 0) where none is."""
    ks, j_lo, j_hi = ranges
    open_ = ~out[np.ix_(ks, cells)]
    lo_hull = np.where(open_, j_lo[:, None], np.iinfo(np.int64).max).min(axis=0)
    hi_hull = np.where(open_, j_hi[:, None], -1).max(axis=0)
    return lo_hull, hi_hull


def _range_pairs(first, last):
    """(j, r): every j in first[r]..last[r] for each r, r-major (empty
    ranges give nothing)."""
    n = np.maximum(last - first + 1, 0)
    starts = np.repeat(np.cumsum(n) - n, n)
    r = np.repeat(np.arange(len(n)), n)
    return np.arange(int(n.sum())) - starts + first[r], r


def _hold_intervals(out, j_near, s_near, ranges):
    """out[k, s] = True where a near pair (copy j_near[i], cell s_near[i])
    has its copy inside knot k's range (`_knot_ranges`): each cell's near
    copies, sorted, against each knot's range by one binary search per
    (knot, cell) (the prefix counts over the dense (copies, cells) table,
    without the table)."""
    ks, j_lo, j_hi = ranges
    if len(j_near) == 0 or len(ks) == 0:
        return
    # One sorted key per near pair: cell-major, copy-minor (a width above
    # every copy index keeps every cell's keys apart).
    width = int(j_hi.max()) + 2 + int(j_near.max())
    keys = np.sort(s_near.astype(np.int64) * width + j_near)
    cells = np.unique(s_near).astype(np.int64)
    base = cells[None, :] * width
    lo_keys = base + j_lo[:, None]
    pos = np.searchsorted(keys, lo_keys.ravel()).reshape(lo_keys.shape)
    found = keys[np.minimum(pos, len(keys) - 1)]
    hit = (pos < len(keys)) & (found <= base + j_hi[:, None])
    k_hit, c_hit = np.nonzero(hit)
    out[ks[k_hit], cells[c_hit]] = True


class ReturnSets:
    """The per-track memory of the "may return" set over a run's replans
    (where each track was first estimated, whether it has moved) and the
    set of a replan (`mask`)."""

    # The tracks' sets (a class attribute: the 80db26f oracle,
    # analysis/_safety_reference.py, swaps in its own).
    _return_masks = staticmethod(return_masks)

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
        tracks = []
        for j, (est, cov) in enumerate(zip(estimates, covariances)):
            radius = float(planner._obstacle_radii[j])
            self.observe(j, est, cov, radius, p.k_sigma)
            flagged, a_m = returning(est, cov, j in self._moved, p.k_sigma, p.horizon)
            if flagged:
                bounds = (rho_robot, float(rho[j]), kappa[j])
                tracks.append((planner.obstacles[j], est, cov, a_m, bounds))
        if not tracks:
            return None
        masks = self._return_masks(
            planner.robot_grid, tracks, planner.tau, planner.clearance, i_lo
        )
        out = masks[0]
        for m in masks[1:]:
            out = out | m
        return out


__all__ = [
    "STEP",
    "ReturnSets",
    "heading_state",
    "return_interval",
    "return_mask",
    "return_masks",
    "returning",
]
