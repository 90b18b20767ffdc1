"""The obstacles' part of the PFS diagram (`diagram.MakePfsDiagram`): for all
obstacles at once their true poses and presences, the sensor bank and the
estimator bank, with the per-obstacle ports the other systems and the
exports read split from them only when asked for."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.systems.primitives import (
    ConstantVectorSource,
    Demultiplexer,
    Selector,
    SelectorParams,
    TrajectorySource,
)

from pfs_drake.estimation.bank import (
    MEASUREMENT_SIZE,
    STATUS_SIZE,
    STREAMS_NAME,
    AddObstacleSensorBank,
    stack_by_breaks,
)
from pfs_drake.estimation.bank_imm import MakeObstacleEstimatorBank
from pfs_drake.estimation.kalman import NUM_STATES
from pfs_drake.scenario import BuiltScenario
from pfs_drake.sim.monitors import ObstacleTruth


@dataclass
class ObstaclePorts:
    """The output ports of the obstacles' part of a diagram. Stacked (all
    obstacles in one port, obstacle by obstacle): `stacked_truths` (3 n, the
    true poses [x, y, yaw]), `stacked_presents` (n, 1 present, 0 absent;
    None when no obstacle has a lifetime), and with estimated obstacles
    `stacked_estimates` and `stacked_statuses` (the estimator bank's).
    Per obstacle, split from those when first asked for (`per_obstacle`):
    `states` (the estimate, or with true obstacles their own true state),
    `statuses`, `covariances` and `sensors` (with true obstacles: `statuses`
    the true presences' `ObstacleTruth.status` when an obstacle has a
    lifetime, else empty like the others), `truths` and `present_ports`."""

    states: list = field(default_factory=list)
    statuses: list = field(default_factory=list)
    covariances: list = field(default_factory=list)
    sensors: list = field(default_factory=list)
    truths: list = field(default_factory=list)
    present_ports: list = field(default_factory=list)
    stacked_truths: object = None
    stacked_presents: object = None
    # The estimator bank's stacked `estimates` and `statuses` ports (the
    # alarm classifier reads them); None with true obstacles.
    stacked_estimates: object = None
    stacked_statuses: object = None
    # The stacked outputs whose per-obstacle split is built on first use
    # (`per_obstacle`): {suffix: (split name, target list, stacked port, size)}.
    lazy: dict = field(default_factory=dict)
    builder: object = None

    def per_obstacle(self, suffix: str) -> list:
        """The per-obstacle ports of `suffix` ("estimate", "covariance",
        "status", "measurement", "truth", "present"), splitting the stacked
        output by a Demultiplexer "obstacle_{name}_split" the first time they
        are asked for. Only what some system reads or the diagram exports is
        split: an unread Demultiplexer's n outputs would still be notified of
        every change of its input (the covariances and the true poses change
        with the clock, at every integrator stage), Drake's dependency
        tracking costing per tick in proportion to the number of
        obstacles."""
        pending = self.lazy.pop(suffix, None)
        if pending is not None:
            name, out, stacked, size = pending
            out.extend(
                split_ports(self.builder, f"obstacle_{name}_split", stacked, size)
            )
        return {
            "estimate": self.states,
            "covariance": self.covariances,
            "status": self.statuses,
            "measurement": self.sensors,
            "truth": self.truths,
            "present": self.present_ports,
        }[suffix]


def split_ports(builder, name: str, stacked, size: int) -> list:
    """The per-obstacle ports (`size` each) of the stacked output port
    `stacked`, by a Demultiplexer `name` (C++: it copies)."""
    n = stacked.size() // size
    split = builder.AddNamedSystem(name, Demultiplexer(n * size, size))
    builder.Connect(stacked, split.get_input_port(0))
    return [split.get_output_port(j) for j in range(n)]


def stacked_source(builder, name: str, trajectories: list, size: int):
    """One output port (`size` n) of the n trajectories (each `size` x 1; None:
    a constant 1 in each entry), obstacle by obstacle: one TrajectorySource
    "{name}_{g}" per group of trajectories with the same breaks (stacked
    row-wise, `bank.stack_by_breaks`: each entry evaluates as in its own
    trajectory, the same floats), a ConstantVectorSource "{name}_constant" of
    the None ones, and, when those are not already in obstacle order, a
    Selector "{name}" (C++, it copies) putting them in that order. One
    time-dependent source per group instead of one per obstacle: Drake
    notifies every time-dependent output of every change of the clock (each
    integrator stage)."""
    given = [j for j, traj in enumerate(trajectories) if traj is not None]
    parts = []  # (obstacle indices, output port)
    for g, (idx, stacked) in enumerate(
        stack_by_breaks([trajectories[j] for j in given])
    ):
        source = builder.AddNamedSystem(f"{name}_{g}", TrajectorySource(stacked))
        parts.append(([given[i] for i in idx], source.get_output_port()))
    constant = [j for j, traj in enumerate(trajectories) if traj is None]
    if constant:
        source = builder.AddNamedSystem(
            f"{name}_constant", ConstantVectorSource(np.ones(size * len(constant)))
        )
        parts.append((constant, source.get_output_port()))
    if len(parts) == 1 and parts[0][0] == list(range(len(trajectories))):
        return parts[0][1]
    where = {}  # obstacle -> (part, position in it)
    for p, (idx, _) in enumerate(parts):
        where.update({j: (p, i) for i, j in enumerate(idx)})
    P = SelectorParams
    params = P(
        inputs=[
            P.InputPortParams(name=f"part_{p}", size=size * len(idx))
            for p, (idx, _) in enumerate(parts)
        ],
        outputs=[
            P.OutputPortParams(
                name="stacked",
                selections=[
                    P.OutputSelection(
                        input_port_index=where[j][0],
                        input_offset=size * where[j][1] + k,
                    )
                    for j in range(len(trajectories))
                    for k in range(size)
                ],
            )
        ],
    )
    selector = builder.AddNamedSystem(name, Selector(params))
    for p, (_, port) in enumerate(parts):
        builder.Connect(port, selector.get_input_port(p))
    return selector.get_output_port(0)


def AddObstacles(
    builder,
    built: BuiltScenario,
    t_end: float,
    true_obstacles: bool,
    sensor_streams: bool = False,
) -> ObstaclePorts:
    """The obstacles' true poses, all obstacles in one port ("obstacle_truths",
    `stacked_source`; likewise their presences "obstacle_presents" when one
    has a lifetime), and either per obstacle j its true state
    "obstacle_state_{j}" (`true_obstacles`), or, for all obstacles at once,
    the sensors "obstacle_sensors" (`AddObstacleSensorBank`) feeding the
    filters "obstacle_estimators" (`ObstacleEstimatorBank`). The per-obstacle
    ports of `ObstaclePorts` are split from the stacked ones when first asked
    for (`per_obstacle`). `sensor_streams`: the sensors' random numbers from
    one `SensorStreams` system instead of per-obstacle RandomSources
    (`AddObstacleSensorBank`; to be seeded by `SensorStreams.SetSeeds`)."""
    ports = ObstaclePorts(builder=builder)
    lifetimes = any_lifetime(built)
    n = len(built.motions)
    if not true_obstacles and n:
        sensors = AddObstacleSensorBank(
            builder, built.motions, built.sensor, t_end=t_end, streams=sensor_streams
        )
        bank = builder.AddNamedSystem(
            "obstacle_estimators", MakeObstacleEstimatorBank(built.estimator, n)
        )
        builder.Connect(
            sensors.GetOutputPort("measurements"), bank.GetInputPort("measurements")
        )
        ports.stacked_estimates = bank.GetOutputPort("estimates")
        ports.stacked_statuses = bank.GetOutputPort("statuses")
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
    for j, motion in enumerate(built.motions):
        if true_obstacles:
            truth = builder.AddNamedSystem(f"obstacle_state_{j}", ObstacleTruth(motion))
            ports.states.append(truth.GetOutputPort("state"))
            if lifetimes:
                ports.statuses.append(truth.GetOutputPort("status"))
    if n:
        ports.stacked_truths = stacked_source(
            builder, "obstacle_truths", [m.trajectory(t_end) for m in built.motions], 3
        )
        ports.lazy["truth"] = ("truths", ports.truths, ports.stacked_truths, 3)
    if lifetimes:
        ports.stacked_presents = stacked_source(
            builder, "obstacle_presents", [m.presence(t_end) for m in built.motions], 1
        )
        ports.lazy["present"] = (
            "presents",
            ports.present_ports,
            ports.stacked_presents,
            1,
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


def export_stacked(builder, obstacles: ObstaclePorts) -> None:
    """Exports `STACKED_EXPORTS`: "truths", "presents" (when an obstacle has a
    lifetime) and "estimates" (estimated obstacles only), the stacked ports
    of `AddObstacles`."""
    if obstacles.stacked_truths is None:
        return
    builder.ExportOutput(obstacles.stacked_truths, "truths")
    if obstacles.stacked_estimates is not None:
        builder.ExportOutput(obstacles.stacked_estimates, "estimates")
    if obstacles.stacked_presents is not None:
        builder.ExportOutput(obstacles.stacked_presents, "presents")


def seed_random_sources(pfs, diagram, context, seed: int) -> None:
    """Seeds the random sources of `diagram` (holding the PFS diagram `pfs`)
    in `context` from `seed` as `diagram.SetRandomContext(context,
    RandomGenerator(seed))` seeds the diagram with the sensors' RandomSources:
    the sensor streams of `MakePfsDiagram(..., sensor_streams=True)` get the
    generator's first draws, one per stream in the RandomSources' order (the
    sensors' sources are the first random systems of the diagram), and every
    other random system the draws after them, as before. Call it once the
    context holds the run's start time: the streams count the sources'
    updates from there."""
    generator = RandomGenerator(int(seed))
    streams = None
    if pfs.HasSubsystemNamed(STREAMS_NAME):
        streams = pfs.GetSubsystemByName(STREAMS_NAME)
        seeds = [generator() for _ in range(streams.num_streams)]
    diagram.SetRandomContext(context, generator)
    if streams is not None:
        streams.SetSeeds(streams.GetMyMutableContextFromRoot(context), seeds)
