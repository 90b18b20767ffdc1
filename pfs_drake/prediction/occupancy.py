"""Path occupancy on the s-t grid: robot-obstacle signed distance for every
(prediction time, arc length) pair, vectorised (issue 12, item 1).

The robot footprint is posed at each arc length s the way the rest of the
project poses it (`AlarmClassifier.robot_pose`): body origin at r(s) (x, y),
yaw theta(s). The obstacle footprint is posed at each [x, y, yaw] row of
`poses` (one row per prediction time). `path_distance_grid` returns the signed
distance (the distance when apart, minus the penetration depth when the
footprints overlap) of every pair, with the same closed form as
`pfs_drake.prediction.distance.polygon_distance`:

* the separating-axis gap, the largest over all edge normals a_i of both
  polygons of `min_j a_i . q_j - b_i`, is the signed distance when it is <= 0
  (the penetration depth is the least overlap over the edge normals of the
  Minkowski difference, whose normals are those of the two polygons);
* when the gap is positive the polygons are apart and their distance is the
  smallest vertex-to-edge distance (in 2-D one of the two closest points is a
  vertex of one polygon).

Both are evaluated for the whole (n_t, n_s) grid at once with numpy; the only
Python loops are over the polygons' edges and vertices (a few x a few).

`occupancy` thresholds it: occupied where `distance < clearance +
inflation[t]`. It first discards the cells where even the enclosing discs of
the two footprints are farther apart than the threshold (a cheap lower bound
on the distance) and evaluates the closed form only on the rest, which is what
makes it cheap enough to run every replan.

Units: metres, radians.
"""

from __future__ import annotations

import numpy as np

from pfs_drake.estimation.models import predict_states, worst_axis_sigma
from pfs_drake.model.geometry import ConvexPolygon
from pfs_drake.model.path import Path
from pfs_drake.validation import check_polygon

__all__ = [
    "PosedFootprints",
    "predict_poses",
    "occupancy_from_posed",
    "occupancy_levels_from_posed",
    "path_distance_grid",
    "occupancy",
    "pose_footprints",
    "pose_footprints_stack",
    "predict_poses_stack",
    "STACKED_MODELS",
    "signed_distance_pairs",
    "disc_cull",
]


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
    xc, yc = x[:, None], y[:, None]
    # Written into preallocated (n, k, 2) arrays: the same values as
    # stacking the coordinate arrays, without np.stack's per-call cost (the
    # safety sets pose ~40,000 footprints a run on the 50-box scene).
    n, k = len(x), len(V)
    vertices = np.empty((n, k, 2))
    normals = np.empty((n, k, 2))
    vertices[:, :, 0] = c * V[:, 0] - s * V[:, 1] + xc
    vertices[:, :, 1] = s * V[:, 0] + c * V[:, 1] + yc
    ax = c * A[:, 0] - s * A[:, 1]
    ay = s * A[:, 0] + c * A[:, 1]
    normals[:, :, 0] = ax
    normals[:, :, 1] = ay
    offsets = polygon.b + ax * xc + ay * yc
    centres = np.empty((n, 2))
    centres[:, 0] = x
    centres[:, 1] = y
    return PosedFootprints(
        vertices=vertices,
        normals=normals,
        offsets=offsets,
        centres=centres,
        radius=float(np.sqrt((V**2).sum(axis=1)).max()),
    )


