"""The obstacles' part of the PFS diagram (`diagram.MakePfsDiagram`): per
obstacle its true-pose source and, for all obstacles at once, the sensor bank
and the estimator bank, with the per-obstacle ports the other systems and the
exports read."""

from __future__ import annotations

from dataclasses import dataclass, field

from pydrake.systems.primitives import Demultiplexer, Multiplexer, TrajectorySource

from pfs_drake.estimation.bank import (
    MEASUREMENT_SIZE,
    STATUS_SIZE,
    AddObstacleSensorBank,
)
from pfs_drake.estimation.bank_imm import MakeObstacleEstimatorBank
from pfs_drake.estimation.kalman import NUM_STATES
from pfs_drake.scenario import BuiltScenario
from pfs_drake.sim.monitors import ObstacleTruth


@dataclass
class ObstaclePorts:
    """The output ports of the obstacles' part of a diagram, one per obstacle:
    `states` (the estimate, or the true state with true obstacles),
    `statuses`, `covariances` and `sensors` (with true obstacles: `statuses`
    the true presences' `ObstacleTruth.status` when an obstacle has a
    lifetime, else empty like the others), `truths` (the true-pose sources)
    and `presences`."""

    states: list = field(default_factory=list)
    statuses: list = field(default_factory=list)
    covariances: list = field(default_factory=list)
    sensors: list = field(default_factory=list)
    truths: list = field(default_factory=list)
    # Per obstacle, its presence source's port (1 present, 0 absent), or None
    # for an obstacle that is always there (constant acceleration).
    presences: list = field(default_factory=list)
    # The estimator bank's stacked `estimates` and `statuses` ports (the
    # alarm classifier reads them); None with true obstacles.
    stacked_estimates: object = None
    stacked_statuses: object = None
    # Per obstacle the exported `present_{j}` port (a constant 1 for an
    # obstacle without a lifetime), when any obstacle has a lifetime.
    present_ports: list = field(default_factory=list)
    # The stacked outputs whose per-obstacle split is built on first use
    # (`per_obstacle`): {suffix: (target list, stacked port, size)}.
    lazy: dict = field(default_factory=dict)
    builder: object = None

    def per_obstacle(self, suffix: str) -> list:
        """The per-obstacle ports of `suffix` ("estimate", "covariance",
        "status", "measurement"), splitting the estimator bank's stacked
        output by a Demultiplexer "obstacle_{name}_split" the first time they
        are asked for. Only what some system reads or the diagram exports is
        split: an unread Demultiplexer's n outputs would still be notified of
        every change of its input (the covariances change with the clock, at
        every integrator stage), Drake's dependency tracking costing per
        tick in proportion to the number of obstacles."""
        pending = self.lazy.pop(suffix, None)
        if pending is not None:
            name, out, stacked, size = pending
            n = stacked.size() // size
            split = self.builder.AddNamedSystem(
                f"obstacle_{name}_split", Demultiplexer(n * size, size)
            )
            self.builder.Connect(stacked, split.get_input_port(0))
            out.extend(split.get_output_port(j) for j in range(n))
        return {
            "estimate": self.states,
            "covariance": self.covariances,
            "status": self.statuses,
            "measurement": self.sensors,
        }[suffix]


