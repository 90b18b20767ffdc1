"""The scenario's sections as typed dataclasses: the configuration layer.

(No `from __future__ import annotations` here: pydrake's typed YAML loader reads
the dataclass field types at run time and needs them as real types.)

Every field is declared once (`pfs_drake.declarations.setting`): its type,
default, envelope (unit and range, choices, sizes) and doc; the checks
(`pfs_drake.envelope`) and the reference `docs/scenario.md`
(`python -m pfs_drake.app.reference_docs`) derive from these declarations.
`pfs_drake.documents.load_typed_document` reads any such schema from a
YAML file with one-line errors. This module is the bottom of the package: it imports the
declarations, the envelope checks and the YAML reader only. Loading a
scenario with every check (relations, budget, what can be built) is
`pfs_drake.scenario.load_scenario`.
"""

import math
from dataclasses import dataclass

from pydrake.systems.analysis import SimulatorConfig as DrakeSimulatorConfig

from pfs_drake.declarations import (
    ALARM_METHODS,
    ALARM_MODES,
    ALLOCATION_TIMINGS,
    ANGLE,
    BAND_LIMITS,
    CONTROLLER_NAMES,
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
    declared_envelope,
    setting,
)
from pfs_drake.estimator_config import EstimatorConfig
from pfs_drake.plant_config import PlantConfig
from pfs_drake.source_config import SourceConfig
from pfs_drake.st_planner_config import StPlannerConfig


class ScenarioError(ValueError):
    """A scenario file is missing, malformed or inconsistent."""


class ScenarioErrors(ScenarioError):
    """Several errors of one file, reported together: the text's first line
    names the file and the count, then one line per error (the command line
    prints them as they are, not joined into one line)."""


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
        list, Size(1, 32, "wheels"), "the wheels", required=True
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
    friction_utilisation: float = setting(
        1.0,
        Range("", 0.0, 1.0, lo_open=True),
        "the share of eta F_i the friction limits of band_limits friction and "
        "controller.saturation friction may use (1: up to the friction edge)",
    )


# Trajectory obstacles (model.obstacle.TrajectoryMotion). Resource budget:
# at most this many samples per obstacle (1,000 s at 10 Hz; a CommonRoad
# recording of 20 s at 10 Hz has 200), and a trajectory file at most this big
# (10,000 rows of ~80 characters). The total over a scenario is bounded in
# pfs_drake.scenario (the samples are inlined into the run folder's
# scenario.yaml, which the scenario reader must read back).
MAX_TRAJECTORY_SAMPLES = 10_000
MAX_TRAJECTORY_FILE_BYTES = 1_000_000
TRAJECTORY_INTERPOLATIONS = ("cubic_hermite", "first_order_hold")