def pose_footprints_stack(polygons, x, y, yaw) -> PosedFootprints:
    """Several footprints with the same number of vertices, each posed at
    its own n poses, as one `PosedFootprints` of k n poses (footprint r's
    pose i at index r n + i): `polygons` k `ConvexPolygon`s (body frame),
    x, y [m], yaw [rad] (k, n) arrays. Per pose the same arithmetic as
    `pose_footprints` (elementwise, broadcast over the footprints), so the
    same values bit for bit; `radius` is (k n,), each pose its footprint's."""
    polygons = [check_polygon(p, "footprint") for p in polygons]
    if len({len(p.vertices) for p in polygons}) > 1:
        raise ValueError(
            "pose_footprints_stack: the footprints must have equal vertex counts"
        )
    x, y, yaw = (np.asarray(a, dtype=float) for a in (x, y, yaw))
    k, n = x.shape
    c, s = np.cos(yaw)[:, :, None], np.sin(yaw)[:, :, None]
    V = np.stack([p.vertices for p in polygons])[:, None]  # (k, 1, n_v, 2)
    A = np.stack([p.A for p in polygons])[:, None]
    b = np.stack([p.b for p in polygons])[:, None]
    vx = c * V[..., 0] - s * V[..., 1] + x[:, :, None]
    vy = s * V[..., 0] + c * V[..., 1] + y[:, :, None]
    ax = c * A[..., 0] - s * A[..., 1]
    ay = s * A[..., 0] + c * A[..., 1]
    offsets = b + ax * x[:, :, None] + ay * y[:, :, None]
    radii = np.array(
        [float(np.sqrt((p.vertices**2).sum(axis=1)).max()) for p in polygons]
    )
    n_v = V.shape[2]
    return PosedFootprints(
        vertices=np.stack([vx, vy], axis=-1).reshape(k * n, n_v, 2),
        normals=np.stack([ax, ay], axis=-1).reshape(k * n, n_v, 2),
        offsets=offsets.reshape(k * n, n_v),
        centres=np.stack([x, y], axis=-1).reshape(k * n, 2),
        radius=np.repeat(radii, n),
    )


def _robot_on_path(path: Path, robot_footprint: ConvexPolygon, s) -> PosedFootprints:
    s = np.asarray(s, dtype=float)
    if s.ndim != 1 or len(s) == 0:
        raise ValueError(
            f"s must be a non-empty 1-D array of arc lengths, got {s.shape}"
        )
    if not np.all(np.isfinite(s)):
        raise ValueError("s must be finite")
    x, y, theta = path.pose_2d(s)
    return pose_footprints(robot_footprint, x, y, theta)


def _obstacle_poses(obstacle_footprint: ConvexPolygon, poses) -> PosedFootprints:
    poses = np.asarray(poses, dtype=float)
    if poses.ndim != 2 or poses.shape[1] != 3 or len(poses) == 0:
        raise ValueError(
            f"poses must be an (n_t, 3) array of [x, y, yaw] rows, got {poses.shape}"
        )
    if not np.all(np.isfinite(poses)):
        raise ValueError("poses must be finite")
    return pose_footprints(obstacle_footprint, poses[:, 0], poses[:, 1], poses[:, 2])


def _gap(P: PosedFootprints, Q: PosedFootprints, p_index, q_index):
    """max over P's edges i of min over Q's vertices j of a_i . q_j - b_i."""
    pn, pb = P.normals[p_index], P.offsets[p_index]
    qv = Q.vertices[q_index]
    qx, qy = qv[..., 0], qv[..., 1]
    best = None
    for i in range(pn.shape[-2]):
        ax, ay = pn[..., i, 0], pn[..., i, 1]
        m = ax[..., None] * qx + ay[..., None] * qy  # (..., k_q)
        g = m.min(axis=-1) - pb[..., i]
        best = g if best is None else np.maximum(best, g)
    return best


def _vertex_edge_d2(P: PosedFootprints, Q: PosedFootprints, p_index, q_index):
    """Smallest squared distance from P's vertices to Q's edges."""
    pv = P.vertices[p_index]
    qv = Q.vertices[q_index]
    k_q = qv.shape[-2]
    best = None
    for j in range(k_q):
        a = qv[..., j, :]
        b = qv[..., (j + 1) % k_q, :]
        ex, ey = b[..., 0] - a[..., 0], b[..., 1] - a[..., 1]
        # |e|^2 is the same at every pose (rigid motion), but computing it
        # here keeps the function valid for any posed arrays.
        inv_ee = 1.0 / (ex * ex + ey * ey)
        for i in range(pv.shape[-2]):
            px = pv[..., i, 0] - a[..., 0]
            py = pv[..., i, 1] - a[..., 1]
            u = np.clip((px * ex + py * ey) * inv_ee, 0.0, 1.0)
            dx = px - u * ex
            dy = py - u * ey
            d2 = dx * dx + dy * dy
            best = d2 if best is None else np.minimum(best, d2)
    return best


