"""The full PFS Drake diagram of a scenario (docs/equations.md 3.4), and its simulation.

nominal plan (TrajectorySource) ------------------------------+
true obstacle motion -> sensor (noise, hold) -> estimator -+  |
path dynamics --state--> alarm classifier <----------------+  |
      ^                        |                              v
      |                        +-------> PFS controller <-----+
      +-- u -- saturation <-- u_cmd, sampled state
ground-truth collision monitor: true obstacle poses vs the robot's pose
outputs only (nothing feeds back):
  saturated u, sampled state -> wheel allocation (81)-(82) -> wheel u_i, F_i, margins
  (the wheel kinematics (Appendix A) of the logged path state are computed by
  `simulate` after the run, `wheels.logged_wheel_kinematics`; MakePfsDiagram
  adds the WheelKinematics system only with `wheel_kinematics=True`)
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import Demultiplexer, TrajectorySource

from pfs_drake.control.allocation import WheelAllocation
from pfs_drake.control.baselines import CbfFilterController, StopAndGoController
from pfs_drake.control.controller import PfsController
from pfs_drake.control.saturation import BandLimits, BandSaturation
from pfs_drake.control.wheels import WheelKinematics
from pfs_drake.offline.plan import OfflinePlan
from pfs_drake.prediction.classifier import AlarmClassifier
from pfs_drake.scenario import (
    BuiltScenario,
    Scenario,
    allocation_period,
    build_scenario,
)
from pfs_drake.sim.monitors import CollisionMonitor
from pfs_drake.sim.multibody_diagram import AddRobotBody, ConnectMultibodyDrive
from pfs_drake.sim.obstacle_ports import (  # noqa: F401 (STACKED_EXPORTS: simulate's)
    STACKED_EXPORTS,
    AddObstacles,
    ObstaclePorts,
    any_lifetime,
    export_stacked,
)


@dataclass(frozen=True)
class DiagramOptions:
    """Variants of the PFS diagram (the defaults build the scenario's diagram).

    The Lyapunov checks run one law on this same diagram with:
        true_obstacles: the alarm classifier reads each obstacle's true state
            (`ObstacleTruth`) instead of the estimator's (no sensor, no
            estimator, no obstacle status).
        saturation: False feeds the controller's u_cmd to the plant (no band
            saturation; the exported `u` is then u_cmd).
        forced_mode: None (the PFS rule), "tracking" or "alarming" (that law at
            every tick, every obstacle alarming; `PfsController.forced_mode`).
        wheels: False leaves out the wheel allocation and kinematics (logged
            only; the allocation's ticks would also end integrator steps).
        initial_state: (s0 [m], v0 [m/s]) of the path dynamics; None: (0, the
            plan's start speed).
        horizon: the time [s] the trajectory sources must cover; None: the
            scenario's time limit + 1 s.
    """

    true_obstacles: bool = False
    saturation: bool = True
    forced_mode: str | None = None
    wheels: bool = True
    initial_state: tuple | None = None
    horizon: float | None = None


@dataclass
class PfsHandles:
    """What the built diagram was made of (its systems are found by name:
    `diagram.GetSubsystemByName("path_dynamics")`, ...; its ports by name:
    `diagram.GetOutputPort("tick")`, see `MakePfsDiagram`)."""

    offline: OfflinePlan
    motions: list
    obstacle_polygons: list
    t_end: float
    options: DiagramOptions
    # The per-obstacle measurement ports, split only when a system reads them
    # (`ObstaclePorts.per_obstacle`); [] otherwise and with true obstacles.
    sensors: list
    visualizer: LeafSystem | None = None  # PfsMeshcatVisualizer, only when asked
    # The multibody body (`plant.model: multibody`; its SetInitialState),
    # else None.
    body: object = None


def _pfs_controller(mode: str, resume: str | None = None):
    def make(
        built: BuiltScenario, num_obstacles: int, forced_mode: str | None = None
    ) -> LeafSystem:
        gains = dataclasses.replace(built.gains, mode=mode)
        if resume is not None:
            gains = dataclasses.replace(gains, resume=resume)
        return PfsController(
            built.path,
            built.robot,
            gains,
            num_obstacles,
            period=built.controller.period,
            plan=built.offline.nominal,
            forced_mode=forced_mode,
        )

    return make


def _stop_and_go(built: BuiltScenario, num_obstacles: int):
    return StopAndGoController(
        built.path,
        built.robot,
        built.gains,
        num_obstacles,
        period=built.controller.period,
        plan=built.offline.nominal,
    )


def _cbf_filter(built: BuiltScenario, num_obstacles: int):
    cfg = built.controller
    return CbfFilterController(
        built.path,
        built.robot,
        built.gains,
        num_obstacles,
        band=built.offline.band,
        alpha_1=cfg.cbf_alpha_1,
        alpha_2=cfg.cbf_alpha_2,
        period=cfg.period,
        plan=built.offline.nominal,
    )


def _st_planner(built: BuiltScenario, num_obstacles: int):
    # Imported here: the planner pulls in scipy.sparse and its QP.
    from pfs_drake.control.st_controller import StPlannerController
    from pfs_drake.control.st_planner import StPlanner

    offline = built.offline
    planner = StPlanner(
        offline.path,
        offline.robot,
        offline.band,
        offline.optimal,
        offline.nominal,
        list(built.polygons),
        built.st_planner,
        clearance=built.controller.safety_distance,
        limits=built.band_limits,
    )
    return StPlannerController(
        planner,
        dataclasses.replace(built.gains, mode="nominal"),
        num_obstacles,
        period=built.controller.period,
    )


# The controllers a diagram can hold, by name: factory(built scenario, number
# of obstacles) -> LeafSystem. Every controller has the ports of
# `control.ports.ControllerPorts`: inputs `state` [s, v], `nominal` [s_n, v_n,
# vdot_n], `obstacles` (the alarm classifier's 6 values per obstacle); outputs
# `u_cmd` [N], `mode`, `lyapunov` [V, Vdot], `sampled_state` [s, v, t] and
# `time_shift` [tau], held between its ticks at the control period.
CONTROLLERS = {
    "pfs": _pfs_controller("pfs"),
    "nominal": _pfs_controller("nominal"),
    # Baselines (control/baselines.py): PFS re-timing its plan after an alarm
    # whatever the scenario's `resume`, brake-and-wait, and a CBF safety filter.
    "pfs_retime": _pfs_controller("pfs", resume="retime"),
    "stop_and_go": _stop_and_go,
    "cbf_filter": _cbf_filter,
    # The predictive s-t speed planner (control/st_planner/, st_controller.py).
    "st_planner": _st_planner,
}
# A controller may also declare, per obstacle j, the inputs
# `obstacle_{j}_estimate`, `obstacle_{j}_covariance` and `obstacle_{j}_status`
# (the estimator's outputs), and the outputs `plan_info` and `plan`;
# MakePfsDiagram connects and exports whichever it declares.


ALLOCATION_OUTPUTS = (
    "wheel_u",
    "wheel_F",
    "margin",
    "margin_min",
    "status",
    "sample_time",
    "failure",
)


def allocation_ticks_with_controller(cfg) -> bool:
    """Whether the wheel allocation ticks at the controller's instants
    (`allocation_timing: with_tick` at the control rate): tick k + 1 then
    allocates the held sample k, and the last sample is allocated after the
    run (`simulate.run_diagram`)."""
    return cfg.allocation_timing == "with_tick" and allocation_period(cfg) == cfg.period


def _allocation_offset(cfg) -> float:
    """The allocation's first tick [s] (see `AddWheelAllocation`).

    Ticking with the controller: 0 (its ticks are the controller's, the same
    floats). Otherwise (and for "after_tick") half a control period: a slower
    allocation (a multiple m of the period) ticking with the controller
    would tick at n m P, which need not round to the controller's k P, and a
    tick an ulp late reads the next sample instead of the held one."""
    return 0.0 if allocation_ticks_with_controller(cfg) else 0.5 * cfg.period


def AddNominalPlan(builder, built: BuiltScenario, t_end: float):
    """The nominal plan's source "nominal_plan" [s_n, v_n, vdot_n], held after
    the plan's end up to max(t_end, T + 1 s)."""
    nominal = built.offline.nominal
    t_hold = max(t_end, nominal.final_time + 1.0)
    return builder.AddNamedSystem(
        "nominal_plan",
        TrajectorySource(nominal.held_trajectory(t_hold), output_derivative_order=2),
    )


def AddAlarmClassifier(builder, built: BuiltScenario, true_obstacles: bool):
    """The collision prediction "alarm_classifier" (docs/equations.md 2.3)."""
    return builder.AddNamedSystem(
        "alarm_classifier",
        AlarmClassifier(
            built.path,
            built.robot.footprint_polygon,
            built.polygons,
            built.alarm,
            use_status=not true_obstacles or any_lifetime(built),
            stacked=not true_obstacles and len(built.motions) > 0,
        ),
    )


def AddController(builder, built: BuiltScenario, controller: str, forced_mode=None):
    """The controller `controller` of `CONTROLLERS` as "pfs_controller"."""
    factory = CONTROLLERS[controller]
    n = len(built.polygons)
    if forced_mode is None:
        law = factory(built, n)
    else:
        try:
            law = factory(built, n, forced_mode=forced_mode)
        except TypeError:
            raise ValueError(f"controller {controller!r} has no forced mode") from None
    return builder.AddNamedSystem("pfs_controller", law)


def AddSaturation(builder, built: BuiltScenario, ctrl):
    """The band saturation "saturation" of the controller's u_cmd at its
    sampled state; exports `limits` and `saturated`; returns the saturated
    u's output port."""
    cfg = built.controller
    limits = BandLimits(
        built.path,
        built.robot,
        built.offline.band,
        mode=cfg.saturation,
        margin=cfg.saturation_margin,
        friction_utilisation=built.friction_utilisation,
    )
    sat = builder.AddNamedSystem("saturation", BandSaturation(limits))
    builder.Connect(ctrl.GetOutputPort("u_cmd"), sat.GetInputPort("u_cmd"))
    builder.Connect(ctrl.GetOutputPort("sampled_state"), sat.GetInputPort("state"))
    # u, its limits and the flag from the one `record` output (one Python
    # call per tick instead of three plus the clamp's cache entry), split in
    # C++ ("saturation_split": u, limits, saturated).
    split = builder.AddNamedSystem("saturation_split", Demultiplexer([1, 2, 1]))
    builder.Connect(sat.GetOutputPort("record"), split.get_input_port(0))
    builder.ExportOutput(split.get_output_port(1), "limits")
    builder.ExportOutput(split.get_output_port(2), "saturated")
    return split.get_output_port(0)


def AddWheelKinematics(builder, built: BuiltScenario, plant):
    """The wheel kinematics (Appendix A) "wheel_kinematics" of the path
    state; exports `wheel_spin`, `wheel_steer`."""
    kinematics = builder.AddNamedSystem(
        "wheel_kinematics", WheelKinematics(built.path, built.robot)
    )
    builder.Connect(plant.GetOutputPort("state"), kinematics.GetInputPort("state"))
    builder.ExportOutput(kinematics.GetOutputPort("spin"), "wheel_spin")
    builder.ExportOutput(kinematics.GetOutputPort("steer"), "wheel_steer")
    return kinematics


def AddWheelAllocation(builder, built: BuiltScenario, u, ctrl):
    """The wheel-force allocation (81)-(82) "wheel_allocation" of the applied
    `u` (an output port) at the controller's sampled state; exports
    `allocation_{name}` and `allocation_record`.

    Fed by the saturated u and the controller's sampled state [s, v, t] it
    was computed from (a consistent pair, and its time stamp); the log
    (simulate._collect) aligns its results by that stamp. Being only logged,
    a solver failure is reported per tick (status -1) rather than stopping
    the simulation. `allocation_timing`: "with_tick" ticks with the
    controller: at coinciding instants every update reads the state before
    any update, so tick k + 1 allocates the held sample k (the last sample is
    allocated after the run, `simulate.run_diagram`); its events coincide
    with the controller's, so the integrator's steps and the trajectory are
    those of the diagram without allocation. "after_tick" ticks half a
    control period after the controller, as a downstream stage of the same
    tick (it reads that tick's sample, the first one the t = 0 sample); its
    ticks end integrator steps, which moves the trajectory by the
    integrator's round-off, and the arrival monitor (checked at step ends)
    may stop up to half a period earlier (case study: 12.035 s instead of
    12.040 s)."""
    cfg = built.controller
    allocation = builder.AddNamedSystem(
        "wheel_allocation",
        WheelAllocation(
            built.path,
            built.robot,
            period=allocation_period(cfg),
            formulation=cfg.allocation_formulation,
            solver=cfg.allocation_solver,
            offset=_allocation_offset(cfg),
            state_size=3,
            on_failure="report",
        ),
    )
    builder.Connect(u, allocation.GetInputPort("u"))
    builder.Connect(
        ctrl.GetOutputPort("sampled_state"), allocation.GetInputPort("state")
    )
    for name in ALLOCATION_OUTPUTS:
        builder.ExportOutput(allocation.GetOutputPort(name), f"allocation_{name}")
    builder.ExportOutput(allocation.GetOutputPort("record"), "allocation_record")
    return allocation


def _connect_obstacles(
    builder, controller, obstacles, alarm, ctrl, monitor, true, per_obstacle_exports
):
    """The obstacles' ports into the alarm classifier, the controller (the
    estimator's outputs it declares) and the collision monitor, and their
    exports: stacked (`export_stacked`) and, with `per_obstacle_exports`,
    `truth_{j}`, `estimate_{j}` (estimated obstacles) and `present_{j}`
    (when an obstacle has a lifetime) split from them."""
    if obstacles.stacked_estimates is not None:
        builder.Connect(
            obstacles.stacked_estimates, alarm.GetInputPort("obstacle_estimates")
        )
        builder.Connect(
            obstacles.stacked_statuses, alarm.GetInputPort("obstacle_statuses")
        )
    else:
        for j, state in enumerate(obstacles.states):
            builder.Connect(state, alarm.GetInputPort(f"obstacle_{j}"))
            if obstacles.statuses:
                builder.Connect(
                    obstacles.statuses[j], alarm.GetInputPort(f"obstacle_{j}_status")
                )
    if obstacles.stacked_truths is not None:
        builder.Connect(
            obstacles.stacked_truths, monitor.GetInputPort("obstacle_poses")
        )
    if obstacles.stacked_presents is not None:
        builder.Connect(
            obstacles.stacked_presents, monitor.GetInputPort("obstacle_presents")
        )
    export_stacked(builder, obstacles)
    if per_obstacle_exports:
        suffixes = ["truth"] + (["estimate"] if not true else [])
        if obstacles.stacked_presents is not None:
            suffixes.append("present")
        for suffix in suffixes:
            for j, port in enumerate(obstacles.per_obstacle(suffix)):
                builder.ExportOutput(port, f"{suffix}_{j}")
    n = 0 if obstacles.stacked_truths is None else obstacles.stacked_truths.size() // 3
    for j in range(n):
        for suffix in ("estimate", "covariance", "status", "measurement"):
            if ctrl.HasInputPort(f"obstacle_{j}_{suffix}"):
                if true:
                    raise ValueError(
                        f"controller {controller!r} needs the estimator's outputs"
                    )
                ports = obstacles.per_obstacle(suffix)
                builder.Connect(ports[j], ctrl.GetInputPort(f"obstacle_{j}_{suffix}"))


def MakePfsDiagram(
    scenario: BuiltScenario | Scenario,
    controller: str = "pfs",
    offline: OfflinePlan | None = None,
    options: DiagramOptions = DiagramOptions(),
    meshcat=None,
    meshcat_period: float = 0.04,
    wheel_kinematics: bool = False,
    per_obstacle_exports: bool = True,
    sensor_streams: bool = False,
):
    """Build the PFS diagram of a scenario, part by part (`Add...`).

    Args:
        scenario: a `BuiltScenario` (`pfs_drake.scenario.build_scenario`),
            or a loaded `Scenario`, built here once.
        controller: a name in `CONTROLLERS`: "pfs" (switching on the alarm)
            or "nominal" (tracking law only, alarms ignored: the paper's
            baseline), and the others registered there.
        offline: with a `Scenario`, a precomputed off-line plan (else planned
            here); with a `BuiltScenario` it must be None or its own plan.
        options: `DiagramOptions` (the verification's variants).
        meshcat: a pydrake `Meshcat`: adds a `PfsMeshcatVisualizer` that
            draws (and records) the run every `meshcat_period` [s]. None (the
            default) builds the diagram without it (estimated obstacles only).
        wheel_kinematics: with `options.wheels`, also add the
            `WheelKinematics` system and export `wheel_spin`, `wheel_steer`.
            Off by default: nothing in the diagram reads them, and `simulate`
            computes the log's wheel columns from the logged state
            (`wheels.logged_wheel_kinematics`, bit-identical).
        per_obstacle_exports: also export `truth_{j}`, `estimate_{j}` and
            `present_{j}` per obstacle, split from the stacked `truths`,
            `estimates` and `presents` (always exported). `run_diagram`
            passes False: it logs the stacked ports and reads obstacle j's
            rows from them (`DiagramRun.log("truth_3")`), and an unread
            per-obstacle port costs per tick (Drake notifies it of every
            change of its source).
        sensor_streams: the sensors' random numbers from one system,
            "obstacle_sensor_streams" (`estimation.streams.SensorStreams`: the
            same numbers), instead of two or three Drake RandomSources per
            obstacle (~a quarter of the CPU time at 50 obstacles). Its
            streams are not seeded by `SetRandomContext`: the caller seeds
            them (`obstacle_ports.seed_random_sources`; `run_diagram` passes True
            and does).
    Returns:
        (diagram, PfsHandles). Subsystems are named (`path_dynamics`,
        `nominal_plan`, `alarm_classifier`, `pfs_controller`, `saturation`,
        `collision_monitor`, `obstacle_truths_{g}` (one source per group of
        obstacles with equal trajectory breaks), `obstacle_sensors` and
        `obstacle_estimators` (`AddObstacles`) or `obstacle_state_{j}`,
        `wheel_kinematics`,
        `wheel_allocation`) and every output the logs need is exported by
        name: `state`, `pose`, `nominal`, `tick` (the controller's stamped
        tick), `u_cmd`, `u`, `mode`, `alarm`, `true_distance`, `truths`,
        `estimates` (estimated obstacles), `presents` (an obstacle with a
        lifetime), with `per_obstacle_exports` `truth_{j}`, `estimate_{j}`,
        `present_{j}`, `limits` and `saturated` (with
        saturation), `wheel_spin`, `wheel_steer` (with `wheel_kinematics`)
        and `allocation_{name}` (with wheels). `simulate` adds the loggers.
    """
    if controller not in CONTROLLERS:
        raise ValueError(
            f"controller must be one of {sorted(CONTROLLERS)}, got {controller!r}"
        )
    if isinstance(scenario, BuiltScenario):
        if offline is not None and offline is not scenario.offline:
            raise ValueError("offline: a BuiltScenario carries its own plan")
        built = scenario
    else:
        built = build_scenario(scenario, offline)
    cfg = built.controller
    t_end = built.time_limit + 1.0 if options.horizon is None else options.horizon
    true = options.true_obstacles
    # The order of the systems is the order their random sources are seeded
    # in (Diagram.SetRandomContext): keep it.
    builder = DiagramBuilder()
    plant = AddRobotBody(builder, built, options.initial_state)
    nominal = AddNominalPlan(builder, built, t_end)
    obstacles = AddObstacles(builder, built, t_end, true, sensor_streams)
    alarm = AddAlarmClassifier(builder, built, true)
    ctrl = AddController(builder, built, controller, options.forced_mode)
    if options.saturation:
        u = AddSaturation(builder, built, ctrl)
    else:
        u = ctrl.GetOutputPort("u_cmd")
    builder.Connect(u, plant.GetInputPort("u"))
    monitor = builder.AddNamedSystem(
        "collision_monitor",
        CollisionMonitor(
            built.robot.footprint_polygon,
            built.polygons,
            [m.lifetime is not None for m in built.motions],
            stacked=True,
        ),
    )
    if options.wheels and wheel_kinematics:
        AddWheelKinematics(builder, built, plant)
    allocation = None
    if options.wheels and cfg.allocation_formulation != "none":
        allocation = AddWheelAllocation(builder, built, u, ctrl)
    if hasattr(plant, "SetInitialState"):  # the multibody body
        ConnectMultibodyDrive(builder, plant, ctrl, allocation)

    builder.Connect(plant.GetOutputPort("state"), alarm.GetInputPort("state"))
    _connect_obstacles(
        builder,
        controller,
        obstacles,
        alarm,
        ctrl,
        monitor,
        true,
        per_obstacle_exports,
    )
    builder.Connect(plant.GetOutputPort("state"), ctrl.GetInputPort("state"))
    builder.Connect(nominal.get_output_port(), ctrl.GetInputPort("nominal"))
    builder.Connect(alarm.GetOutputPort("obstacles"), ctrl.GetInputPort("obstacles"))
    builder.Connect(plant.GetOutputPort("pose"), monitor.GetInputPort("robot_pose"))

    visualizer = None
    if meshcat is not None:
        if true:
            raise ValueError("meshcat: the visualizer needs estimated obstacles")
        visualizer = _add_visualizer(
            builder,
            controller,
            meshcat,
            meshcat_period,
            built,
            plant,
            ctrl,
            alarm,
            obstacles,
        )

    builder.ExportOutput(plant.GetOutputPort("state"), "state")
    builder.ExportOutput(plant.GetOutputPort("pose"), "pose")
    builder.ExportOutput(nominal.get_output_port(), "nominal")
    builder.ExportOutput(u, "u")
    for name in ("tick", "u_cmd", "mode", "lyapunov", "sampled_state", "time_shift"):
        builder.ExportOutput(ctrl.GetOutputPort(name), name)
    for name in ("plan_info", "plan"):
        if ctrl.HasOutputPort(name):
            builder.ExportOutput(ctrl.GetOutputPort(name), name)
    builder.ExportOutput(alarm.GetOutputPort("obstacles"), "alarm")
    builder.ExportOutput(monitor.GetOutputPort("distance"), "true_distance")

    diagram = builder.Build()
    diagram.set_name(f"pfs_{controller}")
    return diagram, PfsHandles(
        built.offline,
        list(built.motions),
        list(built.polygons),
        t_end,
        options,
        obstacles.sensors,
        visualizer,
        plant if hasattr(plant, "SetInitialState") else None,
    )


def _add_visualizer(
    builder, controller, meshcat, period, built, plant, ctrl, alarm, obstacles
):
    """A `PfsMeshcatVisualizer` fed by the diagram's true and estimated state
    (`obstacles`: the `ObstaclePorts` of `AddObstacles`)."""
    from pfs_drake.sim.meshcat_view import (
        PfsMeshcatVisualizer,
        SceneGeometry,
        mode_names,
    )

    offline = built.offline
    # The view must show the obstacles while the nominal plan runs.
    t_view = np.linspace(0.0, offline.nominal.final_time, 50)
    extent = [m.pose_at(t_view)[:, :2] for m in built.motions]
    geometry = SceneGeometry(
        path=offline.path,
        robot_footprint=offline.robot.footprint_polygon,
        obstacle_footprints=built.polygons,
        lambda_alarm=built.alarm.lambda_alarm,
        mu_alarm=built.alarm.mu_alarm,
        extent=np.vstack(extent) if extent else None,
        modes=mode_names(controller),
    )
    vis = builder.AddNamedSystem(
        "meshcat_visualizer", PfsMeshcatVisualizer(meshcat, geometry, period)
    )
    builder.Connect(plant.GetOutputPort("state"), vis.GetInputPort("state"))
    builder.Connect(plant.GetOutputPort("pose"), vis.GetInputPort("robot_pose"))
    builder.Connect(ctrl.GetOutputPort("mode"), vis.GetInputPort("mode"))
    builder.Connect(alarm.GetOutputPort("obstacles"), vis.GetInputPort("alarm"))
    statuses = obstacles.per_obstacle("status")
    estimates = obstacles.per_obstacle("estimate")
    truths = obstacles.per_obstacle("truth")
    for j, (estimate, status) in enumerate(zip(estimates, statuses)):
        builder.Connect(truths[j], vis.GetInputPort(f"obstacle_{j}_pose"))
        builder.Connect(estimate, vis.GetInputPort(f"obstacle_{j}_estimate"))
        builder.Connect(status, vis.GetInputPort(f"obstacle_{j}_status"))
    return vis
