"""Generalized-force limits on the planner's (s, v) grid (`ForceLimits`): the
actuator range -U2 <= u <= U1 or that range clipped by friction, bounding the
DP's accelerations and the QP's force rows (package docstring, steps 3-4).

Units: m, s, N.
"""

from __future__ import annotations

import numpy as np

from pfs_drake.model.path import Path
from pfs_drake.model.robot import Robot


class ForceLimits:
    """Generalized-force limits [u_lo(s, v), u_hi(s, v)] [N] on an (s, v) grid.

    `actuator`: the paper's -U2 <= u <= U1 everywhere. `friction`: the same
    intersected with the range friction cones and wheel actuators deliver at
    each grid state (`pfs_drake.model.contact.FrictionLimits`, two SOCPs per
    state, computed once here); NaN where no wheel forces hold the path at
    that speed. Bilinear interpolation in between.
    """

    def __init__(self, s_grid, v_grid, lo, hi):
        self.s_grid = np.asarray(s_grid, float)
        self.v_grid = np.asarray(v_grid, float)
        self.lo = np.asarray(lo, float)
        self.hi = np.asarray(hi, float)
        self._ds = self.s_grid[1] - self.s_grid[0]
        self._dv = self.v_grid[1] - self.v_grid[0]

    @staticmethod
    def actuator(robot: Robot, s_grid, v_grid) -> ForceLimits:
        """The constant actuator range [-U2, U1]."""
        shape = (len(s_grid), len(v_grid))
        return ForceLimits(
            s_grid, v_grid, np.full(shape, -robot.U2), np.full(shape, robot.U1)
        )

    @staticmethod
    def friction(path: Path, robot: Robot, s_grid, v_grid) -> ForceLimits:
        """Actuator range clipped by what friction allows at each grid state."""
        from pfs_drake.offline.friction_band import friction_force_limits

        limits = friction_force_limits(path, robot)
        lo = np.full((len(s_grid), len(v_grid)), np.nan)
        hi = np.full_like(lo, np.nan)
        for i, s in enumerate(s_grid):
            for m, v in enumerate(v_grid):
                f_lo, f_hi = limits(float(s), float(v))
                if np.isnan(f_lo):
                    break  # faster speeds cannot be held either
                lo[i, m], hi[i, m] = f_lo, f_hi
        return ForceLimits(s_grid, v_grid, lo, hi)

    def at_array(self, s, v) -> tuple[np.ndarray, np.ndarray]:
        """`at` for arrays of states."""
        fi = np.clip(np.asarray(s, float) / self._ds, 0.0, len(self.s_grid) - 1.000001)
        fj = np.clip(np.asarray(v, float) / self._dv, 0.0, len(self.v_grid) - 1.000001)
        i, j = fi.astype(int), fj.astype(int)
        ws, wv = fi - i, fj - j
        out = []
        for table in (self.lo, self.hi):
            out.append(
                (1 - ws) * ((1 - wv) * table[i, j] + wv * table[i, j + 1])
                + ws * ((1 - wv) * table[i + 1, j] + wv * table[i + 1, j + 1])
            )
        return out[0], out[1]

    def at(self, s: float, v: float) -> tuple[float, float]:
        """(u_lo, u_hi) [N] at (s, v), bilinear; NaN beyond the friction limit."""
        fi = min(max(s / self._ds, 0.0), len(self.s_grid) - 1.000001)
        fj = min(max(v / self._dv, 0.0), len(self.v_grid) - 1.000001)
        i, j = int(fi), int(fj)
        ws, wv = fi - i, fj - j
        out = []
        for table in (self.lo, self.hi):
            out.append(
                (1 - ws) * ((1 - wv) * table[i, j] + wv * table[i, j + 1])
                + ws * ((1 - wv) * table[i + 1, j] + wv * table[i + 1, j + 1])
            )
        return out[0], out[1]
