"""The s-t planner's own prediction of the obstacles (issue 23, the head-on
failures: docs/results/st_planner_robust.md): `st_planner.prediction`
(the estimator's model, or constant velocity from the estimate) and
`st_planner.acceleration_bound` (the set grows by a_max t^2 / 2).

Oracles: the closed forms p + v t and p + v t + a t^2 / 2 of the obstacle's
motion, written out here (not `predict_poses`); the covering claim checked
on random accelerations inside the bound.
"""

import numpy as np
import pytest

from pfs_drake.control.st_planner import StPlannerParams
from pfs_drake.estimation.kalman import EstimatorParams, initial_covariance
from pfs_drake.prediction.calibration import OccupancyPredictor
from pfs_drake.prediction.occupancy import predict_poses

# [x, y, vx, vy, ax, ay, yaw, yaw_rate]: a noisy acceleration estimate.
EST = np.array([1.0, 2.0, 1.5, -0.5, 0.3, -0.2, 0.4, 0.25])
TIMES = np.linspace(0.0, 8.0, 81)


def test_constant_velocity_prediction_leaves_the_acceleration_out():
    params = StPlannerParams(prediction="constant_velocity")
    assert params.planner_model == "constant_velocity"
    poses, _ = OccupancyPredictor(params).predict(
        EST, initial_covariance(EstimatorParams()), TIMES
    )
    np.testing.assert_allclose(poses[:, 0], 1.0 + 1.5 * TIMES, rtol=0, atol=1e-12)
    np.testing.assert_allclose(poses[:, 1], 2.0 - 0.5 * TIMES, rtol=0, atol=1e-12)
    np.testing.assert_allclose(poses[:, 2], 0.4 + 0.25 * TIMES, rtol=0, atol=1e-12)


def test_estimator_prediction_is_the_estimators_model():
    params = StPlannerParams(prediction="estimator")
    assert params.planner_model == params.prediction_model == "constant_acceleration"
    poses, _ = OccupancyPredictor(params).predict(
        EST, initial_covariance(EstimatorParams()), TIMES
    )
    half = 0.5 * TIMES**2
    np.testing.assert_allclose(poses[:, 0], 1.0 + 1.5 * TIMES + 0.3 * half, atol=1e-12)
    np.testing.assert_allclose(poses[:, 1], 2.0 - 0.5 * TIMES - 0.2 * half, atol=1e-12)


def test_acceleration_bound_adds_half_a_max_t_squared():
    base = StPlannerParams(prediction="constant_velocity")
    bounded = StPlannerParams(prediction="constant_velocity", acceleration_bound=0.2)
    P = initial_covariance(EstimatorParams())
    _, r0 = OccupancyPredictor(base).predict(EST, P, TIMES)
    dut = OccupancyPredictor(bounded)
    _, r1 = dut.predict(EST, P, TIMES)
    np.testing.assert_allclose(r1 - r0, 0.1 * TIMES**2, rtol=0, atol=1e-12)
    # The broad phase's bound is the largest radius, not inflation_max.
    assert dut.bound([r1]) == pytest.approx(r1.max())
    assert r1.max() > bounded.inflation_max


def test_bounded_set_covers_any_acceleration_inside_the_bound():
    """A true obstacle at p + v t + a t^2 / 2 with |a| <= a_max (random
    directions and sizes) lies inside the set around p + v t of an exact
    estimate (zero covariance: no spread, the bound alone covers it)."""
    a_max = 0.15
    params = StPlannerParams(prediction="constant_velocity", acceleration_bound=a_max)
    dut = OccupancyPredictor(params)
    rng = np.random.default_rng(23)
    for _ in range(200):
        truth = EST.copy()
        angle, size = rng.uniform(0, 2 * np.pi), a_max * np.sqrt(rng.uniform())
        truth[4:6] = size * np.array([np.cos(angle), np.sin(angle)])
        estimate = truth.copy()
        estimate[4:6] = rng.normal(0.0, 0.5, 2)  # what the estimator says
        poses, radius = dut.predict(estimate, np.zeros((8, 8)), TIMES)
        true_xy = (
            truth[:2]
            + truth[2:4] * TIMES[:, None]
            + 0.5 * truth[4:6] * TIMES[:, None] ** 2
        )
        # 1e-12 m: rounding of metre-sized sums.
        assert np.all(np.hypot(*(true_xy - poses[:, :2]).T) <= radius + 1e-12)


