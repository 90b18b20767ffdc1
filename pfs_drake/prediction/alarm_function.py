"""Fast collision prediction: the alarm function F_a (3.1, (39)-(51)).

The robot footprint `P_r = {x : A_r x <= B_r}` and an obstacle
`P_o = {x : A_o x <= B_o}`, posed at the current instant, translate with world
velocities `V_r`, `V_o` [m/s]; their swept regions meet in
`S = {[x, lambda, mu] : A_r (x - lambda V_r) <= B_r, A_o (x - mu V_o) <= B_o}`
(43)-(45), and the alarm (46)-(51) is

    F_a = 1  iff  0 < lambda_max <= lambda_alarm  and  0 < mu_max <= mu_alarm,

with `lambda_max`, `mu_max` the maxima over `S` [s]. Two ways to get them,
tested against each other: `AlarmLp`, the paper's two LPs (pydrake
`MathematicalProgram`, built once; the reference), and `swept_maxima` /
`collision_interval` / `alarm`, an exact closed form for 2-D polygons (the
per-tick fast path). `AlarmMode.TIME_CONSISTENT` adds `lambda = mu`.

The sign conventions of `S` (lambda, mu free), the unit-step convention at
the equality cases, empty and unbounded maxima, the time-consistent rule and
the derivation of the closed form: docs/alarm_function.md. The equations:
docs/equations.md.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from pydrake.solvers import (
    ClarabelSolver,
    ClpSolver,
    MathematicalProgram,
    SolutionResult,
    SolverOptions,
)

from pfs_drake.model.geometry import ConvexPolygon
from pfs_drake.validation import check_nonnegative, check_polygon, check_vector

# Velocities whose relative cross product |V_r x V_o| / (|V_r| |V_o|) (the sine of
# the angle between them) is at most this are treated as parallel. A rounding of the
# cross product of exactly parallel vectors is ~1e-16; the finite maxima of a
# non-parallel pair grow like (footprint size) / (speed * sine), so for a sine below
# 1e-12 they exceed 1e11 s for any footprint above 0.1 m and speed below 1 km/s:
# F_a = 0 either way, only the reported status depends on this choice.
PARALLEL_SINE_TOL = 1e-12

# Speeds below this [m/s] are rest. Without it a robot braked to a subnormal
# speed (1e-321 m/s, seen in a soak run of the cbf_filter baseline) passes the
# parallel test while `PARALLEL_SINE_TOL * speed_r * speed_o` underflows to 0,
# and 1 / cross overflows to inf: lambda_max came out NaN. 1e-12 m/s moves a
# footprint 3e-5 m in a year.
REST_SPEED = 1e-12

# Slack [m] in the half-plane tests of the Minkowski difference, so that exactly
# touching footprints (a measure-zero case) are not declared disjoint by rounding.
# Matches geometry's duplicate-vertex tolerance; far below any footprint size.
_CONTACT_TOL = 1e-12

# Up to this many vertex pairs m_r * m_o (measured crossover: 7 x 7) the O(m_r m_o)
# support computation of the time-consistent closed form runs in plain Python (4 us
# for two boxes against 8 us with numpy, whose per-call overhead dominates small
# arrays); above it, numpy.
_SMALL_PAIRS = 42

# Clarabel's default gap/feasibility tolerances (1e-8) left maxima wrong by up to
# 1.3e-7 s on the tests' random cases (times up to ~1e2 s); at 1e-12 the largest
# error against the closed form is ~2e-11 s, well inside the 1e-9 s agreement the
# tests ask, for one or two extra interior-point iterations.
_CLARABEL_TOL = 1e-12


class AlarmMode(enum.Enum):
    """Which alarm rule to evaluate.

    PAPER: eqs. (46)-(51), `0 < lambda_max <= lambda_alarm, 0 < mu_max <= mu_alarm`.
    TIME_CONSISTENT: the straight-line extrapolations of both bodies (the constraint
        `lambda = mu = t`) overlap in the future (`t_exit > 0`) and start to by the
        horizon: `max(t_enter, 0) <= min(lambda_alarm, mu_alarm)`.
    """

    PAPER = "paper"
    TIME_CONSISTENT = "time_consistent"


class LpStatus(enum.Enum):
    """Outcome of the alarm's linear programs (the closed form is classified alike).

    OPTIMAL: every requested maximum/minimum is finite.
    INFEASIBLE: the feasible set is empty (the swept strips miss each other).
    UNBOUNDED: the set is nonempty and some requested extremum is infinite (parallel
        motion, a body at rest, or zero relative velocity in time-consistent mode).
    """

    OPTIMAL = "optimal"
    INFEASIBLE = "infeasible"
    UNBOUNDED = "unbounded"


@dataclass(frozen=True, slots=True)
class SweptMaxima:
    """`lambda_max`, `mu_max` of (46)-(47) over `S` [s].

    `+inf` marks an unbounded maximum, `-inf` (both) an empty `S`. `status` is
    INFEASIBLE for an empty `S`, UNBOUNDED if either maximum is `+inf`, else OPTIMAL.
    """

    lambda_max: float
    mu_max: float
    status: LpStatus


@dataclass(frozen=True, slots=True)
class CollisionInterval:
    """`[t_enter, t_exit]` [s]: the times t at which `P_r + t V_r` meets `P_o + t V_o`.

    That is `min`/`max` of `lambda` over `S` with `lambda = mu`. Empty (INFEASIBLE):
    `t_enter = +inf`, `t_exit = -inf`. UNBOUNDED (zero relative velocity while
    overlapping): `t_enter = -inf`, `t_exit = +inf`.
    """

    t_enter: float
    t_exit: float
    status: LpStatus


@dataclass(frozen=True, slots=True)
class AlarmResult:
    """The alarm function's value for one robot/obstacle pair.

    Attributes:
        alarm: F_a in {0, 1}.
        mode: the rule that produced `alarm`.
        status: classification of the programs (see `LpStatus`).
        lambda_max: [s] PAPER: max lambda over S (+inf unbounded, -inf empty).
            TIME_CONSISTENT: max over S with lambda = mu, i.e. `t_exit`.
        mu_max: [s] PAPER: max mu over S. TIME_CONSISTENT: `t_exit` as well.
        time_to_collision: [s] TIME_CONSISTENT: `max(t_enter, 0)` if a future overlap
            exists (`t_exit > 0`), else `+inf`. PAPER: `nan` (not predicted).
        t_enter: [s] TIME_CONSISTENT: first overlap time (may be negative); PAPER: nan.
        t_exit: [s] TIME_CONSISTENT: last overlap time; PAPER: nan.
    """

    alarm: int
    mode: AlarmMode
    status: LpStatus
    lambda_max: float
    mu_max: float
    time_to_collision: float = math.nan
    t_enter: float = math.nan
    t_exit: float = math.nan


# ---------------------------------------------------------------------------
# Input checks (ValueError naming the field).


def _check_mode(mode) -> AlarmMode:
    if isinstance(mode, AlarmMode):
        return mode
    try:
        return AlarmMode(mode)
    except ValueError:
        names = [m.value for m in AlarmMode]
        raise ValueError(f"mode: unknown alarm mode {mode!r}; expected one of {names}")


def _check_horizon(value, name: str) -> float:
    return check_nonnegative(value, name, "horizon", "s")


def _check_velocity(v, name: str, dim: int) -> np.ndarray:
    return check_vector(v, name, dim, "velocity", "m/s")


def _velocity_2d(v, name: str) -> tuple[float, float]:
    """The fast path's check: two finite floats (ValueError naming `name`)."""
    try:
        vx, vy = v
        vx, vy = float(vx), float(vy)
    except (TypeError, ValueError):
        _check_velocity(v, name, 2)  # raises with the precise reason
        raise  # pragma: no cover  (unreachable: the check above raises)
    if not (math.isfinite(vx) and math.isfinite(vy)):
        raise ValueError(f"{name}: velocity must be finite [m/s], got {[vx, vy]}")
    return vx, vy


