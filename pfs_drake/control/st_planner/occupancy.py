"""The s-t occupancy of the predicted obstacles and what a profile makes of
it (package docstring, steps 1-3): the occupancy levels (inflated, hard,
contact) per obstacle, whether a profile touches an occupied cell, its
pass / yield decisions and its free corridor.

`_StOccupancy` is a mixin of `StPlanner`: its methods read the grids,
footprints and parameters `StPlanner.__init__` sets.

Units: m, s.
"""

from __future__ import annotations

import numpy as np

from pfs_drake.control.st_planner.params import PASS, YIELD
from pfs_drake.prediction.occupancy import (
    occupancy_levels_from_posed,
    pose_footprints,
)

# Cells per block of the broad phase's robot discs: a 16-cell block of the
# case study's grid spans ~0.2 m of path, so its disc is barely larger than
# the footprint's own.
_BLOCK = 16
# Slack [m] on the broad phase's bound for the rounding of the distances
# (~1e-15 m on metre-sized scenes; far below any clearance).
_BROAD_MARGIN = 1e-9


class _StOccupancy:
    """The occupancy methods of `StPlanner` (see the module docstring)."""

    # ------------------------------------------------------------ occupancy
    def occupancy(self, estimates, covariances) -> list:
        """Per obstacle (N+1, n_s) occupancy from the estimates (None for an
        unknown obstacle: no cells), inflation included."""
        return self.occupancy_levels(estimates, covariances)[0]

    def occupancy_levels(
        self, estimates, covariances, times=None, s_min: float = 0.0
    ) -> tuple[list, list, list]:
        """Per obstacle the (n_t, n_s) occupancies (inflated, hard, contact):
        closer than `clearance + inflation(t)` (`OccupancyPredictor`: by
        default min(k_sigma sigma(t), inflation_max)), closer
        than `clearance`, and overlapping, to the predicted footprint, at
        `times` [s] from now
        (default the N+1 knots). Only the cells from the one holding s_min
        [m] on are evaluated (the others are left free): a robot at s_min
        never goes back."""
        times = self.tau if times is None else np.asarray(times, float)
        n_s = len(self.s_grid)
        i_lo = min(max(int(s_min / self._ds), 0), n_s - 2)
        robot = self.robot_grid
        if i_lo:
            robot = robot.take(np.arange(i_lo, n_s))
        soft, hard, contact = [], [], []
        predicted = [
            None if est is None else self.prediction.predict(est, cov, times)
            for est, cov in zip(estimates, covariances)
        ]
        gaps = self._block_gaps(predicted, i_lo)
        for polygon, prediction, gap in zip(self.obstacles, predicted, gaps):
            if prediction is None or gap is None:
                soft.append(np.zeros((len(times), n_s), dtype=bool))
                hard.append(soft[-1])
                contact.append(soft[-1])
                continue
            poses, inflation = prediction
            posed = pose_footprints(polygon, poses[:, 0], poses[:, 1], poses[:, 2])
            outer = self.clearance + inflation
            c, h, s = occupancy_levels_from_posed(
                robot,
                posed,
                self.clearance,
                outer,
                core=0.0,
                cells=self._candidate_cells(gap, outer, i_lo, n_s),
            )
            if i_lo:
                pad = np.zeros((len(times), i_lo), bool)
                c, h, s = (np.concatenate([pad, x], axis=1) for x in (c, h, s))
            contact.append(c)
            hard.append(h)
            soft.append(s)
        return soft, hard, contact

    def _robot_blocks(self):
        """Bounding discs of the robot's footprints on the grid, per block of
        `_BLOCK` consecutive cells: (first cell (n_b,), centres (n_b, 2) [m],
        radii (n_b,) [m], each disc containing the block's footprints)."""
        if self._blocks is None:
            grid = self.robot_grid
            n_s = len(grid)
            first = np.arange(0, n_s, _BLOCK)
            centres = np.empty((len(first), 2))
            radii = np.empty(len(first))
            for b, i in enumerate(first):
                c = grid.centres[i : i + _BLOCK]
                centres[b] = 0.5 * (c.min(axis=0) + c.max(axis=0))
                spread = np.sqrt(((c - centres[b]) ** 2).sum(axis=1)).max()
                radii[b] = spread + grid.radius
            self._blocks = (first, centres, radii)
        return self._blocks

    def _block_gaps(self, predicted, i_lo: int) -> list:
        """The broad phase of `occupancy_levels`, vectorised over obstacles:
        per obstacle the (n_t, n_b) gaps [m] between its predicted
        footprint's enclosing disc at the predicted poses (`predicted`: per
        obstacle (poses, inflation) of `OccupancyPredictor.predict`, or
        None) and the robot's block discs (`_robot_blocks`, the blocks from
        the one holding cell i_lo on), or None when no gap is below the
        largest threshold (clearance + the largest inflation,
        `OccupancyPredictor.bound`; an unknown obstacle too): by the
        triangle inequality a cell's own disc gap in
        `occupancy_levels_from_posed` is at least its block's
        (`_BROAD_MARGIN` covers the rounding), so such an obstacle occupies
        no cell, and of the others only the cells of blocks with a gap below
        a knot's threshold can be occupied (`_candidate_cells`): the same
        occupancy without evaluating the rest of the grid."""
        out = [None] * len(predicted)
        known = [j for j, pred in enumerate(predicted) if pred is not None]
        if not known:
            return out
        first, centres, radii = self._robot_blocks()
        keep = first + _BLOCK > i_lo
        centres, radii = centres[keep], radii[keep]
        # The predicted centres (k, n_t) (for the paper's model the same
        # arithmetic as before the prediction models: p + v t + a t^2 / 2).
        x = np.stack([predicted[j][0][:, 0] for j in known])
        y = np.stack([predicted[j][0][:, 1] for j in known])
        dx = x[:, :, None] - centres[None, None, :, 0]
        dy = y[:, :, None] - centres[None, None, :, 1]
        radius = self._obstacle_radii[known][:, None, None]
        gap = np.sqrt(dx * dx + dy * dy) - radii - radius - _BROAD_MARGIN
        limit = self.clearance + self.prediction.bound([predicted[j][1] for j in known])
        # A non-finite prediction is not culled (NaN compares False).
        near = ~(gap >= limit).reshape(len(known), -1).all(axis=1)
        for row, j in enumerate(known):
            if near[row]:
                out[j] = np.where(np.isfinite(gap[row]), gap[row], -np.inf)
        return out

    def _candidate_cells(self, gap, outer, i_lo: int, n_s: int):
        """(t, s) indices, s relative to cell i_lo, of the cells in the
        blocks whose gap (`_block_gaps`) is below the knot's threshold
        `outer` [m] (n_t,)."""
        first = self._robot_blocks()[0]
        first = first[first + _BLOCK > i_lo]
        t_b, b = np.nonzero(~(gap >= np.asarray(outer, float)[:, None]))
        s_idx = (first[b][:, None] + np.arange(_BLOCK)).ravel() - i_lo
        t_idx = np.repeat(t_b, _BLOCK)
        valid = (s_idx >= 0) & (s_idx < n_s - i_lo)
        return t_idx[valid], s_idx[valid]

    def profile_blocked(self, occupied: np.ndarray, s_prof: np.ndarray) -> bool:
        """Whether a profile at the knots touches an occupied cell (the
        cells bracketing s_k at knots k and k+1, and s_{k+1} at knot k)."""
        fi = np.clip(s_prof / self._ds, 0.0, len(self.s_grid) - 1.000001)
        i0 = fi.astype(int)
        k = np.arange(len(s_prof))
        occ = occupied
        here = occ[k, i0] | occ[k, i0 + 1]
        later = occ[k[1:], i0[:-1]] | occ[k[1:], i0[:-1] + 1]
        earlier = occ[k[:-1], i0[1:]] | occ[k[:-1], i0[1:] + 1]
        return bool(here[1:].any() or later.any() or earlier.any())

    @staticmethod
    def row_extents(occ: np.ndarray):
        """(rows, first, last): the knots k with an occupied cell and, per
        such knot, the indices of its first and last occupied cells (the
        grid's s increases, so s[first], s[last] are the occupied cells'
        min and max)."""
        rows = np.flatnonzero(occ.any(axis=1))
        sub = occ[rows]
        first = sub.argmax(axis=1)
        last = occ.shape[1] - 1 - sub[:, ::-1].argmax(axis=1)
        return rows, first, last

    def decisions(self, occupancies, s_prof) -> np.ndarray:
        """Per obstacle PASS / YIELD / NONE for a profile at the knots: PASS
        when more of its occupied knots lie wholly behind the profile (all
        cells at or below s_k) than wholly ahead of it."""
        out = np.zeros(len(occupancies), dtype=int)
        s = self.s_grid
        s_prof = np.asarray(s_prof, float)
        for j, occ in enumerate(occupancies):
            rows, first, last = self.row_extents(occ)
            if len(rows) == 0:
                continue
            front = s[last] <= s_prof[rows]
            behind = ~front & (s[first] >= s_prof[rows])
            out[j] = PASS if front.sum() > behind.sum() else YIELD
        return out

    def corridor(self, occupied: np.ndarray, s_prof: np.ndarray):
        """At each knot, the free s-interval containing the profile [m],
        tightened between knots (the robot moves forward, so the lower bound
        of knot k+1 and the upper bound of knot k-1 also hold at knot k)."""
        ns = len(self.s_grid)
        idx = np.arange(ns)
        last = np.maximum.accumulate(np.where(occupied, idx, -1), axis=1)
        first = np.minimum.accumulate(np.where(occupied, idx, ns)[:, ::-1], axis=1)[
            :, ::-1
        ]
        i0 = np.clip((s_prof / self._ds).astype(int), 0, ns - 2)
        k = np.arange(len(s_prof))
        lo_i = last[k, i0]
        hi_i = first[k, i0 + 1]
        lo = np.where(lo_i < 0, 0.0, self.s_grid[np.minimum(lo_i + 1, ns - 1)])
        hi = np.where(hi_i >= ns, self.s_f, self.s_grid[np.maximum(hi_i - 1, 0)])
        lo_t = lo.copy()
        lo_t[:-1] = np.maximum(lo[:-1], lo[1:])
        hi_t = hi.copy()
        hi_t[1:] = np.minimum(hi[1:], hi[:-1])
        lo_t = np.minimum(lo_t, s_prof)
        hi_t = np.maximum(hi_t, s_prof)
        return lo_t, hi_t