# Cells up to which the per-cell kernels evaluate every vertex / edge pair
# in one broadcast (`_gap_pairs`, `_vertex_edge_pairs`) instead of a loop of
# (n,) operations per pair: on few cells the loop's ~1 us per numpy call is
# the cost (measured 2-5x faster up to these sizes); on more cells the
# broadcast's (k, k, n) temporaries leave the caches (and, past ~128 kB,
# glibc's mmap threshold), and the loop is as fast or faster.
_GAP_PAIRS_MAX = 1024
_VERTEX_EDGE_PAIRS_MAX = 512


def _gap_cells(P: PosedFootprints, Q: PosedFootprints, p_index, q_index):
    """`_gap` for 1-D index arrays, from `PosedFootprints.columns`: per
    element the same products, sums, minima and maxima as `_gap`, so the
    same values (without its (n, k, 2) gathers and axis reductions)."""
    if len(p_index) <= _GAP_PAIRS_MAX:
        return _gap_pairs(P, Q, p_index, q_index)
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


def _gap_pairs(P: PosedFootprints, Q: PosedFootprints, p_index, q_index):
    """`_gap_cells` with every (edge of P, vertex of Q) pair in one
    broadcast: per element the same product a_x q_x + a_y q_y, the same
    offset subtracted, and the min over Q's vertices and max over P's
    edges (exact, so the order of the comparisons does not change them)."""
    pc, qc = P.columns(), Q.columns()
    qx = qc["vx"].take(q_index, axis=1)  # (k_q, n)
    qy = qc["vy"].take(q_index, axis=1)
    ax = pc["nx"].take(p_index, axis=1)[:, None]  # (k_p, 1, n)
    ay = pc["ny"].take(p_index, axis=1)[:, None]
    m = ax * qx
    m += ay * qy
    g = m.min(axis=1)
    g -= pc["b"].take(p_index, axis=1)
    return g.max(axis=0)


def _vertex_edge_d2_cells(P: PosedFootprints, Q: PosedFootprints, p_index, q_index):
    """`_vertex_edge_d2` for 1-D index arrays, from `PosedFootprints.columns`
    (the same values: the same arithmetic per element)."""
    if len(p_index) <= _VERTEX_EDGE_PAIRS_MAX:
        return _vertex_edge_pairs(P, Q, p_index, q_index)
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


def _vertex_edge_pairs(P: PosedFootprints, Q: PosedFootprints, p_index, q_index):
    """`_vertex_edge_d2_cells` with every (edge of Q, vertex of P) pair in
    one broadcast: per element the same operations in the same order
    (u = (p . e) / |e|^2 clipped to [0, 1] as maximum then minimum: the
    same value, up to the sign of a zero u, which leaves p - u e and so
    the squares unchanged), and the min over the pairs (exact in any
    order: the squared distances are never NaN for finite poses)."""
    pc, qc = P.columns(), Q.columns()
    vx = pc["vx"].take(p_index, axis=1)  # (k_p, n)
    vy = pc["vy"].take(p_index, axis=1)
    ax = qc["vx"].take(q_index, axis=1)[:, None]  # (k_q, 1, n)
    ay = qc["vy"].take(q_index, axis=1)[:, None]
    ex = qc["ex"].take(q_index, axis=1)[:, None]
    ey = qc["ey"].take(q_index, axis=1)[:, None]
    inv_ee = qc["inv_ee"].take(q_index, axis=1)[:, None]
    px = vx - ax  # (k_q, k_p, n)
    py = vy - ay
    u = px * ex
    u += py * ey
    u *= inv_ee
    np.maximum(u, 0.0, out=u)
    np.minimum(u, 1.0, out=u)
    dx = px - u * ex
    dy = py - u * ey
    dx *= dx
    dy *= dy
    dx += dy
    return dx.reshape(dx.shape[0] * dx.shape[1], dx.shape[2]).min(axis=0)


