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
    params = StPlannerParams(prediction="estimator", velocity_cover=False)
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


def _replay(params, est, truth, meas, period=0.1):
    """`track_predictions` of one obstacle: estimates `est` (n, 8) at the
    samples 0, period, ..., true positions `truth` (n, 2), measurements
    `meas` (n, 2) stamped at their sample (None: no measurements)."""
    n = len(est)
    times = np.arange(n) * period
    cov = np.broadcast_to(np.eye(8) * 1e-8, (1, n, 8, 8))
    m = None
    if meas is not None:
        m = np.zeros((1, n, 5))
        m[0, :, :2], m[0, :, 3], m[0, :, 4] = meas, 1.0, times
    predictor = OccupancyPredictor(params)

    def truth_at(j, t):
        k = np.rint(np.asarray(t, float) / period).astype(int)
        out = np.full((len(k), 2), np.nan)
        ok = k < n
        out[ok] = truth[k[ok]]
        return out

    out = track_predictions(
        times, est[None], cov, np.ones((1, n), bool), truth_at, predictor, period, m
    )
    return predictor, out


def test_measurement_scores_give_the_rayleigh_quantile():
    # Closed form: an obstacle at rest estimated exactly at the origin whose
    # true (= measured) position jitters i.i.d. N(0, s^2 I): the scores |z|
    # are Rayleigh(s), exchangeable, so every step's radius tends to the
    # 95 % quantile s sqrt(-2 ln 0.05) and the truth is covered 95 % of the
    # time. The estimate-based scores are 0 (the estimate never moves):
    # the set shrinks to nothing and covers almost none of the truth.
    rng = np.random.default_rng(5)
    s, n = 0.3, 3000
    truth = rng.normal(0.0, s, (n, 2))
    est = np.zeros((n, 8))
    base = dict(
        horizon=1.0, occupancy="calibrated", prediction_model="constant_velocity"
    )
    measured = StPlannerParams(**base, occupancy_scores="measurement")
    predictor, (c, r, y, _) = _replay(measured, est, truth, truth)
    q = s * math.sqrt(-2.0 * math.log(0.05))
    # ~3000 Rayleigh scores per step (400 kept): the empirical 95 % quantile
    # of 400 has a standard error of ~sqrt(0.05 * 0.95 / 400) / f(q) ~ 3 %
    # of q; ACI moves the level by a few gamma: 12 % covers both.
    np.testing.assert_allclose(predictor.calibration.radii[1:], q, rtol=0.12)
    cover, _ = coverage(c[200:], r[200:], y[200:])
    # ACI's bound over T = 2800 scores: (0.95 + gamma) / (gamma T) = 0.068.
    bound = (0.95 + ACI_GAMMA) / (ACI_GAMMA * (n - 200))
    assert np.all(np.abs(cover[1:] - 0.95) <= bound), cover
    estimated = StPlannerParams(**base)
    predictor, (c, r, y, _) = _replay(estimated, est, truth, None)
    cover, _ = coverage(c[200:], r[200:], y[200:])
    assert np.all(predictor.calibration.radii[1:] < 1e-3)  # k_sigma sigma_0 only
    assert np.all(cover[1:] < 0.05)


def test_measurements_are_scored_once_at_their_knot():
    params = StPlannerParams(
        horizon=1.0, occupancy="calibrated", occupancy_scores="measurement"
    )
    dut = OccupancyPredictor(params)
    P = np.eye(8) * 1e-8
    dut.observe(0.0, [EST], [P])
    dut.measure([(EST[0] + 1.0, EST[1], 0.05)])  # between knots: not scored
    dut.measure([(EST[0] + 1.0, EST[1], 0.05)])  # the same stamp again
    dut.observe(0.1, [EST], [P])
    assert all(len(q) == 0 for q in dut.calibration.scores)
    dut.measure([(0.0, 0.0, 0.2)])
    dut.measure([(0.0, 0.0, 0.2)])  # handed twice, scored once per prediction
    dut.observe(0.2, [EST], [P])
    # The predictions made at 0 and 0.1 s, at steps 2 and 1.
    assert [len(q) for q in dut.calibration.scores[:3]] == [0, 1, 1]
    c = predict_poses(EST, np.zeros(64), [0.1, 0.2], params.planner_model)[0]
    assert dut.calibration.scores[1][0] == pytest.approx(np.hypot(*c[0, :2]))
    assert dut.calibration.scores[2][0] == pytest.approx(np.hypot(*c[1, :2]))
    with pytest.raises(ValueError, match="occupancy_scores"):
        StPlannerParams(occupancy_scores="truth")
    with pytest.raises(ValueError, match="occupancy_warmup"):
        StPlannerParams(occupancy_warmup="none")


