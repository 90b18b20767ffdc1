"""Tests for pfs_drake.prediction.occupancy: the signed distance on the s-t grid.

Oracles: shapely (Polygon.distance for separated pairs, and the distance from
the origin to the boundary of the Minkowski difference R - O, built as shapely's
convex hull of the vertex differences, for the signed distance including the
penetration depth), and the project's closed form `polygon_distance`.
"""

import numpy as np
import pytest
import shapely
from scipy.spatial import ConvexHull

from pfs_drake.model.geometry import ConvexPolygon
from pfs_drake.model.path import Path
from pfs_drake.prediction import occupancy as occ
from pfs_drake.prediction.distance import polygon_distance
from pfs_drake.prediction.occupancy import (
    occupancy,
    occupancy_levels_from_posed,
    path_distance_grid,
    pose_footprints,
)

# Both sides are double-precision closed forms of the same quantity (shapely's
# GEOS distance and the hull's boundary distance); 1e-9 m is far above their
# rounding (~1e-14 m on metre-sized polygons) and far below any clearance.
TOL = 1e-9


def random_body(rng, size=0.4) -> ConvexPolygon:
    n = int(rng.integers(3, 8))
    points = size * rng.normal(size=(n, 2))
    return ConvexPolygon.from_vertices(points[ConvexHull(points).vertices])


def random_path(rng) -> Path:
    points = np.cumsum(rng.uniform(1.0, 3.0, size=(4, 2)), axis=0)
    return Path(points)


def shapely_signed(robot: ConvexPolygon, obstacle: ConvexPolygon) -> float:
    """Signed distance from the Minkowski difference R - O (shapely)."""
    diff = (robot.vertices[:, None, :] - obstacle.vertices[None, :, :]).reshape(-1, 2)
    hull = shapely.MultiPoint(diff).convex_hull
    origin = shapely.Point(0.0, 0.0)
    depth = hull.exterior.distance(origin)
    return -depth if hull.contains(origin) else depth


def posed_robot(path, body, s):
    q = path.point(s)
    return body.posed(q.theta, (q.x, q.y))


@pytest.mark.parametrize("seed", range(6))
def test_grid_matches_shapely_and_polygon_distance(seed):
    rng = np.random.default_rng(seed)
    path = random_path(rng)
    robot_body, obstacle_body = random_body(rng), random_body(rng)
    s = np.linspace(0.0, path.length, 23)
    # Obstacle poses scattered around the path so that about a third overlap.
    centres = path.position(rng.uniform(0.0, path.length, 17))[:, :2]
    poses = np.column_stack(
        [centres + rng.normal(scale=0.5, size=centres.shape), rng.uniform(-4, 4, 17)]
    )
    d = path_distance_grid(path, robot_body, obstacle_body, poses, s)
    assert d.shape == (17, 23)
    n_overlap = 0
    for k in range(len(poses)):
        obstacle = obstacle_body.posed(poses[k, 2], poses[k, :2])
        for i in range(len(s)):
            robot = posed_robot(path, robot_body, s[i])
            expected = shapely_signed(robot, obstacle)
            assert d[k, i] == pytest.approx(expected, abs=TOL)
            R, O = shapely.Polygon(robot.vertices), shapely.Polygon(obstacle.vertices)
            # Penetration sign: negative exactly where shapely sees an overlap
            # (touching pairs, distance 0, do not occur with random poses).
            assert (d[k, i] < 0) == R.intersects(O)
            if d[k, i] > 0:
                assert d[k, i] == pytest.approx(R.distance(O), abs=TOL)
            else:
                n_overlap += 1
            assert d[k, i] == pytest.approx(
                polygon_distance(robot, obstacle).signed_distance, abs=TOL
            )
    assert 0 < n_overlap < d.size  # both branches exercised


