"""The alarm function by the paper's two linear programs (spec (43)-(51)), built
once with pydrake's `MathematicalProgram` and updated per call: the reference
for the closed form (`alarm_closed_form`), valid in any dimension.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.solvers import (
    ClarabelSolver,
    ClpSolver,
    MathematicalProgram,
    SolutionResult,
    SolverOptions,
)

from pfs_drake.model.geometry import ConvexPolygon
from pfs_drake.prediction.alarm_common import (
    AlarmMode,
    AlarmResult,
    CollisionInterval,
    LpStatus,
    SweptMaxima,
    _check_horizon,
    _check_mode,
    _paper_alarm,
    _time_consistent_alarm,
)
from pfs_drake.validation import check_polygon

# Clarabel's default gap/feasibility tolerances (1e-8) left maxima wrong by up to
# 1.3e-7 s on the tests' random cases (times up to ~1e2 s); at 1e-12 the largest
# error against the closed form is ~2e-11 s, well inside the 1e-9 s agreement the
# tests ask, for one or two extra interior-point iterations.
_CLARABEL_TOL = 1e-12

# ---------------------------------------------------------------------------
# The paper's linear programs.


class _SweptLp:
    """One LP over `{X : A X <= B [, lambda = mu]}`, its objective switched per solve.

    Holds two programs built once: the objective program (constraint binding,
    optional equality `lambda - mu = 0`, linear cost binding) and the recession
    program `{d : A d <= 0 [, d_lambda = d_mu], g . d >= 1}` that decides whether
    `max g . X` is unbounded on a nonempty set (it is iff such a d exists).
    """

    def __init__(self, num_rows: int, dim: int, time_consistent: bool):
        k = dim + 2
        self.prog = MathematicalProgram()
        self.X = self.prog.NewContinuousVariables(k, "X")
        lb = np.full(num_rows, -np.inf)
        self.constraint = self.prog.AddLinearConstraint(
            np.zeros((num_rows, k)), lb, np.zeros(num_rows), self.X
        )
        self.cost = self.prog.AddLinearCost(np.zeros(k), 0.0, self.X)
        self.recession = MathematicalProgram()
        self.d = self.recession.NewContinuousVariables(k, "d")
        self.cone = self.recession.AddLinearConstraint(
            np.zeros((num_rows, k)), lb, np.zeros(num_rows), self.d
        )
        self.direction = self.recession.AddLinearConstraint(
            np.zeros((1, k)), np.ones(1), np.full(1, np.inf), self.d
        )
        if time_consistent:
            equality = np.zeros((1, k))
            equality[0, dim], equality[0, dim + 1] = 1.0, -1.0
            self.prog.AddLinearEqualityConstraint(equality, np.zeros(1), self.X)
            self.recession.AddLinearEqualityConstraint(equality, np.zeros(1), self.d)
        self.zero_cost = np.zeros(k)
        self._cone_current = False

    def update(self, A: np.ndarray, lb: np.ndarray, ub: np.ndarray) -> None:
        """New rows `A X <= ub` (lb = -inf); the recession cone follows lazily."""
        self.constraint.evaluator().UpdateCoefficients(A, lb, ub)
        self._cone_current = False

    def update_cone(self) -> None:
        """Copy the current rows into the recession program as `A d <= 0`."""
        if not self._cone_current:
            rows = self.constraint.evaluator()
            self.cone.evaluator().UpdateCoefficients(
                rows.GetDenseA(), rows.lower_bound(), np.zeros(rows.num_constraints())
            )
            self._cone_current = True


class AlarmLp:
    """The paper's LPs (43)-(47) in pydrake, built once for fixed face counts.

    Variables `X = [x (n), lambda, mu]`; one `LinearConstraint` binding

        [A_r  -A_r V_r   0      ] X <= [B_r]
        [A_o   0        -A_o V_o]      [B_o]

    whose coefficients and bounds are replaced per call with
    `evaluator().UpdateCoefficients`, and one `LinearCost` binding switched between
    `-lambda` and `-mu` (maximisation) and `0` (feasibility). The time-consistent
    program is a second one with the same rows plus the equality `lambda - mu = 0`,
    minimising and maximising `lambda`. Nothing is rebuilt per call.

    Classification. An optimal solve gives OPTIMAL. Any other outcome is decided by
    LP facts rather than by the solver's own verdict on the objective: a
    zero-cost solve decides whether the set is empty (INFEASIBLE); if it is not,
    `max g . X` is unbounded iff the recession program `{d : A d <= 0, g . d >= 1}`
    is feasible (UNBOUNDED); if that is infeasible too the solver failed on a
    bounded, feasible LP and RuntimeError names the solver and its result. This
    matters: Clarabel answers kDualInfeasible for an empty S with a free lambda,
    and sometimes stalls (InsufficientProgress) on an unbounded one; Clp reports
    "primal infeasible" for a nonempty S when lambda or mu appears in no row (a
    body at rest) and "stopped due to errors" on some parallel-motion LPs.

    Solver: `"clarabel"` (default) or `"clp"`. Clarabel (interior point) runs with
    gap and feasibility tolerances tightened from 1e-8 to 1e-12 (`_CLARABEL_TOL`):
    with the defaults its maxima were off by up to ~1e-7 s on the tests' random
    cases, with 1e-12 by ~2e-11 s. It is the default because its verdicts on the
    degenerate LPs are right far more often, so the extra classification solves
    are rarely needed. Clp (simplex, a vertex of S exact to rounding) is the
    independent second reference. One solve of the built program takes ~35 us
    (Clarabel) or ~31 us (Clp) here; `maxima` (update and two solves) ~100 us.

    Args:
        num_robot_faces: m_r, rows of A_r (>= 1).
        num_obstacle_faces: m_o, rows of A_o (>= 1).
        dim: n, dimension of the world point x (2 for footprints; any n >= 1).
        solver: "clarabel" or "clp".
        solver_options: extra options for that solver, {name: value}, applied
            after (so overriding) the defaults above.
    """

    def __init__(
        self,
        num_robot_faces: int,
        num_obstacle_faces: int,
        dim: int = 2,
        solver: str = "clarabel",
        solver_options: dict | None = None,
    ):
        for name, value in (
            ("num_robot_faces", num_robot_faces),
            ("num_obstacle_faces", num_obstacle_faces),
            ("dim", dim),
        ):
            if not isinstance(value, (int, np.integer)) or value < 1:
                raise ValueError(f"{name}: must be a positive integer, got {value!r}")
        self._m_r, self._m_o = int(num_robot_faces), int(num_obstacle_faces)
        self._n = int(dim)
        self._options = SolverOptions()
        if solver == "clarabel":
            self._solver = ClarabelSolver()
            for key in ("tol_gap_abs", "tol_gap_rel", "tol_feas"):
                self._options.SetOption(ClarabelSolver.id(), key, _CLARABEL_TOL)
        elif solver == "clp":
            self._solver = ClpSolver()
        else:
            raise ValueError(
                f"solver: unknown solver {solver!r}; expected 'clarabel' or 'clp'"
            )
        for key, value in (solver_options or {}).items():
            self._options.SetOption(self._solver.solver_id(), key, value)
        if not (self._solver.available() and self._solver.enabled()):
            raise RuntimeError(
                f"AlarmLp: solver {self._solver.SolverName()} is not available"
            )
        self.solver_name = self._solver.SolverName()

        m, k = self._m_r + self._m_o, self._n + 2
        self._A = np.zeros((m, k))
        self._lb = np.full(m, -np.inf)
        unit = np.eye(k)
        # Objectives as "maximise g . X"; the cost binding minimises -g . X.
        self._objectives = {
            "max_lambda": unit[self._n].copy(),
            "min_lambda": -unit[self._n],
            "max_mu": unit[self._n + 1].copy(),
        }
        self._paper = _SweptLp(m, self._n, time_consistent=False)
        self._time_consistent = _SweptLp(m, self._n, time_consistent=True)

    @property
    def programs(self) -> tuple[MathematicalProgram, MathematicalProgram]:
        """The (paper, time-consistent) objective programs, for inspection only."""
        return self._paper.prog, self._time_consistent.prog

    @property
    def num_robot_faces(self) -> int:
        """m_r, rows of A_r."""
        return self._m_r

    @property
    def num_obstacle_faces(self) -> int:
        """m_o, rows of A_o."""
        return self._m_o

    @property
    def dim(self) -> int:
        """n, dimension of the world point x."""
        return self._n

    def _update(self, lp: _SweptLp, A_r, b_r, v_robot, A_o, b_o, v_obstacle) -> None:
        n, m_r, m_o = self._n, self._m_r, self._m_o
        fields = {}
        for name, value, shape in (
            ("A_r", A_r, (m_r, n)),
            ("b_r", b_r, (m_r,)),
            ("v_robot", v_robot, (n,)),
            ("A_o", A_o, (m_o, n)),
            ("b_o", b_o, (m_o,)),
            ("v_obstacle", v_obstacle, (n,)),
        ):
            try:
                arr = np.asarray(value, dtype=float)
            except (TypeError, ValueError):
                raise ValueError(f"{name}: expected a numeric array of shape {shape}")
            if arr.shape != shape:
                raise ValueError(f"{name}: expected shape {shape}, got {arr.shape}")
            fields[name] = arr
        for name in ("v_robot", "v_obstacle"):
            velocity = fields[name]
            if not np.isfinite(velocity).all():
                raise ValueError(
                    f"{name}: velocity must be finite [m/s], got {velocity.tolist()}"
                )
        A = self._A
        A[:m_r, :n] = fields["A_r"]
        A[:m_r, n] = -(fields["A_r"] @ fields["v_robot"])
        A[m_r:, :n] = fields["A_o"]
        A[m_r:, n + 1] = -(fields["A_o"] @ fields["v_obstacle"])
        ub = np.concatenate((fields["b_r"], fields["b_o"]))
        if not (np.isfinite(A).all() and np.isfinite(ub).all()):
            for name, arr in fields.items():  # the slow path names the culprit
                if not np.isfinite(arr).all():
                    raise ValueError(f"{name}: must be finite, got {arr.tolist()}")
            raise ValueError("A_r, A_o, v_robot, v_obstacle: products overflow")
        lp.update(A, self._lb, ub)

    def _run(self, prog: MathematicalProgram, what: str) -> bool:
        """Solve a program whose only question is feasibility; True if feasible."""
        result = self._solver.Solve(prog, None, self._options)
        code = result.get_solution_result()
        if code == SolutionResult.kSolutionFound:
            return True
        if code == SolutionResult.kInfeasibleConstraints:
            return False
        raise RuntimeError(
            f"AlarmLp: solver {self.solver_name} returned {code} for the {what} program"
        )

    def _solve(self, lp: _SweptLp, objective: str) -> tuple[LpStatus, float]:
        """`max g . X` for g = `self._objectives[objective]`: status and value [s]."""
        g = self._objectives[objective]
        lp.cost.evaluator().UpdateCoefficients(-g, 0.0)
        result = self._solver.Solve(lp.prog, None, self._options)
        code = result.get_solution_result()
        if code == SolutionResult.kSolutionFound:
            # X are the program's only variables, so get_x_val() is X in order.
            return LpStatus.OPTIMAL, float(g @ result.get_x_val())
        lp.cost.evaluator().UpdateCoefficients(lp.zero_cost, 0.0)
        after = f"(after {code} for '{objective}')"
        if not self._run(lp.prog, f"feasibility {after}"):
            return LpStatus.INFEASIBLE, math.nan
        lp.update_cone()
        lp.direction.evaluator().UpdateCoefficients(
            g.reshape(1, -1), np.ones(1), np.full(1, np.inf)
        )
        if self._run(lp.recession, f"recession {after}"):
            return LpStatus.UNBOUNDED, math.nan
        raise RuntimeError(
            f"AlarmLp: solver {self.solver_name} returned {code} for the "
            f"'{objective}' program, which is feasible and bounded"
        )

    def maxima(self, A_r, b_r, v_robot, A_o, b_o, v_obstacle) -> SweptMaxima:
        """`lambda_max`, `mu_max` [s] of (46)-(47) by two LPs.

        Args:
            A_r: (m_r, n) robot half-plane normals; b_r: (m_r,) offsets [m].
            v_robot: (n,) robot velocity [m/s].
            A_o: (m_o, n) obstacle normals; b_o: (m_o,) offsets [m].
            v_obstacle: (n,) obstacle velocity [m/s].

        Returns `SweptMaxima` (`+inf` unbounded, `-inf` if S is empty). Raises
        ValueError naming a badly shaped or non-finite argument, RuntimeError on a
        solver failure or on LPs that disagree about whether S is empty.
        """
        self._update(self._paper, A_r, b_r, v_robot, A_o, b_o, v_obstacle)
        values = []
        for objective in ("max_lambda", "max_mu"):
            status, value = self._solve(self._paper, objective)
            if status is LpStatus.INFEASIBLE:
                if values:
                    raise RuntimeError(
                        f"AlarmLp: solver {self.solver_name} found S nonempty for "
                        "max lambda but empty for max mu"
                    )
                return SweptMaxima(-math.inf, -math.inf, LpStatus.INFEASIBLE)
            values.append(math.inf if status is LpStatus.UNBOUNDED else value)
        lambda_max, mu_max = values
        bounded = math.isfinite(lambda_max) and math.isfinite(mu_max)
        return SweptMaxima(
            lambda_max, mu_max, LpStatus.OPTIMAL if bounded else LpStatus.UNBOUNDED
        )

    def collision_interval(
        self, A_r, b_r, v_robot, A_o, b_o, v_obstacle
    ) -> CollisionInterval:
        """`[t_enter, t_exit]` [s]: min and max of lambda over S with lambda = mu.

        Two LPs; arguments as in `maxima`.
        """
        lp = self._time_consistent
        self._update(lp, A_r, b_r, v_robot, A_o, b_o, v_obstacle)
        ends = []
        for objective, sign in (("min_lambda", -1.0), ("max_lambda", 1.0)):
            status, value = self._solve(lp, objective)
            if status is LpStatus.INFEASIBLE:
                if ends:
                    raise RuntimeError(
                        f"AlarmLp: solver {self.solver_name} found the time-consistent "
                        "set nonempty for min t but empty for max t"
                    )
                return CollisionInterval(math.inf, -math.inf, LpStatus.INFEASIBLE)
            # "min_lambda" maximises -lambda: its value is -t_enter.
            ends.append(sign * (math.inf if status is LpStatus.UNBOUNDED else value))
        t_enter, t_exit = ends
        bounded = math.isfinite(t_enter) and math.isfinite(t_exit)
        return CollisionInterval(
            t_enter, t_exit, LpStatus.OPTIMAL if bounded else LpStatus.UNBOUNDED
        )

    def alarm(
        self,
        robot: ConvexPolygon,
        v_robot,
        obstacle: ConvexPolygon,
        v_obstacle,
        *,
        lambda_alarm: float,
        mu_alarm: float,
        mode: AlarmMode | str = AlarmMode.PAPER,
    ) -> AlarmResult:
        """F_a by the LPs; arguments and result exactly as the closed-form `alarm`.

        The polygons must have `num_robot_faces` and `num_obstacle_faces` edges and
        `dim` must be 2 (ValueError naming `robot` or `obstacle` otherwise).
        """
        mode = _check_mode(mode)
        lambda_alarm = _check_horizon(lambda_alarm, "lambda_alarm")
        mu_alarm = _check_horizon(mu_alarm, "mu_alarm")
        for name, polygon, faces in (
            ("robot", robot, self._m_r),
            ("obstacle", obstacle, self._m_o),
        ):
            check_polygon(polygon, name)
            if polygon.A.shape != (faces, self._n):
                raise ValueError(
                    f"{name}: this AlarmLp was built for {faces} faces in {self._n}-D, "
                    f"got A of shape {polygon.A.shape}"
                )
        args = (robot.A, robot.b, v_robot, obstacle.A, obstacle.b, v_obstacle)
        if mode is AlarmMode.PAPER:
            return _paper_alarm(self.maxima(*args), lambda_alarm, mu_alarm)
        return _time_consistent_alarm(
            self.collision_interval(*args), lambda_alarm, mu_alarm
        )
