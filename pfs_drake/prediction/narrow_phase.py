"""The s-t occupancy's narrow phase by bounds (issue 22): the occupancy
masks of `occupancy_levels_from_posed` at a cost per cell that does not
grow with the covered area: a cell well inside or well outside a level's
set is classified from bounds on its signed distance sd; only the cells
near a level's boundary get the separating-axis gap, and of those only the
ones the gap does not decide get the vertex-edge distances.

The bounds, per cell (robot footprint R at the cell, obstacle footprint O
at the knot), from quantities the broad phase has or the gap gives:

* discs: with D the distance of the two body origins, R and O inside discs
  of radii r_R, r_O about them (their enclosing discs) and containing discs
  of radii rho_R, rho_O (their inradii about the origins),
  D - r_R - r_O <= sd <= D - rho_R - rho_O (the signed distance of convex
  sets decreases as either set grows: the distance of separated sets, and
  minus the depth of overlapping ones, which must be translated further
  apart; for two discs it is D minus the radii);
* the gap: the separating-axis gap g (the largest separation over the two
  polygons' edge normals) is a lower bound on sd, equal to it when g <= 0,
  and for separated polygons g >= kappa sd, kappa the least
  `vertex_angle_factor` of the two (the closest points' direction lies in
  the normal cones of both closest features; the intersection of the two
  cones has boundary rays that are edge normals of one of the polygons,
  within half the cone's angle, at most (pi - beta) / 2, of that
  direction, and the separation along such a normal is sd times the cosine
  of that angle; for a vertex-edge pair it is the edge's normal itself).

Per level threshold T a cell is occupied when an upper bound is below
T - margin, free when a lower bound is at least T + margin, and else gets
the plain computation (the same functions on the same arrays as
`occupancy_levels_from_posed`, so the same values bit for bit). The
classified cells' masks equal the plain ones exactly (as booleans, not as
distances) because `margin` exceeds the rounding of the plain computation
and of the bounds: it is `(_MARGIN_ABS + _MARGIN_REL * scale) / kappa`,
scale the coordinates' magnitude [m] (the rounding of the distances is a
few ulp of it); and a free cell at a distance of at least margin never has
a computed gap <= 0 (which the plain computation would take as its
distance), since its gap is at least kappa margin. A non-finite coordinate
anywhere in the call makes the margin infinite, so no bound decides and
every cell gets the plain computation; a NaN threshold decides nothing
either (its comparisons fail).

Unions: where a level is wanted only as the union over several stacked
obstacles (the planner's look-ahead levels), a cell some obstacle's bounds
or gap already decided occupied at that level is not evaluated for the
others at it (`levels_by_bounds`' `known`): every cell set is set by an
exact decision, and a cell left unevaluated is already in the union, so the
union is the plain one bit for bit while the per-obstacle masks are not.

Units: m.
"""

from __future__ import annotations

import numpy as np

from pfs_drake.model.geometry import ConvexPolygon
from pfs_drake.prediction.occupancy import (
    PosedFootprints,
    _gap_cells,
    _vertex_edge_d2_cells,
    disc_cull,
)

__all__ = [
    "inner_radius",
    "vertex_angle_factor",
    "classification_margin",
    "classify_blocks",
    "levels_by_bounds",
    "separating_gap",
    "vertex_edge_distance",
]

# The classification's margin [m] over the plain computation's rounding:
# that rounding is a few ulp of the coordinates (~1e-15 m on metre-sized
# scenes, ~1e-13 m at 1 km), far below these.
_MARGIN_ABS = 1e-9
_MARGIN_REL = 1e-12


def inner_radius(polygon: ConvexPolygon) -> float:
    """The radius [m] of the largest disc about the body origin inside the
    polygon (its least edge offset), or -inf when the origin is not inside
    (no such disc: the disc bound is not used)."""
    rho = float(np.min(polygon.b))
    return rho if rho > 0.0 else -np.inf


def vertex_angle_factor(vertices) -> float:
    """The least sin(beta / 2) over the interior angles beta of convex
    polygons, vertices (..., k, 2) [m] in order (any pose: the angles are
    those of the body). In (0, 1]: 1/sqrt(2) for rectangles, near 0 for a
    spike."""
    v = np.asarray(vertices, dtype=float)
    v = v.reshape(-1, v.shape[-2], 2)
    e_in = v - np.roll(v, 1, axis=1)
    e_out = np.roll(v, -1, axis=1) - v
    # cos of the turn between consecutive edges; sin(beta / 2) =
    # cos(turn / 2) = sqrt((1 + cos turn) / 2).
    dot = (e_in * e_out).sum(axis=-1)
    norm = np.sqrt((e_in * e_in).sum(axis=-1) * (e_out * e_out).sum(axis=-1))
    cos_turn = float(np.min(dot / norm))
    return float(np.sqrt(max(0.0, 0.5 * (1.0 + cos_turn))))


