"""Scenario files: typed YAML loaded into dataclasses (the whole experiment).

(No `from __future__ import annotations` here: pydrake's typed YAML loader reads
the dataclass field types at run time and needs them as real types.)

A scenario holds the path, the robot, the planning options and the obstacles.
`load_scenario` checks it completely before any work and raises one
`ScenarioError` naming the file and the field: the file and its YAML
(`pfs_drake.scenario_yaml`), the schema and each field's declared envelope
(type, unit, range: `pfs_drake.envelope`), the relations between fields, a
resource budget (`check_budget`) and everything that can be built cheaply.
The checked document is then typed by `pydrake.common.yaml.yaml_load_typed`.
"""

import re
import threading
from collections import OrderedDict
from dataclasses import asdict, dataclass

import numpy as np
import yaml
from pydrake.common.yaml import yaml_load_typed
from pydrake.systems.analysis import GetIntegrationSchemes

from pfs_drake.control.allocation import DEFAULT_SOLVER, SOLVERS
from pfs_drake.control.controller import PfsGains, check_c_bound
from pfs_drake.declarations import (
    ALARM_METHODS,
    ALARM_MODES,
    ALLOCATION_TIMINGS,
    ANGLE,
    BAND_LIMITS,
    COORD,
    DERIVATIVES,
    FORMULATIONS,
    INSTANT,
    INTERVAL,
    INTERVALS,
    LOCAL,
    POINT,
    RESUME_MODES,
    SATURATION_MODES,
    SEED,
    SKID_SOLVERS,
    SPEED,
    TIME,
    V_MAX_MODES,
    VERTICES,
    Choice,
    Flag,
    Range,
    Size,
    Text,
    setting,
)
from pfs_drake.envelope import FieldError, check_document, check_values
from pfs_drake.estimation.estimator import SensorParams
from pfs_drake.model.geometry import ConvexPolygon
from pfs_drake.model.obstacle import ObstacleMotion
from pfs_drake.model.path import FlatTerrain, GridTerrain, Path, PlaneTerrain, Terrain
from pfs_drake.model.robot import Robot, Wheel
from pfs_drake.prediction.classifier import AlarmParams
from pfs_drake.prediction.distance import polygon_distance
from pfs_drake.scenario_yaml import ScenarioFileError, read_document


class ScenarioError(ValueError):
    """A scenario file is missing, malformed or inconsistent."""


@dataclass
class TerrainConfig:
    """The surface under the path."""

    type: str = setting(
        "flat", Choice(("flat", "plane", "grid")), "the surface under the path"
    )
    # A plane steeper than 45 degrees is a wall, not a terrain.
    slope_x: float = setting(0.0, Range("", -1.0, 1.0), "plane: dz/dx")
    slope_y: float = setting(0.0, Range("", -1.0, 1.0), "plane: dz/dy")
    z0: float = setting(0.0, COORD, "plane: the height at the origin")
    grid_x: list[float] = setting(
        list, Size(0, 1000, "abscissae"), "grid: the node abscissae", items=(COORD,)
    )
    grid_y: list[float] = setting(
        list, Size(0, 1000, "ordinates"), "grid: the node ordinates", items=(COORD,)
    )
    grid_z: list[list[float]] = setting(
        list,
        Size(0, 1000, "rows"),
        "grid: the heights, one row per abscissa (nx rows of ny)",
        items=(Size(0, 1000, "heights"), Range("m", -1e3, 1e3)),
    )


@dataclass
class PathConfig:
    """The off-line planned path r(s), from planar waypoints."""

    waypoints: list[list[float]] = setting(
        list,
        Size(2, 1000, "waypoints"),
        "the planar waypoints [x, y] the quintic path passes through",
        items=(POINT, COORD),
        required=True,
    )
    start_heading: float | None = setting(
        None, ANGLE, "the heading at the first waypoint (null: from the spline)"
    )
    end_heading: float | None = setting(
        None, ANGLE, "the heading at the last waypoint (null: from the spline)"
    )
    end_curvature: str = setting(
        "zero",
        Choice(("zero", "free")),
        "the spline's end condition: zero curvature or not-a-knot",
    )
    theta_offset: float = setting(0.0, ANGLE, "the body's yaw relative to the heading")
    terrain: TerrainConfig = setting(TerrainConfig, None, "the surface under the path")


@dataclass
class WheelConfig:
    """One wheel in the body frame (x forward, y left)."""

    position: list[float] = setting(
        lambda: [0.0, 0.0], POINT, "[x, y] in the body frame", items=(LOCAL,)
    )
    radius: float = setting(0.05, Range("m", 0.0, 10.0, lo_open=True), "r_w")
    driven: bool = setting(True, Flag(), "an actuated wheel")
    steerable: bool = setting(True, Flag(), "a steered wheel")
    steer_angle: float = setting(
        0.0, ANGLE, "the fixed steering angle of a wheel that is not steerable"
    )


