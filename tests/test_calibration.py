"""The planner's predicted sets (prediction/calibration.py): the inflated
default against its formula, the adaptive conformal radius against ACI's
coverage bound and an empirical quantile, `coverage` on hand-made cases,
and `track_predictions` replaying a straight line."""

import math

import numpy as np
import pytest

from pfs_drake.control.st_planner import StPlannerParams
from pfs_drake.estimation.kalman import EstimatorParams, initial_covariance
from pfs_drake.prediction.calibration import (
    ACI_GAMMA,
    ACI_MIN_SCORES,
    ConformalRadius,
    OccupancyPredictor,
    coverage,
    track_predictions,
)
from pfs_drake.prediction.occupancy import predict_poses

EST = np.array([1.0, 2.0, 1.5, -0.5, 0.3, 0.2, 0.4, 0.25])


def test_inflated_is_the_capped_sigma_formula():
    params = StPlannerParams(prediction="estimator")
    dut = OccupancyPredictor(params)
    P = initial_covariance(EstimatorParams())
    t = np.linspace(0, 8, 81)
    poses, inflation = dut.predict(EST, P, t)
    ref_poses, sigma = predict_poses(EST, P, t)
    np.testing.assert_array_equal(poses, ref_poses)
    np.testing.assert_array_equal(
        inflation, np.minimum(params.k_sigma * sigma, params.inflation_max)
    )
    assert dut.bound([inflation]) == params.inflation_max
    dut.observe(0.0, [EST], [P])  # learns nothing in the inflated mode
    assert not dut._made


def test_calibrated_radius_before_scores_is_the_bounded_acceleration_one():
    params = StPlannerParams(
        occupancy="calibrated", occupancy_acceleration=0.8, prediction="estimator"
    )
    dut = OccupancyPredictor(params)
    P = initial_covariance(EstimatorParams())
    t = np.array([0.0, 1.0, 2.5])
    _, inflation = dut.predict(EST, P, t)
    _, sigma = predict_poses(EST, P, t)
    np.testing.assert_allclose(inflation, params.k_sigma * sigma + 0.4 * t * t)


def test_aci_long_run_coverage_meets_its_bound():
    # Gibbs & Candes (2021), Prop. 4.1: over T scores the error rate is
    # within (max(alpha_1, 1 - alpha_1) + gamma) / (gamma T) of alpha,
    # whatever the scores; here heavy-tailed and drifting ones.
    rng = np.random.default_rng(11)
    dut = ConformalRadius(1, 0.05)
    T = 6000
    errors = 0
    for k in range(T):
        score = rng.standard_cauchy() ** 2 * (1.0 + k / 2000.0)
        used = dut.radii[0] if np.isfinite(dut.radii[0]) else 0.0
        errors += score > used
        dut.update(0, score, used)
    bound = (0.95 + ACI_GAMMA) / (ACI_GAMMA * T)
    assert abs(errors / T - 0.05) <= bound, (errors / T, bound)


def test_aci_radius_is_the_conformal_quantile():
    dut = ConformalRadius(2, 0.1)
    scores = np.arange(1, ACI_MIN_SCORES + 20, dtype=float)
    for s in scores:
        dut.update(1, s, used_radius=np.inf)  # no error: alpha_h grows
    n = len(scores)
    alpha_h = 0.1 + ACI_GAMMA * 0.1 * n
    assert dut.alpha_h[1] == pytest.approx(alpha_h)
    level = math.ceil((n + 1) * (1 - alpha_h)) / n
    assert dut.radii[1] == np.sort(scores)[math.ceil(level * n) - 1]
    assert np.isnan(dut.radii[0])  # step 0 never scored


def test_coverage_hand_case():
    centres = np.zeros((4, 2, 2))
    truth = np.zeros((4, 2, 2))
    truth[:, 0, 0] = [0.1, 0.2, 0.3, 0.4]
    truth[:, 1, 0] = [1.0, 2.0, np.nan, 4.0]  # one absent
    radii = np.full((4, 2), 0.25)
    cov, err = coverage(centres, radii, truth)
    np.testing.assert_allclose(cov, [0.5, 0.0])
    np.testing.assert_allclose(err, [0.25, 2.0])
    with pytest.raises(ValueError, match="centres"):
        coverage(centres, radii[:, :1], truth)


def test_track_predictions_on_a_known_line():
    # A perfectly estimated constant-velocity line: errors 0, so every
    # set covers it, and the calibrated radius shrinks to 0 once scored.
    dt = 0.05
    times = np.arange(0, 12.0, dt)
    v = np.array([1.0, 0.5])
    est = np.zeros((1, len(times), 8))
    est[0, :, 0:2] = times[:, None] * v
    est[0, :, 2:4] = v
    cov = np.broadcast_to(np.eye(8) * 1e-6, (1, len(times), 8, 8))
    params = StPlannerParams(
        horizon=4.0, occupancy="calibrated", prediction_model="constant_velocity"
    )
    predictor = OccupancyPredictor(params)
    c, r, y, age = track_predictions(
        times,
        est,
        cov,
        np.ones((1, len(times)), bool),
        lambda j, t: np.asarray(t, float)[:, None] * v,
        predictor,
        0.1,
    )
    assert c.shape == (120, 41, 2)
    np.testing.assert_allclose(age, np.arange(120) * 0.1, atol=1e-9)
    np.testing.assert_allclose(c, y, atol=1e-12)
    cover, err = coverage(c, r, y)
    assert np.all(cover == 1.0) and np.all(err < 1e-12)
    # After >= ACI_MIN_SCORES scores per step the radius is the (zero) scores'.
    assert np.all(predictor.calibration.radii[1:21] < 1e-12)
