"""Obstacle sensing and estimation (docs/equations.md 2.4: "the obstacle's pose
is not known and is estimated from sensing"; the sensor model is a [choice],
docs/equations.md 4).

Two parts:

* `AddObstacleSensor` builds the measurement chain from Drake primitives: the true
  pose from a `TrajectorySource`, seeded Gaussian noise (`RandomSource`) scaled per
  channel by a `Gain`, one-sample outliers, all summed by an `Adder`, the yaw wrapped
  to [-pi, pi) like a real sensor would report it, a validity flag (dropout schedule
  and seeded Bernoulli drops), a time stamp, and a `ZeroOrderHold` at the sensor rate.
  Faults (each added to the chain only when set, so a fault-free sensor is the
  same diagram with the same random streams): outliers at a rate (seeded jumps of
  `outlier_sigmas` standard deviations), and stalls (intervals in which the sensor
  repeats its last sample's values, bit for bit, with fresh stamps and valid = 1,
  as a hung driver re-publishing its buffer does).
* `ObstacleEstimator` is a discrete Kalman filter (constant acceleration in x and y,
  constant rate in yaw) with dropped-measurement prediction, chi-square innovation
  gating, re-initialization after a run of gated measurements, and rejection of
  bit-identical repeats (a stalled sensor: noisy measurements never repeat).

Measurement layout (`ObstacleMeasurement`, 5-vector):
    [x [m], y [m], yaw [rad], valid [1 = measured, 0 = dropped], time [s]]
`time` is when the sample was taken. The filter predicts to that time, so it is
exact whatever the phase between the sensor's hold and the estimator's update
(in one diagram both tick at k/rate; Drake then hands the estimator the sample
taken one period earlier, and the stamp says so).

Estimate layout (`ObstacleEstimate`, 8-vector, SI):
    [x, y, vx, vy, ax, ay, yaw, yaw_rate]   (m, m/s, m/s^2, rad, rad/s)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common import RandomDistribution, RandomGenerator
from pydrake.common.containers import namedview
from pydrake.systems.analysis import Simulator
from pydrake.systems.estimators import DiscreteTimeSteadyStateKalmanFilter
from pydrake.systems.framework import (
    BasicVector,
    Context,
    Diagram,
    DiagramBuilder,
    EventStatus,
    LeafSystem,
    OutputPort,
)
from pydrake.systems.primitives import (
    Adder,
    Gain,
    LogVectorOutput,
    Multiplexer,
    RandomSource,
    TrajectorySource,
    WrapToSystem,
    ZeroOrderHold,
)
from pydrake.trajectories import PiecewisePolynomial

from pfs_drake.model.obstacle import ObstacleMotion

ObstacleMeasurement = namedview(
    "ObstacleMeasurement", ["x", "y", "yaw", "valid", "time"]
)
ObstacleEstimate = namedview(
    "ObstacleEstimate", ["x", "y", "vx", "vy", "ax", "ay", "yaw", "yaw_rate"]
)
# Filter bookkeeping, also the `status` output. `time` is the instant the filter's
# mean and covariance refer to (the stamp of the last measurement processed) [s];
# the counters count measurements since the start.
EstimatorStatus = namedview(
    "EstimatorStatus",
    [
        "initialized",  # 0 until the first valid measurement, then 1
        "time",  # s
        "accepted",  # measurements used in an update
        "gated",  # measurements rejected by the innovation gate
        "dropped",  # measurements flagged invalid (or non-finite) after init
        "reinitialized",  # re-starts after max_consecutive_gated rejections
        "consecutive_gated",  # current run of gated measurements
        "stale",  # valid measurements rejected as bit-identical repeats (stall)
    ],
)

NUM_STATES = 8
NUM_MEASURED = 3  # x, y, yaw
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


def _require(condition: bool, field: str, message: str, value) -> None:
    if not condition:
        raise ValueError(f"{field}: {message}, got {value!r}")


def _positive(params, field: str) -> None:
    value = getattr(params, field)
    _require(np.isfinite(value) and value > 0, field, "must be finite and > 0", value)


def _non_negative(params, field: str) -> None:
    value = getattr(params, field)
    _require(np.isfinite(value) and value >= 0, field, "must be finite and >= 0", value)


def _check_intervals(intervals, field: str, first: float = 0.0) -> None:
    """[t_start, t_end) intervals: finite, sorted, disjoint, t_start >= first."""
    previous_end = first
    for interval in intervals:
        array = np.asarray(interval, dtype=float)
        _require(array.shape == (2,), field, "each must be [t_start, t_end]", interval)
        _require(np.all(np.isfinite(array)), field, "must be finite", interval)
        _require(
            previous_end <= array[0] < array[1],
            field,
            f"must be sorted, disjoint, t_start >= {first:g} and t_start < t_end",
            intervals,
        )
        previous_end = array[1]


@dataclass(frozen=True)
class SensorParams:
    """The obstacle sensor [choice: the paper gives no sensor model].

    Attributes:
        rate_hz: sampling rate [Hz].
        sigma_x, sigma_y: standard deviation of the position noise [m].
        sigma_yaw: standard deviation of the yaw noise [rad].
        dropouts: intervals [t_start, t_end) [s], sorted and disjoint, in which every
            sample is flagged invalid. A sample exactly on a boundary may fall on
            either side (floating point); keep boundaries off the sample grid.
        drop_probability: probability that a sample is flagged invalid, independently
            per sample (seeded with the noise) [-].
        outliers: (t [s], dx [m], dy [m], dyaw [rad]) offsets added to the one
            sample nearest t (within half a period), to model spurious detections.
        outlier_rate_hz: mean number of random outliers per second [1/s]; each
            sample is an outlier with probability outlier_rate_hz / rate_hz
            (seeded with the noise), its position jumped by outlier_sigmas x
            sigma_x/sigma_y in a uniformly random direction and its yaw by
            outlier_sigmas x sigma_yaw with a random sign.
        outlier_sigmas: size of a random outlier in noise standard deviations.
        stalls: intervals [t_start, t_end) [s], sorted and disjoint, each
            starting after the first sample (t_start >= one period), in which
            the sensor repeats the values of its last sample before t_start.
    """

    rate_hz: float = 20.0
    sigma_x: float = 0.02
    sigma_y: float = 0.02
    sigma_yaw: float = 0.02
    dropouts: tuple[tuple[float, float], ...] = ()
    drop_probability: float = 0.0
    outliers: tuple[tuple[float, float, float, float], ...] = ()
    outlier_rate_hz: float = 0.0
    outlier_sigmas: float = 10.0
    stalls: tuple[tuple[float, float], ...] = ()

    def __post_init__(self):
        _positive(self, "rate_hz")
        _non_negative(self, "outlier_rate_hz")
        _positive(self, "outlier_sigmas")
        rate = self.outlier_rate_hz
        _require(
            rate <= self.rate_hz,
            "outlier_rate_hz",
            f"must be <= rate_hz = {self.rate_hz:g} (at most every sample)",
            rate,
        )
        _check_intervals(self.stalls, "stalls", first=self.period)
        for field in ("sigma_x", "sigma_y", "sigma_yaw"):
            _non_negative(self, field)
        p = self.drop_probability
        _require(
            np.isfinite(p) and 0 <= p <= 1, "drop_probability", "must be in [0, 1]", p
        )
        _check_intervals(self.dropouts, "dropouts")
        for outlier in self.outliers:
            array = np.asarray(outlier, dtype=float)
            _require(
                array.shape == (4,),
                "outliers",
                "each must be (t, dx, dy, dyaw)",
                outlier,
            )
            _require(np.all(np.isfinite(array)), "outliers", "must be finite", outlier)
            _require(array[0] >= 0, "outliers", "times must be >= 0", outlier)

    @property
    def period(self) -> float:
        """Sampling period [s]."""
        return 1.0 / self.rate_hz


@dataclass(frozen=True)
class EstimatorParams:
    """Tuning of `ObstacleEstimator`.

    Attributes:
        rate_hz: update rate [Hz]; the sensor's rate (a faster update only sees
            repeated samples, which it recognises by their stamp and skips).
        jerk_psd: power spectral density of the white jerk driving x and y
            [m^2/s^5]. The paper's obstacle has zero jerk; the default lets the
            filter follow mild changes of acceleration, and gives a steady-state
            velocity standard deviation of 3.5 cm/s at 20 Hz with 2 cm noise.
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
    """

    rate_hz: float = 20.0
    jerk_psd: float = 0.01
    yaw_acceleration_psd: float = 0.01
    sigma_x: float = 0.02
    sigma_y: float = 0.02
    sigma_yaw: float = 0.02
    gate_chi2: float = GATE_CHI2_3DOF_9999
    max_consecutive_gated: int = 10
    initial_velocity_sigma: float = 1.0
    initial_acceleration_sigma: float = 0.5
    initial_yaw_rate_sigma: float = 1.0
    reject_repeats: bool = False

    def __post_init__(self):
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


# ---------------------------------------------------------------------------
# The model: exact discretization of the continuous white-noise models.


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
    for axis in ((_X, _VX, _AX), (_Y, _VY, _AY)):
        Q[np.ix_(axis, axis)] = jerk
    yaw = (_YAW, _YAW_RATE)
    Q[np.ix_(yaw, yaw)] = params.yaw_acceleration_psd * np.array(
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


# ---------------------------------------------------------------------------
# The estimator system.


class ObstacleEstimator(LeafSystem):
    """Discrete Kalman filter for one obstacle, periodic at `params.rate_hz`.

    Input port `measurement`: `ObstacleMeasurement` [x, y, yaw, valid, time].
    Output ports (all evaluated at the context time, predicted from the filter's
    last step with the constant-acceleration model, so they are current even
    between updates and during dropouts):
      * `estimate`: `ObstacleEstimate` [x, y, vx, vy, ax, ay, yaw, yaw_rate] (SI);
        yaw wrapped to [-pi, pi). Zeros before the first valid measurement.
      * `covariance`: the full 8x8 covariance of `estimate`, flattened row-major
        (64-vector, SI units squared). Before initialization its diagonal is +inf.
      * `status`: `EstimatorStatus` (initialized flag, filter time, counters).

    Each update reads the measurement; one whose stamp is not newer than the
    filter's time has already been processed and is skipped. Otherwise:
      * not initialized: a valid sample initializes (mean from the sample, zero
        velocity, acceleration and yaw rate, covariance `initial_covariance`);
        invalid samples are ignored, there is nothing to predict yet;
      * valid = 0 (or a non-finite sample): predict only, covariance grows;
      * with `reject_repeats`, a valid sample bit-identical to the previous
        valid one: predict only, counted as `stale` (a stalled sensor);
      * innovation d^2 = nu^T S^-1 nu > gate_chi2: predict only, counted as gated;
        after `max_consecutive_gated` of these in a row, re-initialize from it;
      * otherwise the Kalman update (Joseph form).

    Why not Drake's `SteadyStateKalmanFilter` / `LuenbergerObserver`: both run a
    fixed gain and keep no covariance. Dropped and gated samples change the
    sequence of updates, so the gain and covariance after them differ from the
    steady state (the covariance must grow through a dropout and the gate needs
    the innovation covariance S, which depends on it). So the filter propagates
    its covariance; `SteadyStateKalmanGain` is the check it converges to.
    """

    def __init__(self, params: EstimatorParams):
        super().__init__()
        if not isinstance(params, EstimatorParams):
            raise TypeError(f"params: expected EstimatorParams, got {type(params)}")
        self._params = params
        self._H = np.array(MEASUREMENT_MATRIX)
        self._R = measurement_covariance(params)
        self._measurement = self.DeclareVectorInputPort("measurement", 5)
        self._mean_index = self.DeclareDiscreteState(NUM_STATES)
        self._covariance_index = self.DeclareDiscreteState(NUM_STATES * NUM_STATES)
        self._status_index = self.DeclareDiscreteState(
            len(EstimatorStatus.get_fields())
        )
        # The previous valid measurement (x, y, yaw), for the stall check.
        self._last_index = self.DeclareDiscreteState(np.full(NUM_MEASURED, np.nan))
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=params.period, offset_sec=0.0, update=self._Update
        )
        # Outputs depend on the state and the clock only, never directly on the
        # input: the estimator breaks algebraic loops in the full diagram.
        depends = {self.xd_ticket(), self.time_ticket()}
        self.DeclareVectorOutputPort(
            "estimate", NUM_STATES, self.CalcEstimate, prerequisites_of_calc=depends
        )
        self.DeclareVectorOutputPort(
            "covariance",
            NUM_STATES * NUM_STATES,
            self.CalcCovariance,
            prerequisites_of_calc=depends,
        )
        self.DeclareStateOutputPort("status", self._status_index)

    @property
    def params(self) -> EstimatorParams:
        return self._params

    def _read_state(self, context: Context):
        mean = context.get_discrete_state(self._mean_index).CopyToVector()
        covariance = (
            context.get_discrete_state(self._covariance_index)
            .CopyToVector()
            .reshape(NUM_STATES, NUM_STATES)
        )
        status = EstimatorStatus(
            context.get_discrete_state(self._status_index).CopyToVector()
        )
        return mean, covariance, status

    def SetFilterState(
        self,
        context: Context,
        mean,
        covariance,
        time: float,
    ) -> None:
        """Puts the filter in the initialized state with `mean` (8), `covariance`
        (8x8) at `time` [s]; counters are reset. For tests and warm starts."""
        mean = np.asarray(mean, dtype=float).reshape(NUM_STATES)
        covariance = np.asarray(covariance, dtype=float).reshape(NUM_STATES, NUM_STATES)
        status = EstimatorStatus(np.zeros(len(EstimatorStatus.get_fields())))
        status.initialized, status.time = 1.0, time
        context.SetDiscreteState(self._mean_index, mean)
        context.SetDiscreteState(self._covariance_index, covariance.ravel())
        context.SetDiscreteState(self._status_index, np.asarray(status[:]))

    def _predict(self, mean, covariance, dt):
        F = transition_matrix(dt)
        Q = process_noise_covariance(dt, self._params)
        return F @ mean, F @ covariance @ F.T + Q

    def _initialize(self, z):
        mean = np.zeros(NUM_STATES)
        mean[_X], mean[_Y], mean[_YAW] = z[0], z[1], wrap_angle(z[2])
        return mean, initial_covariance(self._params)

    def _Update(self, context: Context, discrete_state) -> EventStatus:
        m = ObstacleMeasurement(self._measurement.Eval(context))
        if not np.isfinite(m.time):
            raise RuntimeError(
                f"ObstacleEstimator: non-finite measurement time {m.time}"
            )
        mean, covariance, status = self._read_state(context)
        z = np.array([m.x, m.y, m.yaw])
        valid = m.valid > 0.5 and np.all(np.isfinite(z))
        last = context.get_discrete_state(self._last_index).CopyToVector()
        stale = bool(valid and self._params.reject_repeats and np.all(z == last))

        if status.initialized < 0.5:
            if not valid:
                return EventStatus.DidNothing()
            mean, covariance = self._initialize(z)
            status.initialized, status.time = 1.0, m.time
            discrete_state.set_value(self._last_index, z)
        elif m.time <= status.time:
            return EventStatus.DidNothing()  # the held sample, already used
        else:
            mean, covariance = self._predict(mean, covariance, m.time - status.time)
            status.time = m.time
            if not valid:
                status.dropped += 1
            elif stale:
                status.stale += 1
            else:
                discrete_state.set_value(self._last_index, z)
                innovation = z - self._H @ mean
                # The sensor wraps yaw; the innovation must be the short way round.
                innovation[2] = wrap_angle(innovation[2])
                S = self._H @ covariance @ self._H.T + self._R
                d2 = float(innovation @ np.linalg.solve(S, innovation))
                if d2 > self._params.gate_chi2:
                    status.gated += 1
                    status.consecutive_gated += 1
                    if status.consecutive_gated >= self._params.max_consecutive_gated:
                        mean, covariance = self._initialize(z)
                        status.reinitialized += 1
                        status.consecutive_gated = 0
                else:
                    K = np.linalg.solve(S, self._H @ covariance).T  # P H^T S^-1
                    mean = mean + K @ innovation
                    # Joseph form: stays symmetric positive definite in floating point.
                    I_KH = np.eye(NUM_STATES) - K @ self._H
                    covariance = I_KH @ covariance @ I_KH.T + K @ self._R @ K.T
                    status.accepted += 1
                    status.consecutive_gated = 0
        mean[_YAW] = wrap_angle(mean[_YAW])
        covariance = 0.5 * (covariance + covariance.T)
        discrete_state.set_value(self._mean_index, mean)
        discrete_state.set_value(self._covariance_index, covariance.ravel())
        discrete_state.set_value(self._status_index, np.asarray(status[:]))
        return EventStatus.Succeeded()

    def _predicted(self, context: Context):
        mean, covariance, status = self._read_state(context)
        dt = context.get_time() - status.time
        # No prediction backwards: a stamp ahead of the clock (possible only
        # with hand-fixed inputs) leaves the filter's own values.
        if dt > 0:
            mean, covariance = self._predict(mean, covariance, dt)
        mean[_YAW] = wrap_angle(mean[_YAW])
        return mean, covariance, status

    def CalcEstimate(self, context: Context, output: BasicVector) -> None:
        mean, _, status = self._predicted(context)
        output.SetFromVector(mean if status.initialized > 0.5 else np.zeros(NUM_STATES))

    def CalcCovariance(self, context: Context, output: BasicVector) -> None:
        _, covariance, status = self._predicted(context)
        if status.initialized < 0.5:
            covariance = np.diag(np.full(NUM_STATES, np.inf))
        output.SetFromVector(covariance.ravel())


# ---------------------------------------------------------------------------
# The sensor: a sub-diagram of Drake primitives.


def _piecewise_constant(
    intervals, values, rows: int, t_end: float
) -> PiecewisePolynomial:
    """Zero-order-hold trajectory equal to `values[i]` on `intervals[i]` and to 0
    elsewhere in [0, t_end]; after t_end it stays at its last segment's value."""
    points = {0.0, float(t_end)}
    for start, end in intervals:
        points.update(np.clip([start, end], 0.0, t_end))
    breaks = np.array(sorted(points) + [t_end + 1.0])
    samples = np.zeros((rows, len(breaks)))
    for k in range(len(breaks) - 1):
        middle = 0.5 * (breaks[k] + breaks[k + 1])
        for (start, end), value in zip(intervals, values):
            if start <= middle < end:
                samples[:, k] = value
    return PiecewisePolynomial.ZeroOrderHold(breaks, samples)


