import numpy as np
import pytest
from shapely.geometry import Point, Polygon

from pfs_drake.model.geometry import ConvexPolygon


def test_from_vertices_any_order_and_duplicates(rng):
    square = [[0, 0], [1, 0], [1, 1], [0, 1]]
    for _ in range(5):
        points = np.array(
            square + [square[2], [0.5, 0.0]]
        )  # a repeat and an edge point
        dut = ConvexPolygon.from_vertices(points[rng.permutation(len(points))])
        assert dut.num_vertices == 4
        assert dut.area == pytest.approx(1.0)
        np.testing.assert_allclose(dut.centroid, [0.5, 0.5])
        # Counter-clockwise, unit outward normals, b consistent with the vertices.
        np.testing.assert_allclose(np.linalg.norm(dut.A, axis=1), 1.0)
        np.testing.assert_allclose(np.einsum("ij,ij->i", dut.A, dut.vertices), dut.b)


def test_half_planes_agree_with_shapely(rng):
    # Membership by A x <= b against shapely's point-in-polygon on random hulls.
    for _ in range(20):
        dut = ConvexPolygon.from_vertices(
            np.array([[0, 0], [2, 0], [2, 1], [0, 1]]) @ np.diag(rng.uniform(0.5, 2, 2))
            + rng.normal(size=2)
        ).posed(rng.uniform(-3, 3), rng.normal(size=2))
        ref = Polygon(dut.vertices)
        assert dut.area == pytest.approx(ref.area, rel=1e-12)
        for p in rng.normal(size=(50, 2)) * 2:
            if abs(ref.exterior.distance(Point(p))) > 1e-9:
                assert dut.contains(p) == ref.contains(Point(p))


def test_box_and_pose():
    dut = ConvexPolygon.from_box(0.52, 0.30)
    assert dut.area == pytest.approx(0.156)
    assert dut.diameter == pytest.approx(np.hypot(0.52, 0.30))
    posed = dut.posed(np.pi / 2, [1.0, 2.0])
    np.testing.assert_allclose(np.sort(posed.vertices[:, 0]), [0.85, 0.85, 1.15, 1.15])
    np.testing.assert_allclose(np.sort(posed.vertices[:, 1]), [1.74, 1.74, 2.26, 2.26])
    assert posed.contains([1.0, 2.0]) and not posed.contains([1.2, 2.0])


def test_posing_equals_the_separate_products_to_the_bit():
    # `posed` rotates vertices and normals in one stacked product; the oracle
    # is the two separate products of the definition (R v + p, R a, b + (R a).p).
    # Equal floats, not close ones: the logs of every reference run depend
    # on them.
    from pfs_drake.model.geometry import rotation_2d

    rng = np.random.default_rng(11)
    for n in (3, 4, 5, 8, 12):
        base = ConvexPolygon.from_vertices(
            np.column_stack(
                [
                    np.cos(np.linspace(0, 2 * np.pi, n, endpoint=False)),
                    np.sin(np.linspace(0, 2 * np.pi, n, endpoint=False)),
                ]
            )
            * rng.uniform(0.1, 2.0, 2)
        )
        for _ in range(200):
            yaw, p = rng.uniform(-7, 7), rng.normal(size=2) * 10
            dut = base.posed(yaw, p)
            R = rotation_2d(yaw)
            A = base.A @ R.T
            np.testing.assert_array_equal(dut.vertices, base.vertices @ R.T + p)
            np.testing.assert_array_equal(dut.A, A)
            np.testing.assert_array_equal(dut.b, base.b + A @ p)


@pytest.mark.parametrize(
    "vertices, message",
    [
        ([[0, 0], [1, 1], [2, 2]], "degenerate"),
        ([[0, 0], [1, 0], [0, 0]], "at least 3 distinct"),
        ([[0, 0], [2, 0], [2, 2], [1, 0.5], [0, 2]], "non-convex"),
        ([[0, 0], [1, np.inf], [0, 1]], "finite"),
        ([0, 1, 2], r"\(n, 2\)"),
    ],
)
def test_bad_polygons(vertices, message):
    with pytest.raises(ValueError, match=message):
        ConvexPolygon.from_vertices(vertices, name="footprint")


def test_bad_box():
    with pytest.raises(ValueError, match="positive"):
        ConvexPolygon.from_box(0.0, 1.0)
