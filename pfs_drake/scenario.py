"""Scenario files: loaded, checked and built (the whole experiment).

The sections are the dataclasses of `pfs_drake.config` (re-exported here),
each field declared once with its envelope. A scenario holds the path, the
robot, the planning options and the obstacles.
`load_scenario` checks it completely before any work and raises one
`ScenarioError` naming the file and the field: the file and its YAML
(`pfs_drake.scenario_yaml`), the schema and each field's declared envelope
(type, unit, range: `pfs_drake.envelope`), the relations between fields, a
resource budget (`check_budget`) and everything that can be built cheaply.
The checked document is then typed by `pydrake.common.yaml.yaml_load_typed`.
"""

import os

import numpy as np
from pydrake.common.yaml import yaml_dump_typed
from pydrake.systems.analysis import GetIntegrationSchemes

from pfs_drake.build import (  # noqa: F401 (the builders, re-exported)
    BuiltScenario,
    allocation_period,
    build_alarm_params,
    build_estimator_params,
    build_gains,
    build_obstacle_motion,
    build_obstacle_polygon,
    build_obstacles,
    build_path,
    build_robot,
    build_scenario,
    build_sensor_params,
    build_st_planner_params,
    build_terrain,
    plan_offline,
)
from pfs_drake.config import (  # noqa: F401 (the sections, re-exported)
    ControllerConfig,
    ObstacleConfig,
    PathConfig,
    PlanConfig,
    RobotConfig,
    Scenario,
    ScenarioError,
    SensorConfig,
    SimulatorConfig,
    StPlannerConfig,
    TerrainConfig,
    WheelConfig,
    effective_random_seed,
)
from pfs_drake.control.allocation import DEFAULT_SOLVER, SOLVERS
from pfs_drake.control.controller import check_c_bound
from pfs_drake.declarations import default_of
from pfs_drake.documents import load_typed_document
from pfs_drake.envelope import check_values
from pfs_drake.model.multibody import chassis_inertial, check_multibody_terrain
from pfs_drake.model.obstacle import TrajectorySampleError, check_trajectory_samples
from pfs_drake.model.path import Path
from pfs_drake.model.robot import Robot
from pfs_drake.prediction.distance import polygon_distance
from pfs_drake.scenario_yaml import (
    MAX_FILE_BYTES,
    ScenarioFileError,
    check_shape,
)
from pfs_drake.trajectory_csv import read_trajectory_csv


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
    base = os.path.dirname(os.path.abspath(filename))

    def check(scenario: Scenario) -> None:
        inlined = resolve_trajectory_files(scenario, base)
        if scenario.source is not None and scenario.source.file:
            # Absolute, so that the run folder's scenario.yaml names it too.
            file = os.path.expanduser(scenario.source.file)
            scenario.source.file = os.path.normpath(os.path.join(base, file))
        check_scenario(scenario)
        if inlined:
            _check_rerunnable(scenario)

    return load_typed_document(filename, Scenario, check, require=True)


def resolve_trajectory_files(scenario: Scenario, base_dir: str) -> bool:
    """Read every `obstacles[j].trajectory_file` (a path relative to
    `base_dir`, the scenario file's folder, or absolute) into
    `obstacles[j].trajectory`, and set `trajectory_file` to None; returns
    whether any file was read. ValueError names the field and the file.

    Why inline: the effective scenario a run writes (`outputs.write_scenario`,
    `scenario.yaml` in the run folder) then holds the samples themselves, so
    the run folder reruns on its own (moved, the CSV edited or deleted)
    and gives the same log.csv: YAML keeps every float exactly."""
    read = False
    for j, o in enumerate(scenario.obstacles):
        if o.trajectory_file is None:
            continue
        where = f"obstacles[{j}].trajectory_file"
        if o.trajectory:
            raise ValueError(
                f"{where} and obstacles[{j}].trajectory both give the samples: keep one"
            )
        path = os.path.join(base_dir, os.path.expanduser(o.trajectory_file))
        try:
            samples, lines = read_trajectory_csv(path)
        except ScenarioFileError as e:
            raise ValueError(f"{where}: {e}") from None
        try:
            check_trajectory_samples(samples)
        except TrajectorySampleError as e:
            at = "" if e.row is None else f" line {lines[e.row]}"
            raise ValueError(f"{where}: {path}{at}: {e.detail}") from None
        o.trajectory, o.trajectory_file = samples, None
        read = True
    return read


