"""A CommonRoad scenario file as a pfs-drake scenario (`pfs-drake import`).

`import_commonroad(xml, planning_problem, vehicle)` reads the file with
commonroad-io and returns an `ImportedScene`: the scenario document (a
plain dict, written as scenario.yaml), one trajectory table per recorded
obstacle (written as trajectories/<name>.csv, columns t, x, y, yaw) and a
report. Every rule of the mapping, in the order applied:

- frame: CommonRoad's, shifted so that the ego starts at the origin (the
  shift is in the description; map frames in UTM would leave the scenario's
  coordinate envelope); angles unchanged;
- time: t = 0 is the planning problem's initial time step k0, t = (k - k0) dt;
- path: the shortest route of commonroad-route-planner (fewest lane changes)
  from the start to the goal, its centre line cropped from the projection of
  the ego's start to the end point below, and fitted with waypoints
  (`geometry.fit_path`: the fit error is reported, above
  `geometry.FIT_BOUND` the import is refused);
- the path's end: the middle of the route's first passage through the goal
  region (goal states with a position or goal lanelets; the earliest such
  passage of the goal's states); a goal without a position ends where the
  initial speed (at least 1 m/s) carries the ego by the end of the goal's
  time interval;
- robot: `vehicle.robot_section` of the chosen parameter set; top speed 10 %
  above the fastest of the ego's initial speed, the goal's lowest speed and
  the recorded traffic's speeds (at least 5 m/s), at most the set's v_max;
- plan: v_start the ego's initial speed; v_goal 0, whatever speed the goal
  admits (reported): the project's arrival test is at rest, and its
  simulation holds the plan at the path's end, which needs a plan that
  ends at rest (a goal speed above 0 gave a scenario that loads but does
  not simulate); the nominal plan arrives as early as the goal
  admits: at the start of the goal's time interval when the time-optimal
  plan would be earlier and the plan runs from rest to rest (the project
  stretches a plan in time only then), else it is the time-optimal plan
  (reported as late when that ends after the interval);
- obstacles: every dynamic obstacle with a trajectory prediction (all
  types), its samples from k0 on (an obstacle with fewer than 2 is absent
  for the run: dropped and counted), its shape in its own frame (rectangle:
  its corners; circle: the 16-gon around it; polygon or shape group: the
  convex hull, which contains it); every static obstacle as a stationary
  one; the ego's duplicate (an obstacle at the ego's start position, within
  `DUPLICATE_DISTANCE` and `DUPLICATE_YAW`, at k0) removed; at most 64 (the
  schema's limit): beyond that the ones that stay furthest from the path are
  dropped and counted; environment and phantom obstacles are not obstacles
  of the ego's path (ignored);
- smoothing (`--smooth SAMPLES`, off by default): the recorded positions
  of each dynamic obstacle smoothed by `smoothing.smooth` before anything
  else checks them, the displacement reported per obstacle, an obstacle
  moved by more than `smoothing.MAX_DISPLACEMENT` refused;
- refused: set-based predictions and states with interval or shape values
  (uncertain positions): the project's obstacles are exact trajectories, and
  any conversion would invent one;
- simulator.time_limit: the end of the recording (the last sample of any
  obstacle; without a recording the end of the goal's time interval, at
  most `NO_RECORDING_SLACK` after the nominal arrival);
- controller: the case study's (diagrams/scenarios/kyriakopoulos1993.yaml)
  scaled to the vehicle: gains per unit mass (K_p, K_v, k_G x m / 60 kg),
  distances per unit body length (D, d_0, safety_distance x l / 0.52 m);
  the sensor samples at the recording's rate; the wheel-force allocation
  (logged only) is off;
- estimator: `scenes.traffic.estimator_section` (a road user's velocity
  prior, the recording's process noise).
- st_planner: the covering set's speed bound `obstacle_speed_max` (the
  fastest recorded obstacle speed, at least `MIN_TOP_SPEED`, x
  `TOP_SPEED_MARGIN`) and `scenes.traffic.TRACKS`.

Bad input raises `SceneError` (one line; the CLI exits 2): not CommonRoad
XML, no or an ambiguous planning problem (the IDs listed), no route, a
refused prediction, the extra not installed (the pip command named).
"""