class _ValidFlag(LeafSystem):
    """valid = schedule * [draw >= drop_probability], input [schedule, draw]."""

    def __init__(self, drop_probability: float):
        super().__init__()
        self._p = float(drop_probability)
        self._in = self.DeclareVectorInputPort("u0", 2)
        self.DeclareVectorOutputPort("y0", 1, self._calc)

    def _calc(self, context, output):
        flag, draw = self._in.Eval(context)
        output.SetAtIndex(0, float(flag) * (1.0 if draw >= self._p else 0.0))


class _RandomOutliers(LeafSystem):
    """Random outlier offsets [dx, dy, dyaw] from a uniform draw [u0, u1, u2]:
    an outlier when u0 < outlier_rate_hz / rate_hz, then a jump of
    outlier_sigmas x (sigma_x cos(2 pi u1), sigma_y sin(2 pi u1)) and
    outlier_sigmas x sigma_yaw x sign(u2 - 1/2); zero otherwise."""

    def __init__(self, params: SensorParams):
        super().__init__()
        self._p = params.outlier_rate_hz / params.rate_hz
        k = params.outlier_sigmas
        self._scale = k * np.array([params.sigma_x, params.sigma_y, params.sigma_yaw])
        self._in = self.DeclareVectorInputPort("u0", NUM_MEASURED)
        self.DeclareVectorOutputPort("y0", NUM_MEASURED, self._calc)

    def _calc(self, context, output):
        u = self._in.Eval(context)
        if u[0] >= self._p:
            output.SetFromVector(np.zeros(NUM_MEASURED))
            return
        angle = 2.0 * np.pi * u[1]
        direction = np.array([np.cos(angle), np.sin(angle), np.sign(u[2] - 0.5)])
        output.SetFromVector(self._scale * direction)