@dataclass
class RobotConfig:
    """The robot (docs/equations.md section 2)."""

    mass: float = setting(60.0, Range("kg", 0.0, 1e5, lo_open=True), "m")
    inertia_zz: float = setting(
        32.0, Range("kg m^2", 0.0, 1e6, lo_open=True), "I_zz about the vertical"
    )
    inertia: list[list[float]] = setting(
        list,
        Size(0, 3, "rows"),
        "the full 3x3 inertia J (overrides inertia_zz; empty: not given)",
        items=(Size(3, 3, "entries"), Range("kg m^2", -1e6, 1e6)),
    )
    footprint: list[list[float]] = setting(
        list,
        VERTICES,
        "the body's convex footprint, counter-clockwise vertices",
        items=(POINT, LOCAL),
        required=True,
    )
    wheels: list[WheelConfig] = setting(
        list, Size(0, 32, "wheels"), "the wheels (at least one)", required=True
    )
    cog_height: float = setting(
        0.0, Range("m", 0.0, 100.0), "l: the centre of mass above the ground"
    )
    friction: float = setting(
        0.12, Range("", 0.0, 10.0, lo_open=True), "eta: the tyre-ground friction"
    )
    wheel_force_max: float = setting(
        35.0, Range("N", 0.0, 1e6, lo_open=True), "Ubar1: one wheel's drive force"
    )
    wheel_brake_max: float = setting(
        15.0, Range("N", 0.0, 1e6, lo_open=True), "Ubar2: one wheel's brake force"
    )
    U1: float | None = setting(
        None,
        Range("N", 0.0, 1e7, lo_open=True),
        "the largest driving force along the path (null: c1 n_w Ubar1, (25))",
    )
    U2: float | None = setting(
        None,
        Range("N", 0.0, 1e7, lo_open=True),
        "the largest braking force along the path (null: c1 n_w Ubar2, (26))",
    )
    c1: float = setting(
        1.0, Range("", 0.0, 1.0, lo_open=True), "the lower bound of |sin phi_i| (24)"
    )
    top_speed: float = setting(
        8.0, Range("m/s", 0.0, 50.0, lo_open=True), "V_max: the speed limit"
    )


@dataclass
class PlanConfig:
    """Off-line planning: grid, skid program, band and nominal plan."""

    grid_points: int = setting(1000, Range("", 10, 100_000), "the arc-length grid size")
    v_start: float = setting(0.0, SPEED, "v_A: the speed at the start")
    v_goal: float = setting(0.0, SPEED, "v_B: the speed at the goal")
    nominal_final_time: float | None = setting(
        None, TIME, "T: the nominal plan's final time (null: time-optimal)"
    )
    skid_solver: str = setting(
        "clarabel",
        Choice(SKID_SOLVERS),
        "the skid programs' solver; active_set: Clarabel at every 16th point, "
        "their KKT conditions elsewhere",
    )
    skid_sdd_free: bool = setting(
        False, Flag(), "true: the TOPP maximum-velocity curve (sdd free)"
    )
    v_max_mode: str = setting(
        "controllable",
        Choice(V_MAX_MODES),
        "the band's upper edge: the controllable speed or the paper's v_skid",
    )
    band_limits: str = setting(
        "actuator",
        Choice(BAND_LIMITS),
        "the forces the band's edges are built with: U1, U2 (the paper) or what "
        "friction and the wheels deliver (also the s-t planner's limits)",
    )


@dataclass
class ObstacleConfig:
    """A moving convex obstacle (constant acceleration, constant yaw rate)."""

    name: str = setting("obstacle", Text(200), "a label for logs and figures")
    footprint: list[list[float]] = setting(
        list,
        VERTICES,
        "convex vertices in its own frame",
        items=(POINT, LOCAL),
        required=True,
    )
    position: list[float] = setting(
        lambda: [0.0, 0.0], POINT, "[x, y] at t = 0", items=(COORD,)
    )
    velocity: list[float] = setting(
        lambda: [0.0, 0.0],
        POINT,
        "[vx, vy] at t = 0",
        items=(Range("m/s", -50.0, 50.0),),
    )
    acceleration: list[float] = setting(
        lambda: [0.0, 0.0],
        POINT,
        "[ax, ay], constant",
        items=(Range("m/s^2", -100.0, 100.0),),
    )
    yaw: float = setting(0.0, ANGLE, "the orientation at t = 0")
    yaw_rate: float = setting(0.0, Range("rad/s", -100.0, 100.0), "constant")
    # Model-mismatch fault: at this time the acceleration becomes
    # `acceleration_after` (the estimator assumes it constant).
    acceleration_change_time: float | None = setting(
        None,
        Range("s", 0.0, 3600.0),
        "fault: when the acceleration becomes acceleration_after (null: never)",
    )
    acceleration_after: list[float] = setting(
        list,
        Size(0, 2, "components (none or [ax, ay])"),
        "fault: the acceleration after acceleration_change_time",
        items=(Range("m/s^2", -100.0, 100.0),),
    )