from __future__ import annotations

import logging
import math
import os
import re
import xml.etree.ElementTree as ET

import numpy as np

from pfs_drake.scenes import geometry, smoothing
from pfs_drake.scenes.commonroad_export import file_sha256
from pfs_drake.scenes.scene_files import (  # noqa: F401 (re-exported)
    ImportedScene,
    ReadTimeout,
    SceneError,
    SceneReport,
    _quiet_libraries,
    load_imported,
    optimal_time,
    stripped,
    with_budget,
    write_scene,
)
from pfs_drake.scenes.traffic import (  # noqa: F401 (re-exported)
    COVER,
    TRACKS,
    TRAFFIC_VELOCITY_SIGMA,
    estimator_section,
)
from pfs_drake.scenes.vehicle import describe, robot_section, vehicle_parameters

PIP_COMMAND = "pip install -e '.[commonroad]'"
EXTRA_MODULES = ("commonroad", "commonroad_route_planner", "vehiclemodels")
# A CommonRoad file larger than this is refused before parsing [bytes]
# (the largest of the public repositories' scenes is ~3 MB).
MAX_XML_BYTES = 50_000_000
# commonroad-io's reader gets this long [s] (one of its own test files
# never returns); the largest public scenes read in a few seconds.
READ_BUDGET = 120.0
# The ego's duplicate: an obstacle this close to the ego's start [m] with
# this little heading difference [rad] at k0 (a car's half width; 20 deg).
DUPLICATE_DISTANCE = 1.0
DUPLICATE_YAW = math.radians(20.0)
# The schema's limit on obstacles (config.Scenario.obstacles).
MAX_OBSTACLES = 64
# The goal's region is found on the route sampled this finely [m].
GOAL_STEP = 0.1
# The shortest path worth a run [m] (scenario.MIN_PATH_LENGTH is 0.1 m).
MIN_PATH = 1.0
MAX_PATH = 1000.0  # scenario.MAX_PATH_LENGTH
MIN_TOP_SPEED = 5.0  # [m/s]
# The top speed is this much above the fastest speed of the scene, so that the
# initial speed lies inside the velocity band, not on its edge.
TOP_SPEED_MARGIN = 1.1
# A scene without a recording runs until the goal's time interval ends, at
# most this long after the nominal arrival [s] (arrival at rest ends it).
NO_RECORDING_SLACK = 60.0
# The case study's robot, which the controller is scaled from.
CASE_MASS, CASE_LENGTH = 60.0, 0.52  # [kg], [m]
CASE_GAINS = {"K_p": 80.0, "K_v": 20.0, "k_G": 50.0}
CASE_DISTANCES = {"D": 1.5, "d_0": 0.1, "safety_distance": 0.05}


def require_extra() -> None:
    """SceneError naming the pip command when the optional extra is missing."""
    import importlib

    for name in EXTRA_MODULES:
        try:
            importlib.import_module(name)
        except ImportError:
            raise SceneError(
                f"the CommonRoad import needs the optional extra (module {name!r} "
                f"is not installed): {PIP_COMMAND}"
            ) from None


