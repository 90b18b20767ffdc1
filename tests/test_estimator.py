"""Tests for pfs_drake.estimation.estimator: sensor chain and obstacle Kalman filter.

Closed-loop tests run the paper's obstacle (spec section 4) through
`AddObstacleSensor` -> `ObstacleEstimator` at 20 Hz with 2 cm / 0.02 rad noise.
Unit tests drive the estimator alone through `FixValue` and compare each step with
a Kalman step written out here, on F and Q from Van Loan's matrix exponential.
"""

import dataclasses

import numpy as np
import pytest
import scipy.linalg
import scipy.stats
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from paper_case import PAPER_OBSTACLE_MOTION
from pfs_drake.estimation.estimator import (
    GATE_CHI2_3DOF_9999,
    AddObstacleSensor,
    EstimatorParams,
    EstimatorStatus,
    ObstacleEstimate,
    ObstacleEstimator,
    SeedObstacleSensor,
    SensorParams,
    SimulateObstacleTracking,
    SteadyStateKalmanGain,
    initial_covariance,
    process_noise_covariance,
    transition_matrix,
    wrap_angle,
)
from pfs_drake.model.obstacle import ObstacleMotion

T_END = 15.0  # s; a little past the paper's 12.2 s nominal plan
SEED = 3
# After this the initial transient is gone: the velocity prior (1 m/s) has
# decayed to within 20% of the steady-state standard deviation by 1.5 s
# (measured on the covariance output), so 2 s leaves margin.
SETTLING_TIME = 2.0  # s

STATUS = {name: i for i, name in enumerate(EstimatorStatus.get_fields())}


@pytest.fixture(scope="module")
def nominal_log():
    return SimulateObstacleTracking(
        PAPER_OBSTACLE_MOTION, SensorParams(), EstimatorParams(), t_end=T_END, seed=SEED
    )


def _error(log):
    error = log.estimate - log.truth
    error[:, 6] = wrap_angle(error[:, 6])
    return error


# ---------------------------------------------------------------------------
# Independent oracle: Van Loan's method for the discretized model.


def _van_loan(dt, params):
    """F and Q of the continuous model by one matrix exponential (Van Loan 1978)."""
    A = np.zeros((8, 8))
    for p, v, a in ((0, 2, 4), (1, 3, 5)):
        A[p, v] = A[v, a] = 1.0
    A[6, 7] = 1.0
    W = np.diag(
        [0, 0, 0, 0, params.jerk_psd, params.jerk_psd, 0, params.yaw_acceleration_psd]
    )
    M = np.block([[-A, W], [np.zeros((8, 8)), A.T]]) * dt
    E = scipy.linalg.expm(M)
    F = E[8:, 8:].T
    return F, F @ E[:8, 8:]


def _kalman_step(mean, P, z, dt, params):
    """A textbook predict/update, yaw innovation wrapped."""
    F, Q = _van_loan(dt, params)
    H = np.zeros((3, 8))
    H[0, 0] = H[1, 1] = H[2, 6] = 1.0
    R = np.diag([params.sigma_x**2, params.sigma_y**2, params.sigma_yaw**2])
    mean, P = F @ mean, F @ P @ F.T + Q
    nu = z - H @ mean
    nu[2] = (nu[2] + np.pi) % (2 * np.pi) - np.pi
    S = H @ P @ H.T + R
    K = P @ H.T @ np.linalg.inv(S)
    return mean + K @ nu, (np.eye(8) - K @ H) @ P, float(nu @ np.linalg.inv(S) @ nu)


@pytest.mark.parametrize("dt", [0.05, 0.3, 1.7])
def test_model_matches_van_loan(dt):
    params = EstimatorParams(jerk_psd=0.3, yaw_acceleration_psd=0.07)
    F, Q = _van_loan(dt, params)
    np.testing.assert_allclose(transition_matrix(dt), F, rtol=0, atol=1e-12)
    np.testing.assert_allclose(
        process_noise_covariance(dt, params), Q, rtol=1e-9, atol=1e-15
    )


