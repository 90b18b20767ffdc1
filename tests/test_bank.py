"""The obstacle sensor and estimator banks (estimation/bank.py) against the
per-obstacle chains they replace (AddObstacleSensor -> ObstacleEstimator).

The oracle is the second implementation: one chain per obstacle, built in a
diagram of its own and seeded with the same seed (`SetRandomContext` hands
the RandomSources their seeds in the order they were added, and the bank
adds them in the chains' order). Ten obstacles exercise every branch of the
filter: constant-acceleration and spinning obstacles, recorded obstacles that
appear and vanish (lifetimes), random drops and a dropout (predictions and
track loss with a short timeout, then re-birth), fixed and random outliers
(gating and re-initialization after `max_consecutive_gated`), and a stall
(stale repeats). Expected agreement: bit for bit, since the bank evaluates
the same expressions (the same trajectories, numpy's matmul and
linalg.solve per stacked slice with the same BLAS/LAPACK calls).
"""

import numpy as np
import pytest
from pydrake.common import RandomGenerator
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from pfs_drake.estimation.bank import (
    STATUS_SIZE,
    AddObstacleSensorBank,
    ObstacleEstimatorBank,
)
from pfs_drake.estimation.estimator import (
    AddObstacleSensor,
    EstimatorParams,
    ObstacleEstimator,
    SensorParams,
)
from pfs_drake.model.obstacle import ObstacleMotion, TrajectoryMotion

T_END = 8.0
SEED = 7
# Logged at the sensor rate and at a control rate in between, so that the
# predicted outputs between updates are compared too.
LOG_PERIOD = 0.01


def _motions():
    rng = np.random.default_rng(3)
    motions = []
    for k in range(7):
        motions.append(
            ObstacleMotion(
                position=rng.uniform(-5, 5, 2),
                velocity=rng.uniform(-0.5, 0.5, 2),
                acceleration=rng.uniform(-0.1, 0.1, 2),
                yaw=rng.uniform(-3, 3),
                yaw_rate=[0.0, 2.5][k % 2],  # spinning: the yaw wraps
            )
        )
    for t0, t1 in ((1.0, 4.0), (2.55, 7.0), (0.0, 3.3)):
        t = np.linspace(t0, t1, 12)
        samples = np.column_stack([t, 1.0 + 0.3 * t, -2.0 + 0.1 * t**2, 0.4 * t])
        motions.append(TrajectoryMotion(samples))
    return motions


SENSOR = SensorParams(
    rate_hz=20.0,
    sigma_x=0.02,
    sigma_y=0.02,
    sigma_yaw=0.02,
    dropouts=((3.01, 5.52),),
    drop_probability=0.2,
    outliers=((1.0, 2.0, -1.0, 0.5), (1.2, 2.0, -1.0, 0.5)),
    outlier_rate_hz=1.5,
    outlier_sigmas=40.0,
    stalls=((6.03, 6.81),),
)
ESTIMATOR = EstimatorParams(
    rate_hz=20.0, reject_repeats=True, track_timeout=1.0, max_consecutive_gated=2
)


def _run(bank: bool, motions, sensor=SENSOR, estimator=ESTIMATOR):
    builder = DiagramBuilder()
    n = len(motions)
    loggers = {}
    if bank:
        sensors = AddObstacleSensorBank(builder, motions, sensor, t_end=T_END)
        filters = builder.AddSystem(ObstacleEstimatorBank(estimator, n))
        builder.Connect(
            sensors.GetOutputPort("measurements"),
            filters.GetInputPort("measurements"),
        )
        for name, port in (
            ("measurement", sensors.GetOutputPort("measurements")),
            ("estimate", filters.GetOutputPort("estimates")),
            ("covariance", filters.GetOutputPort("covariances")),
            ("status", filters.GetOutputPort("statuses")),
        ):
            loggers[name] = [LogVectorOutput(port, builder, LOG_PERIOD)]
    else:
        for name in ("measurement", "estimate", "covariance", "status"):
            loggers[name] = []
        for j, motion in enumerate(motions):
            port = AddObstacleSensor(
                builder, motion, sensor, f"sensor_{j}", t_end=T_END
            )
            est = builder.AddSystem(ObstacleEstimator(estimator))
            builder.Connect(port, est.GetInputPort("measurement"))
            for name, out in (
                ("measurement", port),
                ("estimate", est.GetOutputPort("estimate")),
                ("covariance", est.GetOutputPort("covariance")),
                ("status", est.GetOutputPort("status")),
            ):
                loggers[name].append(LogVectorOutput(out, builder, LOG_PERIOD))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    diagram.SetRandomContext(context, RandomGenerator(SEED))
    simulator.AdvanceTo(T_END - 0.5)
    return {
        name: np.vstack([lg.FindLog(context).data() for lg in logs])
        for name, logs in loggers.items()
    }


