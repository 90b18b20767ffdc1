"""Tests for pfs_drake.prediction.distance: d(s, t) of (27)-(30) and its derivatives.

Oracles: shapely's Polygon.distance (2-norm), scipy's HiGHS LP solver (1- and
inf-norm), closed forms for axis-aligned boxes, the reference
MathematicalProgram against the closed-form fast path, and central finite
differences for the derivatives.
"""

import math

import numpy as np
import pytest
import shapely
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from pydrake.solvers import ClarabelSolver, SolverOptions
from scipy.optimize import linprog
from scipy.spatial import ConvexHull

from pfs_drake.model.geometry import ConvexPolygon
from pfs_drake.prediction.distance import (
    _NUMPY_SAT_MIN_PAIRS,
    DistanceDerivatives,
    DistanceProgram,
    DistanceResult,
    _sat_numpy,
    _sat_python,
    distance_derivatives,
    numerical_distance_derivatives,
    parse_norm,
    polygon_distance,
)


@pytest.fixture
def rng():
    return np.random.default_rng(20240611)


def random_body(rng, num_points=None, size=1.0) -> ConvexPolygon:
    """Convex hull of random points, centred on its centroid (body frame)."""
    n = int(rng.integers(3, 9)) if num_points is None else num_points
    points = size * rng.normal(size=(n, 2))
    hull = points[ConvexHull(points).vertices]
    body = ConvexPolygon.from_vertices(hull)
    return body.posed(0.0, -body.centroid)


def random_pair(rng, spread=3.0, num_points=None):
    """Two random convex polygons in random poses; about 1/4 of them overlap."""
    robot = random_body(rng, num_points).posed(
        rng.uniform(-np.pi, np.pi), rng.uniform(-spread, spread, 2)
    )
    obstacle = random_body(rng, num_points).posed(
        rng.uniform(-np.pi, np.pi), rng.uniform(-spread, spread, 2)
    )
    return robot, obstacle


def shapely_distance(robot, obstacle) -> float:
    return shapely.Polygon(robot.vertices).distance(shapely.Polygon(obstacle.vertices))


class ProgramCache:
    """One DistanceProgram per (faces, faces, norm), reused as in the control loop."""

    def __init__(self):
        self._programs = {}

    def __call__(self, robot, obstacle, norm=2) -> DistanceResult:
        key = (len(robot.b), len(obstacle.b), parse_norm(norm))
        if key not in self._programs:
            self._programs[key] = DistanceProgram(key[0], key[1], norm)
        return self._programs[key].Solve(robot, obstacle)


def linprog_distance(robot, obstacle, norm) -> float:
    """The LP (30) for norm 1 or inf, written out independently for HiGHS."""
    nr, no = len(robot.b), len(obstacle.b)
    ne = 2 if norm == 1 else 1
    # Variables [x (2), y (2), e (ne)].
    c = np.concatenate([np.zeros(4), np.ones(ne)])
    rows, rhs = [], []
    for i in range(nr):
        rows.append(np.concatenate([robot.A[i], np.zeros(2 + ne)]))
        rhs.append(robot.b[i])
    for i in range(no):
        rows.append(np.concatenate([np.zeros(2), obstacle.A[i], np.zeros(ne)]))
        rhs.append(obstacle.b[i])
    for k in range(2):
        for sign in (1.0, -1.0):
            row = np.zeros(4 + ne)
            row[k], row[2 + k] = sign, -sign
            row[4 + (k if ne == 2 else 0)] = -1.0
            rows.append(row)
            rhs.append(0.0)
    bounds = [(None, None)] * 4 + [(0, None)] * ne
    res = linprog(c, A_ub=np.array(rows), b_ub=np.array(rhs), bounds=bounds,
                  method="highs")  # fmt: skip
    assert res.status == 0, res.message
    return float(res.fun)


def unit_square(center) -> ConvexPolygon:
    return ConvexPolygon.from_box(1.0, 1.0).posed(0.0, center)


# ---------------------------------------------------------------------------
# Fast path.
# ---------------------------------------------------------------------------