def read_commonroad(filename: str):
    """(scenario, planning problem set) of a CommonRoad XML file; SceneError
    for a missing, oversized or non-CommonRoad file."""
    if not os.path.isfile(filename):
        raise SceneError(f"{filename}: no such file")
    size = os.path.getsize(filename)
    if size > MAX_XML_BYTES:
        raise SceneError(f"{filename}: {size} bytes, more than {MAX_XML_BYTES}")
    try:
        element = next(ET.iterparse(filename, events=("start",)))[1]
        root, version = element.tag, element.get("commonRoadVersion", "not given")
    except (ET.ParseError, StopIteration, UnicodeDecodeError) as e:
        raise SceneError(f"{filename}: not CommonRoad XML (not XML: {e})") from None
    if root != "commonRoad":
        raise SceneError(
            f"{filename}: not CommonRoad XML (root element <{root}>, expected "
            "<commonRoad>)"
        )
    require_extra()

    from commonroad.common.file_reader import CommonRoadFileReader

    try:
        return with_budget(CommonRoadFileReader(filename).open, READ_BUDGET)
    except ReadTimeout:
        raise SceneError(
            f"{filename}: commonroad-io did not read it within {READ_BUDGET:g} s"
        ) from None
    except Exception as e:  # commonroad-io raises many kinds on bad content
        message = " ".join(str(e).split())[:200]
        raise SceneError(
            f"{filename}: not a readable CommonRoad file (format {version}; "
            f"{type(e).__name__}: {message})"
        ) from None


def select_planning_problem(problems, wanted: int | None, filename: str):
    """The planning problem `wanted` (or the only one); SceneError listing
    the IDs when there is none, several without a choice, or no such ID."""
    ids = sorted(problems.planning_problem_dict)
    if not ids:
        raise SceneError(f"{filename}: no planning problem (the ego has no start)")
    if wanted is None:
        if len(ids) > 1:
            raise SceneError(
                f"{filename}: {len(ids)} planning problems (IDs "
                f"{', '.join(map(str, ids))}): choose one with --planning-problem ID"
            )
        wanted = ids[0]
    if wanted not in ids:
        raise SceneError(
            f"{filename}: --planning-problem {wanted} is not in the file (IDs "
            f"{', '.join(map(str, ids))})"
        )
    return wanted, problems.planning_problem_dict[wanted]


def _exact(value) -> bool:
    """A number or a 2-vector of numbers (not an Interval or a Shape)."""
    a = np.asarray(value, dtype=object)
    if a.shape not in ((), (2,)):
        return False
    return all(isinstance(v, (int, float, np.floating, np.integer)) for v in a.flat)


def check_states(states, where: str) -> None:
    """SceneError unless every state has an exact position and orientation."""
    for state in states:
        for name in ("position", "orientation"):
            value = getattr(state, name, None)
            if value is None or not _exact(value):
                kind = "missing" if value is None else type(value).__name__
                raise SceneError(
                    f"{where}: time step {state.time_step}: {name} is {kind}, not an "
                    "exact value (interval-valued or uncertain states are refused: "
                    "the project's obstacles follow exact trajectories)"
                )


def plan_route(scenario, problem, filename: str) -> np.ndarray:
    """The route's centre line (n, 2) [m] of commonroad-route-planner."""

    from commonroad_route_planner.reference_path_planner import ReferencePathPlanner
    from commonroad_route_planner.route_planner import RoutePlanner

    try:
        planner = RoutePlanner(
            scenario.lanelet_network, problem, logging_level=logging.CRITICAL
        )
        routes = planner.plan_routes()
        reference = ReferencePathPlanner(
            scenario.lanelet_network, problem, routes, logging_level=logging.CRITICAL
        ).plan_shortest_reference_path()
        line = np.asarray(reference.reference_path, dtype=float)
    except Exception as e:  # the planner raises bare exceptions of many kinds
        # Without the planner objects' addresses (a message per run otherwise).
        message = re.sub(r" at 0x[0-9a-fA-F]+", "", " ".join(str(e).split()))
        message = message[:200] or type(e).__name__
        raise SceneError(
            f"{filename}: no route from planning problem {problem.planning_problem_id}"
            f"'s start to its goal ({message})"
        ) from None
    if line.ndim != 2 or len(line) < 2 or geometry.arc_lengths(line)[-1] < MIN_PATH:
        raise SceneError(
            f"{filename}: no route: the route planner returned no centre line"
        )
    return line


