"""The occupancy's narrow phase by bounds (prediction/narrow_phase.py,
issue 22) against the plain per-cell computation.

Oracles: `occupancy_levels_from_posed` on the whole grid (every cell's
separating-axis gap and vertex-edge distance, no classification) for the
kernel; the planner's `narrow_phase = "cells"` (the per-cell computation of
every candidate cell) and a second `occupancy_levels` call for the graded
look-ahead's half ring; shapely (used only here) for the distances behind
the bounds. The masks must be equal bit for bit: the classification
decides a cell only with a margin far above the plain computation's
rounding, so no cell can differ (module docstring of narrow_phase.py); the
tests put thresholds exactly on the bounds and on the cells' own distances
to probe that margin.
"""

import numpy as np
import pytest
import shapely
from conftest import with_boxes

import pfs_drake.prediction.narrow_phase as narrow
from pfs_drake.control.st_planner.occupancy import _StOccupancy
from pfs_drake.model.geometry import ConvexPolygon
from pfs_drake.prediction.narrow_phase import (
    inner_radius,
    levels_by_bounds,
    vertex_angle_factor,
)
from pfs_drake.prediction.occupancy import (
    occupancy_levels_from_posed,
    pose_footprints,
    pose_footprints_stack,
    signed_distance_pairs,
)

ROBOT = ConvexPolygon.from_vertices(
    [[-0.25, -0.17], [0.25, -0.17], [0.25, 0.17], [-0.25, 0.17]]
)


def _random_polygon(rng, n_vertices, size, offset=(0.0, 0.0)):
    """A convex polygon: the hull of points on an ellipse (n_vertices of
    them), moved by offset [m] from the body origin."""
    while True:
        angle = np.sort(rng.uniform(0.0, 2 * np.pi, n_vertices))
        axes = size * rng.uniform(0.3, 1.0, 2)
        pts = np.column_stack([axes[0] * np.cos(angle), axes[1] * np.sin(angle)])
        try:
            poly = ConvexPolygon.from_vertices(pts + np.asarray(offset))
        except ValueError:
            continue
        if len(poly.vertices) == n_vertices:
            return poly


def _robot_grid(n_s, shift=(0.0, 0.0), ds=0.1):
    """The robot posed along an arc (yaw following it), n_s cells ds apart."""
    s = np.arange(n_s) * ds
    radius = 6.0
    x = radius * np.sin(s / radius) + shift[0]
    y = radius * (1 - np.cos(s / radius)) + shift[1]
    return pose_footprints(ROBOT, x, y, s / radius)


def _kernel(robot, posed, rho_obstacle, kappa, t1, t2, t3):
    """levels_by_bounds on every cell: (contact, hard, soft, half)."""
    n_t, n_s = len(posed), len(robot)
    cells = (np.repeat(np.arange(n_t), n_s), np.tile(np.arange(n_s), n_t))
    return levels_by_bounds(
        robot,
        posed,
        cells,
        [np.zeros(n_t), t1, t2, t3],
        [t2, t2, t2, t3],
        t2,
        inner_radius(ROBOT),
        rho_obstacle,
        kappa,
    )


def _plain(robot, posed, t1, t2, t3):
    """The oracle: two whole-grid calls without classification."""
    contact, hard, soft = occupancy_levels_from_posed(robot, posed, t1, t2, core=0.0)
    half = occupancy_levels_from_posed(robot, posed, np.minimum(t1, t3), t3)[1]
    return contact, hard, soft, half


def _assert_same(got, want):
    for name, g, w in zip(("contact", "hard", "soft", "half"), got, want):
        np.testing.assert_array_equal(g, w, err_msg=name)


def _stack(rng, polygons, n_t, robot, spread, speed):
    """The polygons posed at n_t knots each, drifting from random points
    near the robot's cells."""
    k = len(polygons)
    start = robot.centres[rng.integers(len(robot), size=k)]
    start = start + rng.normal(0.0, spread, (k, 2))
    vel = rng.normal(0.0, speed, (k, 2))
    t = np.arange(n_t) * 0.1
    x = start[:, :1] + vel[:, :1] * t
    y = start[:, 1:] + vel[:, 1:] * t
    yaw = rng.uniform(-3, 3, (k, 1)) + rng.normal(0, 0.3, (k, 1)) * t
    posed = pose_footprints_stack(polygons, x, y, yaw)
    rho = np.repeat([inner_radius(p) for p in polygons], n_t)
    kappa = min(
        vertex_angle_factor(ROBOT.vertices),
        *(vertex_angle_factor(p.vertices) for p in polygons),
    )
    return posed, rho, kappa


