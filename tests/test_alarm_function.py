"""Tests for pfs_drake.prediction.alarm_function: the alarm function, 3.1 (39)-(51).

Oracles: hand-computed cases (unit squares and cubes on crossing lines), the LP
(`AlarmLp`, Clp and Clarabel) against the closed form on seeded random cases
including parallel and zero velocities, a brute-force sampling of (x, lambda, mu)
for the paper's maxima, and shapely's exact intersection predicate on a time grid
for the time-consistent interval.
"""

import math

import numpy as np
import pytest
import shapely
from pydrake.solvers import MathematicalProgramResult, SolutionResult
from scipy.spatial import ConvexHull

from pfs_drake.model.geometry import ConvexPolygon
from pfs_drake.prediction import alarm_closed_form
from pfs_drake.prediction.alarm_function import (
    AlarmLp,
    AlarmMode,
    AlarmResult,
    LpStatus,
    alarm,
    alarms,
    collision_interval,
    swept_maxima,
)

SOLVERS = ["clp", "clarabel"]

# LP vs closed form, seconds. The closed form is exact to rounding; Clp returns a
# vertex of S (exact to rounding of a 4x4 solve) and Clarabel runs to 1e-12 gaps, so
# both land within ~2e-11 s (measured: 8e-13 Clp, 2e-11 Clarabel) for the times of
# at most ~2e2 s that the random cases produce; 1e-9 s leaves a 50x margin.
AGREEMENT_TOL = 1e-9


@pytest.fixture
def rng():
    return np.random.default_rng(20240611)


@pytest.fixture(scope="module")
def lps():
    """One AlarmLp per (solver, m_r, m_o), built lazily and reused (as per tick)."""
    cache = {}

    def get(solver, m_r, m_o, dim=2):
        key = (solver, m_r, m_o, dim)
        if key not in cache:
            cache[key] = AlarmLp(m_r, m_o, dim=dim, solver=solver)
        return cache[key]

    return get


def unit_square(center=(0.0, 0.0)):
    return ConvexPolygon.from_box(1.0, 1.0).posed(0.0, center)


def random_polygon(rng, center, size, regular=False):
    """A random convex polygon about `center` [m] of radius ~`size` [m].

    regular=False: hull of 4-9 uniform points (3-9 vertices, any shape, possibly
    sharp corners).
    regular=True: a jittered regular 4-7-gon (interior angles stay near the
    regular ones; used by the sampling oracle, whose resolution argument needs
    corners that are not needle-sharp).
    """
    if regular:
        n = int(rng.integers(4, 8))
        angles = (np.arange(n) + rng.uniform(-0.15, 0.15, n)) * 2 * np.pi / n
        radii = size * rng.uniform(0.9, 1.1, n)
        points = np.column_stack([radii * np.cos(angles), radii * np.sin(angles)])
        points = points[ConvexHull(points).vertices]
    else:
        points = rng.uniform(-size, size, (int(rng.integers(4, 10)), 2))
        points = points[ConvexHull(points).vertices]
    yaw = rng.uniform(-np.pi, np.pi)
    return ConvexPolygon.from_vertices(points).posed(yaw, center)


def sine(v, w):
    """Sine of the angle from v to w."""
    return (v[0] * w[1] - v[1] * w[0]) / (np.linalg.norm(v) * np.linalg.norm(w))


def random_velocity(rng, speed_range=(0.3, 2.0)):
    angle = rng.uniform(-np.pi, np.pi)
    return rng.uniform(*speed_range) * np.array([np.cos(angle), np.sin(angle)])


def velocity_pairs(rng, kind):
    """(V_r, V_o) [m/s] of a given kind; parallel pairs are exactly parallel."""
    v = random_velocity(rng)
    if kind == "general":
        while True:
            w = random_velocity(rng)
            # Sine of the angle >= 0.05 keeps |maxima| below ~2e2 s (AGREEMENT_TOL).
            if abs(sine(v, w)) >= 0.05:
                return v, w
    if kind == "parallel":
        # Powers of two scale exactly, so V_r x V_o is exactly 0.
        return v, float(rng.choice([-2.0, -1.0, -0.5, 0.5, 2.0])) * v
    if kind == "same_velocity":
        return v, v.copy()
    if kind == "robot_at_rest":
        return np.zeros(2), v
    if kind == "obstacle_at_rest":
        return v, np.zeros(2)
    if kind == "both_at_rest":
        return np.zeros(2), np.zeros(2)
    raise AssertionError(kind)


# ---------------------------------------------------------------------------
# Hand-checkable cases.
#
# Robot: unit square at the origin moving +x at 1 m/s. Obstacle: unit square at
# (3, -2) moving +y at 1 m/s. Strips |y| <= 1/2 and |x - 3| <= 1/2 meet in the square
# [2.5, 3.5] x [-0.5, 0.5]. The robot covers x in [lambda - 1/2, lambda + 1/2], so it
# last touches that square at lambda = 4 s; the obstacle covers y in
# [mu - 2.5, mu - 1.5] and last touches it at mu = 3 s. Time-consistent: x-overlap
# for t in [2, 4], y-overlap for t in [1, 3], so the bodies overlap for t in [2, 3].