def classification_margin(robot, obstacle, kappa: float) -> float:
    """The classification's margin [m] for footprints posed as `robot` and
    `obstacle` (module docstring): above the rounding of the distances,
    which grows with the coordinates, over kappa (in (0, 1])."""
    if not 0.0 < kappa <= 1.0:
        raise ValueError(f"kappa must be in (0, 1], got {kappa}")
    with np.errstate(invalid="ignore", over="ignore"):
        # np.max propagates a NaN (Python's max would drop it depending on
        # the order of its arguments), and a non-finite scale gives an
        # infinite margin: no bound decides, every cell gets the closed form.
        scale = float(
            np.max(
                np.abs(
                    np.concatenate([robot.centres.ravel(), obstacle.centres.ravel()])
                )
            )
        )
    if not np.isfinite(scale):
        return np.inf
    return (_MARGIN_ABS + _MARGIN_REL * scale) / kappa


def classify_blocks(upper, lower, thresholds, gates, margin: float):
    """The classification of whole blocks of cells (a block level above
    `levels_by_bounds`): per (row, block) pair an upper bound `upper` on
    the signed distance of every cell of the block (e.g. the centre
    distance of the block's disc plus the spread of its cells' centres
    minus the inner radii) and a lower bound `lower` on every cell's disc
    gap [m] (the block disc's gap), and per level the pair's threshold and
    gate (arrays like upper). Returns (per level the pairs whose cells are
    all occupied, the pairs decided at every level: all their cells occupied
    or all free, with the same margin argument as `levels_by_bounds`); a
    non-finite bound decides nothing."""
    inside, decided = [], np.ones(len(upper), dtype=bool)
    with np.errstate(invalid="ignore"):
        for t, g in zip(thresholds, gates):
            # Scalars or arrays like upper.
            i = upper + margin < t
            o = (lower - margin >= t) | (lower >= g)
            inside.append(i)
            decided &= i | o
    return inside, decided


def gather(values, index) -> list:
    """Each of `values` (scalars [m], or arrays indexed by row) at the rows
    `index`: a scalar as it is, an array taken once however often it is
    listed (the levels share their gates)."""
    taken = {}
    out = []
    for v in values:
        if np.ndim(v) == 0:
            out.append(float(v))
            continue
        if id(v) not in taken:
            taken[id(v)] = v.take(index)
        out.append(taken[id(v)])
    return out


def separating_gap(robot, obstacle, t_idx, s_idx):
    """The separating-axis gap [m] of `occupancy_levels_from_posed` at the
    pairs (obstacle pose t_idx[i], robot pose s_idx[i]): a lower bound on
    their distance, and their signed distance where it is <= 0."""
    return np.maximum(
        _gap_cells(robot, obstacle, s_idx, t_idx),
        _gap_cells(obstacle, robot, t_idx, s_idx),
    )


def vertex_edge_distance(robot, obstacle, t_idx, s_idx, below=None):
    """The vertex-edge distance [m] of `occupancy_levels_from_posed` at the
    pairs (obstacle pose t_idx[i], robot pose s_idx[i]): sqrt(min(d2_a,
    d2_b)), d2_a and d2_b the two directions' squared vertex-edge
    distances. With `below` (per pair thresholds [m]) the verdicts
    distance < below instead, d2_b evaluated only where sqrt(d2_a) is not
    already below: sqrt is monotone in floating point, so sqrt(min(a, b))
    <= sqrt(a), the same verdicts."""
    a = _vertex_edge_d2_cells(robot, obstacle, s_idx, t_idx)
    if below is None:
        b = _vertex_edge_d2_cells(obstacle, robot, t_idx, s_idx)
        return np.sqrt(np.minimum(a, b))
    out = np.sqrt(a) < below
    rest = np.flatnonzero(~out)
    if len(rest):
        ts, ss = t_idx[rest], s_idx[rest]
        b = _vertex_edge_d2_cells(obstacle, robot, ts, ss)
        out[rest] = np.sqrt(np.minimum(a[rest], b)) < below[rest]
    return out