def test_fast_path_matches_shapely(rng):
    # shapely (GEOS) computes segment-segment distances in double precision;
    # both are exact up to rounding of O(1e-16 * size), so 1e-12 m is generous.
    overlaps = 0
    for _ in range(150):
        robot, obstacle = random_pair(rng)
        dut = polygon_distance(robot, obstacle)
        expected = shapely_distance(robot, obstacle)
        assert dut.distance == pytest.approx(expected, abs=1e-12)
        overlaps += dut.distance == 0.0
        if dut.distance > 0:
            # Witnesses are points of the polygons at that distance.
            assert robot.contains(dut.x_star, tol=1e-12)
            assert obstacle.contains(dut.y_star, tol=1e-12)
            np.testing.assert_allclose(
                np.linalg.norm(dut.x_star - dut.y_star), dut.distance, atol=1e-12
            )
            np.testing.assert_allclose(
                dut.normal, (dut.x_star - dut.y_star) / dut.distance, atol=1e-12
            )
            assert dut.signed_distance == dut.distance
    # The sample must exercise both branches.
    assert 10 < overlaps < 140


def test_fast_path_large_polygons_use_numpy_sat(rng):
    # Hulls of 60 points have ~8-13 vertices, mostly above the numpy threshold.
    used_numpy = 0
    for _ in range(40):
        robot, obstacle = random_pair(rng, num_points=60)
        used_numpy += robot.num_vertices * obstacle.num_vertices >= _NUMPY_SAT_MIN_PAIRS
        py = _sat_python(robot.A.tolist(), robot.b.tolist(), robot.vertices.tolist(),
                         obstacle.A.tolist(), obstacle.b.tolist(),
                         obstacle.vertices.tolist())  # fmt: skip
        vec = _sat_numpy(robot, obstacle)
        assert py[1:] == vec[1:]
        assert py[0] == pytest.approx(vec[0], abs=1e-14)
        dut = polygon_distance(robot, obstacle)
        assert dut.distance == pytest.approx(
            shapely_distance(robot, obstacle), abs=1e-12
        )
    assert used_numpy > 30


@settings(max_examples=60, deadline=None, derandomize=True)
@given(
    st.lists(st.tuples(st.floats(-2, 2), st.floats(-2, 2)), min_size=3, max_size=7),
    st.lists(st.tuples(st.floats(-2, 2), st.floats(-2, 2)), min_size=3, max_size=7),
    st.floats(-np.pi, np.pi),
    st.tuples(st.floats(-4, 4), st.floats(-4, 4)),
)
def test_fast_path_matches_shapely_hypothesis(points_r, points_o, yaw, offset):
    # Hypothesis finds slivers, near-collinear and touching configurations.
    def hull(points):
        pts = np.array(points)
        try:
            return ConvexPolygon.from_vertices(pts[ConvexHull(pts).vertices])
        except Exception:  # degenerate input: not what this test is about
            return None

    robot, obstacle = hull(points_r), hull(points_o)
    assume(robot is not None and obstacle is not None)
    assume(robot.area > 1e-3 and obstacle.area > 1e-3)
    obstacle = obstacle.posed(yaw, offset)
    dut = polygon_distance(robot, obstacle)
    # Coordinates are O(5 m): rounding of a few ulps of that, well below 1e-12.
    assert dut.distance == pytest.approx(shapely_distance(robot, obstacle), abs=1e-12)


def test_separated_boxes_closed_form():
    robot = unit_square([0.0, 0.0])
    # Gaps 1.0 m in x and 0.5 m in y: the closest points are two corners.
    obstacle = unit_square([2.0, 1.5])
    dut = polygon_distance(robot, obstacle)
    assert dut.distance == pytest.approx(math.hypot(1.0, 0.5), abs=1e-15)
    np.testing.assert_allclose(dut.x_star, [0.5, 0.5], atol=1e-15)
    np.testing.assert_allclose(dut.y_star, [1.5, 1.0], atol=1e-15)
    np.testing.assert_allclose(dut.normal, -np.array([1.0, 0.5]) / math.hypot(1, 0.5))
    assert dut.feature == (("vertex", 2), ("vertex", 0))
    # Face to face (parallel edges): gap 0.25 m.
    dut = polygon_distance(robot, unit_square([1.25, 0.3]))
    assert dut.distance == pytest.approx(0.25, abs=1e-15)
    np.testing.assert_allclose(dut.normal, [-1.0, 0.0], atol=1e-15)


