import numpy as np
import pytest
from conftest import circle_path
from scipy.integrate import quad

from pfs_drake.model.path import CallableTerrain, GridTerrain, Path, PlaneTerrain


def test_circle_curvature_and_length():
    R = 3.0
    dut = circle_path(R)
    # Quintic interpolation of 49 samples of a circle: curvature error O(h^4)
    # ~1e-7 away from the ends (measured 1.3e-7); 1e-5 leaves margin.
    s = np.linspace(0.2, 0.8, 50) * dut.length
    np.testing.assert_allclose(dut.curvature(s), 1.0 / R, rtol=1e-5)
    np.testing.assert_allclose(dut.length, 1.5 * np.pi * R, rtol=1e-8)
    assert dut.max_speed_error() < 1e-6


def test_straight_line():
    dut = Path([[1.0, 2.0], [4.0, 6.0]])
    assert dut.length == pytest.approx(5.0, rel=1e-12)
    s = np.linspace(0, 5, 11)
    # Not exactly 0: the arc-length resampling leaves ~1e-12 m position noise,
    # which the second derivative of a 5 mm-knot spline amplifies to ~1e-9 /m.
    np.testing.assert_allclose(dut.curvature(s), 0.0, atol=1e-8)
    np.testing.assert_allclose(
        dut.position(s)[:, :2], np.array([1, 2]) + np.outer(s / 5, [3, 4]), atol=1e-9
    )
    np.testing.assert_allclose(dut.heading(s), np.arctan2(4, 3), atol=1e-10)


def test_arc_length_against_quadrature():
    # An S-shaped curve: the arc length of the planar spline by adaptive
    # quadrature (independent of our Gauss-Legendre + Newton resampling).
    wp = [[0, 0], [2, 1], [4, -1], [6, 0.5], [8, 0]]
    dut = Path(wp)
    from pfs_drake.model.path import _fit_planar

    chords = np.linalg.norm(np.diff(np.asarray(wp, float), axis=0), axis=1)
    planar = _fit_planar(np.asarray(wp, float), chords, None, None, "zero")
    d = planar.derivative(1)
    knots = planar.t[5:-5]
    total = sum(
        quad(lambda u: np.linalg.norm(d(u)), a, b, epsabs=1e-13)[0]
        for a, b in zip(knots[:-1], knots[1:])
    )
    assert dut.length == pytest.approx(total, rel=1e-10)
    assert dut.max_speed_error() < 1e-6
    # Waypoints lie on the re-parametrised path.
    s = np.linspace(0, dut.length, 20001)
    xy = dut.position(s)[:, :2]
    for p in wp:
        assert np.min(np.linalg.norm(xy - p, axis=1)) < 1e-3


def test_f_prime_against_finite_differences():
    dut = Path([[0, 0], [3, 1], [6, -1], [9, 0]], start_heading=0.0, end_heading=0.0)
    s = np.linspace(0.5, dut.length - 0.5, 30)
    h = 1e-4
    fd = (dut.f(s + h) - dut.f(s - h)) / (2 * h)
    # Central differences: truncation O(h^2 f''') ~1e-8, round-off ~1e-16/h.
    np.testing.assert_allclose(dut.f_prime(s), fd, atol=1e-6)
    fd_heading = (dut.heading(s + h) - dut.heading(s - h)) / (2 * h)
    np.testing.assert_allclose(dut.f(s), fd_heading, atol=1e-7)


def test_headings_and_extension():
    dut = Path(
        [[0, 0], [5, 5], [10, 0]], start_heading=np.pi / 2, end_heading=-np.pi / 2
    )
    assert dut.heading(0.0) == pytest.approx(np.pi / 2, abs=1e-8)
    assert dut.heading(dut.length) == pytest.approx(-np.pi / 2, abs=1e-8)
    # Beyond the end the path continues straight along the end tangent.
    end = dut.position(dut.length)
    np.testing.assert_allclose(
        dut.position(dut.length + 2.0), end + [0, -2.0, 0], atol=1e-8
    )