def test_occupancy_is_the_thresholded_grid():
    rng = np.random.default_rng(7)
    path = random_path(rng)
    robot_body, obstacle_body = random_body(rng), random_body(rng)
    s = np.linspace(0.0, path.length, 61)
    centres = path.position(rng.uniform(0.0, path.length, 31))[:, :2]
    poses = np.column_stack(
        [centres + rng.normal(scale=1.0, size=centres.shape), rng.uniform(-4, 4, 31)]
    )
    inflation = np.linspace(0.0, 0.5, 31)
    d = path_distance_grid(path, robot_body, obstacle_body, poses, s)
    occ = occupancy(path, robot_body, obstacle_body, poses, s, 0.2, inflation)
    expected = d < 0.2 + inflation[:, None]
    np.testing.assert_array_equal(occ, expected)
    assert 0 < occ.sum() < occ.size
    # A scalar inflation broadcasts over the rows.
    np.testing.assert_array_equal(
        occupancy(path, robot_body, obstacle_body, poses, s, 0.0, 0.1), d < 0.1
    )


def test_two_levels_are_the_two_thresholded_grids():
    rng = np.random.default_rng(11)
    path = random_path(rng)
    robot_body, obstacle_body = random_body(rng), random_body(rng)
    s = np.linspace(0.0, path.length, 61)
    centres = path.position(rng.uniform(0.0, path.length, 31))[:, :2]
    poses = np.column_stack(
        [centres + rng.normal(scale=1.0, size=centres.shape), rng.uniform(-4, 4, 31)]
    )
    inflation = np.linspace(0.0, 0.6, 31)
    d = path_distance_grid(path, robot_body, obstacle_body, poses, s)
    x, y, theta = path.pose_2d(s)
    robot = pose_footprints(robot_body, x, y, theta)
    obstacle = pose_footprints(obstacle_body, poses[:, 0], poses[:, 1], poses[:, 2])
    hard, soft = occupancy_levels_from_posed(robot, obstacle, 0.1, 0.1 + inflation)
    np.testing.assert_array_equal(hard, d < 0.1)
    np.testing.assert_array_equal(soft, d < 0.1 + inflation[:, None])
    assert 0 < hard.sum() < soft.sum() < soft.size
    with pytest.raises(ValueError, match="inner"):
        occupancy_levels_from_posed(robot, obstacle, 0.3, 0.2)


def test_bad_input_names_the_argument():
    rng = np.random.default_rng(1)
    path = random_path(rng)
    body = random_body(rng)
    s = np.linspace(0.0, path.length, 5)
    poses = np.zeros((3, 3))
    with pytest.raises(ValueError, match="poses"):
        path_distance_grid(path, body, body, np.zeros((3, 2)), s)
    with pytest.raises(ValueError, match="s must"):
        path_distance_grid(path, body, body, poses, np.zeros((2, 2)))
    with pytest.raises(TypeError, match="footprint"):
        path_distance_grid(path, body.vertices, body, poses, s)
    with pytest.raises(ValueError, match="inflation"):
        occupancy(path, body, body, poses, s, 0.1, np.zeros(4))
    with pytest.raises(ValueError, match="inflation"):
        occupancy(path, body, body, poses, s, 0.1, -np.ones(3))
    with pytest.raises(ValueError, match="clearance"):
        occupancy(path, body, body, poses, s, -0.1, 0.0)


def test_an_unbounded_covariance_gives_an_infinite_spread_not_nan():
    # A NaN radius would compare false everywhere and leave the inflated set
    # empty (smaller than the clearance set); inf is the unbounded spread.
    from pfs_drake.control.st_planner import StPlannerParams
    from pfs_drake.estimation.models import worst_axis_sigma
    from pfs_drake.prediction.calibration import OccupancyPredictor

    cov = np.array([np.eye(2), np.full((2, 2), np.inf), [[1.0, np.nan], [0.0, 1.0]]])
    np.testing.assert_array_equal(worst_axis_sigma(cov), [1.0, np.inf, np.inf])
    est = np.zeros(8)
    est[2] = 1.0
    P = np.full(64, np.inf)
    times = np.array([0.0, 1.0, 2.0])
    for prediction in ("constant_velocity", "estimator"):
        params = StPlannerParams(prediction=prediction, velocity_cover=False)
        _, radius = OccupancyPredictor(params).predict(est, P, times)
        # k_sigma sigma = inf, capped at inflation_max.
        np.testing.assert_array_equal(radius, np.full(3, params.inflation_max))