def _bound_thresholds(robot, posed, rho, kappa, rng):
    """Per row thresholds lying exactly on a cell's plain distance, its disc
    bounds or its gap bound (each row one kind, one random cell)."""
    n_t, n_s = len(posed), len(robot)
    t_all = np.repeat(np.arange(n_t), n_s)
    s_all = np.tile(np.arange(n_s), n_t)
    d = signed_distance_pairs(robot, posed, s_all, t_all).reshape(n_t, n_s)
    diff = posed.centres[:, None, :] - robot.centres[None, :, :]
    centre = np.sqrt((diff**2).sum(axis=-1))
    lower = centre - (robot.radius + posed.radius[:, None])
    upper = centre - (inner_radius(ROBOT) + rho[:, None])
    gap = narrow.separating_gap(robot, posed, t_all, s_all).reshape(n_t, n_s)
    kinds = np.stack([d, lower, upper, gap / kappa, gap])
    cell = rng.integers(n_s, size=n_t)
    kind = rng.integers(len(kinds), size=n_t)
    values = np.abs(kinds[kind, np.arange(n_t), cell])
    return np.where(np.isfinite(values), values, 0.3)


@pytest.mark.parametrize("seed", range(8))
def test_random_configurations_match_the_plain_computation(seed):
    rng = np.random.default_rng(seed)
    robot = _robot_grid(60)
    polygons = [
        _random_polygon(rng, int(rng.integers(3, 7)), rng.uniform(0.1, 1.5))
        for _ in range(6)
    ]
    # Equal vertex counts per stack, as the planner groups them.
    for n_v in {len(p.vertices) for p in polygons}:
        group = [p for p in polygons if len(p.vertices) == n_v]
        posed, rho, kappa = _stack(rng, group, 20, robot, 1.0, 0.5)
        inflation = rng.uniform(0.0, 3.0, len(posed))
        t1 = np.full(len(posed), rng.uniform(0.0, 0.2))
        t2 = t1 + inflation
        t3 = t1 + 0.5 * inflation
        _assert_same(
            _kernel(robot, posed, rho, kappa, t1, t2, t3),
            _plain(robot, posed, t1, t2, t3),
        )


@pytest.mark.parametrize("seed", range(6))
def test_thresholds_exactly_on_the_bounds(seed):
    """Each row's thresholds equal some cell's plain distance, disc gap,
    inner-disc bound, gap or gap / kappa: the cells the classification
    must leave to the plain computation."""
    rng = np.random.default_rng(100 + seed)
    robot = _robot_grid(40)
    box = ConvexPolygon.from_vertices(
        [[-0.2, -0.1], [0.2, -0.1], [0.2, 0.1], [-0.2, 0.1]]
    )
    posed, rho, kappa = _stack(rng, [box] * 5, 16, robot, 0.5, 0.3)
    a = _bound_thresholds(robot, posed, rho, kappa, rng)
    b = _bound_thresholds(robot, posed, rho, kappa, rng)
    c = _bound_thresholds(robot, posed, rho, kappa, rng)
    t1, t2 = np.minimum(a, b), np.maximum(np.maximum(a, b), c)
    t3 = np.minimum(c, t2)
    _assert_same(
        _kernel(robot, posed, rho, kappa, t1, t2, t3),
        _plain(robot, posed, t1, t2, t3),
    )