def test_pooled_warmup_is_floored_by_the_shorter_steps():
    params = StPlannerParams(
        horizon=2.0,
        occupancy="calibrated",
        occupancy_warmup="pooled",
        occupancy_acceleration=0.0,
    )
    dut = OccupancyPredictor(params)
    P = initial_covariance(EstimatorParams())
    t = dut.knots
    _, sigma = predict_poses(EST, P, t, params.planner_model)
    bound = params.k_sigma * sigma
    np.testing.assert_allclose(dut.radii(EST, P, t), bound)  # nothing calibrated
    # Steps 1 and 3 calibrated (radius 5 m and 7 m), the others not.
    dut.calibration.radii[1], dut.calibration.radii[3] = 5.0, 7.0
    now = params.k_sigma * sigma[0]
    expected = np.fmax(bound, [np.nan, 5, 5, 7] + [7] * (len(t) - 4))
    expected[[1, 3]] = [5.0 + now, 7.0 + now]  # their own radius (+ k sigma_0)
    np.testing.assert_allclose(dut.radii(EST, P, t), expected)


def test_conformal_quantile_meets_its_finite_sample_guarantee():
    # Split conformal (Vovk et al. 2005): with n exchangeable continuous
    # scores, a new one is at most the ceil((n + 1)(1 - alpha))-th smallest
    # with probability exactly k / (n + 1), k = ceil((n + 1)(1 - alpha)),
    # which is in [1 - alpha, 1 - alpha + 1 / (n + 1)). Monte Carlo over
    # seeded heavy-tailed draws (the guarantee holds whatever the law).
    rng = np.random.default_rng(23)
    alpha, trials = 0.05, 20000
    for n in (19, 50, 200):
        k = math.ceil((n + 1) * (1 - alpha))
        hits = 0
        for _ in range(trials):
            scores = rng.lognormal(0.0, 1.5, n + 1)
            hits += scores[-1] <= ConformalRadius.quantile(scores[:-1], alpha)
        # 4 binomial standard errors of the trials' mean.
        tol = 4 * math.sqrt(0.05 * 0.95 / trials)
        assert abs(hits / trials - k / (n + 1)) <= tol, (n, hits / trials)
        assert 1 - alpha <= k / (n + 1) < 1 - alpha + 1 / (n + 1)


def test_largest_of_few_scores_covers_n_over_n_plus_one():
    # Below ACI_MIN_SCORES the `scaled` warm-up takes a step's largest
    # score: a new exchangeable score exceeds the largest of n with
    # probability 1 / (n + 1).
    rng = np.random.default_rng(29)
    n, trials = 9, 20000
    hits = 0
    for _ in range(trials):
        dut = ConformalRadius(2, 0.05)
        scores = rng.exponential(1.0, n + 1)
        for s in scores[:-1]:
            dut.update(1, s, used_radius=0.0, adapt=False)
        assert np.isnan(dut.radii[1]) and np.isnan(dut.largest[0])
        hits += scores[-1] <= dut.largest[1]
    tol = 4 * math.sqrt(0.1 * 0.9 / trials)  # 4 binomial standard errors
    assert abs(hits / trials - n / (n + 1)) <= tol