def _closed_form_or_lp(method, lps):
    if method == "closed_form":
        return swept_maxima, collision_interval, alarm

    lp = lps(method, 4, 4)

    def maxima(r, vr, o, vo):
        return lp.maxima(r.A, r.b, vr, o.A, o.b, vo)

    def interval(r, vr, o, vo):
        return lp.collision_interval(r.A, r.b, vr, o.A, o.b, vo)

    return maxima, interval, lp.alarm


METHODS = ["closed_form", *SOLVERS]


@pytest.mark.parametrize("method", METHODS)
def test_crossing_unit_squares(method, lps):
    maxima, interval, dut = _closed_form_or_lp(method, lps)
    robot, obstacle = unit_square(), unit_square((3.0, -2.0))
    vr, vo = np.array([1.0, 0.0]), np.array([0.0, 1.0])

    m = maxima(robot, vr, obstacle, vo)
    assert m.status is LpStatus.OPTIMAL
    np.testing.assert_allclose([m.lambda_max, m.mu_max], [4.0, 3.0], atol=1e-9)
    # Twice the robot speed halves its time to the shared square.
    m2 = maxima(robot, 2 * vr, obstacle, vo)
    np.testing.assert_allclose([m2.lambda_max, m2.mu_max], [2.0, 3.0], atol=1e-9)

    c = interval(robot, vr, obstacle, vo)
    assert c.status is LpStatus.OPTIMAL
    np.testing.assert_allclose([c.t_enter, c.t_exit], [2.0, 3.0], atol=1e-9)

    def fa(lambda_alarm, mu_alarm, mode="paper"):
        return dut(
            robot,
            vr,
            obstacle,
            vo,
            lambda_alarm=lambda_alarm,
            mu_alarm=mu_alarm,
            mode=mode,
        )

    assert fa(5.0, 5.0).alarm == 1
    assert fa(3.9, 5.0).alarm == 0  # lambda_max = 4 beyond the robot's horizon
    assert fa(5.0, 2.9).alarm == 0  # mu_max = 3 beyond the obstacle's horizon
    tc = fa(5.0, 5.0, "time_consistent")
    assert tc.alarm == 1 and tc.mode is AlarmMode.TIME_CONSISTENT
    np.testing.assert_allclose(tc.time_to_collision, 2.0, atol=1e-9)
    np.testing.assert_allclose([tc.lambda_max, tc.mu_max], [3.0, 3.0], atol=1e-9)
    assert fa(2.1, 5.0, AlarmMode.TIME_CONSISTENT).alarm == 1
    assert fa(5.0, 1.9, AlarmMode.TIME_CONSISTENT).alarm == 0  # horizon min(...) < 2


@pytest.mark.parametrize("method", METHODS)
def test_fig5b_obstacle_moving_away_is_not_alarming(method, lps):
    """Fig. 5(b): the shared region lies behind the obstacle (mu_max < 0)."""
    maxima, interval, dut = _closed_form_or_lp(method, lps)
    robot, obstacle = unit_square(), unit_square((3.0, -2.0))
    vr, vo = np.array([1.0, 0.0]), np.array([0.0, -1.0])
    m = maxima(robot, vr, obstacle, vo)
    # The obstacle covers y in [-2.5 - mu, -1.5 - mu]; it reached y = -0.5 at mu = -1.
    np.testing.assert_allclose([m.lambda_max, m.mu_max], [4.0, -1.0], atol=1e-9)
    assert dut(robot, vr, obstacle, vo, lambda_alarm=10, mu_alarm=10).alarm == 0
    # y-overlap for t in [-3, -1], x-overlap for t in [2, 4]: never together.
    assert interval(robot, vr, obstacle, vo).status is LpStatus.INFEASIBLE


@pytest.mark.parametrize("method", METHODS)
def test_paper_alarm_ignores_timing(method, lps):
    """The robot clears the crossing (t in [2, 4]) before the obstacle arrives
    (t in [19, 21]): the paper's alarm fires, the time-consistent one does not."""
    maxima, interval, dut = _closed_form_or_lp(method, lps)
    robot, obstacle = unit_square(), unit_square((3.0, -20.0))
    vr, vo = np.array([1.0, 0.0]), np.array([0.0, 1.0])
    m = maxima(robot, vr, obstacle, vo)
    np.testing.assert_allclose([m.lambda_max, m.mu_max], [4.0, 21.0], atol=1e-9)
    kw = dict(lambda_alarm=30.0, mu_alarm=30.0)
    assert dut(robot, vr, obstacle, vo, **kw).alarm == 1
    tc = dut(robot, vr, obstacle, vo, mode="time_consistent", **kw)
    assert tc.alarm == 0 and tc.status is LpStatus.INFEASIBLE
    assert tc.time_to_collision == math.inf


