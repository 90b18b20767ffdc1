"""The build stage: a checked `Scenario` built once into the objects a run
needs (`build_scenario` -> `BuiltScenario`: the off-line plan with its path
and robot, the obstacles' motions and footprints, the sensor, estimator,
alarm, gains and planner parameters), and the builders of each part.

`pfs_drake.scenario.check_scenario` runs the builders that are cheap, so a
scenario that loads builds; the diagram (`sim.diagram.MakePfsDiagram`) takes
a `BuiltScenario`.
"""

import re
import threading
from collections import OrderedDict
from dataclasses import asdict, dataclass

import numpy as np

from pfs_drake.config import (
    ControllerConfig,
    ObstacleConfig,
    PathConfig,
    RobotConfig,
    Scenario,
    SensorConfig,
    StPlannerConfig,
    TerrainConfig,
)
from pfs_drake.control.controller import PfsGains
from pfs_drake.estimation.estimator import EstimatorParams, SensorParams
from pfs_drake.estimator_config import EstimatorConfig
from pfs_drake.model.geometry import ConvexPolygon
from pfs_drake.model.obstacle import ObstacleMotion, TrajectoryMotion
from pfs_drake.model.path import FlatTerrain, GridTerrain, Path, PlaneTerrain, Terrain
from pfs_drake.model.robot import Robot, Wheel
from pfs_drake.offline.plan import OfflinePlan, plan_path
from pfs_drake.plant_config import PlantConfig
from pfs_drake.prediction.classifier import AlarmParams


def _array(value, field_name: str, expected: str) -> np.ndarray:
    """`value` as a float array, or a ValueError naming the field (ragged lists)."""
    try:
        return np.asarray(value, dtype=float)
    except (ValueError, TypeError):
        raise ValueError(f"{field_name} must be {expected}, got {value!r}") from None


def build_terrain(config: TerrainConfig) -> Terrain:
    """The `Terrain` of a `TerrainConfig`."""
    if config.type == "flat":
        return FlatTerrain()
    if config.type == "plane":
        return PlaneTerrain(config.slope_x, config.slope_y, config.z0)
    if config.type == "grid":
        try:
            return GridTerrain(config.grid_x, config.grid_y, config.grid_z)
        except ValueError as e:
            raise ValueError(f"path.terrain: {e}") from None
    raise ValueError(
        f"path.terrain.type must be 'flat', 'plane' or 'grid', got {config.type!r}"
    )


def build_path(config: PathConfig) -> Path:
    """The `Path` of a `PathConfig`.

    A `Path` is immutable once built, so equal configurations share one
    (`_path_key`; the last `_PATH_CACHE_SIZE` kept): `check_scenario` and
    `plan_offline` both build the scenario's path, and a campaign or a test
    session builds the same one many times (~30 ms each for the case study)."""
    waypoints = _array(config.waypoints, "path.waypoints", "a list of [x, y] pairs")
    key = _path_key(config, waypoints)
    if key is not None:
        with _PATH_CACHE_LOCK:
            path = _PATH_CACHE.get(key)
            if path is not None:
                _PATH_CACHE.move_to_end(key)
                return path
    path = Path(
        waypoints,
        start_heading=config.start_heading,
        end_heading=config.end_heading,
        terrain=build_terrain(config.terrain),
        theta_offset=config.theta_offset,
        end_curvature=config.end_curvature,
    )
    if key is not None:
        with _PATH_CACHE_LOCK:
            _PATH_CACHE[key] = path
            while len(_PATH_CACHE) > _PATH_CACHE_SIZE:
                _PATH_CACHE.popitem(last=False)
    return path


_PATH_CACHE_SIZE = 16
_PATH_CACHE: OrderedDict = OrderedDict()
# Campaign workers may run scenarios in threads (a Dask worker with several).
_PATH_CACHE_LOCK = threading.Lock()