def _goal_passage(region, route: np.ndarray, s0: float) -> float | None:
    """The middle [m] of the route's first passage through `region` (a
    CommonRoad shape) after arc length s0, or None."""
    total = geometry.arc_lengths(route)[-1]
    s = np.arange(s0, total, GOAL_STEP)
    inside = [bool(region.contains_point(geometry.point_at(route, x))) for x in s]
    if not any(inside):
        return None
    first = inside.index(True)
    last = first
    while last + 1 < len(inside) and inside[last + 1]:
        last += 1
    return float(0.5 * (s[first] + s[last]))


def goal_time_steps(problem, filename: str) -> tuple[int, int]:
    """(first, last) time step of the goal's first state; SceneError for a
    goal without states (as commonroad-io reads some 2018b files) or
    without a time."""
    pid = problem.planning_problem_id
    states = problem.goal.state_list
    if not states:
        raise SceneError(
            f"{filename}: planning problem {pid}'s goal has no state as "
            "commonroad-io reads it (no goal region, no time: nowhere to go)"
        )
    time = getattr(states[0], "time_step", None)
    low, high = getattr(time, "start", time), getattr(time, "end", time)
    if not (_exact(low) and _exact(high)):
        raise SceneError(
            f"{filename}: planning problem {pid}'s goal has no time interval "
            f"(time_step is {type(time).__name__})"
        )
    return int(low), int(high)


def path_end(problem, route, s0, dt, filename) -> tuple[float, str]:
    """(arc length of the path's end on the route [m], the rule used)."""
    goal, k0 = problem.goal, problem.initial_state.time_step
    ends = []
    for i, state in enumerate(goal.state_list):
        region = getattr(state, "position", None)
        if region is not None:
            s = _goal_passage(region, route, s0)
            if s is not None:
                ends.append(
                    (
                        s,
                        f"the middle of the route's passage through goal state "
                        f"{i}'s region",
                    )
                )
    if ends:
        return min(ends)
    if any(getattr(st, "position", None) is not None for st in goal.state_list):
        raise SceneError(
            f"{filename}: no route: the route from the start never enters the goal "
            "region"
        )
    v0 = max(float(problem.initial_state.velocity), 1.0)
    t_end = (goal_time_steps(problem, filename)[1] - k0) * dt
    total = geometry.arc_lengths(route)[-1]
    return min(s0 + v0 * t_end, total), (
        f"no goal position: {max(v0, 1.0):.2f} m/s x {t_end:g} s along the route"
    )


def footprint(shape) -> np.ndarray:
    """Convex counter-clockwise vertices [m] of a CommonRoad shape in the
    obstacle's own frame (see the module docstring)."""
    from commonroad.geometry.shape import Circle, Polygon, Rectangle, ShapeGroup

    if isinstance(shape, Rectangle):
        return geometry.rectangle_corners(
            shape.length, shape.width, shape.center, shape.orientation
        )
    if isinstance(shape, Circle):
        return geometry.circle_polygon(shape.radius, shape.center)
    if isinstance(shape, Polygon):
        return geometry.convex_hull(shape.vertices)
    if isinstance(shape, ShapeGroup):
        return geometry.convex_hull(np.vstack([footprint(s) for s in shape.shapes]))
    raise SceneError(f"obstacle shape {type(shape).__name__} is not supported")