@pytest.mark.parametrize("method", METHODS)
def test_bodies_at_rest_and_parallel_motion(method, lps):
    maxima, interval, dut = _closed_form_or_lp(method, lps)
    robot = unit_square()
    kw = dict(lambda_alarm=10.0, mu_alarm=10.0)
    zero = np.zeros(2)

    # Robot at rest, obstacle driving into it from x = 3: it overlaps for mu in [2, 4].
    obstacle, vo = unit_square((3.0, 0.0)), np.array([-1.0, 0.0])
    m = maxima(robot, zero, obstacle, vo)
    assert m.status is LpStatus.UNBOUNDED and m.lambda_max == math.inf
    np.testing.assert_allclose(m.mu_max, 4.0, atol=1e-9)
    assert dut(robot, zero, obstacle, vo, **kw).alarm == 0  # spec: unbounded => 0
    tc = dut(robot, zero, obstacle, vo, mode="time_consistent", **kw)
    assert tc.alarm == 1 and tc.status is LpStatus.OPTIMAL
    np.testing.assert_allclose([tc.t_enter, tc.t_exit], [2.0, 4.0], atol=1e-9)

    # Obstacle at rest at x = 3, robot moving +x: lambda in [2, 4].
    m = maxima(robot, np.array([1.0, 0.0]), unit_square((3.0, 0.0)), zero)
    assert m.status is LpStatus.UNBOUNDED and m.mu_max == math.inf
    np.testing.assert_allclose(m.lambda_max, 4.0, atol=1e-9)

    # Same line, obstacle ahead and faster: the strips coincide (both unbounded);
    # relative motion -x at 1 m/s means they overlapped for t in [-4, -2] only.
    vr, vo = np.array([1.0, 0.0]), np.array([2.0, 0.0])
    m = maxima(robot, vr, unit_square((3.0, 0.0)), vo)
    assert m.status is LpStatus.UNBOUNDED
    assert m.lambda_max == math.inf and m.mu_max == math.inf
    tc = dut(robot, vr, unit_square((3.0, 0.0)), vo, mode="time_consistent", **kw)
    np.testing.assert_allclose([tc.t_enter, tc.t_exit], [-4.0, -2.0], atol=1e-9)
    assert tc.alarm == 0 and tc.time_to_collision == math.inf

    # Parallel strips that miss: S empty in both modes.
    m = maxima(robot, vr, unit_square((3.0, 3.0)), vo)
    assert m.status is LpStatus.INFEASIBLE
    assert m.lambda_max == -math.inf and m.mu_max == -math.inf
    missed = interval(robot, vr, unit_square((3.0, 3.0)), vo)
    assert missed.status is LpStatus.INFEASIBLE

    # Both at rest: overlapping now (S is everything) or apart (S empty).
    near, far = unit_square((0.5, 0.2)), unit_square((3.0, 3.0))
    assert maxima(robot, zero, near, zero).status is LpStatus.UNBOUNDED
    assert maxima(robot, zero, far, zero).status is LpStatus.INFEASIBLE
    tc = dut(robot, zero, near, zero, mode="time_consistent", **kw)
    # Overlapping for all t: a collision now.
    assert tc.status is LpStatus.UNBOUNDED and tc.alarm == 1
    assert tc.time_to_collision == 0.0
    assert dut(robot, zero, far, zero, mode="time_consistent", **kw).alarm == 0


@pytest.mark.parametrize("solver", SOLVERS)
def test_lp_in_three_dimensions(solver, lps):
    """The LP is dimension-agnostic: unit cubes on the crossing lines above."""
    dut = lps(solver, 6, 6, dim=3)
    A = np.vstack([np.eye(3), -np.eye(3)])
    b = 0.5 * np.ones(6)
    p_o = np.array([3.0, -2.0, 0.25])
    m = dut.maxima(A, b, [1.0, 0.0, 0.0], A, b + A @ p_o, [0.0, 1.0, 0.0])
    assert m.status is LpStatus.OPTIMAL
    np.testing.assert_allclose([m.lambda_max, m.mu_max], [4.0, 3.0], atol=1e-9)
    c = dut.collision_interval(A, b, [1.0, 0.0, 0.0], A, b + A @ p_o, [0.0, 1.0, 0.0])
    np.testing.assert_allclose([c.t_enter, c.t_exit], [2.0, 3.0], atol=1e-9)
    # Lift the obstacle clear of the robot's slab: the swept regions miss.
    p_high = np.array([3.0, -2.0, 2.0])
    m = dut.maxima(A, b, [1.0, 0.0, 0.0], A, b + A @ p_high, [0.0, 1.0, 0.0])
    assert m.status is LpStatus.INFEASIBLE


def test_unit_step_convention():
    """u_s(0) = 0 in the positivity factors (46)-(47), 1 in the horizon factors
    (48)-(49). Exact in floating point for these axis-aligned squares."""
    robot, vr, vo = unit_square(), np.array([1.0, 0.0]), np.array([0.0, 1.0])
    at_horizon = alarm(
        robot, vr, unit_square((3.0, -2.0)), vo, lambda_alarm=4.0, mu_alarm=3.0
    )
    assert (at_horizon.lambda_max, at_horizon.mu_max) == (4.0, 3.0)
    assert at_horizon.alarm == 1
    # Obstacle at (3, 1): it covers y in [mu + 0.5, mu + 1.5], touching y = 0.5
    # at mu = 0.
    at_zero = alarm(
        robot, vr, unit_square((3.0, 1.0)), vo, lambda_alarm=10.0, mu_alarm=10.0
    )
    assert at_zero.mu_max == 0.0
    assert at_zero.alarm == 0
    # Robot at (4, 0): its left edge leaves x = 3.5 (the shared square's right edge)
    # at lambda = 0.
    lam_zero = alarm(
        unit_square((4.0, 0.0)),
        vr,
        unit_square((3.0, -2.0)),
        vo,
        lambda_alarm=10.0,
        mu_alarm=10.0,
    )
    assert (lam_zero.lambda_max, lam_zero.mu_max) == (0.0, 3.0)
    assert lam_zero.alarm == 0
    # A zero horizon never alarms (0 < lambda_max <= 0 is impossible).
    assert (
        alarm(
            robot, vr, unit_square((3.0, -2.0)), vo, lambda_alarm=0.0, mu_alarm=10.0
        ).alarm
        == 0
    )
    # An infinite horizon is "no horizon", but an unbounded maximum still gives 0.
    assert (
        alarm(
            robot,
            vr,
            unit_square((3.0, -2.0)),
            vo,
            lambda_alarm=math.inf,
            mu_alarm=math.inf,
        ).alarm
        == 1
    )
    assert (
        alarm(
            robot,
            vr,
            unit_square((3.0, 0.0)),
            2 * vr,
            lambda_alarm=math.inf,
            mu_alarm=math.inf,
        ).alarm
        == 0
    )