def test_tangent_discs():
    """Obstacles placed with their enclosing disc, or their inner disc,
    exactly tangent to the robot's at a cell (and thresholds 0 and the
    clearance): the disc bounds sit on the thresholds."""
    robot = _robot_grid(30)
    box = ConvexPolygon.from_vertices(
        [[-0.14, -0.14], [0.14, -0.14], [0.14, 0.14], [-0.14, 0.14]]
    )
    r_o = float(np.sqrt((box.vertices**2).sum(axis=1)).max())
    rows = []
    for i in (3, 10, 17, 25):
        for radius in (
            robot.radius + r_o,
            inner_radius(ROBOT) + inner_radius(box),
            robot.radius + r_o + 0.05,
            inner_radius(ROBOT) + inner_radius(box) + 0.05,
        ):
            for angle in (0.0, 0.7, np.pi / 2, 2.0):
                c = robot.centres[i] + radius * np.array([np.cos(angle), np.sin(angle)])
                rows.append([c[0], c[1], angle])
    rows = np.array(rows)
    posed = pose_footprints(box, rows[:, 0], rows[:, 1], rows[:, 2])
    posed.radius = np.full(len(rows), posed.radius)
    rho = np.full(len(rows), inner_radius(box))
    kappa = vertex_angle_factor(box.vertices)
    for t1, t2 in ((0.0, 0.0), (0.0, 0.05), (0.05, 0.05), (0.05, 0.4)):
        t1 = np.full(len(rows), t1)
        t2 = np.full(len(rows), t2)
        _assert_same(
            _kernel(robot, posed, rho, kappa, t1, t2, t2),
            _plain(robot, posed, t1, t2, t2),
        )


@pytest.mark.parametrize(
    "clearance, inflation",
    [
        (0.0, 0.0),
        (1e-12, 1e-12),
        (1e-9, 2e-9),
        (0.05, 1e3),
        (0.05, 1e6),
        (0.05, np.inf),
    ],
)
def test_huge_and_tiny_radii(clearance, inflation):
    rng = np.random.default_rng(7)
    robot = _robot_grid(50)
    box = _random_polygon(rng, 4, 0.4)
    posed, rho, kappa = _stack(rng, [box] * 4, 12, robot, 0.4, 0.5)
    t1 = np.full(len(posed), clearance)
    t2 = t1 + inflation
    t3 = t1 + 0.5 * inflation
    _assert_same(
        _kernel(robot, posed, rho, kappa, t1, t2, t3),
        _plain(robot, posed, t1, t2, t3),
    )


def test_many_obstacles_far_coordinates_spikes_and_outside_origins(monkeypatch):
    """40 obstacles at once, 10 km from the origin (the rounding grows with
    the coordinates: the margin with it), thin spikes (small kappa) and
    bodies whose origin lies outside them (no inner disc); and the
    classification does skip work on wide sets."""
    rng = np.random.default_rng(3)
    shift = (1e4, -7e3)
    robot = _robot_grid(80, shift=shift)
    spike = ConvexPolygon.from_vertices([[0.0, -0.01], [0.6, 0.0], [0.0, 0.01]])
    outside = ConvexPolygon.from_vertices(
        [[0.5, 0.1], [0.9, 0.1], [0.9, 0.3], [0.5, 0.3]]
    )
    assert inner_radius(outside) == -np.inf
    assert vertex_angle_factor(spike.vertices) < 0.02
    triangles = [spike] + [_random_polygon(rng, 3, 0.5) for _ in range(19)]
    quads = [outside] + [_random_polygon(rng, 4, 0.8) for _ in range(19)]
    counts = {"gap": 0, "cells": 0}
    gap = narrow.separating_gap

    def counting_gap(robot, obstacle, t_idx, s_idx):
        counts["gap"] += len(t_idx)
        return gap(robot, obstacle, t_idx, s_idx)

    monkeypatch.setattr(narrow, "separating_gap", counting_gap)
    for group in (triangles, quads):
        posed, rho, kappa = _stack(rng, group, 15, robot, 0.8, 0.3)
        n = len(posed)
        t1 = np.full(n, 0.05)
        t2 = t1 + rng.uniform(0.5, 4.0, n)
        t3 = t1 + 0.5 * (t2 - t1)
        _assert_same(
            _kernel(robot, posed, rho, kappa, t1, t2, t3),
            _plain(robot, posed, t1, t2, t3),
        )
        counts["cells"] += n * len(robot)
    assert 0 < counts["gap"] < counts["cells"] / 2


