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
from dataclasses import asdict, dataclass, field

import numpy as np
import yaml
from pydrake.common.yaml import yaml_load_typed
from pydrake.systems.analysis import GetIntegrationSchemes

from pfs_drake.control.allocation import (
    ALLOCATION_TIMINGS,
    DEFAULT_SOLVER,
    FORMULATIONS,
    SOLVERS,
)
from pfs_drake.control.controller import PfsGains, check_c_bound
from pfs_drake.envelope import FieldError, check_document, check_values
from pfs_drake.estimation.estimator import SensorParams
from pfs_drake.model.geometry import ConvexPolygon
from pfs_drake.model.obstacle import ObstacleMotion
from pfs_drake.model.path import FlatTerrain, GridTerrain, Path, PlaneTerrain, Terrain
from pfs_drake.model.robot import Robot, Wheel
from pfs_drake.offline.skid import SKID_SOLVERS
from pfs_drake.prediction.classifier import AlarmParams
from pfs_drake.prediction.distance import polygon_distance
from pfs_drake.scenario_yaml import ScenarioFileError, read_document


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
    """The robot (docs/equations.md section 2)."""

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
    # "clarabel" | "scs": one program per grid point; "active_set": Clarabel
    # at every 16th point, the programs' KKT conditions elsewhere (same v_skid
    # to the programs' tolerance, pfs_drake/offline/skid_active_set.py).
    skid_solver: str = "clarabel"
    skid_sdd_free: bool = False  # True: TOPP max-velocity curve
    v_max_mode: str = "controllable"  # "controllable" | "paper"
    # Force limits the band's edges are built with: "actuator" (U1, U2: the
    # paper) or "friction" (what friction cones and wheel actuators deliver
    # at each (s, v)); the s-t planner uses the same limits.
    band_limits: str = "actuator"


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
    # Model-mismatch fault: at this time [s] the acceleration becomes
    # `acceleration_after` [m/s^2] (the estimator assumes it constant).
    acceleration_change_time: float | None = None
    acceleration_after: list[float] = field(default_factory=list)


@dataclass
class SensorConfig:
    """Obstacle sensor (docs/equations.md [choice]: the paper gives no sensor model)."""

    rate_hz: float = 20.0  # sampling rate [Hz]
    sigma_xy: float = 0.02  # position noise std [m]
    sigma_yaw: float = 0.02  # yaw noise std [rad]
    seed: int = 0  # noise seed
    dropouts: list[list[float]] = field(default_factory=list)  # [t_start, t_end) [s]
    drop_probability: float = 0.0
    # Faults: random outliers (mean rate [1/s], size in noise sigmas) and
    # stalls (intervals [t_start, t_end) [s] repeating the last sample).
    outlier_rate_hz: float = 0.0
    outlier_sigmas: float = 10.0
    stalls: list[list[float]] = field(default_factory=list)


@dataclass
class ControllerConfig:
    """PFS gains (docs/equations.md 3.2-3.3) and the control loop."""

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
    # The cbf_filter baseline's higher-order barrier rates alpha_1, alpha_2 [1/s].
    cbf_alpha_1: float = 1.0
    cbf_alpha_2: float = 1.0
    # Wheel-force allocation (81)-(82) and wheel kinematics, logged only (no feedback).
    allocation_period: float | None = None  # [s], a multiple of period; None: period
    allocation_formulation: str = "socp"  # "socp" | "nlp" | "none" (no allocation)
    allocation_solver: str | None = None  # socp: "clarabel"; nlp: "snopt" | "ipopt"
    # When the allocation of control tick k runs: "with_tick" (at the next
    # control tick, from the held sample k: no extra integrator steps, the
    # trajectory is the one without allocation; at the control rate only, a
    # slower allocation ticks as "after_tick") or "after_tick" (half a
    # control period after tick k: every tick splits an integrator step).
    allocation_timing: str = "with_tick"


@dataclass
class StPlannerConfig:
    """The s-t speed planner (controller `st_planner`); see
    `pfs_drake.control.st_planner.StPlannerParams` for each option."""

    horizon: float = 8.0  # [s]
    dt_plan: float = 0.1  # [s]
    replan_period: float = 0.1  # [s]
    ds: float = 0.1  # [m]
    dv: float = 0.15  # [m/s]
    dp_substeps: int = 2
    num_accelerations: int = 7
    clearance: float | None = None  # [m]; None: controller.safety_distance
    k_sigma: float = 2.0  # [-]
    inflation_max: float = 0.5  # [m]
    w_time: float = 1.0
    w_nominal: float = 1.0  # [1/m]
    w_acc: float = 0.05
    w_jerk: float = 0.002
    w_keep: float = 2.0  # [1/s]
    resume_speed_tol: float = 0.1  # [m/s]
    qp_jerk_max: float = 30.0  # [m/s^3]
    qp_solver: str = "clarabel"  # "clarabel" | "osqp"


@dataclass
class SimulatorConfig:
    """Drake Simulator settings and end conditions."""

    integrator: str = (
        "runge_kutta3"  # see pydrake.systems.analysis.ResetIntegratorFromFlags
    )
    accuracy: float = 1e-6
    # [s]; steps end at every control tick anyway (see the case-study YAML).
    max_step: float = 0.1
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
    st_planner: StPlannerConfig = field(default_factory=StPlannerConfig)
    simulator: SimulatorConfig = field(default_factory=SimulatorConfig)
    # The seed of every random source of the diagram (sensor noise and drops),
    # applied with Diagram.SetRandomContext; None: `sensor.seed` (its old name).
    random_seed: int | None = None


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
    if plan.skid_solver not in SKID_SOLVERS:
        names = ", ".join(repr(n) for n in SKID_SOLVERS[:-1])
        raise ValueError(
            f"plan.skid_solver must be {names} or {SKID_SOLVERS[-1]!r}, "
            f"got {plan.skid_solver!r}"
        )
    if plan.v_max_mode not in ("controllable", "paper"):
        raise ValueError(
            "plan.v_max_mode must be 'controllable' or 'paper', "
            f"got {plan.v_max_mode!r}"
        )
    if plan.band_limits not in ("actuator", "friction"):
        raise ValueError(
            "plan.band_limits must be 'actuator' or 'friction', "
            f"got {plan.band_limits!r}"
        )
    build_st_planner_params(scenario.st_planner)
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
    for name in ("cbf_alpha_1", "cbf_alpha_2"):
        if not np.isfinite(getattr(c, name)) or getattr(c, name) <= 0:
            raise ValueError(
                f"controller.{name} must be positive, got {getattr(c, name)}"
            )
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
    _check_start_clear(scenario, path, robot)
    for j, obstacle in enumerate(scenario.obstacles):
        build_obstacle_polygon(obstacle, f"obstacles[{j}]")
        for name in ("position", "velocity", "acceleration"):
            value = np.asarray(getattr(obstacle, name), dtype=float)
            if value.shape != (2,) or not np.all(np.isfinite(value)):
                raise ValueError(f"obstacles[{j}].{name} must be two finite numbers")
        for name in ("yaw", "yaw_rate"):
            if not np.isfinite(getattr(obstacle, name)):
                raise ValueError(f"obstacles[{j}].{name} must be finite")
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
            outlier_rate_hz=config.outlier_rate_hz,
            outlier_sigmas=config.outlier_sigmas,
            stalls=tuple(tuple(d) for d in config.stalls),
        )
    except ValueError as e:
        # SensorParams has one sigma per axis; the scenario has sigma_xy for both.
        message = re.sub(r"\bsigma_[xy]\b", "sigma_xy", str(e))
        raise ValueError(f"sensor.{message}") from None
