"""The DP's backward recursion in plain Python loops, state by state and
action by action: the unvectorised baseline of analysis/bench_st_planner.py,
tested equal to `StPlanner.dp_backward` (tests/test_st_planner.py).

Units: m, s.
"""

from __future__ import annotations

import math

import numpy as np

from pfs_drake.control.st_planner.dp import _cell_cost


class _DpLoops:
    """`dp_backward_loops`, a mixin of `StPlanner` (reads the tables of
    `_DynamicProgram._build_dp`)."""

    def dp_backward_loops(
        self, occupied: np.ndarray, s_ref_layers: np.ndarray, s_min: float = 0.0
    ) -> list:
        """The same recursion as `dp_backward` (without its penalty),
        state by state and action by action in plain Python (the benchmark's
        unvectorised baseline)."""
        p = self.params
        i_lo = min(max(int(s_min / self._ds), 0), len(self.s_grid) - 2)
        q_lo = i_lo * len(self.v_grid)
        sub, K = p.dp_substeps, self.N // p.dp_substeps
        i_of = self._i_of.tolist()
        S = self._S.tolist()
        P = self._P.tocsr()
        indptr, indices, data = P.indptr.tolist(), P.indices.tolist(), P.data.tolist()
        C = self._C.tolist()
        stage = self._stage_time.tolist()
        dev = self.dp_dt * p.w_nominal
        n_a = self._n_a
        V = self._terminal.tolist()
        W_layers = [None] * K
        cost = _cell_cost(occupied)
        for k in range(K - 1, -1, -1):
            f = k * sub
            block_end = cost[f : f + sub + 1].max(axis=0).tolist()
            block_stay = cost[f + 1 : f + sub + 1].max(axis=0).tolist()
            W = [math.inf] * q_lo + [
                V[q] + block_end[i_of[q]] for q in range(q_lo, len(V))
            ]
            W_layers[k] = np.array(W)
            V_new = [0.0] * len(V)
            for q in range(q_lo, len(V)):
                best = math.inf
                for j in range(n_a):
                    r = j * len(V) + q
                    val = C[q][j]
                    for z in range(indptr[r], indptr[r + 1]):
                        val += data[z] * W[indices[z]]
                    if val < best:
                        best = val
                V_new[q] = (
                    best
                    + stage[q]
                    + dev * abs(S[q] - s_ref_layers[k])
                    + block_stay[i_of[q]]
                )
            V = V_new
        return W_layers