def _path_key(config: PathConfig, waypoints: np.ndarray):
    """Every input of `Path` as exact bytes and values, or None (not cached)
    when a field is not plain numbers (the constructor then reports it)."""
    try:
        terrain = config.terrain
        grids = tuple(
            np.asarray(g, dtype=float).tobytes()
            for g in (terrain.grid_x, terrain.grid_y, terrain.grid_z)
        )
        waypoints = np.asarray(waypoints, dtype=float)
        return (
            waypoints.shape,
            waypoints.tobytes(),
            None if config.start_heading is None else float(config.start_heading),
            None if config.end_heading is None else float(config.end_heading),
            str(config.end_curvature),
            float(config.theta_offset),
            str(terrain.type),
            float(terrain.slope_x),
            float(terrain.slope_y),
            float(terrain.z0),
            np.shape(terrain.grid_z),
            grids,
        )
    except (TypeError, ValueError, AttributeError):
        return None


def build_robot(config: RobotConfig) -> Robot:
    """The `Robot` of a `RobotConfig`."""
    inertia = (
        _array(config.inertia, "robot.inertia", "a 3x3 matrix")
        if config.inertia
        else config.inertia_zz
    )
    _array(config.footprint, "robot.footprint", "a list of [x, y] vertices")
    if not config.footprint:
        raise ValueError("robot.footprint is required (CCW vertices in the body frame)")
    wheels = []
    for i, w in enumerate(config.wheels):
        if len(w.position) != 2:
            raise ValueError(f"robot.wheels[{i}].position must be two numbers")
        wheels.append(
            Wheel(tuple(w.position), w.radius, w.driven, w.steerable, w.steer_angle)
        )
    return Robot(
        mass=config.mass,
        inertia=inertia,
        footprint=config.footprint,
        wheels=wheels,
        cog_height=config.cog_height,
        friction=config.friction,
        wheel_force_max=config.wheel_force_max,
        wheel_brake_max=config.wheel_brake_max,
        U1=config.U1,
        U2=config.U2,
        c1=config.c1,
        top_speed=config.top_speed,
    )


def build_obstacle_polygon(
    config: ObstacleConfig, where: str = "obstacle"
) -> ConvexPolygon:
    """The obstacle's footprint polygon in its own frame."""
    if not config.footprint:
        raise ValueError(f"{where}.footprint is required (vertices in its frame)")
    _array(config.footprint, f"{where}.footprint", "a list of [x, y] vertices")
    return ConvexPolygon.from_vertices(config.footprint, name=f"{where}.footprint")


def build_obstacle_motion(config: ObstacleConfig):
    """The true motion of an `ObstacleConfig`: a `TrajectoryMotion` of its
    `trajectory` samples, else the constant-acceleration `ObstacleMotion`."""
    if config.trajectory:
        return TrajectoryMotion(config.trajectory, config.trajectory_interpolation)
    changes = config.acceleration_change_time is not None
    return ObstacleMotion(
        config.position,
        config.velocity,
        config.acceleration,
        config.yaw,
        config.yaw_rate,
        switch_time=config.acceleration_change_time,
        acceleration_after=config.acceleration_after if changes else None,
    )


def build_obstacles(scenario: Scenario) -> list:
    """[(ObstacleMotion, footprint ConvexPolygon)] for every obstacle of `scenario`."""
    return [
        (build_obstacle_motion(o), build_obstacle_polygon(o, f"obstacles[{j}]"))
        for j, o in enumerate(scenario.obstacles)
    ]


def allocation_period(c: ControllerConfig) -> float:
    """The allocation's tick period [s]: `allocation_period`, or the control period."""
    return c.period if c.allocation_period is None else float(c.allocation_period)


def build_gains(config: ControllerConfig, mode: str = "pfs"):
    """The `PfsGains` of a `ControllerConfig` (ValueError names the field)."""
    return PfsGains(
        K_p=config.K_p,
        K_v=config.K_v,
        c=config.c,
        k_G=config.k_G,
        D=config.D,
        d_0=config.d_0,
        safety_distance=config.safety_distance,
        mode=mode,
        resume=config.resume,
        alarm_off_delay=config.alarm_off_delay,
        alarm_off_distance=config.alarm_off_distance,
    )