def signed_distance_pairs(
    robot: PosedFootprints, obstacle: PosedFootprints, robot_index, obstacle_index
) -> np.ndarray:
    """Signed distance [m] between robot pose `robot_index[k]` and obstacle pose
    `obstacle_index[k]` for broadcast-compatible integer index arrays (the
    result has their broadcast shape). Same closed form as `polygon_distance`."""
    gap = np.maximum(
        _gap(robot, obstacle, robot_index, obstacle_index),
        _gap(obstacle, robot, obstacle_index, robot_index),
    )
    d2 = np.minimum(
        _vertex_edge_d2(robot, obstacle, robot_index, obstacle_index),
        _vertex_edge_d2(obstacle, robot, obstacle_index, robot_index),
    )
    return np.where(gap > 0.0, np.sqrt(d2), gap)


def path_distance_grid(
    path: Path,
    robot_footprint: ConvexPolygon,
    obstacle_footprint: ConvexPolygon,
    poses,
    s,
) -> np.ndarray:
    """Signed robot-obstacle distance on the s-t grid, shape (n_t, n_s) [m].

    Args:
        path: the path; the robot footprint is posed at r(s) with yaw theta(s).
        robot_footprint: the robot's footprint in its body frame.
        obstacle_footprint: the obstacle's footprint in its body frame.
        poses: (n_t, 3) obstacle poses [x (m), y (m), yaw (rad)], one per row
            (prediction time) of the result.
        s: (n_s,) arc lengths [m], one per column.

    Returns:
        d[k, i]: the distance between the robot at s[i] and the obstacle at
        poses[k] when apart, minus the penetration depth when they overlap
        (negative), as `polygon_distance(...).signed_distance`.

    Raises ValueError for wrong shapes, non-finite values or non-polygons.
    """
    robot = _robot_on_path(path, robot_footprint, s)
    obstacle = _obstacle_poses(obstacle_footprint, poses)
    t_index = np.arange(len(obstacle))[:, None]
    s_index = np.arange(len(robot))[None, :]
    return signed_distance_pairs(robot, obstacle, s_index, t_index)


def occupancy_from_posed(
    robot: PosedFootprints, obstacle: PosedFootprints, threshold
) -> np.ndarray:
    """Occupied cells `distance < threshold[t]` for posed footprints, (n_t, n_s).

    `threshold` is a scalar or an (n_t,) array [m], >= 0. Cells whose
    enclosing discs are at least `threshold` apart are free without further
    work (the disc gap is a lower bound on the polygons' distance when it is
    positive); the closed form runs only on the others.
    """
    n_t, n_s = len(obstacle), len(robot)
    threshold = np.broadcast_to(np.asarray(threshold, dtype=float), (n_t,))
    diff = obstacle.centres[:, None, :] - robot.centres[None, :, :]
    centre_gap = np.sqrt((diff**2).sum(axis=-1)) - (robot.radius + obstacle.radius)
    candidate = centre_gap < threshold[:, None]
    result = np.zeros((n_t, n_s), dtype=bool)
    t_idx, s_idx = np.nonzero(candidate)
    if len(t_idx):
        d = signed_distance_pairs(robot, obstacle, s_idx, t_idx)
        result[t_idx, s_idx] = d < threshold[t_idx]
    return result


def disc_cull(robot: PosedFootprints, obstacle: PosedFootprints, t_idx, s_idx, outer):
    """The disc culling of the pairs (obstacle pose t_idx[i], robot pose
    s_idx[i]) (1-D integer arrays) against outer (n_t,) [m], shared by
    `occupancy_levels_from_posed` with `cells`, `narrow_phase` and the
    safety sets' `near_pairs` (one arithmetic, so the same pairs kept bit
    for bit): (keep, centre, disc), per pair the distance of the body
    origins [m] (from the coordinates' columns: the same squares and sum
    as (diff**2).sum(axis=-1), without the (n, 2) gathers and the
    reduction over the short axis), the disc gap centre - (R + O) [m] (the
    two enclosing radii: one footprint's, or one per pose for
    `pose_footprints_stack`) and keep = disc < outer[t] (a lower bound on
    the distance: the pairs dropped are at least outer apart)."""
    radii = robot.radius + np.asarray(obstacle.radius, dtype=float)
    oc, rc = obstacle.centres, robot.centres
    dx = oc[:, 0].take(t_idx) - rc[:, 0].take(s_idx)
    dy = oc[:, 1].take(t_idx) - rc[:, 1].take(s_idx)
    centre = np.sqrt(dx * dx + dy * dy)
    disc = centre - (radii if radii.ndim == 0 else radii.take(t_idx))
    return disc < outer.take(t_idx), centre, disc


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
    if cells is None:
        # One footprint's disc radius, or one per pose
        # (`pose_footprints_stack`): the same sum per pose either way.
        radii = robot.radius + np.asarray(obstacle.radius, dtype=float)
        diff = obstacle.centres[:, None, :] - robot.centres[None, :, :]
        centre_gap = np.sqrt((diff**2).sum(axis=-1)) - (
            radii if radii.ndim == 0 else radii[:, None]
        )
        t_idx, s_idx = np.nonzero(centre_gap < outer[:, None])
    else:
        t_idx, s_idx = cells
        keep = disc_cull(robot, obstacle, t_idx, s_idx, outer)[0]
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