def test_terrain_plane():
    dut = Path([[0, 0], [5, 0], [10, 0]], terrain=PlaneTerrain(slope_x=0.1))
    assert dut.length == pytest.approx(np.sqrt(101.0), rel=1e-10)
    s = np.linspace(0, dut.length, 7)
    np.testing.assert_allclose(dut.z_prime(s), 0.1 / np.sqrt(1.01), rtol=1e-9)
    np.testing.assert_allclose(
        dut.normal(s), np.tile([-0.1, 0, 1] / np.sqrt(1.01), (7, 1)), atol=1e-12
    )


def test_terrain_grid_follows_heights():
    x = np.linspace(-1, 11, 25)
    y = np.linspace(-3, 3, 13)
    X, Y = np.meshgrid(x, y, indexing="ij")
    Z = 0.2 * np.sin(0.5 * X) * np.cos(0.3 * Y)
    terrain = GridTerrain(x, y, Z)
    dut = Path([[0, 0], [4, 1], [8, -1], [10, 0]], terrain=terrain)
    s = np.linspace(0, dut.length, 101)
    p = dut.position(s)
    np.testing.assert_allclose(p[:, 2], terrain.height(p[:, 0], p[:, 1]), atol=1e-6)
    assert dut.max_speed_error() < 1e-6
    # The tangent lies in the tangent plane: t . k = 0 to interpolation accuracy.
    assert np.max(np.abs(np.sum(dut.tangent(s) * dut.normal(s), axis=1))) < 1e-5


def test_angular_rate_flat_equals_f():
    dut = circle_path(2.0)
    s = np.array([1.0, 3.0])
    Omega, dOmega = dut.angular_rate(s)
    np.testing.assert_allclose(Omega[:, 2], dut.f(s))
    np.testing.assert_allclose(Omega[:, :2], 0.0)


def test_angular_rate_terrain_matches_flat_on_plane():
    # A zero-slope PlaneTerrain is not `is_flat`, so it takes the numerical
    # (finite-difference) branch; it must match the analytic flat rates,
    # including at the ends where the stencil is one-sided. Tolerances: the
    # central difference (step 1e-4) is O(step^2 f''') ~1e-8; one-sided at the
    # ends O(step f'') ~1e-5.
    slope = 0.2
    flat = Path([[0, 0], [3, 1], [6, -1], [9, 0]])
    tilted = Path(
        [[0, 0], [3, 1], [6, -1], [9, 0]],
        terrain=PlaneTerrain(slope_y=0.0, slope_x=0.0),
    )
    s = np.linspace(1, 8, 5)
    np.testing.assert_allclose(
        tilted.angular_rate(s)[0], flat.angular_rate(s)[0], atol=1e-7
    )
    np.testing.assert_allclose(
        tilted.angular_rate(s)[1], flat.angular_rate(s)[1], atol=1e-5
    )
    ends = np.array([0.0, flat.length])
    np.testing.assert_allclose(
        tilted.angular_rate(ends)[0], flat.angular_rate(ends)[0], atol=1e-4
    )
    cone = CallableTerrain(
        lambda x, y: slope * (np.hypot(x, y) - 3.0),
        lambda x, y: (slope * x / np.hypot(x, y), slope * y / np.hypot(x, y)),
    )
    banked = circle_path(3.0, terrain=cone)
    Omega, _ = banked.angular_rate(np.array([5.0]))
    # A horizontal circle of radius R: the frame turns about the vertical at 1/R.
    np.testing.assert_allclose(Omega[0], [0, 0, 1 / 3.0], atol=1e-6)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(waypoints=[[0, 0]]), "at least 2 waypoints"),
        (dict(waypoints=[[0, 0], [1, 1], [1, 1]]), "repeated"),
        (dict(waypoints=[[0, 0], [np.nan, 1]]), "finite"),
        (dict(waypoints=[0, 1, 2]), "(n, 2)"),
        (dict(waypoints=[[0, 0], [1, 0]], end_curvature="sharp"), "end_curvature"),
    ],
)
def test_bad_paths(kwargs, message):
    with pytest.raises(
        ValueError, match=message.replace("(", r"\(").replace(")", r"\)")
    ):
        Path(**kwargs)