# Diagonal: x and y independent, y's velocity the wider.
P_CV = np.diag([0.04, 0.01, 0.09, 0.25, 1, 1, 1, 1.0])
CV_MEASURED = dict(
    occupancy="calibrated",
    occupancy_scores="measurement",
    prediction="constant_velocity",
)


def _cv_spread(P, t):
    """Closed form of the worst-axis spread of p + v t under a diagonal
    covariance P (x, y independent): sqrt(max over the axes of
    P_pp + t^2 P_vv)."""
    sx = P[0, 0] + t * t * P[2, 2]
    sy = P[1, 1] + t * t * P[3, 3]
    return np.sqrt(np.maximum(sx, sy))


def test_scaled_warmup_grows_the_longest_radii_with_the_horizon():
    params = StPlannerParams(
        horizon=2.0,
        occupancy_warmup="scaled",
        occupancy_acceleration=0.0,
        **CV_MEASURED,
    )
    dut = OccupancyPredictor(params)
    P = P_CV
    t = dut.knots
    bound = params.k_sigma * _cv_spread(P, t)
    np.testing.assert_allclose(dut.radii(EST, P, t), bound)  # nothing scored
    # Step 2 calibrated at 3 m, step 4 has 3 scores (largest 9 m), step 6
    # one (20 m): beyond step 2 the radius is at least 3 t / t_2, beyond
    # the longest step with a score (6) at least 20 t / t_6, and steps 4
    # and 6 at least their largest score.
    dut.calibration.radii[2] = 3.0
    for h, s in ((4, 2.0), (4, 9.0), (4, 1.0), (6, 20.0)):
        dut.calibration.update(h, s, used_radius=0.0, adapt=False)
    grown = np.where(t > t[2], 3.0 * t / t[2], np.nan)
    grown = np.fmax(grown, np.where(t > t[6], 20.0 * t / t[6], np.nan))
    expected = np.fmax(bound, grown)
    expected[2] = 3.0  # its own radius (measurement scores: no sigma_0 term)
    expected[4] = max(expected[4], 9.0)
    expected[6] = max(expected[6], 20.0)
    assert expected[4] == 9.0 and expected[6] == 20.0  # the cases are live
    np.testing.assert_allclose(dut.radii(EST, P, t), expected, rtol=1e-12)
    # Between knots the nearest knot's radius (the planner asks at knots).
    np.testing.assert_allclose(
        dut.radii(EST, P, t[4:5] + 0.01), expected[4:5], rtol=1e-12
    )


def test_occupancy_floor_keeps_k_sigma_of_the_propagated_spread():
    P = P_CV
    for floor in (False, True):
        params = StPlannerParams(horizon=1.0, occupancy_floor=floor, **CV_MEASURED)
        dut = OccupancyPredictor(params)
        dut.calibration.radii[:] = 0.01  # every step calibrated, narrow
        r = dut.radii(EST, P, dut.knots)
        k_sigma = dut.k_sigma * _cv_spread(P, dut.knots)
        np.testing.assert_allclose(r, np.fmax(0.01, k_sigma) if floor else 0.01)


def test_scaled_warmup_keeps_aci_long_run_miss_rate_on_drifting_scores():
    # ACI's bound (Gibbs & Candes 2021, Prop. 4.1) over any window of T
    # scores: |mean err - alpha| <= (max(alpha_1, 1 - alpha_1) + gamma) /
    # (gamma T), plus h / T for the feedback of step h, which arrives h
    # replans late. Scores: an obstacle at rest estimated at the origin
    # whose true (= measured) position jitters with a spread drifting from
    # 0.1 m to 0.4 m; the scaled warm-up only sets the first radii.
    rng = np.random.default_rng(31)
    # 7800 scores: the bound is 0.024 + h / T, so a set at 97.5 % or
    # 92.5 % fails.
    n, skip = 8000, 200
    spread = 0.1 * (1.0 + 3.0 * np.arange(n) / n)
    truth = rng.normal(0.0, 1.0, (n, 2)) * spread[:, None]
    params = StPlannerParams(
        horizon=0.6,
        occupancy_warmup="scaled",
        occupancy_acceleration=0.0,
        **CV_MEASURED,
    )
    predictor, (c, r, y, _) = _replay(params, np.zeros((n, 8)), truth, truth)
    cover, _ = coverage(c[skip:], r[skip:], y[skip:])
    T = n - skip
    for h in range(1, len(cover)):
        bound = (0.95 + ACI_GAMMA) / (ACI_GAMMA * T) + h / T
        assert abs((1 - cover[h]) - 0.05) <= bound, (h, cover[h], bound)