def _check_rerunnable(scenario: Scenario) -> None:
    """The effective scenario with its inlined trajectories must load again
    from a run folder: within the scenario reader's size and node limits."""
    text = yaml_dump_typed(scenario)
    where = "obstacles[].trajectory_file"
    if len(text.encode("utf-8")) > MAX_FILE_BYTES:
        raise ValueError(
            f"{where}: with the samples inlined the scenario is "
            f"{len(text.encode('utf-8'))} bytes, more than the {MAX_FILE_BYTES} a "
            "run folder's scenario.yaml may have: use fewer samples"
        )
    try:
        check_shape(text, "the scenario with its trajectories inlined")
    except ScenarioFileError as e:
        raise ValueError(f"{where}: {e}: use fewer samples") from None


# The resource budget, checked before any work (see `check_budget`). The case
# study uses 3,000 ticks, 6,000 obstacle-ticks, 1,200 sensor events and 1,000
# grid points; a 12 s simulation of it takes ~2 s.
MAX_TICKS = 100_000
MAX_OBSTACLE_TICKS = 500_000
MAX_SENSOR_EVENTS = 200_000
MAX_GRID_OBSTACLES = 2_000_000
# Trajectory samples over all obstacles: they are inlined into the run
# folder's scenario.yaml (~70 bytes and 5 YAML nodes each; the reader takes
# 1 MB and 100,000 nodes), and each costs a Hermite segment: 10,000 are
# ~700 kB, 50,000 nodes.
MAX_SCENARIO_TRAJECTORY_SAMPLES = 10_000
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
            sim.time_limit / sim.max_step_size,
            MAX_INTEGRATOR_STEPS,
            "integrator steps at least (simulator.time_limit / "
            "simulator.max_step_size)",
            "raise simulator.max_step_size (the control ticks end steps anyway) or "
            "lower simulator.time_limit",
        ),
        (
            scenario.plan.grid_points * max(n_obs, 1),
            MAX_GRID_OBSTACLES,
            "grid points x obstacles (plan.grid_points x the number of obstacles)",
            "lower plan.grid_points or use fewer obstacles",
        ),
    ]
    samples = sum(len(o.trajectory) for o in scenario.obstacles)
    items.append(
        (
            samples,
            MAX_SCENARIO_TRAJECTORY_SAMPLES,
            "trajectory samples (obstacles[].trajectory, over all obstacles)",
            "resample the recorded trajectories more coarsely or use fewer obstacles",
        )
    )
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
        motion = build_obstacle_motion(o)
        if not motion.present_at(0.0):
            continue
        x, y, yaw = motion.pose_at(0.0)
        polygon = build_obstacle_polygon(o, f"obstacles[{j}]").posed(yaw, [x, y])
        if polygon_distance(start, polygon).signed_distance <= 0.0:
            field = "trajectory" if o.trajectory else "position"
            raise ValueError(
                f"obstacles[{j}].{field}: the obstacle at ({x:g}, {y:g}) m "
                "overlaps the robot at its start pose at t = 0"
            )


# The fields of the constant-acceleration motion (ObstacleConfig): a
# trajectory obstacle leaves them at their defaults.
CONSTANT_ACCELERATION_FIELDS = (
    "position",
    "velocity",
    "acceleration",
    "yaw",
    "yaw_rate",
    "acceleration_change_time",
    "acceleration_after",
)


