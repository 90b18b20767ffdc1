"""Scenario files: typed YAML loaded into dataclasses (the whole experiment).

(No `from __future__ import annotations` here: pydrake's typed YAML loader reads
the dataclass field types at run time and needs them as real types.)

A scenario holds the path, the robot, the planning options and the obstacles.
It is loaded with `pydrake.common.yaml.yaml_load_typed`, which rejects unknown
keys; wrong types are reported with the key's dotted name (the bare loader
does not name it). Semantic checks (positive mass, convex footprint, enough
waypoints, ...) happen when the objects are built, with `ValueError`s that name
the field; `load_scenario` runs them all up front and raises `ScenarioError`.
"""

import dataclasses
import os
import re
import types
import typing
from dataclasses import dataclass, field

import numpy as np
import yaml
from pydrake.common.yaml import yaml_load_typed
from pydrake.systems.analysis import GetIntegrationSchemes

from pfs_drake.control.allocation import DEFAULT_SOLVER, FORMULATIONS, SOLVERS
from pfs_drake.control.controller import PfsGains, check_c_bound
from pfs_drake.estimation.estimator import SensorParams
from pfs_drake.model.geometry import ConvexPolygon
from pfs_drake.model.obstacle import ObstacleMotion
from pfs_drake.model.path import FlatTerrain, GridTerrain, Path, PlaneTerrain, Terrain
from pfs_drake.model.robot import Robot, Wheel
from pfs_drake.prediction.classifier import AlarmParams


class ScenarioError(ValueError):
    """A scenario file is missing, malformed or inconsistent."""


@dataclass
class TerrainConfig:
    """The surface under the path."""

    type: str = "flat"  # "flat" | "plane" | "grid"
    slope_x: float = 0.0  # plane: dz/dx [-]
    slope_y: float = 0.0  # plane: dz/dy [-]
    z0: float = 0.0  # plane: height at the origin [m]
    grid_x: list[float] = field(default_factory=list)  # grid abscissae [m]
    grid_y: list[float] = field(default_factory=list)  # grid ordinates [m]
    grid_z: list[list[float]] = field(default_factory=list)  # heights [m], (nx, ny)


@dataclass
class PathConfig:
    """The off-line planned path r(s), from planar waypoints."""

    waypoints: list[list[float]] = field(default_factory=list)  # (n, 2) [m]
    start_heading: float | None = None  # [rad]
    end_heading: float | None = None  # [rad]
    end_curvature: str = "zero"  # "zero" | "free"
    theta_offset: float = 0.0  # body yaw relative to heading [rad]
    terrain: TerrainConfig = field(default_factory=TerrainConfig)


@dataclass
class WheelConfig:
    """One wheel in the body frame (x forward, y left)."""

    position: list[float] = field(default_factory=lambda: [0.0, 0.0])  # [m]
    radius: float = 0.05  # r_w [m]
    driven: bool = True
    steerable: bool = True
    steer_angle: float = 0.0  # fixed steering angle if not steerable [rad]


@dataclass
class RobotConfig:
    """The robot (spec section 2)."""

    mass: float = 60.0  # m [kg]
    inertia_zz: float = 32.0  # I_zz [kg m^2]
    inertia: list[list[float]] = field(
        default_factory=list
    )  # full J [kg m^2]; overrides inertia_zz
    footprint: list[list[float]] = field(default_factory=list)  # CCW vertices [m]
    wheels: list[WheelConfig] = field(default_factory=list)
    cog_height: float = 0.0  # l [m]
    friction: float = 0.12  # eta [-]
    wheel_force_max: float = 35.0  # Ubar1 [N]
    wheel_brake_max: float = 15.0  # Ubar2 [N]
    U1: float | None = None  # [N]; None: c1 n_w Ubar1 (25)
    U2: float | None = None  # [N]; None: c1 n_w Ubar2 (26)
    c1: float = 1.0  # lower bound of |sin phi_i| (24)
    top_speed: float = 8.0  # V_max [m/s]


@dataclass
class PlanConfig:
    """Off-line planning: grid, skid program, band and nominal plan."""

    grid_points: int = 1000  # arc-length grid size
    v_start: float = 0.0  # v_A [m/s]
    v_goal: float = 0.0  # v_B [m/s]
    nominal_final_time: float | None = None  # T [s]; None: time-optimal
    skid_solver: str = "clarabel"  # "clarabel" | "scs"
    skid_sdd_free: bool = False  # True: TOPP max-velocity curve
    v_max_mode: str = "controllable"  # "controllable" | "paper"