@dataclass
class SensorConfig:
    """Obstacle sensor (docs/equations.md [choice]: the paper gives no sensor model)."""

    rate_hz: float = setting(
        20.0, Range("Hz", 0.0, 1000.0, lo_open=True), "the sampling rate"
    )
    sigma_xy: float = setting(0.02, Range("m", 0.0, 1.0), "position noise std")
    sigma_yaw: float = setting(0.02, Range("rad", 0.0, 1.0), "yaw noise std")
    seed: int = setting(0, SEED, "the older name of the top-level random_seed")
    dropouts: list[list[float]] = setting(
        list,
        INTERVALS,
        "intervals [t_start, t_end) without measurements",
        items=(INTERVAL, INSTANT),
    )
    drop_probability: float = setting(
        0.0, Range("", 0.0, 1.0), "the chance that a sample is lost"
    )
    # Faults: random outliers (mean rate, size in noise sigmas) and stalls
    # (intervals repeating the last sample).
    outlier_rate_hz: float = setting(
        0.0, Range("1/s", 0.0, 1000.0), "fault: the mean rate of outliers"
    )
    # Outliers of 3 to 1000 standard deviations (below 3 they are noise).
    outlier_sigmas: float = setting(
        10.0, Range("", 3.0, 1000.0), "fault: an outlier's size in noise sigmas"
    )
    stalls: list[list[float]] = setting(
        list,
        INTERVALS,
        "fault: intervals [t_start, t_end) repeating the last sample",
        items=(INTERVAL, INSTANT),
    )


@dataclass
class ControllerConfig:
    """PFS gains (docs/equations.md 3.2-3.3) and the control loop."""

    K_p: float = setting(10.0, Range("N/m", 0.0, 1e5, lo_open=True), "position gain")
    K_v: float = setting(20.0, Range("N s/m", 0.0, 1e5, lo_open=True), "velocity gain")
    c: float = setting(
        0.5,
        Range("1/s", 0.0, 100.0, lo_open=True),
        "the cross-term weight of V_alarm (60), below the bound (61)",
    )
    k_G: float = setting(
        50.0, Range("N", 0.0, 1e5, lo_open=True), "the repulsive potential's gain"
    )
    D: float = setting(
        1.5, Range("m", 0.0, 100.0, lo_open=True), "the largest distance of concern"
    )
    d_0: float = setting(
        0.1, Range("m", 0.0, 100.0, lo_open=True), "the potential's offset"
    )
    safety_distance: float = setting(
        0.05, Range("m", 0.0, 100.0), "d^0: the distance the scheme must keep"
    )
    period: float = setting(0.01, Range("s", 1e-4, 1.0), "the control period")
    lambda_alarm: float = setting(
        4.0, Range("s", 0.0, 100.0, lo_open=True), "the robot's horizon (51)"
    )
    mu_alarm: float = setting(
        4.0, Range("s", 0.0, 100.0, lo_open=True), "the obstacle's horizon (51)"
    )
    alarm_mode: str = setting(
        "paper",
        Choice(ALARM_MODES),
        "the paper's swept regions (46)-(51), or reached at the same time",
    )
    alarm_method: str = setting(
        "closed_form",
        Choice(ALARM_METHODS),
        "the alarm's fast path, or the paper's LPs and the distance QP",
    )
    derivatives: str = setting(
        "exact",
        Choice(DERIVATIVES),
        "the distance's derivatives from the witness points, or central differences",
    )
    saturation: str = setting(
        "near_edge",
        Choice(SATURATION_MODES),
        "how the input is saturated to the band (near_edge, the paper's rule, or "
        "near_edge within what friction delivers)",
    )
    saturation_margin: float = setting(
        0.05, Range("m/s", 0.0, 10.0), "near_edge: the margin below the band's edge"
    )
    resume: str = setting(
        "nominal",
        Choice(RESUME_MODES),
        "after an alarm: track the original plan (the paper) or the plan "
        "shifted in time",
    )
    # The cbf_filter baseline's higher-order barrier rates (control.baselines).
    cbf_alpha_1: float = setting(
        1.0, Range("1/s", 0.0, 1e3, lo_open=True), "cbf_filter: alpha_1"
    )
    cbf_alpha_2: float = setting(
        1.0, Range("1/s", 0.0, 1e3, lo_open=True), "cbf_filter: alpha_2"
    )
    # Wheel-force allocation (81)-(82) and wheel kinematics, logged only.
    allocation_period: float | None = setting(
        None,
        Range("s", 1e-4, 10.0),
        "the allocation's period, a multiple of period (null: period)",
    )
    allocation_formulation: str = setting(
        "socp",
        Choice(FORMULATIONS + ("none",)),
        "the wheel-force allocation: the convex surrogate, the NLP, or none",
    )
    allocation_solver: str | None = setting(
        None,
        Text(32),
        "socp: clarabel; nlp: snopt or ipopt (null: the formulation's default)",
    )
    # When the allocation of control tick k runs: "with_tick" (at the next
    # control tick, from the held sample k: no extra integrator steps, the
    # trajectory is the one without allocation; at the control rate only, a
    # slower allocation ticks as "after_tick") or "after_tick" (half a
    # control period after tick k: every tick splits an integrator step).
    allocation_timing: str = setting(
        "with_tick",
        Choice(ALLOCATION_TIMINGS),
        "when tick k's allocation runs: at the next tick, or half a period after",
    )