# ---------------------------------------------------------------------------
# The alarm rules, shared by the closed form and the LPs.


def _paper_alarm(
    maxima: SweptMaxima, lambda_alarm: float, mu_alarm: float
) -> AlarmResult:
    fires = (
        maxima.status is LpStatus.OPTIMAL
        and 0.0 < maxima.lambda_max <= lambda_alarm
        and 0.0 < maxima.mu_max <= mu_alarm
    )
    return AlarmResult(
        alarm=int(fires),
        mode=AlarmMode.PAPER,
        status=maxima.status,
        lambda_max=maxima.lambda_max,
        mu_max=maxima.mu_max,
    )


def _time_consistent_alarm(
    interval: CollisionInterval, lambda_alarm: float, mu_alarm: float
) -> AlarmResult:
    if interval.status is LpStatus.INFEASIBLE or not interval.t_exit > 0.0:
        ttc = math.inf
    else:
        ttc = max(interval.t_enter, 0.0)
    fires = ttc <= min(lambda_alarm, mu_alarm)
    return AlarmResult(
        alarm=int(fires),
        mode=AlarmMode.TIME_CONSISTENT,
        status=interval.status,
        lambda_max=interval.t_exit,
        mu_max=interval.t_exit,
        time_to_collision=ttc,
        t_enter=interval.t_enter,
        t_exit=interval.t_exit,
    )


