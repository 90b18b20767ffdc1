"""Robot-obstacle distance d(s, t) and its derivatives ((27)-(30)).

Equations: docs/equations.md 2.4.

The distance between the robot footprint `A_r x <= b_r` and an obstacle
`A_o y <= b_o` (both `ConvexPolygon`s already posed in the world frame) is

    d = min ||x - y||_alpha  s.t.  A_r x <= b_r,  A_o y <= b_o          (30)

Two implementations are kept and tested against each other:

* `DistanceProgram`: the reference, a pydrake `MathematicalProgram` (a QP for
  `alpha = 2`, an LP for `alpha = 1` or `inf`), built once and updated per call.
* `polygon_distance`: the closed-form 2-D fast path for the control loop
  (Euclidean norm only), via the separating-axis test on the Minkowski
  difference `R - O` and a handful of vertex-edge distances. It also gives the
  signed distance (minus the penetration depth) of overlapping polygons.

`distance_derivatives` evaluates the exact derivatives of docs/equations.md 2.4 from the
witness points; `numerical_distance_derivatives` is the paper's reading
(central differences of a user-given d(s, t)).

Units: lengths in metres, times in seconds, angles in radians.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from pydrake.solvers import (
    ClarabelSolver,
    MathematicalProgram,
    SolverInterface,
    SolverOptions,
)

from pfs_drake.model.geometry import ConvexPolygon
from pfs_drake.validation import check_polygon

__all__ = [
    "DistanceResult",
    "DistanceDerivatives",
    "DistanceProgram",
    "polygon_distance",
    "distance_derivatives",
    "numerical_distance_derivatives",
    "parse_norm",
]

# From this many (robot vertex, obstacle vertex) pairs on, the separating-axis
# products are done with numpy; below it plain Python floats are faster.
# Measured with analysis/bench_distance.py (median, us): Python 3.0 / 5.6 /
# 9.0 against numpy 6.1 / 6.1 / 7.0 for 4x4 / 6x6 / 8x8 vertices; numpy's
# cost is mostly the fixed overhead of ~8 small array operations.
_NUMPY_SAT_MIN_PAIRS = 49

# Clarabel tolerances used by DistanceProgram by default. Its defaults (1e-8)
# leave ~1e-8 m errors in the distance; at 1e-12 it still converges in ~10
# iterations on these 4- or 5-variable programs and the LP distances agree
# with HiGHS to ~1e-11 m. (For the QP see `polish` in DistanceProgram.)
_CLARABEL_TOLERANCES = {
    "tol_gap_abs": 1e-12,
    "tol_gap_rel": 1e-12,
    "tol_feas": 1e-12,
    "tol_ktratio": 1e-10,
}


def parse_norm(norm) -> float:
    """The norm `alpha` of (30) as 1.0, 2.0 or math.inf.

    Accepts 1, 2, math.inf / np.inf, or the strings "1", "2", "inf".
    Raises ValueError for anything else.
    """
    if isinstance(norm, str):
        table = {"1": 1.0, "2": 2.0, "inf": math.inf, "infinity": math.inf}
        key = norm.strip().lower()
        if key in table:
            return table[key]
    elif isinstance(norm, (int, float, np.integer, np.floating)) and not isinstance(
        norm, bool
    ):
        value = float(norm)
        if value in (1.0, 2.0, math.inf):
            return value
    raise ValueError(f"unknown norm {norm!r}: expected 1, 2 or inf")


@dataclass(frozen=True, slots=True)
class DistanceResult:
    """Distance between a robot and an obstacle polygon, with its witnesses.

    Attributes:
        distance: d of (30), >= 0 [m]; 0 when the polygons overlap.
        x_star: (2,) optimal point of the robot [m].
        y_star: (2,) optimal point of the obstacle [m].
        normal: (2,) a (sub)gradient n of the norm at `x_star - y_star`; it points
            from the obstacle towards the robot, so moving the robot along
            `normal` increases the distance. Unit length for the 2-norm when
            the polygons are apart. For overlapping polygons the fast path gives
            the unit gradient of `signed_distance` (the direction of least
            penetration) and the program gives 0 (a subgradient of the norm at 0).
        norm: alpha of (30): 1.0, 2.0 or math.inf.
        signed_distance: `distance` when apart, minus the penetration depth
            (smallest translation separating the polygons) when they overlap
            [m]; `x_star - y_star = signed_distance * normal`. None when not
            computed (DistanceProgram).
        feature: the witness features as `(robot_feature, obstacle_feature)`,
            each `("vertex", k)` or `("edge", k)` (edge k runs from vertex k to
            vertex k+1); None when not computed (DistanceProgram). The distance
            is smooth in the poses while the feature pair stays the same.
    """

    distance: float
    x_star: np.ndarray
    y_star: np.ndarray
    normal: np.ndarray
    norm: float = 2.0
    signed_distance: float | None = None
    feature: tuple | None = None


@dataclass(frozen=True, slots=True)
class DistanceDerivatives:
    """Partial derivatives of d(s, t).

    Attributes:
        dd_ds: dd/ds, distance change per metre of arc length [m/m].
        dd_dt: dd/dt at fixed s, from the obstacle's motion [m/s].
    """

    dd_ds: float
    dd_dt: float


# --------------------------------------------------------------------------
# Reference: the MathematicalProgram (30).
# --------------------------------------------------------------------------


class DistanceProgram:
    """The program (30) for a robot with `num_robot_faces` half-planes and an
    obstacle with `num_obstacle_faces` half-planes, built once.

    `norm` 2 gives the QP `min |x - y|^2`; 1 and inf give LPs in epigraph form
    (`min sum(e)`, `-e <= x - y <= e`; `min e`, `-e <= x_i - y_i <= e`). Each
    call to `Solve` only replaces the coefficients of the two kept polygon
    constraints (`UpdateCoefficients`), so the same object serves every tick.

    Solver: ClarabelSolver for all three norms, chosen explicitly. It is an
    interior-point method that solves QPs and LPs alike to tight tolerances
    (set to 1e-12 here) and returns the dual values used for the LP
    subgradient. OSQP (ADMM, first order) was not chosen: its default accuracy
    (~1e-3 relative) is far from what a reference for the closed form needs.
    Another `SolverInterface` may be passed (e.g. `OsqpSolver()` for the QP).

    Args:
        num_robot_faces: number of half-planes (= vertices) of the robot.
        num_obstacle_faces: number of half-planes of the obstacle.
        norm: 1, 2 or inf (see `parse_norm`).
        solver: the solver to use; default `ClarabelSolver()`.
        solver_options: replaces the default (tight Clarabel) options.
        polish: for the QP, refine the solver's answer on its active set (see
            `_polish`). An interior-point QP solution is accurate in the cost
            d^2, so near contact its d is only good to ~tol / (2 d): at
            d = 1e-6 m Clarabel's d is off by ~2e-7 m even at tolerance 1e-12,
            and tighter tolerances make it worse (the solver stalls). After
            polishing the program agrees with the fast path to ~4e-12 m for
            polygons apart (sliver vertices are the worst); overlapping pairs
            keep the solver's ~3e-11 m, as there is no active set to polish.
    """

    def __init__(
        self,
        num_robot_faces: int,
        num_obstacle_faces: int,
        norm=2,
        *,
        solver: SolverInterface | None = None,
        solver_options: SolverOptions | None = None,
        polish: bool = True,
    ):
        for name, value in (
            ("num_robot_faces", num_robot_faces),
            ("num_obstacle_faces", num_obstacle_faces),
        ):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                raise ValueError(f"{name} must be an integer, got {value!r}")
            if value < 3:
                raise ValueError(f"{name} must be >= 3 (a polygon), got {value}")
        self._norm = parse_norm(norm)
        self._num_robot_faces = int(num_robot_faces)
        self._num_obstacle_faces = int(num_obstacle_faces)
        self._solver = ClarabelSolver() if solver is None else solver
        if not self._solver.available():
            raise ValueError(f"solver {self._solver.solver_id().name()} not available")
        if solver_options is None:
            solver_options = SolverOptions()
            for key, value in _CLARABEL_TOLERANCES.items():
                solver_options.SetOption(ClarabelSolver.id(), key, value)
        self._options = solver_options
        self._polish_enabled = bool(polish)

        prog = MathematicalProgram()
        self._x = prog.NewContinuousVariables(2, "x")  # robot point [m]
        self._y = prog.NewContinuousVariables(2, "y")  # obstacle point [m]
        xy = np.concatenate([self._x, self._y])
        eye = np.eye(2)
        if self._norm == 2.0:
            # |x - y|^2 = 1/2 [x; y]^T Q [x; y].
            Q = 2.0 * np.block([[eye, -eye], [-eye, eye]])
            prog.AddQuadraticCost(Q, np.zeros(4), xy, is_convex=True)
        elif self._norm == 1.0:
            e = prog.NewContinuousVariables(2, "e")  # |x_i - y_i| bounds [m]
            prog.AddLinearCost(np.ones(2), 0.0, e)
            D = np.hstack([eye, -eye])
            prog.AddLinearConstraint(
                np.block([[D, -eye], [-D, -eye]]),
                np.full(4, -np.inf),
                np.zeros(4),
                np.concatenate([xy, e]),
            )
        else:
            e = prog.NewContinuousVariables(1, "e")  # max_i |x_i - y_i| [m]
            prog.AddLinearCost(np.ones(1), 0.0, e)
            D = np.hstack([eye, -eye])
            ones = np.ones((2, 1))
            prog.AddLinearConstraint(
                np.block([[D, -ones], [-D, -ones]]),
                np.full(4, -np.inf),
                np.zeros(4),
                np.concatenate([xy, e]),
            )
        # Placeholder coefficients (regular polygons about the origin);
        # every Solve overwrites them.
        self._robot_constraint = prog.AddLinearConstraint(
            *_regular_half_planes(self._num_robot_faces), self._x
        )
        self._obstacle_constraint = prog.AddLinearConstraint(
            *_regular_half_planes(self._num_obstacle_faces), self._y
        )
        self._robot_constraint.evaluator().set_description("robot A_r x <= b_r")
        self._obstacle_constraint.evaluator().set_description("obstacle A_o y <= b_o")
        self._prog = prog

    @property
    def norm(self) -> float:
        """alpha of (30): 1.0, 2.0 or math.inf."""
        return self._norm

    @property
    def prog(self) -> MathematicalProgram:
        """The underlying program (for inspection; do not add to it)."""
        return self._prog

    def Solve(self, robot: ConvexPolygon, obstacle: ConvexPolygon) -> DistanceResult:
        """d of (30) between the posed `robot` and `obstacle` [m].

        Raises ValueError for a non-polygon or a polygon whose number of
        half-planes differs from the constructor's, and RuntimeError (with the
        solver's name and SolutionResult) when the solver fails.
        """
        check_polygon(robot, "robot")
        check_polygon(obstacle, "obstacle")
        for name, polygon, expected in (
            ("robot", robot, self._num_robot_faces),
            ("obstacle", obstacle, self._num_obstacle_faces),
        ):
            if len(polygon.b) != expected:
                raise ValueError(
                    f"{name} has {len(polygon.b)} half-planes but this "
                    f"DistanceProgram was built for {expected}"
                )
            if not (np.all(np.isfinite(polygon.A)) and np.all(np.isfinite(polygon.b))):
                raise ValueError(f"{name} half-planes must be finite")
        self._robot_constraint.evaluator().UpdateCoefficients(
            new_A=robot.A, new_lb=np.full(len(robot.b), -np.inf), new_ub=robot.b
        )
        self._obstacle_constraint.evaluator().UpdateCoefficients(
            new_A=obstacle.A,
            new_lb=np.full(len(obstacle.b), -np.inf),
            new_ub=obstacle.b,
        )
        result = self._solver.Solve(self._prog, None, self._options)
        if not result.is_success():
            raise RuntimeError(
                f"DistanceProgram (norm {self._norm}): solver "
                f"{result.get_solver_id().name()} failed with "
                f"{result.get_solution_result()}"
            )
        x_star = result.GetSolution(self._x)
        y_star = result.GetSolution(self._y)
        z = x_star - y_star
        if self._norm == 2.0:
            if self._polish_enabled:
                x_star, y_star = _polish(robot, obstacle, x_star, y_star)
                z = x_star - y_star
            distance = float(np.linalg.norm(z))
            # Below 1e-9 m the direction of z is solver noise; 0 is the
            # subgradient of the norm at 0.
            normal = z / distance if distance > 1e-9 else np.zeros(2)
        else:
            distance = float(np.abs(z).sum() if self._norm == 1.0 else np.abs(z).max())
            # KKT of the LP: n = A_o^T mu_o with mu_o >= 0 the multipliers of
            # the obstacle's half-planes. Drake reports the dual of an active
            # upper bound as <= 0 (d cost / d ub), hence the sign. This n is
            # the subgradient certified by the optimum (x* minimises n.x over
            # the robot, y* maximises n.y over the obstacle), which is the one
            # the envelope-theorem derivatives need.
            mu = -result.GetDualSolution(self._obstacle_constraint)
            normal = obstacle.A.T @ mu
        return DistanceResult(
            distance=distance,
            x_star=x_star,
            y_star=y_star,
            normal=normal,
            norm=self._norm,
        )


# Half-planes with slack below this (m) at the interior-point solution are
# candidates for the active set. Clarabel's witnesses are off by <= ~1e-6 m
# in the worst (touching) case measured, so 1e-5 m cannot miss an active
# constraint; a spurious candidate is harmless (see `_polish`).
_ACTIVE_SLACK = 1e-5
# A polished point may violate a half-plane by rounding only [m].
_FEASIBILITY_TOL = 1e-11
# Multipliers (units of m, ~2 d) down to this are treated as >= 0.
_MULTIPLIER_TOL = 1e-9


def _face_choices(active: np.ndarray) -> list[np.ndarray]:
    """Each single near-active half-plane and each pair of them."""
    choices = [active[[k]] for k in range(len(active))]
    choices += [
        active[[k, m]] for k in range(len(active)) for m in range(k + 1, len(active))
    ]
    return choices or [active]


def _polish(robot, obstacle, x_hat, y_hat):
    """Active-set refinement of an approximate solution of min |x - y|^2.

    For every choice of near-active half-planes S_r, S_o, solve the KKT
    system of min |x - y|^2 s.t. A_r[S_r] x = b_r[S_r], A_o[S_o] y = b_o[S_o]
    (least-norm step from (x_hat, y_hat), which also handles parallel edges).
    A candidate that is feasible for all half-planes and has multipliers >= 0
    satisfies the full KKT conditions, so it is a global minimiser; the true
    active set is among the choices, so one candidate certifies whenever the
    active-slack threshold is large enough. Returns the certified candidate of
    least cost, or (x_hat, y_hat) unchanged if none certifies.
    """
    act_r = np.flatnonzero(robot.b - robot.A @ x_hat <= _ACTIVE_SLACK)
    act_o = np.flatnonzero(obstacle.b - obstacle.A @ y_hat <= _ACTIVE_SLACK)
    if len(act_r) == 0 and len(act_o) == 0:
        return x_hat, y_hat
    best = None
    eye = 2.0 * np.eye(2)
    u_hat_xy = np.concatenate([x_hat, y_hat])
    for Sr in _face_choices(act_r):
        for So in _face_choices(act_o):
            nr, no = len(Sr), len(So)
            Ar, Ao = robot.A[Sr], obstacle.A[So]
            K = np.zeros((4 + nr + no, 4 + nr + no))
            K[:4, :4] = np.block([[eye, -eye], [-eye, eye]])
            K[0:2, 4 : 4 + nr] = Ar.T
            K[2:4, 4 + nr :] = Ao.T
            K[4 : 4 + nr, 0:2] = Ar
            K[4 + nr :, 2:4] = Ao
            rhs = np.concatenate([np.zeros(4), robot.b[Sr], obstacle.b[So]])
            u_hat = np.concatenate([u_hat_xy, np.zeros(nr + no)])
            step = np.linalg.lstsq(K, rhs - K @ u_hat, rcond=None)[0]
            u = u_hat + step
            x, y, multipliers = u[0:2], u[2:4], u[4:]
            if (
                np.all(robot.A @ x - robot.b <= _FEASIBILITY_TOL)
                and np.all(obstacle.A @ y - obstacle.b <= _FEASIBILITY_TOL)
                and np.all(multipliers >= -_MULTIPLIER_TOL)
                and np.allclose(K @ u, rhs, rtol=0.0, atol=1e-12)
            ):
                cost = float(np.sum((x - y) ** 2))
                if best is None or cost < best[0]:
                    best = (cost, x, y)
    if best is None:
        return x_hat, y_hat
    return best[1], best[2]


def _regular_half_planes(n: int):
    angles = 2.0 * np.pi * np.arange(n) / n
    A = np.column_stack([np.cos(angles), np.sin(angles)])
    return A, np.full(n, -np.inf), np.ones(n)


# --------------------------------------------------------------------------
# Fast path: closed form in 2-D.
# --------------------------------------------------------------------------


def _sat_python(ra, rb, rv, oa, ob, ov):
    """Separating axes of R - O: max over edge normals of the gap.

    Returns (gap, side, i, j): side 0 means robot edge i with obstacle
    support vertex j (gap = min_j a_i . o_j - b_i), side 1 the same with
    the roles swapped. gap > 0 iff the polygons are apart.
    """
    best = -math.inf
    side = best_i = best_j = 0
    for i, (ax, ay) in enumerate(ra):
        m = math.inf
        mj = 0
        for j, (px, py) in enumerate(ov):
            v = ax * px + ay * py
            if v < m:
                m = v
                mj = j
        m -= rb[i]
        if m > best:
            best, side, best_i, best_j = m, 0, i, mj
    for i, (ax, ay) in enumerate(oa):
        m = math.inf
        mj = 0
        for j, (px, py) in enumerate(rv):
            v = ax * px + ay * py
            if v < m:
                m = v
                mj = j
        m -= ob[i]
        if m > best:
            best, side, best_i, best_j = m, 1, i, mj
    return best, side, best_i, best_j


def _sat_numpy(robot: ConvexPolygon, obstacle: ConvexPolygon):
    """`_sat_python` vectorized, for polygons with many vertices."""
    nr = len(robot.b)
    Sr = robot.A @ obstacle.vertices.T  # (n_r, n_o): a_i . o_j
    So = obstacle.A @ robot.vertices.T  # (n_o, n_r): a_j . r_i
    jr = Sr.argmin(axis=1)
    jo = So.argmin(axis=1)
    gaps = np.concatenate(
        [
            Sr[np.arange(nr), jr] - robot.b,
            So[np.arange(len(obstacle.b)), jo] - obstacle.b,
        ]
    )
    k = int(gaps.argmax())  # first maximum, as in _sat_python
    if k < nr:
        return float(gaps[k]), 0, k, int(jr[k])
    return float(gaps[k]), 1, k - nr, int(jo[k - nr])


def _point_segment(px, py, ax, ay, bx, by):
    """Squared distance from p to segment ab, closest point, and where it is:
    -1 at a, +1 at b, 0 inside."""
    ex = bx - ax
    ey = by - ay
    u = ((px - ax) * ex + (py - ay) * ey) / (ex * ex + ey * ey)
    if u <= 0.0:
        cx, cy, where = ax, ay, -1
    elif u >= 1.0:
        cx, cy, where = bx, by, 1
    else:
        cx, cy, where = ax + u * ex, ay + u * ey, 0
    dx = px - cx
    dy = py - cy
    return dx * dx + dy * dy, cx, cy, where


def _closest_pair(pv, i, qv, j):
    """Closest points of polygon P (vertices pv) and Q (vertices qv), given
    that the separating-axis maximum is P's edge i with Q's support vertex j.

    The Minkowski-difference edge of largest gap contains the point of
    P - Q closest to the origin (for convex polygons apart). That edge is
    P's edge i minus Q's support face in the direction -a_i: vertex j, or,
    when a Q edge is parallel to edge i, that edge (j-1 to j or j to j+1).
    The closest pair of two parallel segments is an endpoint of one against
    the other: if Q's edge projects inside P's edge, vertex j does; otherwise
    a vertex i or i+1 of P against Q's edge does. So the closest pair is
    among: Q's vertex j against P's edge i, and P's vertices i, i+1 against
    Q's edges j-1 and j. Each candidate is a true point pair, so the minimum
    over them is exact.

    Returns (d2, p_point, q_point, p_feature, q_feature).
    """
    n_p = len(pv)
    n_q = len(qv)
    i1 = (i + 1) % n_p
    ax, ay = pv[i]
    bx, by = pv[i1]
    qx, qy = qv[j]
    d2, cx, cy, where = _point_segment(qx, qy, ax, ay, bx, by)
    pf = ("edge", i) if where == 0 else ("vertex", i if where < 0 else i1)
    best = (d2, (cx, cy), (qx, qy), pf, ("vertex", j))
    for e0 in ((j - 1) % n_q, j):
        e1 = (e0 + 1) % n_q
        ex0, ey0 = qv[e0]
        ex1, ey1 = qv[e1]
        for k in (i, i1):
            px, py = pv[k]
            d2, cx, cy, where = _point_segment(px, py, ex0, ey0, ex1, ey1)
            if d2 < best[0]:
                qf = ("edge", e0) if where == 0 else ("vertex", e0 if where < 0 else e1)
                best = (d2, (px, py), (cx, cy), ("vertex", k), qf)
    return best


def polygon_distance(robot: ConvexPolygon, obstacle: ConvexPolygon) -> DistanceResult:
    """Exact Euclidean distance (30), alpha = 2, between two posed polygons [m].

    Closed form: the separating-axis test over all edge normals of both
    polygons (the edges of the Minkowski difference R - O) gives the gap
    along the best axis; if it is positive the closest points are found
    among a few vertex-edge pairs next to that axis (see `_closest_pair`),
    otherwise the polygons overlap, `distance` is 0 and `signed_distance` is
    the best gap (minus the penetration depth). Cost ~10 us for two
    quadrilaterals (analysis/bench_distance.py).

    Returns a DistanceResult with x_star on the robot, y_star on the obstacle,
    the unit normal from obstacle to robot, the signed distance and the
    witness features. For overlapping polygons y_star (or x_star) is the
    deepest vertex and the other witness lies on the supporting line of the
    penetrated edge. Raises ValueError for non-polygons or non-finite poses.
    """
    d, signed, xx, xy, yx, yy, nx, ny, rf, of = polygon_distance_floats(robot, obstacle)
    return DistanceResult(
        distance=d,
        x_star=np.array((xx, xy)),
        y_star=np.array((yx, yy)),
        normal=np.array((nx, ny)),
        norm=2.0,
        signed_distance=signed,
        feature=(rf, of),
    )


def polygon_distance_floats(robot, obstacle, check: bool = True) -> tuple:
    """`polygon_distance` as plain floats for per-tick callers (the alarm
    classifier; `check=False`: no type checks of polygons it posed itself):
    (distance, signed_distance, x*_x, x*_y, y*_x, y*_y, n_x, n_y,
    robot_feature, obstacle_feature) [m, -], the `DistanceResult`'s floats."""
    if check:
        check_polygon(robot, "robot")
        check_polygon(obstacle, "obstacle")
    rv = robot.vertices.tolist()
    ov = obstacle.vertices.tolist()
    if len(rv) * len(ov) >= _NUMPY_SAT_MIN_PAIRS:
        gap, side, i, j = _sat_numpy(robot, obstacle)
    else:
        gap, side, i, j = _sat_python(
            robot.A.tolist(), robot.b.tolist(), rv,
            obstacle.A.tolist(), obstacle.b.tolist(), ov,
        )  # fmt: skip
    if not math.isfinite(gap):
        raise ValueError("robot and obstacle polygons must have finite poses")

    if gap > 0.0:
        if side == 0:
            d2, (xx, xy), (yx, yy), rf, of = _closest_pair(rv, i, ov, j)
        else:
            d2, (yx, yy), (xx, xy), of, rf = _closest_pair(ov, i, rv, j)
        distance = math.sqrt(d2)
        nx = (xx - yx) / distance
        ny = (xy - yy) / distance
        signed = distance
    else:
        # Penetration: the axis of least overlap. Side 0: robot edge i is
        # crossed by obstacle vertex j; the normal from obstacle to robot is
        # -a_i and x* is y* moved by the depth onto the edge's line.
        if side == 0:
            ax, ay = robot.A[i].tolist()
            yx, yy = ov[j]
            nx, ny = -ax, -ay
            xx, xy = yx + gap * nx, yy + gap * ny
            rf, of = ("edge", i), ("vertex", j)
        else:
            ax, ay = obstacle.A[i].tolist()
            xx, xy = rv[j]
            nx, ny = ax, ay
            yx, yy = xx - gap * nx, xy - gap * ny
            rf, of = ("vertex", j), ("edge", i)
        distance = 0.0
        signed = gap
    return distance, signed, xx, xy, yx, yy, nx, ny, rf, of