@pytest.mark.parametrize("seed", range(4))
def test_bounds_hold_against_shapely(seed):
    """The bounds the classification rests on, on random polygon pairs:
    disc gap <= sd <= centre distance - inner radii, and for separated
    polygons kappa sd <= gap <= sd (sd from shapely when apart)."""
    rng = np.random.default_rng(200 + seed)
    for _ in range(200):
        p = _random_polygon(rng, int(rng.integers(3, 7)), rng.uniform(0.2, 1.0))
        q = _random_polygon(rng, int(rng.integers(3, 7)), rng.uniform(0.2, 1.0))
        a = pose_footprints(p, [0.0], [0.0], [rng.uniform(-3, 3)])
        b = pose_footprints(q, *rng.uniform(-2.0, 2.0, 2), [rng.uniform(-3, 3)])
        zero = np.zeros(1, int)
        sd = float(signed_distance_pairs(a, b, zero, zero)[0])
        gap = float(narrow.separating_gap(a, b, zero, zero)[0])
        centre = float(np.linalg.norm(a.centres[0] - b.centres[0]))
        # Rounding of metre-sized coordinates: ~1e-15 m; 1e-12 of slack.
        assert centre - a.radius - b.radius <= sd + 1e-12
        rho = inner_radius(p) + inner_radius(q)
        assert sd <= centre - rho + 1e-12
        if sd > 0.0:
            apart = shapely.distance(
                shapely.Polygon(a.vertices[0]), shapely.Polygon(b.vertices[0])
            )
            assert sd == pytest.approx(apart, abs=1e-12)
            kappa = min(
                vertex_angle_factor(p.vertices), vertex_angle_factor(q.vertices)
            )
            assert kappa * sd <= gap + 1e-12
            assert gap <= sd + 1e-12


def test_vertex_angle_factor_closed_forms():
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    assert vertex_angle_factor(square) == pytest.approx(np.sqrt(0.5), rel=1e-12)
    equilateral = np.array([[0, 0], [1, 0], [0.5, np.sqrt(3) / 2]])
    assert vertex_angle_factor(equilateral) == pytest.approx(0.5, rel=1e-12)
    hexagon = np.array(
        [[np.cos(a), np.sin(a)] for a in np.arange(6) * np.pi / 3], float
    )
    assert vertex_angle_factor(hexagon) == pytest.approx(np.sin(np.pi / 3), rel=1e-12)


def test_kernel_rejects_a_bad_kappa():
    robot = _robot_grid(5)
    posed = pose_footprints(ROBOT, [0.0], [0.0], [0.0])
    with pytest.raises(ValueError, match="kappa"):
        levels_by_bounds(
            robot,
            posed,
            ([0], [0]),
            [np.zeros(1)],
            [np.zeros(1)],
            np.zeros(1),
            0.1,
            0.1,
            0.0,
        )


# ------------------------------------------------------------ the planner
@pytest.fixture(scope="module")
def scene(case_study):
    """The case study plus 14 boxes near the path and crossing it (seeded)."""
    scenario, offline = case_study
    path = offline.path
    rng = np.random.default_rng(22)
    boxes = []
    for k in range(14):
        s = rng.uniform(0.15, 0.95) * path.length
        t = path.derivative(s)[:2]
        normal = np.array([-t[1], t[0]]) / np.linalg.norm(t)
        centre = (
            path.position(s)[:2] + rng.choice([-1, 1]) * rng.uniform(0.3, 1.5) * normal
        )
        heading = rng.uniform(0, 2 * np.pi)
        speed = rng.uniform(0.0, 0.3)
        boxes.append(
            (f"x{k}", centre, speed * np.array([np.cos(heading), np.sin(heading)]))
        )
    return with_boxes(scenario, boxes), offline


