"""Scenario families: random paths, nominal plans and obstacles that meet them.

Every generated scenario is an ordinary `Scenario` (the campaign's base with a
generated path, nominal final time, obstacles, sensor seed and time limit),
drawn from a `numpy.random.Generator` seeded by `scenario_seed(master, family
index, k)`, so scenario k of a family does not depend on the other families,
the counts of the others or the worker that runs it.

Path: `segments` equal straight segments of total length L (drawn in
`path.length`), the heading turning at each waypoint by a uniform angle in
[-max_turn, max_turn], from the origin with a uniform initial heading; the
scenario's quintic spline interpolates the waypoints.

Nominal: the time-optimal plan stretched by a factor of `nominal_stretch`
(cycled over the family: scenario k uses factor k mod len), T = factor T_opt.

Obstacles (footprint: a box with sides drawn in `size`, or with `shape:
polygon` a random convex polygon of `polygon_vertices` vertices inscribed in
an ellipse with axes drawn in `size`; `shape: mixed` draws either, with equal
probability, per obstacle). Let t_c be drawn as a fraction of T
(`t_c_fraction`), s_c = s_n(t_c) and p_c = r(s_c), the robot's nominal
position then, with the path's heading theta_c:

* `crossing`: moves along a straight line at an angle in `angle_deg` to the
  path's direction at p_c (either side), with speed `speed` at t_c and
  constant acceleration `acceleration` along its line, and is at p_c at t_c:
  the nominal plan's footprint contains the obstacle's centre then, so the
  nominal plan collides by construction.
* `two_crossings`: two such obstacles, the first meeting at t_c drawn in the
  lower half of the `t_c_fraction` range, the second in the upper half.
* `head_on`: moves along the path's tangent at p_c towards the robot (speed
  `speed`, no acceleration) and is at p_c at t_c.
* `slower_ahead`: moves along the tangent at p_c in the robot's direction at
  a speed of `speed_fraction` times the robot's mean nominal speed s_c / t_c,
  starting ahead of it; the nominal plan catches up with it at t_c.
* `stationary`: at rest at p_c (no arrival is possible; the right outcome is
  to stop short of it without contact).
* `near_miss`: a crossing whose meeting time is shifted by a time drawn in
  `time_offset` (either sign), redrawn (up to 50 times) until the nominal
  plan keeps `min_nominal_clearance` from it: the right outcome is no
  slow-down.

With `offset` [lo, hi] (default [0, 0]: off), every obstacle's whole motion
is then moved by a distance drawn in it along the path's normal at its p_c
(either side): at t_c it is beside the robot's nominal position, not on it.

Any obstacle overlapping the robot's start footprint (or, for near_miss,
too close to the nominal plan) is redrawn from the same generator.

The families, their parameters and the construction of their obstacles are
declared once, in `campaign.registry`, which `campaign.falsify` searches
too; this module draws their parameters (`registry.DrawnValues`).
"""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass

import numpy as np

from pfs_drake.campaign.registry import (  # noqa: F401 (re-exported)
    MAX_POLYGON_DRAWS,
    NUMPY_TRIG,
    REGISTRY,
    DrawnValues,
    make_obstacles,
    random_footprint,
)
from pfs_drake.campaign.scenes import load_scene, scene_id
from pfs_drake.campaign.spec import CampaignSpec, FamilyConfig
from pfs_drake.offline.plan import OfflinePlan
from pfs_drake.prediction.occupancy import pose_footprints, signed_distance_pairs
from pfs_drake.scenario import (
    ObstacleConfig,
    Scenario,
    build_obstacles,
    check_budget,
    check_scenario,
    plan_offline,
)

# Conflict families: the nominal plan collides by construction.
CONFLICT_FAMILIES = tuple(name for name, f in REGISTRY.items() if f.conflict)
MAX_DRAWS = 50


class GeneratedScenarioError(ValueError):
    """A generated scenario that fails `check_scenario`; `over_budget`: the
    failure is the resource budget (`check_budget`), which the soak counts."""

    def __init__(self, message: str, over_budget: bool = False):
        super().__init__(message)
        self.over_budget = over_budget


@dataclass
class GeneratedScenario:
    """One generated scenario and its off-line plan.

    Attributes:
        scenario_id: "<family>-<k:03d>" (k counts within the family).
        index: position in the campaign's scenario list.
        family: the family name.
        seed: the scenario's seed (its generator's and its sensor's).
        nominal_stretch: T / T_opt of its nominal plan.
        scenario: the `Scenario` (nominal_final_time and time_limit set).
        offline: its `OfflinePlan` (planned once, shared by all controllers).
        nominal_clearance: the nominal plan's smallest signed distance to the
            true obstacles [m], on a 10 ms time grid.
        draws: how many obstacle draws it took (near_miss redraws).
        fault: the name of the spec fault put into it ("" for none).
    """

    scenario_id: str
    index: int
    family: str
    seed: int
    nominal_stretch: float
    scenario: Scenario
    offline: OfflinePlan
    nominal_clearance: float
    draws: int
    fault: str = ""