# ---------------------------------------------------------------------------
# Closed form (2-D).


def _overlap_times(
    robot: ConvexPolygon, obstacle: ConvexPolygon, wx: float, wy: float
) -> tuple[float, float] | None:
    """`{t : t w in D}` as `(lo, hi)` (possibly infinite), or None if empty.

    `D = P_o (+) (-P_r) = {d : N d <= h}` [m] with edge normals N the rows of A_o
    and of -A_r (in 2-D the edge normals of a Minkowski sum are the union of the
    summands') and offsets the support values h_D(a) = h_{P_o}(a) + h_{P_r}(-a):
    `b_o - min_j A_o r_j` and `b_r - min_i A_r o_i`. `w` [m per unit of t]. This is
    the separating-axis test of `P_r + t w` against `P_o`. A gap of at most
    `_CONTACT_TOL` metres still counts as contact, so that exactly touching
    footprints (a measure-zero case) are not declared disjoint by rounding.
    """
    if robot.num_vertices * obstacle.num_vertices <= _SMALL_PAIRS:
        rows = _face_rows_python(robot, obstacle, wx, wy)
    else:
        rows = _face_rows_numpy(robot, obstacle, wx, wy)
    lo, hi = -math.inf, math.inf
    for gk, hk in rows:
        if gk > 0.0:
            v = hk / gk
            if v < hi:
                hi = v
        elif gk < 0.0:
            v = hk / gk
            if v > lo:
                lo = v
        elif hk < -_CONTACT_TOL:
            return None
    if lo > hi:
        # At the midpoint every row is violated by at most (lo - hi) |w| / 2 metres.
        if (lo - hi) * math.hypot(wx, wy) > 2.0 * _CONTACT_TOL:
            return None
        lo = hi = 0.5 * (lo + hi)
    return lo, hi


def _face_rows_python(robot, obstacle, wx, wy) -> list[tuple[float, float]]:
    """`(N_k . w, h_k)` for every row of `D`'s half-planes, in plain Python."""
    rows = []
    for polygon, other, sign in ((obstacle, robot, 1.0), (robot, obstacle, -1.0)):
        points = other.vertices.tolist()
        for (ax, ay), bk in zip(polygon.A.tolist(), polygon.b.tolist()):
            low = math.inf
            for x, y in points:
                p = ax * x + ay * y
                if p < low:
                    low = p
            rows.append((sign * (ax * wx + ay * wy), bk - low))
    return rows


def _face_rows_numpy(robot, obstacle, wx, wy) -> list[tuple[float, float]]:
    """`(N_k . w, h_k)` for every row of `D`'s half-planes, with numpy."""
    A_o, A_r = obstacle.A, robot.A
    h_o = obstacle.b - (A_o @ robot.vertices.T).min(axis=1)
    h_r = robot.b - (A_r @ obstacle.vertices.T).min(axis=1)
    w = np.array((wx, wy))
    g = (A_o @ w).tolist() + (-(A_r @ w)).tolist()
    return list(zip(g, h_o.tolist() + h_r.tolist()))