def _estimates(planner, rng, young: bool):
    """Estimates near the path; young: the velocity spread of a new track
    (metres-wide covering sets)."""
    path_xy = planner.robot_grid.centres
    estimates, covariances = [], []
    for j in range(len(planner.obstacles)):
        est = np.zeros(8)
        est[:2] = path_xy[rng.integers(len(path_xy))] + rng.normal(0, 0.8, 2)
        est[2:4] = rng.normal(0.0, 0.3, 2)
        est[6] = rng.uniform(-3, 3)
        sigma_v = rng.uniform(0.3, 2.0) if young else rng.uniform(0.005, 0.05)
        cov = np.diag([1e-3, 1e-3, sigma_v**2, sigma_v**2, 1e-4, 1e-4, 1e-3, 1e-3])
        estimates.append(est)
        covariances.append(cov)
    return estimates, covariances


@pytest.mark.parametrize("seed, young", [(0, False), (1, True), (2, False), (3, True)])
def test_planner_bounds_equal_cells_and_the_separate_half_pass(
    scene, seed, young, monkeypatch
):
    """Young tracks' metres-wide sets: whole blocks are classified."""
    import pfs_drake.control.st_planner.occupancy as st_occupancy
    from pfs_drake.sim.diagram import MakePfsDiagram

    whole = {"blocks": 0, "calls": 0}

    def counting(*args):
        inside, decided = narrow.classify_blocks(*args)
        # The first call of a pass is the 16-cell blocks', the second the
        # sub-blocks'.
        whole["calls"] += 1
        whole["blocks"] += int(np.count_nonzero(decided & inside[2]))
        return inside, decided

    monkeypatch.setattr(st_occupancy, "classify_blocks", counting)
    sc, offline = scene
    diagram, _ = MakePfsDiagram(sc, controller="st_planner", offline=offline)
    planner = diagram.GetSubsystemByName("pfs_controller").planner
    rng = np.random.default_rng(seed)
    estimates, covariances = _estimates(planner, rng, young)
    planner.prediction.observe(0.0, estimates, covariances)
    s_min = float(rng.uniform(0, 0.5 * planner.s_f))
    look = planner.tau[-1] + np.array([0.5, 1.0, 2.0])
    for times in (planner.tau, look):
        got = planner.occupancy_graded(estimates, covariances, times, s_min, (1.0, 0.5))
        half = planner.occupancy_levels(
            estimates, covariances, times, s_min=s_min, inflation_scale=0.5
        )[0]
        planner.narrow_phase = "cells"
        want = planner.occupancy_graded(
            estimates, covariances, times, s_min, (1.0, 0.5)
        )
        del planner.narrow_phase
        for g_level, w_level in zip(got[:3], want[:3]):
            for g, w in zip(g_level, w_level):
                np.testing.assert_array_equal(g, w)
        for g, w, h in zip(got[3][0], want[3][0], half):
            np.testing.assert_array_equal(g, w)
            np.testing.assert_array_equal(g, h)
        assert any(m.any() for m in got[0])
    assert whole["blocks"] > 0 or not young
    assert whole["calls"] % 2 == 0 and whole["calls"] > 0


def test_closed_loop_log_unchanged(scene, monkeypatch):
    """A run with the bounds (the default) and one with the per-cell
    computation: the same log, column for column, bit for bit (the
    occupancy masks are equal, so every later computation is the same
    deterministic arithmetic), the planner's wall-clock column aside; and
    the run did classify cells without the per-cell computation."""
    from pfs_drake.sim.simulate import simulate

    sc, offline = scene
    counts = {"bounds": 0, "gap": 0}
    levels, gap = narrow.levels_by_bounds, narrow.separating_gap

    def counting_levels(robot, obstacle, cells, *args):
        counts["bounds"] += len(cells[0])
        return levels(robot, obstacle, cells, *args)

    def counting_gap(robot, obstacle, t_idx, s_idx):
        counts["gap"] += len(t_idx)
        return gap(robot, obstacle, t_idx, s_idx)

    import pfs_drake.control.st_planner.occupancy as st_occupancy

    monkeypatch.setattr(st_occupancy, "levels_by_bounds", counting_levels)
    monkeypatch.setattr(narrow, "separating_gap", counting_gap)
    fast = simulate(sc, controller="st_planner", offline=offline)
    monkeypatch.setattr(_StOccupancy, "narrow_phase", "cells")
    plain = simulate(sc, controller="st_planner", offline=offline)
    assert fast.columns == plain.columns
    keep = [i for i, c in enumerate(fast.columns) if not c.endswith("_ms")]
    assert len(keep) < len(fast.columns)  # the timing column exists
    np.testing.assert_array_equal(fast.log[:, keep], plain.log[:, keep])
    assert 0 < counts["gap"] < counts["bounds"]


