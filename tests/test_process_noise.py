"""Tests for pfs_drake.estimation.process_noise and the estimator's gate on
motions its model describes (and on one it did not, before).

Oracles: the closed forms E[D3 p^2] = (11/20) q T^5 and E[D2 p^2] = (2/3) q
T^3 by Monte Carlo of the exactly discretized processes (seeded);
scipy.linalg.solve_discrete_are for the settled covariance; the chi-square
distribution (scipy.stats) for the gate's rejection rate of a consistent
filter, run through the estimator bank.
"""

import dataclasses

import numpy as np
import pytest
import scipy.linalg
import scipy.stats

from pfs_drake.build import build_st_planner_params
from pfs_drake.estimation.bank import STATUS_SIZE
from pfs_drake.estimation.estimator import EstimatorStatus
from pfs_drake.estimation.kalman import (
    MEASUREMENT_MATRIX,
    EstimatorParams,
    measurement_covariance,
    process_noise_covariance,
    transition_matrix,
)
from pfs_drake.estimation.models import linear_matrices
from pfs_drake.estimation.process_noise import (
    acceleration_psd_from_samples,
    jerk_psd_from_samples,
    steady_state_covariance,
    steady_velocity_sigma,
)
from pfs_drake.estimation.sensor import SensorParams
from pfs_drake.estimation.tracking import SimulateBankTracking
from pfs_drake.model.obstacle import TrajectoryMotion
from pfs_drake.st_planner_config import StPlannerConfig

S = {name: i for i, name in enumerate(EstimatorStatus.get_fields())}


def _white_jerk_tracks(q, dt, n_tracks, n_samples, rng, yaw_psd=0.01):
    """Sample tables [t, x, y, yaw] of the constant-acceleration model driven
    by white jerk of PSD q, exactly discretized (x_{k+1} = F x_k + w, w ~
    N(0, Q(dt)): the continuous process at the sample times)."""
    params = EstimatorParams(jerk_psd=q, yaw_acceleration_psd=yaw_psd)
    F, Q = transition_matrix(dt), process_noise_covariance(dt, params)
    L = np.linalg.cholesky(Q + 1e-30 * np.eye(8))
    tables = []
    for _ in range(n_tracks):
        x = np.zeros(8)
        x[2] = 10.0  # a car at 10 m/s: the differences drop the mean motion
        rows = []
        for k in range(n_samples):
            rows.append([k * dt, x[0], x[1], x[6]])
            x = F @ x + L @ rng.standard_normal(8)
        tables.append(np.array(rows))
    return tables


def test_third_differences_give_back_the_jerk_psd(rng):
    # 40 x 500 samples: ~2e4 third differences per axis, correlated over 3
    # lags, so the mean square has a relative sd of ~sqrt(2 x 5 / 4e4) =
    # 1.6 %; 6 % is ~4 sd.
    q, dt = 46.0, 0.1
    tables = _white_jerk_tracks(q, dt, 40, 500, rng)
    assert jerk_psd_from_samples(tables, dt) == pytest.approx(q, rel=0.06)


def test_second_differences_give_back_the_acceleration_psd(rng):
    q, dt = 0.4, 0.1
    params = EstimatorParams(acceleration_psd=q)
    F, Q = linear_matrices("constant_velocity", dt, params)
    keep = [0, 1, 2, 3]  # x, y, vx, vy (the CV model pins the acceleration)
    F, Q = F[np.ix_(keep, keep)], Q[np.ix_(keep, keep)]
    L = np.linalg.cholesky(Q)
    tables = []
    for _ in range(40):
        x, rows = np.array([0.0, 0.0, 12.0, 0.0]), []
        for k in range(500):
            rows.append([k * dt, x[0], x[1], 0.0])
            x = F @ x + L @ rng.standard_normal(4)
        tables.append(np.array(rows))
    assert acceleration_psd_from_samples(tables, dt) == pytest.approx(q, rel=0.06)


def test_constant_acceleration_and_irregular_steps_are_not_jerk():
    t = np.arange(0.0, 5.0, 0.1)
    smooth = np.stack([t, 3.0 + 10 * t + 1.5 * t**2, -2 * t - 0.5 * t**2, 0 * t], 1)
    # Third differences of a quadratic vanish (to rounding of ~1e-13 m).
    assert jerk_psd_from_samples([smooth], 0.1) < 1e-9
    # A gap (a missing sample) is not differenced across.
    gap = np.delete(smooth, 20, axis=0)
    gap[20:, 1] += 5.0  # a jump after the gap: would be a huge jerk
    assert jerk_psd_from_samples([gap], 0.1) < 1e-9
    with pytest.raises(ValueError, match="no obstacle has 4 samples"):
        jerk_psd_from_samples([smooth[:3]], 0.1)
    with pytest.raises(ValueError, match="dt"):
        jerk_psd_from_samples([smooth], 0.0)


