"""The s-t planner's options against the grazing head-on collisions (issue
23, docs/results/st_planner_robust.md): the covering radius of the
estimate's own uncertainty (`st_planner.velocity_cover`,
`pfs_drake.prediction.covering`), the young-track wall
(`st_planner.settle_sigma_v`, `control/st_planner/settle.py`) and the
graded look-ahead (`st_planner.lookahead_levels`).

Oracles: numpy's eigenvalues for the ellipses' semi-axes; random states
inside the k-sigma ellipses (drawn through the blocks' Cholesky factors,
not through the code under test) for the covering claim, with the
parallel extreme states that attain the bound; the worst-axis spread of
the extrapolation (`predict_poses`) that the bound must contain; hand-made
occupancy grids for the wall; the closed-form stopping distance v^2 / (2
a_brake), a_brake = U2 / m on a straight flat path, for the graded
look-ahead's terminal state.
"""

import dataclasses
import math

import numpy as np
import pytest
from test_st_planner import (
    EXACT,
    PARAMS,
    make_planner,
    straight,  # noqa: F401  (the module-scoped fixture)
)

from pfs_drake.control.st_planner import StPlannerParams
from pfs_drake.control.st_planner.params import _DOOMED_CONTACT, _SOFT
from pfs_drake.control.st_planner.settle import wall_cell, young
from pfs_drake.model.obstacle import ObstacleMotion
from pfs_drake.prediction.calibration import OccupancyPredictor
from pfs_drake.prediction.covering import block_sigma, covering_radius
from pfs_drake.prediction.occupancy import predict_poses

TIMES = np.linspace(0.0, 8.0, 41)
EST = np.array([1.0, 2.0, 1.5, -0.5, 0.3, -0.2, 0.4, 0.25])


def _random_covariance(rng, scale=0.1):
    L = rng.normal(size=(8, 8)) * scale
    return L @ L.T + 1e-6 * np.eye(8)


def test_block_sigma_is_the_longest_semi_axis():
    rng = np.random.default_rng(1)
    for _ in range(20):
        P = _random_covariance(rng)
        for block, i in (("position", 0), ("velocity", 2), ("acceleration", 4)):
            expect = math.sqrt(np.linalg.eigvalsh(P[i : i + 2, i : i + 2]).max())
            # Closed-form 2x2 eigenvalue against LAPACK: rounding only.
            assert block_sigma(P, block) == pytest.approx(expect, rel=1e-9)
        assert block_sigma(P.ravel(), "velocity") == block_sigma(P, "velocity")
    assert block_sigma(np.full((8, 8), np.inf), "velocity") == math.inf