@pytest.mark.parametrize("method", METHODS)
def test_time_consistent_touching_and_separating(method, lps):
    """Touching now and moving apart: the overlap interval ends at t = 0, which
    is not a future collision (t_exit > 0 is required). The closed form gets
    t_exit = 0 exactly; the LPs land within their tolerance of it (Clp: 1e-12 s),
    so the strict test at exactly 0 is checked on the closed form only."""
    _, _, dut = _closed_form_or_lp(method, lps)
    result = dut(
        unit_square(),
        [-1.0, 0.0],
        unit_square((1.0, 0.0)),
        [0.0, 0.0],
        lambda_alarm=5.0,
        mu_alarm=5.0,
        mode="time_consistent",
    )
    np.testing.assert_allclose([result.t_enter, result.t_exit], [-2.0, 0.0], atol=1e-9)
    if method == "closed_form":
        assert result.t_exit == 0.0
        assert result.alarm == 0 and result.time_to_collision == math.inf
    # Moving towards each other instead: touching now is a collision at t = 0.
    result = dut(
        unit_square(),
        [1.0, 0.0],
        unit_square((1.0, 0.0)),
        [0.0, 0.0],
        lambda_alarm=5.0,
        mu_alarm=5.0,
        mode="time_consistent",
    )
    np.testing.assert_allclose([result.t_enter, result.t_exit], [0.0, 2.0], atol=1e-9)
    assert result.alarm == 1
    np.testing.assert_allclose(result.time_to_collision, 0.0, atol=1e-9)


def test_parallel_tolerance(lps):
    """A parallel pair whose cross product rounds to ~1e-17 is parallel; a pair
    1e-6 rad apart is not (finite maxima ~1e6 s, matching the LP to 1e-9
    relative); either way F_a = 0."""
    robot, obstacle = unit_square(), unit_square((3.0, 0.2))
    vr = np.array([0.5478467492858172, -0.9208531449445188])
    vo = 0.3 * vr
    assert vr[0] * vo[1] - vr[1] * vo[0] != 0.0  # rounding, not exact parallelism
    obstacle = unit_square(tuple(2.0 * vr + np.array([0.1, 0.0])))
    m = swept_maxima(robot, vr, obstacle, vo)
    assert m.status is LpStatus.UNBOUNDED
    lp = lps("clp", 4, 4)
    assert m == lp.maxima(robot.A, robot.b, vr, obstacle.A, obstacle.b, vo)
    c, s = math.cos(1e-6), math.sin(1e-6)
    vo = 0.5 * np.array([c * vr[0] - s * vr[1], s * vr[0] + c * vr[1]])
    m = swept_maxima(robot, vr, obstacle, vo)
    assert m.status is LpStatus.OPTIMAL and min(m.lambda_max, m.mu_max) > 1e5
    by_lp = lp.maxima(robot.A, robot.b, vr, obstacle.A, obstacle.b, vo)
    np.testing.assert_allclose(
        [by_lp.lambda_max, by_lp.mu_max], [m.lambda_max, m.mu_max], rtol=1e-9
    )
    assert alarm(robot, vr, obstacle, vo, lambda_alarm=1e4, mu_alarm=1e4).alarm == 0


class _FailingSolver:
    """Wraps a real solver; answers `code` for programs with a nonzero cost."""

    def __init__(self, solver, code):
        self._solver, self._code = solver, code

    def Solve(self, prog, initial_guess, options):
        cost = prog.linear_costs()
        if cost and np.any(cost[0].evaluator().a()):
            result = MathematicalProgramResult()
            result.set_solution_result(self._code)
            return result
        return self._solver.Solve(prog, initial_guess, options)


def test_lp_classification_does_not_trust_the_solver():
    """Non-optimal answers are classified by the feasibility and recession
    programs, not by the solver's verdict on the objective."""
    robot, vr = unit_square(), [1.0, 0.0]
    crossing = (unit_square((3.0, -2.0)), [0.0, 1.0])  # bounded, feasible
    along = (unit_square((3.0, 0.0)), [2.0, 0.0])  # both maxima unbounded
    missing = (unit_square((3.0, 3.0)), [2.0, 0.0])  # S empty
    dut = AlarmLp(4, 4)
    real = dut._solver
    for code in (
        SolutionResult.kSolverSpecificError,
        SolutionResult.kInfeasibleConstraints,
        SolutionResult.kDualInfeasible,
    ):
        dut._solver = _FailingSolver(real, code)
        m = dut.maxima(robot.A, robot.b, vr, along[0].A, along[0].b, along[1])
        assert m.status is LpStatus.UNBOUNDED and m.lambda_max == m.mu_max == math.inf
        m = dut.maxima(robot.A, robot.b, vr, missing[0].A, missing[0].b, missing[1])
        assert m.status is LpStatus.INFEASIBLE
        with pytest.raises(RuntimeError, match=rf"Clarabel returned {code}.*bounded"):
            dut.maxima(robot.A, robot.b, vr, crossing[0].A, crossing[0].b, crossing[1])


