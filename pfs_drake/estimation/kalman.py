"""The obstacle's Kalman model: constant acceleration in x and y, constant rate in
yaw, driven by white jerk and white angular acceleration (exact discretization).

Estimate layout (8-vector, SI):
    [x, y, vx, vy, ax, ay, yaw, yaw_rate]   (m, m/s, m/s^2, rad, rad/s)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.estimators import DiscreteTimeSteadyStateKalmanFilter

from pfs_drake.config import SensorConfig
from pfs_drake.declarations import default_of
from pfs_drake.estimation.sensor import (
    NUM_MEASURED,
    _positive,
    _require,
)
from pfs_drake.estimator_config import MOTION_MODELS, EstimatorConfig

NUM_STATES = 8
_X, _Y, _VX, _VY, _AX, _AY, _YAW, _YAW_RATE = range(NUM_STATES)

# Chi-square quantile for 3 degrees of freedom at probability 0.9999: a consistent
# filter gates one good measurement in 10^4 (one per ~8 min at 20 Hz), while a 1 m
# jump against 2 cm noise scores d^2 ~ 10^3. Checked against scipy in the tests.
GATE_CHI2_3DOF_9999 = 21.107513

# The rows of H: the sensor sees x, y and yaw.
MEASUREMENT_MATRIX = np.zeros((NUM_MEASURED, NUM_STATES))
MEASUREMENT_MATRIX[[0, 1, 2], [_X, _Y, _YAW]] = 1.0
MEASUREMENT_MATRIX.setflags(write=False)


def wrap_angle(angle):
    """`angle` [rad] wrapped to [-pi, pi)."""
    return (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi


@dataclass(frozen=True)
class EstimatorParams:
    """Tuning of `ObstacleEstimator`.

    Attributes:
        rate_hz: update rate [Hz]; the sensor's rate (a faster update only sees
            repeated samples, which it recognises by their stamp and skips).
        jerk_psd: power spectral density of the white jerk driving x and y
            [m^2/s^5]. The paper's obstacle has zero jerk; the default lets the
            filter follow mild changes of acceleration, and gives a steady-state
            velocity standard deviation of 3.5 cm/s at 20 Hz with 2 cm noise
            (the scenario's `estimator.jerk_psd`; `pfs-drake import` writes
            the recording's, `estimation.process_noise`).
        yaw_acceleration_psd: PSD of the white angular acceleration [rad^2/s^3].
        sigma_x, sigma_y: assumed position measurement noise [m] (> 0).
        sigma_yaw: assumed yaw measurement noise [rad] (> 0).
        gate_chi2: innovation gate on the squared Mahalanobis distance of the
            3-dof innovation [-]; above it a measurement is skipped and counted.
        max_consecutive_gated: after this many gated measurements in a row the
            track is assumed lost and re-initialized from the latest one [-].
        initial_velocity_sigma: prior standard deviation of vx, vy at
            initialization [m/s].
        initial_acceleration_sigma: prior standard deviation of ax, ay [m/s^2].
        initial_yaw_rate_sigma: prior standard deviation of the yaw rate [rad/s].
        reject_repeats: treat a valid measurement whose (x, y, yaw) equal the
            previous valid one bit for bit as stale (predict only, counted as
            `stale`): a sensor with noise never repeats itself, a stalled one
            does. Off by default (a noise-free sensor, or hand-fed samples,
            legitimately repeat); `MakePfsDiagram` turns it on when the
            scenario's sensor has noise.
        track_timeout: a track without a valid measurement for longer than
            this [s] is dropped (the estimator forgets the obstacle until it
            is measured again, and a new track is born then); None: never
            (the scenario's `sensor.track_timeout`).
        model: the motion model (`pfs_drake.estimation.models`; the
            scenario's `estimator.model`).
        acceleration_psd: constant_velocity, ctrv: PSD of the white
            acceleration driving x and y [m^2/s^3].
        imm_stay_probability: imm: the Markov probability of staying in a
            model per filter step [-]; the others share the rest evenly.
        imm_prior: imm: the models' probabilities at a track's birth, one per
            `models.IMM_MODELS` entry (None: equal); for tests and studies.
    """

    rate_hz: float = 20.0
    jerk_psd: float = default_of(EstimatorConfig, "jerk_psd")
    yaw_acceleration_psd: float = 0.01
    sigma_x: float = 0.02
    sigma_y: float = 0.02
    sigma_yaw: float = 0.02
    gate_chi2: float = GATE_CHI2_3DOF_9999
    max_consecutive_gated: int = 10
    initial_velocity_sigma: float = default_of(
        EstimatorConfig, "initial_velocity_sigma"
    )
    initial_acceleration_sigma: float = 0.5
    initial_yaw_rate_sigma: float = 1.0
    reject_repeats: bool = False
    track_timeout: float | None = default_of(SensorConfig, "track_timeout")
    model: str = default_of(EstimatorConfig, "model")
    acceleration_psd: float = default_of(EstimatorConfig, "acceleration_psd")
    imm_stay_probability: float = default_of(EstimatorConfig, "imm_stay_probability")
    imm_prior: tuple | None = None

    def __post_init__(self):
        _require(
            self.model in MOTION_MODELS,
            "model",
            f"must be one of {MOTION_MODELS}",
            self.model,
        )
        _positive(self, "acceleration_psd")
        p = self.imm_stay_probability
        _require(
            np.isfinite(p) and 0 < p <= 1,
            "imm_stay_probability",
            "must be in (0, 1]",
            p,
        )
        if self.imm_prior is not None:
            prior = np.asarray(self.imm_prior, float)
            _require(
                prior.shape == (3,)
                and np.all(prior >= 0)
                and abs(prior.sum() - 1) < 1e-9,
                "imm_prior",
                "must be 3 probabilities >= 0 summing to 1",
                self.imm_prior,
            )
        if self.track_timeout is not None:
            _positive(self, "track_timeout")
        for field in (
            "rate_hz",
            "jerk_psd",
            "yaw_acceleration_psd",
            "sigma_x",
            "sigma_y",
            "sigma_yaw",
            "gate_chi2",
            "initial_velocity_sigma",
            "initial_acceleration_sigma",
            "initial_yaw_rate_sigma",
        ):
            _positive(self, field)
        n = self.max_consecutive_gated
        _require(
            isinstance(n, (int, np.integer)) and not isinstance(n, bool) and n >= 1,
            "max_consecutive_gated",
            "must be an integer >= 1",
            n,
        )

    @property
    def period(self) -> float:
        """Update period [s]."""
        return 1.0 / self.rate_hz


def transition_matrix(dt: float) -> np.ndarray:
    """F(dt), 8x8: constant acceleration in x and y, constant yaw rate (dt in s)."""
    F = np.eye(NUM_STATES)
    for p, v, a in ((_X, _VX, _AX), (_Y, _VY, _AY)):
        F[p, v] = F[v, a] = dt
        F[p, a] = 0.5 * dt * dt
    F[_YAW, _YAW_RATE] = dt
    return F


def process_noise_covariance(dt: float, params: EstimatorParams) -> np.ndarray:
    """Q(dt), 8x8: integral of F q F^T for white jerk / angular acceleration."""
    Q = np.zeros((NUM_STATES, NUM_STATES))
    jerk = params.jerk_psd * np.array(
        [
            [dt**5 / 20, dt**4 / 8, dt**3 / 6],
            [dt**4 / 8, dt**3 / 3, dt**2 / 2],
            [dt**3 / 6, dt**2 / 2, dt],
        ]
    )
    # (x, vx, ax) and (y, vy, ay) are the even and odd states 0-5; yaw and
    # its rate the last two (slices: this runs at every prediction).
    Q[_X:_AY:2, _X:_AY:2] = jerk
    Q[_Y : _AY + 1 : 2, _Y : _AY + 1 : 2] = jerk
    Q[_YAW:, _YAW:] = params.yaw_acceleration_psd * np.array(
        [[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]]
    )
    return Q


def measurement_covariance(params: EstimatorParams) -> np.ndarray:
    """R, 3x3 diagonal [m^2, m^2, rad^2]."""
    return np.diag([params.sigma_x**2, params.sigma_y**2, params.sigma_yaw**2])


def initial_covariance(params: EstimatorParams) -> np.ndarray:
    """P0, 8x8 diagonal, used when the filter (re)starts from one measurement.

    Position and yaw take the measurement's variance (the first sample is the
    only information); velocity, acceleration and yaw rate take the prior
    sigmas of `params`, since one sample says nothing about them.
    """
    v, a, w = (
        params.initial_velocity_sigma,
        params.initial_acceleration_sigma,
        params.initial_yaw_rate_sigma,
    )
    return np.diag(
        [
            params.sigma_x**2,
            params.sigma_y**2,
            v * v,
            v * v,
            a * a,
            a * a,
            params.sigma_yaw**2,
            w * w,
        ]
    )


def SteadyStateKalmanGain(params: EstimatorParams) -> np.ndarray:
    """Drake's steady-state observer gain L (8x3) at the nominal period.

    `DiscreteTimeSteadyStateKalmanFilter` returns the predictor-form gain of
    x[n+1] = A x[n] + L (y[n] - C x[n]), i.e. L = F K with K the filter-form
    Kalman gain. The estimator does not run on it (see `ObstacleEstimator`);
    it is the value the time-varying gain converges to, and the tests check that.
    """
    dt = params.period
    return DiscreteTimeSteadyStateKalmanFilter(
        transition_matrix(dt),
        np.array(MEASUREMENT_MATRIX),
        process_noise_covariance(dt, params),
        measurement_covariance(params),
    )
