"""Inverse dynamics: allocate the generalized force u to the wheels (3.6, (81)-(82)).

Given the path state (s, v) and the applied generalized force u (after the
saturation (80)), find the wheel friction forces f_i and normal forces F_i
[N] that satisfy the Newton-Euler balance (11)-(12), the actuator bounds (15),
F_i >= 0 (14) and the generalized-force constraint (23'), keeping every wheel
as far from sliding as possible: "nlp" is the paper's program (82) (SNOPT or
IPOPT, margin eta^2 F_i^2 - |f_i|^2 in N^2), "socp" its convex surrogate
(Clarabel, margin eta F_i - |f_i| in N). A negative optimum is returned with
`skids = True`; infeasible linear constraints give `feasible = False`; any
other solver failure raises `AllocationError`.

Why (23') is the paper's sum of sin(phi_i) u_i in this model, how it follows
from the balance, how the two margins differ, and what the numbers mean:
docs/allocation.md. The equations: docs/equations.md.

`AllocationProgram` is the program; `WheelAllocation`, the discrete-time
system around it, is in `pfs_drake.control.allocation` (which re-exports
this module's names).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.solvers import (
    ClarabelSolver,
    IpoptSolver,
    MathematicalProgram,
    QuadraticConstraint,
    SnoptSolver,
    SolutionResult,
    SolverOptions,
)

from pfs_drake.declarations import FORMULATIONS
from pfs_drake.model.contact import (
    ContactModel,
    add_friction_cones,
    generalized_force_row,
)
from pfs_drake.model.dynamics import path_acceleration
from pfs_drake.model.path import Path
from pfs_drake.model.robot import Robot

_SOLVERS = {
    "nlp": {"ipopt": IpoptSolver, "snopt": SnoptSolver},
    "socp": {"clarabel": ClarabelSolver},
}
# SNOPT for the NLP: on the case-study plan (analysis/bench_allocation.py) it
# is about 5x faster per call than IPOPT (IPOPT works with a limited-memory
# Hessian through Drake), and IPOPT hit its 1000-iteration cap (~0.5 s) on a
# few ticks where u is at the actuator limit and the feasible set is nearly a
# point, where SNOPT did not fail. IPOPT stays selectable (`solver="ipopt"`)
# and is tested too.
_DEFAULT_SOLVER = {"nlp": "snopt", "socp": "clarabel"}
# Public views for configuration checks (scenario.py).
SOLVERS = {f: tuple(sorted(names)) for f, names in _SOLVERS.items()}
DEFAULT_SOLVER = dict(_DEFAULT_SOLVER)
# Results that mean "no wheel forces satisfy the linear constraints": reported.
_INFEASIBLE = (
    SolutionResult.kInfeasibleConstraints,
    SolutionResult.kInfeasibleOrUnbounded,
)


# Default tie-breaking weights (see `AllocationProgram`). The max-min optimum
# is often a face, not a point (statically indeterminate normal forces, and
# equalised margins), and the solvers return different points of it depending
# on redundancy and warm starts: a tiny least-effort cost picks one. Measured
# on the case-study robot (l = 0.2 m, curved path): with 1e-5 the SOCP's
# optimum t drops by at most ~6e-4 N (margins are ~1-15 N) and the point on
# the face is pinned to ~4e-6 N (1e-6 left it free to ~1e-3 N); the NLP's w
# drops by ~2e-8 N^2. The tests bound both.
TIE_BREAK = {"socp": 1e-5, "nlp": 1e-5}


class AllocationError(RuntimeError):
    """An allocation program failed for a reason other than infeasibility.

    `status` is the solver's `SolutionResult` (None if not from a solve)."""

    def __init__(self, message: str, status=None):
        super().__init__(message)
        self.status = status