# ---------------------------------------------------------------------------
# LP vs closed form on seeded random cases.

KINDS = [
    "general",
    "parallel",
    "same_velocity",
    "robot_at_rest",
    "obstacle_at_rest",
    "both_at_rest",
]


def _random_case(rng, kind):
    robot = random_polygon(rng, rng.uniform(-1.0, 1.0, 2), rng.uniform(0.3, 1.2))
    obstacle = random_polygon(rng, rng.uniform(-3.0, 3.0, 2), rng.uniform(0.3, 1.2))
    vr, vo = velocity_pairs(rng, kind)
    return robot, vr, obstacle, vo


def _assert_same(a, b, fields, context):
    assert a.status is b.status, f"{context}: {a} vs {b}"
    errors = []
    for field in fields:
        x, y = getattr(a, field), getattr(b, field)
        if math.isinf(x) or math.isinf(y):
            assert x == y, f"{context}: {field} {x} vs {y}"
        else:
            errors.append(abs(x - y))
            np.testing.assert_allclose(
                x, y, rtol=0, atol=AGREEMENT_TOL, err_msg=context
            )
    return max(errors, default=0.0)


@pytest.mark.parametrize("solver", SOLVERS)
def test_lp_agrees_with_closed_form(solver, lps, rng):
    worst = 0.0
    statuses = {kind: set() for kind in KINDS}
    alarm_values = set()
    cases_per_kind = {
        "general": 120,
        "parallel": 40,
        "same_velocity": 20,
        "robot_at_rest": 25,
        "obstacle_at_rest": 25,
        "both_at_rest": 20,
    }
    for kind, count in cases_per_kind.items():
        for i in range(count):
            robot, vr, obstacle, vo = _random_case(rng, kind)
            dut = lps(solver, robot.num_vertices, obstacle.num_vertices)
            context = f"{solver} {kind} case {i}"
            expected = swept_maxima(robot, vr, obstacle, vo)
            got = dut.maxima(robot.A, robot.b, vr, obstacle.A, obstacle.b, vo)
            worst = max(
                worst, _assert_same(got, expected, ("lambda_max", "mu_max"), context)
            )
            statuses[kind].add(expected.status)
            expected = collision_interval(robot, vr, obstacle, vo)
            got = dut.collision_interval(
                robot.A, robot.b, vr, obstacle.A, obstacle.b, vo
            )
            worst = max(
                worst, _assert_same(got, expected, ("t_enter", "t_exit"), context)
            )
            statuses[kind].add(expected.status)
            for mode in AlarmMode:
                kw = dict(
                    lambda_alarm=rng.uniform(0.5, 8.0),
                    mu_alarm=rng.uniform(0.5, 8.0),
                    mode=mode,
                )
                a = alarm(robot, vr, obstacle, vo, **kw)
                b = dut.alarm(robot, vr, obstacle, vo, **kw)
                borderline = any(
                    abs(value - limit) < 1e-6
                    for value in (a.lambda_max, a.mu_max, a.time_to_collision)
                    for limit in (0.0, kw["lambda_alarm"], kw["mu_alarm"])
                    if math.isfinite(value)
                )
                if not borderline:
                    assert a.alarm == b.alarm, f"{context} {mode}: {a} vs {b}"
                alarm_values.add((mode, a.alarm))
    print(f"\n{solver}: largest LP vs closed-form disagreement {worst:.3e} s")
    # The random cases must exercise every classification, or the test proves little.
    assert LpStatus.OPTIMAL in statuses["general"]
    for kind in KINDS[1:]:
        assert {LpStatus.INFEASIBLE, LpStatus.UNBOUNDED} <= statuses[kind], kind
    assert alarm_values == {(mode, value) for mode in AlarmMode for value in (0, 1)}


def test_lp_failure_raises_naming_solver_and_result():
    robot, obstacle = unit_square(), unit_square((3.0, -2.0))
    dut = AlarmLp(4, 4, solver="clarabel", solver_options={"max_iter": 1})
    with pytest.raises(RuntimeError, match=r"Clarabel returned SolutionResult\.k\w+"):
        dut.maxima(robot.A, robot.b, [1.0, 0.0], obstacle.A, obstacle.b, [0.0, 1.0])


