"""The covering set's physics bounds (issue 23, the recorded scenes'
over-conservative covering set; docs/prediction.md, docs/real_scenes.md):
the speed bound `st_planner.obstacle_speed_max` and the unmeasured-velocity
rule `st_planner.unmeasured_velocity: confirm`
(`pfs_drake.prediction.covering`).

Oracles: seeded random states inside the k-sigma ellipses (through the
blocks' Cholesky factors, not the code under test) whose speed stays within
the bound (for an accelerating motion |v + a tau| is convex in tau, so its
largest value on [0, t] is at an end: checked exactly); the closed forms
r_p + V t (an estimate at rest with the prior's spread) and r_p + min(k
sigma_v, |v| + V) t (constant velocity, isotropic spread), each attained
by a constructed state; a Kalman prediction and update by hand (numpy, the
estimator's F, Q, R, P0 and H) for which covariances are unmeasured.
"""

import math

import numpy as np
import pytest

from pfs_drake.build import build_estimator_params, build_st_planner_params
from pfs_drake.config import SensorConfig, StPlannerConfig
from pfs_drake.control.st_planner import StPlannerParams
from pfs_drake.estimation.kalman import (
    initial_covariance,
    measurement_covariance,
    process_noise_covariance,
    transition_matrix,
)
from pfs_drake.estimator_config import EstimatorConfig
from pfs_drake.prediction.calibration import OccupancyPredictor
from pfs_drake.prediction.covering import covering_radius, covering_radius_stack

TIMES = np.linspace(0.0, 8.0, 41)
K = 2.0


