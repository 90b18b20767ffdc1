"""The decision by dynamic programming over (t_k, s, v) (package docstring,
step 3): the grid's transitions and their sparse interpolation matrix, the
look-ahead's escape check, the vectorised backward recursion, the scalar
forward pass from the exact state, and the braking profile.

`_DynamicProgram` is a mixin of `StPlanner`: its methods read the grids and
parameters `StPlanner.__init__` sets (s_grid, v_grid, M, a_coef, gz,
v_max_grid, limits, optimal, params, N, tau) and `_build_dp` adds the DP's
own tables.

Units: m, s, kg, N.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse

try:  # the kernel behind `csr_matrix @ vector` (private: a fallback below)
    from scipy.sparse._sparsetools import csr_matvec as _csr_matvec
except ImportError:  # pragma: no cover - another scipy layout
    _csr_matvec = None

from pfs_drake.control.st_planner.params import _BLOCKED, _LOOKAHEAD, _SOFT
from pfs_drake.control.st_planner.profile import _step

# Grid cells per block of the backward recursion's rows (`_blocked_rows`):
# the states it computes at a layer are rounded out to whole blocks.
_DP_BLOCK = 4
# Rows below which the recursion does not slice the rows of the states out of
# reach off. 0: always sliced (a slice of the row pointers costs nothing since
# the product runs on them directly, `_row_products`; it cost about what
# ~20,000 rows of the product do while each slice built a matrix).
_DP_SLICE_ROWS = 0


def _row_products(indptr, indices, data, n_cols: int, x) -> np.ndarray:
    """A @ x for the rows of a CSR matrix whose row pointers are `indptr`
    (a contiguous slice of the matrix's own, not rebased: the pointers
    index the whole `indices` and `data`) and n_cols columns: scipy's own
    kernel for `csr_matrix @ x` (zeros, then each row's entries summed in
    their stored order), without building the matrix, whose checks cost
    more than the product on the DP's short slices (measured: ~40 % of the
    product's time), and without copying or rebasing any array."""
    out = np.zeros(len(indptr) - 1)
    if _csr_matvec is None:
        z0, z1 = int(indptr[0]), int(indptr[-1])
        matrix = scipy.sparse.csr_matrix(
            (data[z0:z1], indices[z0:z1], indptr - z0), shape=(len(out), n_cols)
        )
        return matrix @ x
    _csr_matvec(len(out), n_cols, indptr, indices, data, x, out)
    return out


def _cell_cost(occupied) -> np.ndarray:
    """Cost [s-equivalent] of a transition touching each cell: a bool
    occupancy costs _BLOCKED where occupied; a float array is taken as is."""
    occupied = np.asarray(occupied)
    if occupied.dtype == bool:
        return _BLOCKED * occupied
    return occupied.astype(float, copy=False)


def _step_scalar(s: float, v: float, a: float, dt: float, s_f: float):
    """`profile._step` on Python floats: the same operations (a stop
    within the step when v + a dt < 0; np.minimum / np.maximum as min /
    max with the array first, which keep a NaN there too)."""
    v1 = v + a * dt
    if v1 < 0.0:
        s1 = s + v * v / (-2.0 * a)
    else:
        s1 = s + 0.5 * (v + v1) * dt
    return float(min(s1, s_f)), float(max(v1, 0.0))


def _or_rows(table: np.ndarray) -> np.ndarray:
    """The bitwise OR of each row of a C-contiguous (n, m) uint8 array, as
    (n,) uint8: by 8-byte words when m is a multiple of 8 (the OR of the
    words' bytes is the OR of the row's bytes; ~5x faster than the reduce
    over 40 bytes), else by `np.bitwise_or.reduce`."""
    n, m = table.shape
    if m % 8 or m == 0:
        return np.bitwise_or.reduce(table, axis=1)
    words = table.view(np.uint64)
    x = words[:, 0].copy()
    for w in range(1, words.shape[1]):
        x |= words[:, w]
    for shift in (32, 16, 8):
        x |= x >> np.uint64(shift)
    return (x & np.uint64(0xFF)).astype(np.uint8)