def test_lp_program_is_built_once(rng):
    """Per-call updates go through the bindings: the programs keep their size and
    identity, and every call's data takes effect."""
    dut = AlarmLp(4, 4)

    def shape(prog):
        return prog.num_vars(), len(prog.GetAllConstraints()), len(prog.GetAllCosts())

    paper, tc = dut.programs
    before = (shape(paper), shape(tc))
    assert before == ((4, 1, 1), (4, 2, 1))  # tc has lambda - mu = 0 as well
    values = set()
    for _ in range(20):
        robot = ConvexPolygon.from_box(*rng.uniform(0.5, 2.0, 2)).posed(
            rng.uniform(-3, 3), rng.uniform(-1, 1, 2)
        )
        obstacle = ConvexPolygon.from_box(*rng.uniform(0.5, 2.0, 2)).posed(
            rng.uniform(-3, 3), rng.uniform(-3, 3, 2)
        )
        vr, vo = velocity_pairs(rng, "general")
        got = dut.maxima(robot.A, robot.b, vr, obstacle.A, obstacle.b, vo)
        np.testing.assert_allclose(
            got.lambda_max,
            swept_maxima(robot, vr, obstacle, vo).lambda_max,
            atol=AGREEMENT_TOL,
        )
        dut.collision_interval(robot.A, robot.b, vr, obstacle.A, obstacle.b, vo)
        values.add(round(got.lambda_max, 6))
    assert len(values) == 20  # the updates took effect
    assert dut.programs == (paper, tc)
    assert (shape(paper), shape(tc)) == before


# ---------------------------------------------------------------------------
# Brute-force sampling oracle for the paper's maxima.


def _inside(vertices, points, tol=1e-12):
    """Which `points` (..., 2) lie in the CCW polygon `vertices`, by edge cross
    products (independent of the half-planes A, b used by the code under test)."""
    inside = np.ones(points.shape[:-1], dtype=bool)
    for p, q in zip(vertices, np.roll(vertices, -1, axis=0)):
        e = q - p
        cross = e[0] * (points[..., 1] - p[1]) - e[1] * (points[..., 0] - p[0])
        inside &= cross >= -tol
    return inside


def _samples(rng, polygon, count=24):
    """Vertices, edge midpoints and random interior points of `polygon` [m]."""
    v = polygon.vertices
    weights = rng.dirichlet(np.ones(len(v)), count)
    return np.vstack([v, 0.5 * (v + np.roll(v, -1, axis=0)), weights @ v])


def sampled_maxima(rng, robot, vr, obstacle, vo, lam, mu):
    """max lambda and max mu over sampled feasible (x, lambda, mu), and the mask.

    A grid pair (lambda, mu) is feasible when some sampled point x of
    `robot + lambda vr` lies in `obstacle + mu vo`, or some sampled point of
    `obstacle + mu vo` lies in `robot + lambda vr`; then (x, lambda, mu) is in S.
    """
    L, M = np.meshgrid(lam, mu, indexing="ij")
    feasible = np.zeros(L.shape, dtype=bool)
    for r in _samples(rng, robot):
        x = r + L[..., None] * vr  # robot point at time lambda, (n_lam, n_mu, 2)
        feasible |= _inside(obstacle.vertices, x - M[..., None] * vo)
    for o in _samples(rng, obstacle):
        x = o + M[..., None] * vo
        feasible |= _inside(robot.vertices, x - L[..., None] * vr)
    if not feasible.any():
        return -math.inf, -math.inf, feasible
    return L[feasible].max(), M[feasible].max(), feasible


def test_paper_maxima_against_sampling(rng):
    """Sampled maxima never exceed the computed ones and approach them.

    Resolution: the maximum of lambda sits at (lambda*, mu*) where a vertex r_j of
    the robot meets a vertex o_i of the obstacle; the pairs (lambda, mu) for which
    r_j (or o_i) lies inside the other body form a wedge with apex (lambda*, mu*)
    whose angle is an interior angle of a polygon, distorted by the linear map
    M^{-1}. With corners not needle-sharp and velocities at least 60 degrees apart
    the wedge holds a grid point within a few cells of its apex: we allow 4 cells.
    """
    step = 0.05  # s
    resolution = 4 * step
    checked = alarms_checked = 0
    outcomes = set()
    while checked < 6:
        robot = random_polygon(
            rng, rng.uniform(-1.0, 1.0, 2), rng.uniform(0.4, 0.9), True
        )
        obstacle = random_polygon(
            rng, rng.uniform(-2.0, 2.0, 2), rng.uniform(0.4, 0.9), True
        )
        vr = random_velocity(rng, (0.8, 1.5))
        vo = random_velocity(rng, (0.8, 1.5))
        if abs(sine(vr, vo)) < math.sin(math.radians(60)):
            continue
        checked += 1
        # Grid bound independent of the code under test: |(lambda, mu)| <= |d| /
        # sigma_min(M) for d = lambda vr - mu vo in D, |d| <= max |o_i - r_j|.
        differences = obstacle.vertices[:, None] - robot.vertices[None]
        d_max = np.linalg.norm(differences, axis=2).max()
        sigma_min = np.linalg.svd(np.column_stack([vr, -vo]), compute_uv=False).min()
        bound = d_max / sigma_min
        grid = np.arange(-bound - step, bound + 2 * step, step)
        lam_s, mu_s, feasible = sampled_maxima(rng, robot, vr, obstacle, vo, grid, grid)
        assert not (
            feasible[0].any()
            or feasible[-1].any()
            or feasible[:, 0].any()
            or feasible[:, -1].any()
        ), "grid too small"

        dut = swept_maxima(robot, vr, obstacle, vo)
        assert dut.status is LpStatus.OPTIMAL
        assert lam_s <= dut.lambda_max + 1e-9
        assert mu_s <= dut.mu_max + 1e-9
        assert lam_s >= dut.lambda_max - resolution, (lam_s, dut.lambda_max)
        assert mu_s >= dut.mu_max - resolution, (mu_s, dut.mu_max)

        for lambda_alarm, mu_alarm in [(2.0, 2.0), (4.0, 1.5), (1.0, 5.0), (6.0, 6.0)]:
            values = (lam_s, mu_s, dut.lambda_max, dut.mu_max)
            if any(
                abs(v - limit) < resolution
                for v in values
                for limit in (0.0, lambda_alarm, mu_alarm)
            ):
                continue  # borderline within the sampling resolution
            sampled = int(0 < lam_s <= lambda_alarm and 0 < mu_s <= mu_alarm)
            got = alarm(
                robot, vr, obstacle, vo, lambda_alarm=lambda_alarm, mu_alarm=mu_alarm
            ).alarm
            assert got == sampled, (lambda_alarm, mu_alarm, values)
            alarms_checked += 1
            outcomes.add(got)
    assert alarms_checked >= 10 and outcomes == {0, 1}


