"""The obstacle estimator system (spec section 2.4: "the obstacle's pose is not
known and is estimated from sensing").

`ObstacleEstimator` is a discrete Kalman filter on the model of
`pfs_drake.estimation.kalman` (constant acceleration in x and y, constant rate
in yaw) with dropped-measurement prediction, chi-square innovation gating and
re-initialization after a run of gated measurements. It reads the
measurements of `pfs_drake.estimation.sensor`, whose `time` stamp says when
the sample was taken: the filter predicts to that time, so it is exact
whatever the phase between the sensor's hold and the estimator's update (in
one diagram both tick at k/rate; Drake then hands the estimator the sample
taken one period earlier, and the stamp says so).

The sensor's and the model's names are re-exported here, so that
`pfs_drake.estimation.estimator` remains the one import for the whole chain.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common.containers import namedview
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import (
    BasicVector,
    Context,
    DiagramBuilder,
    EventStatus,
    LeafSystem,
    ValueProducer,
)
from pydrake.systems.primitives import LogVectorOutput

from pfs_drake.estimation.kalman import (
    _X,
    _Y,
    _YAW,
    GATE_CHI2_3DOF_9999,
    MEASUREMENT_MATRIX,
    NUM_STATES,
    EstimatorParams,
    SteadyStateKalmanGain,
    initial_covariance,
    measurement_covariance,
    process_noise_covariance,
    transition_matrix,
    wrap_angle,
)
from pfs_drake.estimation.models import model_initial_covariance, propagate
from pfs_drake.estimation.sensor import (
    NUM_MEASURED,
    AddObstacleSensor,
    ObstacleMeasurement,
    SeedObstacleSensor,
    SensorParams,
)
from pfs_drake.model.obstacle import ObstacleMotion

__all__ = [
    "GATE_CHI2_3DOF_9999",
    "MEASUREMENT_MATRIX",
    "NUM_MEASURED",
    "NUM_STATES",
    "AddObstacleSensor",
    "EstimatorParams",
    "EstimatorStatus",
    "ObstacleEstimate",
    "ObstacleEstimator",
    "ObstacleMeasurement",
    "SeedObstacleSensor",
    "SensorParams",
    "SimulateObstacleTracking",
    "SteadyStateKalmanGain",
    "TrackingLog",
    "initial_covariance",
    "measurement_covariance",
    "process_noise_covariance",
    "transition_matrix",
    "wrap_angle",
]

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
        "last_seen",  # s: the stamp of the last valid measurement
        "lost",  # tracks dropped after track_timeout without a valid measurement
        # Measurements used in an update since the track's birth or last
        # re-initialization (0: its velocity is the prior's; a track that
        # coasted since keeps its count).
        "updates",
    ],
)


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
      * `status`: `EstimatorStatus` (initialized flag, filter time, counters;
        `updates`: the accepted measurements since the track's birth or
        last re-initialization, what tells a track whose velocity was never
        measured from one that coasted).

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
    Track lifetime: a track is born at the first valid measurement (the
    initialization above) and dropped when an invalid one comes more than
    `params.track_timeout` after the last valid one (`last_seen`): the
    filter is then uninitialized again (estimate zeros, covariance +inf,
    `initialized` 0: the classifier and the controllers treat the obstacle as
    not there), `lost` counts it, and the next valid measurement births a new
    track. Gated and stale measurements count as seen (the sensor reported
    the obstacle).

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
        if params.model == "imm":
            raise ValueError(
                "model: 'imm' runs in ObstacleEstimatorBank (its model filters "
                "and probabilities); ObstacleEstimator runs one model"
            )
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
        # input: the estimator breaks algebraic loops in the full diagram. The
        # estimate reads a cache entry, the mean predicted to the context's
        # time (once per time however often it is read; the full diagram reads
        # it every control tick); the covariance output, which the full
        # diagram does not read, predicts the covariance only when evaluated.
        depends = {self.xd_ticket(), self.time_ticket()}
        self._predicted_mean = self.DeclareCacheEntry(
            "mean predicted to the context time (zeros before initialization)",
            ValueProducer(
                allocate=AbstractValue.Make(np.zeros(NUM_STATES)).Clone,
                calc=self._calc_predicted_mean,
            ),
            prerequisites_of_calc=depends,
        )
        self.DeclareVectorOutputPort(
            "estimate",
            NUM_STATES,
            self.CalcEstimate,
            prerequisites_of_calc={self._predicted_mean.ticket()},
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
        status.initialized, status.time, status.last_seen = 1.0, time, time
        context.SetDiscreteState(self._mean_index, mean)
        context.SetDiscreteState(self._covariance_index, covariance.ravel())
        context.SetDiscreteState(self._status_index, np.asarray(status[:]))

    def _predict(self, mean, covariance, dt):
        if self._params.model != "constant_acceleration":
            m, P = propagate(
                self._params.model, mean[None], covariance[None], dt, self._params
            )
            return m[0], P[0]
        F = transition_matrix(dt)
        Q = process_noise_covariance(dt, self._params)
        return F @ mean, F @ covariance @ F.T + Q

    def _initialize(self, z):
        mean = np.zeros(NUM_STATES)
        mean[_X], mean[_Y], mean[_YAW] = z[0], z[1], wrap_angle(z[2])
        return mean, model_initial_covariance(self._params.model, self._params)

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
            status.last_seen, status.consecutive_gated = m.time, 0.0
            status.updates = 0.0
            discrete_state.set_value(self._last_index, z)
        elif m.time <= status.time:
            return EventStatus.DidNothing()  # the held sample, already used
        elif not valid and self._timed_out(m.time, status):
            # Unseen for longer than the timeout: the track is dropped.
            status.initialized, status.time = 0.0, m.time
            status.lost += 1
            status.consecutive_gated = status.updates = 0
            discrete_state.set_value(self._mean_index, np.zeros(NUM_STATES))
            discrete_state.set_value(
                self._covariance_index, initial_covariance(self._params).ravel()
            )
            discrete_state.set_value(self._status_index, np.asarray(status[:]))
            discrete_state.set_value(self._last_index, np.full(NUM_MEASURED, np.nan))
            return EventStatus.Succeeded()
        else:
            mean, covariance = self._predict(mean, covariance, m.time - status.time)
            status.time = m.time
            if valid:
                status.last_seen = m.time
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
                        status.consecutive_gated = status.updates = 0
                else:
                    K = np.linalg.solve(S, self._H @ covariance).T  # P H^T S^-1
                    mean = mean + K @ innovation
                    # Joseph form: stays symmetric positive definite in floating point.
                    I_KH = np.eye(NUM_STATES) - K @ self._H
                    covariance = I_KH @ covariance @ I_KH.T + K @ self._R @ K.T
                    status.accepted += 1
                    status.updates += 1
                    status.consecutive_gated = 0
        mean[_YAW] = wrap_angle(mean[_YAW])
        covariance = 0.5 * (covariance + covariance.T)
        discrete_state.set_value(self._mean_index, mean)
        discrete_state.set_value(self._covariance_index, covariance.ravel())
        discrete_state.set_value(self._status_index, np.asarray(status[:]))
        return EventStatus.Succeeded()

    def _timed_out(self, t: float, status) -> bool:
        """Whether a track last seen at `status.last_seen` is dropped at `t` [s]."""
        timeout = self._params.track_timeout
        return timeout is not None and t - status.last_seen > timeout

    def _predicted(self, context: Context):
        mean, covariance, status = self._read_state(context)
        dt = context.get_time() - status.time
        # No prediction backwards: a stamp ahead of the clock (possible only
        # with hand-fixed inputs) leaves the filter's own values.
        if dt > 0:
            mean, covariance = self._predict(mean, covariance, dt)
        mean[_YAW] = wrap_angle(mean[_YAW])
        return mean, covariance, status

    def _calc_predicted_mean(self, context: Context, value) -> None:
        status = EstimatorStatus(
            context.get_discrete_state(self._status_index).get_value()
        )
        if status.initialized < 0.5:
            value.set_value(np.zeros(NUM_STATES))
            return
        mean = context.get_discrete_state(self._mean_index).CopyToVector()
        dt = context.get_time() - status.time
        if dt > 0:  # the mean part of `_predict`
            if self._params.model != "constant_acceleration":
                mean = propagate(self._params.model, mean[None], None, dt, self._params)
                mean = mean[0][0]
            else:
                mean = transition_matrix(dt) @ mean
        mean[_YAW] = wrap_angle(mean[_YAW])
        value.set_value(mean)

    def CalcEstimate(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._predicted_mean.Eval(context))

    def CalcCovariance(self, context: Context, output: BasicVector) -> None:
        _, covariance, status = self._predicted(context)
        if status.initialized < 0.5:
            covariance = np.diag(np.full(NUM_STATES, np.inf))
        output.SetFromVector(covariance.ravel())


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
        estimate: (n, 8) estimate output. covariance: (n, 8, 8). status: (n, 11).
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