@dataclass
class StPlannerConfig:
    """The s-t speed planner (controller `st_planner`); see
    `pfs_drake.control.st_planner.StPlannerParams` for each option. The
    planner checks the combinations (horizon a multiple of dt_plan, odd
    num_accelerations)."""

    horizon: float = setting(
        8.0, Range("s", 0.0, 60.0, lo_open=True), "the planning horizon"
    )
    dt_plan: float = setting(0.1, Range("s", 0.01, 1.0), "the DP's layer duration")
    replan_period: float = setting(
        0.1, Range("s", 1e-3, 10.0), "the time between replans"
    )
    ds: float = setting(0.1, Range("m", 1e-3, 10.0), "the DP's arc-length cell")
    dv: float = setting(0.15, Range("m/s", 1e-3, 10.0), "the DP's speed cell")
    dp_substeps: int = setting(2, Range("", 1, 100), "collision checks per DP layer")
    num_accelerations: int = setting(
        7, Range("", 3, 101), "the DP's accelerations per layer (odd)"
    )
    clearance: float | None = setting(
        None,
        Range("m", 0.0, 100.0),
        "the clearance kept from the occupancy (null: controller.safety_distance)",
    )
    k_sigma: float = setting(
        2.0, Range("", 0.0, 100.0), "the occupancy's inflation in estimate sigmas"
    )
    inflation_max: float = setting(
        0.5, Range("m", 0.0, 100.0, lo_open=True), "the largest inflation"
    )
    w_time: float = setting(1.0, Range("", 0.0, 1e6, lo_open=True), "cost of time")
    w_nominal: float = setting(
        1.0, Range("1/m", 0.0, 1e6), "cost of leaving the nominal plan"
    )
    w_acc: float = setting(0.05, Range("s^3/m^2", 0.0, 1e6), "cost of acceleration")
    w_jerk: float = setting(0.002, Range("s^5/m^2", 0.0, 1e6), "cost of jerk")
    w_keep: float = setting(
        2.0, Range("1/s", 0.0, 1e6), "cost of changing the previous plan"
    )
    resume_speed_tol: float = setting(
        0.1,
        Range("m/s", 0.0, 10.0, lo_open=True),
        "the speed error below which the nominal plan is resumed",
    )
    qp_jerk_max: float = setting(
        30.0, Range("m/s^3", 0.0, 1e6, lo_open=True), "the QP's jerk bound"
    )
    qp_solver: str = setting(
        "clarabel", Choice(("clarabel", "osqp")), "the smoothing QP's solver"
    )


@dataclass
class SimulatorConfig:
    """Drake Simulator settings and end conditions."""

    integrator: str = setting(
        "runge_kutta3",
        Text(64),
        "one of Drake's GetIntegrationSchemes() (checked against them)",
    )
    accuracy: float = setting(
        1e-6,
        Range("", 0.0, 1.0, lo_open=True, hi_open=True),
        "the error-controlled integrator's accuracy",
    )
    # Steps end at every control tick anyway (see the case-study YAML).
    max_step: float = setting(
        0.1, Range("s", 0.0, 1.0, lo_open=True), "the largest integrator step"
    )
    time_limit: float = setting(30.0, TIME, "the simulated time at most")
    arrival_tolerance_s: float = setting(
        0.02, Range("m", 0.0, 1.0, lo_open=True), "arrived: |s - s_f| below this"
    )
    arrival_tolerance_v: float = setting(
        0.02, Range("m/s", 0.0, 1.0, lo_open=True), "arrived: |v| below this"
    )