def swept_maxima(
    robot: ConvexPolygon, v_robot, obstacle: ConvexPolygon, v_obstacle
) -> SweptMaxima:
    """Closed-form `lambda_max`, `mu_max` [s] of (46)-(47) for 2-D polygons.

    Args:
        robot: robot footprint posed in the world now [m].
        v_robot: robot world velocity V_r, shape (2,) [m/s].
        obstacle: obstacle footprint posed in the world now [m].
        v_obstacle: obstacle world velocity V_o, shape (2,) [m/s].

    Returns the maxima over the (sign-unconstrained) set S, classified like the LP:
    non-parallel velocities always give OPTIMAL; parallel or zero ones give
    INFEASIBLE (both `-inf`) when the strips miss, else UNBOUNDED with `+inf` for each
    maximum that has no bound (a maximum stays finite only for the moving body when
    the other is at rest). Raises ValueError naming a non-finite velocity.
    """
    check_polygon(robot, "robot")
    check_polygon(obstacle, "obstacle")
    rx, ry = _velocity_2d(v_robot, "v_robot")
    ox, oy = _velocity_2d(v_obstacle, "v_obstacle")
    speed_r = math.hypot(rx, ry)
    speed_o = math.hypot(ox, oy)
    if speed_r < REST_SPEED:
        rx = ry = speed_r = 0.0
    if speed_o < REST_SPEED:
        ox = oy = speed_o = 0.0
    cross = rx * oy - ry * ox
    if abs(cross) > PARALLEL_SINE_TOL * speed_r * speed_o:
        # (lambda, mu) = M^{-1} d with M = [V_r, -V_o], det M = -cross; the rows of
        # M^{-1} are c_lambda = (-oy, ox) / det and c_mu = (-ry, rx) / det. Then
        # max c . d over D = max_i c . o_i - min_j c . r_j. Plain Python loops:
        # O(m_r + m_o) work, faster than numpy's per-call overhead up to ~20 vertices.
        inv_det = -1.0 / cross
        lx, ly, mx, my = -oy * inv_det, ox * inv_det, -ry * inv_det, rx * inv_det
        lam = mu = -math.inf
        for x, y in obstacle.vertices.tolist():
            p, q = lx * x + ly * y, mx * x + my * y
            if p > lam:
                lam = p
            if q > mu:
                mu = q
        lam_r = mu_r = math.inf
        for x, y in robot.vertices.tolist():
            p, q = lx * x + ly * y, mx * x + my * y
            if p < lam_r:
                lam_r = p
            if q < mu_r:
                mu_r = q
        return SweptMaxima(lam - lam_r, mu - mu_r, LpStatus.OPTIMAL)
    if speed_r == 0.0 and speed_o == 0.0:
        if _overlap_times(robot, obstacle, 0.0, 0.0) is None:
            return SweptMaxima(-math.inf, -math.inf, LpStatus.INFEASIBLE)
        return SweptMaxima(math.inf, math.inf, LpStatus.UNBOUNDED)
    # Parallel: lambda V_r - mu V_o = (lambda a - mu b) u must be s u with s in I.
    if speed_r > 0.0:
        interval = _overlap_times(robot, obstacle, rx / speed_r, ry / speed_r)
    else:
        interval = _overlap_times(robot, obstacle, ox / speed_o, oy / speed_o)
    if interval is None:
        return SweptMaxima(-math.inf, -math.inf, LpStatus.INFEASIBLE)
    lo, hi = interval
    lambda_max = mu_max = math.inf
    if speed_o == 0.0:  # obstacle at rest: lambda in I / a with a = |V_r| > 0
        lambda_max = hi / speed_r
    elif speed_r == 0.0:  # robot at rest: mu = -s / b, u = V_o / |V_o| so b = |V_o|
        mu_max = -lo / speed_o
    return SweptMaxima(lambda_max, mu_max, LpStatus.UNBOUNDED)