def build_st_planner_params(
    config: StPlannerConfig,
    model: str,
    velocity_prior: float,
    estimator: EstimatorParams | None = None,
):
    """The `StPlannerParams` of a `StPlannerConfig` (ValueError names the
    field); `model`: the scenario's `estimator.model`, which predicts the
    obstacles; `velocity_prior` [m/s]: its `estimator.initial_velocity_sigma`,
    which tells a track that has measured nothing of its velocity
    (`st_planner.unmeasured_velocity`, `stop_sigma_v`). Both are required:
    a default would silently pair a scene's planner with another estimator's
    prior (40 m/s on the imported road scenes against the 1 m/s default).
    `estimator`: the obstacles' `EstimatorParams`, whose settled velocity
    sigma `st_planner.settle_factor` > 0 needs (a ValueError without)."""
    from pfs_drake.control.st_planner import StPlannerParams
    from pfs_drake.estimation.process_noise import steady_velocity_sigma

    settled = 0.0
    if config.settle_factor > 0 and estimator is not None:
        settled = steady_velocity_sigma(estimator)
    return StPlannerParams(
        **asdict(config),
        prediction_model=model,
        velocity_prior=velocity_prior,
        settled_sigma_v=settled,
    )


def build_alarm_params(config: ControllerConfig):
    """The `AlarmParams` of a `ControllerConfig` (its values are checked
    against their declarations first: `check_values`)."""
    return AlarmParams(
        lambda_alarm=config.lambda_alarm,
        mu_alarm=config.mu_alarm,
        mode=config.alarm_mode,
        method=config.alarm_method,
        derivatives=config.derivatives,
    )


def build_sensor_params(config: SensorConfig):
    """The `SensorParams` of a `SensorConfig`."""
    try:
        return SensorParams(
            rate_hz=config.rate_hz,
            sigma_x=config.sigma_xy,
            sigma_y=config.sigma_xy,
            sigma_yaw=config.sigma_yaw,
            dropouts=tuple(tuple(d) for d in config.dropouts),
            drop_probability=config.drop_probability,
            outlier_rate_hz=config.outlier_rate_hz,
            outlier_sigmas=config.outlier_sigmas,
            stalls=tuple(tuple(d) for d in config.stalls),
        )
    except ValueError as e:
        # SensorParams has one sigma per axis; the scenario has sigma_xy for both.
        message = re.sub(r"\bsigma_[xy]\b", "sigma_xy", str(e))
        raise ValueError(f"sensor.{message}") from None


def plan_offline(scenario: Scenario) -> OfflinePlan:
    """The off-line stage of `scenario`: its path and robot built once
    (`build_path` caches equal path sections), then `plan_path` with its
    `plan:` section.

    Raises ValueError (from the planner) if the requested nominal final time
    is below the time-optimal one, stating both.
    """
    return plan_path(
        build_path(scenario.path), build_robot(scenario.robot), scenario.plan
    )


def build_estimator_params(
    config: SensorConfig, estimator: EstimatorConfig | None = None
) -> EstimatorParams:
    """The estimators' tuning for a `SensorConfig`: the sensor's rate and
    noise (floored at 0.1 mm, 1e-4 rad: the filter needs a positive
    measurement noise), and the motion model of `estimator` (the
    `estimator:` section; None: its defaults)."""
    estimator = EstimatorConfig() if estimator is None else estimator
    return EstimatorParams(
        model=estimator.model,
        acceleration_psd=estimator.acceleration_psd,
        jerk_psd=estimator.jerk_psd,
        imm_stay_probability=estimator.imm_stay_probability,
        initial_velocity_sigma=estimator.initial_velocity_sigma,
        rate_hz=config.rate_hz,
        sigma_x=max(config.sigma_xy, 1e-4),
        sigma_y=max(config.sigma_xy, 1e-4),
        sigma_yaw=max(config.sigma_yaw, 1e-4),
        # Noisy samples never repeat bit for bit; without noise a resting
        # obstacle does, so the stall check is off then.
        reject_repeats=config.sigma_xy > 0,
        track_timeout=config.track_timeout,
    )


