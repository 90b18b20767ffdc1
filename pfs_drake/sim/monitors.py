"""Ground-truth monitors of the PFS diagram: collision (true poses) and arrival."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem

from pfs_drake.estimation.estimator import EstimatorStatus, ObstacleEstimate
from pfs_drake.model.dynamics import Pose2d
from pfs_drake.model.geometry import ConvexPolygon
from pfs_drake.prediction.distance import polygon_distance
from pfs_drake.prediction.occupancy import pose_footprints, signed_distance_pairs


class CollisionMonitor(LeafSystem):
    """Ground truth: the true robot-obstacle distances from true poses.

    Input ports: `robot_pose` [x, y, theta] and `obstacle_{j}_pose` [x, y, yaw],
    and `obstacle_{j}_present` [1 present, 0 absent] for the obstacles with a
    lifetime (`has_lifetime[j]`). With `stacked` (and at least one obstacle)
    the obstacles' inputs are two ports instead, all obstacles in each,
    obstacle by obstacle: `obstacle_poses` (3 n) and, when an obstacle has a
    lifetime, `obstacle_presents` (n; read only for those obstacles).
    Output port `distance`: [d_min, d_0, ..., d_{n-1}] signed distances [m]
    (negative: penetration depth, i.e. a collision; +inf to an absent
    obstacle).
    """

    def __init__(
        self,
        robot_footprint: ConvexPolygon,
        obstacle_footprints: list[ConvexPolygon],
        has_lifetime: list[bool] | None = None,
        stacked: bool = False,
    ):
        super().__init__()
        self._robot, self._obstacles = robot_footprint, list(obstacle_footprints)
        n = len(self._obstacles)
        pose_size = len(Pose2d.get_fields())
        self._pose = self.DeclareVectorInputPort("robot_pose", pose_size)
        self._lifetimes = list(has_lifetime or [False] * n)
        if len(self._lifetimes) != n:
            raise ValueError(
                f"has_lifetime: expected {n} flags (one per obstacle), "
                f"got {len(self._lifetimes)}"
            )
        self._stacked = bool(stacked) and n > 0
        if self._stacked:
            self._poses = self.DeclareVectorInputPort("obstacle_poses", pose_size * n)
            self._presents = (
                self.DeclareVectorInputPort("obstacle_presents", n)
                if any(self._lifetimes)
                else None
            )
        else:
            self._obstacle_poses = [
                self.DeclareVectorInputPort(f"obstacle_{j}_pose", pose_size)
                for j in range(n)
            ]
            self._present = [
                self.DeclareVectorInputPort(f"obstacle_{j}_present", 1)
                if flag
                else None
                for j, flag in enumerate(self._lifetimes)
            ]
        self.DeclareVectorOutputPort("distance", 1 + n, self.CalcDistance)

    def _inputs(self, context):
        """Per obstacle ((x, y, yaw), present or None), from either layout."""
        if not self._stacked:
            for port, present in zip(self._obstacle_poses, self._present):
                yield (
                    port.Eval(context),
                    None if present is None else present.Eval(context)[0],
                )
            return
        poses = self._poses.Eval(context).reshape(-1, len(Pose2d.get_fields()))
        presents = None if self._presents is None else self._presents.Eval(context)
        for j, flag in enumerate(self._lifetimes):
            yield poses[j], (presents[j] if flag else None)

    def CalcDistance(self, context, output: BasicVector):
        x, y, theta = self._pose.Eval(context)
        robot = self._robot.posed(float(theta), [x, y])
        d = []
        for polygon, (pose, present) in zip(self._obstacles, self._inputs(context)):
            if present is not None and present < 0.5:
                d.append(np.inf)
                continue
            ox, oy, yaw = pose
            d.append(
                polygon_distance(
                    robot, polygon.posed(float(yaw), [ox, oy])
                ).signed_distance
            )
        output.SetFromVector([min(d) if d else np.inf] + d)


def signed_distances(
    robot: ConvexPolygon,
    obstacle: ConvexPolygon,
    robot_pose: np.ndarray,
    obstacle_pose: np.ndarray,
) -> np.ndarray:
    """`polygon_distance(robot posed, obstacle posed).signed_distance` [m] for
    every row k of the poses (n, 3) [x (m), y (m), yaw (rad)], vectorised over
    the rows: what `CollisionMonitor` outputs, for a whole log at once. The
    closed form is the s-t occupancy's (`occupancy.signed_distance_pairs`:
    the separating-axis gap, and where it is positive the least vertex-edge
    distance), equal to the monitor's value to rounding (tested)."""
    robot_pose = np.asarray(robot_pose, dtype=float).reshape(-1, 3)
    obstacle_pose = np.asarray(obstacle_pose, dtype=float).reshape(-1, 3)
    if len(robot_pose) == 0:
        return np.zeros(0)
    if not (np.isfinite(robot_pose).all() and np.isfinite(obstacle_pose).all()):
        raise ValueError("robot and obstacle polygons must have finite poses")
    rows = np.arange(len(robot_pose))
    return signed_distance_pairs(
        pose_footprints(robot, *robot_pose.T),
        pose_footprints(obstacle, *obstacle_pose.T),
        rows,
        rows,
    )


