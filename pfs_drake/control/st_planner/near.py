"""Sparse narrow phase of the safety sets (`reach`, `returns`; issue 22's
sixth round): which (pose, cell) pairs of a list are closer than a
threshold, returned as the pairs themselves.

`near_pairs` is `occupancy_levels_from_posed(robot, obstacle, outer, outer,
cells=(t, s))[1]` read at the given pairs: the same disc culling
(`occupancy.disc_cull`), the same separating-axis gaps and vertex-edge
distances element by element (`narrow_phase.separating_gap`,
`vertex_edge_distance`), so the same booleans bit for bit, without the
dense (n_t, n_s) arrays: the "may return" set's pairs index hundreds of
footprint copies against thousands of cells, and its dense arrays and
their prefix sums cost more than the distances.

Units: m.
"""

from __future__ import annotations

import numpy as np

from pfs_drake.prediction.narrow_phase import (
    classification_margin,
    separating_gap,
    vertex_edge_distance,
)
from pfs_drake.prediction.occupancy import PosedFootprints, disc_cull


def near_pairs(
    robot: PosedFootprints,
    obstacle: PosedFootprints,
    outer,
    t_idx,
    s_idx,
    bounds=None,
) -> tuple[np.ndarray, np.ndarray]:
    """(t, s) of the pairs (obstacle pose t_idx[i], robot pose s_idx[i])
    whose signed distance is below outer[t] [m] (an (n_t,) array or a
    scalar), in the order given; each pair's verdict is the one of
    `occupancy_levels_from_posed` with `cells` (module docstring). With
    `bounds` (rho_robot, rho_obstacle [m], kappa: `inner_radius` of the two
    footprints, rho_obstacle a scalar or one per obstacle pose, and a lower
    bound on the `vertex_angle_factor` of both), the pairs the
    disc bounds or the gap decide take no further work
    (`narrow_phase.levels_by_bounds` for one level: the same verdicts)."""
    t_idx = np.asarray(t_idx, dtype=np.intp)
    s_idx = np.asarray(s_idx, dtype=np.intp)
    outer = np.broadcast_to(np.asarray(outer, dtype=float), (len(obstacle),))
    keep, centre, _ = disc_cull(robot, obstacle, t_idx, s_idx, outer)
    t_idx, s_idx = t_idx[keep], s_idx[keep]
    outer_c = outer.take(t_idx)
    hit = np.zeros(len(t_idx), dtype=bool)
    todo = np.arange(len(t_idx))
    margin = kappa = None
    if bounds is not None and len(t_idx):
        rho_robot, rho_obstacle, kappa = bounds
        margin = classification_margin(robot, obstacle, kappa)
        rho = rho_robot + np.asarray(rho_obstacle, dtype=float)
        with np.errstate(invalid="ignore", over="ignore"):
            upper = centre[keep] - (rho if rho.ndim == 0 else rho.take(t_idx))
            upper += margin
        inside = upper < outer_c
        hit[inside] = True
        todo = np.flatnonzero(~inside)
    if len(todo) == 0:
        return t_idx[hit], s_idx[hit]
    ts, ss, o = t_idx[todo], s_idx[todo], outer_c[todo]
    gap = separating_gap(robot, obstacle, ts, ss)
    # Apart (gap > 0) yet below the threshold: only those need the
    # vertex-edge distance (the gap is a lower bound on it); with bounds,
    # not those the gap's upper bound gap / kappa already puts below it.
    apart = (gap > 0.0) & (gap < o)
    hit[todo] = ~apart & (gap < o)
    if margin is not None:
        with np.errstate(invalid="ignore", over="ignore"):
            sure = apart & (gap / kappa + margin < o)
        hit[todo[sure]] = True
        apart &= ~sure
    if np.any(apart):
        hit[todo[apart]] = vertex_edge_distance(
            robot, obstacle, ts[apart], ss[apart], below=o[apart]
        )
    return t_idx[hit], s_idx[hit]


__all__ = ["near_pairs"]