def obstacle_samples(obstacle, k0: int, dt: float, origin) -> np.ndarray:
    """(n, 4) samples t [s], x, y [m], yaw [rad] (continuous) from k0 on."""
    states = [obstacle.initial_state] + list(obstacle.prediction.trajectory.state_list)
    rows = [
        (
            (s.time_step - k0) * dt,
            float(s.position[0]) - origin[0],
            float(s.position[1]) - origin[1],
            float(s.orientation),
        )
        for s in states
        if s.time_step >= k0
    ]
    table = np.asarray(sorted(rows), dtype=float).reshape(-1, 4)
    # Some files repeat the initial state as the trajectory's first state
    # (the velocity planner's DEU_GarchingCampus2D-3): one sample per time
    # step; two different poses at one time step are refused.
    same = np.flatnonzero(np.diff(table[:, 0]) == 0.0) if len(table) else []
    for k in same:
        if not np.allclose(table[k, 1:], table[k + 1, 1:], rtol=0.0, atol=1e-6):
            raise SceneError(
                f"dynamic obstacle {obstacle.obstacle_id}: two different states at "
                f"time step {round(table[k, 0] / dt) + k0}"
            )
    table = np.delete(table, np.asarray(same, dtype=int) + 1, axis=0)
    if len(table):
        table[0, 3] = geometry.wrap_angle(table[0, 3])
        table[:, 3] = np.unwrap(table[:, 3])
    return table


def _speed(obstacle, dt: float) -> float:
    """The fastest speed of a dynamic obstacle [m/s] (0 if none): of its
    velocity fields or, without them, of its positions' differences over dt [s]."""
    states = [obstacle.initial_state] + list(obstacle.prediction.trajectory.state_list)
    values = (getattr(s, "velocity", None) for s in states)
    speeds = [abs(float(v)) for v in values if _exact(v)]
    placed = [s for s in states if _exact(getattr(s, "position", None))]
    if not speeds and len(placed) > 1:
        xy, k = np.array([s.position for s in placed]), [s.time_step for s in placed]
        speeds = np.hypot(*np.diff(xy, axis=0).T) / (np.diff(k) * dt)
    return float(max(speeds, default=0.0))


def _is_duplicate(samples: np.ndarray, ego_yaw: float) -> bool:
    """An obstacle at the ego's start pose at t = 0 (the origin of the frame)."""
    if not len(samples) or abs(samples[0, 0]) > 1e-9:
        return False
    distance = math.hypot(samples[0, 1], samples[0, 2])
    turn = abs(geometry.wrap_angle(samples[0, 3] - ego_yaw))
    return distance <= DUPLICATE_DISTANCE and turn <= DUPLICATE_YAW


def _obstacle_name(obstacle) -> str:
    kind = getattr(obstacle.obstacle_type, "value", str(obstacle.obstacle_type))
    return f"{kind.replace(' ', '_')}_{obstacle.obstacle_id}"