@dataclass
class Scenario:
    """One complete experiment."""

    name: str = setting("scenario", Text(200), "the scenario's name")
    description: str = setting("", Text(10_000), "free text")
    path: PathConfig = setting(PathConfig, None, "the path")
    robot: RobotConfig = setting(RobotConfig, None, "the robot")
    plan: PlanConfig = setting(PlanConfig, None, "the off-line plan")
    obstacles: list[ObstacleConfig] = setting(
        list, Size(0, 64, "obstacles"), "the moving obstacles"
    )
    sensor: SensorConfig = setting(SensorConfig, None, "the obstacle sensor")
    controller: ControllerConfig = setting(
        ControllerConfig, None, "the controller and the control loop"
    )
    st_planner: StPlannerConfig = setting(
        StPlannerConfig, None, "the s-t planner (controller st_planner)"
    )
    simulator: SimulatorConfig = setting(SimulatorConfig, None, "the simulation")
    # The seed of every random source of the diagram (sensor noise and drops),
    # applied with Diagram.SetRandomContext; None: `sensor.seed` (its old name).
    random_seed: int | None = setting(
        None, SEED, "the seed of every random source (null: sensor.seed)"
    )


def effective_random_seed(scenario: Scenario) -> int:
    """The seed of the run's `SetRandomContext`: `random_seed`, or the older
    `sensor.seed` when `random_seed` is not given."""
    if scenario.random_seed is not None:
        return int(scenario.random_seed)
    return int(scenario.sensor.seed)


def load_scenario(filename: str) -> Scenario:
    """Load and check a scenario YAML file, before any work is done.

    Order: the file itself (`scenario_yaml.read_document`: exists, is a file,
    size, UTF-8, nesting, alias expansion, duplicate keys), the document
    against the schema (`envelope.check_document`: unknown or `_` keys, wrong
    types, quoted numbers, with full dotted paths), the typed loader, then
    `check_scenario` (every value inside its declared envelope, the fields'
    consistency, the resource budget, and everything that can be built
    cheaply).

    Raises:
        ScenarioError with one line that names the file and the field.
    """
    return load_typed_document(filename, Scenario, check_scenario)


def load_typed_document(filename: str, schema, check):
    """Read `filename` as a `schema` dataclass and run `check` on it, each
    failure a ScenarioError of one line naming the file and the field.

    The steps of `load_scenario`, shared with the other typed documents
    (campaign specs): `scenario_yaml.read_document`, `envelope.check_document`,
    Drake's typed loader (defaults from `schema()`), then `check(value)`, whose
    ValueError becomes a ScenarioError."""
    try:
        raw = read_document(filename)
    except ScenarioFileError as e:
        raise ScenarioError(str(e)) from None
    if not isinstance(raw, dict):
        raise ScenarioError(f"{filename}: the top level must be a mapping of keys")
    try:
        data = check_document(schema, raw)
    except FieldError as e:
        raise ScenarioError(f"{filename}: {e}") from None
    try:
        # The checked, normalised data (plain types only) goes through
        # Drake's typed loader, which fills in the defaults.
        value = yaml_load_typed(
            schema=schema, data=yaml.safe_dump(data), defaults=schema()
        )
    except (RuntimeError, ValueError, TypeError) as e:
        message = " ".join(str(e).split())
        raise ScenarioError(f"{filename}: {message}") from None
    try:
        check(value)
    except ValueError as e:
        raise ScenarioError(f"{filename}: {e}") from None
    return value


# The resource budget, checked before any work (see `check_budget`). The case
# study uses 3,000 ticks, 6,000 obstacle-ticks, 1,200 sensor events and 1,000
# grid points; a 12 s simulation of it takes ~2 s.
MAX_TICKS = 100_000
MAX_OBSTACLE_TICKS = 500_000
MAX_SENSOR_EVENTS = 200_000
MAX_GRID_OBSTACLES = 2_000_000
# The path is resampled every 5 mm (model.path): 1 km is 200,000 samples.
MAX_PATH_LENGTH = 1000.0  # [m], along the waypoint polyline
MIN_PATH_LENGTH = 0.1  # [m]
# Waypoints closer than this bend the quintic spline into loops that lengthen
# the path (1e-6 m apart: 14.60 m became 15.26 m).
MIN_WAYPOINT_SPACING = 0.01  # [m]
# A grid terrain steeper than this between neighbouring nodes (63 degrees).
MAX_GRID_SLOPE = 2.0
# A time limit shorter than the plan is a truncated run (tests and quick looks
# use them); shorter than a tenth of it is a unit or typing mistake.
MIN_TIME_LIMIT_FRACTION = 0.1
# A turn tighter than a 2 cm radius is a cusp of the spline (waypoints that
# double back), not a path a robot follows; the case study's sharpest is 5.5 m.
MAX_CURVATURE = 50.0  # [1/m]
# U/m above 10 g is not a mobile robot: a unit mistake in the mass or forces.
MAX_ACCELERATION = 100.0  # [m/s^2]