@pytest.mark.parametrize(
    "params",
    [
        EstimatorParams(),  # the shipped sensor: 20 Hz, 2 cm
        EstimatorParams(rate_hz=10.0, jerk_psd=46.0, initial_velocity_sigma=40.0),
    ],
    ids=["shipped", "recorded"],
)
def test_steady_state_matches_scipy_dare(params):
    F, Q = (
        transition_matrix(params.period),
        process_noise_covariance(params.period, params),
    )
    H, R = np.array(MEASUREMENT_MATRIX), measurement_covariance(params)
    # The predictor-form DARE: P = F P F^T - F P H^T (H P H^T + R)^-1 H P F^T + Q.
    want = scipy.linalg.solve_discrete_are(F.T, H.T, Q, R)
    got = steady_state_covariance(params)
    # The iteration stops at a relative step of 1e-12; the DARE solver's
    # own residual is ~1e-12 relative for these conditionings.
    np.testing.assert_allclose(got, want, rtol=1e-7, atol=1e-12 * np.max(want))
    assert steady_velocity_sigma(params) == pytest.approx(
        np.sqrt(np.max(np.linalg.eigvalsh(want[2:4, 2:4]))), rel=1e-7
    )


def test_constant_velocity_steady_state_matches_scipy_on_its_states():
    params = EstimatorParams(model="constant_velocity", rate_hz=10.0)
    F, Q = linear_matrices("constant_velocity", params.period, params)
    keep = [0, 1, 2, 3, 6, 7]  # the pinned acceleration left out
    H, R = np.array(MEASUREMENT_MATRIX)[:, keep], measurement_covariance(params)
    want = scipy.linalg.solve_discrete_are(
        F[np.ix_(keep, keep)].T, H.T, Q[np.ix_(keep, keep)], R
    )
    got = steady_state_covariance(params)
    np.testing.assert_allclose(got[np.ix_(keep, keep)], want, rtol=1e-7, atol=1e-15)
    assert np.all(got[4:6] == 0) and np.all(got[:, 4:6] == 0)


def test_imm_settles_as_its_slowest_model():
    # The mixture can weight its constant-acceleration filter fully, so the
    # imm's settled spread is the largest of its models' (each the DARE's,
    # tested above); on a recorded sensor the CA filter's is ~2x the CV's.
    params = EstimatorParams(
        model="imm", rate_hz=10.0, jerk_psd=46.0, initial_velocity_sigma=40.0
    )
    each = [
        steady_velocity_sigma(dataclasses.replace(params, model=m))
        for m in ("constant_acceleration", "constant_velocity", "ctrv")
    ]
    assert steady_velocity_sigma(params) == max(each)
    assert max(each) == each[0] > each[1]
    with pytest.raises(ValueError, match="imm has no single steady state"):
        steady_state_covariance(params)


def test_settle_factor_is_the_shipped_threshold_on_the_shipped_sensor():
    # 2.6 x the shipped sensor's settled sigma_v is the shipped 0.1 m/s.
    config = StPlannerConfig(settle_factor=2.6)
    params = build_st_planner_params(
        config, "constant_acceleration", 1.0, EstimatorParams()
    )
    assert params.settle_threshold == pytest.approx(0.1, rel=0.01)
    # On a recorded scene's sensor it follows the filter's settled spread.
    recorded = EstimatorParams(rate_hz=10.0, jerk_psd=46.0, initial_velocity_sigma=40)
    params = build_st_planner_params(config, "constant_acceleration", 40.0, recorded)
    assert params.settle_threshold == pytest.approx(
        2.6 * steady_velocity_sigma(recorded), rel=1e-12
    )
    with pytest.raises(ValueError, match="settle_factor"):
        build_st_planner_params(config, "constant_acceleration", 1.0)
    # The default (0): the fixed settle_sigma_v, the settled sigma not needed.
    default = build_st_planner_params(StPlannerConfig(), "constant_acceleration", 1.0)
    assert default.settle_threshold == StPlannerConfig().settle_sigma_v


def _tracks_of(tables, estimator, sensor, seed):
    motions = [TrajectoryMotion(samples=t) for t in tables]
    t_end = float(min(t[-1, 0] for t in tables))
    return SimulateBankTracking(motions, sensor, estimator, t_end=t_end, seed=seed)