def test_gate_constant_is_chi_square_quantile():
    assert GATE_CHI2_3DOF_9999 == pytest.approx(
        scipy.stats.chi2.ppf(0.9999, 3), rel=1e-7
    )


# ---------------------------------------------------------------------------
# The estimator alone, inputs fixed.


def _make_dut(params=None):
    dut = ObstacleEstimator(params or EstimatorParams())
    return dut, dut.CreateDefaultContext()


def _step(dut, context, measurement):
    """One periodic update with `measurement` fixed; the state is written back."""
    dut.GetInputPort("measurement").FixValue(context, measurement)
    values = dut.EvalUniquePeriodicDiscreteUpdate(context)
    context.get_mutable_discrete_state().SetFrom(values)
    mean = context.get_discrete_state(0).CopyToVector()
    P = context.get_discrete_state(1).CopyToVector().reshape(8, 8)
    status = EstimatorStatus(context.get_discrete_state(2).CopyToVector())
    return mean, P, status


def test_ports_and_no_direct_feedthrough():
    dut, context = _make_dut()
    assert dut.GetInputPort("measurement").size() == 5
    assert dut.GetOutputPort("estimate").size() == 8
    assert dut.GetOutputPort("covariance").size() == 64
    assert dut.GetOutputPort("status").size() == len(STATUS)
    # The estimator must break algebraic loops in the full diagram.
    assert not dut.HasAnyDirectFeedthrough()
    assert dut.GetUniquePeriodicDiscreteUpdateAttribute().period_sec() == pytest.approx(
        0.05
    )


def test_uninitialized_then_first_valid_measurement_initializes():
    params = EstimatorParams()
    dut, context = _make_dut(params)
    np.testing.assert_array_equal(dut.GetOutputPort("estimate").Eval(context), 0.0)
    assert np.all(
        np.isinf(np.diag(dut.GetOutputPort("covariance").Eval(context).reshape(8, 8)))
    )
    # An invalid sample before initialization is ignored, not counted.
    _, _, status = _step(dut, context, [9.0, 9.0, 0.0, 0.0, 0.0])
    assert status.initialized == 0 and status.dropped == 0
    mean, P, status = _step(dut, context, [1.0, 2.0, 3.5, 1.0, 0.25])
    assert status.initialized == 1 and status.time == 0.25
    np.testing.assert_allclose(mean, [1.0, 2.0, 0, 0, 0, 0, wrap_angle(3.5), 0])
    np.testing.assert_array_equal(P, initial_covariance(params))
    np.testing.assert_array_equal(
        np.diag(P), [0.02**2, 0.02**2, 1.0, 1.0, 0.25, 0.25, 0.02**2, 1.0]
    )


def _warm_state():
    mean = np.array([4.1, 6.9, 0.2, -0.1, 0.09, -0.04, 3.1, 0.3])
    A = np.random.default_rng(0).normal(size=(8, 8))
    P = 1e-3 * (A @ A.T) + 1e-4 * np.eye(8)  # a generic (correlated) covariance
    return mean, P


def test_update_matches_hand_written_kalman_step():
    params = EstimatorParams(sigma_x=0.03, sigma_y=0.01, sigma_yaw=0.05)
    dut, context = _make_dut(params)
    mean0, P0 = _warm_state()
    dut.SetFilterState(context, mean0, P0, time=1.0)
    # Yaw 3.1 predicted to ~3.115, measured -3.13: the short way is +0.04 rad.
    z = np.array([4.13, 6.88, -3.13])
    expected_mean, expected_P, d2 = _kalman_step(mean0, P0, z, 0.05, params)
    assert d2 < params.gate_chi2  # the step under test is an update, not a gate
    mean, P, status = _step(dut, context, [*z, 1.0, 1.05])
    expected_mean[6] = wrap_angle(expected_mean[6])
    np.testing.assert_allclose(mean, expected_mean, rtol=0, atol=1e-12)
    # Joseph form against the short form: equal for the optimal gain, up to rounding.
    np.testing.assert_allclose(P, expected_P, rtol=0, atol=1e-12)
    assert status.accepted == 1 and status.time == 1.05

    # Outputs at a later clock time are the prediction from the filter time.
    context.SetTime(1.1)
    F, Q = _van_loan(0.05, params)
    predicted = F @ mean
    predicted[6] = wrap_angle(predicted[6])
    np.testing.assert_allclose(
        dut.GetOutputPort("estimate").Eval(context), predicted, atol=1e-12
    )
    np.testing.assert_allclose(
        dut.GetOutputPort("covariance").Eval(context).reshape(8, 8),
        F @ P @ F.T + Q,
        atol=1e-12,
    )
    assert list(ObstacleEstimate.get_fields()) == [
        "x",
        "y",
        "vx",
        "vy",
        "ax",
        "ay",
        "yaw",
        "yaw_rate",
    ]