def levels_by_bounds(
    robot: PosedFootprints,
    obstacle: PosedFootprints,
    cells,
    thresholds,
    gates,
    outer,
    rho_robot: float,
    rho_obstacle,
    kappa: float,
    known=None,
) -> list:
    """Occupancy masks, one bool (n_t, n_s) array per level, equal to the
    plain per-cell computation's, from the classification of the module
    docstring.

    With `known`, the levels whose masks are wanted only as a union over
    stacked obstacles are not evaluated where that union is already known
    (module docstring, "Unions").

    The plain mask of level l at a cell is `(disc gap < G_l) & (gap < G_l)
    & (d < T_l)`, d the distance of `occupancy_levels_from_posed` with the
    outer thresholds `outer` (the gap where it is <= 0 or >= outer, else
    the vertex-edge distance): for G_l = outer, that function's mask
    `distance < T_l`; for a smaller gate, the outer mask of a call with
    G_l as its outer threshold (the same d where the gap is below G_l, and
    False elsewhere in both).

    Args:
        robot: the robot's footprint posed at the n_s cells.
        obstacle: the obstacle's footprints posed at n_t rows (knots, or
            knots of several stacked obstacles).
        cells: (t indices, s indices) of the only cells that may be
            occupied (a broad phase's: every other cell's disc gap is
            known to be >= outer at its row).
        thresholds: per level an (n_t,) array or a scalar T_l [m]; gates:
            per level an (n_t,) array or a scalar G_l [m], T_l <= G_l <=
            outer.
        outer: (n_t,) the pass's outer threshold [m].
        rho_robot: `inner_radius` of the robot's footprint [m];
            rho_obstacle: the obstacles', a scalar or (n_t,) per row [m].
        kappa: a lower bound in (0, 1] on `vertex_angle_factor` of the
            robot's and the obstacles' footprints.
        known: None, or per level None (the level's masks per row, as
            above) or a bool (n_k, n_s) array: the cells known to lie in the
            union over the stacked obstacles of the level's masks, row t
            standing for knot t % n_k (rows of obstacle r at r n_k + knot).
            Updated in place with the cells this call decides occupied; the
            level's returned masks then hold only the occupied cells not
            already known when they were decided, so that `known` OR the
            masks' union over the obstacles is the plain union exactly.
    """
    margin = classification_margin(robot, obstacle, kappa)
    n_t, n_s = len(obstacle), len(robot)
    masks = [np.zeros((n_t, n_s), dtype=bool) for _ in thresholds]
    t_idx, s_idx = (np.asarray(a, dtype=np.intp) for a in cells)
    # The centre distance and disc gap of `occupancy_levels_from_posed`'s
    # cull (the same function).
    keep, centre, disc = disc_cull(robot, obstacle, t_idx, s_idx, outer)
    t_idx, s_idx, centre, disc = t_idx[keep], s_idx[keep], centre[keep], disc[keep]
    if len(t_idx) == 0:
        return masks
    with np.errstate(invalid="ignore", over="ignore"):
        rho = rho_robot + np.asarray(rho_obstacle, dtype=float)
        upper = centre - (rho if rho.ndim == 0 else rho.take(t_idx)) + margin
        lower = disc - margin
    thr = gather(thresholds, t_idx)
    gate = gather(gates, t_idx)
    flat = t_idx * n_s + s_idx
    unions = [None] * len(masks) if known is None else list(known)
    key = None
    if any(u is not None for u in unions):
        n_k = next(u for u in unions if u is not None).shape[0]
        key = (t_idx % n_k) * n_s + s_idx  # the cell's index in a union
    # Per level: decided by the discs, or left for the gap.
    pending = []
    for mask, t, g, u in zip(masks, thr, gate, unions):
        inside = upper < t
        mask.ravel()[flat[inside]] = True
        if u is not None:
            u.ravel()[key[inside]] = True
        pending.append(~(inside | (lower >= t) | (disc >= g)))
    # A union's cells known occupied (by any row: after every row's
    # marks) need no evaluation at that level.
    for p, u in zip(pending, unions):
        if u is not None:
            p &= ~u.ravel().take(key)
    todo = np.flatnonzero(np.logical_or.reduce(pending))
    if len(todo) == 0:
        return masks
    gap = separating_gap(robot, obstacle, t_idx[todo], s_idx[todo])
    with np.errstate(invalid="ignore", over="ignore"):
        upper_gap = gap / kappa + margin
    apart = gap > 0.0
    need = []
    thr_todo = gather(thr, todo)
    for mask, p, t, g, u in zip(masks, pending, thr_todo, gather(gate, todo), unions):
        p = p[todo]
        # The plain branches (gap >= gate: free; gap <= 0: d = gap; else d
        # >= 0, so free for T <= 0) and the gap's bounds.
        occupied = p & (gap < g) & np.where(apart, upper_gap < t, gap < t)
        mask.ravel()[flat[todo[occupied]]] = True
        if u is not None:
            u.ravel()[key[todo[occupied]]] = True
        need.append(p & (gap < g) & apart & (t > 0.0) & ~occupied & (gap - margin < t))
    for n, u in zip(need, unions):
        if u is not None:
            n &= ~u.ravel().take(key[todo])
    cells_ve = np.flatnonzero(np.logical_or.reduce(need))
    if len(cells_ve) == 0:
        return masks
    index = todo[cells_ve]
    d = vertex_edge_distance(robot, obstacle, t_idx[index], s_idx[index])
    for mask, n, t in zip(masks, need, gather(thr_todo, cells_ve)):
        n = n[cells_ve]
        if np.any(n):
            mask.ravel()[flat[index[n]]] = d[n] < (t if np.ndim(t) == 0 else t[n])
    return masks