# Drake's schemes that cannot run the PFS diagram (`ResetIntegratorFromFlags`
# accepts them; the simulation would fail once built).
UNUSABLE_INTEGRATORS = {
    "cenic": "it needs a MultibodyPlant subsystem named 'plant'",
}
# A max_step this much below the time limit is a unit or typing mistake (1e-9 s
# took hours: every step ends at the latest after max_step).
MAX_INTEGRATOR_STEPS = 1_000_000


def check_budget(scenario: Scenario) -> None:
    """ValueError, naming the fields to change, if the run would exceed the
    resource budget (control ticks, obstacle-ticks, sensor events, grid
    points x obstacles)."""
    sim, c = scenario.simulator, scenario.controller
    n_obs = len(scenario.obstacles)
    ticks = sim.time_limit / c.period
    items = [
        (
            ticks,
            MAX_TICKS,
            "control ticks (simulator.time_limit / controller.period)",
            "raise controller.period or lower simulator.time_limit",
        ),
        (
            ticks * max(n_obs, 1),
            MAX_OBSTACLE_TICKS,
            "obstacle-ticks (simulator.time_limit / controller.period x "
            "the number of obstacles)",
            "use fewer obstacles, raise controller.period or lower "
            "simulator.time_limit",
        ),
        (
            sim.time_limit * scenario.sensor.rate_hz * max(n_obs, 1),
            MAX_SENSOR_EVENTS,
            "sensor events (simulator.time_limit x sensor.rate_hz x the "
            "number of obstacles)",
            "lower sensor.rate_hz or simulator.time_limit, or use fewer obstacles",
        ),
        (
            sim.time_limit / sim.max_step,
            MAX_INTEGRATOR_STEPS,
            "integrator steps at least (simulator.time_limit / simulator.max_step)",
            "raise simulator.max_step (the control ticks end steps anyway) or "
            "lower simulator.time_limit",
        ),
        (
            scenario.plan.grid_points * max(n_obs, 1),
            MAX_GRID_OBSTACLES,
            "grid points x obstacles (plan.grid_points x the number of obstacles)",
            "lower plan.grid_points or use fewer obstacles",
        ),
    ]
    for value, limit, what, fix in items:
        if value > limit:
            raise ValueError(
                f"resource budget: {value:.4g} {what}, more than {limit}: {fix}"
            )


# Above this many obstacle-ticks a run is legal but slow (the case study's
# 1,200 ticks with one obstacle take ~2 s; 50 obstacles over 3,000 ticks ~75 s).
SLOW_OBSTACLE_TICKS = 50_000


def budget_note(scenario: Scenario) -> str | None:
    """A one-line note when a run within the budget will still be slow."""
    ticks = scenario.simulator.time_limit / scenario.controller.period
    work = ticks * len(scenario.obstacles)
    if work <= SLOW_OBSTACLE_TICKS:
        return None
    return (
        f"note: {len(scenario.obstacles)} obstacles x {ticks:.0f} control ticks = "
        f"{work:.0f} obstacle-ticks: a slow run (the case study has 3,000); "
        "fewer obstacles or a shorter simulator.time_limit run faster"
    )