def test_dropped_measurement_predicts_only():
    params = EstimatorParams()
    dut, context = _make_dut(params)
    mean0, P0 = _warm_state()
    dut.SetFilterState(context, mean0, P0, time=1.0)
    mean, P, status = _step(dut, context, [0.0, 0.0, 0.0, 0.0, 1.3])
    F, Q = _van_loan(0.3, params)
    expected = F @ mean0
    expected[6] = wrap_angle(expected[6])
    np.testing.assert_allclose(mean, expected, atol=1e-12)
    np.testing.assert_allclose(P, F @ P0 @ F.T + Q, atol=1e-12)
    assert status.dropped == 1 and status.accepted == 0 and status.time == 1.3
    # A non-finite sample flagged valid is a dropped sample too, not a crash.
    _, _, status = _step(dut, context, [np.nan, 0.0, 0.0, 1.0, 1.35])
    assert status.dropped == 2


def test_stale_stamp_is_skipped():
    dut, context = _make_dut()
    mean0, P0 = _warm_state()
    dut.SetFilterState(context, mean0, P0, time=1.0)
    first = _step(dut, context, [4.1, 6.9, 3.1, 1.0, 1.05])
    again = _step(dut, context, [4.1, 6.9, 3.1, 1.0, 1.05])
    np.testing.assert_array_equal(again[0], first[0])
    np.testing.assert_array_equal(again[1], first[1])
    assert again[2].accepted == 1


def test_outlier_gated_then_reinitialized_after_a_run():
    params = EstimatorParams(max_consecutive_gated=4)
    dut, context = _make_dut(params)
    mean0, P0 = _warm_state()
    dut.SetFilterState(context, mean0, P0, time=1.0)
    F, Q = _van_loan(0.05, params)
    # 1 m off: d^2 ~ 10^3 against this covariance, far beyond the gate.
    z = F[[0, 1, 6]] @ mean0 + np.array([1.0, 0.0, 0.0])
    _, _, d2 = _kalman_step(mean0, P0, z, 0.05, params)
    assert d2 > 10 * params.gate_chi2
    mean, P, status = _step(dut, context, [*z, 1.0, 1.05])
    expected = F @ mean0
    expected[6] = wrap_angle(expected[6])
    np.testing.assert_allclose(mean, expected, atol=1e-12)  # predicted, not updated
    np.testing.assert_allclose(P, F @ P0 @ F.T + Q, atol=1e-12)
    assert (status.gated, status.accepted, status.consecutive_gated) == (1, 0, 1)
    # The obstacle really moved (or the track is wrong): after 4 in a row, restart.
    for k in range(2, 5):
        mean, P, status = _step(
            dut, context, [z[0] + 0.0, z[1], z[2], 1.0, 1.0 + 0.05 * k]
        )
    assert (
        status.gated == 4
        and status.reinitialized == 1
        and status.consecutive_gated == 0
    )
    # The re-initialized track has measured nothing of its velocity again.
    assert status.updates == 0
    np.testing.assert_allclose(mean[[0, 1]], z[:2])
    np.testing.assert_array_equal(P, initial_covariance(params))