def occupancy(
    path: Path,
    robot_footprint: ConvexPolygon,
    obstacle_footprint: ConvexPolygon,
    poses,
    s,
    clearance: float,
    inflation,
) -> np.ndarray:
    """The occupied cells of the s-t grid, bool (n_t, n_s).

    Occupied where `path_distance_grid(...) < clearance + inflation[t]`.

    Args:
        path, robot_footprint, obstacle_footprint, poses, s: as in
            `path_distance_grid`.
        clearance: the required clearance [m], >= 0 (e.g. the scenario's
            safety distance).
        inflation: scalar or (n_t,) extra margin per prediction time [m],
            >= 0 (e.g. k sigma(t) of the predicted position).
    """
    clearance = float(clearance)
    if not (np.isfinite(clearance) and clearance >= 0.0):
        raise ValueError(f"clearance must be finite and >= 0, got {clearance}")
    robot = _robot_on_path(path, robot_footprint, s)
    obstacle = _obstacle_poses(obstacle_footprint, poses)
    inflation = np.asarray(inflation, dtype=float)
    if inflation.ndim > 1 or (inflation.ndim == 1 and len(inflation) != len(obstacle)):
        raise ValueError(
            f"inflation must be a scalar or have one entry per pose ({len(obstacle)}), "
            f"got shape {inflation.shape}"
        )
    if not (np.all(np.isfinite(inflation)) and np.all(inflation >= 0.0)):
        raise ValueError("inflation must be finite and >= 0")
    return occupancy_from_posed(robot, obstacle, clearance + inflation)


def predict_poses(
    estimate, covariance, times, model: str = "constant_acceleration"
) -> tuple[np.ndarray, np.ndarray]:
    """Constant-acceleration prediction of an obstacle and its position spread
    (another `model`: `pfs_drake.estimation.models.predict_states`, the same
    outputs).

    Args:
        estimate: the estimator's 8-vector [x, y (m), vx, vy (m/s), ax, ay
            (m/s^2), yaw (rad), yaw_rate (rad/s)] at the prediction's start.
        covariance: its 8x8 covariance (SI units squared), or a 64-vector
            row-major (the estimator's `covariance` port).
        times: (n_t,) prediction times from the estimate's instant [s], >= 0.

    Returns:
        poses: (n_t, 3) [x, y, yaw] with p(t) = p + v t + a t^2 / 2 and
            yaw(t) = yaw + yaw_rate t.
        sigma: (n_t,) the position standard deviation along the worst axis
            [m]: sqrt of the largest eigenvalue of the 2x2 position block of
            F(t) P F(t)^T, F(t) the constant-acceleration transition. It is
            the spread of the extrapolated estimate (no process noise added:
            the filter's jerk noise integrated over seconds would claim
            metres of spread that the obstacles' motions do not show; the
            replanning period, not the inflation, absorbs model changes).
    """
    if model != "constant_acceleration":
        poses, cov = predict_states(model, estimate, covariance, times)
        return poses, worst_axis_sigma(cov)
    m = np.asarray(estimate, dtype=float).reshape(8)
    P = np.asarray(covariance, dtype=float).reshape(8, 8)
    t = np.atleast_1d(np.asarray(times, dtype=float))
    half = 0.5 * t * t
    poses = np.column_stack(
        [
            m[0] + m[2] * t + m[4] * half,
            m[1] + m[3] * t + m[5] * half,
            m[6] + m[7] * t,
        ]
    )
    # Rows of F(t) for x and y: coefficients on (p, v, a) of that axis.
    F = np.zeros((len(t), 2, 8))
    F[:, 0, 0] = F[:, 1, 1] = 1.0
    F[:, 0, 2] = F[:, 1, 3] = t
    F[:, 0, 4] = F[:, 1, 5] = half
    if np.all(np.isfinite(P)):
        S = F @ P @ F.transpose(0, 2, 1)
        tr = 0.5 * (S[:, 0, 0] + S[:, 1, 1])
        det = S[:, 0, 0] * S[:, 1, 1] - S[:, 0, 1] * S[:, 1, 0]
        lam = tr + np.sqrt(np.maximum(tr * tr - det, 0.0))
        sigma = np.sqrt(np.maximum(lam, 0.0))
    else:
        sigma = np.full(len(t), np.inf)
    return poses, sigma


