"""The alarm classifier LeafSystem (docs/equations.md 3.1 and 2.4): per obstacle
F_a, the swept-region maxima, the distance and its derivatives.

The robot's footprint is posed at r(s) with yaw theta(s) and moves, for the
prediction, with the world velocity v t(s). Each obstacle is posed from its
estimate [x, y, vx, vy, ax, ay, yaw, yaw_rate] and moves with (vx, vy).

The motion model (`estimator.model`) reaches the alarm through that
estimate only: the swept regions (46)-(47) are the paper's straight sweeps
of the footprint along the estimated velocity over mu_alarm, for every
model (the estimate's acceleration never entered them, under the paper's
constant-acceleration model either). For ctrv and imm the sweep is the
tangent of the predicted arc: it departs from the arc by |v| w t^2 / 2
(0.4 m at 2 m/s, 0.1 rad/s, t = 2 s); the planner's occupancy, not the
alarm, follows the model's curved prediction (docs/prediction.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.common.containers import namedview
from pydrake.systems.framework import BasicVector, LeafSystem

from pfs_drake.config import ControllerConfig
from pfs_drake.declarations import default_of
from pfs_drake.estimation.estimator import EstimatorStatus, ObstacleEstimate
from pfs_drake.model.geometry import ConvexPolygon
from pfs_drake.model.path import Path
from pfs_drake.prediction.alarm_batch import ObstacleGroup, RobotPose
from pfs_drake.prediction.alarm_batch import robot_pose as _robot_pose
from pfs_drake.prediction.alarm_closed_form import alarm_floats
from pfs_drake.prediction.alarm_function import AlarmLp, AlarmMode, alarm
from pfs_drake.prediction.distance import (
    DistanceProgram,
    distance_derivatives,
    distance_derivatives_floats,
    numerical_distance_derivatives,
    polygon_distance,
    polygon_distance_floats,
)

# Per-obstacle layout of the `obstacles` output (the controller reads it).
ObstacleAlarm = namedview(
    "ObstacleAlarm", ["F_a", "lambda_max", "mu_max", "d", "dd_ds", "dd_dt"]
)
ALARM_SIZE = len(ObstacleAlarm.get_fields())
ESTIMATE_SIZE = len(
    ObstacleEstimate.get_fields()
)  # [x, y, vx, vy, ax, ay, yaw, yaw_rate]
STATUS_SIZE = len(EstimatorStatus.get_fields())
# From this many obstacles on, the fast path runs vectorised over obstacles
# (`alarm_batch`); below it obstacle by obstacle. The vectorised path has a
# fixed cost of ~50 small numpy operations; measured with
# analysis/bench_alarm_classifier.py it is slower than the scalar path for one
# obstacle and faster from two on.
BATCH_MIN_OBSTACLES = 2


@dataclass(frozen=True)
class AlarmParams:
    """Options of the collision prediction.

    Attributes:
        lambda_alarm: robot horizon [s] (51).
        mu_alarm: obstacle horizon [s] (51).
        mode: "paper" (46)-(51) or "time_consistent" (the swept regions are
            reached at the same time, lambda = mu).
        method: "closed_form" (fast path) or "program" (the paper's LPs and the
            distance QP with `MathematicalProgram`, the reference). With
            "closed_form", exact derivatives and at least
            `BATCH_MIN_OBSTACLES` obstacles the fast path runs vectorised
            over the obstacles (`pfs_drake.prediction.alarm_batch`).
        derivatives: "exact" (docs/equations.md 2.4 default, from the witness points) or
            "numerical" (the paper's reading: central differences of d(s, t)).
        fd_step_s: arc-length step of the numerical derivative [m].
        fd_step_t: time step of the numerical derivative [s].
    """

    # The scenario's declared defaults (pfs_drake.config.ControllerConfig).
    lambda_alarm: float = default_of(ControllerConfig, "lambda_alarm")
    mu_alarm: float = default_of(ControllerConfig, "mu_alarm")
    mode: str = default_of(ControllerConfig, "alarm_mode")
    method: str = default_of(ControllerConfig, "alarm_method")
    derivatives: str = default_of(ControllerConfig, "derivatives")
    fd_step_s: float = 1e-3
    fd_step_t: float = 1e-3

    def __post_init__(self):
        for name in ("lambda_alarm", "mu_alarm", "fd_step_s", "fd_step_t"):
            value = getattr(self, name)
            if not (value > 0):
                raise ValueError(f"alarm.{name} must be positive, got {value}")
        if self.mode not in [m.value for m in AlarmMode]:
            raise ValueError(
                f"alarm.mode must be one of {[m.value for m in AlarmMode]}, "
                f"got {self.mode!r}"
            )
        if self.method not in ("closed_form", "program"):
            raise ValueError(
                f"alarm.method must be 'closed_form' or 'program', got {self.method!r}"
            )
        if self.derivatives not in ("exact", "numerical"):
            raise ValueError(
                "alarm.derivatives must be 'exact' or 'numerical', "
                f"got {self.derivatives!r}"
            )


class AlarmClassifier(LeafSystem):
    """Collision prediction and distance for each obstacle (docs/equations.md 3.4,
    steps 1-2).

    Input ports:
        state: [s (m), v (m/s)].
        obstacle_{j}: the estimate of obstacle j, 8-vector
            [x, y (m), vx, vy (m/s), ax, ay (m/s^2), yaw (rad), yaw_rate (rad/s)].
        obstacle_{j}_status (only with `use_status=True`): the estimator's
            status vector; while its first entry (initialized) is 0 the
            obstacle is unknown: F_a = 0, d = +inf.
        With `stacked=True` instead two ports for all obstacles (one Python
        read per tick however many obstacles, as `ObstacleEstimatorBank`
        outputs them): `obstacle_estimates` (8 per obstacle) and, with
        `use_status`, `obstacle_statuses` (the status vectors).
    Output ports:
        obstacles: 6 per obstacle, `ObstacleAlarm` layout
            [F_a, lambda_max (s), mu_max (s), d (m), dd/ds (-), dd/dt (m/s)];
            lambda_max, mu_max are +inf when unbounded, -inf when S is empty.
        summary: the same six over all obstacles: F_a = max, lambda_max and
            mu_max = min, and d, dd/ds, dd/dt of the nearest obstacle.
    """

    def __init__(
        self,
        path: Path,
        robot_footprint: ConvexPolygon,
        obstacle_footprints: list[ConvexPolygon],
        params: AlarmParams,
        use_status: bool = False,
        stacked: bool = False,
    ):
        super().__init__()
        self._path, self.params = path, params
        self._robot = robot_footprint
        self._obstacle_polygons = list(obstacle_footprints)
        self._mode = AlarmMode(params.mode)
        self._state = self.DeclareVectorInputPort("state", 2)
        n = len(self._obstacle_polygons)
        self._stacked = stacked
        if stacked:
            self._estimates = self.DeclareVectorInputPort(
                "obstacle_estimates", ESTIMATE_SIZE * n
            )
            self._status = (
                self.DeclareVectorInputPort("obstacle_statuses", STATUS_SIZE * n)
                if use_status
                else None
            )
        else:
            self._estimates = [
                self.DeclareVectorInputPort(f"obstacle_{j}", ESTIMATE_SIZE)
                for j in range(n)
            ]
            self._status = (
                [
                    self.DeclareVectorInputPort(f"obstacle_{j}_status", STATUS_SIZE)
                    for j in range(n)
                ]
                if use_status
                else []
            )
        if params.method == "program":
            self._lps = [
                AlarmLp(robot_footprint.num_vertices, p.num_vertices)
                for p in self._obstacle_polygons
            ]
            self._distance_programs = [
                DistanceProgram(robot_footprint.num_vertices, p.num_vertices, norm=2)
                for p in self._obstacle_polygons
            ]
        # Obstacles of equal vertex count are evaluated together (one group
        # in practice); (indices, ObstacleGroup) per vertex count.
        self._groups = []
        if (
            params.method == "closed_form"
            and params.derivatives == "exact"
            and n >= BATCH_MIN_OBSTACLES
        ):
            by_count = {}
            for j, p in enumerate(self._obstacle_polygons):
                by_count.setdefault(p.num_vertices, []).append(j)
            self._groups = [
                (
                    np.array(idx),
                    ObstacleGroup(
                        robot_footprint, [obstacle_footprints[j] for j in idx]
                    ),
                )
                for idx in by_count.values()
            ]
        # Whether `evaluate` always takes `_evaluate_floats` (the closed form
        # with exact derivatives, below the batch's obstacle count): `_rows`
        # then calls it directly.
        self._floats_path = (
            not self._groups
            and params.method == "closed_form"
            and params.derivatives == "exact"
        )
        # The per-obstacle rows are computed once per change of the inputs
        # (and the clock, which the numerical derivatives use) by the
        # `obstacles` output (an output port caches its value); `summary`
        # reads that port (one Python call per tick for the rows, not two).
        self._obstacles_port = self.DeclareVectorOutputPort(
            "obstacles",
            ALARM_SIZE * n,
            self.CalcObstacles,
            prerequisites_of_calc={self.all_input_ports_ticket(), self.time_ticket()},
        )
        self.DeclareVectorOutputPort(
            "summary",
            ALARM_SIZE,
            self.CalcSummary,
            prerequisites_of_calc={self._obstacles_port.cache_entry().ticket()},
        )

    @property
    def num_obstacles(self) -> int:
        """Number of obstacles."""
        return len(self._obstacle_polygons)

    def robot_pose(self, s: float):
        """(posed robot polygon, r(s) xy, unit tangent xy, f(s)) at arc length s [m]."""
        pose = self._pose(s)
        return pose.polygon, pose.xy, pose.tangent, pose.f

    def _pose(self, s: float) -> RobotPose:
        return _robot_pose(self._path, self._robot, float(s))

    def evaluate(
        self, s: float, v: float, estimates, t: float = 0.0, pose: RobotPose = None
    ) -> np.ndarray:
        """(n, 6) rows of `ObstacleAlarm` for the state (s [m], v [m/s]), the
        obstacle estimates (8-vectors, SI) and the time t [s] (used only by the
        numerical derivatives). `pose`: the robot's pose at s if already known."""
        if pose is None:
            pose = self._pose(s)
        if self._groups:
            E = np.array(estimates, dtype=float).reshape(
                self.num_obstacles, ESTIMATE_SIZE
            )
            # Non-finite estimates go to the scalar path, which names them.
            if np.isfinite(E).all():
                return self._evaluate_batch(pose, float(v), E)
        return self._evaluate_scalar(pose, s, v, estimates, t)

    def _evaluate_batch(self, pose: RobotPose, v: float, E: np.ndarray) -> np.ndarray:
        p = self.params
        tc = self._mode is AlarmMode.TIME_CONSISTENT
        if len(self._groups) == 1:
            return self._groups[0][1].evaluate(
                pose, v, E, p.lambda_alarm, p.mu_alarm, tc
            )
        rows = np.empty((self.num_obstacles, ALARM_SIZE))
        for idx, group in self._groups:
            rows[idx] = group.evaluate(
                pose, v, np.ascontiguousarray(E[idx]), p.lambda_alarm, p.mu_alarm, tc
            )
        return rows

    def _evaluate_floats(self, pose: RobotPose, v: float, estimates) -> np.ndarray:
        """`_evaluate_scalar` for the closed form with exact derivatives, on
        Python floats (`distance.polygon_distance_floats`,
        `distance_derivatives_floats`): the same operations on the same
        values, so the same rows, without the per-obstacle arrays of the
        general path (it runs at every tick)."""
        p = self.params
        robot, f = pose.polygon, pose.f
        rx, ry, tx, ty = pose.rx, pose.ry, pose.tx, pose.ty
        V_r = (v * tx, v * ty)  # the elements of v * tangent
        # The checks `alarm` and `polygon_distance_floats` would repeat for
        # every obstacle and tick are made here once: the polygons are
        # `ConvexPolygon`s, the horizons were checked by `AlarmParams`, and
        # a non-finite velocity takes the checked call, which names it.
        finite = math.isfinite(V_r[0]) and math.isfinite(V_r[1])
        lambda_alarm, mu_alarm = float(p.lambda_alarm), float(p.mu_alarm)
        rows = np.empty((self.num_obstacles, 6))
        # One tolist for the stacked (n, 8) estimates, else one per vector.
        if isinstance(estimates, np.ndarray) and estimates.dtype == float:
            estimates = estimates.tolist()
        else:
            estimates = [np.asarray(e, dtype=float).tolist() for e in estimates]
        for j, (polygon, est) in enumerate(zip(self._obstacle_polygons, estimates)):
            x, y, vx, vy, _, _, yaw, yaw_rate = est
            obstacle = polygon.posed(yaw, (x, y))
            if finite and math.isfinite(vx) and math.isfinite(vy):
                res = alarm_floats(
                    robot, *V_r, obstacle, vx, vy, lambda_alarm, mu_alarm, self._mode
                )
            else:
                res = alarm(
                    robot,
                    V_r,
                    obstacle,
                    (vx, vy),
                    lambda_alarm=p.lambda_alarm,
                    mu_alarm=p.mu_alarm,
                    mode=self._mode,
                )
            d, _, xx, xy, yx, yy, nx, ny, _, _ = polygon_distance_floats(
                robot, obstacle, check=False
            )
            dd_ds, dd_dt = distance_derivatives_floats(
                nx, ny, xx, xy, yx, yy, rx, ry, tx, ty, f, vx, vy, yaw_rate, x, y
            )
            rows[j] = [float(res.alarm), res.lambda_max, res.mu_max, d, dd_ds, dd_dt]
        return rows

    def _evaluate_scalar(self, pose: RobotPose, s, v, estimates, t) -> np.ndarray:
        if self.params.method == "closed_form" and self.params.derivatives == "exact":
            return self._evaluate_floats(pose, float(v), estimates)
        robot, r_xy, tangent, f = pose.polygon, pose.xy, pose.tangent, pose.f
        # dr_xy/ds: the horizontal part of the unit 3-D tangent (shorter than 1
        # on a grade), so v * tangent is the robot's horizontal world velocity.
        V_r = v * tangent
        rows = np.empty((self.num_obstacles, 6))
        for j, (polygon, est) in enumerate(zip(self._obstacle_polygons, estimates)):
            est = np.asarray(est, dtype=float)
            centre = est[0:2]
            V_o = est[2:4]
            obstacle = polygon.posed(float(est[6]), centre)
            if self.params.method == "program":
                res = self._lps[j].alarm(
                    robot,
                    V_r,
                    obstacle,
                    V_o,
                    lambda_alarm=self.params.lambda_alarm,
                    mu_alarm=self.params.mu_alarm,
                    mode=self._mode,
                )
                dist = self._distance_programs[j].Solve(robot, obstacle)
            else:
                res = alarm(
                    robot,
                    V_r,
                    obstacle,
                    V_o,
                    lambda_alarm=self.params.lambda_alarm,
                    mu_alarm=self.params.mu_alarm,
                    mode=self._mode,
                )
                dist = polygon_distance(robot, obstacle)
            if self.params.derivatives == "exact":
                der = distance_derivatives(
                    dist,
                    path_point=r_xy,
                    path_tangent=tangent,
                    yaw_per_length=f,
                    obstacle_velocity=V_o,
                    obstacle_yaw_rate=float(est[7]),
                    obstacle_center=centre,
                )
            else:
                der = numerical_distance_derivatives(
                    lambda s_, t_, j=j, est=est: self._distance_at(j, est, s_, t_ - t),
                    s,
                    t,
                    step_s=self.params.fd_step_s,
                    step_t=self.params.fd_step_t,
                )
            rows[j] = [
                float(res.alarm),
                res.lambda_max,
                res.mu_max,
                dist.distance,
                der.dd_ds,
                der.dd_dt,
            ]
        return rows

    def _distance_at(self, j: int, est: np.ndarray, s: float, dt: float) -> float:
        """d with the robot at s and obstacle j extrapolated by dt [s].

        The extrapolation is at constant velocity.
        """
        robot, _, _, _ = self.robot_pose(s)
        centre = est[0:2] + est[2:4] * dt
        obstacle = self._obstacle_polygons[j].posed(float(est[6] + est[7] * dt), centre)
        return polygon_distance(robot, obstacle).distance

    def _rows(self, context) -> np.ndarray:
        x = self._state.Eval(context)
        n = self.num_obstacles
        if self._stacked:
            estimates = self._estimates.Eval(context).reshape(n, ESTIMATE_SIZE)
            # The first entry (initialized) of each status vector.
            unknown = (
                self._status.Eval(context)[::STATUS_SIZE] < 0.5
                if self._status is not None
                else np.zeros(n, dtype=bool)
            )
        else:
            estimates = [port.Eval(context) for port in self._estimates]
            unknown = np.array(
                [port.Eval(context)[0] < 0.5 for port in self._status], dtype=bool
            ).reshape(-1)
        s, v = x.tolist()
        # The pose is computed here, once per tick with the rows (a cache
        # entry of its own cost one more Python call per tick).
        pose = self._pose(s)
        if self._floats_path:  # what `evaluate` would call
            rows = self._evaluate_floats(pose, v, estimates)
        else:
            rows = self.evaluate(s, v, estimates, context.get_time(), pose=pose)
        if np.count_nonzero(unknown):  # ndarray.any's wrapper costs ~2 us
            rows[np.flatnonzero(unknown)] = [0.0, -np.inf, -np.inf, np.inf, 0.0, 0.0]
        return rows

    def CalcObstacles(self, context, output: BasicVector):
        output.SetFromVector(self._rows(context).reshape(-1))

    def CalcSummary(self, context, output: BasicVector):
        rows = self._obstacles_port.Eval(context).reshape(-1, ALARM_SIZE)
        output.SetFromVector(summarize(rows))


def summarize(rows: np.ndarray) -> np.ndarray:
    """The `summary` vector of per-obstacle rows (n, 6): see `AlarmClassifier`."""
    if len(rows) == 0:
        return np.array([0.0, np.inf, np.inf, np.inf, 0.0, 0.0])
    nearest = int(np.argmin(rows[:, 3]))
    return np.array(
        [
            rows[:, 0].max(),
            rows[:, 1].min(),
            rows[:, 2].min(),
            rows[nearest, 3],
            rows[nearest, 4],
            rows[nearest, 5],
        ]
    )


__all__ = ["AlarmClassifier", "AlarmParams", "ObstacleAlarm", "summarize"]
