"""The safety sets' code as of 80db26f (before issue 22's sixth round made
them cheap), kept as the oracle: `bench_safety_sets.py` and
tests/test_st_safety_exact.py check the package's `return_mask`,
`return_masks`, `guard_mask` and `held_guard` against these replan for
replan (the same cells, hence the same plans). Not used by the package.

The oracle is the 80db26f code end to end: the helpers the sets are built
from (the heading state, the return interval, the reach radius, the
per-track bound, the posed footprints and their columns, the narrow
phase `occupancy_levels_from_posed` and its kernels) are vendored below
as they were then, not imported, so a regression in the package's copies
(several were rewritten since) cannot move both sides together. What it
still imports from the package, and why that is safe:

* `ConvexPolygon` (model/geometry.py) and `check_polygon`
  (validation.py): the footprints' data class and its type check, only
  read (vertices, normals, offsets) and unchanged since 80db26f.
* `block_sigma` (prediction/covering.py): the acceleration block's
  worst-axis sigma in `track_bound`, unchanged since 80db26f; a statistic
  of the covariance, not part of the sets' geometry.
* `ReturnSets` (st_planner/returns.py): `ReferenceReturnSets` subclasses
  it to swap in this module's per-track sets: which tracks are flagged
  (`returning`, the moved memory) is the package's on both sides, so the
  comparison covers the sets of the flagged tracks, not the flagging.
* The `StPlanner` passed in: its prediction (`_predict_all`), grid,
  knots, braking profile and `profile_blocked` are the inputs both sides
  share; the planner's robot grid is copied into this module's
  `PosedFootprints` (`_own`) before any kernel reads it.

Units: m, s.
"""

from __future__ import annotations

import math

import numpy as np

from pfs_drake.control.st_planner.returns import ReturnSets
from pfs_drake.model.geometry import ConvexPolygon
from pfs_drake.prediction.covering import block_sigma
from pfs_drake.validation import check_polygon

# ---------------------------------------------------------------------------
# The kernels, vendored verbatim from 80db26f (pfs_drake/control/st_planner/
# returns.py: STEP, heading_state, return_interval; reach.py: reach_radius,
# track_bound; prediction/occupancy.py: PosedFootprints, pose_footprints,
# _gap_cells, _vertex_edge_d2_cells, occupancy_levels_from_posed): a later
# change to the package's copies cannot move the oracle with them.
# ---------------------------------------------------------------------------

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


def return_interval(u: float, a_m: float, times) -> tuple[np.ndarray, np.ndarray]:
    """The along-heading interval [u t - a_m t^2 / 2, u t + a_m t^2 / 2] [m]
    at `times` (n_t,) [s] (module docstring): (lo, hi)."""
    t = np.asarray(times, dtype=float)
    half = 0.5 * float(a_m) * t * t
    return u * t - half, u * t + half


def reach_radius(times, a_max: float, horizon: float) -> np.ndarray:
    """r(t) = a_max t^2 / 2 [m] at `times` (n_t,) [s] up to `horizon` [s],
    -inf after it (no cell is guarded there) (module docstring)."""
    t = np.asarray(times, dtype=float)
    r = 0.5 * float(a_max) * t * t
    return np.where(t <= horizon + 1e-9, r, -np.inf)


def track_bound(estimate, covariance) -> float:
    """A track's own acceleration bound [m/s^2] (`reach_bound: estimate`):
    the norm of its estimated acceleration plus the acceleration block's
    worst-axis standard deviation (`covering.block_sigma`); 0 for a track
    without a finite estimate (no cell is guarded for it)."""
    x = np.asarray(estimate, dtype=float)
    bound = float(np.hypot(x[4], x[5])) + block_sigma(covariance, "acceleration")
    return bound if np.isfinite(bound) else 0.0