def test_gain_converges_to_drake_steady_state_kalman_filter():
    params = EstimatorParams()
    dut, context = _make_dut(params)
    motion = PAPER_OBSTACLE_MOTION
    for k in range(400):
        t = k * params.period
        _, P, status = _step(dut, context, [*motion.pose_at(t), 1.0, t])
    assert status.accepted == 399
    assert status.updates == 399  # every update since the birth
    F = transition_matrix(params.period)
    H = np.zeros((3, 8))
    H[0, 0] = H[1, 1] = H[2, 6] = 1.0
    R = np.diag([params.sigma_x**2, params.sigma_y**2, params.sigma_yaw**2])
    prior = F @ P @ F.T + process_noise_covariance(params.period, params)
    K = prior @ H.T @ np.linalg.inv(H @ prior @ H.T + R)
    # The Riccati recursion contracts at about rho^2 = 0.87 per step: after 400
    # steps only rounding is left.
    np.testing.assert_allclose(
        F @ K, SteadyStateKalmanGain(params), rtol=1e-8, atol=1e-10
    )


def test_nonfinite_time_raises():
    dut, context = _make_dut()
    dut.GetInputPort("measurement").FixValue(context, [0, 0, 0, 1, np.nan])
    with pytest.raises(RuntimeError, match="time"):
        dut.EvalUniquePeriodicDiscreteUpdate(context)


# ---------------------------------------------------------------------------
# The sensor chain.


def test_sensor_noise_per_channel_and_stamps():
    sensor = SensorParams(sigma_x=0.01, sigma_y=0.03, sigma_yaw=0.05)
    log = SimulateObstacleTracking(
        PAPER_OBSTACLE_MOTION, sensor, EstimatorParams(), t_end=T_END, seed=SEED
    )
    held = log.measurement[1:]  # the first row is the hold's initial zero
    assert np.all(held[:, 3] == 1.0)
    # Each held sample was taken one period before the tick that logged it.
    np.testing.assert_allclose(held[:, 4], log.times[1:] - sensor.period, atol=1e-12)
    residual = held[:, :3] - PAPER_OBSTACLE_MOTION.pose_at(held[:, 4])
    residual[:, 2] = wrap_angle(residual[:, 2])
    n = len(residual)
    sigma = np.array([0.01, 0.03, 0.05])
    # Sample std of n = 300 Gaussian draws: relative spread 1/sqrt(2n) = 4%,
    # so 20% is a 5-sigma band; the mean within 5 sigma/sqrt(n).
    np.testing.assert_allclose(residual.std(axis=0), sigma, rtol=0.2)
    assert np.all(np.abs(residual.mean(axis=0)) < 5 * sigma / np.sqrt(n))


def test_same_seed_same_measurements_different_seed_different():
    def run(seed):
        sensor = SensorParams(drop_probability=0.2)
        return SimulateObstacleTracking(
            PAPER_OBSTACLE_MOTION, sensor, EstimatorParams(), t_end=3.0, seed=seed
        )

    a, b, c = run(7), run(7), run(8)
    np.testing.assert_array_equal(a.measurement, b.measurement)
    np.testing.assert_array_equal(a.estimate, b.estimate)
    assert np.abs(a.measurement[1:, :3] - c.measurement[1:, :3]).min() > 0
    assert not np.array_equal(a.measurement[:, 3], c.measurement[:, 3])


def test_sensor_alone_seeded_and_off_after_t_end():
    builder = DiagramBuilder()
    port = AddObstacleSensor(
        builder, PAPER_OBSTACLE_MOTION, SensorParams(rate_hz=10.0), "sensor", t_end=2.0
    )
    logger = LogVectorOutput(port, builder, publish_period=0.1)
    diagram = builder.Build()
    assert port.get_system().get_name() == "sensor"
    names = {s.get_name() for s in port.get_system().GetSystems()}
    assert {"truth", "noise", "noise_scale", "sum", "schedule", "sample"} <= names
    simulator = Simulator(diagram)
    SeedObstacleSensor(port, simulator.get_mutable_context(), seed=1)
    simulator.AdvanceTo(3.0)
    data = logger.FindLog(simulator.get_context()).data().T[1:]
    stamps, valid = data[:, 4], data[:, 3]
    np.testing.assert_array_equal(valid[stamps < 2.0 - 1e-9], 1.0)
    np.testing.assert_array_equal(valid[stamps > 2.0 - 1e-9], 0.0)