def scenario_seed(master: int, family_index: int, k: int) -> int:
    """The seed of scenario k of family `family_index` (a 31-bit integer, so it
    is also a valid sensor seed)."""
    state = np.random.SeedSequence([int(master), int(family_index), int(k)])
    return int(state.generate_state(1, dtype=np.uint32)[0] >> 1)


def scenario_list(spec: CampaignSpec) -> list[tuple[int, int, str]]:
    """[(family index, k, scenario_id)] in campaign order.

    With `spec.faults`, every scenario appears once per fault, the faults
    varying fastest (entry `index` has fault `index % len(faults)`, see
    `scenario_fault`) and its id suffixed with "+<fault name>": the
    scenario (path, obstacles, sensor seed) is the same for every fault."""
    out = []
    for fi, fam in enumerate(spec.families):
        for k in range(fam.count):
            out.append((fi, k, f"{fam.family}-{k:03d}" if _unique(spec, fi) else None))
    # Two entries of the same family name get an index suffix to stay unique.
    out = [
        (fi, k, sid if sid else f"{spec.families[fi].family}{fi}-{k:03d}")
        for fi, k, sid in out
    ]
    out += [(len(spec.families), k, scene_id(f)) for k, f in enumerate(spec.scenes)]
    if not spec.faults:
        return out
    return [(fi, k, f"{sid}+{f.name}") for fi, k, sid in out for f in spec.faults]


def scenario_count(spec: CampaignSpec) -> int:
    """len(scenario_list(spec)), without building the list."""
    plain = sum(f.count for f in spec.families) + len(spec.scenes)
    return plain * max(len(spec.faults), 1)


def entry_family(spec: CampaignSpec, fi: int) -> str:
    """The results.csv `family` of family index `fi` ("scene": a recorded
    scene, index len(spec.families))."""
    return spec.families[fi].family if fi < len(spec.families) else "scene"


def scenario_entry(spec: CampaignSpec, index: int) -> tuple[int, int, str]:
    """Entry `index` of `scenario_list(spec)`, computed from the counts
    without building the list (a task of a million-scenario campaign would
    otherwise spend a second on it). IndexError outside the campaign."""
    n_faults = max(len(spec.faults), 1)
    total = scenario_count(spec)
    if not 0 <= index < total:
        raise IndexError(f"scenario index {index} outside [0, {total})")
    plain, fault = divmod(index, n_faults)
    for fi, fam in enumerate(spec.families):
        if plain < fam.count:
            break
        plain -= fam.count
    else:  # past the families: a recorded scene (no faults)
        return len(spec.families), plain, scene_id(spec.scenes[plain])
    name = fam.family if _unique(spec, fi) else f"{fam.family}{fi}"
    sid = f"{name}-{plain:03d}"
    if spec.faults:
        sid = f"{sid}+{spec.faults[fault].name}"
    return fi, plain, sid


def scenario_fault(spec: CampaignSpec, index: int):
    """The `FaultConfig` of entry `index` of `scenario_list(spec)`, or None
    for a spec without faults."""
    if not spec.faults:
        return None
    return spec.faults[index % len(spec.faults)]


def fault_name(spec: CampaignSpec, index: int) -> str:
    """The results.csv `fault` of entry `index` ("" without faults)."""
    fault = scenario_fault(spec, index)
    return "" if fault is None else fault.name


def _unique(spec: CampaignSpec, fi: int) -> bool:
    name = spec.families[fi].family
    return sum(f.family == name for f in spec.families) == 1


def random_waypoints(rng: np.random.Generator, length, segments: int, max_turn_deg):
    """(segments + 1, 2) waypoints [m]: equal segments of total length drawn in
    `length` [m], heading turning by at most `max_turn_deg` at each waypoint."""
    L = rng.uniform(*length)
    heading = rng.uniform(-np.pi, np.pi)
    step = L / segments
    points = [np.zeros(2)]
    for i in range(segments):
        if i > 0:
            heading += np.deg2rad(rng.uniform(-max_turn_deg, max_turn_deg))
        points.append(points[-1] + step * np.array([np.cos(heading), np.sin(heading)]))
    return np.array(points)


def draw_obstacles(
    rng: np.random.Generator, fam: FamilyConfig, offline: OfflinePlan
) -> list[ObstacleConfig]:
    """One draw of the family's obstacles for the nominal plan of `offline`:
    the family's registered maker (`campaign.registry`) with its parameters
    drawn from `rng` (`DrawnValues`)."""
    return make_obstacles(fam, offline, DrawnValues(rng, fam))


def normal_at(theta: float) -> np.ndarray:
    """The path's left unit normal for heading `theta` [rad]."""
    return NUMPY_TRIG.normal(theta)


