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
    predict_poses,
)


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
        closer than `clearance + min(k_sigma sigma(t), inflation_max)`, closer
        than `clearance`, and overlapping, to the predicted footprint, at
        `times` [s] from now
        (default the N+1 knots). Only the cells from the one holding s_min
        [m] on are evaluated (the others are left free): a robot at s_min
        never goes back."""
        p = self.params
        times = self.tau if times is None else np.asarray(times, float)
        n_s = len(self.s_grid)
        i_lo = min(max(int(s_min / self._ds), 0), n_s - 2)
        robot = self.robot_grid
        if i_lo:
            robot = robot.take(np.arange(i_lo, n_s))
        soft, hard, contact = [], [], []
        for polygon, est, cov in zip(self.obstacles, estimates, covariances):
            if est is None:
                soft.append(np.zeros((len(times), n_s), dtype=bool))
                hard.append(soft[-1])
                contact.append(soft[-1])
                continue
            poses, sigma = predict_poses(est, cov, times)
            inflation = np.minimum(p.k_sigma * sigma, p.inflation_max)
            posed = pose_footprints(polygon, poses[:, 0], poses[:, 1], poses[:, 2])
            c, h, s = occupancy_levels_from_posed(
                robot, posed, self.clearance, self.clearance + inflation, core=0.0
            )
            if i_lo:
                pad = np.zeros((len(times), i_lo), bool)
                c, h, s = (np.concatenate([pad, x], axis=1) for x in (c, h, s))
            contact.append(c)
            hard.append(h)
            soft.append(s)
        return soft, hard, contact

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

    def decisions(self, occupancies, s_prof) -> np.ndarray:
        """Per obstacle PASS / YIELD / NONE for a profile at the knots."""
        out = np.zeros(len(occupancies), dtype=int)
        s = self.s_grid
        for j, occ in enumerate(occupancies):
            rows = np.flatnonzero(occ.any(axis=1))
            if len(rows) == 0:
                continue
            front = behind = 0
            for k in rows:
                cells = s[occ[k]]
                if cells.max() <= s_prof[k]:
                    front += 1
                elif cells.min() >= s_prof[k]:
                    behind += 1
            out[j] = PASS if front > behind else YIELD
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