@dataclass(frozen=True)
class AllocationResult:
    """One wheel-force allocation at a state (s, v) under a generalized force u.

    Per-wheel arrays follow the order of `robot.wheels`; they are NaN when
    `feasible` is False.

    Attributes:
        formulation: "nlp" (82) or "socp" (the convex surrogate).
        solver: the solver's name ("ipopt", "snopt", "clarabel").
        feasible: False when no wheel forces satisfy the balance, (15) and (23').
        status: the solver's `SolutionResult` name, e.g. "kSolutionFound".
        reason: empty when feasible, else why not (with the solver's result).
        s: arc length [m]; v: speed [m/s]; u: generalized force [N].
        sdd: the path acceleration in the balance [m/s^2] (the program's, or
            the given vdot).
        vdot_path: the path dynamics' (21) acceleration under u [m/s^2].
        X: the solution in `ContactModel` layout [N] (for warm starts).
        u_wheel: (n_w,) actuator forces u_i = f_i . e_i [N].
        F: (n_w,) normal forces [N].
        f: (n_w, 2) friction forces in the path frame's (t, j) axes [N].
        gen_coeff: (n_w,) c_i, the coefficient of u_i in (23') (the paper's
            sin phi_i): wheel contact speed per unit path speed [-].
        margin_force: (n_w,) eta F_i - |f_i| [N] (the SOCP's measure).
        margin_squared: (n_w,) eta^2 F_i^2 - |f_i|^2 [N^2] (the NLP's measure).
        objective: the optimum of the formulation's own variable (w [N^2] or
            t [N]); equals min of its margin up to solver tolerance and the
            tie-breaking cost's bias.
        eta: the friction coefficient used [-].
        solves: solver calls made (2 when the NLP retried from the static
            guess, see `AllocationProgram`).
    """

    formulation: str
    solver: str
    feasible: bool
    status: str
    reason: str
    s: float
    v: float
    u: float
    sdd: float
    vdot_path: float
    X: np.ndarray
    u_wheel: np.ndarray
    F: np.ndarray
    f: np.ndarray
    gen_coeff: np.ndarray
    margin_force: np.ndarray
    margin_squared: np.ndarray
    objective: float
    eta: float
    solves: int = 1

    @property
    def margin(self) -> np.ndarray:
        """(n_w,) the formulation's own margin: N^2 for "nlp", N for "socp"."""
        return self.margin_squared if self.formulation == "nlp" else self.margin_force

    @property
    def margin_min(self) -> float:
        """Smallest margin over the wheels in the formulation's measure.

        NaN if infeasible.
        """
        return float(np.min(self.margin)) if self.feasible else float("nan")

    @property
    def margin_force_min(self) -> float:
        """min_i eta F_i - |f_i| [N] (NaN if infeasible)."""
        return float(np.min(self.margin_force)) if self.feasible else float("nan")

    @property
    def margin_squared_min(self) -> float:
        """min_i eta^2 F_i^2 - |f_i|^2 [N^2] (NaN if infeasible)."""
        return float(np.min(self.margin_squared)) if self.feasible else float("nan")

    @property
    def closest_wheel(self) -> int:
        """Index of the wheel closest to sliding (-1 if infeasible).

        The wheel using the largest fraction of its friction cone,
        |f_i| / (eta F_i). At a max-min optimum several wheels usually tie in
        the formulation's margin (the optimum equalises them), so the raw
        argmin of the margin is decided by rounding; the utilisation breaks
        the tie physically (for equal spare force the lighter-loaded wheel is
        nearer to sliding).
        """
        if not self.feasible:
            return -1
        return int(np.argmax(self.utilisation))

    @property
    def utilisation(self) -> np.ndarray:
        """(n_w,) |f_i| / (eta F_i) [-]: 1 on the friction cone, > 1 sliding.

        A wheel carrying no friction force counts 0 (also unloaded), one with
        friction but no load inf (only at negative margins). Forces below
        1e-5 N count as zero: the solvers' tolerances (~1e-8 relative on
        forces of ~100 N) leave noise of that order.
        """
        eta_F, norm_f = self.eta * self.F, np.linalg.norm(self.f, axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(eta_F > 1e-5, norm_f / eta_F, np.inf)
        return np.where(norm_f < 1e-5, 0.0, ratio)

    @property
    def skids(self) -> bool:
        """True when the optimum margin is negative: u makes some wheel slide."""
        return bool(self.feasible and self.margin_min < 0.0)


class AllocationProgram:
    """The wheel-force allocation (81)-(82), one `MathematicalProgram` built once.

    Per call only the coefficients that depend on s (balance, actuator rows,
    the generalized-force row) and the right-hand sides (sigma, u, vdot) are
    updated.

    Args:
        path, robot: the path and the robot.
        formulation: "socp" (default; convex, Clarabel) or "nlp" (the paper's
            (82); SNOPT or IPOPT).
        solver: the solver's name; None picks "clarabel" for "socp" and
            "snopt" for "nlp" (see `_DEFAULT_SOLVER` for why).
        max_iterations: iteration cap of the NLP solver (IPOPT max_iter, SNOPT
            major iterations); reaching it raises `AllocationError`.
        tie_break: weight of the tie-breaking cost `tie_break sum_i |f_i|^2`
            added to -w or -t, in objective units per N^2 (so 1/N for "socp",
            dimensionless for "nlp"); None picks the default for the
            formulation, 0 disables it. See `TIE_BREAK`.
        retry_cold: "nlp" only: when a warm-started solve ends with a negative
            optimum, solve again from the static guess (`cold_guess`) and keep
            the better result (the program is nonconvex exactly there).

    Raises:
        ValueError naming `formulation`, `solver`, `max_iterations` or
        `tie_break` if invalid.
    """

    def __init__(
        self,
        path: Path,
        robot: Robot,
        formulation: str = "socp",
        solver: str | None = None,
        max_iterations: int = 1000,
        tie_break: float | None = None,
        retry_cold: bool = True,
    ):
        if formulation not in FORMULATIONS:
            raise ValueError(
                f"allocation.formulation must be one of {FORMULATIONS}, "
                f"got {formulation!r}"
            )
        solver = _DEFAULT_SOLVER[formulation] if solver is None else solver
        if solver not in _SOLVERS[formulation]:
            raise ValueError(
                f"allocation.solver for {formulation!r} must be one of "
                f"{sorted(_SOLVERS[formulation])}, got {solver!r}"
            )
        if not isinstance(max_iterations, (int, np.integer)) or max_iterations < 1:
            raise ValueError(
                "allocation.max_iterations must be a positive integer, "
                f"got {max_iterations}"
            )
        tie_break = TIE_BREAK[formulation] if tie_break is None else tie_break
        if not np.isfinite(tie_break) or tie_break < 0:
            raise ValueError(
                f"allocation.tie_break must be >= 0 and finite, got {tie_break}"
            )
        self.tie_break = float(tie_break)
        self.retry_cold = bool(retry_cold)
        self.path, self.robot = path, robot
        self.formulation, self.solver_name = formulation, solver
        self.model = ContactModel(path, robot)
        self._solver = _SOLVERS[formulation][solver]()
        self._options = SolverOptions()
        solver_id = self._solver.solver_id()
        if solver == "ipopt":
            self._options.SetOption(solver_id, "print_level", 0)
            self._options.SetOption(solver_id, "max_iter", int(max_iterations))
        elif solver == "snopt":
            self._options.SetOption(
                solver_id, "Major iterations limit", int(max_iterations)
            )
        n = self.model.n_w
        self.n_w = n
        eta = robot.friction
        self._eta = eta

        prog = MathematicalProgram()
        self._X = prog.NewContinuousVariables(3 * n, "X")
        self._sdd = prog.NewContinuousVariables(1, "sdd")
        # The objective variable: w [N^2] (nlp) or t [N] (socp). Free: a
        # negative optimum is a result, not an infeasibility.
        self._obj = prog.NewContinuousVariables(1, "w" if formulation == "nlp" else "t")
        prog.AddBoundingBoxConstraint(0.0, np.inf, self._X[2 * n :])  # (14)
        self._sdd_box = prog.AddBoundingBoxConstraint(-np.inf, np.inf, self._sdd)
        # Balance (11)-(12) (6 rows) and (23') (1 row) on [X, sdd]; the sigma
        # term is moved to the right-hand side.
        self._equality = prog.AddLinearEqualityConstraint(
            np.zeros((7, 3 * n + 1)), np.zeros(7), np.concatenate([self._X, self._sdd])
        )
        lb, ub = self.model.actuator_bounds()
        self._lb, self._ub = lb, ub
        self._actuator = prog.AddLinearConstraint(
            np.zeros((n, 3 * n)), lb, ub, self._X
        )  # (15)
        if formulation == "nlp":
            # w - eta^2 F_i^2 + f_it^2 + f_ij^2 <= 0 as 0.5 x^T Q x + b^T x on
            # x = [f_it, f_ij, F_i, w]: indefinite Hessian (the nonconvexity).
            Q = np.diag([2.0, 2.0, -2.0 * eta**2, 0.0])
            q = np.array([0.0, 0.0, 0.0, 1.0])
            for i in range(n):
                prog.AddQuadraticConstraint(
                    Q,
                    q,
                    -np.inf,
                    0.0,
                    np.array(
                        [
                            self._X[2 * i],
                            self._X[2 * i + 1],
                            self._X[2 * n + i],
                            self._obj[0],
                        ]
                    ),
                    QuadraticConstraint.HessianType.kIndefinite,
                )
        else:
            # [eta F_i - t, f_it, f_ij] in the Lorentz cone.
            add_friction_cones(prog, self._X, eta, margin=self._obj[0])
        prog.AddLinearCost(-1.0 * self._obj[0])
        if self.tie_break > 0:
            # Among (nearly) optimal allocations pick the least friction
            # effort; this makes the answer unique and history-independent.
            prog.AddQuadraticCost(
                2.0 * self.tie_break * np.eye(2 * n),
                np.zeros(2 * n),
                self._X[: 2 * n],
                is_convex=True,
            )
        self.prog = prog
        self._last_X: np.ndarray | None = None

    def reset(self) -> None:
        """Forget the previous solution (the next NLP solve starts cold)."""
        self._last_X = None

    def generalized_force_row(
        self, s: float, A_f: np.ndarray, A_sdd: np.ndarray
    ) -> np.ndarray:
        """g(s), (3 n_w,) [-]: see the module function `generalized_force_row`."""
        return generalized_force_row(self.path, self.robot, s, A_f, A_sdd)

    def cold_guess(
        self, s: float, u: float, rolling: np.ndarray | None = None
    ) -> np.ndarray:
        """A static initial guess X [N]: the weight shared equally, u shared
        equally by the driven wheels along their rolling directions
        (`rolling`, (n_w, 2), else computed at s [m])."""
        n = self.n_w
        X = np.zeros(3 * n)
        if rolling is None:
            rolling = self.model.rolling_directions(s)
        driven = self.robot.driven_mask
        share = u / max(int(driven.sum()), 1)
        for i in np.flatnonzero(driven):
            X[2 * i : 2 * i + 2] = share * rolling[i]
        X[2 * n :] = self.robot.mass * self.robot.gravity / n
        return X

    def _nlp_guess(self, X0: np.ndarray, sdd0: float) -> np.ndarray:
        """[X, sdd, w] to start the NLP, with w at X0's own smallest margin so
        that the quadratic constraints hold at the start."""
        n = self.n_w
        f0, F0 = X0[: 2 * n].reshape(n, 2), X0[2 * n :]
        w0 = float(np.min(self._eta**2 * F0**2 - np.sum(f0**2, axis=1)))
        return np.concatenate([X0, [sdd0], [w0]])

    def solve(
        self,
        s: float,
        v: float,
        u: float,
        vdot: float | None = None,
        initial_guess: np.ndarray | None = None,
        warm_start: bool = True,
    ) -> AllocationResult:
        """Allocate u at state (s, v).

        Args:
            s: arc length [m]; v: speed [m/s]; u: generalized force [N].
            vdot: None (default): the path acceleration is a free variable
                fixed by (23'), the Newton-Euler model's own vdot (equal to
                (21)'s on flat ground). A number [m/s^2]: sdd is fixed to it
                and (23') is then redundant when vdot is (21)'s under u;
                an inconsistent vdot is reported infeasible.
            initial_guess: X [N] in `ContactModel` layout to start the NLP
                from (ignored by the SOCP, whose solver does not warm start).
            warm_start: when `initial_guess` is None, start the NLP from the
                previous feasible solution of this program (else cold).

        Returns:
            An `AllocationResult` (feasible or not).

        Raises:
            ValueError naming `s`, `v`, `u`, `vdot` or `initial_guess` if not
            finite (or of the wrong shape).
            AllocationError naming the solver and its result on any failure
            other than infeasibility.
        """
        for name, value in (("s", s), ("v", v), ("u", u)):
            if not np.isfinite(value):
                raise ValueError(f"allocation: {name} must be finite, got {value}")
        if vdot is not None and not np.isfinite(vdot):
            raise ValueError(f"allocation: vdot must be finite or None, got {vdot}")
        s, v, u = float(s), float(v), float(u)
        n = self.n_w
        bal = self.model.balance(s)
        g = self.generalized_force_row(s, bal.A_f, bal.A_sdd)
        A = np.zeros((7, 3 * n + 1))
        A[:6, : 3 * n], A[:6, 3 * n] = bal.A_f, bal.A_sdd
        A[6, : 3 * n] = g
        rhs = np.concatenate([bal.b - bal.A_sigma * v**2, [u]])
        self._equality.evaluator().UpdateCoefficients(A, rhs)
        rows = self.model.actuator_rows(bal.rolling)
        self._actuator.evaluator().UpdateCoefficients(rows, self._lb, self._ub)
        vdot_path = float(path_acceleration(self.path, self.robot, s, v, u))
        if vdot is None:
            self._sdd_box.evaluator().set_bounds([-np.inf], [np.inf])
        else:
            self._sdd_box.evaluator().set_bounds([float(vdot)], [float(vdot)])

        sdd0 = vdot_path if vdot is None else float(vdot)
        solves = 1
        if self.formulation == "nlp":
            cold = False
            if initial_guess is not None:
                X0 = np.asarray(initial_guess, dtype=float)
                if X0.shape != (3 * n,) or not np.all(np.isfinite(X0)):
                    raise ValueError(
                        f"allocation: initial_guess must be {3 * n} finite numbers "
                        f"(ContactModel layout), got shape {X0.shape}"
                    )
            elif warm_start and self._last_X is not None:
                X0 = self._last_X
            else:
                X0, cold = self.cold_guess(s, u, bal.rolling), True
            result = self._solver.Solve(
                self.prog, self._nlp_guess(X0, sdd0), self._options
            )
            if (
                self.retry_cold
                and not cold
                and result.is_success()
                and result.GetSolution(self._obj)[0] < 0.0
            ):
                # A negative optimum from a warm start may be a spurious local
                # optimum of the nonconvex program (e.g. the load distribution
                # of a previous skidding tick): try the static guess, keep the
                # better.
                retry = self._solver.Solve(
                    self.prog,
                    self._nlp_guess(self.cold_guess(s, u, bal.rolling), sdd0),
                    self._options,
                )
                solves = 2
                if retry.is_success() and (
                    retry.GetSolution(self._obj)[0] > result.GetSolution(self._obj)[0]
                ):
                    result = retry
        else:
            result = self._solver.Solve(self.prog, None, self._options)
        status = result.get_solution_result()
        # Strip the enum's class prefix: "kSolutionFound".
        status_name = str(status).split(".")[-1]
        c = np.einsum("wa,wa->w", bal.rolling, g[: 2 * n].reshape(n, 2))
        common = dict(
            formulation=self.formulation,
            solver=self.solver_name,
            status=status_name,
            s=s,
            v=v,
            u=u,
            vdot_path=vdot_path,
            gen_coeff=c,
            eta=self._eta,
            solves=solves,
        )
        if status in _INFEASIBLE:
            nan = np.full(n, np.nan)
            what = (
                "the path dynamics' acceleration"
                if vdot is None
                else f"the given vdot = {float(vdot):.6g} m/s^2"
            )
            reason = (
                "no wheel forces satisfy the balance (11)-(12), the actuator bounds "
                f"(15) [-{self.robot.wheel_brake_max:g}, "
                f"{self.robot.wheel_force_max:g}] N and sum c_i u_i = u = {u:.6g} N "
                f"with {what} at s = {s:.6g} m, v = {v:.6g} m/s "
                f"(solver {self.solver_name} returned {status_name})"
            )
            return AllocationResult(
                feasible=False,
                reason=reason,
                sdd=float("nan"),
                X=np.full(3 * n, np.nan),
                u_wheel=nan,
                F=nan.copy(),
                f=np.full((n, 2), np.nan),
                margin_force=nan.copy(),
                margin_squared=nan.copy(),
                objective=float("nan"),
                **common,
            )
        if not result.is_success():
            raise AllocationError(
                failure_message(self.formulation, self.solver_name, s, v, u, status),
                status,
            )
        X = result.GetSolution(self._X)
        if warm_start:
            # Only for callers that asked for this program's memory; the
            # system passes its context's previous solution instead and
            # leaves the program stateless (shared by every context).
            self._last_X = X.copy()
        f, F = X[: 2 * n].reshape(n, 2), X[2 * n :]
        norm_f = np.linalg.norm(f, axis=1)
        return AllocationResult(
            feasible=True,
            reason="",
            sdd=float(result.GetSolution(self._sdd)[0]),
            X=X,
            u_wheel=rows @ X,
            F=F.copy(),
            f=f.copy(),
            margin_force=self._eta * F - norm_f,
            margin_squared=self._eta**2 * F**2 - norm_f**2,
            objective=float(result.GetSolution(self._obj)[0]),
            **common,
        )


def failure_message(
    formulation: str, solver: str, s: float, v: float, u: float, status
) -> str:
    """The text of `AllocationError` for a failed solve at (s [m], v [m/s], u [N])
    with the solver's `SolutionResult` `status` (or its integer code)."""
    name = str(SolutionResult(int(status))).split(".")[-1]
    return (
        f"allocation ({formulation}) failed at s = {s:.6g} m, v = {v:.6g} m/s, "
        f"u = {u:.6g} N: solver {solver} returned {name}"
    )
