"""The skid bound v_skid(s): a friction-cone program per grid point ((11)-(17)).

Equations: docs/equations.md 2.2.

The balance (11)-(12) and the friction cones (13) come from the contact model
(`pfs_drake.model.contact`), shared with the wheel-force allocation and the
friction saturation. `SkidBoundProgram` maximises
sigma = v^2 subject to (11)-(15) with Lorentz cones for (13): a second-order
cone program, built once and updated per grid point.
"""

from __future__ import annotations

import numpy as np
from pydrake.solvers import (
    ClarabelSolver,
    MathematicalProgram,
    ScsSolver,
    SolutionResult,
    SolverOptions,
)

# `plan.skid_solver` (declared in pfs_drake.declarations): one program per
# grid point (Clarabel or SCS), or Clarabel at every 16th point and the KKT
# conditions in between.
from pfs_drake.declarations import SKID_SOLVERS  # noqa: F401 (re-exported)
from pfs_drake.model.contact import ContactModel, add_friction_cones
from pfs_drake.model.path import Path
from pfs_drake.model.robot import Robot


class SkidBoundError(RuntimeError):
    """A skid-bound program failed at a grid point."""


_SOLVERS = {"clarabel": ClarabelSolver, "scs": ScsSolver}


_STALLS = (SolutionResult.kSolverSpecificError, SolutionResult.kIterationLimit)


def _clarabel_retry_options() -> list[tuple[str, SolverOptions]]:
    """Clarabel's second tries where its first one stalls.

    The 2,000-scenario soak met a grid point (head_on-144, s = 4.776 m) where
    Clarabel stops with InsufficientProgress 4e-5 short of the optimum, and
    succeeds on the same program with coefficients that differ by 2e-8: the
    stall is the interior point's numerics on a near-degenerate vertex, not
    the program. Each retry changes one numerical setting of the same
    solver on the same program; the answer is still checked for success.
    """
    tries = []
    for name, value in (
        ("equilibrate_enable", False),  # Ruiz scaling off
        ("static_regularization_constant", 1e-7),  # default 1e-8
    ):
        options = SolverOptions()
        options.SetOption(ClarabelSolver.id(), name, value)
        tries.append((f"{name}={value}", options))
    return tries