class _Stall(LeafSystem):
    """Passes its input through, except in the stall intervals, where it
    outputs the input it saw at the last sample before the interval.

    Its periodic update runs at the sensor's sample times, in the same step as
    the sensor's hold, so the value it keeps is the one the hold sampled."""

    def __init__(self, stalls, period: float):
        super().__init__()
        self._stalls = [tuple(map(float, interval)) for interval in stalls]
        self._in = self.DeclareVectorInputPort("u0", NUM_MEASURED)
        self._held = self.DeclareDiscreteState(NUM_MEASURED)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareVectorOutputPort(
            "y0",
            NUM_MEASURED,
            self._calc,
            prerequisites_of_calc={
                self.xd_ticket(),
                self.time_ticket(),
                self._in.ticket(),
            },
        )

    def _stalled(self, t: float) -> bool:
        return any(start <= t < end for start, end in self._stalls)

    def _update(self, context, discrete_state):
        if not self._stalled(context.get_time()):
            discrete_state.set_value(self._held, self._in.Eval(context))

    def _calc(self, context, output):
        if self._stalled(context.get_time()):
            output.SetFromVector(context.get_discrete_state(self._held).CopyToVector())
        else:
            output.SetFromVector(self._in.Eval(context))


class _Clock(LeafSystem):
    """Outputs the time [s]."""

    def __init__(self):
        super().__init__()
        self.DeclareVectorOutputPort(
            "y0",
            1,
            lambda context, output: output.SetAtIndex(0, context.get_time()),
            prerequisites_of_calc={self.time_ticket()},
        )