@pytest.mark.parametrize("kind", ["parallel", "robot_at_rest", "obstacle_at_rest"])
def test_degenerate_maxima_against_sampling(kind, rng):
    """Parallel or resting bodies. Where the closed form says +inf, the sampled
    maximum keeps growing with the grid; where it is finite, the sampled one stays
    within the resolution below it; where S is empty, no pair is feasible.

    The obstacle is put on the line of motion (strips overlap) or 5 m beside it
    (strips of width <= 2.2 m each miss)."""
    step = 0.1  # s
    small = step * np.arange(-60, 61)  # [-6, 6] s; the same grid points as `large`
    large = step * np.arange(-120, 121)  # [-12, 12] s
    for lateral in (0.0, 0.0, 5.0):
        vr, vo = velocity_pairs(rng, kind)
        u = (vr if np.any(vr) else vo) / np.linalg.norm(vr if np.any(vr) else vo)
        n = np.array([-u[1], u[0]])
        c_r = rng.uniform(-1.0, 1.0, 2)
        c_o = c_r + rng.uniform(-3.0, 3.0) * u + (lateral + rng.uniform(-0.3, 0.3)) * n
        robot = random_polygon(rng, c_r, rng.uniform(0.4, 0.9), True)
        obstacle = random_polygon(rng, c_o, rng.uniform(0.4, 0.9), True)
        dut = swept_maxima(robot, vr, obstacle, vo)
        lam_l, mu_l, feasible = sampled_maxima(
            rng, robot, vr, obstacle, vo, large, large
        )
        if lateral:
            assert dut.status is LpStatus.INFEASIBLE
            assert not feasible.any()
            continue
        assert dut.status is LpStatus.UNBOUNDED
        lam_s, mu_s, _ = sampled_maxima(rng, robot, vr, obstacle, vo, small, small)
        for name, value, on_small, on_large in (
            ("lambda", dut.lambda_max, lam_s, lam_l),
            ("mu", dut.mu_max, mu_s, mu_l),
        ):
            if value == math.inf:
                # The strip in (lambda, mu) has slope 1 (same speed), 2 or 1/2, so
                # doubling the grid from 6 s to 12 s raises its reach by >= 3 s.
                assert on_large >= on_small + 2.5, (kind, name, on_small, on_large)
            else:
                assert value - 4 * step <= on_large <= value + 1e-9, (kind, name, value)
                assert on_small == on_large  # a finite maximum does not move


# ---------------------------------------------------------------------------
# Time-consistent interval against shapely on a time grid.


def _overlap_on_grid(robot, vr, obstacle, vo, times):
    moved_r = shapely.polygons(robot.vertices[None] + times[:, None, None] * vr)
    moved_o = shapely.polygons(obstacle.vertices[None] + times[:, None, None] * vo)
    return shapely.intersects(moved_r, moved_o)


def test_collision_interval_against_shapely(rng):
    step = 0.01  # s
    times = np.arange(-15.0, 15.0 + step / 2, step)
    outcomes, checked = set(), 0
    for i in range(40):
        robot, vr, obstacle, vo = _random_case(rng, "general")
        dut = collision_interval(robot, vr, obstacle, vo)
        hit = _overlap_on_grid(robot, vr, obstacle, vo, times)
        if dut.status is LpStatus.INFEASIBLE:
            assert not hit.any(), f"case {i}"
        else:
            assert dut.status is LpStatus.OPTIMAL
            if dut.t_enter < times[0] or dut.t_exit > times[-1]:
                continue  # beyond the sampled window
            hits = times[hit]
            assert hits.size, f"case {i}: {dut}"
            # Sampled overlaps lie inside the interval and reach its ends to one step.
            assert dut.t_enter - 1e-9 <= hits.min() <= dut.t_enter + step
            assert dut.t_exit - step <= hits.max() <= dut.t_exit + 1e-9
            inner = (times >= dut.t_enter + 1e-9) & (times <= dut.t_exit - 1e-9)
            assert np.all(hit[inner])
        horizon = 4.0
        result = alarm(
            robot,
            vr,
            obstacle,
            vo,
            lambda_alarm=horizon,
            mu_alarm=9.0,
            mode=AlarmMode.TIME_CONSISTENT,
        )
        future = times[hit & (times > 0)]
        if future.size and abs(max(future.min(), 0) - horizon) < 2 * step:
            continue
        sampled = int(bool(future.size) and future.min() - step <= horizon)
        assert result.alarm == sampled, f"case {i}: {result}"
        checked += 1
        outcomes.add(result.alarm)
    assert checked >= 30 and outcomes == {0, 1}