@pytest.mark.parametrize("which", ["robot", "obstacle"])
@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_a_non_finite_coordinate_makes_the_margin_infinite(which, bad):
    # A NaN robot cell once gave a NaN margin, whose comparisons marked every
    # separated cell free; an infinite margin leaves every cell to the plain
    # computation, whichever footprint holds the bad coordinate.
    from types import SimpleNamespace

    from pfs_drake.prediction.narrow_phase import classification_margin

    good = SimpleNamespace(centres=np.array([[1.0, 2.0], [3.0, -4.0]]))
    broken = SimpleNamespace(centres=np.array([[1.0, bad], [3.0, -4.0]]))
    robot, obstacle = (broken, good) if which == "robot" else (good, broken)
    assert classification_margin(robot, obstacle, 0.5) == np.inf
    assert np.isfinite(classification_margin(good, good, 0.5))


# ------------------------------------------------------------ unions only
@pytest.mark.parametrize("seed", range(6))
def test_known_unions_equal_the_plain_unions(seed, monkeypatch):
    """`levels_by_bounds` with `known` for some levels: those levels'
    union over the stacked obstacles (known OR the returned masks) is the
    plain union bit for bit, whatever `known` held before (then OR-ed in),
    the other levels' masks are the plain per-row ones, and fewer cells get
    the separating-axis gap than without `known` (the overlapping
    obstacles' cells are skipped: the test would not tell otherwise)."""
    rng = np.random.default_rng(300 + seed)
    robot = _robot_grid(50)
    n_v = int(rng.integers(3, 7))
    polygons = [_random_polygon(rng, n_v, rng.uniform(0.2, 1.2)) for _ in range(12)]
    n_t = 15
    # Small spread and speed: the obstacles' sets overlap.
    posed, rho, kappa = _stack(rng, polygons, n_t, robot, 0.4, 0.2)
    inflation = rng.uniform(0.0, 1.5, len(posed))
    t1 = np.full(len(posed), rng.uniform(0.0, 0.2))
    t2 = t1 + inflation
    t3 = t1 + 0.5 * inflation
    plain = _plain(robot, posed, t1, t2, t3)
    union_levels = [0, 1, 3] if seed % 2 else [0, 1, 2, 3]
    before = [
        rng.random((n_t, len(robot))) < 0.05 if level in union_levels else None
        for level in range(4)
    ]
    known = [None if b is None else b.copy() for b in before]
    counts = {"gap": 0}
    gap = narrow.separating_gap

    def counting_gap(robot, obstacle, t_idx, s_idx):
        counts["gap"] += len(t_idx)
        return gap(robot, obstacle, t_idx, s_idx)

    monkeypatch.setattr(narrow, "separating_gap", counting_gap)
    n_s = len(robot)
    cells = (np.repeat(np.arange(len(posed)), n_s), np.tile(np.arange(n_s), len(posed)))
    args = (
        robot,
        posed,
        cells,
        [np.zeros(len(posed)), t1, t2, t3],
        [t2, t2, t2, t3],
        t2,
        inner_radius(ROBOT),
        rho,
        kappa,
    )
    got = levels_by_bounds(*args, known)
    with_known = counts["gap"]
    counts["gap"] = 0
    levels_by_bounds(*args)
    assert with_known < counts["gap"]
    for level, name in enumerate(("contact", "hard", "soft", "half")):
        want = plain[level].reshape(len(polygons), n_t, n_s)
        if level in union_levels:
            union = known[level] | got[level].reshape(len(polygons), n_t, n_s).any(0)
            np.testing.assert_array_equal(
                union, before[level] | want.any(axis=0), err_msg=name
            )
            assert want.any(), name  # a level with occupied cells
        else:
            np.testing.assert_array_equal(got[level], plain[level], err_msg=name)