def AddObstacleSensor(
    builder: DiagramBuilder,
    motion: ObstacleMotion,
    params: SensorParams,
    name: str = "obstacle_sensor",
    *,
    t_end: float,
) -> OutputPort:
    """Adds the measurement chain of one obstacle to `builder`; returns its
    `measurement` port (`ObstacleMeasurement`, held between samples).

    The chain is a sub-diagram named `name`: `truth` (TrajectorySource of the
    exact pose over [0, t_end]) + `noise_scale`(`noise`) (Gain of a Gaussian
    RandomSource) + `outliers` (TrajectorySource), summed by `sum`, yaw wrapped by
    `wrap`; `valid` = `schedule` (TrajectorySource, 0 in dropouts and after t_end)
    times [`drop_draw` >= drop_probability] (uniform RandomSource); `clock` gives
    the stamp; `mux` stacks them and `sample` (ZeroOrderHold at params.rate_hz)
    holds them. Samples are taken at k / rate_hz [s].

    Seeding: RandomSource has no per-instance seed in pydrake 1.51, so the noise
    is seeded through the context: call `SeedObstacleSensor(port, context, seed)`
    (or `SetRandomContext` on the whole diagram) before simulating. Without it
    every RandomSource gets a seed from a process-wide counter, so results then
    depend on how many sources were built before.
    """
    if not isinstance(params, SensorParams):
        raise TypeError(f"params: expected SensorParams, got {type(params)}")
    if not (np.isfinite(t_end) and t_end > 0):
        raise ValueError(f"t_end: must be finite and > 0, got {t_end!r}")
    period = params.period
    inner = DiagramBuilder()

    truth = inner.AddNamedSystem("truth", TrajectorySource(motion.trajectory(t_end)))
    noise = inner.AddNamedSystem(
        "noise", RandomSource(RandomDistribution.kGaussian, NUM_MEASURED, period)
    )
    scale = inner.AddNamedSystem(
        "noise_scale",
        Gain(k=np.array([params.sigma_x, params.sigma_y, params.sigma_yaw])),
    )
    half = 0.5 * period
    outliers = inner.AddNamedSystem(
        "outliers",
        TrajectorySource(
            _piecewise_constant(
                [(o[0] - half, o[0] + half) for o in params.outliers],
                [np.asarray(o[1:], dtype=float) for o in params.outliers],
                NUM_MEASURED,
                t_end,
            )
        ),
    )
    terms = [truth.get_output_port(), scale.get_output_port()]
    terms.append(outliers.get_output_port())
    if params.outlier_rate_hz > 0:
        # Added only when on: a fault-free sensor keeps its random streams.
        draw = inner.AddNamedSystem(
            "outlier_draw",
            RandomSource(RandomDistribution.kUniform, NUM_MEASURED, period),
        )
        jump = inner.AddNamedSystem("random_outliers", _RandomOutliers(params))
        inner.Connect(draw.get_output_port(0), jump.get_input_port())
        terms.append(jump.get_output_port())
    total = inner.AddNamedSystem("sum", Adder(len(terms), NUM_MEASURED))
    wrap = inner.AddNamedSystem("wrap", WrapToSystem(NUM_MEASURED))
    wrap.set_interval(2, -np.pi, np.pi)
    inner.Connect(noise.get_output_port(0), scale.get_input_port())
    for i, port in enumerate(terms):
        inner.Connect(port, total.get_input_port(i))
    inner.Connect(total.get_output_port(), wrap.get_input_port())
    values = wrap.get_output_port()
    if params.stalls:
        stall = inner.AddNamedSystem("stall", _Stall(params.stalls, period))
        inner.Connect(values, stall.get_input_port())
        values = stall.get_output_port()

    # Sensor on in the gaps between dropouts, and off after t_end (no truth there).
    on, gap_start = [], 0.0
    for start, end in params.dropouts:
        if start > gap_start:
            on.append((gap_start, min(start, t_end)))
        gap_start = max(gap_start, end)
    if gap_start < t_end:
        on.append((gap_start, t_end))
    schedule = inner.AddNamedSystem(
        "schedule",
        TrajectorySource(_piecewise_constant(on, [1.0] * len(on), 1, t_end)),
    )
    drop_draw = inner.AddNamedSystem(
        "drop_draw", RandomSource(RandomDistribution.kUniform, 1, period)
    )
    # Small LeafSystems rather than SymbolicVectorSystem: Drake's
    # SymbolicVectorSystem without state aborts in CalcTimeDerivatives once the
    # enclosing diagram has continuous state (the path dynamics).
    valid = inner.AddNamedSystem("valid", _ValidFlag(params.drop_probability))
    valid_in = inner.AddNamedSystem("valid_inputs", Multiplexer([1, 1]))
    inner.Connect(schedule.get_output_port(), valid_in.get_input_port(0))
    inner.Connect(drop_draw.get_output_port(0), valid_in.get_input_port(1))
    inner.Connect(valid_in.get_output_port(0), valid.get_input_port())

    clock = inner.AddNamedSystem("clock", _Clock())

    mux = inner.AddNamedSystem("mux", Multiplexer([NUM_MEASURED, 1, 1]))
    inner.Connect(values, mux.get_input_port(0))
    inner.Connect(valid.get_output_port(), mux.get_input_port(1))
    inner.Connect(clock.get_output_port(), mux.get_input_port(2))
    # The hold starts at zero, which reads as "invalid": nothing before t = 0.
    sample = inner.AddNamedSystem("sample", ZeroOrderHold(period, 5))
    inner.Connect(mux.get_output_port(0), sample.get_input_port())
    inner.ExportOutput(sample.get_output_port(), "measurement")

    sensor = inner.Build()
    sensor.set_name(name)
    builder.AddSystem(sensor)
    return sensor.GetOutputPort("measurement")


