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
from pfs_drake.prediction.narrow_phase import (
    classification_margin,
    classify_blocks,
    gather,
    inner_radius,
    levels_by_bounds,
    vertex_angle_factor,
)
from pfs_drake.prediction.occupancy import (
    STACKED_MODELS,
    occupancy_levels_from_posed,
    pose_footprints_stack,
    predict_poses_stack,
)

# Cells per block of the broad phase's robot discs: a 16-cell block of the
# case study's grid spans ~0.2 m of path, so its disc is barely larger than
# the footprint's own.
_BLOCK = 16
# Cells per sub-block of the narrow phase's second level (divides _BLOCK).
_SUB_BLOCK = 4
# Slack [m] on the broad phase's bound for the rounding of the distances
# (~1e-15 m on metre-sized scenes; far below any clearance).
_BROAD_MARGIN = 1e-9


def _row_extents(occ: np.ndarray):
    """`_StOccupancy.row_extents` of one array (no memo)."""
    rows = np.flatnonzero(occ.any(axis=1))
    if len(rows) == 0:  # most obstacles of a large scene: culled
        return rows, rows, rows
    sub = occ[rows]
    first = sub.argmax(axis=1)
    last = occ.shape[1] - 1 - sub[:, ::-1].argmax(axis=1)
    return rows, first, last


def _block_cells(rows, starts, i_lo: int, n_s: int, width: int = _BLOCK):
    """(row, cell) indices of the cells of the blocks of `width` cells
    starting at cells `starts` at rows `rows` (pairs), those from cell i_lo
    on."""
    s_idx = (np.asarray(starts)[:, None] + np.arange(width)).ravel()
    t_idx = np.repeat(rows, width)
    valid = (s_idx >= i_lo) & (s_idx < n_s)
    return t_idx[valid], s_idx[valid]


def keep_penalty(extents, decisions, w: float, n_t: int, n_s: int) -> np.ndarray:
    """`StPlanner._keep_penalty`'s (n_t, n_s) table from the obstacles'
    `row_extents` and their decisions (PASS / YIELD): w [1/s] for every
    obstacle whose other side a cell is on (passed: the cells below its
    first occupied one at a knot; yielded: above its last), added obstacle
    by obstacle. A cell's sum depends only on how many obstacles add w to
    it (the others add 0.0, which changes no sum), so the table is the
    sequential sums 0, w, w + w, ... indexed by that count (integer
    difference arrays, cumulated along s): the same floats as adding one
    masked table per obstacle, without (knots x cells) work per obstacle."""
    count = np.zeros((n_t, n_s + 1), dtype=np.int64)
    for (rows, first, last), dec in zip(extents, decisions):
        if len(rows) == 0:
            continue
        if dec == PASS:  # cells 0 .. first - 1
            np.add.at(count, (rows, 0), 1)
            np.add.at(count, (rows, first), -1)
        else:  # cells last + 1 .. n_s - 1
            np.add.at(count, (rows, last + 1), 1)
            np.add.at(count, (rows, n_s), -1)
    count = np.cumsum(count[:, :n_s], axis=1)
    sums = np.zeros(len(decisions) + 1)
    for n in range(1, len(sums)):
        sums[n] = sums[n - 1] + w
    return sums[count]