def _inside(rng, S, k, n):
    """n points of the k-sigma ellipse {d : d^T S^-1 d <= k^2} (interior and
    boundary), through S's Cholesky factor."""
    L = np.linalg.cholesky(S)
    angle = rng.uniform(0.0, 2 * np.pi, n)
    radius = k * np.sqrt(rng.uniform(0.0, 1.0, n))
    radius[: n // 4] = k  # a quarter on the boundary
    u = np.stack([np.cos(angle), np.sin(angle)]) * radius
    return (L @ u).T


@pytest.mark.parametrize("accelerating", [False, True])
def test_covering_radius_holds_every_state_inside_the_ellipses(accelerating):
    """|dp + dv t (+ da t^2 / 2)| <= r(t) for dp, dv, da anywhere in their
    k-sigma ellipses (independent draws: the bound ignores correlations)."""
    rng = np.random.default_rng(23)
    k = 2.0
    for _ in range(10):
        P = _random_covariance(rng)
        r = covering_radius(P, TIMES, k, accelerating=accelerating)
        n = 400
        dp = _inside(rng, P[0:2, 0:2], k, n)
        dv = _inside(rng, P[2:4, 2:4], k, n)
        da = _inside(rng, P[4:6, 4:6], k, n) if accelerating else np.zeros((n, 2))
        t = TIMES[None, :, None]
        d = dp[:, None] + dv[:, None] * t + 0.5 * da[:, None] * t * t
        # 1e-12 m: rounding of metre-sized sums.
        assert np.all(np.linalg.norm(d, axis=2) <= r[None] + 1e-12)


def test_covering_radius_is_attained_and_capped():
    """Position and velocity errors along both blocks' longest axes, the
    same direction, reach r(t) exactly; the cap takes the position term
    only."""
    sp, sv = 0.03, 0.4
    P = np.zeros((8, 8))
    P[0, 0], P[1, 1] = sp**2, (0.5 * sp) ** 2
    P[2, 2], P[3, 3] = sv**2, (0.2 * sv) ** 2
    k = 2.0
    r = covering_radius(P, TIMES, k)
    np.testing.assert_allclose(r, k * sp + k * sv * TIMES, rtol=1e-12)
    capped = covering_radius(P, TIMES, k, position_cap=0.01)
    np.testing.assert_allclose(capped, 0.01 + k * sv * TIMES, rtol=1e-12)
    assert np.all(covering_radius(None, TIMES, k) == 0.0)
    unbounded = covering_radius(np.full((8, 8), np.inf), TIMES, k, 0.5)
    assert unbounded[0] == 0.5 and np.all(unbounded[1:] == np.inf)


@pytest.mark.parametrize(
    "model, accelerating",
    [("constant_velocity", False), ("constant_acceleration", True)],
)
def test_covering_radius_contains_the_k_sigma_extrapolation(model, accelerating):
    """r(t) >= k sigma(t), sigma(t) the worst-axis spread of the
    extrapolated position; equal when only the velocity is uncertain and
    isotropically so (sigma(t) = sigma_v t)."""
    rng = np.random.default_rng(5)
    k = 2.0
    for _ in range(20):
        P = _random_covariance(rng)
        _, sigma = predict_poses(EST, P, TIMES, model)
        r = covering_radius(P, TIMES, k, accelerating=accelerating)
        assert np.all(r >= k * sigma - 1e-12)
    P = np.zeros((8, 8))
    P[2, 2] = P[3, 3] = 0.3**2
    _, sigma = predict_poses(EST, P, TIMES, model)
    np.testing.assert_allclose(covering_radius(P, TIMES, k), k * sigma, atol=1e-12)


def test_velocity_cover_predictor_and_its_broad_phase_bound():
    P = np.zeros((8, 8))
    P[0, 0] = P[1, 1] = 0.02**2
    P[2, 2] = P[3, 3] = 0.3**2
    params = StPlannerParams(velocity_cover=True)
    dut = OccupancyPredictor(params)
    _, radius = dut.predict(EST, P, TIMES)
    np.testing.assert_allclose(
        radius, covering_radius(P, TIMES, params.k_sigma, params.inflation_max)
    )
    assert radius[-1] == pytest.approx(2 * 0.02 + 2 * 0.3 * 8.0)
    assert dut.bound([radius]) == pytest.approx(radius.max())
    # Off: k_sigma sigma(t) capped at inflation_max, as before.
    off = StPlannerParams(velocity_cover=False)
    _, capped = OccupancyPredictor(off).predict(EST, P, TIMES)
    assert capped.max() == pytest.approx(off.inflation_max)


@pytest.mark.parametrize(
    "changes, words",
    [
        (
            {
                "velocity_cover": True,
                "prediction": "estimator",
                "prediction_model": "ctrv",
            },
            "velocity_cover",
        ),
        ({"lookahead_levels": "deep"}, "lookahead_levels"),
        ({"settle_sigma_v": -0.1}, "settle_sigma_v"),
    ],
)
def test_bad_graze_settings_name_the_field(changes, words):
    with pytest.raises(ValueError, match=words):
        StPlannerParams(**changes)


# ------------------------------------------------------------------ wall
def test_young_tracks_by_their_velocity_sigma():
    settled, fresh = np.zeros((8, 8)), np.zeros((8, 8))
    settled[2, 2] = settled[3, 3] = 0.04**2
    fresh[2, 2], fresh[3, 3] = 0.01**2, 0.3**2  # the longest axis counts
    assert young([settled, fresh, None], 0.1).tolist() == [False, True, False]
    assert young([settled, fresh], 0.0).tolist() == [False, False]  # off


def test_wall_is_the_lowest_cell_a_young_track_touches_ahead():
    s_grid = np.arange(0.0, 5.01, 0.1)
    n_t = 11
    occ_young = np.zeros((n_t, len(s_grid)), dtype=bool)
    occ_young[7, 30:34] = True  # s = 3.0-3.3 m at knot 7
    occ_old = np.zeros_like(occ_young)
    occ_old[2, 12:14] = True  # a settled track lower down: not a wall
    assert wall_cell([occ_young, occ_old], [True, False], s_grid, 1.0) == 30
    assert wall_cell([occ_young, occ_old], [False, False], s_grid, 1.0) is None
    # Cells behind the robot do not count; its own cell and the next stay free.
    occ_young[3, 5:40] = True
    assert wall_cell([occ_young], [True], s_grid, 1.05) == 12


def _head_on(offline, v):
    """A box driving head-on along the straight path's axis, 9 m ahead."""
    return ObstacleMotion(position=(9.0, 0.0), velocity=(-v, 0.0), yaw=math.pi)


def test_young_track_keeps_the_robot_able_to_stop_short(straight):  # noqa: F811
    """A young head-on track (sigma_v 0.5 m/s) whose covering set reaches
    down the path: the plan from rest stays below the wall (the lowest cell
    its set touches); the same track settled: the robot moves further."""
    _, offline = straight
    params = dataclasses.replace(PARAMS, velocity_cover=True, settle_sigma_v=0.1)
    planner = make_planner(offline, params)
    motion = _head_on(offline, 0.3)
    P = EXACT.copy()
    P[2, 2] = P[3, 3] = 0.5**2
    occs, _, _ = planner.occupancy_levels([motion.state_at(0.0)], [P], s_min=0.0)
    wall = wall_cell(occs, [True], planner.s_grid, 0.0)
    assert wall is not None and 0 < planner.s_grid[wall] < 9.0
    plan = planner.plan(0.0, 0.0, 0.0, 0.0, [motion.state_at(0.0)], [P])
    # A position in [s_i, s_i+1] touches both cells: the plan stays below
    # the cell before the wall.
    assert plan.s.max() <= planner.s_grid[wall - 1] + 1e-9
    settled = P.copy()
    settled[2, 2] = settled[3, 3] = 0.04**2
    free = planner.plan(0.0, 0.0, 0.0, 0.0, [motion.state_at(0.0)], [settled])
    assert free.s.max() > planner.s_grid[wall]
    # No track: no wall (an absent obstacle is ignored).
    unknown = planner.plan(0.0, 0.0, 0.0, 0.0, [None], [None])
    assert unknown.s.max() > planner.s_grid[wall]


def test_graded_lookahead_ends_where_braking_stays_out_of_contact(straight):  # noqa: F811
    """Every state is doomed in the look-ahead's inflated set (all cells
    ahead occupied), only those whose escapes reach s_c in its contact set:
    one price lets the DP run the nominal past s_c; graded, the horizon
    ends where braking at U2 / m stops short of s_c."""
    _, offline = straight
    s_c = 3.0
    params = dataclasses.replace(PARAMS, lookahead_levels="graded")
    planner = make_planner(offline, params)
    n_s = len(planner.s_grid)
    soft = np.ones((40, n_s), dtype=bool)
    contact = np.zeros((40, n_s), dtype=bool)
    contact[:, planner.s_grid >= s_c] = True
    cells = np.zeros((planner.N + 1, n_s))
    s_ref = planner.reference(0.0, planner.initial_retiming())[0]
    sub = params.dp_substeps
    ends = {}
    for name, later in (
        ("one price", soft),
        ("graded", [(soft, _SOFT), (contact, _DOOMED_CONTACT)]),
    ):
        W = planner.dp_backward(cells, s_ref[::sub], None, 0.0, later, 0.0)
        s_l, v_l, _, _ = planner.dp_forward(W, 0.0, 0.0, 0.0)
        ends[name] = (float(s_l[-1]), float(v_l[-1]))
    assert ends["one price"][0] > s_c
    s_end, v_end = ends["graded"]
    a_brake = offline.robot.U2 / offline.robot.mass
    # One DP cell (ds) of slack: the escape profiles are checked on the grid.
    assert s_end + v_end**2 / (2 * a_brake) <= s_c + params.ds


def test_graded_lookahead_levels_nest(straight):  # noqa: F811
    """The graded look-ahead's four levels, priced in increasing order,
    each inside the one before; the half ring is the occupancy of a
    planner with half of k_sigma and of inflation_max (another route to the
    same set: both terms of the radius are linear in k_sigma)."""
    _, offline = straight
    params = dataclasses.replace(PARAMS, lookahead_levels="graded", velocity_cover=True)
    planner = make_planner(offline, params)
    motion = _head_on(offline, 0.4)
    P = EXACT.copy()
    P[2, 2] = P[3, 3] = 0.05**2
    levels = planner._lookahead([motion.state_at(0.0)], [P], 0.0)
    prices = [price for _, price in levels]
    assert prices == sorted(prices) and len(set(prices)) == 4
    for (outer, _), (inner, _) in zip(levels, levels[1:]):
        assert not np.any(inner & ~outer)
    assert levels[0][0].sum() > levels[1][0].sum() > levels[2][0].sum() > 0
    halved = dataclasses.replace(
        params, k_sigma=0.5 * params.k_sigma, inflation_max=0.5 * params.inflation_max
    )
    other = make_planner(offline, halved)
    times = other.tau[-1] + np.arange(1, 41) * 0.2
    soft = other.occupancy_levels([motion.state_at(0.0)], [P], times)[0][0]
    np.testing.assert_array_equal(levels[1][0], soft)
    # inflated: the one union, as before.
    plain = make_planner(
        offline, dataclasses.replace(params, lookahead_levels="inflated")
    )
    np.testing.assert_array_equal(
        plain._lookahead([motion.state_at(0.0)], [P], 0.0), levels[0][0]
    )


def test_velocity_cover_needs_a_straight_line_model_only_for_the_inflated_set():
    # The calibrated set learns its radius: a turning model is fine there.
    params = StPlannerParams(
        prediction="estimator", prediction_model="ctrv", occupancy="calibrated"
    )
    assert params.velocity_cover
    with pytest.raises(ValueError, match="velocity_cover: false"):
        StPlannerParams(prediction="estimator", prediction_model="imm")


@pytest.mark.parametrize("accelerating", [False, True])
def test_the_stacked_covering_radius_is_the_per_obstacle_one(accelerating):
    from pfs_drake.prediction.covering import covering_radius_stack

    rng = np.random.default_rng(11)
    covs = []
    for _ in range(7):
        A = rng.normal(size=(8, 8)) * rng.uniform(0.01, 1.0)
        covs.append(A @ A.T)
    covs[3] = np.full((8, 8), np.inf)  # an unbounded one
    covs[5][2, 3] = covs[5][3, 2] = np.nan
    times = np.arange(0, 81) * 0.1
    stack = covering_radius_stack(covs, times, 2.0, 0.5, accelerating)
    for r, cov in enumerate(covs):
        # The same operations element by element: equal, not close.
        np.testing.assert_array_equal(
            stack[r], covering_radius(cov, times, 2.0, 0.5, accelerating)
        )
    assert np.all(stack[3, 1:] == np.inf) and stack[3, 0] == 0.5