@pytest.mark.parametrize("seed", range(4))
def test_pair_broadcast_kernels_equal_the_per_pair_loops(seed):
    """`_gap_cells` / `_vertex_edge_d2_cells` on few cells broadcast every
    vertex-edge pair at once (`_gap_pairs`, `_vertex_edge_pairs`); on many,
    a loop of per-pair operations. Both run the same IEEE operations per
    element and exact minima / maxima, so they must agree bit for bit with
    each other and with the gathered reference forms `_gap` and
    `_vertex_edge_d2`, on either side of the size thresholds (and on no
    cells)."""
    rng = np.random.default_rng(seed)
    sizes = [
        0,
        1,
        occ._VERTEX_EDGE_PAIRS_MAX,
        occ._VERTEX_EDGE_PAIRS_MAX + 1,
        occ._GAP_PAIRS_MAX,
        occ._GAP_PAIRS_MAX + 1,
        3000,
    ]
    for _ in range(3):
        robot_body, obstacle_body = random_body(rng, 1.0), random_body(rng, 2.0)
        n_s, n_t = 60, 41
        robot = pose_footprints(
            robot_body, *rng.uniform(-3, 3, (2, n_s)), rng.uniform(-4, 4, n_s)
        )
        obstacle = pose_footprints(
            obstacle_body, *rng.uniform(-3, 3, (2, n_t)), rng.uniform(-4, 4, n_t)
        )
        for n in sizes:
            s_idx = rng.integers(0, n_s, n)
            t_idx = rng.integers(0, n_t, n)
            for P, Q, p, q in (
                (robot, obstacle, s_idx, t_idx),
                (obstacle, robot, t_idx, s_idx),
            ):
                gap = occ._gap_cells(P, Q, p, q)
                d2 = occ._vertex_edge_d2_cells(P, Q, p, q)
                assert gap.shape == d2.shape == (n,)
                np.testing.assert_array_equal(gap, occ._gap(P, Q, p, q))
                np.testing.assert_array_equal(d2, occ._vertex_edge_d2(P, Q, p, q))
                np.testing.assert_array_equal(occ._gap_pairs(P, Q, p, q), gap)
                np.testing.assert_array_equal(occ._vertex_edge_pairs(P, Q, p, q), d2)


def _posed_by_stacking(polygon, x, y, yaw):
    """The former `pose_footprints` (coordinate arrays stacked), kept as the
    oracle of the preallocated form."""
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    V, A = polygon.vertices, polygon.A
    vx = c * V[:, 0] - s * V[:, 1] + x[:, None]
    vy = s * V[:, 0] + c * V[:, 1] + y[:, None]
    ax = c * A[:, 0] - s * A[:, 1]
    ay = s * A[:, 0] + c * A[:, 1]
    offsets = polygon.b + ax * x[:, None] + ay * y[:, None]
    return (
        np.stack([vx, vy], axis=-1),
        np.stack([ax, ay], axis=-1),
        offsets,
        np.column_stack([x, y]),
    )


@pytest.mark.parametrize("n", [1, 7, 400])
def test_pose_footprints_equals_the_stacked_form(n):
    """The same arithmetic per element, written into preallocated arrays:
    equal bit for bit (and of the same shapes) to stacking the coordinate
    arrays; the list inputs and scalars of the signature still work."""
    rng = np.random.default_rng(n)
    body = random_body(rng, 1.5)
    x, y, yaw = rng.uniform(-50, 50, n), rng.uniform(-50, 50, n), rng.uniform(-7, 7, n)
    dut = pose_footprints(body, x, y, yaw)
    for got, want in zip(
        (dut.vertices, dut.normals, dut.offsets, dut.centres),
        _posed_by_stacking(body, x, y, yaw),
    ):
        assert got.shape == want.shape
        np.testing.assert_array_equal(got, want)
    assert dut.radius == float(np.sqrt((body.vertices**2).sum(axis=1)).max())
    one = pose_footprints(body, float(x[0]), float(y[0]), float(yaw[0]))
    np.testing.assert_array_equal(one.vertices, dut.vertices[:1])
    listed = pose_footprints(body, list(x), list(y), list(yaw))
    np.testing.assert_array_equal(listed.offsets, dut.offsets)