def _check_path_shape(config: PathConfig) -> None:
    """The waypoint polyline's length and spacing, and the grid terrain's
    slopes, before the (length-proportional) path construction."""
    points = np.asarray(config.waypoints, dtype=float)
    gaps = np.linalg.norm(np.diff(points, axis=0), axis=1)
    for i, gap in enumerate(gaps):
        if gap == 0.0:
            raise ValueError(
                f"path.waypoints[{i + 1}] repeats path.waypoints[{i}] (repeated "
                "waypoint)"
            )
        if gap < MIN_WAYPOINT_SPACING:
            raise ValueError(
                f"path.waypoints[{i + 1}]: {gap:.3g} m from path.waypoints[{i}], "
                f"closer than {MIN_WAYPOINT_SPACING:g} m"
            )
    length = float(gaps.sum())
    if not MIN_PATH_LENGTH <= length <= MAX_PATH_LENGTH:
        raise ValueError(
            f"path.waypoints: the polyline through them is {length:.4g} m long, "
            f"outside [{MIN_PATH_LENGTH:g}, {MAX_PATH_LENGTH:g}] m"
        )
    terrain = config.terrain
    if terrain.type == "grid" and terrain.grid_z:
        x, y = np.asarray(terrain.grid_x, float), np.asarray(terrain.grid_y, float)
        try:
            z = np.asarray(terrain.grid_z, dtype=float)
        except ValueError:
            raise ValueError(
                "path.terrain.grid_z must be a rectangular table"
            ) from None
        if z.shape == (len(x), len(y)) and len(x) > 1 and len(y) > 1:
            with np.errstate(divide="ignore", invalid="ignore"):
                sx = np.abs(np.diff(z, axis=0) / np.diff(x)[:, None])
                sy = np.abs(np.diff(z, axis=1) / np.diff(y)[None, :])
            steepest = float(np.nanmax([sx.max(), sy.max()]))
            if not steepest <= MAX_GRID_SLOPE:
                raise ValueError(
                    f"path.terrain.grid_z: a slope of {steepest:.3g} between "
                    f"neighbouring nodes, steeper than {MAX_GRID_SLOPE:g}"
                )


def _check_path_curvature(path: Path, config: PathConfig) -> None:
    """No cusp: |curvature| <= MAX_CURVATURE, sampled every 5 mm (the path's
    own resampling step) or finer; names the waypoint nearest the worst turn."""
    n = int(min(200_001, max(2001, path.length / 0.005)))
    s = np.linspace(0.0, path.length, n)
    kappa = np.abs(path.curvature(s))
    i = int(np.argmax(kappa))
    if not kappa[i] <= MAX_CURVATURE:
        xy = path.position(s[i])[:2]
        points = np.asarray(config.waypoints, dtype=float)
        k = int(np.argmin(np.linalg.norm(points - xy, axis=1)))
        raise ValueError(
            f"path.waypoints[{k}]: the path turns with curvature {kappa[i]:.3g} 1/m "
            f"at s = {s[i]:.3f} m, near this waypoint (a cusp: the waypoints "
            f"double back); at most {MAX_CURVATURE:g} 1/m"
        )


def _check_consistency(scenario: Scenario) -> None:
    """Relations between fields (each message names both)."""
    sim, c, plan = scenario.simulator, scenario.controller, scenario.plan
    if c.period > sim.time_limit:
        raise ValueError(
            f"controller.period = {c.period:g} s is longer than "
            f"simulator.time_limit = {sim.time_limit:g} s"
        )
    if c.allocation_period is not None and c.allocation_period > sim.time_limit:
        raise ValueError(
            f"controller.allocation_period = {c.allocation_period:g} s is longer "
            f"than simulator.time_limit = {sim.time_limit:g} s"
        )
    T = plan.nominal_final_time
    if T is not None and sim.time_limit < MIN_TIME_LIMIT_FRACTION * T:
        raise ValueError(
            f"plan.nominal_final_time = {T:g} s is more than "
            f"{1 / MIN_TIME_LIMIT_FRACTION:g} times simulator.time_limit = "
            f"{sim.time_limit:g} s: the run would stop before a tenth of the plan"
        )
    for name in ("v_start", "v_goal"):
        v = getattr(plan, name)
        if v > scenario.robot.top_speed:
            raise ValueError(
                f"plan.{name} = {v:g} m/s is above robot.top_speed = "
                f"{scenario.robot.top_speed:g} m/s"
            )
    for key in ("dropouts", "stalls"):
        for i, (t0, t1) in enumerate(getattr(scenario.sensor, key)):
            if not t0 < t1:
                raise ValueError(
                    f"sensor.{key}[{i}]: [{t0:g}, {t1:g}) s is empty (start >= end)"
                )
    first = 1.0 / scenario.sensor.rate_hz
    for i, (t0, _) in enumerate(scenario.sensor.stalls):
        if t0 < first:
            raise ValueError(
                f"sensor.stalls[{i}]: starts at {t0:g} s, before the first sample "
                f"after t = 0 ({first:g} s): a stall repeats an earlier sample"
            )
    if scenario.sensor.outlier_rate_hz > scenario.sensor.rate_hz:
        raise ValueError(
            f"sensor.outlier_rate_hz = {scenario.sensor.outlier_rate_hz:g} 1/s is "
            f"above sensor.rate_hz = {scenario.sensor.rate_hz:g} Hz (at most one "
            "outlier per sample)"
        )