def AddObstacles(
    builder, built: BuiltScenario, t_end: float, true_obstacles: bool
) -> ObstaclePorts:
    """Per obstacle j: its true-pose source "obstacle_truth_{j}", and either
    its true state "obstacle_state_{j}" (`true_obstacles`), or, for all
    obstacles at once, the sensors "obstacle_sensors" (`AddObstacleSensorBank`)
    feeding the filters "obstacle_estimators" (`ObstacleEstimatorBank`),
    whose stacked outputs Demultiplexers "obstacle_{name}_split" split into
    the per-obstacle ports of `ObstaclePorts`: the estimates here (exported
    per obstacle), the others when first asked for (`per_obstacle`)."""
    ports = ObstaclePorts()
    lifetimes = any_lifetime(built)
    n = len(built.motions)
    if not true_obstacles and n:
        sensors = AddObstacleSensorBank(
            builder, built.motions, built.sensor, t_end=t_end
        )
        bank = builder.AddNamedSystem(
            "obstacle_estimators", MakeObstacleEstimatorBank(built.estimator, n)
        )
        builder.Connect(
            sensors.GetOutputPort("measurements"), bank.GetInputPort("measurements")
        )
        ports.stacked_estimates = bank.GetOutputPort("estimates")
        ports.stacked_statuses = bank.GetOutputPort("statuses")
        ports.builder = builder
        ports.lazy = {
            "measurement": (
                "measurements",
                ports.sensors,
                sensors.GetOutputPort("measurements"),
                MEASUREMENT_SIZE,
            ),
            "estimate": (
                "estimates",
                ports.states,
                ports.stacked_estimates,
                NUM_STATES,
            ),
            "status": ("statuses", ports.statuses, ports.stacked_statuses, STATUS_SIZE),
            "covariance": (
                "covariances",
                ports.covariances,
                bank.GetOutputPort("covariances"),
                NUM_STATES**2,
            ),
        }
        # Exported per obstacle (`estimate_{j}`, `_connect_obstacles`).
        ports.per_obstacle("estimate")
    for j, motion in enumerate(built.motions):
        if true_obstacles:
            truth = builder.AddNamedSystem(f"obstacle_state_{j}", ObstacleTruth(motion))
            ports.states.append(truth.GetOutputPort("state"))
            if lifetimes:
                ports.statuses.append(truth.GetOutputPort("status"))
        ports.truths.append(
            builder.AddNamedSystem(
                f"obstacle_truth_{j}", TrajectorySource(motion.trajectory(t_end))
            )
        )
        presence = motion.presence(t_end)
        ports.presences.append(
            None
            if presence is None
            else builder.AddNamedSystem(
                f"obstacle_presence_{j}", TrajectorySource(presence)
            ).get_output_port()
        )
    return ports


def any_lifetime(built: BuiltScenario) -> bool:
    """Whether an obstacle of `built` has a lifetime (a recorded trajectory):
    then the diagram carries presence signals and the log `obs{j}_present`."""
    return any(m.lifetime is not None for m in built.motions)


# The per-obstacle exports that are also exported stacked, all obstacles in
# one port ({prefix: (stacked name, size per obstacle)}): `simulate` logs the
# stacked port (one logger instead of one per obstacle and tick) and reads
# `{prefix}_{j}` from it.
STACKED_EXPORTS = {
    "truth": ("truths", 3),
    "estimate": ("estimates", NUM_STATES),
    "present": ("presents", 1),
}


def export_stacked(builder, obstacles: ObstaclePorts, true: bool) -> None:
    """Exports `STACKED_EXPORTS`: "truths" and "presents" stacked by
    Multiplexers "obstacle_truths", "obstacle_presents" (C++, from the same
    sources as `truth_{j}`, `present_{j}`), "estimates" the estimator bank's
    own stacked output (estimated obstacles only)."""
    n = len(obstacles.truths)
    if n == 0:
        return
    mux = builder.AddNamedSystem("obstacle_truths", Multiplexer([3] * n))
    for j, truth in enumerate(obstacles.truths):
        builder.Connect(truth.get_output_port(), mux.get_input_port(j))
    builder.ExportOutput(mux.get_output_port(0), "truths")
    if obstacles.stacked_estimates is not None:
        builder.ExportOutput(obstacles.stacked_estimates, "estimates")
    if any(p is not None for p in obstacles.presences):
        mux = builder.AddNamedSystem("obstacle_presents", Multiplexer([1] * n))
        for j, port in enumerate(obstacles.present_ports):
            builder.Connect(port, mux.get_input_port(j))
        builder.ExportOutput(mux.get_output_port(0), "presents")