def test_bounded_set_is_the_inflated_one_without_a_bound():
    params = StPlannerParams(
        prediction="estimator", acceleration_bound=0.0, velocity_cover=False
    )
    P = initial_covariance(EstimatorParams())
    _, r = OccupancyPredictor(params).predict(EST, P, TIMES)
    _, sigma = predict_poses(EST, P, TIMES)
    np.testing.assert_array_equal(
        r, np.minimum(params.k_sigma * sigma, params.inflation_max)
    )


@pytest.mark.parametrize(
    "field, value, words",
    [
        ("prediction", "kalman", "st_planner.prediction"),
        ("acceleration_bound", -0.1, "st_planner.acceleration_bound"),
        ("acceleration_bound", float("nan"), "st_planner.acceleration_bound"),
    ],
)
def test_bad_prediction_settings_name_the_field(field, value, words):
    with pytest.raises(ValueError, match=words):
        StPlannerParams(**{field: value})


def _row_extents(occ):
    rows = np.flatnonzero(occ.any(axis=1))
    first = np.array([np.flatnonzero(occ[k])[0] for k in rows], int)
    last = np.array([np.flatnonzero(occ[k])[-1] for k in rows], int)
    return rows, first, last


def _majority(occ, s_prof):
    raise AssertionError("not reached: every case here has a sided knot")


def test_first_side_of_a_head_on_obstacle_going_by_a_waiting_robot():
    """A robot at rest at s = 1 m; an obstacle coming down the path from
    s = 4 m, beside the robot from knot 6 on (its cells at s <= 1 m, the
    robot not in them: it goes by on the tangent line). The obstacle is
    behind the robot at 5 of 9 occupied knots (the majority says pass);
    it was ahead first: yield. Once it has gone by (the next replan's first
    occupied knot is behind): pass."""
    from pfs_drake.control.st_planner import PASS, YIELD
    from pfs_drake.control.st_planner.sticky import first_side_decisions

    s_grid = np.arange(0.0, 5.01, 0.5)
    occ = np.zeros((10, len(s_grid)), bool)
    for k, s_lo in enumerate((3.5, 2.5, 1.5, None, None, 0.0, 0.0, 0.0, 0.0, 0.0)):
        if s_lo is not None:
            i = int(s_lo / 0.5)
            occ[k, i : i + 2] = True
    at_rest = np.full(10, 1.0)
    rows, first, last = _row_extents(occ)
    assert (s_grid[last] <= 1.0).sum() > (s_grid[first] >= 1.0).sum()  # majority: pass
    got = first_side_decisions([occ], at_rest, s_grid, _row_extents, _majority)
    assert got.tolist() == [YIELD]
    gone_by = np.vstack([occ[5:], np.zeros((5, len(s_grid)), bool)])
    got = first_side_decisions([gone_by], at_rest, s_grid, _row_extents, _majority)
    assert got.tolist() == [PASS]


def test_first_side_of_a_crossing_and_an_empty_occupancy():
    """A crossing occupying s in [2, 2.5] m at knots 3-5: a profile already
    beyond at knot 3 passes, one below it yields; no cells: NONE. A profile
    between two occupied intervals at every knot takes the majority's side."""
    from pfs_drake.control.st_planner import NONE, PASS, YIELD
    from pfs_drake.control.st_planner.sticky import first_side_decisions

    s_grid = np.arange(0.0, 5.01, 0.5)
    occ = np.zeros((8, len(s_grid)), bool)
    occ[3:6, 4:6] = True
    faster = np.minimum(np.linspace(1.0, 8.0, 8), 5.0)  # 4 m at knot 3
    slow = np.linspace(0.0, 1.4, 8)
    empty = np.zeros_like(occ)
    got = first_side_decisions(
        [occ, occ, empty], faster, s_grid, _row_extents, _majority
    )
    assert got.tolist() == [PASS, PASS, NONE]
    got = first_side_decisions([occ], slow, s_grid, _row_extents, _majority)
    assert got.tolist() == [YIELD]
    split = np.zeros_like(occ)
    split[2:4, [0, 9]] = True
    calls = []
    got = first_side_decisions(
        [split],
        np.full(8, 2.0),
        s_grid,
        _row_extents,
        lambda o, s: calls.append(1) or YIELD,
    )
    assert got.tolist() == [YIELD] and calls == [1]