@pytest.mark.parametrize("mode", ["bounds", "cells"])
@pytest.mark.parametrize("seed, young", [(4, False), (5, True)])
def test_planner_unions_equal_the_lists_union(scene, seed, young, mode, monkeypatch):
    """`occupancy_graded(..., unions=...)`: each level asked as a union is
    the union of the level's per-obstacle masks (the default call's), and
    each other level is the default call's list, mask for mask."""
    from pfs_drake.sim.diagram import MakePfsDiagram

    sc, offline = scene
    diagram, _ = MakePfsDiagram(sc, controller="st_planner", offline=offline)
    planner = diagram.GetSubsystemByName("pfs_controller").planner
    monkeypatch.setattr(planner, "narrow_phase", mode, raising=False)
    rng = np.random.default_rng(seed)
    estimates, covariances = _estimates(planner, rng, young)
    planner.prediction.observe(0.0, estimates, covariances)
    s_min = float(rng.uniform(0, 0.3 * planner.s_f))
    names = ("soft", "hard", "contact")
    for times in (planner.tau, planner.tau[-1] + np.array([0.2, 1.0, 3.0])):
        lists = planner.occupancy_graded(
            estimates, covariances, times, s_min, (1.0, 0.5)
        )
        flat = [*lists[:3], lists[3][0]]
        for unions in (True, ("hard", "contact"), ("soft", "further_0")):
            got = planner.occupancy_graded(
                estimates, covariances, times, s_min, (1.0, 0.5), unions=unions
            )
            got = [*got[:3], got[3][0]]
            for name, g, w in zip((*names, "further_0"), got, flat):
                if unions is True or name in unions:
                    assert isinstance(g, np.ndarray), name
                    np.testing.assert_array_equal(g, np.logical_or.reduce(w), name)
                else:
                    assert len(g) == len(w)
                    for a, b in zip(g, w):
                        np.testing.assert_array_equal(a, b, name)
        assert np.logical_or.reduce(flat[0]).any()


def test_planner_unions_reject_an_unknown_level(scene, monkeypatch):
    from pfs_drake.sim.diagram import MakePfsDiagram

    sc, offline = scene
    diagram, _ = MakePfsDiagram(sc, controller="st_planner", offline=offline)
    planner = diagram.GetSubsystemByName("pfs_controller").planner
    called = []
    monkeypatch.setattr(planner, "_predict_all", lambda *a: called.append(a))
    n = len(planner.obstacles)
    with pytest.raises(ValueError, match=r"unions: unknown levels \['half'\]"):
        planner.occupancy_graded([None] * n, [None] * n, None, 0.0, (1.0,), ("half",))
    assert not called  # rejected before any work


def test_planner_unions_across_vertex_counts(scene):
    """Footprints of 3 to 6 vertices (one narrow-phase group per count, the
    known unions shared across the groups): each union level equals the
    union of the default call's lists."""
    from pfs_drake.control.st_planner.planner import StPlanner
    from pfs_drake.sim.diagram import MakePfsDiagram

    sc, offline = scene
    diagram, _ = MakePfsDiagram(sc, controller="st_planner", offline=offline)
    base = diagram.GetSubsystemByName("pfs_controller").planner
    rng = np.random.default_rng(11)
    polygons = [
        _random_polygon(rng, 3 + k % 4, rng.uniform(0.2, 0.6)) for k in range(12)
    ]
    planner = StPlanner(
        offline.path,
        offline.robot,
        offline.band,
        offline.optimal,
        offline.nominal,
        polygons,
        base.params,
        clearance=base.clearance,
    )
    estimates, covariances = _estimates(planner, rng, young=False)
    planner.prediction.observe(0.0, estimates, covariances)
    lists = planner.occupancy_graded(estimates, covariances, None, 0.0, (1.0, 0.5))
    unions = planner.occupancy_graded(
        estimates, covariances, None, 0.0, (1.0, 0.5), unions=True
    )
    for got, want in zip([*unions[:3], unions[3][0]], [*lists[:3], lists[3][0]]):
        np.testing.assert_array_equal(got, np.logical_or.reduce(want))
    occupied = [j for j, m in enumerate(lists[0]) if m.any()]
    assert len({len(polygons[j].vertices) for j in occupied}) >= 3