def test_curvature_terms_are_the_points_fields_bit_for_bit():
    # The path dynamics integrate with `curvature_terms`; the log and the
    # controller read `point`: the two must be the same floats, not just close,
    # for the logs to stay identical (same operations in the same order).
    rng = np.random.default_rng(7)
    for dut in (
        Path([[0, 0], [3, 2], [6, -1], [9, 0]]),
        Path([[0, 0], [3, 2], [6, -1], [9, 0]], terrain=PlaneTerrain(0.1, 0.05)),
    ):
        grid = np.concatenate(
            [rng.uniform(-1.0, dut.length + 1.0, 500), [0.0, dut.length]]
        )
        for s in grid:
            q = dut.point(s)
            assert dut.curvature_terms(s) == (q.f, q.f_prime, q.z_prime)


def test_scalar_point_matches_vectorised():
    for dut in (
        Path([[0, 0], [3, 2], [6, -1], [9, 0]]),
        Path(
            [[0, 0], [3, 2], [6, -1], [9, 0]],
            terrain=PlaneTerrain(0.1, 0.05),
            theta_offset=0.3,
        ),
    ):
        for s in [-0.3, 0.0, 1.234, 5.0, dut.length, dut.length + 0.5]:
            q = dut.point(s)
            p, t = dut.position(s), dut.tangent(s)
            expected = [
                p[0],
                p[1],
                p[2],
                t[0],
                t[1],
                dut.theta(s),
                dut.f(s),
                dut.f_prime(s),
                dut.z_prime(s),
            ]
            # Both evaluate the same polynomial pieces: agreement to rounding.
            np.testing.assert_allclose(
                list(q), np.array(expected, float), rtol=1e-9, atol=1e-12
            )


def test_last_query_memo_returns_the_fresh_values():
    # `point` and `curvature_terms` keep the last s's answer (the systems of
    # one control tick ask for the same s). Oracle: a second Path built from
    # the same waypoints, queried once per s, never hitting its memo; the
    # memoised answers must be the same floats, whatever the order of the
    # queries (repeats, alternation between the two methods, s = -0.0 / 0.0).
    waypoints = [[0, 0], [3, 2], [6, -1], [9, 0]]
    dut = Path(waypoints, terrain=PlaneTerrain(0.1, 0.05))
    rng = np.random.default_rng(3)
    grid = list(rng.uniform(-1.0, dut.length + 1.0, 60)) + [0.0, -0.0, 0.0]
    for s in grid:
        fresh = Path(waypoints, terrain=PlaneTerrain(0.1, 0.05))
        expected_q, expected_terms = fresh.point(s), fresh.curvature_terms(s)
        for _ in range(2):
            assert dut.curvature_terms(s) == expected_terms
            assert dut.point(s) == expected_q
            assert dut.curvature_terms(s) == expected_terms
        np.testing.assert_array_equal(
            np.copysign(1.0, dut.point(s)), np.copysign(1.0, expected_q)
        )


def test_point_memo_is_bounded_and_returns_the_fresh_values():
    # `point` remembers its answers by s (a run asks once per control tick,
    # and the log's pose asks again for every row), up to _POINT_MEMO_SIZE
    # distinct s, then starts over. Oracle: a Path built afresh per query.
    from pfs_drake.model import path as path_module

    waypoints = [[0, 0], [3, 2], [6, -1], [9, 0]]
    dut = Path(waypoints)
    size = path_module._POINT_MEMO_SIZE
    grid = np.linspace(0.001, dut.length, size + 10).tolist()
    first = [dut.point(s) for s in grid]
    assert 0 < len(dut._points) <= size
    rng = np.random.default_rng(4)
    for k in rng.choice(len(grid), 20, replace=False).tolist():
        fresh = Path(waypoints).point(grid[k])
        assert dut.point(grid[k]) == fresh == first[k]