class _DynamicProgram:
    """The DP of `StPlanner` (see the module docstring)."""

    # ------------------------------------------------------------------ DP
    def _fractions(self) -> np.ndarray:
        h = self.params.num_accelerations // 2
        return np.concatenate(
            [-np.arange(h, 0, -1) / h, [0.0], np.arange(1, h + 1) / h]
        )

    def _accel_range(self, s_idx_or_s, v, lo, hi, M, a, gz):
        a_lo = (lo - a * v * v - gz) / M
        a_hi = (hi - a * v * v - gz) / M
        return a_lo, a_hi

    def _actions(self, a_lo, a_hi):
        """The tried accelerations (..., n_a): fractions of the braking and
        accelerating limits, with 0 (clipped into [a_lo, a_hi])."""
        f = self._fractions()
        a_lo, a_hi = np.asarray(a_lo)[..., None], np.asarray(a_hi)[..., None]
        acc = np.where(f < 0, -f * a_lo, f * a_hi)
        return np.clip(acc, a_lo, np.maximum(a_lo, a_hi))

    def _band_step(self, s, v, acc, dt):
        """A constant-acceleration step (`_step`) whose end speed is capped
        at v_max(s1): an action that would leave the band is the one that
        rides its edge instead (what the controller's saturation does, and
        the band is controllable: its edge can be followed from below).
        Returns (s1, v1, effective acceleration).

        Why not block such actions: a state one grid cell below the edge
        would then interpolate the blocked value of its neighbour above the
        edge, so the DP kept a cell (dv) away from v_max(s) and crept to the
        goal, where v_max falls to 0 (measured: ~4 s lost on a 7 s
        time-optimal nominal)."""
        s1, v1 = _step(s, v, acc, dt, self.s_f)
        cap = np.interp(s1, self.s_grid, self.v_max_grid)
        over = v1 > cap
        v1c = np.where(over, cap, v1)
        s1c = np.where(over, np.minimum(s + 0.5 * (v + v1c) * dt, self.s_f), s1)
        a_eff = np.where(over, (v1c - v) / dt, acc)
        return s1c, v1c, a_eff

    def _build_dp(self):
        p = self.params
        ns, nv = len(self.s_grid), len(self.v_grid)
        self.dp_dt = p.dp_substeps * p.dt_plan
        dt = self.dp_dt
        S = np.repeat(self.s_grid, nv)
        V = np.tile(self.v_grid, ns)
        i_of = np.repeat(np.arange(ns), nv)
        lo, hi = self.limits.lo.ravel(), self.limits.hi.ravel()
        a_lo, a_hi = self._accel_range(
            None, V, lo, hi, self.M[i_of], self.a_coef[i_of], self.gz[i_of]
        )
        finite = np.isfinite(a_lo) & np.isfinite(a_hi)
        a_lo, a_hi = np.where(finite, a_lo, 0.0), np.where(finite, a_hi, 0.0)
        self._state_a_range = (a_lo, a_hi)
        acc = self._actions(a_lo, a_hi)  # (n_states, n_a)
        n_a = acc.shape[1]
        s1, v1, acc = self._band_step(S[:, None], V[:, None], acc, dt)
        ok = np.broadcast_to(finite[:, None], acc.shape)
        self._C = dt * p.w_acc * acc**2 + _BLOCKED * ~ok
        self._C_T = np.ascontiguousarray(self._C.T)
        fi = s1 / self._ds
        # s1 >= s: the successor's cell is never before the state's (also
        # where s1 / ds rounds below an exact grid value).
        i0 = np.clip(np.floor(fi).astype(int), i_of[:, None], ns - 2)
        ws = np.clip(fi - i0, 0.0, 1.0)
        fj = v1 / p.dv
        m0 = np.clip(np.floor(fj).astype(int), 0, nv - 2)
        wv = np.clip(fj - m0, 0.0, 1.0)
        # Rows action-major (row j * n_states + q): the min over actions is
        # then a reduction over the outer axis of a (n_a, n_states) array
        # (measured 1.5x faster than state-major rows and a min over the
        # inner axis).
        rows = np.arange(n_a)[None, :] * len(S) + np.arange(len(S))[:, None]
        cols = [
            i0 * nv + m0,
            (i0 + 1) * nv + m0,
            i0 * nv + m0 + 1,
            (i0 + 1) * nv + m0 + 1,
        ]
        weights = [(1 - ws) * (1 - wv), ws * (1 - wv), (1 - ws) * wv, ws * wv]
        self._P = scipy.sparse.csr_matrix(
            (
                np.concatenate([w.ravel() for w in weights]),
                (np.tile(rows.ravel(), 4), np.concatenate([c.ravel() for c in cols])),
            ),
            shape=(len(S) * n_a, len(S)),
        )
        self._n_a = n_a
        self._S, self._V, self._i_of = S, V, i_of
        arrived = i_of == ns - 1
        self._stage_time = dt * p.w_time * ~arrived
        self._stage_time_cell = dt * p.w_time * (np.arange(ns) != ns - 1)
        togo = self.optimal.final_time - self.optimal.t_of_s(self.s_grid)
        self._terminal = p.w_time * togo[i_of]
        self.num_states = len(S)
        self._escapes = self._escape_cells()

    def _escape_cells(self) -> np.ndarray:
        """(3, n_states, n_look) flat indices into an (n_look, n_s + 1)
        look-ahead occupancy of the grid cells of the three escape profiles
        of every DP state (`doomed_states`): full braking, coasting (a = 0)
        and full acceleration (riding the band's edge, as `_band_step`),
        stepped every look-ahead interval with the acceleration limits of
        the grid state nearest to the state reached. Cell i is the lower of
        the two cells bracketing the position (the DP's interpolation cells;
        `doomed_states` marks i when i or i + 1 is occupied); n_s, a free
        column, once the profile has reached the goal."""
        ns, nv = len(self.s_grid), len(self.v_grid)
        a_lo, a_hi = self._state_a_range
        steps = np.diff(np.concatenate([[0.0], _LOOKAHEAD]))
        flat = np.empty((3, self.num_states, len(_LOOKAHEAD)), dtype=np.intp)
        for c, fraction in enumerate((-1.0, 0.0, 1.0)):
            s, v = self._S.copy(), self._V.copy()
            for j, dt in enumerate(steps):
                q = np.clip(np.rint(s / self._ds), 0, ns - 1).astype(int) * nv + (
                    np.clip(np.rint(v / self.params.dv), 0, nv - 1).astype(int)
                )
                acc = np.where(fraction < 0, -fraction * a_lo[q], fraction * a_hi[q])
                s, v, _ = self._band_step(s, v, acc, dt)
                i0 = np.clip(np.floor(s / self._ds).astype(int), 0, ns - 2)
                flat[c, :, j] = j * (ns + 1) + np.where(s >= self.s_f - 1e-9, ns, i0)
        return flat

    def doomed_states(
        self,
        later_occ: np.ndarray,
        q_lo: int = 0,
        q_hi: int | None = None,
        among: np.ndarray | None = None,
    ) -> np.ndarray:
        """(q_hi - q_lo,) bool: the DP states q_lo..q_hi - 1 (q_hi None: to
        the last) from which none
        of the three escape profiles (`_escape_cells`) keeps out of
        `later_occ` ((n_look, n_s) bool, the occupancy at the look-ahead
        times after the horizon) until the look-ahead's end.

        The horizon's terminal cost: a state at the horizon's end that will
        be run into after it, whatever it does (a head-on obstacle sweeping
        the path down to below it, or one crossing where it must stop), is
        not a place to end the horizon in. Speed alone does not tell (the
        earlier rule penalised only slow states): a robot still moving into
        a head-on obstacle's future sweep is as lost as one waiting in it.

        among: optional (q_hi - q_lo,) bool, the only states that may be
        doomed (the others are returned False unevaluated): those doomed in
        an occupancy containing this one (a state doomed here is doomed
        there: every escape that hits here hits there)."""
        n_look, ns = later_occ.shape
        escapes = self._escapes[:, q_lo:q_hi]  # (3, n, n_look)
        if not later_occ.any():  # an empty level (often the contact one)
            return np.zeros(escapes.shape[1], dtype=bool)
        pad = np.zeros((n_look, ns + 1), dtype=bool)
        # Cell i is touched when the position lies in [s_i, s_{i+1}].
        pad[:, :ns] = later_occ
        pad[:, : ns - 1] |= later_occ[:, 1:]
        flat = pad.ravel()
        # All three escapes hit: each later escape only where the earlier
        # ones all did (the same booleans as hitting every one).
        if among is None:
            doomed = flat.take(escapes[0]).any(axis=1)
        else:
            doomed = np.zeros(escapes.shape[1], dtype=bool)
            rows = np.flatnonzero(among)
            doomed[rows] = flat.take(escapes[0, rows]).any(axis=1)
        for e in range(1, len(escapes)):
            rows = np.flatnonzero(doomed)
            if len(rows) == 0:
                break
            doomed[rows] = flat.take(escapes[e, rows]).any(axis=1)
        return doomed

    def doomed_levels(
        self, later_occs, q_lo: int = 0, q_hi: int | None = None
    ) -> np.ndarray:
        """(q_hi - q_lo, len(later_occs)) bool: column l is
        `doomed_states(later_occs[l], q_lo, q_hi)`, every level from one
        pass: the padded occupancies packed as the bits of one byte table
        (bit l: level l; at most 8 levels per byte, more in further
        passes), each escape's cells gathered once for all levels (a byte
        per cell instead of a bool per level), its bits OR-ed over the
        look-ahead times and AND-ed over the escapes (the same booleans,
        bit by bit); each later escape only where some level's earlier
        ones all hit."""
        escapes = self._escapes[:, q_lo:q_hi]  # (3, n, n_look): contiguous
        out = np.zeros((escapes.shape[1], len(later_occs)), dtype=bool)
        for first in range(0, len(later_occs), 8):
            group = later_occs[first : first + 8]
            n_look, ns = group[0].shape
            table = np.zeros((n_look, ns + 1), dtype=np.uint8)
            for bit, occ in enumerate(group):
                # Cell i is touched when the position lies in [s_i, s_{i+1}].
                pad = np.zeros((n_look, ns + 1), dtype=bool)
                pad[:, :ns] = occ
                pad[:, : ns - 1] |= occ[:, 1:]
                table |= pad.view(np.uint8) << np.uint8(bit)
            flat = table.ravel()
            bits = _or_rows(flat.take(escapes[0]))
            for e in range(1, len(escapes)):
                rows = np.flatnonzero(bits)
                if len(rows) == 0:
                    break
                bits[rows] &= _or_rows(flat.take(escapes[e, rows]))
            for bit in range(len(group)):
                out[:, first + bit] = (bits >> np.uint8(bit)) & np.uint8(1)
        return out

    def _terminal_extra(self, levels, i_lo: int, q_lo: int, n_hi: int):
        """The look-ahead's terminal cost [s-equivalent] of the states of
        cells i_lo .. i_lo + n_hi - 1 ((n_hi, n_v), or 0.0 without a level
        occupied from cell i_lo on): per state the largest price of the
        (occupancy, price) `levels` it is doomed in (`doomed_levels`);
        a level with no occupied cell from i_lo on costs nothing."""
        nv = len(self.v_grid)
        active = [(occ, price) for occ, price in levels if np.any(occ[:, i_lo:])]
        if not active:
            return 0.0
        doomed = self.doomed_levels([occ for occ, _ in active], q_lo, q_lo + n_hi * nv)
        extra = 0.0
        for column, (_, price) in enumerate(active):
            extra = np.maximum(extra, price * doomed[:, column].reshape(n_hi, nv))
        return extra

    def _blocked_rows(self):
        """The interpolation matrix with its rows by blocks of `_DP_BLOCK`
        grid cells: block b's rows are action-major within the block (row
        (b n_a + j) S + r: action j of state b S + r, S = _DP_BLOCK n_v; the
        last block padded with empty rows), each row a copy of `_P`'s (the
        same entries in the same order, so the same sums). A range of
        blocks is a contiguous slice of rows whose product reshapes to
        (blocks, n_a, S), reduced over the actions like `_P`'s (n_a, n).
        Also the action costs `_C` in that layout (padding 0) and per cell i
        the last cell any stored entry of a state in cells <= i reaches
        (`_reach_cells`). Built on first use."""
        if getattr(self, "_P_blk", None) is None:
            n, n_a, nv = self.num_states, self._n_a, len(self.v_grid)
            ns = len(self.s_grid)
            S = _DP_BLOCK * nv
            nb = -(-ns // _DP_BLOCK)
            q = np.arange(nb * S)
            # (block, action, state in block) -> `_P`'s row, or the empty
            # row appended after its last (padding states beyond the grid).
            q_of = q.reshape(nb, 1, S)
            j_of = np.arange(n_a).reshape(1, n_a, 1)
            rows = np.where(q_of < n, j_of * n + q_of, n_a * n).ravel()
            ext = scipy.sparse.vstack(
                [self._P, scipy.sparse.csr_matrix((1, n))], format="csr"
            )
            P = ext[rows]
            C = np.zeros((nb * S, n_a))
            C[:n] = self._C
            self._P_blk = (P.data, P.indices, P.indptr, S)
            self._C_blk = np.ascontiguousarray(C.reshape(nb, S, n_a).transpose(0, 2, 1))
            # Last column per state (rows may hold explicit zeros: a zero
            # weight times an unset +inf would be NaN, so they count).
            last = np.full(n, -1)
            np.maximum.at(
                last,
                np.repeat(np.arange(n_a * n) % n, np.diff(self._P.indptr)),
                self._P.indices,
            )
            self._succ_cell = np.maximum.accumulate(
                last.reshape(-1, nv).max(axis=1) // nv
            )
        return self._P_blk, self._succ_cell

    def _reach_cells(self, s_min: float, v0, K: int) -> np.ndarray:
        """(K + 1,) per DP layer k the last grid cell whose states the
        backward recursion must compute so that the forward pass from
        (s_min [m], v0 [m/s]) reads only computed values: the forward pass
        at layer k is at s <= s_min + k dp_dt max(v0, v_top) (its speeds
        after the first step are at most v_max(s) <= v_top), and it
        interpolates the cell after its own (R_k); the states of layer k
        are then computed up to H_k = max(R_k, the cells the states up to
        H_{k-1} step to). v0 None: every cell."""
        ns = len(self.s_grid)
        if v0 is None:
            return np.full(K + 1, ns - 1)
        _, succ = self._blocked_rows()
        v_bound = max(float(v0), self.v_top) * (1.0 + 1e-9)
        reach = s_min + np.arange(K + 1) * self.dp_dt * v_bound
        # Two cells beyond the one holding the bound: the interpolation's
        # upper cell and the rounding of s / ds.
        cells = np.minimum(np.floor(reach / self._ds).astype(int) + 2, ns - 1)
        H = cells.copy()
        for k in range(1, K + 1):
            H[k] = max(cells[k], succ[H[k - 1]])
        return H

    def dp_backward(
        self,
        occupied: np.ndarray,
        s_ref_layers: np.ndarray,
        penalty=None,
        s_min: float = 0.0,
        later=None,
        v0=None,
    ) -> list:
        """The backward recursion; returns W_k (cost-to-go at layer k+1 with
        the transition k -> k+1's blocked cells added) for k = 0..K-1.

        Only the states from the grid cell holding s_min [m] on are computed
        (the others are +inf in W_k): the profiles start at s0 >= s_min and
        never go back, and a successor's interpolation cell starts at or
        after its predecessor's, so nothing below that cell is ever read.
        With v0 [m/s] (the forward pass's start speed, from s_min), neither
        are the states beyond the forward pass's reach (`_reach_cells`;
        +inf too): `dp_forward(W, s_min, v0, a0)` then reads the same values
        as with every state computed (each computed state's value is the
        same arithmetic on the same successors' values), a fraction of the
        work on a long path (the horizon's reach grows by ~v_top dp_dt per
        layer).

        occupied: (N+1, n_s) union occupancy (bool: occupied cells cost
        _BLOCKED) or the cost of touching each cell [s-equivalent]
        (`_cell_cost`); s_ref_layers: (K+1,) the reference progress at the
        DP layers [m]; penalty: optional (N+1, n_s) extra cost rate [1/s]
        per knot and cell (`_keep_penalty`); later: optional (n_look, n_s)
        bool, the occupancy at the look-ahead times after the horizon
        (`_LOOKAHEAD`): doomed terminal states (`doomed_states`) cost _SOFT;
        or a list of (occupancy, price [s-equivalent]) pairs, one per
        occupancy level: a state costs the largest price of the levels it
        is doomed in (`lookahead_levels: graded`).
        """
        p = self.params
        sub, K = p.dp_substeps, self.N // p.dp_substeps
        nv, n_a = len(self.v_grid), self._n_a
        i_lo = min(max(int(s_min / self._ds), 0), len(self.s_grid) - 2)
        q_lo = i_lo * nv
        H = np.maximum(self._reach_cells(s_min, v0, K), i_lo)
        cost = _cell_cost(occupied)
        # Blocked cells of every transition at once: (K, sub + 1, n_s) windows
        # of the knots k*sub .. (k+1)*sub. Everything but the transition
        # costs depends on the cell only: per cell, broadcast over the speeds.
        windows = np.lib.stride_tricks.sliding_window_view(
            cost[: K * sub + 1], sub + 1, axis=0
        )[::sub]  # (K, n_s, sub + 1)
        end_cost = windows.max(axis=2)[:, i_lo:, None]  # end cell, any knot
        block_stay = windows[:, :, 1:].max(axis=2)  # start cell at later knots
        s_cells = self.s_grid[i_lo:]
        stage = (
            self._stage_time_cell[i_lo:]
            + self.dp_dt * p.w_nominal * np.abs(s_cells - s_ref_layers[:K, None])
            + block_stay[:, i_lo:]
        )
        if penalty is not None:
            stage += self.dp_dt * penalty[: K * sub : sub][:, i_lo:]
        stage = stage[:, :, None]  # (K, cells, 1)
        (data, indices, indptr, S), _ = self._blocked_rows()
        b_lo = i_lo // _DP_BLOCK
        off = q_lo - b_lo * S  # state q_lo in the blocks' states
        n_hi = H[K] - i_lo + 1
        V = self._terminal[q_lo : q_lo + n_hi * nv].reshape(n_hi, nv)
        levels = [(later, _SOFT)] if isinstance(later, np.ndarray) else later or []
        V = V + self._terminal_extra(levels, i_lo, q_lo, n_hi)
        W_layers = [None] * K
        n_blocks = len(indptr) // (n_a * S)
        r_lo = b_lo * n_a * S
        # The rows of blocks b_lo..b_hi - 1 (every action) are a contiguous
        # slice of the blocked matrix: their product is the CSR kernel on
        # its arrays and a slice of its row pointers (`_row_products`).
        for k in range(K - 1, -1, -1):
            W = np.full(self.num_states, np.inf)
            np.add(
                V, end_cost[k][:n_hi], out=W[q_lo : q_lo + n_hi * nv].reshape(n_hi, nv)
            )
            W_layers[k] = W
            # The blocks holding cells i_lo..H_k; their states outside it
            # read unset (+inf) successors and are never read (all the
            # blocks from b_lo on when fewer than _DP_SLICE_ROWS rows would
            # be left out; the values are the same either way).
            n_hi = H[k] - i_lo + 1
            b_hi = H[k] // _DP_BLOCK + 1
            if (n_blocks - b_hi) * n_a * S < _DP_SLICE_ROWS:
                b_hi = n_blocks
            r_hi = b_hi * n_a * S
            Q = _row_products(
                indptr[r_lo : r_hi + 1], indices, data, self.num_states, W
            ).reshape(b_hi - b_lo, n_a, S)
            Q += self._C_blk[b_lo:b_hi]
            best = Q.min(axis=1).ravel()[off : off + n_hi * nv]
            V = best.reshape(n_hi, nv) + stage[k][:n_hi]
        return W_layers

    def _interp_state(self, W: np.ndarray, s: float, v: float) -> float:
        nv = len(self.v_grid)
        fi = min(max(s / self._ds, 0.0), len(self.s_grid) - 1.000001)
        fj = min(max(v / self.params.dv, 0.0), nv - 1.000001)
        i, j = int(fi), int(fj)
        ws, wv = fi - i, fj - j
        q = i * nv + j
        return float(
            (1 - ws) * ((1 - wv) * W[q] + wv * W[q + 1])
            + ws * ((1 - wv) * W[q + nv] + wv * W[q + nv + 1])
        )

    def _lists(self):
        """Plain-Python copies of the grid data for the scalar forward pass."""
        if not hasattr(self, "_py"):
            self._py = (
                self.M.tolist(),
                self.a_coef.tolist(),
                self.gz.tolist(),
                self.v_max_grid.tolist(),
                self._fractions().tolist(),
            )
        return self._py

    def _uniform(self, values: list, x: float) -> float:
        fi = min(max(x / self._ds, 0.0), len(values) - 1.000001)
        i = int(fi)
        w = fi - i
        return (1.0 - w) * values[i] + w * values[i + 1]

    def _state_accel_range(self, s: float, v: float) -> tuple[float, float]:
        """(a_lo, a_hi) [m/s^2] at the exact state (s [m], v [m/s]): the
        force limits `ForceLimits.at` (bilinear) and the path coefficients
        `_uniform` (linear in s), as Python floats (the same operations in
        the same order as those methods, on the same doubles); beyond the
        friction limit, braking as the actuators allow."""
        tables = self._forward_tables()
        M_l, a_l, gz_l, lo_t, hi_t = (tables[k] for k in (0, 1, 2, 5, 6))
        l_ds, l_dv, l_fi, l_fj = tables[7:]
        fi = min(max(s / l_ds, 0.0), l_fi)
        fj = min(max(v / l_dv, 0.0), l_fj)
        i, j = int(fi), int(fj)
        ws, wv = fi - i, fj - j
        r0, r1 = lo_t[i], lo_t[i + 1]
        lo = (1 - ws) * ((1 - wv) * r0[j] + wv * r0[j + 1]) + ws * (
            (1 - wv) * r1[j] + wv * r1[j + 1]
        )
        r0, r1 = hi_t[i], hi_t[i + 1]
        hi = (1 - ws) * ((1 - wv) * r0[j] + wv * r0[j + 1]) + ws * (
            (1 - wv) * r1[j] + wv * r1[j + 1]
        )
        fu = min(max(s / self._ds, 0.0), len(M_l) - 1.000001)
        iu = int(fu)
        w = fu - iu
        M = (1.0 - w) * M_l[iu] + w * M_l[iu + 1]
        a = (1.0 - w) * a_l[iu] + w * a_l[iu + 1]
        gz = (1.0 - w) * gz_l[iu] + w * gz_l[iu + 1]
        if not (math.isfinite(lo) and math.isfinite(hi)):
            # Beyond the friction limit at this speed: brake as the actuators allow.
            lo, hi = -self.robot.U2, -self.robot.U2
        return (lo - a * v * v - gz) / M, (hi - a * v * v - gz) / M

    def _forward_tables(self):
        """`_lists` and the force limits' tables as nested lists, with the
        force limits' grid steps and clip bounds (`ForceLimits.at`), for
        `_state_accel_range` on Python floats."""
        if getattr(self, "_fwd", None) is None:
            lim = self.limits
            self._fwd = (
                *self._lists(),
                lim.lo.tolist(),
                lim.hi.tolist(),
                lim._ds,
                lim._dv,
                len(lim.s_grid) - 1.000001,
                len(lim.v_grid) - 1.000001,
            )
        return self._fwd

    def dp_forward(self, W_layers, s0: float, v0: float, a0: float):
        """Forward pass from the exact state; returns (s, v, a) at the DP
        layers (a per layer interval) and the cost-to-go [s] of the first
        choice (>= the blocked cost when no profile avoids the occupancy).

        Scalar Python (7 candidates per layer): cheaper than numpy calls on
        such short arrays. `_uniform` and `_interp_state` are inlined, and
        `_state_accel_range` is on Python floats (the same operations in the
        same order on the same doubles as on numpy's scalars, the same IEEE
        arithmetic); tests/test_dp_forward.py compares the pass with the
        one on the numpy-scalar helpers bit for bit."""
        p = self.params
        dt = self.dp_dt
        s_f = self.s_f
        w_acc, w_jerk = dt * p.w_acc, dt * p.w_jerk
        vmax_l, fractions = self._lists()[3:]
        ds, dv = self._ds, self.params.dv
        nv = len(self.v_grid)
        fi_max = len(self.s_grid) - 1.000001
        fj_max = nv - 1.000001
        u_max = len(vmax_l) - 1.000001  # the `_uniform` tables' (n_s each)
        inf = math.inf
        # A robot rolling back by the tracking law's overshoot plans from rest.
        v0 = max(v0, 0.0)
        s_out, v_out, a_out = [s0], [v0], []
        s, v, a_prev = s0, v0, a0
        cost0 = None
        for W in W_layers:
            at = W.item  # a Python float: cheaper arithmetic than numpy's scalars
            a_lo, a_hi = self._state_accel_range(s, v)
            top = max(a_lo, a_hi)
            best, best_step = inf, None
            for f in fractions:
                acc = -f * a_lo if f < 0 else f * a_hi
                acc = min(max(acc, a_lo), top)
                v1 = v + acc * dt
                if v1 < 0.0:
                    # Stops within the layer (acc < 0 here: v >= 0).
                    s1, v1 = s + v * v / (-2.0 * acc), 0.0
                else:
                    s1 = s + 0.5 * (v + v1) * dt
                s1 = min(s1, s_f)
                fu = min(max(s1 / ds, 0.0), u_max)
                iu = int(fu)
                w = fu - iu
                cap = (1.0 - w) * vmax_l[iu] + w * vmax_l[iu + 1]
                if v1 > cap:
                    # Ride the band's edge (`_band_step`).
                    v1 = cap
                    s1 = min(s + 0.5 * (v + v1) * dt, s_f)
                    acc = (v1 - v) / dt
                jerk = (acc - a_prev) / dt
                # _interp_state(W, s1, v1)
                fi = min(max(s1 / ds, 0.0), fi_max)
                fj = min(max(v1 / dv, 0.0), fj_max)
                i, j = int(fi), int(fj)
                ws, wv = fi - i, fj - j
                q = i * nv + j
                value = (1 - ws) * ((1 - wv) * at(q) + wv * at(q + 1)) + ws * (
                    (1 - wv) * at(q + nv) + wv * at(q + nv + 1)
                )
                val = w_acc * acc * acc + w_jerk * jerk * jerk + value
                if val < best:
                    best, best_step = val, (acc, s1, v1)
            if best_step is None:
                # Above the band already: brake hardest.
                acc = a_lo
                s1, v1 = _step(s, v, acc, dt, s_f)
                best, best_step = _BLOCKED, (acc, float(s1), float(v1))
            if cost0 is None:
                cost0 = best
            acc, s, v = best_step
            a_out.append(acc)
            s_out.append(s)
            v_out.append(v)
            a_prev = acc
        return np.array(s_out), np.array(v_out), np.array(a_out), float(cost0)

    def _fine_profile(self, s_l, v_l, a_l):
        """The DP layers' constant-acceleration profile at the dt_plan knots."""
        p = self.params
        sub = p.dp_substeps
        k = np.arange(self.N + 1) // sub
        k = np.minimum(k, len(a_l) - 1)
        h = self.tau - k * self.dp_dt
        a = a_l[k]
        s, v = _step(s_l[k], v_l[k], a, h, self.s_f)
        # Stopped within the interval: acceleration 0 from there on.
        a = np.where((v <= 0.0) & (a < 0.0), 0.0, a)
        s[-1], v[-1] = s_l[-1], v_l[-1]
        return s, v, a

    def brake_profile(self, s0: float, v0: float, n: int | None = None):
        """Maximum braking from (s0, v0) at n + 1 dt_plan knots (default N
        intervals), then rest."""
        dt = self.params.dt_plan
        n = self.N if n is None else int(n)
        s, v = [s0], [v0]
        a = []
        for _ in range(n):
            if v[-1] <= 0:
                # At rest: the rest of the knots repeat it (a = 0).
                rest = n - len(a)
                a.extend([0.0] * rest)
                s.extend([s[-1]] * rest)
                v.extend([v[-1]] * rest)
                break
            a_lo, _ = self._state_accel_range(s[-1], v[-1])
            acc = min(a_lo, 0.0)
            s1, v1 = _step_scalar(s[-1], v[-1], acc, dt, self.s_f)
            a.append(acc)
            s.append(s1)
            v.append(v1)
        a.append(0.0)
        return np.array(s), np.array(v), np.array(a)