def ArrivalMonitor(
    diagram,
    plant,
    s_f: float,
    tolerance_s: float,
    tolerance_v: float,
    period: float | None = None,
):
    """A `Simulator` monitor that stops the simulation when the path state of
    `plant` (a `PathDynamics` inside `diagram`, or an output port [s, v] of
    a subsystem of it: the multibody body's projected state) is within the
    arrival tolerances of the goal: |s - s_f| <= tolerance_s [m], |v| <=
    tolerance_v [m/s]. Returns (monitor, arrived) where arrived() tells
    whether it fired. With a port, `period` [s] checks only at multiples of
    it (the control ticks, where the path dynamics' steps end too), not at
    every step of a discrete plant."""
    arrived = {"value": False}
    if hasattr(plant, "Eval"):
        system = plant.get_system()

        def state(root_context):
            if period is not None:
                k = root_context.get_time() / period
                if abs(k - round(k)) > 1e-6:
                    return np.inf, np.inf
            x = plant.Eval(system.GetMyContextFromRoot(root_context))
            return x[0], x[1]

    else:

        def state(root_context):
            x = plant.GetMyContextFromRoot(root_context).get_continuous_state_vector()
            return x.GetAtIndex(0), x.GetAtIndex(1)

    # Built once: the monitor runs after every integrator step.
    nothing = EventStatus.DidNothing()

    def monitor(root_context):
        s, v = state(root_context)
        if abs(s - s_f) <= tolerance_s and abs(v) <= tolerance_v:
            arrived["value"] = True
            return EventStatus.ReachedTermination(diagram, "arrived at the goal")
        return nothing

    return monitor, lambda: arrived["value"]


class ObstacleTruth(LeafSystem):
    """The true state of one obstacle in the estimator's layout, from its
    motion: output port `state` = `ObstacleMotion.state_at(t)`
    [x, y (m), vx, vy (m/s), ax, ay (m/s^2), yaw (rad), yaw_rate (rad/s)]. The
    alarm classifier reads it instead of an estimate in the diagram the
    Lyapunov checks run (`DiagramOptions(true_obstacles=True)`).

    Output port `status`: the estimator's `EstimatorStatus` layout with
    `initialized` = whether the obstacle is present (`motion.present_at`),
    `time` = `last_seen` = t, the counters 0 but `updates` (inf: the true
    state is known, never an unmeasured track): the classifier reads it for
    obstacles with a lifetime (an absent obstacle is not there)."""

    def __init__(self, motion):
        super().__init__()
        self._motion = motion
        self.DeclareVectorOutputPort(
            "state",
            len(ObstacleEstimate.get_fields()),
            self.CalcState,
            prerequisites_of_calc={self.time_ticket()},
        )
        self.DeclareVectorOutputPort(
            "status",
            len(EstimatorStatus.get_fields()),
            self.CalcStatus,
            prerequisites_of_calc={self.time_ticket()},
        )

    def CalcState(self, context, output: BasicVector):
        output.SetFromVector(self._motion.state_at(context.get_time()))

    def CalcStatus(self, context, output: BasicVector):
        t = context.get_time()
        status = EstimatorStatus(np.zeros(len(EstimatorStatus.get_fields())))
        status.initialized = float(self._motion.present_at(t))
        status.time = status.last_seen = t
        status.updates = np.inf
        output.SetFromVector(np.asarray(status[:]))