class PosedFootprints:
    """One convex footprint posed at n poses, as arrays.

    Attributes:
        vertices: (n, k, 2) world vertices [m], counter-clockwise.
        normals: (n, k, 2) unit outward edge normals (edge i from vertex i
            to vertex i+1).
        offsets: (n, k) half-plane offsets [m]: the polygon is
            `normals[p] @ x <= offsets[p]`.
        centres: (n, 2) the body origins [m].
        radius: largest distance from the body origin to a vertex [m] (the
            enclosing disc used for culling): a float, or (n,) one per pose
            for several footprints stacked (`pose_footprints_stack`).
    """

    __slots__ = ("vertices", "normals", "offsets", "centres", "radius", "_columns")

    def __init__(self, vertices, normals, offsets, centres, radius):
        self.vertices = vertices
        self.normals = normals
        self.offsets = offsets
        self.centres = centres
        self.radius = radius
        self._columns = None

    def columns(self) -> dict:
        """The arrays as contiguous (k, n) rows per vertex / edge (computed
        once; the arrays are not to be changed afterwards), for the
        per-cell kernels: vertex coordinates vx, vy [m], edge normals nx,
        ny, offsets b [m], edge vectors ex, ey (vertex i to i + 1) [m] and
        1 / |e|^2 [1/m^2], each with the same arithmetic as `_gap` and
        `_vertex_edge_d2` (which compute them per pair)."""
        if self._columns is None:
            v, nrm = self.vertices, self.normals
            k = v.shape[1]
            col = {
                "vx": np.ascontiguousarray(v[:, :, 0].T),
                "vy": np.ascontiguousarray(v[:, :, 1].T),
                "nx": np.ascontiguousarray(nrm[:, :, 0].T),
                "ny": np.ascontiguousarray(nrm[:, :, 1].T),
                "b": np.ascontiguousarray(self.offsets.T),
            }
            nxt = [(j + 1) % k for j in range(k)]
            col["ex"] = col["vx"][nxt] - col["vx"]
            col["ey"] = col["vy"][nxt] - col["vy"]
            col["inv_ee"] = 1.0 / (col["ex"] * col["ex"] + col["ey"] * col["ey"])
            self._columns = col
        return self._columns

    def __len__(self) -> int:
        return len(self.centres)

    def take(self, index) -> PosedFootprints:
        """The footprints at the poses `index` (an integer index array)."""
        return PosedFootprints(
            self.vertices[index],
            self.normals[index],
            self.offsets[index],
            self.centres[index],
            self.radius if np.ndim(self.radius) == 0 else self.radius[index],
        )


def pose_footprints(polygon: ConvexPolygon, x, y, yaw) -> PosedFootprints:
    """`polygon` (body frame) rotated by yaw [rad] about its origin and moved
    to (x, y) [m], for arrays x, y, yaw of equal length n."""
    check_polygon(polygon, "footprint")
    x, y, yaw = (np.atleast_1d(np.asarray(a, dtype=float)) for a in (x, y, yaw))
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    V, A = polygon.vertices, polygon.A
    vx = c * V[:, 0] - s * V[:, 1] + x[:, None]
    vy = s * V[:, 0] + c * V[:, 1] + y[:, None]
    ax = c * A[:, 0] - s * A[:, 1]
    ay = s * A[:, 0] + c * A[:, 1]
    offsets = polygon.b + ax * x[:, None] + ay * y[:, None]
    return PosedFootprints(
        vertices=np.stack([vx, vy], axis=-1),
        normals=np.stack([ax, ay], axis=-1),
        offsets=offsets,
        centres=np.column_stack([x, y]),
        radius=float(np.sqrt((V**2).sum(axis=1)).max()),
    )


def _gap_cells(P: PosedFootprints, Q: PosedFootprints, p_index, q_index):
    """`_gap` for 1-D index arrays, from `PosedFootprints.columns`: per
    element the same products, sums, minima and maxima as `_gap`, so the
    same values (without its (n, k, 2) gathers and axis reductions)."""
    pc, qc = P.columns(), Q.columns()
    qx = [row.take(q_index) for row in qc["vx"]]
    qy = [row.take(q_index) for row in qc["vy"]]
    best = None
    for nx, ny, b in zip(pc["nx"], pc["ny"], pc["b"]):
        ax, ay = nx.take(p_index), ny.take(p_index)
        g = ax * qx[0] + ay * qy[0]
        for x, y in zip(qx[1:], qy[1:]):
            np.minimum(g, ax * x + ay * y, out=g)
        g -= b.take(p_index)
        best = g if best is None else np.maximum(best, g, out=best)
    return best


def _vertex_edge_d2_cells(P: PosedFootprints, Q: PosedFootprints, p_index, q_index):
    """`_vertex_edge_d2` for 1-D index arrays, from `PosedFootprints.columns`
    (the same values: the same arithmetic per element)."""
    pc, qc = P.columns(), Q.columns()
    px0 = [row.take(p_index) for row in pc["vx"]]
    py0 = [row.take(p_index) for row in pc["vy"]]
    best = None
    for ax_, ay_, ex_, ey_, inv_ in zip(
        qc["vx"], qc["vy"], qc["ex"], qc["ey"], qc["inv_ee"]
    ):
        ax, ay = ax_.take(q_index), ay_.take(q_index)
        ex, ey, inv_ee = ex_.take(q_index), ey_.take(q_index), inv_.take(q_index)
        for vx, vy in zip(px0, py0):
            px = vx - ax
            py = vy - ay
            u = np.clip((px * ex + py * ey) * inv_ee, 0.0, 1.0)
            dx = px - u * ex
            dy = py - u * ey
            d2 = dx * dx + dy * dy
            best = d2 if best is None else np.minimum(best, d2, out=best)
    return best