class _StOccupancy:
    """The occupancy methods of `StPlanner` (see the module docstring)."""

    # ------------------------------------------------------------ occupancy
    def occupancy(self, estimates, covariances) -> list:
        """Per obstacle (N+1, n_s) occupancy from the estimates (None for an
        unknown obstacle: no cells), inflation included."""
        return self.occupancy_levels(estimates, covariances)[0]

    def occupancy_levels(
        self,
        estimates,
        covariances,
        times=None,
        s_min: float = 0.0,
        inflation_scale: float = 1.0,
    ) -> tuple[list, list, list]:
        """Per obstacle the (n_t, n_s) occupancies (inflated, hard, contact):
        closer than `clearance + inflation(t)` (`OccupancyPredictor`: by
        default min(k_sigma sigma(t), inflation_max)), closer
        than `clearance`, and overlapping, to the predicted footprint, at
        `times` [s] from now
        (default the N+1 knots). Only the cells from the one holding s_min
        [m] on are evaluated (the others are left free): a robot at s_min
        never goes back. inflation_scale [-] multiplies the inflation.

        One pass for all obstacles: the prediction (`_predict_all`), the
        broad phase (`_block_gaps`) and, per vertex count, the narrow phase
        of every candidate cell of every kept obstacle on the stacked
        footprints (`narrow_phase`: "bounds", the default, classifies the
        cells from bounds on their distance and evaluates only those near a
        level's boundary, `levels_by_bounds`; "cells" evaluates every
        candidate cell, `occupancy_levels_from_posed`: the same masks,
        tested; the
        per-obstacle loop both replace is tests/test_broad_phase.py's
        oracle). The masks of an obstacle are views of one (n_obstacles,
        n_t, n_s) array per level; a culled or unknown obstacle's are all
        False."""
        soft, hard, contact, _ = self.occupancy_graded(
            estimates, covariances, times, s_min, (inflation_scale,)
        )
        return soft, hard, contact

    def occupancy_graded(
        self, estimates, covariances, times, s_min: float, scales, unions=False
    ) -> tuple[list, list, list, list]:
        """`occupancy_levels` with the inflation times scales[0] (soft, hard,
        contact) and, per further scale c of `scales` (each <= scales[0]),
        the soft occupancy with the inflation times c, from the same pass:
        the masks of `occupancy_levels(..., inflation_scale=c)[0]` (a cell's
        plain distance with the larger outer threshold is the one with the
        smaller wherever its separating-axis gap is below the smaller,
        `narrow_phase.levels_by_bounds`). Returns (soft, hard, contact,
        [soft of each further scale]).

        unions: the levels wanted only as their union over the obstacles
        (names among "contact", "hard", "soft" and "further_i" for the
        further scale i; True: every level): one (n_t, n_s) array in
        place of the level's list, the same booleans as the union of the
        list, with no cell evaluated for an obstacle at a level where
        another obstacle's decision already put it in the union
        (`levels_by_bounds`' `known`; the look-ahead's levels and the
        replan's hard and contact levels are used only as unions)."""
        times = self.tau if times is None else np.asarray(times, float)
        scales = [float(c) for c in scales]
        if any(not (c <= scales[0]) for c in scales[1:]):
            raise ValueError(f"scales must not exceed the first one, got {scales}")
        # contact, hard, soft, soft of the further scales
        names = [
            "contact",
            "hard",
            "soft",
            *(f"further_{i}" for i in range(len(scales) - 1)),
        ]
        wanted = set(names) if unions is True else set(unions or ())
        unknown = wanted - set(names)
        if unknown:
            raise ValueError(f"unions: unknown levels {sorted(unknown)}, of {names}")
        n_s, n_t = len(self.s_grid), len(times)
        i_lo = min(max(int(s_min / self._ds), 0), n_s - 2)
        predicted = self._predict_all(estimates, covariances, times)
        inflations = [
            [None if p is None else c * p[1] for p in predicted] for c in scales
        ]
        if scales[0] != 1.0:
            predicted = [
                None if p is None else (p[0], i)
                for p, i in zip(predicted, inflations[0])
            ]
        gaps = self._block_gaps(predicted, i_lo)
        near = [j for j, gap in enumerate(gaps) if gap is not None]
        groups: dict[int, list] = {}
        for j in near:
            groups.setdefault(len(self.obstacles[j].vertices), []).append(j)
        known = [
            np.zeros((n_t, n_s), dtype=bool) if n in wanted else None for n in names
        ]
        per_row = [i for i, n in enumerate(names) if n not in wanted]
        levels = np.zeros((len(per_row), len(self.obstacles), n_t, n_s), dtype=bool)
        # With one obstacle there is nothing to skip: the unions from its masks.
        skip = known if len(near) > 1 else None
        for group in groups.values():
            masks = self._narrow(group, predicted, inflations, gaps, i_lo, skip)
            for union, mask in zip(known, masks):
                if union is not None:
                    union |= mask.reshape(len(group), n_t, n_s).any(axis=0)
            for row, level in enumerate(per_row):
                levels[row, group] = masks[level].reshape(len(group), n_t, n_s)
        lists = [list(level) for level in levels]
        out = [
            known[i] if known[i] is not None else lists.pop(0)
            for i in range(len(names))
        ]
        if self._extents is not None:
            # Within a replan (`row_extents`' memo): the culled and unknown
            # obstacles' masks are all False, their extents known empty.
            none = np.flatnonzero(np.zeros(0, dtype=bool))
            for masks in out:
                if isinstance(masks, np.ndarray):
                    continue
                for j, gap in enumerate(gaps):
                    if gap is None:
                        self._extents[id(masks[j])] = (masks[j], (none, none, none))
        contact, hard, soft, *further = out
        return soft, hard, contact, further

    # The narrow phase of `occupancy_levels`: "bounds" or "cells" (the plain
    # per-cell computation; the same masks, kept as the tests' oracle).
    narrow_phase = "bounds"

    def _narrow(self, group, predicted, inflations, gaps, i_lo: int, known=None):
        """The masks (contact, hard, soft, soft of each further scale), each
        (k n_t, n_s), of the k obstacles `group` (equal vertex counts).
        known: None, or per level the (n_t, n_s) union over the obstacles
        known so far (`levels_by_bounds`' `known`: updated in place; the
        masks' union with it is then the level's union)."""
        if self.narrow_phase not in ("bounds", "cells"):
            raise ValueError(
                f"narrow_phase must be 'bounds' or 'cells', got {self.narrow_phase!r}"
            )
        n_s = len(self.s_grid)
        poses = np.stack([predicted[j][0] for j in group])  # (k, n_t, 3)
        outers = [
            (self.clearance + np.stack([inf[j] for j in group])).ravel()
            for inf in inflations
        ]
        posed = pose_footprints_stack(
            [self.obstacles[j] for j in group],
            poses[:, :, 0],
            poses[:, :, 1],
            poses[:, :, 2],
        )
        block_gaps = np.stack([gaps[j] for j in group])
        k, n_t, _ = block_gaps.shape
        r, t_b, b = np.nonzero(~(block_gaps >= outers[0].reshape(k, n_t)[:, :, None]))
        rows = r * n_t + t_b
        first, _, radii = self._robot_blocks()
        kept = first + _BLOCK > i_lo
        starts = first[kept][b]
        if self.narrow_phase == "cells":
            t_idx, s_idx = _block_cells(rows, starts, i_lo, n_s)
            c, h, s = occupancy_levels_from_posed(
                self.robot_grid,
                posed,
                self.clearance,
                outers[0],
                core=0.0,
                cells=(t_idx, s_idx),
            )
            further = [
                occupancy_levels_from_posed(
                    self.robot_grid, posed, self.clearance, o, cells=(t_idx, s_idx)
                )[1]
                for o in outers[1:]
            ]
            return [c, h, s, *further]
        thresholds = [0.0, self.clearance, *outers]
        gates = [outers[0], outers[0], *outers]
        rho_robot, rho, kappa = self._narrow_constants()
        kappa = min(kappa[j] for j in group)
        # Blocks first: every cell centre of a block lies within its disc's
        # radius less the footprint's of the disc's centre, so the block's
        # centre distance (its gap plus the radii, `_block_gaps`) plus that
        # spread, minus the inner radii, bounds each cell's distance above.
        gap = block_gaps[r, t_b, b]
        group_rho = rho[group][r]
        upper = np.where(
            np.isfinite(gap),
            gap
            + (2.0 * radii[kept][b] - self.robot_grid.radius)
            + self._obstacle_radii[group][r]
            + _BROAD_MARGIN
            - (rho_robot + group_rho),
            np.inf,
        )
        inside, decided = classify_blocks(
            upper,
            gap,
            gather(thresholds, rows),
            gather(gates, rows),
            classification_margin(self.robot_grid, posed, kappa),
        )
        # Then the undecided blocks' sub-blocks (`_sub_blocks`), the same way.
        rho_rows = np.repeat(rho[group], n_t)
        und = ~decided
        sb_rows, sb_starts, inside_sb, decided_sb = self._classify_sub_blocks(
            rows[und],
            starts[und],
            posed,
            rho_robot,
            rho_rows,
            thresholds,
            gates,
            classification_margin(self.robot_grid, posed, kappa),
            i_lo,
        )
        t_idx, s_idx = _block_cells(
            sb_rows[~decided_sb], sb_starts[~decided_sb], i_lo, n_s, _SUB_BLOCK
        )
        n_levels = len(thresholds)
        known = [None] * n_levels if known is None else known
        fills = []
        for union, full, part in zip(known, inside, inside_sb):
            whole = full & decided
            some = part & decided_sb
            cells = [
                _block_cells(r_in, c_in, i_lo, n_s, width)
                for r_in, c_in, width in (
                    (rows[whole], starts[whole], _BLOCK),
                    (sb_rows[some], sb_starts[some], _SUB_BLOCK),
                )
                if len(r_in)
            ]
            if union is not None:
                # A union's whole blocks and sub-blocks first, so that the
                # per-cell pass skips the cells they put in it.
                for t_in, s_in in cells:
                    union[t_in % n_t, s_in] = True
                cells = []
            fills.append(cells)
        masks = levels_by_bounds(
            self.robot_grid,
            posed,
            (t_idx, s_idx),
            thresholds,
            gates,
            outers[0],
            rho_robot,
            rho_rows,
            kappa,
            known,
        )
        for mask, cells in zip(masks, fills):
            for t_in, s_in in cells:
                mask[t_in, s_in] = True
        return masks

    def _sub_blocks(self):
        """The robot's grid by `_SUB_BLOCK` cells: (first cell (n_sb,),
        centres (n_sb, 2) [m] of the cells' centres' bounding box, spreads
        (n_sb,) [m]: the largest distance of a cell centre from it)."""
        if self._sub is None:
            c = self.robot_grid.centres
            first = np.arange(0, len(c), _SUB_BLOCK)
            lo = np.minimum.reduceat(c, first, axis=0)
            hi = np.maximum.reduceat(c, first, axis=0)
            centres = 0.5 * (lo + hi)
            owner = np.repeat(np.arange(len(first)), np.diff([*first, len(c)]))
            dist = np.sqrt(((c - centres[owner]) ** 2).sum(axis=1))
            self._sub = (first, centres, np.maximum.reduceat(dist, first))
        return self._sub

    def _classify_sub_blocks(
        self, rows, starts, posed, rho_robot, rho_rows, thresholds, gates, margin, i_lo
    ):
        """`classify_blocks` of the sub-blocks of the blocks starting at
        cells `starts` at rows `rows` (those with cells from i_lo on): the
        bounds of the blocks' (centre distance -/+ the sub-block's spread,
        less the enclosing or inner radii; a non-finite distance decides
        nothing). Returns (rows, first cells, per level inside, decided) of
        the sub-blocks."""
        first, centres, spread = self._sub_blocks()
        per = _BLOCK // _SUB_BLOCK
        sb = ((starts // _SUB_BLOCK)[:, None] + np.arange(per)).ravel()
        sb_rows = np.repeat(rows, per)
        valid = (sb < len(first)) & ((sb + 1) * _SUB_BLOCK > i_lo)
        sb, sb_rows = sb[valid], sb_rows[valid]
        oc = posed.centres
        dx = oc[:, 0].take(sb_rows) - centres[sb, 0]
        dy = oc[:, 1].take(sb_rows) - centres[sb, 1]
        centre = np.sqrt(dx * dx + dy * dy)
        finite = np.isfinite(centre)
        r_o = np.asarray(posed.radius, dtype=float)
        r_o = r_o if r_o.ndim == 0 else r_o.take(sb_rows)
        with np.errstate(invalid="ignore"):
            lower = centre - spread[sb] - (self.robot_grid.radius + r_o)
            upper = centre + spread[sb] - (rho_robot + rho_rows.take(sb_rows))
        inside, decided = classify_blocks(
            np.where(finite, upper + _BROAD_MARGIN, np.inf),
            np.where(finite, lower - _BROAD_MARGIN, -np.inf),
            gather(thresholds, sb_rows),
            gather(gates, sb_rows),
            margin,
        )
        return sb_rows, first[sb], inside, decided

    def _narrow_constants(self):
        """The narrow phase's constants of the footprints (computed once):
        the robot's `inner_radius` [m], the obstacles' (n_obstacles,) [m],
        and per obstacle the least `vertex_angle_factor` of its footprint
        and the robot's."""
        if self._narrow_consts is None:
            rho_robot = inner_radius(self.robot.footprint_polygon)
            rho = np.array([inner_radius(p) for p in self.obstacles])
            angle = vertex_angle_factor(self.robot.footprint_polygon.vertices)
            kappa = [
                min(angle, vertex_angle_factor(p.vertices)) for p in self.obstacles
            ]
            self._narrow_consts = (rho_robot, rho, kappa)
        return self._narrow_consts

    def _predict_all(self, estimates, covariances, times) -> list:
        """Per obstacle `OccupancyPredictor.predict` (poses, inflation) at
        `times`, or None for an unknown obstacle. The inflated set of a
        model without a turn (`STACKED_MODELS`: the default constant
        velocity among them) in one call for all obstacles
        (`predict_poses_stack` and `inflated_radius`, the same values); the
        other sets per obstacle."""
        pred = self.prediction
        known = [j for j, est in enumerate(estimates) if est is not None]
        out = [None] * len(estimates)
        if pred.mode != "inflated" or pred.model not in STACKED_MODELS:
            for j in known:
                out[j] = pred.predict(estimates[j], covariances[j], times, row=j)
            return out
        if not known:
            return out
        known_covariances = [covariances[j] for j in known]
        poses, sigma = predict_poses_stack(
            [estimates[j] for j in known], known_covariances, times, pred.model
        )
        inflation = pred.inflated_radius(
            sigma, times, known_covariances, [estimates[j] for j in known], rows=known
        )
        for row, j in enumerate(known):
            out[j] = (poses[row], inflation[row])
        return out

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
        obstacle's threshold at its knot (clearance + its inflation then;
        an unknown obstacle too): by the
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
        poses = np.stack([predicted[j][0] for j in known])  # (k, n_t, 3)
        x, y = poses[:, :, 0], poses[:, :, 1]
        dx = x[:, :, None] - centres[None, None, :, 0]
        dy = y[:, :, None] - centres[None, None, :, 1]
        radius = self._obstacle_radii[known][:, None, None]
        gap = np.sqrt(dx * dx + dy * dy) - radii - radius - _BROAD_MARGIN
        # Each obstacle against its own threshold per knot (clearance + its
        # inflation then): one young track's metres-wide covering set
        # (`velocity_cover`) no longer keeps every other obstacle in.
        inflation = [predicted[j][1] for j in known]
        n_t = x.shape[1]
        if not all(np.shape(i) == (n_t,) for i in inflation):
            inflation = [np.broadcast_to(i, (n_t,)) for i in inflation]
        limit = self.clearance + np.stack(inflation)[:, :, None]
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

    def _candidate_cells_stack(self, gaps, outer, i_lo: int, n_s: int):
        """`_candidate_cells` of k obstacles at once: gaps (k, n_t, n_b),
        outer (k, n_t) [m]; (t, s) indices with t = r n_t + knot for
        obstacle r of the stack and s the grid's cell (absolute)."""
        first = self._robot_blocks()[0]
        first = first[first + _BLOCK > i_lo]
        k, n_t, _ = gaps.shape
        r, t_b, b = np.nonzero(~(gaps >= np.asarray(outer, float)[:, :, None]))
        return _block_cells(r * n_t + t_b, first[b], i_lo, n_s)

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

    def row_extents(self, occ: np.ndarray):
        """(rows, first, last): the knots k with an occupied cell and, per
        such knot, the indices of its first and last occupied cells (the
        grid's s increases, so s[first], s[last] are the occupied cells'
        min and max). Within a replan (`StPlanner.plan` sets `_extents` to
        a dict, its end back to None) an array's extents are computed once:
        a replan asks for the same occupancies' several times (decisions of
        the nominal, of a kept plan, of the DP's and the final profile;
        the penalties), and its arrays are not changed while it runs."""
        memo = self._extents
        if memo is None:
            return _row_extents(occ)
        hit = memo.get(id(occ))
        # The memo holds the array: its id is not reused while it is there.
        if hit is None or hit[0] is not occ:
            hit = memo[id(occ)] = (occ, _row_extents(occ))
        return hit[1]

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