def plan_clearance(offline: OfflinePlan, obstacles, dt: float = 0.01):
    """(t [s], signed distance [m]) of the nominal plan's footprint to the
    nearest of `obstacles` ([(ObstacleMotion, ConvexPolygon)]) on a `dt` grid
    over [0, T]."""
    t = np.arange(0.0, offline.nominal.final_time + 0.5 * dt, dt)
    s = offline.nominal.s_n(t)
    x, y, theta = offline.path.pose_2d(s)
    robot = pose_footprints(offline.robot.footprint_polygon, x, y, theta)
    d = np.full(len(t), np.inf)
    k = np.arange(len(t))
    for motion, polygon in obstacles:
        pose = motion.pose_at(t)
        obstacle = pose_footprints(polygon, pose[:, 0], pose[:, 1], pose[:, 2])
        dj = signed_distance_pairs(robot, obstacle, k, k)
        d = np.minimum(d, np.where(motion.present_at(t), dj, np.inf))
    return t, d


def _start_distance(offline: OfflinePlan, obstacles) -> float:
    x, y, theta = offline.path.pose_2d(np.zeros(1))
    robot = pose_footprints(offline.robot.footprint_polygon, x, y, theta)
    zero = np.zeros(1, dtype=int)
    d = np.inf
    for motion, polygon in obstacles:
        pose = motion.pose_at(np.zeros(1))
        obstacle = pose_footprints(polygon, pose[:, 0], pose[:, 1], pose[:, 2])
        d = min(d, float(signed_distance_pairs(robot, obstacle, zero, zero)[0]))
    return d


def generate(spec: CampaignSpec, family_index: int, k: int, index: int, sid: str):
    """Scenario k of family `family_index` as a `GeneratedScenario`.

    With `spec.faults`, the fault of entry `index` (`scenario_fault`) is put
    into the scenario after the obstacle draw is accepted on the fault-free
    obstacles (so every fault gets the same draw); `nominal_clearance` is
    then against the faulted truth (an acceleration change moves it).

    Raises ValueError when the path cannot be planned, no valid obstacle
    draw is found or the scenario fails `check_scenario` (e.g. a time limit
    beyond the resource budget): the campaign records it as error rows."""
    if family_index == len(spec.families):  # a recorded scene (campaign.scenes)
        scenario, offline = load_scene(spec, k)
        _, d = plan_clearance(offline, build_obstacles(scenario))
        stretch = offline.nominal.final_time / offline.optimal.final_time
        seed = int(scenario.random_seed or 0)
        args = (sid, index, "scene", seed, stretch, scenario, offline)
        return GeneratedScenario(*args, float(d.min()), 1)
    fam = spec.families[family_index]
    seed = scenario_seed(spec.seed, family_index, k)
    rng = np.random.default_rng(seed)
    scenario = copy.deepcopy(spec.base)
    scenario.name = f"{spec.name}-{sid}"
    scenario.description = (
        f"Generated by campaign {spec.name!r}: family {fam.family}, scenario {k}, "
        f"seed {seed}."
    )
    waypoints = random_waypoints(
        rng, spec.path.length, spec.path.segments, spec.path.max_turn_deg
    )
    scenario.path.waypoints = waypoints.tolist()
    scenario.sensor.seed = seed
    stretch = float(fam.nominal_stretch[k % len(fam.nominal_stretch)])
    offline = plan_offline(scenario)
    if stretch > 1.0:
        T = stretch * offline.optimal.final_time
        scenario.plan.nominal_final_time = T
        offline = dataclasses.replace(offline, nominal=offline.optimal.stretched(T))
    T = offline.nominal.final_time
    scenario.simulator.time_limit = spec.time_limit_factor * T + spec.time_limit_margin
    robot_size = offline.robot.footprint_polygon.diameter
    for draw in range(1, MAX_DRAWS + 1):
        scenario.obstacles = draw_obstacles(rng, fam, offline)
        obstacles = build_obstacles(scenario)
        if _start_distance(offline, obstacles) < 0.5 * robot_size:
            continue
        _, d = plan_clearance(offline, obstacles)
        clearance = float(d.min())
        if fam.family == "near_miss" and clearance < fam.min_nominal_clearance:
            continue
        fault = scenario_fault(spec, index)
        if fault is not None:
            from pfs_drake.verification.faults import apply_fault_config

            scenario = apply_fault_config(scenario, fault, T)
            if fault.acceleration_change != 0:
                _, d = plan_clearance(offline, build_obstacles(scenario))
                clearance = float(d.min())
        # What `pfs-drake simulate` checks, so that a kept scenario file can
        # be rerun (e.g. the time limit against the resource budget).
        for check, over_budget in ((check_budget, True), (check_scenario, False)):
            try:
                check(scenario)
            except ValueError as e:
                raise GeneratedScenarioError(
                    f"{sid}: the generated scenario fails its checks: {e}",
                    over_budget=over_budget,
                ) from None
        return GeneratedScenario(
            sid,
            index,
            fam.family,
            seed,
            stretch,
            scenario,
            offline,
            clearance,
            draw,
            "" if fault is None else fault.name,
        )
    raise ValueError(
        f"{sid}: no valid obstacle draw in {MAX_DRAWS} tries (start overlap or, "
        f"for near_miss, nominal clearance < {fam.min_nominal_clearance} m)"
    )