@dataclass(frozen=True, eq=False)
class BuiltScenario:
    """The objects one run needs, built once from a checked `Scenario`
    (`build_scenario`): the diagram (`sim.diagram.MakePfsDiagram`) and its
    systems take these, never the scenario file.

    Attributes:
        name: the scenario's name.
        offline: the off-line plan (with the built path and robot).
        motions: each obstacle's `ObstacleMotion` (true motion).
        polygons: each obstacle's `ConvexPolygon` footprint (its own frame).
        sensor: the obstacle sensors' `SensorParams`.
        estimator: the obstacle estimators' `EstimatorParams`.
        alarm: the alarm classifier's `AlarmParams`.
        gains: the PFS laws' `PfsGains` (mode "pfs"; the controller
            factories set their own mode).
        st_planner: the s-t planner's `StPlannerParams`.
        controller: the `controller:` section, the control loop's config
            struct (period, saturation, allocation, the baselines' rates).
        band_limits: `plan.band_limits` (the s-t planner's force limits).
        time_limit: `simulator.time_limit` [s].
        plant: the `plant:` section (None: the path dynamics).
        friction_utilisation: `plan.friction_utilisation` (the friction
            saturation's share of eta F_i).
    """

    name: str
    offline: OfflinePlan
    motions: list
    polygons: list
    sensor: SensorParams
    estimator: EstimatorParams
    alarm: AlarmParams
    gains: PfsGains
    st_planner: object  # StPlannerParams (control.st_planner: imported lazily)
    controller: ControllerConfig
    band_limits: str
    time_limit: float
    plant: PlantConfig | None = None
    friction_utilisation: float = 1.0

    @property
    def path(self) -> Path:
        return self.offline.path

    @property
    def robot(self) -> Robot:
        return self.offline.robot

    @property
    def v_start(self) -> float:
        """The plan's start speed v_A [m/s]."""
        return float(self.offline.profile.v_0)


@dataclass(frozen=True)
class BuiltGeometry:
    """What a view of a run draws, built once from a `Scenario`
    (`build_geometry`): the path, the robot's footprint and each obstacle's
    footprint (convex polygons in their own frames, m)."""

    path: Path
    robot_footprint: ConvexPolygon
    obstacle_footprints: list


def build_geometry(scenario: Scenario) -> BuiltGeometry:
    """The `BuiltGeometry` of `scenario`: its path (cached, see
    `build_path`), robot footprint and obstacle footprints, without the
    off-line plan (the views that need only the geometry)."""
    return BuiltGeometry(
        path=build_path(scenario.path),
        robot_footprint=build_robot(scenario.robot).footprint_polygon,
        obstacle_footprints=[
            build_obstacle_polygon(o, f"obstacles[{j}]")
            for j, o in enumerate(scenario.obstacles)
        ],
    )


def build_scenario(
    scenario: Scenario, offline: OfflinePlan | None = None
) -> BuiltScenario:
    """Build every object of a run of `scenario` once (`BuiltScenario`);
    `offline`: its off-line plan if already computed (else planned here)."""
    return BuiltScenario(
        name=scenario.name,
        offline=offline if offline is not None else plan_offline(scenario),
        motions=[build_obstacle_motion(o) for o in scenario.obstacles],
        polygons=[
            build_obstacle_polygon(o, f"obstacles[{j}]")
            for j, o in enumerate(scenario.obstacles)
        ],
        sensor=build_sensor_params(scenario.sensor),
        estimator=build_estimator_params(scenario.sensor, scenario.estimator),
        alarm=build_alarm_params(scenario.controller),
        gains=build_gains(scenario.controller),
        st_planner=build_st_planner_params(
            scenario.st_planner,
            scenario.estimator.model,
            scenario.estimator.initial_velocity_sigma,
            build_estimator_params(scenario.sensor, scenario.estimator),
        ),
        controller=scenario.controller,
        band_limits=scenario.plan.band_limits,
        time_limit=scenario.simulator.time_limit,
        plant=scenario.plant,
        friction_utilisation=scenario.plan.friction_utilisation,
    )