@pytest.mark.parametrize("side", ["right", "left", "top", "bottom"])
def test_parallel_edges_sliding(side):
    # Face to face, the obstacle slid along the face so that only part of its
    # edge, or none of it, faces the robot's: the separating-axis support
    # vertex is then sometimes the wrong end of the obstacle's edge. Ties of
    # the axis-aligned boxes are exact in floating point.
    robot = ConvexPolygon.from_box(1.0, 0.6)
    normal_out = {"right": [1, 0], "left": [-1, 0], "top": [0, 1], "bottom": [0, -1]}
    axis = np.array(normal_out[side], dtype=float)
    along = np.array([-axis[1], axis[0]])
    half_extent = 0.5 if side in ("right", "left") else 0.3
    for slide in np.linspace(-2.0, 2.0, 17):
        obstacle = ConvexPolygon.from_box(0.8, 0.8).posed(
            0.0, (half_extent + 0.4 + 0.25) * axis + slide * along
        )
        dut = polygon_distance(robot, obstacle)
        # Exact arithmetic on multiples of 1/4 and 1/10: rounding only.
        assert dut.distance == pytest.approx(
            shapely_distance(robot, obstacle), abs=1e-14
        ), slide
        assert robot.contains(dut.x_star, tol=1e-14)
        assert obstacle.contains(dut.y_star, tol=1e-14)