def _check_robot_plausible(robot: Robot) -> None:
    """The actuator forces over the mass: a path acceleration a mobile robot has."""
    accel = max(robot.U1, robot.U2) / robot.mass
    if not accel <= MAX_ACCELERATION:
        raise ValueError(
            f"robot.mass: {robot.mass:g} kg with robot.U1 = {robot.U1:g} N and "
            f"robot.U2 = {robot.U2:g} N gives accelerations up to {accel:.3g} "
            f"m/s^2, more than {MAX_ACCELERATION:g} m/s^2"
        )


def _check_start_clear(scenario: Scenario, path: Path, robot: Robot) -> None:
    """No obstacle overlaps the robot's footprint at the start pose at t = 0."""
    start = robot.footprint_polygon.posed(
        float(path.theta(0.0)), path.position(0.0)[:2]
    )
    for j, o in enumerate(scenario.obstacles):
        polygon = build_obstacle_polygon(o, f"obstacles[{j}]").posed(o.yaw, o.position)
        if polygon_distance(start, polygon).signed_distance <= 0.0:
            raise ValueError(
                f"obstacles[{j}].position: the obstacle at ({o.position[0]:g}, "
                f"{o.position[1]:g}) m overlaps the robot at its start pose at t = 0"
            )


def check_scenario(scenario: Scenario) -> None:
    """Check a loaded `Scenario` before any work; ValueError naming the field.

    Every value against its declared envelope (`pfs_drake.envelope`), the
    relations between fields, the resource budget, and everything that can
    be built cheaply (path, robot, gains, obstacles), so bad values fail
    here rather than deep inside a solver.
    """
    if scenario.random_seed is not None and scenario.sensor.seed not in (
        0,
        scenario.random_seed,
    ):
        raise ValueError(
            f"random_seed = {scenario.random_seed} and sensor.seed = "
            f"{scenario.sensor.seed} disagree: sensor.seed is the old name of the "
            "top-level random_seed; set only random_seed"
        )
    check_values(scenario)
    _check_consistency(scenario)
    check_budget(scenario)
    _check_path_shape(scenario.path)
    path = build_path(scenario.path)
    _check_path_curvature(path, scenario.path)
    robot = build_robot(scenario.robot)
    _check_robot_plausible(robot)
    build_st_planner_params(scenario.st_planner)
    gains = build_gains(scenario.controller)
    build_alarm_params(scenario.controller)
    check_c_bound(path, robot, gains)
    c = scenario.controller
    _check_allocation(c)
    sim = scenario.simulator
    schemes = [s for s in GetIntegrationSchemes() if s not in UNUSABLE_INTEGRATORS]
    if sim.integrator in UNUSABLE_INTEGRATORS:
        raise ValueError(
            f"simulator.integrator {sim.integrator!r} cannot integrate this diagram "
            f"({UNUSABLE_INTEGRATORS[sim.integrator]}); one of {schemes}"
        )
    if sim.integrator not in schemes:
        raise ValueError(
            f"simulator.integrator must be one of {schemes}, got {sim.integrator!r}"
        )
    build_sensor_params(scenario.sensor)
    _check_start_clear(scenario, path, robot)
    for j, obstacle in enumerate(scenario.obstacles):
        build_obstacle_polygon(obstacle, f"obstacles[{j}]")
        changes = obstacle.acceleration_change_time is not None
        if changes != bool(obstacle.acceleration_after):
            raise ValueError(
                f"obstacles[{j}].acceleration_after and "
                f"obstacles[{j}].acceleration_change_time go together: set both "
                "or neither"
            )
        if changes and len(obstacle.acceleration_after) != 2:
            raise ValueError(
                f"obstacles[{j}].acceleration_after must be [ax, ay] in m/s^2, got "
                f"{obstacle.acceleration_after}"
            )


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
    """The true `ObstacleMotion` of an `ObstacleConfig`."""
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


def _check_allocation(c: ControllerConfig) -> None:
    """The allocation fields of the controller section (ValueError names the field)."""
    if c.allocation_formulation not in FORMULATIONS + ("none",):
        raise ValueError(
            f"controller.allocation_formulation must be one of "
            f"{FORMULATIONS + ('none',)}, got {c.allocation_formulation!r}"
        )
    if c.allocation_timing not in ALLOCATION_TIMINGS:
        raise ValueError(
            f"controller.allocation_timing must be one of {list(ALLOCATION_TIMINGS)}, "
            f"got {c.allocation_timing!r}"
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


def build_st_planner_params(config: StPlannerConfig):
    """The `StPlannerParams` of a `StPlannerConfig` (ValueError names the field)."""
    from pfs_drake.control.st_planner import StPlannerParams

    return StPlannerParams(**asdict(config))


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