# The motion models `predict_poses_stack` predicts (the ones without a turn:
# their poses are elementwise in the estimate, their spread one matmul).
STACKED_MODELS = ("constant_acceleration", "constant_velocity")


def predict_poses_stack(
    estimates, covariances, times, model: str = "constant_acceleration"
) -> tuple[np.ndarray, np.ndarray]:
    """`predict_poses` of k obstacles at once for a model of
    `STACKED_MODELS`: estimates (k, 8), covariances (k, 8, 8) (or (k, 64)),
    times (n_t,) [s]. Returns poses (k, n_t, 3) [m, m, rad] and sigma
    (k, n_t) [m], obstacle r's rows those of
    `predict_poses(estimates[r], covariances[r], times, model)`: the same
    elementwise expressions broadcast over the obstacles and the same matmul
    per (2, 8) @ (8, 8) slice (numpy loops over the stacked slices with one
    kernel), so the same values (constant_velocity: those of
    `predict_states` and `worst_axis_sigma`, inf for a non-finite
    covariance as there)."""
    if model not in STACKED_MODELS:
        raise ValueError(f"model must be one of {STACKED_MODELS}, got {model!r}")
    m = np.asarray(estimates, dtype=float).reshape(-1, 8)
    P = np.asarray(covariances, dtype=float).reshape(len(m), 8, 8)
    t = np.atleast_1d(np.asarray(times, dtype=float))
    finite = np.isfinite(P).all(axis=(1, 2))
    F = np.zeros((len(t), 2, 8))
    F[:, 0, 0] = F[:, 1, 1] = 1.0
    F[:, 0, 2] = F[:, 1, 3] = t
    if model == "constant_velocity":
        # predict_states without the arc and the acceleration.
        poses = np.stack(
            [
                m[:, 0, None] + m[:, 2, None] * t,
                m[:, 1, None] + m[:, 3, None] * t,
                m[:, 6, None] + m[:, 7, None] * t,
            ],
            axis=-1,
        )
        sigma = np.empty((len(m), len(t)))
        sigma[~finite] = np.inf  # worst_axis_sigma of a non-finite covariance
        if np.any(finite):
            cov = F[None] @ P[finite][:, None] @ F.transpose(0, 2, 1)[None]
            sigma[finite] = worst_axis_sigma(cov.reshape(-1, 2, 2)).reshape(-1, len(t))
        return poses, sigma
    half = 0.5 * t * t
    poses = np.stack(
        [
            m[:, 0, None] + m[:, 2, None] * t + m[:, 4, None] * half,
            m[:, 1, None] + m[:, 3, None] * t + m[:, 5, None] * half,
            m[:, 6, None] + m[:, 7, None] * t,
        ],
        axis=-1,
    )
    F[:, 0, 4] = F[:, 1, 5] = half
    sigma = np.full((len(m), len(t)), np.inf)
    if np.any(finite):
        S = F[None] @ P[finite][:, None] @ F.transpose(0, 2, 1)[None]
        tr = 0.5 * (S[..., 0, 0] + S[..., 1, 1])
        det = S[..., 0, 0] * S[..., 1, 1] - S[..., 0, 1] * S[..., 1, 0]
        lam = tr + np.sqrt(np.maximum(tr * tr - det, 0.0))
        sigma[finite] = np.sqrt(np.maximum(lam, 0.0))
    return poses, sigma