def test_conformal_prior_is_the_order_statistic_per_step():
    """`conformal_prior` per step: the k-th smallest finite error, k =
    ceil((n + 1)(1 - alpha)) (an order statistic taken by sorting, the
    oracle); nan errors left out; a step with fewer than ACI_MIN_SCORES
    finite errors has none."""
    from pfs_drake.prediction.calibration import conformal_prior

    rng = np.random.default_rng(31)
    errors = rng.lognormal(0.0, 1.0, (120, 4))
    errors[rng.random((120, 4)) < 0.3] = np.nan
    errors[ACI_MIN_SCORES - 1 :, 3] = np.nan  # step 3: 19 errors at most
    alpha = 0.05
    got = conformal_prior(errors, alpha)
    for h in range(3):
        e = np.sort(errors[np.isfinite(errors[:, h]), h])
        k = math.ceil((len(e) + 1) * (1 - alpha))
        assert got[h] == e[k - 1], h
    assert np.isnan(got[3])
    with pytest.raises(ValueError, match="alpha"):
        conformal_prior(errors, 0.0)


def test_prior_at_knots_grows_in_proportion_beyond_its_last_step():
    from pfs_drake.prediction.calibration import prior_at_knots

    knots = np.arange(6) * 0.1
    np.testing.assert_allclose(prior_at_knots([1.0, 2.0], knots), [0, 1, 2, 3, 4, 5])
    np.testing.assert_allclose(
        prior_at_knots([1.0] * 9, knots), [0, 1, 1, 1, 1, 1]
    )  # longer than the knots: cut
    assert prior_at_knots([], knots) is None


@pytest.mark.parametrize("warmup", ["bound", "pooled", "scaled"])
def test_prior_is_the_least_warmup_radius_until_a_step_calibrates(warmup):
    """Before a step has its own scores its radius is at least the prior's
    (the warm-up's own where that is larger); once calibrated, its own
    ACI radius replaces both, prior or not."""
    common = dict(
        horizon=1.0,
        occupancy="calibrated",
        occupancy_scores="measurement",
        occupancy_warmup=warmup,
        occupancy_acceleration=0.0,
    )
    prior = [3.0, 0.0, 6.0]  # steps 1..3; beyond: 6 m x t / 0.3 s
    dut = OccupancyPredictor(StPlannerParams(**common, occupancy_prior=prior))
    plain = OccupancyPredictor(StPlannerParams(**common))
    P = initial_covariance(EstimatorParams())
    t = dut.knots
    want = np.fmax(plain.radii(EST, P, t), [0.0, 3.0, 0.0] + list(20.0 * t[3:]))
    np.testing.assert_allclose(dut.radii(EST, P, t), want)
    for d in (dut, plain):
        for _ in range(ACI_MIN_SCORES):
            d.calibration.update(2, 0.5, 1.0)
    got, own = dut.radii(EST, P, t), plain.radii(EST, P, t)
    assert got[2] == own[2] == dut.calibration.radii[2]
    assert got[3] >= 6.0  # step 3 still warming up: the prior holds