def _inside(rng, S, k, n):
    """n points of the k-sigma ellipse {d : d^T S^-1 d <= k^2}, a quarter
    on its boundary (S's Cholesky factor)."""
    L = np.linalg.cholesky(S)
    angle = rng.uniform(0.0, 2 * np.pi, n)
    radius = k * np.sqrt(rng.uniform(0.0, 1.0, n))
    radius[: n // 4] = k
    return (L @ (np.stack([np.cos(angle), np.sin(angle)]) * radius)).T


def _covariance(rng, sigma_p, sigma_v, sigma_a=0.05):
    """A random 8x8 covariance with correlated 2x2 blocks of roughly these
    sigmas [m, m/s, m/s^2]."""
    P = np.zeros((8, 8))
    for i, s in ((0, sigma_p), (2, sigma_v), (4, sigma_a), (6, 0.01)):
        A = rng.normal(size=(2, 2)) * s
        P[i : i + 2, i : i + 2] = A @ A.T + (0.1 * s) ** 2 * np.eye(2)
    return P


@pytest.mark.parametrize("accelerating", [False, True])
def test_speed_bounded_radius_holds_every_speed_bounded_state(accelerating):
    """|p' + v' t (+ a' t^2 / 2) - c(t)| <= r_V(t) for p', v', a' inside
    their k-sigma ellipses around the estimate with |v' + a' tau| <= V on
    [0, t]; estimates at rest with the 40 m/s prior (the bound binds) and
    moving ones with a small spread (it does not)."""
    rng = np.random.default_rng(2023)
    V = 20.0
    kept = 0
    for case in range(12):
        # At rest with the prior's spread, moving with a wide spread (the
        # bound binds, |c(t) - p| matters) and with a settled one (it does
        # not bind).
        young = case % 3 == 0
        P = _covariance(rng, 0.05, (40.0, 10.0, 0.3)[case % 3])
        est = np.zeros(8)
        est[:2] = rng.uniform(-5, 5, 2)
        if not young:
            est[2:4] = rng.uniform(-12, 12, 2)
            est[4:6] = rng.uniform(-0.5, 0.5, 2) if accelerating else 0.0
        r = covering_radius(P, TIMES, K, 0.5, accelerating, est, V)
        n = 4000
        dp = _inside(rng, P[0:2, 0:2], K, n)
        dp *= np.minimum(1.0, 0.5 / np.linalg.norm(dp, axis=1))[:, None]  # the cap
        v = est[2:4] + _inside(rng, P[2:4, 2:4], K, n)
        a = (est[4:6] + _inside(rng, P[4:6, 4:6], K, n)) if accelerating else 0 * v
        t = TIMES[None, :, None]
        speed_ok = (np.linalg.norm(v, axis=1)[:, None] <= V) & (
            np.linalg.norm(v[:, None] + a[:, None] * t, axis=2) <= V
        )
        true = est[:2] + dp[:, None] + v[:, None] * t + 0.5 * a[:, None] * t * t
        centre = est[:2] + est[2:4] * t
        if accelerating:
            centre = centre + 0.5 * est[4:6] * t * t
        d = np.linalg.norm(true - centre, axis=2)
        # 1e-9 m: rounding of sums of up to ~200 m.
        assert np.all(np.where(speed_ok, d <= r[None] + 1e-9, True))
        kept += int(speed_ok.sum())
        # The bound never widens the covering radius.
        assert np.all(r <= covering_radius(P, TIMES, K, 0.5, accelerating) + 1e-12)
    assert kept > 10**5  # the oracle sampled many admissible states


def test_speed_bound_closed_forms_and_attainment():
    """At rest with the prior's spread: r_p + V t; moving at constant
    velocity with an isotropic spread: r_p + min(k sigma_v, |v| + V) t. A
    state on the disc's edge attains each (its speed exactly V)."""
    V, sp = 20.0, 0.03
    P = np.zeros((8, 8))
    P[0, 0] = P[1, 1] = sp**2
    P[2, 2] = P[3, 3] = 40.0**2
    rest = np.zeros(8)
    r = covering_radius(P, TIMES, K, np.inf, False, rest, V)
    np.testing.assert_allclose(r, K * sp + V * TIMES, rtol=1e-12)
    u = np.array([0.6, 0.8])
    edge = np.linalg.norm(K * sp * u + V * u * TIMES[:, None], axis=1)
    np.testing.assert_allclose(edge, r, rtol=1e-12)
    moving = np.zeros(8)
    moving[2:4] = [3.0, 4.0]  # |v| = 5 m/s
    for sv in (1.0, 10.0, 40.0):
        P[2, 2] = P[3, 3] = sv**2
        r = covering_radius(P, TIMES, K, np.inf, False, moving, V)
        np.testing.assert_allclose(r, K * sp + min(K * sv, 5.0 + V) * TIMES, rtol=1e-12)
    # K sv = 80 > |v| + V: the state at speed V against the estimate's
    # direction (inside the ellipse) is |v| + V from it per second.
    away = -V * moving[2:4] / 5.0
    d = np.linalg.norm(
        -K * sp * moving[2:4] / 5.0 + (away - moving[2:4]) * TIMES[:, None], axis=1
    )
    np.testing.assert_allclose(d, r, rtol=1e-12)


def test_unmeasured_tracks_and_the_estimators_covariances():
    """The estimator's own P0 (one measurement), predicted without an update
    (gated steps), is unmeasured: position term only with the rule; after
    one position update it is measured and gets the covering radius."""
    sensor = SensorConfig(rate_hz=10.0, sigma_xy=0.02)
    ep = build_estimator_params(sensor, EstimatorConfig(initial_velocity_sigma=40.0))
    dt = 0.1
    F, Q = transition_matrix(dt), process_noise_covariance(dt, ep)
    P = initial_covariance(ep)
    for _ in range(3):  # born, then two gated predictions
        # The position term: k sigma_p capped at 0.5 m (sigma_p grows with
        # each prediction: 0.02 m at birth, ~4 m after 0.1 s at 40 m/s).
        r_p = min(K * math.sqrt(np.linalg.eigvalsh(P[0:2, 0:2]).max()), 0.5)
        r = covering_radius(P, TIMES, K, 0.5, False, None, 0.0, 40.0)
        np.testing.assert_array_equal(r, np.full_like(TIMES, r_p))
        assert covering_radius(P, TIMES, K, 0.5)[-1] > 600.0  # without the rule
        P = F @ P @ F.T + Q
    H = np.zeros((3, 8))
    H[0, 0] = H[1, 1] = H[2, 6] = 1.0
    S = H @ P @ H.T + measurement_covariance(ep)
    Kg = P @ H.T @ np.linalg.inv(S)
    P = (np.eye(8) - Kg @ H) @ P
    P = 0.5 * (P + P.T)
    sigma_v = math.sqrt(np.linalg.eigvalsh(P[2:4, 2:4]).max())
    assert sigma_v < 1.0  # the second sample measured the velocity
    np.testing.assert_array_equal(
        covering_radius(P, TIMES, K, 0.5, False, None, 0.0, 40.0),
        covering_radius(P, TIMES, K, 0.5),
    )


def test_stacked_rows_equal_single_rows_with_the_bounds():
    rng = np.random.default_rng(7)
    covs = [_covariance(rng, 0.05, s) for s in (40.0, 0.3, 2.0, 40.0, 0.1)]
    covs[3][2, 2] += 1.0  # a prior grown by a prediction: still unmeasured
    ests = rng.normal(size=(5, 8)) * 5
    ests[4, 2] = np.nan  # a non-finite estimate: the covering radius kept
    for accelerating in (False, True):
        stack = covering_radius_stack(
            covs, TIMES, K, 0.5, accelerating, ests, 15.0, 40.0
        )
        for r, (cov, est) in enumerate(zip(covs, ests)):
            # The same operations element by element: equal, not close.
            np.testing.assert_array_equal(
                stack[r],
                covering_radius(cov, TIMES, K, 0.5, accelerating, est, 15.0, 40.0),
            )
        np.testing.assert_array_equal(
            stack[4], covering_radius(covs[4], TIMES, K, 0.5, accelerating)
        )


def test_the_planner_settings_reach_its_predicted_set():
    P = np.zeros((8, 8))
    P[0, 0] = P[1, 1] = 0.02**2
    P[2, 2] = P[3, 3] = 40.0**2
    est = np.zeros(8)
    config = StPlannerConfig(obstacle_speed_max=25.0)
    dut = OccupancyPredictor(
        build_st_planner_params(config, "constant_acceleration", 1.0)
    )
    _, radius = dut.predict(est, P, TIMES)
    np.testing.assert_allclose(radius, 2 * 0.02 + 25.0 * TIMES, rtol=1e-12)
    config = StPlannerConfig(unmeasured_velocity="confirm")
    params = build_st_planner_params(config, "constant_acceleration", 40.0)
    _, radius = OccupancyPredictor(params).predict(est, P, TIMES)
    np.testing.assert_allclose(radius, np.full_like(TIMES, 2 * 0.02), rtol=1e-12)
    # A measured track (sigma_v 0.3 m/s, below the prior) keeps the
    # covering radius; the rule is off by default.
    P[2, 2] = P[3, 3] = 0.3**2
    _, radius = OccupancyPredictor(params).predict(est, P, TIMES)
    np.testing.assert_allclose(radius, 2 * 0.02 + 2 * 0.3 * TIMES, rtol=1e-12)
    assert StPlannerConfig().unmeasured_velocity == "cover"
    assert StPlannerConfig().obstacle_speed_max == 0.0


@pytest.mark.parametrize(
    "field, value, match",
    [
        ("obstacle_speed_max", -1.0, "st_planner.obstacle_speed_max"),
        ("obstacle_speed_max", math.nan, "st_planner.obstacle_speed_max"),
        ("unmeasured_velocity", "ignore", "st_planner.unmeasured_velocity"),
        ("velocity_prior", 0.0, "estimator.initial_velocity_sigma"),
    ],
)
def test_bad_settings_name_the_field(field, value, match):
    with pytest.raises(ValueError, match=match):
        StPlannerParams(**{field: value})


def test_bad_speed_bound_in_the_function():
    with pytest.raises(ValueError, match="speed_max"):
        covering_radius(np.eye(8), TIMES, K, 0.5, False, np.zeros(8), -1.0)
    with pytest.raises(ValueError, match="needs the estimates"):
        covering_radius(np.eye(8), TIMES, K, 0.5, False, None, 10.0)


@pytest.mark.parametrize(
    "settings, match",
    [
        # The covering set's bounds would be dropped without a word.
        ({"occupancy": "calibrated", "obstacle_speed_max": 10.0}, "obstacle_speed_max"),
        (
            {"velocity_cover": False, "unmeasured_velocity": "confirm"},
            "unmeasured_velocity",
        ),
        # An empty young-and-measured window, and one that holds a newborn
        # track at the prior (1 m/s here).
        ({"stop_sigma_v": 0.05}, "stop_sigma_v"),
        ({"stop_sigma_v": 1.0}, "stop_sigma_v"),
    ],
)
def test_settings_that_would_be_ignored_are_refused(settings, match):
    with pytest.raises(ValueError, match=match):
        build_st_planner_params(
            StPlannerConfig(**settings), "constant_acceleration", 1.0
        )


def test_no_young_tracks_no_stop_window_check():
    # settle_sigma_v 0: no track is young, so the stop holds nothing and its
    # threshold is not checked against it.
    params = build_st_planner_params(
        StPlannerConfig(settle_sigma_v=0.0), "constant_acceleration", 1.0
    )
    assert params.stop_sigma_v > 0


def test_the_update_count_tells_a_coasted_track_from_a_newborn_one():
    """With counts (`OccupancyPredictor.set_updates`) `confirm` reads them:
    a track that coasted until its sigma_v passed the prior, but was
    updated before, keeps the covering radius (the sigma rule would call
    it unmeasured); a newborn one (count 0) gets its position term only;
    without counts the sigma rule holds as before."""
    P = np.zeros((8, 8))
    P[0, 0] = P[1, 1] = 0.02**2
    P[2, 2] = P[3, 3] = 41.0**2  # above the 40 m/s prior: coasted, or newborn
    est = np.zeros(8)
    config = StPlannerConfig(unmeasured_velocity="confirm")
    dut = OccupancyPredictor(build_st_planner_params(config, "constant_velocity", 40.0))
    position_only = np.full_like(TIMES, 2 * 0.02)
    covering = 2 * 0.02 + 2 * 41.0 * TIMES
    _, radius = dut.predict(est, P, TIMES, row=0)
    np.testing.assert_allclose(radius, position_only, rtol=1e-12)  # no counts
    dut.set_updates([12.0, 0.0])
    _, radius = dut.predict(est, P, TIMES, row=0)
    np.testing.assert_allclose(radius, covering, rtol=1e-12)
    _, radius = dut.predict(est, P, TIMES, row=1)
    np.testing.assert_allclose(radius, position_only, rtol=1e-12)
    # The stacked path (the planner's) gives the same rows.
    stack = dut.inflated_radius(
        np.ones((2, len(TIMES))), TIMES, [P, P], [est, est], rows=[0, 1]
    )
    np.testing.assert_allclose(stack, [covering, position_only], rtol=1e-12)
    # An unknown count (None) falls back to the sigma rule.
    dut.set_updates([None, 0.0])
    _, radius = dut.predict(est, P, TIMES, row=0)
    np.testing.assert_allclose(radius, position_only, rtol=1e-12)