def test_overlap_gives_zero_and_penetration_depth():
    robot = unit_square([0.0, 0.0])
    obstacle = unit_square([0.9, 0.2])  # overlap 0.1 m in x, 0.8 m in y
    dut = polygon_distance(robot, obstacle)
    assert dut.distance == 0.0
    assert dut.signed_distance == pytest.approx(-0.1, abs=1e-15)
    # Least penetration along x: the robot would have to move by 0.1 m in -x.
    np.testing.assert_allclose(dut.normal, [-1.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(
        dut.x_star - dut.y_star, dut.signed_distance * dut.normal, atol=1e-15
    )
    # Touching exactly: distance 0, signed distance 0.
    dut = polygon_distance(robot, unit_square([1.0, 0.2]))
    assert dut.distance == 0.0
    assert dut.signed_distance == pytest.approx(0.0, abs=1e-15)


def test_signed_distance_is_minimal_translation(rng):
    # Oracle by definition: the penetration depth p is the length of the
    # shortest translation of the robot that separates the polygons. Moving
    # the robot by (p + eps) along `normal` leaves it eps away (shapely),
    # and by (p - eps) along any of 72 directions leaves them overlapping.
    eps = 1e-6
    directions = [np.array([math.cos(a), math.sin(a)])
                  for a in np.linspace(0, 2 * np.pi, 72, endpoint=False)]  # fmt: skip
    checked = 0
    while checked < 15:
        robot, obstacle = random_pair(rng, spread=0.6)
        dut = polygon_distance(robot, obstacle)
        if dut.signed_distance > -10 * eps:
            continue
        checked += 1
        depth = -dut.signed_distance
        moved = robot.posed(0.0, (depth + eps) * dut.normal)
        # eps = 1e-6 m is resolved to rounding (~1e-15 m) by shapely.
        assert shapely_distance(moved, obstacle) == pytest.approx(eps, abs=1e-12)
        shape_o = shapely.Polygon(obstacle.vertices)
        for u in directions + [dut.normal]:
            short = robot.posed(0.0, (depth - eps) * u)
            assert shapely.Polygon(short.vertices).intersects(shape_o)
        # The witnesses: x* - y* = signed_distance * normal.
        np.testing.assert_allclose(
            dut.x_star - dut.y_star, dut.signed_distance * dut.normal, atol=1e-12
        )


def test_fast_path_bad_inputs():
    square = unit_square([0.0, 0.0])
    with pytest.raises(TypeError, match="robot: expected a ConvexPolygon"):
        polygon_distance(square.vertices, square)
    with pytest.raises(TypeError, match="obstacle: expected a ConvexPolygon"):
        polygon_distance(square, None)
    with pytest.raises(ValueError, match="finite"):
        polygon_distance(square, square.posed(0.0, [np.nan, 0.0]))
    with pytest.raises(ValueError, match="finite"):
        polygon_distance(square.posed(np.nan, [0.0, 0.0]), square)


# ---------------------------------------------------------------------------
# Reference program.
# ---------------------------------------------------------------------------


def test_program_matches_fast_path(rng):
    # The QP solution is polished on its active set (DistanceProgram docstring),
    # so both are exact to rounding; 1e-9 m is the spec's requirement and has
    # over an order of margin (largest seen ~3e-11 m, for overlapping pairs,
    # where the interior-point |x* - y*| is zero only to solver tolerance;
    # ~4e-12 m for apart pairs, at sliver vertices). Every
    # third pair is moved to near contact (1e-7 .. 1e-2 m), where an
    # unpolished interior-point QP is off by up to ~2e-7 m.
    program = ProgramCache()
    worst = 0.0
    for k in range(60):
        robot, obstacle = random_pair(rng)
        fast = polygon_distance(robot, obstacle)
        if k % 3 == 0 and fast.distance > 0:
            gap = 10.0 ** rng.uniform(-7, -2)
            obstacle = obstacle.posed(0.0, (fast.distance - gap) * fast.normal)
            fast = polygon_distance(robot, obstacle)
            assert fast.distance == pytest.approx(gap, rel=1e-6)
        dut = program(robot, obstacle)
        worst = max(worst, abs(dut.distance - fast.distance))
        assert dut.distance == pytest.approx(fast.distance, abs=1e-9)
        assert robot.contains(dut.x_star, tol=1e-9)
        assert obstacle.contains(dut.y_star, tol=1e-9)
        if fast.distance > 1e-3:
            # Unique witnesses (no parallel edges in random polygons); 1e-8 m
            # allows for the conditioning of sliver vertices.
            np.testing.assert_allclose(dut.x_star, fast.x_star, atol=1e-8)
            np.testing.assert_allclose(dut.y_star, fast.y_star, atol=1e-8)
            np.testing.assert_allclose(dut.normal, fast.normal, atol=1e-8)
        if fast.distance == 0.0:
            np.testing.assert_array_equal(dut.normal, [0.0, 0.0])
    print(f"largest |program - fast path| = {worst:.2e} m")


def test_program_unpolished_is_less_accurate_near_contact():
    # Documents why DistanceProgram polishes: without it, Clarabel's QP
    # distance at a 1e-6 m gap is visibly off (measured ~2e-7 m), because the
    # solver's tolerance applies to the cost d^2.
    robot = ConvexPolygon.from_vertices([[0, 0], [1, 0], [0.3, 1]])
    far = ConvexPolygon.from_box(0.5, 0.5).posed(0.7, [2.0, 1.5])
    fast = polygon_distance(robot, far)
    obstacle = far.posed(0.0, (fast.distance - 1e-6) * fast.normal)
    exact = polygon_distance(robot, obstacle).distance
    raw = DistanceProgram(3, 4, polish=False).Solve(robot, obstacle).distance
    polished = DistanceProgram(3, 4).Solve(robot, obstacle).distance
    assert abs(polished - exact) < 1e-12
    assert abs(raw - exact) > 1e-9


def test_program_matches_shapely(rng):
    program = ProgramCache()
    for _ in range(25):
        robot, obstacle = random_pair(rng)
        # Same bound as against the fast path (see test_program_matches_fast_path).
        assert program(robot, obstacle).distance == pytest.approx(
            shapely_distance(robot, obstacle), abs=1e-9
        )


@pytest.mark.parametrize("norm", [1, math.inf])
def test_program_lp_norms_match_highs(rng, norm):
    # Clarabel at tolerance 1e-12 against HiGHS's simplex vertex solution:
    # both are exact to ~1e-11 m on these O(1) problems; 1e-9 m leaves margin
    # for HiGHS's 1e-7 feasibility tolerance, which a vertex solution does not
    # use in practice.
    program = ProgramCache()
    dual = 1 if norm == math.inf else math.inf
    for _ in range(25):
        robot, obstacle = random_pair(rng)
        dut = program(robot, obstacle, norm)
        assert dut.norm == norm
        assert dut.distance == pytest.approx(
            linprog_distance(robot, obstacle, norm), abs=1e-9
        )
        z = dut.x_star - dut.y_star
        assert dut.distance == pytest.approx(np.linalg.norm(z, norm), abs=1e-10)
        # A 2-norm distance is never larger than the 1-norm one and never
        # smaller than the inf-norm one.
        d2 = polygon_distance(robot, obstacle).distance
        assert (dut.distance >= d2 - 1e-9) if norm == 1 else (dut.distance <= d2 + 1e-9)
        if dut.distance > 1e-6:
            # n is a subgradient of the norm at z (|n|_dual <= 1, n.z = |z|)
            # that certifies the optimum: x* minimises n.x over the robot and
            # y* maximises n.y over the obstacle. Tolerance: solver accuracy.
            n = dut.normal
            assert np.linalg.norm(n, dual) <= 1 + 1e-9
            assert n @ z == pytest.approx(dut.distance, abs=1e-9)
            assert n @ dut.x_star <= (robot.vertices @ n).min() + 1e-9
            assert n @ dut.y_star >= (obstacle.vertices @ n).max() - 1e-9


@pytest.mark.parametrize(
    "norm, expected",
    [(2, math.hypot(1.0, 0.5)), (1, 1.5), (math.inf, 1.0), ("inf", 1.0)],
)
def test_program_axis_aligned_closed_form(norm, expected):
    # Unit squares with gaps 1.0 m (x) and 0.5 m (y): d_2 = hypot, d_1 = sum,
    # d_inf = max. Interior-point accuracy ~1e-12 m.
    dut = DistanceProgram(4, 4, norm).Solve(unit_square([0, 0]), unit_square([2, 1.5]))
    assert dut.distance == pytest.approx(expected, abs=1e-10)
    # Overlap: distance 0 in every norm, normal 0 (subgradient at 0).
    dut = DistanceProgram(4, 4, norm).Solve(
        unit_square([0, 0]), unit_square([0.9, 0.2])
    )
    assert dut.distance == pytest.approx(0.0, abs=1e-10)
    np.testing.assert_allclose(dut.normal, [0.0, 0.0], atol=1e-9)


def test_program_is_built_once_and_updated(rng):
    dut = DistanceProgram(4, 3)
    prog = dut.prog
    num_constraints = len(prog.GetAllConstraints())
    num_vars = prog.num_vars()
    pairs = []
    while len(pairs) < 3:
        robot, obstacle = random_pair(rng)
        if robot.num_vertices == 4 and obstacle.num_vertices == 3:
            pairs.append((robot, obstacle))
    first = [dut.Solve(*pair).distance for pair in pairs]
    again = [dut.Solve(*pair).distance for pair in reversed(pairs)][::-1]
    assert dut.prog is prog
    assert len(prog.GetAllConstraints()) == num_constraints
    assert prog.num_vars() == num_vars
    # Results do not depend on what was solved before.
    np.testing.assert_allclose(again, first, atol=1e-12)
    np.testing.assert_allclose(
        first, [polygon_distance(*pair).distance for pair in pairs], atol=1e-9
    )


def test_program_bad_inputs():
    square = unit_square([0.0, 0.0])
    triangle = ConvexPolygon.from_vertices([[3, 0], [4, 0], [3, 1]])
    with pytest.raises(ValueError, match="unknown norm 3"):
        DistanceProgram(4, 4, norm=3)
    with pytest.raises(ValueError, match="unknown norm 'euclid'"):
        DistanceProgram(4, 4, norm="euclid")
    with pytest.raises(ValueError, match="unknown norm True"):
        DistanceProgram(4, 4, norm=True)
    with pytest.raises(ValueError, match="num_robot_faces must be >= 3"):
        DistanceProgram(2, 4)
    with pytest.raises(ValueError, match="num_obstacle_faces must be an integer"):
        DistanceProgram(4, 4.0)
    with pytest.raises(ValueError, match="obstacle has 3 half-planes .* built for 4"):
        DistanceProgram(4, 4).Solve(square, triangle)
    with pytest.raises(TypeError, match="robot: expected a ConvexPolygon"):
        DistanceProgram(4, 4).Solve("square", square)


def test_program_solver_failure_raises():
    options = SolverOptions()
    options.SetOption(ClarabelSolver.id(), "max_iter", 1)
    dut = DistanceProgram(4, 4, solver_options=options)
    with pytest.raises(RuntimeError, match="Clarabel failed with .*IterationLimit"):
        dut.Solve(unit_square([0, 0]), unit_square([3, 1]))


# ---------------------------------------------------------------------------
# Derivatives.
# ---------------------------------------------------------------------------

RADIUS = 4.0  # circle path radius [m]


def robot_on_circle(body, s):
    """Robot posed at arc length s on r(s) = R[cos(s/R), sin(s/R)], heading yaw."""
    phi = s / RADIUS
    r = RADIUS * np.array([math.cos(phi), math.sin(phi)])
    return body.posed(phi + np.pi / 2, r)


def circle_frame(s):
    phi = s / RADIUS
    r = RADIUS * np.array([math.cos(phi), math.sin(phi)])
    tangent = np.array([-math.sin(phi), math.cos(phi)])
    return r, tangent, 1.0 / RADIUS


@pytest.mark.parametrize("case", ["apart", "overlapping"])
def test_exact_derivatives_match_finite_differences(rng, case):
    # d(s, t) for a robot on a circle and an obstacle with constant velocity
    # and yaw rate about its centroid. Central differences with h = 1e-5:
    # truncation ~h^2 |d'''| ~ 1e-9 and rounding ~1e-16 * 5 m / h ~ 5e-11, so
    # 1e-7 is a safe tolerance. Samples whose witness features change within
    # the stencil (kinks of d) or with |d| < 0.05 m are skipped.
    h = 1e-5
    field = "distance" if case == "apart" else "signed_distance"
    checked = 0
    attempts = 0
    while checked < 25:
        attempts += 1
        assert attempts < 400, "too many skipped samples"
        robot_body = random_body(rng, size=0.5)
        obstacle_body = random_body(rng, size=0.5)
        v_o = rng.uniform(-1.0, 1.0, 2)  # m/s
        omega_o = rng.uniform(-1.0, 1.0)  # rad/s
        yaw0 = rng.uniform(-np.pi, np.pi)
        s0, t0 = rng.uniform(0.0, 2 * np.pi * RADIUS), rng.uniform(0.0, 3.0)
        offset = rng.uniform(1.0, 2.5) if case == "apart" else rng.uniform(0.0, 0.4)
        direction = rng.normal(size=2)
        c_at_t0 = circle_frame(s0)[0] + offset * direction / np.linalg.norm(direction)
        c0 = c_at_t0 - v_o * t0

        def obstacle_at(t):
            return obstacle_body.posed(yaw0 + omega_o * t, c0 + v_o * t)

        def result(s, t):
            return polygon_distance(robot_on_circle(robot_body, s), obstacle_at(t))

        def d(s, t):
            return getattr(result(s, t), field)

        center = result(s0, t0)
        stencil = [result(s0 + h, t0), result(s0 - h, t0),
                   result(s0, t0 + h), result(s0, t0 - h)]  # fmt: skip
        value = getattr(center, field)
        if (value <= 0.05) if case == "apart" else (value >= -0.05):
            continue
        if any(r.feature != center.feature for r in stencil):
            continue
        checked += 1
        r, tangent, f = circle_frame(s0)
        dut = distance_derivatives(
            center,
            path_point=r,
            path_tangent=tangent,
            yaw_per_length=f,
            obstacle_velocity=v_o,
            obstacle_yaw_rate=omega_o,
            obstacle_center=c0 + v_o * t0,
        )
        fd = numerical_distance_derivatives(d, s0, t0, step_s=h, step_t=h)
        assert dut.dd_ds == pytest.approx(fd.dd_ds, abs=1e-7)
        assert dut.dd_dt == pytest.approx(fd.dd_dt, abs=1e-7)
        # Bound (69): |dd/ds| <= 1 + delta_r f (r(s) is inside the robot).
        assert abs(dut.dd_ds) <= 1 + robot_body.diameter * f + 1e-12


def test_exact_derivatives_hand_case():
    # Robot: unit square centred on r = (0, 0), path tangent +x, turning at
    # f = 0.5 rad/m. Obstacle edge at x = 2 facing the robot: x* = corner or
    # edge point on x = 0.5; n = (-1, 0).
    robot = unit_square([0.0, 0.0])
    obstacle = unit_square([2.5, 0.0])
    res = polygon_distance(robot, obstacle)
    assert res.distance == pytest.approx(1.5)
    dut = distance_derivatives(
        res,
        path_point=[0.0, 0.0],
        path_tangent=[1.0, 0.0],
        yaw_per_length=0.5,
        obstacle_velocity=[-0.3, 0.7],
        obstacle_yaw_rate=0.0,
        obstacle_center=[2.5, 0.0],
    )
    # Translation along +x closes the gap at 1 m/m; the rotation term is
    # n . f k x (x* - r) = -(-f (x*_y)) = f x*_y.
    assert dut.dd_ds == pytest.approx(-1.0 + 0.5 * res.x_star[1], abs=1e-15)
    # Obstacle approaching at 0.3 m/s closes the gap at 0.3 m/s.
    assert dut.dd_dt == pytest.approx(-0.3, abs=1e-15)
    assert isinstance(dut, DistanceDerivatives)


def test_numerical_derivatives_analytic():
    # d(s, t) = sin(s) t^2: central differences are exact to h^2/6 * |d'''|.
    def d(s, t):
        return math.sin(s) * t**2

    dut = numerical_distance_derivatives(d, 0.7, 1.3, step_s=1e-4, step_t=1e-4)
    assert dut.dd_ds == pytest.approx(math.cos(0.7) * 1.3**2, abs=1e-8)
    assert dut.dd_dt == pytest.approx(math.sin(0.7) * 2 * 1.3, abs=1e-8)
    # A coarse step shows the O(h^2) error: the method really differences.
    coarse = numerical_distance_derivatives(d, 0.7, 1.3, step_s=0.5, step_t=0.5)
    assert abs(coarse.dd_ds - math.cos(0.7) * 1.3**2) > 1e-3


def test_derivatives_bad_inputs():
    res = polygon_distance(unit_square([0, 0]), unit_square([3, 0]))
    with pytest.raises(ValueError, match="step_s must be a finite positive"):
        numerical_distance_derivatives(lambda s, t: 0.0, 0.0, 0.0, step_s=0.0)
    with pytest.raises(ValueError, match="step_t must be a finite positive"):
        numerical_distance_derivatives(lambda s, t: 0.0, 0.0, 0.0, step_t=math.nan)
    with pytest.raises(ValueError, match="callable"):
        numerical_distance_derivatives(1.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="non-finite"):
        distance_derivatives(
            res,
            path_point=[0.0, math.nan],
            path_tangent=[1.0, 0.0],
            yaw_per_length=0.0,
            obstacle_velocity=[0.0, 0.0],
            obstacle_yaw_rate=0.0,
            obstacle_center=[3.0, 0.0],
        )


def test_parse_norm():
    assert parse_norm(2) == 2.0
    assert parse_norm(1.0) == 1.0
    assert parse_norm(np.inf) == math.inf
    assert parse_norm(" Inf ") == math.inf
    with pytest.raises(ValueError, match="unknown norm 0.5"):
        parse_norm(0.5)