# --------------------------------------------------------------------------
# Derivatives.
# --------------------------------------------------------------------------


def _xy(value, name: str) -> list:
    """A 2-vector as two Python floats; ValueError naming `name` otherwise."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    try:
        x, y = value
        return [float(x), float(y)]
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a 2-vector, got {value!r}") from None


def distance_derivatives(
    result: DistanceResult,
    *,
    path_point,
    path_tangent,
    yaw_per_length: float,
    obstacle_velocity,
    obstacle_yaw_rate: float,
    obstacle_center,
) -> DistanceDerivatives:
    """Exact partial derivatives of d(s, t) from the witnesses (docs/equations.md 2.4).

        dd/ds = n . ( t(s) + f(s) k x (x* - r(s)) )
        dd/dt = - n . ( v_o + omega_o k x (y* - c_o) )

    with `k x w = [-w_y, w_x]`, for a robot moving rigidly along the path and an
    obstacle translating and rotating about `c_o`. They hold wherever d is
    differentiable (a fixed witness feature pair and d > 0); for overlapping
    polygons from `polygon_distance` they are the derivatives of the signed
    distance.

    Args:
        result: a DistanceResult (its x_star, y_star, normal are used).
        path_point: r(s), (2,) the robot's reference point on the path [m],
            about which the body turns.
        path_tangent: t(s) = r'(s), (2,) unit tangent [-].
        yaw_per_length: f(s) = theta'(s), body yaw per metre of path [rad/m].
        obstacle_velocity: v_o, (2,) velocity of the obstacle's centre [m/s].
        obstacle_yaw_rate: omega_o [rad/s].
        obstacle_center: c_o, (2,) the obstacle's centre of rotation [m].
    """
    # Plain floats: numpy scalar arithmetic would triple the cost of this call.
    nx, ny = _xy(result.normal, "normal")
    xx, xy = _xy(result.x_star, "x_star")
    yx, yy = _xy(result.y_star, "y_star")
    rx, ry = _xy(path_point, "path_point")
    tx, ty = _xy(path_tangent, "path_tangent")
    vx, vy = _xy(obstacle_velocity, "obstacle_velocity")
    cx, cy = _xy(obstacle_center, "obstacle_center")
    dd_ds, dd_dt = distance_derivatives_floats(
        nx, ny, xx, xy, yx, yy, rx, ry, tx, ty, float(yaw_per_length),
        vx, vy, float(obstacle_yaw_rate), cx, cy,
    )  # fmt: skip
    return DistanceDerivatives(dd_ds=dd_ds, dd_dt=dd_dt)


def distance_derivatives_floats(
    nx, ny, xx, xy, yx, yy, rx, ry, tx, ty, f, vx, vy, w, cx, cy
) -> tuple[float, float]:
    """`distance_derivatives` on Python floats (per-tick callers hold them):
    (dd/ds [-], dd/dt [m/s]) from the normal n, the witnesses x*, y* [m],
    r(s) [m], t(s), f(s) [rad/m], v_o [m/s], omega_o [rad/s] and c_o [m]
    (the same operations, so the same floats); ValueError if not finite."""
    # k x (x* - r) = [-(x*_y - r_y), x*_x - r_x]
    dd_ds = nx * (tx - f * (xy - ry)) + ny * (ty + f * (xx - rx))
    dd_dt = -(nx * (vx - w * (yy - cy)) + ny * (vy + w * (yx - cx)))
    if not (math.isfinite(dd_ds) and math.isfinite(dd_dt)):
        raise ValueError("distance_derivatives: non-finite input")
    return dd_ds, dd_dt


def numerical_distance_derivatives(
    distance: Callable[[float, float], float],
    s: float,
    t: float,
    *,
    step_s: float = 1e-4,
    step_t: float = 1e-4,
) -> DistanceDerivatives:
    """The paper's reading: central differences of a user-given d(s, t).

        dd/ds ~ (d(s + h_s, t) - d(s - h_s, t)) / (2 h_s), likewise in t.

    Args:
        distance: callable d(s [m], t [s]) -> distance [m].
        s: arc length [m]; t: time [s].
        step_s: h_s [m]; step_t: h_t [s]; both finite and > 0. The error is
            O(h^2) where d is smooth, and O(1) across a change of witness
            feature (the kinks the paper smoothed).
    """
    for name, h in (("step_s", step_s), ("step_t", step_t)):
        is_number = isinstance(h, (int, float, np.floating)) and not isinstance(h, bool)
        if not (is_number and math.isfinite(h) and h > 0):
            raise ValueError(f"{name} must be a finite positive number, got {h!r}")
    if not callable(distance):
        raise ValueError("distance must be a callable d(s, t)")
    dd_ds = (float(distance(s + step_s, t)) - float(distance(s - step_s, t))) / (
        2.0 * step_s
    )
    dd_dt = (float(distance(s, t + step_t)) - float(distance(s, t - step_t))) / (
        2.0 * step_t
    )
    return DistanceDerivatives(dd_ds=dd_ds, dd_dt=dd_dt)