def SeedObstacleSensor(
    measurement_port: OutputPort, root_context: Context, seed: int
) -> None:
    """Seeds the noise and drops of the sensor owning `measurement_port` (the port
    `AddObstacleSensor` returned) in `root_context`. Same seed, same samples."""
    sensor = measurement_port.get_system()
    if not isinstance(sensor, Diagram):
        raise TypeError(
            "measurement_port: expected the port AddObstacleSensor returned"
        )
    sensor.SetRandomContext(
        sensor.GetMyMutableContextFromRoot(root_context), RandomGenerator(int(seed))
    )


# ---------------------------------------------------------------------------
# Sensor + estimator on their own, for tests and analysis.


@dataclass(frozen=True, eq=False)
class TrackingLog:
    """Logged at every sensor tick k / rate_hz, before that tick's update (Drake
    publishes at the end of the step that reaches t_k and updates at the start of
    the next); outputs are still evaluated at t_k.

    Attributes:
        times: (n,) [s].
        truth: (n, 8) true state in the estimate layout (yaw unwrapped).
        measurement: (n, 5) the held measurement seen at each tick.
        estimate: (n, 8) estimate output. covariance: (n, 8, 8). status: (n, 7).
    """

    times: np.ndarray
    truth: np.ndarray
    measurement: np.ndarray
    estimate: np.ndarray
    covariance: np.ndarray
    status: np.ndarray


