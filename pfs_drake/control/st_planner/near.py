"""Sparse narrow phase of the safety sets (`reach`, `returns`; issue 22's
sixth round): which (pose, cell) pairs of a list are closer than a
threshold, returned as the pairs themselves.

`near_pairs` is `occupancy_levels_from_posed(robot, obstacle, outer, outer,
cells=(t, s))[1]` read at the given pairs: the same disc culling, the same
separating-axis gaps and vertex-edge distances element by element (the
`_cells` kernels of `prediction.occupancy`), so the same booleans bit for
bit, without the dense (n_t, n_s) arrays: the "may return" set's pairs
index hundreds of footprint copies against thousands of cells, and its
dense arrays and their prefix sums cost more than the distances.

Units: m.
"""

from __future__ import annotations

import numpy as np

from pfs_drake.prediction.occupancy import (
    PosedFootprints,
    _gap_cells,
    _vertex_edge_d2_cells,
)


def near_pairs(
    robot: PosedFootprints, obstacle: PosedFootprints, outer, t_idx, s_idx
) -> tuple[np.ndarray, np.ndarray]:
    """(t, s) of the pairs (obstacle pose t_idx[i], robot pose s_idx[i])
    whose signed distance is below outer[t] [m] (an (n_t,) array or a
    scalar), in the order given; each pair's verdict is the one of
    `occupancy_levels_from_posed` with `cells` (module docstring)."""
    t_idx = np.asarray(t_idx, dtype=np.intp)
    s_idx = np.asarray(s_idx, dtype=np.intp)
    outer = np.broadcast_to(np.asarray(outer, dtype=float), (len(obstacle),))
    radii = robot.radius + np.asarray(obstacle.radius, dtype=float)
    oc, rc = obstacle.centres, robot.centres
    dx = oc[:, 0].take(t_idx) - rc[:, 0].take(s_idx)
    dy = oc[:, 1].take(t_idx) - rc[:, 1].take(s_idx)
    keep = np.sqrt(dx * dx + dy * dy) - (
        radii if radii.ndim == 0 else radii.take(t_idx)
    ) < outer.take(t_idx)
    t_idx, s_idx = t_idx[keep], s_idx[keep]
    if len(t_idx) == 0:
        return t_idx, s_idx
    gap = np.maximum(
        _gap_cells(robot, obstacle, s_idx, t_idx),
        _gap_cells(obstacle, robot, t_idx, s_idx),
    )
    outer_c = outer.take(t_idx)
    # Apart (gap > 0) yet below the threshold: only those need the
    # vertex-edge distance (the gap is a lower bound on it).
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
    hit = d < outer_c
    return t_idx[hit], s_idx[hit]


__all__ = ["near_pairs"]