def occupancy_levels_from_posed(
    robot: PosedFootprints,
    obstacle: PosedFootprints,
    inner,
    outer,
    core=None,
    cells=None,
) -> tuple[np.ndarray, ...]:
    """Two nested occupancies at once, bool (n_t, n_s) each: `distance <
    inner[t]` and `distance < outer[t]` (scalars or (n_t,) arrays [m],
    0 <= inner <= outer), with one disc culling and one closed-form
    evaluation (`occupancy_from_posed` for each threshold, at the cost of one).
    With `core` (a scalar [m] <= inner), returns (distance < core, inner
    mask, outer mask) instead. `cells`: (t indices, s indices) of the only
    cells that may be occupied (a caller's broad phase: every other cell's
    disc gap is known to be >= outer), evaluated alone; None: all cells."""
    n_t, n_s = len(obstacle), len(robot)
    inner = np.broadcast_to(np.asarray(inner, dtype=float), (n_t,))
    outer = np.broadcast_to(np.asarray(outer, dtype=float), (n_t,))
    if np.any(inner > outer):
        raise ValueError("inner thresholds must not exceed the outer ones")
    # One footprint's disc radius, or one per pose (`pose_footprints_stack`):
    # the same sum per pose either way.
    radii = robot.radius + np.asarray(obstacle.radius, dtype=float)
    if cells is None:
        diff = obstacle.centres[:, None, :] - robot.centres[None, :, :]
        centre_gap = np.sqrt((diff**2).sum(axis=-1)) - (
            radii if radii.ndim == 0 else radii[:, None]
        )
        t_idx, s_idx = np.nonzero(centre_gap < outer[:, None])
    else:
        t_idx, s_idx = cells
        # The centre distance from the coordinates' columns: the same
        # squares and sum as (diff**2).sum(axis=-1), without the (n, 2)
        # gathers and the reduction over the short axis.
        oc, rc = obstacle.centres, robot.centres
        dx = oc[:, 0].take(t_idx) - rc[:, 0].take(s_idx)
        dy = oc[:, 1].take(t_idx) - rc[:, 1].take(s_idx)
        keep = np.sqrt(dx * dx + dy * dy) - (
            radii if radii.ndim == 0 else radii.take(t_idx)
        ) < outer.take(t_idx)
        t_idx, s_idx = t_idx[keep], s_idx[keep]
    hard = np.zeros((n_t, n_s), dtype=bool)
    soft = np.zeros((n_t, n_s), dtype=bool)
    inside = np.zeros((n_t, n_s), dtype=bool)
    if len(t_idx):
        # The separating-axis gap is a lower bound on the distance (and the
        # signed distance where it is <= 0): cells with a gap of at least
        # the outer threshold are free, and only those with 0 < gap < outer
        # need the vertex-edge distances.
        gap = np.maximum(
            _gap_cells(robot, obstacle, s_idx, t_idx),
            _gap_cells(obstacle, robot, t_idx, s_idx),
        )
        outer_c = outer.take(t_idx)
        near = (gap > 0.0) & (gap < outer_c)
        d = gap.copy()
        if np.any(near):
            ts, ss = t_idx[near], s_idx[near]
            d[near] = np.sqrt(
                np.minimum(
                    _vertex_edge_d2_cells(robot, obstacle, ss, ts),
                    _vertex_edge_d2_cells(obstacle, robot, ts, ss),
                )
            )
        flat = t_idx * n_s + s_idx
        hard.ravel()[flat] = d < inner.take(t_idx)
        soft.ravel()[flat] = d < outer_c
        if core is not None:
            inside.ravel()[flat] = d < core
    if core is not None:
        return inside, hard, soft
    return hard, soft


# The oracle's own code (80db26f's return_mask, reachable_mask, guard_mask,
# held_guard, _spread).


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
    robot_grid = _own(robot_grid)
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


def _own(posed) -> PosedFootprints:
    """The package's posed footprints (the planner's robot grid: its arrays
    only, data) as this module's `PosedFootprints`, so that their columns
    are the 80db26f ones."""
    return PosedFootprints(
        posed.vertices, posed.normals, posed.offsets, posed.centres, posed.radius
    )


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