def test_bernoulli_drops_are_counted(nominal_log):
    p = 0.3
    log = SimulateObstacleTracking(
        PAPER_OBSTACLE_MOTION,
        SensorParams(drop_probability=p),
        EstimatorParams(),
        t_end=T_END,
        seed=SEED,
    )
    flags = log.measurement[2:, 3]  # samples the estimator has processed
    fraction = 1.0 - flags.mean()
    # 298 Bernoulli(0.3) draws: std of the fraction 0.027; a 4-sigma band.
    assert abs(fraction - p) < 4 * np.sqrt(p * (1 - p) / len(flags))
    first_valid = np.argmax(flags == 1.0)
    final = log.status[-1]
    assert final[STATUS["dropped"]] == np.sum(flags[first_valid:] == 0.0)
    assert (
        final[STATUS["accepted"]] + final[STATUS["dropped"]]
        == len(flags) - first_valid - 1
    )


# ---------------------------------------------------------------------------
# Closed loop on the paper's obstacle.


def test_velocity_error_after_settling_with_2cm_noise(nominal_log):
    log = nominal_log
    after = log.times >= SETTLING_TIME
    error = _error(log)[after]
    speed_error = np.linalg.norm(error[:, 2:4], axis=1)
    rms, worst = np.sqrt(np.mean(speed_error**2)), speed_error.max()
    P_v = log.covariance[after][:, 2:4, 2:4]
    # The filter's own claim: RMS of |v error| = sqrt(trace P_v) ~ 0.059 m/s
    # (3.5 cm/s per axis posterior, a little more extrapolated to the tick).
    claimed_rms = np.sqrt(np.mean(np.trace(P_v, axis1=1, axis2=2)))
    assert 0.05 < claimed_rms < 0.07
    # Measured over seeds 0..29: RMS 0.035..0.046 m/s, max 0.072..0.115 m/s
    # (seed 3: RMS 0.040, max 0.110). The true jerk is zero, so the filter with
    # its jerk noise must be consistent or conservative: RMS <= its claim, and the
    # worst tick within 3 claimed sigmas (0.18 m/s, ~15% of the 1.2 m/s final
    # speed).
    assert rms <= claimed_rms, (rms, claimed_rms)
    assert worst <= 3 * claimed_rms, (worst, claimed_rms)
    # Normalised estimation error squared of (vx, vy): mean <= 2 (its dof) for a
    # consistent filter; measured 0.67..1.19 over the 30 seeds.
    nees = np.einsum("ni,nij,nj->n", error[:, 2:4], np.linalg.inv(P_v), error[:, 2:4])
    assert nees.mean() <= 2.0
    # The transient is real: before settling the error is several times larger,
    # so the settling time is doing work.
    assert np.linalg.norm(_error(log)[~after][2:, 2:4], axis=1).max() > 3 * rms
    status = log.status[-1]
    assert status[STATUS["gated"]] == 0 and status[STATUS["dropped"]] == 0


def test_noise_free_converges_to_truth():
    params = EstimatorParams()
    log = SimulateObstacleTracking(
        PAPER_OBSTACLE_MOTION,
        SensorParams(sigma_x=0.0, sigma_y=0.0, sigma_yaw=0.0),
        params,
        t_end=T_END,
        seed=SEED,
    )
    # The truth satisfies the model exactly, so the error obeys the homogeneous
    # recursion e+ = (I - K H) F e and contracts at the closed-loop spectral
    # radius rho = max|eig(F - L H)| of Drake's steady-state gain (~0.93 per
    # step). Bound: the 1 m/s velocity prior times rho^N for the N steps after
    # t = 1 s (gain near steady state by then). Measured: 4e-9 at t >= 10 s.
    F = transition_matrix(params.period)
    H = np.zeros((3, 8))
    H[0, 0] = H[1, 1] = H[2, 6] = 1.0
    rho = np.abs(np.linalg.eigvals(F - SteadyStateKalmanGain(params) @ H)).max()
    assert 0.9 < rho < 0.95
    late = log.times >= 10.0
    steps = (10.0 - 1.0) / params.period
    bound = params.initial_velocity_sigma * rho**steps  # ~1e-6
    error = np.abs(_error(log)[late])
    assert error.max() < bound, (error.max(), bound)
    assert error[:, 2:4].max() < 1e-7  # m/s


