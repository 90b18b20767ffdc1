"""The log's true distances (`monitors.signed_distances`, vectorised over the
rows) against the `CollisionMonitor` system they replace in the log, and
against shapely."""

import numpy as np
import pytest
from scipy.spatial import ConvexHull
from shapely.geometry import Polygon

from pfs_drake.model.geometry import ConvexPolygon
from pfs_drake.sim.monitors import CollisionMonitor, signed_distances

ROBOT = ConvexPolygon.from_box(0.7, 0.5)


def _random_polygon(rng, n):
    points = rng.normal(size=(n, 2))
    return ConvexPolygon.from_vertices(points[ConvexHull(points).vertices])


def _random_poses(rng, n):
    return np.column_stack([rng.uniform(-1.5, 1.5, (n, 2)), rng.uniform(-4, 4, n)])


@pytest.mark.parametrize("num_points", [4, 12])
def test_signed_distances_equal_the_monitor(num_points):
    rng = np.random.default_rng(num_points)
    obstacles = [_random_polygon(rng, num_points), ConvexPolygon.from_box(1.0, 0.3)]
    monitor = CollisionMonitor(ROBOT, obstacles)
    context = monitor.CreateDefaultContext()
    n = 400
    robot_pose = _random_poses(rng, n)
    obstacle_poses = [_random_poses(rng, n) for _ in obstacles]
    batch = np.array(
        [
            signed_distances(ROBOT, o, robot_pose, p)
            for o, p in zip(obstacles, obstacle_poses)
        ]
    )
    overlapping = 0
    for k in range(n):
        monitor.GetInputPort("robot_pose").FixValue(context, robot_pose[k])
        for j in range(len(obstacles)):
            monitor.GetInputPort(f"obstacle_{j}_pose").FixValue(
                context, obstacle_poses[j][k]
            )
        expected = monitor.GetOutputPort("distance").Eval(context)
        # Same formulas; the posed vertices may differ in the last bit (numpy's
        # matmul against einsum), distances of O(1 m) then by ~1e-15 m.
        np.testing.assert_allclose(batch[:, k], expected[1:], rtol=0, atol=1e-12)
        assert expected[0] == min(expected[1:])
        overlapping += int(np.any(expected[1:] < 0))
    # Both branches (apart: Euclidean distance; overlapping: the SAT depth) ran.
    assert 0.1 * n < overlapping < 0.9 * n


def test_signed_distances_against_shapely():
    rng = np.random.default_rng(3)
    obstacle = _random_polygon(rng, 9)
    n = 300
    robot_pose, obstacle_pose = _random_poses(rng, n), _random_poses(rng, n)
    d = signed_distances(ROBOT, obstacle, robot_pose, obstacle_pose)
    for k in range(n):
        r = Polygon(ROBOT.posed(robot_pose[k, 2], robot_pose[k, :2]).vertices)
        o = Polygon(obstacle.posed(obstacle_pose[k, 2], obstacle_pose[k, :2]).vertices)
        if r.intersects(o):
            assert d[k] <= 1e-12
        else:
            # shapely (GEOS) computes the exact Euclidean distance in floating
            # point: agreement to rounding of O(1 m) coordinates.
            assert d[k] == pytest.approx(r.distance(o), abs=1e-12)


def test_signed_distances_refuse_non_finite_poses():
    pose = np.zeros((2, 3))
    bad = pose.copy()
    bad[1, 0] = np.nan
    with pytest.raises(ValueError, match="finite poses"):
        signed_distances(ROBOT, ROBOT, pose, bad)


def test_stacked_monitor_equals_the_per_obstacle_ports():
    """The diagram's monitor reads all obstacles' poses and presences in two
    stacked ports: the same arithmetic on the same values as one port per
    obstacle (deterministic code, so bit for bit), absent obstacles +inf."""
    rng = np.random.default_rng(7)
    obstacles = [_random_polygon(rng, 5), ConvexPolygon.from_box(1.0, 0.3)] * 2
    lifetimes = [False, True, True, False]
    plain = CollisionMonitor(ROBOT, obstacles, lifetimes)
    stacked = CollisionMonitor(ROBOT, obstacles, lifetimes, stacked=True)
    assert not stacked.HasInputPort("obstacle_0_pose")
    plain_context, context = (
        plain.CreateDefaultContext(),
        stacked.CreateDefaultContext(),
    )
    absent = 0
    for k in range(200):
        robot = _random_poses(rng, 1)[0]
        poses = _random_poses(rng, len(obstacles))
        # Presences of obstacles without a lifetime are not read: 0 there.
        present = np.where(lifetimes, rng.integers(0, 2, len(obstacles)), 0.0)
        for dut, ctx in ((plain, plain_context), (stacked, context)):
            dut.GetInputPort("robot_pose").FixValue(ctx, robot)
        for j, flag in enumerate(lifetimes):
            plain.GetInputPort(f"obstacle_{j}_pose").FixValue(plain_context, poses[j])
            if flag:
                plain.GetInputPort(f"obstacle_{j}_present").FixValue(
                    plain_context, [present[j]]
                )
        stacked.GetInputPort("obstacle_poses").FixValue(context, poses.reshape(-1))
        stacked.GetInputPort("obstacle_presents").FixValue(context, present)
        expected = plain.GetOutputPort("distance").Eval(plain_context)
        np.testing.assert_array_equal(
            stacked.GetOutputPort("distance").Eval(context), expected
        )
        absent += int(np.isinf(expected[1:]).sum())
    assert absent > 0


def test_monitor_refuses_a_wrong_number_of_lifetime_flags():
    with pytest.raises(ValueError, match="has_lifetime: expected 2"):
        CollisionMonitor(ROBOT, [ROBOT, ROBOT], [True])