def _check_obstacle_motion(j: int, o: ObstacleConfig) -> None:
    """Exactly one of the constant-acceleration fields, `trajectory` and
    `trajectory_file` describes obstacle j's motion; the samples are sound."""
    where = f"obstacles[{j}]"
    if o.trajectory_file is not None:
        raise ValueError(
            f"{where}.trajectory_file: not read (load_scenario reads it relative "
            "to the scenario file; resolve_trajectory_files for a scenario "
            "built in code)"
        )
    if not o.trajectory:
        changes = o.acceleration_change_time is not None
        if changes != bool(o.acceleration_after):
            raise ValueError(
                f"{where}.acceleration_after and {where}.acceleration_change_time "
                "go together: set both or neither"
            )
        if changes and len(o.acceleration_after) != 2:
            raise ValueError(
                f"{where}.acceleration_after must be [ax, ay] in m/s^2, got "
                f"{o.acceleration_after}"
            )
        if o.trajectory_interpolation != default_of(
            ObstacleConfig, "trajectory_interpolation"
        ):
            raise ValueError(
                f"{where}.trajectory_interpolation: set, but the obstacle has no "
                "trajectory (it moves with constant acceleration)"
            )
        return
    for name in CONSTANT_ACCELERATION_FIELDS:
        if getattr(o, name) != default_of(ObstacleConfig, name):
            raise ValueError(
                f"{where}.{name}: a trajectory obstacle follows its samples "
                f"({where}.trajectory); remove {name} (constant-acceleration "
                "motion)"
            )
    try:
        check_trajectory_samples(o.trajectory)
    except TrajectorySampleError as e:
        at = "" if e.row is None else f"[{e.row}]"
        raise ValueError(f"{where}.trajectory{at}: {e.detail}") from None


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
    if scenario.plant is not None and scenario.plant.model == "multibody":
        check_multibody_terrain(scenario.path.terrain.type)
        # The drive's torques are held for a control period and the plant
        # advances in steps of its own: a step longer than the period would
        # hold the body's state over several ticks (the controller would
        # decide twice on the same measurement and the drive's commands of
        # the ticks in between would never act).
        if scenario.plant.time_step > scenario.controller.period:
            raise ValueError(
                f"plant.time_step = {scenario.plant.time_step:g} s exceeds "
                f"controller.period = {scenario.controller.period:g} s: the "
                "multibody plant must step at least once per control tick"
            )
        chassis_inertial(robot, scenario.plant.wheel_mass)
    build_st_planner_params(
        scenario.st_planner,
        scenario.estimator.model,
        scenario.estimator.initial_velocity_sigma,
        build_estimator_params(scenario.sensor, scenario.estimator),
    )
    gains = build_gains(scenario.controller)
    build_alarm_params(scenario.controller)
    check_c_bound(path, robot, gains)
    c = scenario.controller
    _check_allocation(c)
    sim = scenario.simulator
    schemes = [s for s in GetIntegrationSchemes() if s not in UNUSABLE_INTEGRATORS]
    if sim.integration_scheme in UNUSABLE_INTEGRATORS:
        raise ValueError(
            f"simulator.integration_scheme {sim.integration_scheme!r} cannot "
            "integrate this diagram "
            f"({UNUSABLE_INTEGRATORS[sim.integration_scheme]}); one of {schemes}"
        )
    if sim.integration_scheme not in schemes:
        raise ValueError(
            f"simulator.integration_scheme must be one of {schemes}, got "
            f"{sim.integration_scheme!r}"
        )
    if sim.publish_every_time_step:
        raise ValueError(
            "simulator.publish_every_time_step: true would add a row to every log "
            "at every integrator step (the logs hold one row per control tick); "
            "leave it false"
        )
    build_sensor_params(scenario.sensor)
    for j, obstacle in enumerate(scenario.obstacles):
        build_obstacle_polygon(obstacle, f"obstacles[{j}]")
        _check_obstacle_motion(j, obstacle)
    _check_start_clear(scenario, path, robot)


def _check_allocation(c: ControllerConfig) -> None:
    """The relations of the allocation fields of the controller section
    (ValueError names the field); their values are declared."""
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