def _first_side_by_loops(occ, s_prof, s_grid, clearance):
    """A second algorithm for `first_side_decisions` of one obstacle: knot
    by knot, the nearest occupied cell on each side of the profile by
    explicit loops; None where no knot is sided."""
    for k in range(occ.shape[0]):
        cells = [s_grid[i] for i in range(occ.shape[1]) if occ[k, i]]
        if not cells:
            continue
        if max(cells) <= s_prof[k] - clearance + 1e-12:
            return "pass"
        if min(cells) >= s_prof[k] + clearance - 1e-12:
            return "yield"
    return None


def test_side_clearance_ties_an_edge_in_the_robots_cell():
    """US101-4_1's flips (docs/real_scenes.md): a robot at rest at s = 1.1 m
    (between the cells at 1.0 and 1.5 m) and a neighbouring-lane car's set
    going by it from behind: at its first occupied knot the set's front is
    in the robot's own cell (at 1.0 m, 0.1 m behind it) on one replan and
    one cell further (1.5 m, straddling it) on the next; then it straddles
    the robot, then lies wholly ahead. Without a clearance the first replan
    reads pass and the second yield; with one cell (0.5 m) the edge is a tie
    and both read the knots where the set is ahead: yield."""
    from pfs_drake.control.st_planner import PASS, YIELD
    from pfs_drake.control.st_planner.sticky import first_side_decisions

    s_grid = np.arange(0.0, 5.01, 0.5)
    at_rest = np.full(8, 1.1)
    replans = []
    for front in (1.0, 1.5):
        occ = np.zeros((8, len(s_grid)), bool)
        occ[2, 1 : int(front / 0.5) + 1] = True
        occ[3:6, 1:5] = True  # 0.5 .. 2.0 m: the robot inside
        occ[6:8, 4:7] = True  # 2.0 .. 3.0 m: 0.9 m ahead
        replans.append(occ)
    no_clearance = [
        first_side_decisions([o], at_rest, s_grid, _row_extents, _majority)[0]
        for o in replans
    ]
    assert no_clearance == [PASS, YIELD]
    one_cell = [
        first_side_decisions(
            [o], at_rest, s_grid, _row_extents, _majority, clearance=0.5
        )[0]
        for o in replans
    ]
    assert one_cell == [YIELD, YIELD]
    for o in replans:
        assert _first_side_by_loops(o, at_rest, s_grid, 0.5) == "yield"


def test_a_profile_with_no_clear_knot_keeps_its_committed_side():
    """A set straddling the profile at every knot gives no side: with a
    clearance the committed side is kept (the majority only without one);
    with clearance 0 the majority decides, as before."""
    from pfs_drake.control.st_planner import NONE, PASS, YIELD
    from pfs_drake.control.st_planner.sticky import first_side_decisions

    s_grid = np.arange(0.0, 5.01, 0.5)
    occ = np.zeros((6, len(s_grid)), bool)
    occ[1:5, 2:6] = True  # 1.0 .. 2.5 m
    inside = np.full(6, 1.7)
    calls = []

    def majority(o, s):
        calls.append(1)
        return YIELD

    for committed, want, n_calls in (
        (PASS, PASS, 0),
        (YIELD, YIELD, 0),
        (NONE, YIELD, 1),
    ):
        calls.clear()
        got = first_side_decisions(
            [occ], inside, s_grid, _row_extents, majority, 0.5, [committed]
        )
        assert got.tolist() == [want] and len(calls) == n_calls, committed
    calls.clear()
    got = first_side_decisions(
        [occ], inside, s_grid, _row_extents, majority, 0.0, [PASS]
    )
    assert got.tolist() == [YIELD] and calls == [1]


@pytest.mark.parametrize("clearance", [0.0, 0.25, 0.5, 1.0])
def test_first_side_with_clearance_against_loops(clearance):
    """Random occupancies and profiles (seeded): the vectorized rule agrees
    with the knot-by-knot loops wherever a knot is sided."""
    from pfs_drake.control.st_planner import PASS, YIELD
    from pfs_drake.control.st_planner.sticky import first_side_decisions

    rng = np.random.default_rng(23)
    s_grid = np.arange(0.0, 5.01, 0.25)
    sided = 0
    for _ in range(300):
        occ = np.zeros((10, len(s_grid)), bool)
        for k in np.flatnonzero(rng.random(10) < 0.5):
            lo = rng.integers(0, len(s_grid) - 1)
            occ[k, lo : lo + rng.integers(1, 6)] = True
        s_prof = np.sort(rng.uniform(0.0, 5.0, 10))
        want = _first_side_by_loops(occ, s_prof, s_grid, clearance)
        got = first_side_decisions(
            [occ], s_prof, s_grid, _row_extents, lambda o, s: 0, clearance, [0]
        )[0]
        if not occ.any():
            continue
        expected = {"pass": PASS, "yield": YIELD, None: 0}[want]
        assert got == expected
        sided += want is not None
    assert sided > 100  # the cases exercise the sided branch