def collect_obstacles(
    scenario, k0, dt, origin, ego_yaw, path_points, report, smooth_window=None
):
    """(obstacle entries of the document, {csv name: samples}, recording end
    [s]); counts the dropped ones in `report.dropped`; with `smooth_window`
    [samples] the positions are smoothed (`smooth_samples`)."""
    from commonroad.prediction.prediction import TrajectoryPrediction

    dropped: dict[str, int] = {}
    entries, tables, reach, end = [], {}, [], 0.0
    for obstacle in scenario.dynamic_obstacles:
        where = f"dynamic obstacle {obstacle.obstacle_id}"
        prediction = obstacle.prediction
        if prediction is not None and not isinstance(prediction, TrajectoryPrediction):
            raise SceneError(
                f"{where}: a {type(prediction).__name__} (set-based or "
                "occupancy-valued prediction) is refused: the project's obstacles "
                "follow recorded trajectories"
            )
        if prediction is None:
            dropped["without a trajectory"] = dropped.get("without a trajectory", 0) + 1
            continue
        check_states(
            [obstacle.initial_state] + list(prediction.trajectory.state_list), where
        )
        samples = obstacle_samples(obstacle, k0, dt, origin)
        if len(samples) < 2:
            dropped["gone before t = 0"] = dropped.get("gone before t = 0", 0) + 1
            continue
        if _is_duplicate(samples, ego_yaw):
            dropped["ego duplicate"] = dropped.get("ego duplicate", 0) + 1
            continue
        name = _obstacle_name(obstacle)
        if smooth_window is not None:
            samples = smooth_samples(samples, smooth_window, name, report)
        shape = footprint(obstacle.obstacle_shape)
        end = max(end, float(samples[-1, 0]))
        tables[name] = samples
        entries.append(
            {
                "name": name,
                "footprint": _rounded(shape),
                "trajectory_file": f"trajectories/{name}.csv",
                "trajectory_interpolation": "cubic_hermite",
            }
        )
        reach.append(_closest_approach(samples[:, 1:3], shape, path_points))
    for obstacle in scenario.static_obstacles:
        where = f"static obstacle {obstacle.obstacle_id}"
        check_states([obstacle.initial_state], where)
        state = obstacle.initial_state
        shape = footprint(obstacle.obstacle_shape)
        position = np.asarray(state.position, float) - origin
        entries.append(
            {
                "name": _obstacle_name(obstacle),
                "footprint": _rounded(shape),
                "position": _rounded(position),
                "yaw": geometry.wrap_angle(float(state.orientation)),
            }
        )
        reach.append(_closest_approach(position[None, :], shape, path_points))
    if len(entries) > MAX_OBSTACLES:
        keep = sorted(np.argsort(reach, kind="stable")[:MAX_OBSTACLES])
        far = len(entries) - MAX_OBSTACLES
        dropped[f"furthest from the path (over {MAX_OBSTACLES})"] = far
        kept = [entries[i] for i in keep]
        names = {e["name"] for e in kept}
        tables = {n: t for n, t in tables.items() if n in names}
        entries = kept
    report.dropped = dropped
    report.dynamic = sum("trajectory_file" in e for e in entries)
    report.static = len(entries) - report.dynamic
    return entries, tables, end


def smooth_samples(samples, window: int, name: str, report) -> np.ndarray:
    """`samples` with x, y smoothed (`smoothing.smooth`); the displacement
    [m] goes to `report.smoothed[name]`; SceneError above
    `smoothing.MAX_DISPLACEMENT`."""
    out = samples.copy()
    out[:, 1:3] = smoothing.smooth(samples[:, 0], samples[:, 1:3], window)
    moved = smoothing.displacement(samples[:, 1:3], out[:, 1:3])
    if moved > smoothing.MAX_DISPLACEMENT:
        raise SceneError(
            f"obstacle {name}: --smooth {window} moves a recorded position by "
            f"{moved:.3g} m, more than {smoothing.MAX_DISPLACEMENT:g} m (not jitter: "
            "the recording or the window is wrong for this motion)"
        )
    report.smoothed[name] = moved
    return out


