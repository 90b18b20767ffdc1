"""The obstacles' sensors and estimator bank on their own (no robot): the
tracks of any motion model for tests and for the prediction studies
(analysis/coverage.py)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from pfs_drake.estimation.bank import (
    MEASUREMENT_SIZE,
    STATUS_SIZE,
    AddObstacleSensorBank,
)
from pfs_drake.estimation.bank_imm import MakeObstacleEstimatorBank
from pfs_drake.estimation.kalman import NUM_STATES, EstimatorParams
from pfs_drake.estimation.sensor import SensorParams


@dataclass(frozen=True, eq=False)
class BankTracks:
    """Logged at every sensor tick k / rate_hz (before that tick's update,
    as `estimator.TrackingLog`), per obstacle j.

    Attributes:
        times: (n,) [s].
        truth: (N, n, 8) true states in the estimate layout.
        estimate: (N, n, 8). covariance: (N, n, 8, 8). status: (N, n, 11).
        measurement: (N, n, 5) the sensor's output [x (m), y (m), yaw
            (rad), valid, stamp (s)] logged at the same instants (its
            stamp says which sample it is).
    """

    times: np.ndarray
    truth: np.ndarray
    estimate: np.ndarray
    covariance: np.ndarray
    status: np.ndarray
    measurement: np.ndarray | None = None


def SimulateBankTracking(
    motions,
    sensor: SensorParams,
    estimator: EstimatorParams,
    *,
    t_end: float,
    seed: int,
) -> BankTracks:
    """Runs `AddObstacleSensorBank` -> the estimator bank of
    `estimator.model` on `motions` over [0, t_end] [s]; the random sources
    are seeded from `seed` (`Diagram.SetRandomContext`)."""
    n = len(motions)
    if n == 0:
        raise ValueError("motions: at least one obstacle is needed")
    builder = DiagramBuilder()
    sensors = AddObstacleSensorBank(builder, motions, sensor, t_end=t_end)
    bank = builder.AddNamedSystem(
        "obstacle_estimators", MakeObstacleEstimatorBank(estimator, n)
    )
    builder.Connect(
        sensors.GetOutputPort("measurements"), bank.GetInputPort("measurements")
    )
    period = sensor.period
    loggers = {
        name: LogVectorOutput(bank.GetOutputPort(name), builder, period)
        for name in ("estimates", "covariances", "statuses")
    }
    loggers["measurements"] = LogVectorOutput(
        sensors.GetOutputPort("measurements"), builder, period
    )
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    diagram.SetRandomContext(context, RandomGenerator(int(seed)))
    simulator.AdvanceTo(t_end)
    logs = {k: v.FindLog(context) for k, v in loggers.items()}
    times = logs["estimates"].sample_times()
    k = len(times)
    est = logs["estimates"].data().T.reshape(k, n, NUM_STATES)
    cov = logs["covariances"].data().T.reshape(k, n, NUM_STATES, NUM_STATES)
    status = logs["statuses"].data().T.reshape(k, n, STATUS_SIZE)
    return BankTracks(
        times=times,
        truth=np.stack([m.state_at(times) for m in motions]),
        estimate=np.swapaxes(est, 0, 1),
        covariance=np.swapaxes(cov, 0, 1),
        status=np.swapaxes(status, 0, 1),
        measurement=np.swapaxes(
            logs["measurements"].data().T.reshape(k, n, MEASUREMENT_SIZE), 0, 1
        ),
    )


__all__ = ["BankTracks", "SimulateBankTracking"]