def SimulateObstacleTracking(
    motion: ObstacleMotion,
    sensor: SensorParams,
    estimator: EstimatorParams,
    *,
    t_end: float,
    seed: int,
) -> TrackingLog:
    """Runs `AddObstacleSensor` -> `ObstacleEstimator` over [0, t_end] [s]."""
    builder = DiagramBuilder()
    measurement = AddObstacleSensor(builder, motion, sensor, t_end=t_end)
    dut = builder.AddNamedSystem("estimator", ObstacleEstimator(estimator))
    builder.Connect(measurement, dut.GetInputPort("measurement"))
    period = sensor.period
    loggers = {
        "measurement": LogVectorOutput(measurement, builder, publish_period=period),
        "estimate": LogVectorOutput(dut.GetOutputPort("estimate"), builder, period),
        "covariance": LogVectorOutput(dut.GetOutputPort("covariance"), builder, period),
        "status": LogVectorOutput(dut.GetOutputPort("status"), builder, period),
    }
    diagram = builder.Build()
    diagram.set_name("obstacle_tracking")
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    SeedObstacleSensor(measurement, context, seed)
    simulator.AdvanceTo(t_end)
    logs = {key: logger.FindLog(context) for key, logger in loggers.items()}
    times = logs["estimate"].sample_times()
    return TrackingLog(
        times=times,
        truth=motion.state_at(times),
        measurement=logs["measurement"].data().T,
        estimate=logs["estimate"].data().T,
        covariance=logs["covariance"].data().T.reshape(-1, NUM_STATES, NUM_STATES),
        status=logs["status"].data().T,
    )