def _closest_approach(centres, shape, path_points) -> float:
    """A lower bound on how close the obstacle comes to the path [m]: its
    centres' distance to the path less the footprint's radius."""
    radius = float(np.linalg.norm(shape, axis=1).max())
    step = max(1, len(centres) // 200)
    d = geometry.distances_to_polyline(centres[::step], path_points)
    return float(d.min()) - radius


def _rounded(array) -> list:
    """Nested lists of floats rounded to 0.1 mm (the YAML stays readable)."""
    return np.round(np.asarray(array, float), 4).tolist()


def _controller(mass: float, length: float, rate_hz: float) -> tuple[dict, dict]:
    """(controller, sensor) sections: the case study's scaled to the vehicle."""
    controller = {k: v * mass / CASE_MASS for k, v in CASE_GAINS.items()}
    controller |= {k: v * length / CASE_LENGTH for k, v in CASE_DISTANCES.items()}
    controller |= {"allocation_formulation": "none"}
    return {k: _round_sig(v) for k, v in controller.items()}, {"rate_hz": rate_hz}


def _round_sig(value):
    return float(f"{value:.6g}") if isinstance(value, float) else value


def import_commonroad(
    filename: str,
    planning_problem: int | None = None,
    vehicle: int = 2,
    smooth_window: int | None = None,
) -> ImportedScene:
    """Import a CommonRoad XML file (see the module docstring for every
    rule); `smooth_window` [samples, odd]: smooth the recorded positions
    (`pfs_drake.scenes.smoothing`; None, the default: as recorded);
    SceneError (one line) for bad input, before anything is written. The
    libraries' warnings and log records are silenced while it runs."""
    with _quiet_libraries():
        return _import(filename, planning_problem, vehicle, smooth_window)


def _import(filename, planning_problem, vehicle, smooth_window) -> ImportedScene:
    if vehicle not in (1, 2, 3):
        raise SceneError(f"--vehicle must be 1, 2 or 3, got {vehicle}")
    if smooth_window is not None:
        try:
            smooth_window = smoothing.check_window(smooth_window)
        except ValueError as e:
            raise SceneError(str(e)) from None
    scenario, problems = read_commonroad(filename)
    pid, problem = select_planning_problem(problems, planning_problem, filename)
    start = problem.initial_state
    check_states([start], f"planning problem {pid}'s initial state")
    dt = float(scenario.dt)
    k0 = int(start.time_step)
    goal_time_steps(problem, filename)  # a goal to go to, before the route
    origin = np.asarray(start.position, float)
    route = plan_route(scenario, problem, filename)
    s0, offset = geometry.project(route, origin)
    s1, end_rule = path_end(problem, route, s0, dt, filename)
    if s1 - s0 < MIN_PATH:
        raise SceneError(
            f"{filename}: no route: the goal is {s1 - s0:.3g} m ahead of the start "
            f"along the route, less than {MIN_PATH:g} m"
        )
    if s1 - s0 > MAX_PATH:
        raise SceneError(
            f"{filename}: the route from the start to the goal is {s1 - s0:.1f} m "
            f"long, more than the path's {MAX_PATH:g} m"
        )
    cropped = geometry.crop(route, s0, s1) - origin
    try:
        fit = geometry.fit_path(cropped)
    except ValueError as e:
        raise SceneError(f"{filename}: {e}") from None
    params = vehicle_parameters(vehicle)
    report = SceneReport(
        source=os.path.basename(filename),
        planning_problem=pid,
        vehicle="",
        smooth_window=smooth_window,
    )
    entries, tables, end = collect_obstacles(
        scenario,
        k0,
        dt,
        origin,
        float(start.orientation),
        cropped,
        report,
        smooth_window,
    )
    goal = problem.goal.state_list[0]
    velocity = getattr(goal, "velocity", None)
    v_start = max(float(start.velocity), 0.0)
    admitted = _lowest(velocity)  # the goal's speed, reported; the plan ends at rest
    v_goal = 0.0
    moving = (o for o in scenario.dynamic_obstacles if o.prediction is not None)
    traffic = max((_speed(o, dt) for o in moving), default=0.0)
    top = TOP_SPEED_MARGIN * max(v_start, admitted, traffic, MIN_TOP_SPEED)
    v_obs = _round_sig(TOP_SPEED_MARGIN * max(traffic, MIN_TOP_SPEED))
    top = min(top, float(params.longitudinal.v_max), 50.0)
    robot = robot_section(params, top)
    v_start, v_goal = min(v_start, robot["top_speed"]), min(v_goal, robot["top_speed"])
    first, last = goal_time_steps(problem, filename)
    t_first, t_last = (first - k0) * dt, (last - k0) * dt
    controller, sensor = _controller(robot["mass"], float(params.l), 1.0 / dt)
    document = {
        "name": f"{scenario.scenario_id}",
        "description": _description(scenario, filename, pid, origin, vehicle)
        + _smoothing_note(smooth_window, dt),
        "path": {"waypoints": _rounded(fit.waypoints), "end_curvature": "zero"},
        "robot": robot,
        "plan": {"v_start": v_start, "v_goal": v_goal},
        "obstacles": entries,
        "sensor": sensor,
        "estimator": estimator_section(tables.values(), dt),
        "controller": controller,
        "st_planner": {"ds": 0.5, "dv": 0.5, "obstacle_speed_max": v_obs, **TRACKS},
        "simulator": {"time_limit": 1.0},
        "random_seed": 0,
        # What `pfs-drake export` needs (pfs_drake/source_config.py); the
        # file is made relative to the output folder by `write_scene`.
        "source": {
            "format": "commonroad",
            "file": os.path.abspath(filename),
            "sha256": file_sha256(filename),
            "benchmark_id": str(scenario.scenario_id),
            "planning_problem": int(pid),
            "vehicle": int(vehicle),
            "time_step": dt,
            "initial_time_step": k0,
            "shift": [float(-origin[0]), float(-origin[1])],
        },
    }
    t_opt = optimal_time(document)
    nominal = "time-optimal"
    if t_opt > t_last:
        nominal += f", after the goal's interval ends at {t_last:.2f} s"
    stretched = t_opt < t_first and v_start == 0.0 and v_goal == 0.0
    if stretched:
        document["plan"]["nominal_final_time"] = _round_sig(float(t_first))
        nominal = f"arrives at {t_first:.2f} s, the start of the goal's time interval"
    elif t_opt < t_first:
        nominal += (
            f" (the goal admits arrival from {t_first:.2f} s, but the project "
            "stretches a plan in time only from rest to rest)"
        )
    arrival = document["plan"].get("nominal_final_time", t_opt)
    duration = end if tables else min(t_last, arrival + NO_RECORDING_SLACK)
    if not duration > 0.0:
        raise SceneError(
            f"{filename}: the recording and the goal's time interval end at t = 0"
        )
    document["simulator"]["time_limit"] = _round_sig(float(duration))
    if stretched:
        # The stretched plan, checked as written: with its time limit (the
        # placeholder refused a plan longer than 10 s, DEU_Muc-18_1_T-1).
        optimal_time(document)
    report.vehicle = describe(vehicle, robot)
    report.route_length_m = float(geometry.arc_lengths(route)[-1])
    report.path_length_m = fit.length
    report.fit_error_m = fit.error
    report.waypoint_spacing_m = fit.spacing
    report.start_offset_m = offset
    report.path_end = end_rule
    report.duration_s = float(duration)
    report.optimal_time_s = t_opt
    report.nominal = nominal
    report.v_start, report.v_goal = v_start, v_goal
    report.goal_speed = admitted
    return ImportedScene(document, tables, report)


def _lowest(value) -> float:
    """The lowest speed [m/s] a goal's velocity admits (an Interval's start,
    an exact value itself, 0 without one), at least 0."""
    if value is None:
        return 0.0
    low = getattr(value, "start", value)
    return max(float(low), 0.0) if _exact(low) else 0.0


def _description(scenario, filename, pid, origin, vehicle) -> str:
    author = getattr(scenario, "author", "") or ""
    source = getattr(scenario, "source", "") or ""
    return (
        f"Imported from CommonRoad {os.path.basename(filename)} (benchmark "
        f"{scenario.scenario_id}, source: {source or 'not given'}, author: "
        f"{author or 'not given'}), planning problem {pid}, vehicle parameter set "
        f"{vehicle}; frame: CommonRoad's shifted by ({-origin[0]:.4f}, "
        f"{-origin[1]:.4f}) m (the ego starts at the origin); t = 0 is the "
        "planning problem's initial time step."
    )


def _smoothing_note(window: int | None, dt: float) -> str:
    if window is None:
        return ""
    return (
        f" Recorded positions smoothed (--smooth {window}): a least-squares "
        f"polynomial of degree {smoothing.DEGREE} over {window} samples "
        f"({(window - 1) * dt:.2f} s) around each."
    )