def test_bad_side_clearance_names_the_field():
    with pytest.raises(ValueError, match=r"st_planner\.side_clearance must be >= 0"):
        StPlannerParams(side_clearance=-1.0)


def _sides_by_loops(occ, s_prof, s_grid, clearance):
    """The set of sides ("pass", "yield") of all sided knots of one obstacle,
    by explicit loops (the second algorithm for `keep_crossed`)."""
    sides = set()
    for k in range(occ.shape[0]):
        cells = [s_grid[i] for i in range(occ.shape[1]) if occ[k, i]]
        if cells and max(cells) <= s_prof[k] - clearance + 1e-12:
            sides.add("pass")
        elif cells and min(cells) >= s_prof[k] + clearance - 1e-12:
            sides.add("yield")
    return sides


def test_a_creeping_plan_through_an_overtaking_set_keeps_its_committed_side():
    """The 54-car scene's flips at rest (docs/real_scenes.md): a creeping
    plan has a neighbouring-lane car's set 1 m behind it at the set's first
    knot (pass), then inside it, then the set 1 m ahead (yield): the
    profile runs through the set. With keep_crossed it keeps the committed
    side (either); without one, or without keep_crossed, the first sided
    knot's side (pass), as before."""
    from pfs_drake.control.st_planner import NONE, PASS, YIELD
    from pfs_drake.control.st_planner.sticky import first_side_decisions

    s_grid = np.arange(0.0, 8.01, 0.5)
    creep = np.linspace(3.0, 3.7, 8)
    occ = np.zeros((8, len(s_grid)), bool)
    occ[2, 2:5] = True  # 1.0 .. 2.0 m: 1.1 m behind the plan at 3.1 m
    occ[3:6, 5:9] = True  # 2.5 .. 4.0 m: the plan inside
    occ[6:8, 10:13] = True  # 5.0 .. 6.0 m: >= 1.4 m ahead
    assert _sides_by_loops(occ, creep, s_grid, 0.5) == {"pass", "yield"}
    for committed, want in ((YIELD, YIELD), (PASS, PASS), (NONE, PASS)):
        got = first_side_decisions(
            [occ], creep, s_grid, _row_extents, _majority, 0.5, [committed], True
        )
        assert got.tolist() == [want], committed
        got = first_side_decisions(
            [occ], creep, s_grid, _row_extents, _majority, 0.5, [committed]
        )
        assert got.tolist() == [PASS], committed


def test_keep_crossed_against_loops():
    """Random occupancies and profiles (seeded): with keep_crossed a profile
    with both sides among its sided knots (the loops' set) keeps the
    committed side; any other agrees with the rule without keep_crossed."""
    from pfs_drake.control.st_planner import PASS, YIELD
    from pfs_drake.control.st_planner.sticky import first_side_decisions

    rng = np.random.default_rng(230)
    s_grid = np.arange(0.0, 5.01, 0.25)
    crossed = 0
    for _ in range(300):
        occ = np.zeros((10, len(s_grid)), bool)
        for k in np.flatnonzero(rng.random(10) < 0.6):
            lo = rng.integers(0, len(s_grid) - 1)
            occ[k, lo : lo + rng.integers(1, 6)] = True
        if not occ.any():
            continue
        s_prof = np.sort(rng.uniform(0.0, 5.0, 10))
        committed = int(rng.choice([PASS, YIELD]))
        args = ([occ], s_prof, s_grid, _row_extents, lambda o, s: 0, 0.25)
        got = first_side_decisions(*args, [committed], True)[0]
        plain = first_side_decisions(*args, [committed])[0]
        if _sides_by_loops(occ, s_prof, s_grid, 0.25) == {"pass", "yield"}:
            assert got == committed
            crossed += 1
        else:
            assert got == plain
    assert crossed > 30  # the cases exercise the crossed branch


def test_bad_crossed_sides_names_the_field():
    with pytest.raises(ValueError, match=r"st_planner\.crossed_sides must be"):
        StPlannerParams(crossed_sides="both")