def test_python_and_numpy_support_paths_agree(rng, monkeypatch):
    """The time-consistent closed form computes D's offsets in plain Python for
    small polygons and with numpy for large ones; force each path and compare."""
    cases = [_random_case(rng, kind) for kind in ("general", "parallel") * 20]
    results = {}
    for name, threshold in (("python", 10**6), ("numpy", 0)):
        monkeypatch.setattr(alarm_closed_form, "_SMALL_PAIRS", threshold)
        results[name] = [collision_interval(*case) for case in cases]
    statuses = set()
    for a, b in zip(results["python"], results["numpy"]):
        assert a.status is b.status
        statuses.add(a.status)
        if a.status is LpStatus.OPTIMAL:
            np.testing.assert_allclose(
                [a.t_enter, a.t_exit], [b.t_enter, b.t_exit], rtol=1e-12, atol=1e-12
            )
    assert {LpStatus.OPTIMAL, LpStatus.INFEASIBLE} <= statuses


# ---------------------------------------------------------------------------
# Several obstacles.


@pytest.mark.parametrize("mode", list(AlarmMode))
def test_alarms_per_obstacle(mode, rng, lps):
    robot, vr = unit_square(), np.array([1.0, 0.0])
    obstacles = [
        (unit_square((3.0, -2.0)), np.array([0.0, 1.0])),  # alarming
        (unit_square((3.0, -2.0)), np.array([0.0, -1.0])),  # Fig. 5(b)
        (random_polygon(rng, (2.0, 2.0), 0.7), random_velocity(rng)),
        (random_polygon(rng, (-2.0, 1.0), 0.7), random_velocity(rng)),
    ]
    kw = dict(lambda_alarm=5.0, mu_alarm=5.0, mode=mode)
    results = alarms(robot, vr, obstacles, **kw)
    assert len(results) == len(obstacles)
    assert all(isinstance(r, AlarmResult) and r.mode is mode for r in results)
    assert [r.alarm for r in results[:2]] == [1, 0]
    for result, (polygon, velocity) in zip(results, obstacles):
        assert result == alarm(robot, vr, polygon, velocity, **kw)
    # The LP path requires one face count per AlarmLp.
    squares = obstacles[:2]
    by_lp = alarms(robot, vr, squares, lp=lps("clp", 4, 4), **kw)
    for a, b in zip(by_lp, results[:2]):
        assert a.alarm == b.alarm and a.status is b.status
        np.testing.assert_allclose(
            [a.lambda_max, a.mu_max], [b.lambda_max, b.mu_max], atol=AGREEMENT_TOL
        )
    assert alarms(robot, vr, [], **kw) == []


# ---------------------------------------------------------------------------
# Bad input.


def test_bad_input_names_the_field(lps):
    robot, obstacle = unit_square(), unit_square((3.0, -2.0))
    vr, vo = np.array([1.0, 0.0]), np.array([0.0, 1.0])
    kw = dict(lambda_alarm=5.0, mu_alarm=5.0)
    lp = lps("clp", 4, 4)
    for dut in (alarm, lp.alarm):
        with pytest.raises(ValueError, match="v_robot"):
            dut(robot, [np.nan, 0.0], obstacle, vo, **kw)
        with pytest.raises(ValueError, match="v_obstacle"):
            dut(robot, vr, obstacle, [0.0, np.inf], **kw)
        with pytest.raises(ValueError, match="v_robot"):
            dut(robot, [1.0, 0.0, 0.0], obstacle, vo, **kw)
        with pytest.raises(ValueError, match="lambda_alarm"):
            dut(robot, vr, obstacle, vo, lambda_alarm=-1.0, mu_alarm=5.0)
        with pytest.raises(ValueError, match="mu_alarm"):
            dut(robot, vr, obstacle, vo, lambda_alarm=1.0, mu_alarm=np.nan)
        with pytest.raises(ValueError, match="mode"):
            dut(robot, vr, obstacle, vo, mode="optimistic", **kw)
    for function in (swept_maxima, collision_interval):
        with pytest.raises(ValueError, match="v_obstacle"):
            function(robot, vr, obstacle, [np.nan, 1.0])
    with pytest.raises(TypeError, match="obstacle"):
        alarm(robot, vr, obstacle.vertices, vo, **kw)
    with pytest.raises(ValueError, match="solver"):
        AlarmLp(4, 4, solver="gurobi")
    with pytest.raises(ValueError, match="num_obstacle_faces"):
        AlarmLp(4, 0)
    triangle = ConvexPolygon.from_vertices([[0, 0], [1, 0], [0, 1]])
    with pytest.raises(ValueError, match="obstacle"):
        lp.alarm(robot, vr, triangle, vo, **kw)
    with pytest.raises(ValueError, match="A_o"):
        lp.maxima(robot.A, robot.b, vr, triangle.A, triangle.b, vo)
    with pytest.raises(ValueError, match=r"obstacles\[1\].*v_obstacle"):
        alarms(robot, vr, [(obstacle, vo), (obstacle, [np.inf, 0.0])], **kw)
    with pytest.raises(ValueError, match=r"v_robot"):
        alarms(robot, [np.inf, 0.0], [(obstacle, vo)], **kw)
    with pytest.raises(ValueError, match=r"obstacles\[0\]"):
        alarms(robot, vr, [obstacle], **kw)
