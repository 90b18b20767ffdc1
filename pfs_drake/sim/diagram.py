"""The full PFS Drake diagram of a scenario (spec 3.4), and its simulation.

nominal plan (TrajectorySource) ------------------------------+
true obstacle motion -> sensor (noise, hold) -> estimator -+  |
path dynamics --state--> alarm classifier <----------------+  |
      ^                        |                              v
      |                        +-------> PFS controller <-----+
      +-- u -- saturation <-- u_cmd, sampled state
ground-truth collision monitor: true obstacle poses vs the robot's pose
outputs only (nothing feeds back):
  saturated u, sampled state -> wheel allocation (81)-(82) -> wheel u_i, F_i, margins
  path state -> wheel kinematics (Appendix A) -> spin rates, steering angles
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import LogVectorOutput, TrajectorySource

from pfs_drake.control.allocation import WheelAllocation
from pfs_drake.control.baselines import CbfFilterController, StopAndGoController
from pfs_drake.control.controller import PfsController
from pfs_drake.control.saturation import BandLimits, BandSaturation
from pfs_drake.control.wheels import WheelKinematics
from pfs_drake.estimation.estimator import (
    AddObstacleSensor,
    EstimatorParams,
    ObstacleEstimator,
)
from pfs_drake.model.dynamics import PathDynamics
from pfs_drake.model.geometry import ConvexPolygon
from pfs_drake.offline.plan import OfflinePlan, plan_offline
from pfs_drake.prediction.classifier import AlarmClassifier
from pfs_drake.prediction.distance import polygon_distance
from pfs_drake.scenario import (
    Scenario,
    allocation_period,
    build_alarm_params,
    build_gains,
    build_obstacle_motion,
    build_obstacle_polygon,
    build_sensor_params,
)


class CollisionMonitor(LeafSystem):
    """Ground truth: the true robot-obstacle distances from true poses.

    Input ports: `robot_pose` [x, y, theta] and `obstacle_{j}_pose` [x, y, yaw].
    Output port `distance`: [d_min, d_0, ..., d_{n-1}] signed distances [m]
    (negative: penetration depth, i.e. a collision).
    """

    def __init__(
        self, robot_footprint: ConvexPolygon, obstacle_footprints: list[ConvexPolygon]
    ):
        super().__init__()
        self._robot, self._obstacles = robot_footprint, list(obstacle_footprints)
        self._pose = self.DeclareVectorInputPort("robot_pose", 3)
        self._obstacle_poses = [
            self.DeclareVectorInputPort(f"obstacle_{j}_pose", 3)
            for j in range(len(self._obstacles))
        ]
        self.DeclareVectorOutputPort(
            "distance", 1 + len(self._obstacles), self.CalcDistance
        )

    def CalcDistance(self, context, output: BasicVector):
        x, y, theta = self._pose.Eval(context)
        robot = self._robot.posed(float(theta), [x, y])
        d = []
        for polygon, port in zip(self._obstacles, self._obstacle_poses):
            ox, oy, yaw = port.Eval(context)
            d.append(
                polygon_distance(
                    robot, polygon.posed(float(yaw), [ox, oy])
                ).signed_distance
            )
        output.SetFromVector([min(d) if d else np.inf] + d)


@dataclass
class PfsHandles:
    """Named pieces of the built diagram, for simulation and logging."""

    offline: OfflinePlan
    plant: PathDynamics
    controller: PfsController
    saturation: BandSaturation
    alarm: AlarmClassifier
    estimators: list
    sensors: list  # measurement output ports (for seeding)
    truths: list  # true obstacle pose sources
    motions: list
    obstacle_polygons: list
    monitor: CollisionMonitor
    loggers: dict
    t_end: float
    kinematics: WheelKinematics | None = None
    allocation: WheelAllocation | None = None  # None with allocation_formulation "none"
    visualizer: LeafSystem | None = None  # PfsMeshcatVisualizer, only when asked


def _pfs_controller(mode: str, resume: str | None = None):
    def make(
        scenario: Scenario, offline: OfflinePlan, num_obstacles: int
    ) -> LeafSystem:
        gains = build_gains(scenario.controller, mode=mode)
        if resume is not None:
            gains = dataclasses.replace(gains, resume=resume)
        return PfsController(
            offline.path,
            offline.robot,
            gains,
            num_obstacles,
            period=scenario.controller.period,
            plan=offline.nominal,
        )

    return make


def _stop_and_go(scenario: Scenario, offline: OfflinePlan, num_obstacles: int):
    return StopAndGoController(
        offline.path,
        offline.robot,
        build_gains(scenario.controller),
        num_obstacles,
        period=scenario.controller.period,
        plan=offline.nominal,
    )


def _cbf_filter(scenario: Scenario, offline: OfflinePlan, num_obstacles: int):
    cfg = scenario.controller
    return CbfFilterController(
        offline.path,
        offline.robot,
        build_gains(cfg),
        num_obstacles,
        band=offline.band,
        alpha_1=cfg.cbf_alpha_1,
        alpha_2=cfg.cbf_alpha_2,
        period=cfg.period,
        plan=offline.nominal,
    )


# The controllers a diagram can hold, by name: factory(scenario, offline plan,
# number of obstacles) -> LeafSystem. Every controller has the ports of
# `PfsController`: inputs `state` [s, v], `nominal` [s_n, v_n, vdot_n],
# `obstacles` (the alarm classifier's 6 values per obstacle); outputs `u_cmd`
# [N], `mode`, `lyapunov` [V, Vdot], `sampled_state` [s, v, t] and `time_shift`
# [tau], held between its ticks at the control period.
CONTROLLERS = {
    "pfs": _pfs_controller("pfs"),
    "nominal": _pfs_controller("nominal"),
    # Baselines (control/baselines.py): PFS re-timing its plan after an alarm
    # whatever the scenario's `resume`, brake-and-wait, and a CBF safety filter.
    "pfs_retime": _pfs_controller("pfs", resume="retime"),
    "stop_and_go": _stop_and_go,
    "cbf_filter": _cbf_filter,
}


def MakePfsDiagram(
    scenario: Scenario,
    controller: str = "pfs",
    offline: OfflinePlan | None = None,
    meshcat=None,
    meshcat_period: float = 0.04,
):
    """Build the PFS diagram of `scenario`.

    Args:
        scenario: a loaded scenario.
        controller: a name in `CONTROLLERS`: "pfs" (switching on the alarm)
            or "nominal" (tracking law only, alarms ignored: the paper's
            baseline), and the others registered there.
        offline: a precomputed off-line plan (else planned here).
        meshcat: a pydrake `Meshcat`: adds a `PfsMeshcatVisualizer` that
            draws (and records) the run every `meshcat_period` [s]. None (the
            default) builds the diagram without it.
    Returns:
        (diagram, PfsHandles).
    """
    if controller not in CONTROLLERS:
        raise ValueError(
            f"controller must be one of {sorted(CONTROLLERS)}, got {controller!r}"
        )
    offline = offline or plan_offline(scenario)
    cfg = scenario.controller
    t_end = scenario.simulator.time_limit + 1.0
    period = cfg.period
    builder = DiagramBuilder()
    path, robot = offline.path, offline.robot

    plant = builder.AddNamedSystem(
        "path_dynamics", PathDynamics(path, robot, s0=0.0, v0=scenario.plan.v_start)
    )
    t_hold = max(t_end, offline.nominal.final_time + 1.0)
    nominal = builder.AddNamedSystem(
        "nominal_plan",
        TrajectorySource(
            offline.nominal.held_trajectory(t_hold), output_derivative_order=2
        ),
    )

    polygons, motions, estimators, sensors, truths = [], [], [], [], []
    sensor_params = build_sensor_params(scenario.sensor)
    est_params = EstimatorParams(
        rate_hz=scenario.sensor.rate_hz,
        sigma_x=max(scenario.sensor.sigma_xy, 1e-4),
        sigma_y=max(scenario.sensor.sigma_xy, 1e-4),
        sigma_yaw=max(scenario.sensor.sigma_yaw, 1e-4),
    )
    for j, o in enumerate(scenario.obstacles):
        motion = build_obstacle_motion(o)
        polygons.append(build_obstacle_polygon(o, f"obstacles[{j}]"))
        motions.append(motion)
        port = AddObstacleSensor(
            builder, motion, sensor_params, f"sensor_{j}", t_end=t_end
        )
        sensors.append(port)
        est = builder.AddNamedSystem(f"estimator_{j}", ObstacleEstimator(est_params))
        builder.Connect(port, est.GetInputPort("measurement"))
        estimators.append(est)
        truths.append(
            builder.AddNamedSystem(
                f"obstacle_truth_{j}", TrajectorySource(motion.trajectory(t_end))
            )
        )

    alarm = builder.AddNamedSystem(
        "alarm_classifier",
        AlarmClassifier(
            path,
            robot.footprint_polygon,
            polygons,
            build_alarm_params(cfg),
            use_status=True,
        ),
    )
    ctrl = builder.AddNamedSystem(
        "pfs_controller", CONTROLLERS[controller](scenario, offline, len(polygons))
    )
    limits = BandLimits(
        path, robot, offline.band, mode=cfg.saturation, margin=cfg.saturation_margin
    )
    sat = builder.AddNamedSystem("saturation", BandSaturation(limits))
    kinematics = builder.AddNamedSystem(
        "wheel_kinematics", WheelKinematics(path, robot)
    )
    allocation = None
    if cfg.allocation_formulation != "none":
        # Fed by the saturated u and the controller's sampled state [s, v, t]
        # it was computed from (a consistent pair, and its time stamp). It
        # ticks half a control period after the controller, as a downstream
        # stage of the same tick: it then reads that tick's sample and u
        # unambiguously (at coinciding instants it would see the previous
        # tick's, and k * allocation_period need not round to the same float
        # as a controller tick), the first tick reads the t = 0 sample, not
        # the controller's default state, and the log (simulate._collect)
        # re-aligns it by the sample's stamp. Being only logged, a solver
        # failure is reported per tick (status -1) rather than stopping the
        # simulation. Its ticks also end integrator
        # steps: the trajectory agrees to the integrator's accuracy, but the
        # arrival monitor (checked at step ends) may stop up to half a
        # period earlier (case study: 12.035 s instead of 12.040 s).
        allocation = builder.AddNamedSystem(
            "wheel_allocation",
            WheelAllocation(
                path,
                robot,
                period=allocation_period(cfg),
                formulation=cfg.allocation_formulation,
                solver=cfg.allocation_solver,
                offset=0.5 * period,
                state_size=3,
                on_failure="report",
            ),
        )
    monitor = builder.AddNamedSystem(
        "collision_monitor", CollisionMonitor(robot.footprint_polygon, polygons)
    )

    builder.Connect(plant.GetOutputPort("state"), alarm.GetInputPort("state"))
    for j, est in enumerate(estimators):
        builder.Connect(
            est.GetOutputPort("estimate"), alarm.GetInputPort(f"obstacle_{j}")
        )
        builder.Connect(
            est.GetOutputPort("status"), alarm.GetInputPort(f"obstacle_{j}_status")
        )
        builder.Connect(
            truths[j].get_output_port(), monitor.GetInputPort(f"obstacle_{j}_pose")
        )
    builder.Connect(plant.GetOutputPort("state"), ctrl.GetInputPort("state"))
    builder.Connect(nominal.get_output_port(), ctrl.GetInputPort("nominal"))
    builder.Connect(alarm.GetOutputPort("obstacles"), ctrl.GetInputPort("obstacles"))
    builder.Connect(ctrl.GetOutputPort("u_cmd"), sat.GetInputPort("u_cmd"))
    builder.Connect(ctrl.GetOutputPort("sampled_state"), sat.GetInputPort("state"))
    builder.Connect(sat.GetOutputPort("u"), plant.GetInputPort("u"))
    builder.Connect(plant.GetOutputPort("pose"), monitor.GetInputPort("robot_pose"))
    builder.Connect(plant.GetOutputPort("state"), kinematics.GetInputPort("state"))
    if allocation is not None:
        builder.Connect(sat.GetOutputPort("u"), allocation.GetInputPort("u"))
        builder.Connect(
            ctrl.GetOutputPort("sampled_state"), allocation.GetInputPort("state")
        )

    visualizer = None
    if meshcat is not None:
        visualizer = _add_visualizer(
            builder,
            meshcat,
            meshcat_period,
            scenario,
            offline,
            polygons,
            motions,
            plant,
            ctrl,
            alarm,
            estimators,
            truths,
        )

    builder.ExportOutput(plant.GetOutputPort("state"), "state")
    builder.ExportOutput(sat.GetOutputPort("u"), "u")
    builder.ExportOutput(ctrl.GetOutputPort("mode"), "mode")
    builder.ExportOutput(monitor.GetOutputPort("distance"), "true_distance")

    loggers = {}

    def log(name, port):
        loggers[name] = LogVectorOutput(
            src=port, builder=builder, publish_period=period
        )
        loggers[name].set_name(f"log_{name}")

    log("state", plant.GetOutputPort("state"))
    log("pose", plant.GetOutputPort("pose"))
    log("nominal", nominal.get_output_port())
    log("sampled_state", ctrl.GetOutputPort("sampled_state"))
    log("u_cmd", ctrl.GetOutputPort("u_cmd"))
    log("time_shift", ctrl.GetOutputPort("time_shift"))
    log("mode", ctrl.GetOutputPort("mode"))
    log("lyapunov", ctrl.GetOutputPort("lyapunov"))
    log("u", sat.GetOutputPort("u"))
    log("limits", sat.GetOutputPort("limits"))
    log("saturated", sat.GetOutputPort("saturated"))
    log("alarm", alarm.GetOutputPort("obstacles"))
    log("true_distance", monitor.GetOutputPort("distance"))
    for j in range(len(polygons)):
        log(f"truth_{j}", truths[j].get_output_port())
        log(f"estimate_{j}", estimators[j].GetOutputPort("estimate"))
    log("wheel_spin", kinematics.GetOutputPort("spin"))
    log("wheel_steer", kinematics.GetOutputPort("steer"))
    if allocation is not None:
        for name in (
            "wheel_u",
            "wheel_F",
            "margin",
            "margin_min",
            "status",
            "sample_time",
        ):
            log(f"allocation_{name}", allocation.GetOutputPort(name))

    diagram = builder.Build()
    diagram.set_name(f"pfs_{controller}")
    return diagram, PfsHandles(
        offline,
        plant,
        ctrl,
        sat,
        alarm,
        estimators,
        sensors,
        truths,
        motions,
        polygons,
        monitor,
        loggers,
        t_end,
        kinematics=kinematics,
        allocation=allocation,
        visualizer=visualizer,
    )


def _add_visualizer(
    builder,
    meshcat,
    period,
    scenario,
    offline,
    polygons,
    motions,
    plant,
    ctrl,
    alarm,
    estimators,
    truths,
):
    """A `PfsMeshcatVisualizer` fed by the diagram's true and estimated state."""
    from pfs_drake.sim.meshcat_view import PfsMeshcatVisualizer, SceneGeometry

    # The view must show the obstacles while the nominal plan runs.
    t_view = np.linspace(0.0, offline.nominal.final_time, 50)
    extent = [m.pose_at(t_view)[:, :2] for m in motions]
    geometry = SceneGeometry(
        path=offline.path,
        robot_footprint=offline.robot.footprint_polygon,
        obstacle_footprints=polygons,
        lambda_alarm=scenario.controller.lambda_alarm,
        mu_alarm=scenario.controller.mu_alarm,
        extent=np.vstack(extent) if extent else None,
    )
    vis = builder.AddNamedSystem(
        "meshcat_visualizer", PfsMeshcatVisualizer(meshcat, geometry, period)
    )
    builder.Connect(plant.GetOutputPort("state"), vis.GetInputPort("state"))
    builder.Connect(plant.GetOutputPort("pose"), vis.GetInputPort("robot_pose"))
    builder.Connect(ctrl.GetOutputPort("mode"), vis.GetInputPort("mode"))
    builder.Connect(alarm.GetOutputPort("obstacles"), vis.GetInputPort("alarm"))
    for j, est in enumerate(estimators):
        builder.Connect(
            truths[j].get_output_port(), vis.GetInputPort(f"obstacle_{j}_pose")
        )
        builder.Connect(
            est.GetOutputPort("estimate"), vis.GetInputPort(f"obstacle_{j}_estimate")
        )
        builder.Connect(
            est.GetOutputPort("status"), vis.GetInputPort(f"obstacle_{j}_status")
        )
    return vis