@pytest.fixture(scope="module")
def both():
    motions = _motions()
    return _run(False, motions), _run(True, motions)


@pytest.mark.parametrize("name", ["measurement", "estimate", "covariance", "status"])
def test_bank_reproduces_the_chains_bit_for_bit(both, name):
    chains, bank = both
    # Infinite diagonals before a track: compare with NaN-aware equality.
    np.testing.assert_array_equal(bank[name], chains[name])


def test_the_scenario_exercises_every_filter_branch(both):
    """The comparison above is only as good as the branches it visits."""
    _, bank = both
    status = bank["status"][:, -1].reshape(-1, STATUS_SIZE)  # final status per obstacle
    names = ["accepted", "gated", "dropped", "reinitialized", "stale", "lost"]
    index = {
        "accepted": 2,
        "gated": 3,
        "dropped": 4,
        "reinitialized": 5,
        "stale": 7,
        "lost": 9,
    }
    totals = {k: status[:, index[k]].sum() for k in names}
    assert all(v > 0 for v in totals.values()), totals
    # Measured obstacles absent for part of the run: invalid outside lifetimes.
    valid = bank["measurement"].reshape(10, 5, -1)[:, 3]
    assert valid[7:].min() == 0.0 and valid[7:].max() == 1.0


def test_bank_without_faults_matches_too():
    """The fault-free sensor (no outlier draw source: other random streams)."""
    motions = _motions()[:4]
    plain = SensorParams(rate_hz=10.0, sigma_x=0.05, sigma_y=0.01, sigma_yaw=0.1)
    estimator = EstimatorParams(rate_hz=10.0)
    chains = _run(False, motions, plain, estimator)
    bank = _run(True, motions, plain, estimator)
    for name in chains:
        np.testing.assert_array_equal(bank[name], chains[name])


def test_bank_rejects_a_non_finite_stamp():
    system = ObstacleEstimatorBank(ESTIMATOR, 2)
    simulator = Simulator(system)
    context = simulator.get_mutable_context()
    system.GetInputPort("measurements").FixValue(
        context, [0, 0, 0, 1, 0.0, 0, 0, 0, 1, np.nan]
    )
    with pytest.raises(RuntimeError, match="non-finite measurement time nan"):
        simulator.AdvanceTo(0.1)


@pytest.mark.parametrize("max_gated", [1, 3])
def test_bank_matches_when_every_obstacle_is_gated_at_once(max_gated):
    """No drops: every track steps together (the bank's all-rows path), and a
    fixed outlier gates all of them in the same update (re-initialized at
    once with max_consecutive_gated 1, kept predicting with 3)."""
    motions = _motions()[:5]
    sensor = SensorParams(rate_hz=20.0, outliers=((1.0, 3.0, -2.0, 1.0),))
    estimator = EstimatorParams(
        rate_hz=20.0, reject_repeats=True, max_consecutive_gated=max_gated
    )
    chains = _run(False, motions, sensor, estimator)
    bank = _run(True, motions, sensor, estimator)
    for name in chains:
        np.testing.assert_array_equal(bank[name], chains[name])
    status = bank["status"][:, -1].reshape(-1, STATUS_SIZE)
    assert (status[:, 3] >= 1).all()  # every obstacle gated
    assert (status[:, 5] >= 1).all() == (max_gated == 1)  # re-initialized


@pytest.mark.parametrize("n", [1, 2, 3])
def test_bank_few_obstacles_paths_match_the_chains(n, monkeypatch):
    """With a few obstacles the bank's usual update and predicted means take
    their float-tested paths (`_usual`, `_few_predicted_means`); with the
    faulty sensor some updates take the general path. Both are checked
    against the per-obstacle chains bit for bit, and the fast paths must
    have been taken."""
    taken = {"usual": 0, "means": 0}
    usual, means = (
        ObstacleEstimatorBank._usual,
        ObstacleEstimatorBank._few_predicted_means,
    )

    def counted_usual(self, *args):
        result = usual(self, *args)
        taken["usual"] += bool(result)
        return result

    def counted_means(self, *args):
        result = means(self, *args)
        taken["means"] += result is not None
        return result

    monkeypatch.setattr(ObstacleEstimatorBank, "_usual", counted_usual)
    monkeypatch.setattr(ObstacleEstimatorBank, "_few_predicted_means", counted_means)
    motions = _motions()[:n]
    chains = _run(False, motions)
    bank = _run(True, motions)
    for name in chains:
        np.testing.assert_array_equal(bank[name], chains[name])
    assert taken["usual"] > 10 and taken["means"] > 10
