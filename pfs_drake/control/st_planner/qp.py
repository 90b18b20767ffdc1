"""The smoothing QP (`PiecewiseJerkQp`): one MathematicalProgram over a
piecewise-jerk profile, built once, its coefficients updated per replan
(package docstring, step 4).

Units: m, s.
"""

from __future__ import annotations

import numpy as np
from pydrake.solvers import (
    ClarabelSolver,
    MathematicalProgram,
    OsqpSolver,
    SolverOptions,
)

from pfs_drake.control.st_planner.params import _QP_CHECK_TOL, StPlannerParams


class PiecewiseJerkQp:
    """The smoothing QP over N intervals of length dt, built once.

    Variables x = [s_0..s_N, v_0..v_N, a_0..a_N] at the knots; the jerk is
    constant on each interval, so (exactly)

        s_{k+1} = s_k + v_k dt + a_k dt^2 / 3 + a_{k+1} dt^2 / 6
        v_{k+1} = v_k + (a_k + a_{k+1}) dt / 2.

    The corridor lo <= s <= hi and 0 <= v <= v_top are imposed at `sub`
    evaluation points per interval (the knots and, for sub > 1, the points
    h = i dt / sub in between, where s, v and a are linear in x), the
    linearised band v - slope s <= c and force rows lo <= cv v + ca a <= hi
    at the knots; plus |jerk| <= qp_jerk_max and a box on a. Cost: sum over the knots
    w_s (s_k - s_ref_k)^2 + w_v (v_k - v_ref_k)^2 + w_a a_k^2 + w_j ((a_{k+1}
    - a_k) / dt)^2, plus, with `qp_w_a1` > 0, w_a1 |a_k| (an L1 term, through
    slacks z_k >= |a_k|): a small acceleration whose benefit to the quadratic
    terms is below w_a1 is exactly 0, so the profile coasts (holds its
    speed) instead of following the DP profile's small, noisy changes of
    acceleration by both signs (`qp_w_a1`'s comment). Per solve only the
    bounds, the rows' coefficients and the cost's linear term change
    (UpdateCoefficients).
    """

    def __init__(self, N: int, dt: float, params: StPlannerParams, sub: int = 1):
        self.N, self.dt, self.sub = N, dt, int(sub)
        n = N + 1
        self.n = n
        m = N * self.sub + 1  # evaluation points
        self.m = m
        prog = MathematicalProgram()
        x = prog.NewContinuousVariables(3 * n, "x")
        self._x = x
        Aeq = np.zeros((2 * N, 3 * n))
        for k in range(N):
            # s row
            Aeq[2 * k, k + 1] = 1.0
            Aeq[2 * k, k] = -1.0
            Aeq[2 * k, n + k] = -dt
            Aeq[2 * k, 2 * n + k] = -dt * dt / 3.0
            Aeq[2 * k, 2 * n + k + 1] = -dt * dt / 6.0
            # v row
            Aeq[2 * k + 1, n + k + 1] = 1.0
            Aeq[2 * k + 1, n + k] = -1.0
            Aeq[2 * k + 1, 2 * n + k] = -dt / 2.0
            Aeq[2 * k + 1, 2 * n + k + 1] = -dt / 2.0
        prog.AddLinearEqualityConstraint(Aeq, np.zeros(2 * N), x)
        # (s, v, a) at the evaluation points as linear maps of x.
        E = np.zeros((3, m, 3 * n))
        for p in range(m):
            k = min(p // self.sub, N - 1)
            h = (p - k * self.sub) * dt / self.sub
            w1 = h * h / (2 * dt)  # weight of a_{k+1} - a_k in v
            w2 = h**3 / (6 * dt)  # in s
            E[0, p, k] = 1.0
            E[0, p, n + k] = h
            E[0, p, 2 * n + k] = h * h / 2 - w2
            E[0, p, 2 * n + k + 1] = w2
            E[1, p, n + k] = 1.0
            E[1, p, 2 * n + k] = h - w1
            E[1, p, 2 * n + k + 1] = w1
            E[2, p, 2 * n + k] = 1.0 - h / dt
            E[2, p, 2 * n + k + 1] = h / dt
        self.E = E
        self._bounds = prog.AddBoundingBoxConstraint(
            np.full(3 * n, -np.inf), np.full(3 * n, np.inf), x
        )
        # Rows: corridor and speed at the evaluation points (what keeps the
        # profile out of the occupancy), band and force at the knots (both
        # linearised anyway, and the controller saturates; half the rows).
        r = 2 * m + 2 * n
        self._rows = prog.AddLinearConstraint(
            np.zeros((r, 3 * n)), np.full(r, -np.inf), np.full(r, np.inf), x
        )
        D = (np.eye(n, k=1)[:N] - np.eye(n)[:N]) / dt  # jerk of each interval
        # |jerk| <= qp_jerk_max on every interval.
        A_jerk = np.zeros((N, 3 * n))
        A_jerk[:, 2 * n :] = D
        prog.AddLinearConstraint(
            A_jerk, np.full(N, -params.qp_jerk_max), np.full(N, params.qp_jerk_max), x
        )
        H = np.zeros((3 * n, 3 * n))
        H[:n, :n] = 2.0 * params.qp_w_s * np.eye(n)
        H[n : 2 * n, n : 2 * n] = 2.0 * params.qp_w_v * np.eye(n)
        H[2 * n :, 2 * n :] = 2.0 * (
            params.qp_w_a * np.eye(n) + params.qp_w_jerk * D.T @ D
        )
        self._H = H
        self._w = (params.qp_w_s, params.qp_w_v)
        self._cost = prog.AddQuadraticCost(H, np.zeros(3 * n), x, is_convex=True)
        self._z = None
        if params.qp_w_a1 > 0:
            # z_k >= a_k and z_k >= -a_k; at the optimum z_k = |a_k|.
            z = prog.NewContinuousVariables(n, "z")
            self._z = z
            eye = np.eye(n)
            prog.AddLinearConstraint(
                np.block([[eye, -eye], [eye, eye]]),
                np.zeros(2 * n),
                np.full(2 * n, np.inf),
                np.concatenate([z, x[2 * n :]]),
            )
            prog.AddLinearCost(np.full(n, params.qp_w_a1), 0.0, z)
        self.prog = prog
        if params.qp_solver == "osqp":
            self._solver = OsqpSolver()
            self._options = SolverOptions()
            for key, value in (
                ("eps_abs", 1e-6),
                ("eps_rel", 1e-6),
                ("polishing", 1),
                ("max_iter", 20000),
            ):
                self._options.SetOption(OsqpSolver.id(), key, value)
        else:
            self._solver = ClarabelSolver()
            self._options = SolverOptions()

    def solve(
        self,
        s_ref,
        v_ref,
        lo,
        hi,
        v_top: float,
        a_box: tuple[float, float],
        initial: tuple[float, float, float],
        band_rows: tuple[np.ndarray, np.ndarray],
        force_rows: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    ):
        """Solve with the given data; returns (ok, s, v, a, result name) with
        (s, v, a) at the evaluation points.

        s_ref, v_ref: (n,) at the knots; lo, hi and the rows: (m,) at the
        evaluation points (the rows are used at the knots only).
        band_rows = (slope, c): v - slope s <= c.
        force_rows = (cv, ca, lo, hi): lo <= cv v + ca a <= hi. Point 0 of
        the rows is relaxed (the initial state is given).
        """
        n, m = self.n, self.m
        lb = np.concatenate([np.full(2 * n, -np.inf), np.full(n, a_box[0])])
        ub = np.concatenate([np.full(2 * n, np.inf), np.full(n, a_box[1])])
        s0, v0, a0 = initial
        lb[0] = ub[0] = s0
        lb[n] = ub[n] = v0
        lb[2 * n] = ub[2 * n] = a0
        self._bounds.evaluator().UpdateLowerBound(lb)
        self._bounds.evaluator().UpdateUpperBound(ub)
        Es, Ev, Ea = self.E
        knots = slice(0, m, self.sub)
        slope, c = (np.asarray(r)[knots] for r in band_rows)
        cv, ca, f_lo, f_hi = (np.asarray(r)[knots] for r in force_rows)
        Ek_s, Ek_v, Ek_a = Es[knots], Ev[knots], Ea[knots]
        A = np.concatenate(
            [
                Es,
                Ev,
                Ek_v - slope[:, None] * Ek_s,
                cv[:, None] * Ek_v + ca[:, None] * Ek_a,
            ]
        )
        rlo = np.concatenate([lo, np.zeros(m), np.full(n, -np.inf), f_lo])
        rhi = np.concatenate([hi, np.full(m, v_top), c, f_hi])
        for r in (0, m, 2 * m, 2 * m + n):
            rlo[r], rhi[r] = -np.inf, np.inf
        self._rows.evaluator().UpdateCoefficients(A, rlo, rhi)
        w_s, w_v = self._w
        b = np.concatenate(
            [
                -2.0 * w_s * np.asarray(s_ref),
                -2.0 * w_v * np.asarray(v_ref),
                np.zeros(n),
            ]
        )
        self._cost.evaluator().UpdateCoefficients(self._H, b)
        # The DP profile as the initial guess (OSQP warm-starts from it).
        guess = np.concatenate([s_ref, np.maximum(v_ref, 0.0), np.zeros(n)])
        if self._z is not None:
            guess = np.concatenate([guess, np.zeros(n)])
        result = self._solver.Solve(self.prog, guess, self._options)
        name = result.get_solution_result().name
        if not result.is_success():
            return False, None, None, None, name
        x = result.GetSolution(self._x)
        s, v, a = Es @ x, Ev @ x, Ea @ x
        sk, vk, ak = s[knots][1:], v[knots][1:], a[knots][1:]
        tol = _QP_CHECK_TOL
        inside = (
            np.all(s >= lo - tol)
            and np.all(s <= hi + tol)
            and np.all(v >= -tol)
            and np.all(vk - slope[1:] * sk <= c[1:] + tol)
            and np.all(cv[1:] * vk + ca[1:] * ak >= f_lo[1:] - tol * 10)
            and np.all(cv[1:] * vk + ca[1:] * ak <= f_hi[1:] + tol * 10)
        )
        if not inside:
            return False, None, None, None, name + " (outside its constraints)"
        return True, s, v, a, name