def test_occupancy_prior_from_a_config_and_bad_values():
    from pfs_drake.build import build_st_planner_params
    from pfs_drake.config import StPlannerConfig

    params = build_st_planner_params(
        StPlannerConfig(occupancy_prior=[1.0, 2.5]), "constant_velocity", 1.0
    )
    assert params.occupancy_prior == (1.0, 2.5)
    for bad in ([-1.0], [math.nan], "abc"):
        with pytest.raises(ValueError, match=r"st_planner\.occupancy_prior"):
            StPlannerParams(occupancy_prior=bad)
    # The prior's step must be the planner's (its h-th radius is at h steps).
    with pytest.raises(ValueError, match="occupancy_prior_step"):
        StPlannerParams(occupancy_prior=[1.0], dt_plan=0.05)
    ok = StPlannerParams(occupancy_prior=[1.0], dt_plan=0.05, occupancy_prior_step=0.05)
    assert ok.occupancy_prior == (1.0,)
    assert StPlannerParams(dt_plan=0.05).occupancy_prior == ()  # no prior: no check


@pytest.mark.parametrize("warmup", ["bound", "scaled"])
def test_envelope_grows_every_shorter_calibrated_radius(warmup):
    # Steps 2, 5 and 8 calibrated at 3, 4 and 1 m: with occupancy_envelope
    # every step h is at least r_h' t_h / t_h' for each calibrated h' < h
    # (the oracle: a loop over the pairs), also step 8 itself (1 m, below
    # step 2's 3 m grown to 12 m) and the steps between; step 2 keeps its own.
    common = dict(horizon=1.6, occupancy_acceleration=0.0, **CV_MEASURED)
    off = OccupancyPredictor(StPlannerParams(occupancy_warmup=warmup, **common))
    dut = OccupancyPredictor(
        StPlannerParams(occupancy_warmup=warmup, occupancy_envelope=True, **common)
    )
    t = dut.knots
    for p in (off, dut):
        p.calibration.radii[[2, 5, 8]] = [3.0, 4.0, 1.0]
    before = off.radii(EST, P_CV, t)
    expected = before.copy()
    for h in range(len(t)):
        for h0 in (2, 5, 8):
            if h0 < h:
                expected[h] = max(expected[h], off.calibration.radii[h0] * t[h] / t[h0])
    assert expected[8] == pytest.approx(12.0) and before[8] == 1.0  # live case
    assert expected[2] == 3.0
    np.testing.assert_allclose(dut.radii(EST, P_CV, t), expected, rtol=1e-12)
    # Nothing calibrated: no bound (the warm-up alone).
    fresh = OccupancyPredictor(
        StPlannerParams(occupancy_warmup=warmup, occupancy_envelope=True, **common)
    )
    np.testing.assert_allclose(
        fresh.radii(EST, P_CV, t),
        OccupancyPredictor(StPlannerParams(occupancy_warmup=warmup, **common)).radii(
            EST, P_CV, t
        ),
    )


def test_envelope_keeps_a_young_tracks_growing_errors_covered():
    # A regime change the delay hides: scores of step h arrive t_h after
    # their prediction. Errors e(t) = b t with b = 1 m/s for the first 2 s
    # of predictions, then b = 3 m/s. At t = 2.5 s the 2 s step holds only
    # the old predictions' scores (b = 1: 2 m), the 0.2 s step already the
    # new ones (b = 3: 0.6 m, i.e. 3 m/s). The envelope's bound at 2 s is
    # 0.6 * 2 / 0.2 = 6 m = the new error; without it the radius is 2 m.
    common = dict(horizon=2.0, occupancy_acceleration=0.0, **CV_MEASURED)
    for envelope, covered in ((False, False), (True, True)):
        dut = OccupancyPredictor(StPlannerParams(occupancy_envelope=envelope, **common))
        t = dut.knots
        h2, hs = int(round(2.0 / dut.dt)), int(round(0.2 / dut.dt))
        for _ in range(ACI_MIN_SCORES):
            dut.calibration.update(h2, 1.0 * t[h2], used_radius=np.inf)
            dut.calibration.update(hs, 3.0 * t[hs], used_radius=np.inf)
        r = dut.radii(EST, P_CV, t)
        assert bool(r[h2] >= 3.0 * t[h2] - 1e-12) == covered, (envelope, r[h2])