class SkidBoundProgram:
    """v_skid(s)^2 = max sigma s.t. (11)-(15) (16), one SOCP built once.

    Args:
        path, robot: the path and the robot.
        solver: "clarabel" (default, interior point, accurate to ~1e-8) or "scs".
        sdd_free: False (default, a [choice] of docs/equations.md): steady
            cornering, sdd = 0.
            True: sdd is a free variable too, giving the TOPP maximum-velocity
            curve (the largest sigma for which some acceleration is feasible).
    """

    def __init__(
        self, path: Path, robot: Robot, solver: str = "clarabel", sdd_free: bool = False
    ):
        if solver not in _SOLVERS:
            raise ValueError(
                f"skid bound: solver must be one of {sorted(_SOLVERS)}, got {solver!r}"
            )
        self.model = ContactModel(path, robot)
        self.sdd_free = sdd_free
        self.solver_name = solver
        self._solver = _SOLVERS[solver]()
        self._options = SolverOptions()
        # Only a stall (kSolverSpecificError: Clarabel's InsufficientProgress;
        # kIterationLimit: its MaxIterations) is retried; an infeasible or
        # unbounded program is an answer and raises at once.
        self._retries = _clarabel_retry_options() if solver == "clarabel" else []
        # (s [m], the setting that succeeded) of every point solved by a retry.
        self.retried_points: list[tuple[float, str]] = []
        n = self.model.n_w
        prog = MathematicalProgram()
        self._X = prog.NewContinuousVariables(3 * n, "X")
        self._sigma = prog.NewContinuousVariables(1, "sigma")
        self._sdd = prog.NewContinuousVariables(1, "sdd")
        sigma_cap = robot.top_speed**2
        prog.AddBoundingBoxConstraint(0.0, sigma_cap, self._sigma)
        if sdd_free:
            prog.AddBoundingBoxConstraint(-np.inf, np.inf, self._sdd)
        else:
            prog.AddBoundingBoxConstraint(0.0, 0.0, self._sdd)
        prog.AddBoundingBoxConstraint(0.0, np.inf, self._X[2 * n :])  # (14)
        add_friction_cones(prog, self._X, robot.friction)  # (13)
        all_vars = np.concatenate([self._X, self._sigma, self._sdd])
        self._balance = prog.AddLinearEqualityConstraint(
            np.zeros((6, 3 * n + 2)), np.zeros(6), all_vars
        )
        lb, ub = self.model.actuator_bounds()
        self._lb, self._ub = lb, ub
        self._actuator = prog.AddLinearConstraint(np.zeros((n, 3 * n)), lb, ub, self._X)
        prog.AddLinearCost(-1.0 * self._sigma[0])
        self.prog = prog

    def _solve_with(self, s: float, A_f, A_sigma, A_sdd, b, rolling):
        A = np.column_stack([A_f, A_sigma, A_sdd])
        self._balance.evaluator().UpdateCoefficients(A, b)
        self._actuator.evaluator().UpdateCoefficients(
            self.model.actuator_rows(rolling), self._lb, self._ub
        )
        result = self._solve_current(s)
        sigma = max(float(result.GetSolution(self._sigma)[0]), 0.0)
        return float(np.sqrt(sigma)), result.GetSolution(self._X)

    def _solve_current(self, s: float, result=None):
        """Solve the program as its coefficients stand now (at arc length `s`
        [m]; `result`: its first solve's, if already made); a stall is
        retried with `_clarabel_retry_options`. Raises SkidBoundError naming
        `s` and every solution result if none succeeds."""
        if result is None:
            result = self._solver.Solve(self.prog, None, self._options)
        if result.is_success():
            return result
        tried = [f"{self.solver_name} returned {result.get_solution_result()}"]
        if result.get_solution_result() in _STALLS:
            for label, options in self._retries:
                retry = self._solver.Solve(self.prog, None, options)
                if retry.is_success():
                    self.retried_points.append((float(s), label))
                    return retry
                tried.append(f"with {label}: {retry.get_solution_result()}")
        raise SkidBoundError(
            f"skid bound program failed at s = {s:.6g} m: solver " + "; ".join(tried)
        )

    def solve(self, s: float) -> tuple[float, np.ndarray]:
        """Largest steady speed at arc length `s` [m].

        Returns:
            (v_skid [m/s] capped by V_max, the optimal wheel forces X [N]).
        Raises:
            SkidBoundError naming `s` and the solver's result if the program
            fails (e.g. infeasible: the robot cannot hold the path even at rest).
        """
        bal = self.model.balance(s)
        return self._solve_with(
            float(s), bal.A_f, bal.A_sigma, bal.A_sdd, bal.b, bal.rolling
        )

    def profile(self, s_grid) -> np.ndarray:
        """v_skid on a grid of arc lengths [m] -> [m/s], capped by V_max."""
        return self.profile_with_forces(s_grid)[0]

    def profile_with_forces(self, s_grid) -> tuple[np.ndarray, np.ndarray]:
        """(v_skid (N,) [m/s] capped by V_max, the optimal wheel forces X
        (N, 3 n_w) [N]) on a grid of arc lengths [m]."""
        s_grid = np.asarray(s_grid, dtype=float).reshape(-1)
        # The geometry and the programs' coefficient matrices are formed for
        # the whole grid at once (the same values `_solve_with` forms per
        # point, so the same programs are solved); only the coefficient
        # update and the solve are per point (the solve is ~90 us of Clarabel
        # and Drake, the rest was Python per point).
        A_f, A_sigma, A_sdd, b, rolling = self.model.balances(s_grid)
        A = np.concatenate([A_f, A_sigma[..., None], A_sdd[..., None]], axis=2)
        rows = self.model.actuator_rows_batch(rolling)
        balance = self._balance.evaluator()
        actuator = self._actuator.evaluator()
        solver, prog, options = self._solver, self.prog, self._options
        lb, ub, sigma_var = self._lb, self._ub, self._sigma[0]
        out = np.empty(len(s_grid))
        forces = np.empty((len(s_grid), self.model.num_forces))
        X_var = self._X
        for k in range(len(s_grid)):
            balance.UpdateCoefficients(A[k], b[k])
            actuator.UpdateCoefficients(rows[k], lb, ub)
            result = solver.Solve(prog, None, options)
            if not result.is_success():
                result = self._solve_current(float(s_grid[k]), result)
            out[k] = max(result.GetSolution(sigma_var), 0.0)
            forces[k] = result.GetSolution(X_var)
        return np.sqrt(out), forces


def skid_bound_profile(
    path: Path, robot: Robot, s_grid, solver: str = "clarabel", sdd_free: bool = False
) -> np.ndarray:
    """v_skid(s) [m/s] on `s_grid` [m].

    solver "clarabel" or "scs": one program built, updated and solved per
    point. "active_set": the same Clarabel program at every 16th point and its
    optimality conditions in between (`skid_active_set`), the programs where
    those do not certify a point and everywhere with `sdd_free`.
    """
    if solver == "active_set":
        program = SkidBoundProgram(path, robot, solver="clarabel", sdd_free=sdd_free)
        if sdd_free:
            return program.profile(s_grid)
        from pfs_drake.offline.skid_active_set import skid_profile_active_set

        return skid_profile_active_set(program, s_grid)
    return SkidBoundProgram(path, robot, solver=solver, sdd_free=sdd_free).profile(
        s_grid
    )