def test_gate_rejects_at_its_chi_square_rate_on_a_consistent_filter(rng):
    # Motions drawn from the filter's own model and noise: the innovation
    # d^2 is chi-square with 3 dof, so a gate at its 0.99 quantile rejects
    # 1 % of the measurements (binomial: 4 sd of the count around it).
    # 15 s tracks at q = 0.1 m^2/s^5: the speed's spread grows to
    # sqrt(q t^3 / 3) = 10.6 m/s, within the loader's 70 m/s bound.
    q, rate = 0.1, 10.0
    tables = _white_jerk_tracks(q, 1.0 / rate, 30, 151, rng)
    sensor = SensorParams(rate_hz=rate, sigma_x=0.02, sigma_y=0.02, sigma_yaw=0.02)
    gate = float(scipy.stats.chi2.ppf(0.99, 3))
    estimator = EstimatorParams(
        rate_hz=rate,
        jerk_psd=q,
        gate_chi2=gate,
        max_consecutive_gated=1000,
        initial_velocity_sigma=40.0,
        track_timeout=None,
    )
    tracks = _tracks_of(tables, estimator, sensor, seed=11)
    final = tracks.status[:, -1, :]
    skip = 20  # the tracks' first 2 s: the prior (truth at 10 m/s) decays
    early = tracks.status[:, skip, :]
    gated = float(np.sum(final[:, S["gated"]] - early[:, S["gated"]]))
    total = gated + float(np.sum(final[:, S["accepted"]] - early[:, S["accepted"]]))
    p = 0.01
    assert total > 3000
    assert abs(gated - p * total) <= 4 * np.sqrt(total * p * (1 - p)), (gated, total)
    # The gate the estimator ships is the 0.9999 quantile.
    assert EstimatorParams().gate_chi2 == pytest.approx(
        scipy.stats.chi2.ppf(0.9999, 3), rel=1e-6
    )


def _manoeuvre():
    """A recorded-like car at 10 Hz (closed forms, integrated exactly per
    sample): 25 m/s, brakes to 6 m/s^2 with a jerk of 12 m/s^3 (a firm
    brake onset: 0.5 s) and holds it 1.5 s, releases, changes lane (3.5 m
    lateral in 3 s, cosine profile, peak lateral acceleration 1.9 m/s^2),
    then accelerates at 2 m/s^2 (onset 4 m/s^3); samples [t, x, y, yaw]."""
    dt = 0.1
    t = np.round(np.arange(0.0, 10.0 + 1e-9, dt), 10)
    fine = np.arange(0.0, 10.0 + 1e-9, 1e-3)
    a = np.interp(fine, [0, 1, 1.5, 3, 3.5, 6, 6.5, 10], [0, 0, -6, -6, 0, 0, 2, 2])
    v = 25.0 + np.concatenate([[0.0], np.cumsum(0.5 * (a[1:] + a[:-1]) * 1e-3)])
    x = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * 1e-3)])
    lane = np.clip((t - 3.0) / 3.0, 0.0, 1.0)
    y = 3.5 * 0.5 * (1.0 - np.cos(np.pi * lane))
    vx = np.interp(t, fine, v)
    yaw = np.arctan2(np.gradient(y, t), vx)
    return np.stack([t, np.interp(t, fine, x), y, yaw], axis=1)


def test_recorded_manoeuvre_is_tracked_without_a_reset():
    table = _manoeuvre()
    sensor = SensorParams(rate_hz=10.0, sigma_x=0.02, sigma_y=0.02, sigma_yaw=0.02)
    base = dict(rate_hz=10.0, initial_velocity_sigma=40.0, reject_repeats=True)
    # The paper's process noise: the braking step and the lane change lie
    # outside its gate, and the track restarts from the prior (the bug).
    paper = _tracks_of([table], EstimatorParams(**base), sensor, seed=5)
    assert paper.status[0, -1, S["reinitialized"]] >= 1
    # The recording's process noise (`jerk_psd_from_samples`): no reset, a
    # few gated samples at most, and the update count is every accepted one.
    q = jerk_psd_from_samples([table], 0.1)
    assert q > 1.0
    tracks = _tracks_of([table], EstimatorParams(**base, jerk_psd=q), sensor, seed=5)
    final = tracks.status[0, -1]
    assert final[S["reinitialized"]] == 0
    assert final[S["gated"]] <= 2
    assert final[S["updates"]] == final[S["accepted"]] > 90
    assert tracks.status.shape[-1] == STATUS_SIZE