def collision_interval(
    robot: ConvexPolygon, v_robot, obstacle: ConvexPolygon, v_obstacle
) -> CollisionInterval:
    """Closed-form `[t_enter, t_exit]` [s] over which `P_r + t V_r` meets `P_o + t V_o`.

    Args as in `swept_maxima` (2-D polygons [m], velocities [m/s]). `t` ranges over
    all reals, so `t_enter < 0` means the bodies already overlapped in the past
    extrapolation. This is the max/min of `lambda` over `S` with `lambda = mu`.
    """
    check_polygon(robot, "robot")
    check_polygon(obstacle, "obstacle")
    rx, ry = _velocity_2d(v_robot, "v_robot")
    ox, oy = _velocity_2d(v_obstacle, "v_obstacle")
    interval = _overlap_times(robot, obstacle, rx - ox, ry - oy)
    if interval is None:
        return CollisionInterval(math.inf, -math.inf, LpStatus.INFEASIBLE)
    lo, hi = interval
    if math.isinf(lo) or math.isinf(hi):
        return CollisionInterval(lo, hi, LpStatus.UNBOUNDED)
    return CollisionInterval(lo, hi, LpStatus.OPTIMAL)


def alarm(
    robot: ConvexPolygon,
    v_robot,
    obstacle: ConvexPolygon,
    v_obstacle,
    *,
    lambda_alarm: float,
    mu_alarm: float,
    mode: AlarmMode | str = AlarmMode.PAPER,
) -> AlarmResult:
    """The alarm function F_a ((48)-(51)) by the closed form, for one obstacle.

    Args:
        robot: robot footprint posed in the world now [m].
        v_robot: robot world velocity, shape (2,) [m/s].
        obstacle: obstacle footprint posed in the world now [m].
        v_obstacle: obstacle world velocity, shape (2,) [m/s].
        lambda_alarm: robot horizon [s], >= 0 (`inf` allowed: no horizon).
        mu_alarm: obstacle horizon [s], >= 0. TIME_CONSISTENT uses
            `min(lambda_alarm, mu_alarm)` as its horizon.
        mode: `AlarmMode.PAPER` / "paper" or `AlarmMode.TIME_CONSISTENT` /
            "time_consistent".

    Raises ValueError naming the field for a non-finite velocity, a negative or NaN
    horizon or an unknown mode.
    """
    mode = _check_mode(mode)
    lambda_alarm = _check_horizon(lambda_alarm, "lambda_alarm")
    mu_alarm = _check_horizon(mu_alarm, "mu_alarm")
    if mode is AlarmMode.PAPER:
        return _paper_alarm(
            swept_maxima(robot, v_robot, obstacle, v_obstacle), lambda_alarm, mu_alarm
        )
    return _time_consistent_alarm(
        collision_interval(robot, v_robot, obstacle, v_obstacle), lambda_alarm, mu_alarm
    )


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


def alarms(
    robot: ConvexPolygon,
    v_robot,
    obstacles: Sequence[tuple[ConvexPolygon, object]],
    *,
    lambda_alarm: float,
    mu_alarm: float,
    mode: AlarmMode | str = AlarmMode.PAPER,
    lp: AlarmLp | None = None,
) -> list[AlarmResult]:
    """F_a for one robot against each of several obstacles, one result per obstacle.

    Args:
        robot: robot footprint posed in the world now [m].
        v_robot: robot world velocity, shape (2,) [m/s].
        obstacles: sequence of `(polygon [m], velocity (2,) [m/s])` pairs.
        lambda_alarm, mu_alarm, mode: as in `alarm`.
        lp: if given, evaluate with this `AlarmLp` (every obstacle must have its
            `num_obstacle_faces`); by default the closed form.

    Returns results in the order of `obstacles`. Errors name the obstacle index.
    """
    mode = _check_mode(mode)
    lambda_alarm = _check_horizon(lambda_alarm, "lambda_alarm")
    mu_alarm = _check_horizon(mu_alarm, "mu_alarm")
    check_polygon(robot, "robot")
    _velocity_2d(v_robot, "v_robot")
    evaluate = alarm if lp is None else lp.alarm
    results = []
    for i, item in enumerate(obstacles):
        try:
            polygon, velocity = item
        except (TypeError, ValueError):
            raise ValueError(
                f"obstacles[{i}]: expected a (ConvexPolygon, velocity) pair"
            )
        try:
            results.append(
                evaluate(
                    robot,
                    v_robot,
                    polygon,
                    velocity,
                    lambda_alarm=lambda_alarm,
                    mu_alarm=mu_alarm,
                    mode=mode,
                )
            )
        except (ValueError, TypeError) as error:
            raise type(error)(f"obstacles[{i}]: {error}") from error
    return results