@dataclass
class ObstacleConfig:
    """A moving convex obstacle: constant acceleration and constant yaw rate
    (the paper's; `position` ... `acceleration_after`), or a tabulated
    trajectory with a lifetime (`trajectory` or `trajectory_file`); exactly
    one of the three describes its motion."""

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
    # One turn per second at most: a faster spin is a unit slip (deg/s).
    yaw_rate: float = setting(
        0.0, Range("rad/s", -2 * math.pi, 2 * math.pi), "constant (radians per second)"
    )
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
    # Samples [t (s), x (m), y (m), yaw (rad)]; values within 1e4 (a 10 km
    # square, an hour; the yaw is unwrapped, so it may exceed a turn). The
    # times, speeds and accelerations are checked by pfs_drake.scenario.
    trajectory: list[list[float]] = setting(
        list,
        Size(0, MAX_TRAJECTORY_SAMPLES, "samples"),
        "recorded motion: samples [t, x, y, yaw] (s, m, m, rad), strictly "
        "increasing t; the obstacle exists from the first sample's t up to the "
        "last's (empty: constant-acceleration motion)",
        items=(Size(4, 4, "values [t, x, y, yaw]"), Range("", -1e4, 1e4)),
    )
    trajectory_file: str | None = setting(
        None,
        Text(4096),
        "recorded motion from a CSV file with header t,x,y,yaw (s, m, m, rad), "
        "relative to the scenario file's folder; read when the scenario is "
        "loaded and then held as `trajectory` (null: none)",
    )
    trajectory_interpolation: str = setting(
        "cubic_hermite",
        Choice(TRAJECTORY_INTERPOLATIONS),
        "between samples: cubic Hermite (velocities by 3-point finite "
        "differences, C1) or first-order hold (piecewise linear)",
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
    # Longer than the longest sensor outage the fault studies bridge (the
    # 2 s dropouts and stalls of diagrams/campaigns/faults.yaml), so that a
    # track of an obstacle that is still there survives them unchanged; a
    # track of an obstacle that left is extrapolated for this long.
    track_timeout: float | None = setting(
        2.5,
        Range("s", 0.0, 3600.0, lo_open=True),
        "a track not measured for longer than this is dropped (the obstacle "
        "is then unknown until measured again; null: never dropped)",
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
    alarm_off_delay: float = setting(
        0.0,
        Range("s", 0.0, 60.0),
        "pfs: the alarming law is entered at once and left only after the "
        "alarm has been off this long (0: the paper's rule)",
    )
    alarm_off_distance: float = setting(
        0.0,
        Range("m", 0.0, 100.0),
        "pfs: an obstacle in the alarming set also stays in it while nearer "
        "than this, its alarm off or not (0: no distance condition)",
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


# Drake's own defaults, the ones this section does not restate.
_DRAKE_SIMULATOR = DrakeSimulatorConfig()


@dataclass
class SimulatorConfig:
    """The `simulator:` section: Drake's `SimulatorConfig`, field for field
    under Drake's names (`drake_config()` is the Drake object;
    `start_time` excepted: a run starts at t = 0, the obstacles' clock),
    and the run's end conditions."""

    integration_scheme: str = setting(
        _DRAKE_SIMULATOR.integration_scheme,
        Text(64),
        "one of Drake's GetIntegrationSchemes() (checked against them)",
    )
    # Steps end at every control tick anyway (see the case-study YAML).
    max_step_size: float = setting(
        _DRAKE_SIMULATOR.max_step_size,
        Range("s", 0.0, 1.0, lo_open=True),
        "the largest integrator step",
    )
    # Tighter than Drake's 1e-4: the alarm's switch times and the Lyapunov
    # checks read the trajectory to ~1e-6 (docs/results/integrator_accuracy.md).
    accuracy: float = setting(
        1e-6,
        Range("", 0.0, 1.0, lo_open=True, hi_open=True),
        "the error-controlled integrator's accuracy",
    )
    use_error_control: bool = setting(
        _DRAKE_SIMULATOR.use_error_control,
        Flag(),
        "error control where the scheme supports it (false: fixed steps)",
    )
    target_realtime_rate: float = setting(
        _DRAKE_SIMULATOR.target_realtime_rate,
        Range("", 0.0, 1000.0),
        "pace the run (1: real time; 0: flat out); --realtime-rate overrides",
    )
    # Drake's forced publish at every step would also add a row to every
    # log at every step: the logs are one row per control tick, so only
    # false is accepted (pfs_drake.scenario.check_scenario).
    publish_every_time_step: bool = setting(
        _DRAKE_SIMULATOR.publish_every_time_step,
        Flag(),
        "Drake's forced publish at every step (must stay false: logs are per tick)",
    )
    time_limit: float = setting(30.0, TIME, "the simulated time at most")
    arrival_tolerance_s: float = setting(
        0.02, Range("m", 0.0, 1.0, lo_open=True), "arrived: |s - s_f| below this"
    )
    arrival_tolerance_v: float = setting(
        0.02, Range("m/s", 0.0, 1.0, lo_open=True), "arrived: |v| below this"
    )

    def drake_config(self, realtime_rate: float | None = None) -> DrakeSimulatorConfig:
        """Drake's `SimulatorConfig` of this section, every field of Drake's
        copied by name; `realtime_rate` (if given) replaces
        `target_realtime_rate`."""
        config = DrakeSimulatorConfig()
        for field in DrakeSimulatorConfig.__fields__:
            if field.name != "start_time":
                setattr(config, field.name, getattr(self, field.name))
        if realtime_rate is not None:
            config.target_realtime_rate = realtime_rate
        return config


# {section: {old key: new key}}: keys renamed when `simulator:` took Drake's
# names. A file with the old spelling still loads, with a one-line notice.
RENAMED_KEYS = {
    SimulatorConfig: {"integrator": "integration_scheme", "max_step": "max_step_size"},
}


@dataclass
class VerifyConfig:
    """`pfs-drake verify`'s choices: its flags override them, and the output
    folder's scenario.yaml records the ones used, so that the folder repeats
    its checks (see `pfs_drake.verification.common.VerifyOptions`)."""

    map_time: float | None = setting(
        None,
        Range("s", 0.0, 3600.0),
        "the time of the frozen obstacle pose of the decrease maps (null: the "
        "alarming tick nearest the obstacle)",
    )
    chatter_rate: float = setting(
        5.0,
        Range("1/s", 0.0, 1000.0, lo_open=True),
        "more mode switches than this in any 1 s window is chattering",
    )
    stationary_duration: float = setting(
        40.0,
        Range("s", 0.0, 3600.0, lo_open=True),
        "the length of the stationary-obstacle runs",
    )
    strict: bool = setting(
        False,
        Flag(),
        "also fail when the derived decrease conditions do not cover every "
        "alarming state of the run",
    )


@dataclass
class Scenario:
    """One complete experiment."""

    name: str = setting("scenario", Text(200), "the scenario's name")
    description: str = setting("", Text(10_000), "free text")
    # Which controller `pfs-drake simulate` runs: `--controller` overrides it,
    # and the run folder's scenario.yaml records the one used, so that the
    # folder repeats its run. None (left out of a dump): pfs, and a campaign
    # spec's base keeps the digest it had before this field existed.
    controller_name: str | None = setting(
        None,
        Choice(CONTROLLER_NAMES),
        "the controller a run uses (null: pfs; simulate's --controller overrides it)",
    )
    path: PathConfig = setting(PathConfig, None, "the path")
    robot: RobotConfig = setting(RobotConfig, None, "the robot")
    plan: PlanConfig = setting(PlanConfig, None, "the off-line plan")
    obstacles: list[ObstacleConfig] = setting(
        list, Size(0, 64, "obstacles"), "the moving obstacles"
    )
    sensor: SensorConfig = setting(SensorConfig, None, "the obstacle sensor")
    estimator: EstimatorConfig = setting(
        EstimatorConfig, None, "the obstacles' motion model"
    )
    controller: ControllerConfig = setting(
        ControllerConfig, None, "the controller and the control loop"
    )
    st_planner: StPlannerConfig = setting(
        StPlannerConfig, None, "the s-t planner (controller st_planner)"
    )
    simulator: SimulatorConfig = setting(SimulatorConfig, None, "the simulation")
    # None (left out of a dump, as controller_name): verify's defaults.
    verify: VerifyConfig | None = setting(
        None,
        None,
        "pfs-drake verify's options (null: its defaults; its flags override them)",
    )
    # The seed of every random source of the diagram (sensor noise and drops),
    # applied with Diagram.SetRandomContext; None: `sensor.seed` (its old name).
    random_seed: int | None = setting(
        None, SEED, "the seed of every random source (null: sensor.seed)"
    )
    source: SourceConfig | None = setting(
        None, None, "an imported scene's origin (pfs-drake import; null: none)"
    )
    # None (left out of a dump, as verify): the path dynamics, so that the
    # files and digests of every existing scenario stay as they were.
    plant: PlantConfig | None = setting(
        None, None, "the simulated robot body (null: the path dynamics)"
    )


def plant_model(scenario: Scenario) -> str:
    """The scenario's `plant.model` ("path_dynamics" without a plant section)."""
    return "path_dynamics" if scenario.plant is None else scenario.plant.model


def effective_random_seed(scenario: Scenario) -> int:
    """The seed of the run's `SetRandomContext`: `random_seed`, or the older
    `sensor.seed` when `random_seed` is not given."""
    if scenario.random_seed is not None:
        return int(scenario.random_seed)
    return int(scenario.sensor.seed)


# {dotted pattern: envelope} of every scenario field (list elements as `[]`).
ENVELOPE = declared_envelope(Scenario)