def test_one_second_dropout_predicts_and_recovers(nominal_log):
    sensor = SensorParams(dropouts=((5.025, 6.025),))  # 20 samples, 5.05..6.00 s
    log = SimulateObstacleTracking(
        PAPER_OBSTACLE_MOTION, sensor, EstimatorParams(), t_end=T_END, seed=SEED
    )
    status = log.status
    assert status[-1, STATUS["dropped"]] == 20 and status[-1, STATUS["gated"]] == 0
    # Ticks whose estimate rests on the last sample before the dropout (5.00 s):
    # the accepted counter stands still while the stamps run on.
    j = np.argmax(status[:, STATUS["time"]] >= 5.0 - 1e-9)
    same = status[:, STATUS["accepted"]] == status[j, STATUS["accepted"]]
    ticks = np.where(same)[0]
    assert len(ticks) == 21 and ticks[0] == j
    # Every estimate in there is the constant-acceleration extrapolation of the
    # first one, and its covariance the propagated one: F(a)F(b) = F(a + b) and
    # Q(a + b) = F(b) Q(a) F(b)^T + Q(b) for the exact discretization.
    params = EstimatorParams()
    for i in ticks[1:]:
        dt = log.times[i] - log.times[j]
        F = transition_matrix(dt)
        np.testing.assert_allclose(log.estimate[i], F @ log.estimate[j], atol=1e-9)
        np.testing.assert_allclose(
            log.covariance[i],
            F @ log.covariance[j] @ F.T + process_noise_covariance(dt, params),
            rtol=1e-9,
            atol=1e-15,
        )
    position_variance = log.covariance[ticks][:, 0, 0] + log.covariance[ticks][:, 1, 1]
    assert np.all(np.diff(position_variance) > 0)
    assert position_variance[-1] > 20 * position_variance[0]
    # The extrapolation stays within 3 sigma of the truth through the dropout.
    error = _error(log)
    position_error = np.linalg.norm(error[ticks][:, :2], axis=1)
    assert np.all(position_error <= 3 * np.sqrt(position_variance))
    # Recovery: one second after the dropout the run is back to the no-dropout
    # accuracy (the same bound as the 2 cm test) and its variances to those of
    # the run without dropout (measured: 7.2% apart at 7 s, 1.2% at 8 s).
    after = log.times >= 7.0
    speed_error = np.linalg.norm(error[after][:, 2:4], axis=1)
    claimed_rms = np.sqrt(
        np.mean(np.trace(log.covariance[after][:, 2:4, 2:4], axis1=1, axis2=2))
    )
    assert np.sqrt(np.mean(speed_error**2)) <= claimed_rms
    late = nominal_log.times >= 7.0
    np.testing.assert_allclose(
        np.diagonal(log.covariance[after], axis1=1, axis2=2),
        np.diagonal(nominal_log.covariance[late], axis1=1, axis2=2),
        rtol=0.1,
    )


@pytest.mark.parametrize("gate_on", [True, False])
def test_one_metre_outlier_is_rejected_by_the_gate(gate_on):
    params = EstimatorParams() if gate_on else EstimatorParams(gate_chi2=1e12)
    with_outlier = SimulateObstacleTracking(
        PAPER_OBSTACLE_MOTION,
        SensorParams(outliers=((8.0, 1.0, 0.0, 0.0),)),
        params,
        t_end=12.0,
        seed=SEED,
    )
    clean = SimulateObstacleTracking(
        PAPER_OBSTACLE_MOTION, SensorParams(), params, t_end=12.0, seed=SEED
    )
    jump = with_outlier.measurement[:, 0] - clean.measurement[:, 0]
    assert np.count_nonzero(jump) == 1 and jump.max() == pytest.approx(1.0)
    difference = np.abs(with_outlier.estimate - clean.estimate)
    if gate_on:
        assert with_outlier.status[-1, STATUS["gated"]] == 1
        # Skipping one sample costs about what one sample is worth: a few mm and
        # cm/s (measured 1.1 cm, 2.6 cm/s), well within the noise-level errors.
        assert difference[:, :2].max() < 0.02
        assert difference[:, 2:4].max() < 0.05
    else:
        # The control run: without the gate the same sample drags the track by
        # ~0.3 m and ~0.8 m/s, so the thresholds above do discriminate.
        assert with_outlier.status[-1, STATUS["gated"]] == 0
        assert difference[:, 0].max() > 0.2 and difference[:, 2].max() > 0.5