@dataclass
class ObstacleConfig:
    """A moving convex obstacle (constant acceleration, constant yaw rate)."""

    name: str = "obstacle"
    footprint: list[list[float]] = field(
        default_factory=list
    )  # vertices in its frame [m]
    position: list[float] = field(default_factory=lambda: [0.0, 0.0])  # at t=0 [m]
    velocity: list[float] = field(default_factory=lambda: [0.0, 0.0])  # at t=0 [m/s]
    acceleration: list[float] = field(default_factory=lambda: [0.0, 0.0])  # [m/s^2]
    yaw: float = 0.0  # [rad]
    yaw_rate: float = 0.0  # [rad/s]


@dataclass
class SensorConfig:
    """Obstacle sensor (spec [choice]: the paper gives no sensor model)."""

    rate_hz: float = 20.0  # sampling rate [Hz]
    sigma_xy: float = 0.02  # position noise std [m]
    sigma_yaw: float = 0.02  # yaw noise std [rad]
    seed: int = 0  # noise seed
    dropouts: list[list[float]] = field(default_factory=list)  # [t_start, t_end) [s]
    drop_probability: float = 0.0


@dataclass
class ControllerConfig:
    """PFS gains (spec 3.2-3.3) and the control loop."""

    K_p: float = 10.0  # [N/m]
    K_v: float = 20.0  # [N s/m]
    c: float = 0.5  # [1/s]
    k_G: float = 50.0  # [N]
    D: float = 1.5  # [m]
    d_0: float = 0.1  # [m]
    safety_distance: float = 0.05  # d^0 [m]
    period: float = 0.01  # control period [s]
    lambda_alarm: float = 4.0  # [s]
    mu_alarm: float = 4.0  # [s]
    alarm_mode: str = "paper"  # "paper" | "time_consistent"
    alarm_method: str = "closed_form"  # "closed_form" | "program"
    derivatives: str = "exact"  # "exact" | "numerical"
    saturation: str = (
        "near_edge"  # "near_edge" | "paper" | "friction" (near_edge + friction)
    )
    saturation_margin: float = 0.05  # [m/s]
    resume: str = "nominal"  # after an alarm: "nominal" (paper) | "retime"
    # Wheel-force allocation (81)-(82) and wheel kinematics, logged only (no feedback).
    allocation_period: float | None = None  # [s], a multiple of period; None: period
    allocation_formulation: str = "socp"  # "socp" | "nlp" | "none" (no allocation)
    allocation_solver: str | None = None  # socp: "clarabel"; nlp: "snopt" | "ipopt"


@dataclass
class SimulatorConfig:
    """Drake Simulator settings and end conditions."""

    integrator: str = (
        "runge_kutta3"  # see pydrake.systems.analysis.ResetIntegratorFromFlags
    )
    accuracy: float = 1e-6
    max_step: float = 0.01  # [s]
    time_limit: float = 30.0  # [s]
    arrival_tolerance_s: float = 0.02  # |s - s_f| [m]
    arrival_tolerance_v: float = 0.02  # |v| [m/s]