def test_spinning_obstacle_yaw_wraps_without_gating():
    # The measured yaw wraps at +-pi every 2 pi seconds; an unwrapped innovation
    # would be ~2 pi there and the gate would reject it.
    motion = ObstacleMotion((0.0, 0.0), (0.3, 0.0), (0.0, 0.0), yaw=3.0, yaw_rate=1.0)
    log = SimulateObstacleTracking(
        motion, SensorParams(), EstimatorParams(), t_end=T_END, seed=SEED
    )
    measured = log.measurement[1:, 2]
    assert measured.min() >= -np.pi and measured.max() < np.pi
    assert np.count_nonzero(np.abs(np.diff(measured)) > np.pi) >= 2  # wraps seen
    status = log.status[-1]
    assert status[STATUS["gated"]] == 0 and status[STATUS["reinitialized"]] == 0
    error = _error(log)[log.times >= SETTLING_TIME]
    yaw_rate_sigma = np.sqrt(log.covariance[-1, 7, 7])  # ~0.06 rad/s
    # Measured max 0.037 rad and 0.091 rad/s (1.5 sigma): bound at 3 sigma.
    assert np.abs(error[:, 6]).max() < 3 * np.sqrt(log.covariance[-1, 6, 6])
    assert np.abs(error[:, 7]).max() < 3 * yaw_rate_sigma


# ---------------------------------------------------------------------------
# Parameters.


@pytest.mark.parametrize(
    "field, value",
    [
        ("rate_hz", 0.0),
        ("jerk_psd", -1.0),
        ("yaw_acceleration_psd", np.nan),
        ("sigma_x", 0.0),
        ("sigma_y", np.inf),
        ("sigma_yaw", -0.1),
        ("gate_chi2", 0.0),
        ("max_consecutive_gated", 0),
        ("max_consecutive_gated", 2.5),
        ("initial_velocity_sigma", 0.0),
        ("initial_acceleration_sigma", -1.0),
        ("initial_yaw_rate_sigma", np.nan),
    ],
)
def test_bad_estimator_params_raise_naming_field(field, value):
    with pytest.raises(ValueError, match=f"^{field}:"):
        EstimatorParams(**{field: value})


@pytest.mark.parametrize(
    "field, value",
    [
        ("rate_hz", -20.0),
        ("sigma_x", -0.01),
        ("sigma_yaw", np.nan),
        ("drop_probability", 1.5),
        ("dropouts", ((2.0, 1.0),)),
        ("dropouts", ((1.0, 3.0), (2.0, 4.0))),
        ("dropouts", ((1.0, 2.0, 3.0),)),
        ("outliers", ((1.0, 0.5, 0.0),)),
        ("outliers", ((1.0, np.inf, 0.0, 0.0),)),
    ],
)
def test_bad_sensor_params_raise_naming_field(field, value):
    with pytest.raises(ValueError, match=f"^{field}:"):
        SensorParams(**{field: value})


def test_params_are_frozen_and_zero_noise_sensor_is_allowed():
    assert SensorParams(sigma_x=0.0).sigma_x == 0.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        EstimatorParams().gate_chi2 = 1.0
    with pytest.raises(ValueError, match="^t_end:"):
        AddObstacleSensor(
            DiagramBuilder(), PAPER_OBSTACLE_MOTION, SensorParams(), t_end=-1.0
        )