@dataclass
class Scenario:
    """One complete experiment."""

    name: str = "scenario"
    description: str = ""
    path: PathConfig = field(default_factory=PathConfig)
    robot: RobotConfig = field(default_factory=RobotConfig)
    plan: PlanConfig = field(default_factory=PlanConfig)
    obstacles: list[ObstacleConfig] = field(default_factory=list)
    sensor: SensorConfig = field(default_factory=SensorConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    simulator: SimulatorConfig = field(default_factory=SimulatorConfig)


def load_scenario(filename: str) -> Scenario:
    """Load and check a scenario YAML file.

    Raises:
        ScenarioError with one clear message: a missing file, malformed YAML,
        an unknown key, a wrong type (with the key's dotted name) or an
        inconsistent value (from building the path, robot and obstacles).
    """
    if not os.path.isfile(filename):
        raise ScenarioError(f"scenario file not found: {filename}")
    with open(filename, encoding="utf-8") as f:
        text = f.read()
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise ScenarioError(f"{filename}: malformed YAML: {e}") from None
    if not isinstance(raw, dict):
        raise ScenarioError(f"{filename}: the top level must be a mapping of keys")
    try:
        scenario = yaml_load_typed(schema=Scenario, data=text, defaults=Scenario())
    except RuntimeError as e:
        unknown = _find_unknown_keys(Scenario, raw, "")
        if unknown:
            raise ScenarioError(
                f"{filename}: unknown key(s) {', '.join(unknown)}"
            ) from None
        raise ScenarioError(f"{filename}: {e}") from None
    except (ValueError, TypeError) as e:
        where = _find_type_error(Scenario, raw, "") or "?"
        raise ScenarioError(f"{filename}: wrong type for '{where}': {e}") from None
    try:
        check_scenario(scenario)
    except ValueError as e:
        raise ScenarioError(f"{filename}: {e}") from None
    return scenario


def check_scenario(scenario: Scenario) -> None:
    """Build everything that can be built cheaply, so bad values fail early."""
    path = build_path(scenario.path)
    robot = build_robot(scenario.robot)
    plan = scenario.plan
    if plan.grid_points < 10:
        raise ValueError(f"plan.grid_points must be >= 10, got {plan.grid_points}")
    for name in ("v_start", "v_goal"):
        value = getattr(plan, name)
        if not np.isfinite(value) or value < 0:
            raise ValueError(f"plan.{name} must be >= 0 and finite, got {value}")
    T = plan.nominal_final_time
    if T is not None and (not np.isfinite(T) or T <= 0):
        raise ValueError(f"plan.nominal_final_time must be positive, got {T}")
    if plan.skid_solver not in ("clarabel", "scs"):
        raise ValueError(
            f"plan.skid_solver must be 'clarabel' or 'scs', got {plan.skid_solver!r}"
        )
    if plan.v_max_mode not in ("controllable", "paper"):
        raise ValueError(
            "plan.v_max_mode must be 'controllable' or 'paper', "
            f"got {plan.v_max_mode!r}"
        )
    gains = build_gains(scenario.controller)
    build_alarm_params(scenario.controller)
    check_c_bound(path, robot, gains)
    c = scenario.controller
    if c.saturation not in ("near_edge", "paper", "friction"):
        raise ValueError(
            "controller.saturation must be 'near_edge', 'paper' or 'friction', "
            f"got {c.saturation!r}"
        )
    for name in ("period", "saturation_margin"):
        if not np.isfinite(getattr(c, name)) or getattr(c, name) < (
            0 if name != "period" else 1e-9
        ):
            raise ValueError(
                f"controller.{name} must be positive, got {getattr(c, name)}"
            )
    _check_allocation(c)
    sim = scenario.simulator
    if sim.integrator not in GetIntegrationSchemes():
        raise ValueError(
            f"simulator.integrator must be one of {GetIntegrationSchemes()}, "
            f"got {sim.integrator!r}"
        )
    for name in (
        "accuracy",
        "max_step",
        "time_limit",
        "arrival_tolerance_s",
        "arrival_tolerance_v",
    ):
        if not np.isfinite(getattr(sim, name)) or getattr(sim, name) <= 0:
            raise ValueError(
                f"simulator.{name} must be positive, got {getattr(sim, name)}"
            )
    build_sensor_params(scenario.sensor)
    for j, obstacle in enumerate(scenario.obstacles):
        build_obstacle_polygon(obstacle, f"obstacles[{j}]")
        for name in ("position", "velocity", "acceleration"):
            value = np.asarray(getattr(obstacle, name), dtype=float)
            if value.shape != (2,) or not np.all(np.isfinite(value)):
                raise ValueError(f"obstacles[{j}].{name} must be two finite numbers")
        for name in ("yaw", "yaw_rate"):
            if not np.isfinite(getattr(obstacle, name)):
                raise ValueError(f"obstacles[{j}].{name} must be finite")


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
    """The `Path` of a `PathConfig`."""
    waypoints = _array(config.waypoints, "path.waypoints", "a list of [x, y] pairs")
    return Path(
        waypoints,
        start_heading=config.start_heading,
        end_heading=config.end_heading,
        terrain=build_terrain(config.terrain),
        theta_offset=config.theta_offset,
        end_curvature=config.end_curvature,
    )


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
    """The true `ObstacleMotion` of an `ObstacleConfig`."""
    return ObstacleMotion(
        config.position,
        config.velocity,
        config.acceleration,
        config.yaw,
        config.yaw_rate,
    )


def build_obstacles(scenario: Scenario) -> list:
    """[(ObstacleMotion, footprint ConvexPolygon)] for every obstacle of `scenario`."""
    return [
        (build_obstacle_motion(o), build_obstacle_polygon(o, f"obstacles[{j}]"))
        for j, o in enumerate(scenario.obstacles)
    ]


def _find_unknown_keys(schema, data, prefix: str) -> list[str]:
    """Dotted names of the keys in `data` that `schema` does not have."""
    origin, args = typing.get_origin(schema), typing.get_args(schema)
    if origin in (typing.Union, types.UnionType):
        inner = [a for a in args if a is not type(None)]
        return _find_unknown_keys(inner[0], data, prefix) if data is not None else []
    if dataclasses.is_dataclass(schema) and isinstance(data, dict):
        hints = typing.get_type_hints(schema)
        found = []
        for key, value in data.items():
            name = f"{prefix}.{key}" if prefix else str(key)
            if key not in hints:
                found.append(name)
            else:
                found += _find_unknown_keys(hints[key], value, name)
        return found
    if origin is list and isinstance(data, list):
        return [
            k
            for i, item in enumerate(data)
            for k in _find_unknown_keys(args[0], item, f"{prefix}[{i}]")
        ]
    return []


def _find_type_error(schema, data, prefix: str) -> str | None:
    """The dotted key of the first value in `data` that does not fit `schema`."""
    origin = typing.get_origin(schema)
    args = typing.get_args(schema)
    if origin in (typing.Union, types.UnionType):
        if data is None:
            return None
        inner = [a for a in args if a is not type(None)]
        return _find_type_error(inner[0], data, prefix)
    if dataclasses.is_dataclass(schema):
        if not isinstance(data, dict):
            return prefix or "<top>"
        hints = typing.get_type_hints(schema)
        for f in dataclasses.fields(schema):
            if f.name in data:
                key = f"{prefix}.{f.name}" if prefix else f.name
                found = _find_type_error(hints[f.name], data[f.name], key)
                if found:
                    return found
        return None
    if origin is list:
        if not isinstance(data, list):
            return prefix
        for i, item in enumerate(data):
            found = _find_type_error(args[0], item, f"{prefix}[{i}]")
            if found:
                return found
        return None
    if schema is float:
        ok = isinstance(data, (int, float)) and not isinstance(data, bool)
        if not ok and isinstance(data, str):
            try:
                float(data)
                ok = True
            except ValueError:
                ok = False
        return None if ok else prefix
    if schema is int:
        return None if isinstance(data, int) and not isinstance(data, bool) else prefix
    if schema is bool:
        return None if isinstance(data, bool) else prefix
    if schema is str:
        return None if isinstance(data, str) else prefix
    return None


def _check_allocation(c: ControllerConfig) -> None:
    """The allocation fields of the controller section (ValueError names the field)."""
    if c.allocation_formulation not in FORMULATIONS + ("none",):
        raise ValueError(
            f"controller.allocation_formulation must be one of "
            f"{FORMULATIONS + ('none',)}, got {c.allocation_formulation!r}"
        )
    if c.allocation_solver is not None:
        allowed = list(SOLVERS.get(c.allocation_formulation, ()))
        if c.allocation_solver not in allowed:
            raise ValueError(
                f"controller.allocation_solver for allocation_formulation "
                f"{c.allocation_formulation!r} must be one of {allowed} (or omitted: "
                f"{DEFAULT_SOLVER.get(c.allocation_formulation)}), "
                f"got {c.allocation_solver!r}"
            )
    P = c.allocation_period
    if P is not None:
        # A whole number of control periods, so that every allocation tick
        # reads one controller sample and log rows line up (simulate._collect).
        ratio = P / c.period if np.isfinite(P) else np.nan
        if not (
            np.isfinite(ratio)
            and ratio >= 1.0 - 1e-9
            and abs(ratio - round(ratio)) < 1e-6
        ):
            raise ValueError(
                f"controller.allocation_period must be a positive whole multiple of "
                f"controller.period = {c.period} s, got {P}"
            )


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
    )


def build_alarm_params(config: ControllerConfig):
    """The `AlarmParams` of a `ControllerConfig`."""
    try:
        return AlarmParams(
            lambda_alarm=config.lambda_alarm,
            mu_alarm=config.mu_alarm,
            mode=config.alarm_mode,
            method=config.alarm_method,
            derivatives=config.derivatives,
        )
    except ValueError as e:
        # AlarmParams names its fields alarm.*; in a scenario they live in controller.
        message = (
            str(e)
            .replace("alarm.mode", "controller.alarm_mode")
            .replace("alarm.method", "controller.alarm_method")
            .replace("alarm.", "controller.")
        )
        raise ValueError(message) from None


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
        )
    except ValueError as e:
        # SensorParams has one sigma per axis; the scenario has sigma_xy for both.
        message = re.sub(r"\bsigma_[xy]\b", "sigma_xy", str(e))
        raise ValueError(f"sensor.{message}") from None
