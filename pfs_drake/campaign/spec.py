"""Campaign specs: typed YAML (like scenarios) describing many generated scenarios.

(No `from __future__ import annotations`: pydrake's typed YAML loader reads the
dataclass field types at run time.)

A spec holds a base scenario (robot, gains, sensor, simulator: everything but
the path and the obstacles), the path generator, a list of families with
counts, a master seed, the controllers to compare (any name registered in
`pfs_drake.sim.diagram.CONTROLLERS`) and the settings of the optimal
reference. `load_campaign` checks it all before any work and raises
`ScenarioError` with one line naming the field.
"""

import copy
import dataclasses
import hashlib
from dataclasses import dataclass

from pydrake.common.yaml import yaml_dump_typed

# The fault specification lives with the configuration (verification.faults
# needs it too); FAULT_NAME is re-exported for the importers of this module.
from pfs_drake.campaign.registry import REGISTRY
from pfs_drake.declarations import (
    Choice,
    Interval,
    Range,
    Size,
    Text,
    declaration,
    setting,
)
from pfs_drake.envelope import _check_value, check_values
from pfs_drake.faults_config import (  # noqa: F401
    FAULT_NAME,
    FaultConfig,
    check_faults,
)
from pfs_drake.scenario import (
    MAX_PATH_LENGTH,
    Scenario,
    check_scenario,
    load_typed_document,
)

FAMILIES = tuple(REGISTRY)  # the registered families (`campaign.registry`)
SHAPES = ("box", "polygon", "mixed")


# Scenarios per family: a million runs is days on a workstation; more is a typo.
MAX_COUNT = 1_000_000
# The random polygon's vertices are drawn on an ellipse and redrawn until no
# two are closer than a fifth of the mean angular gap: accepted with
# probability ~0.8^(n-1) (3.5 % at 16 vertices, 0.1 % at 32).
MAX_POLYGON_VERTICES = 16
_POSITIVE_M = Range("m", 0.0, 100.0, lo_open=True)


@dataclass
class PathGenConfig:
    """Random paths: waypoints joined by equal segments with bounded turning."""

    length: list[float] = setting(
        lambda: [10.0, 20.0],
        Interval(Range("m", 0.0, MAX_PATH_LENGTH, lo_open=True)),
        "the path length, drawn uniformly",
    )
    segments: int = setting(
        4, Range("", 1, 100), "waypoint segments (waypoints: segments + 1)"
    )
    max_turn_deg: float = setting(
        30.0,
        Range("deg", 0.0, 90.0, hi_open=True),
        "the largest heading change at a waypoint",
    )


@dataclass
class FamilyConfig:
    """One scenario family and its parameter ranges ([lo, hi], drawn uniformly).

    Fields a family does not use are ignored (see `campaign.families`).
    """

    family: str = setting("", Choice(FAMILIES), "the family (campaign.registry)")
    count: int = setting(0, Range("", 1, MAX_COUNT), "number of scenarios")
    # Nominal plans, cycled over the family's scenarios: the time-optimal plan
    # stretched by each factor (1.0: time-optimal, 1.6: 60 % slack).
    nominal_stretch: list[float] = setting(
        lambda: [1.0],
        Size(1, 1000, "factors"),
        "the time-optimal plan stretched by each factor, cycled over the scenarios",
        items=(Range("", 1.0, 100.0),),
    )
    shape: str = setting(
        "box",
        Choice(SHAPES),
        "random sides, a random convex polygon, or either per obstacle",
    )
    size: list[float] = setting(
        lambda: [0.2, 0.5], Interval(_POSITIVE_M), "an obstacle's side or diameter"
    )
    polygon_vertices: list[int] = setting(
        lambda: [4, 8],
        Interval(Range("", 3, MAX_POLYGON_VERTICES)),
        "a random polygon's vertex count",
    )
    t_c_fraction: list[float] = setting(
        lambda: [0.3, 0.7],
        Interval(Range("", 0.0, 1.0, lo_open=True, hi_open=True)),
        "the meeting time t_c on the nominal plan, a fraction of its final time",
    )
    angle_deg: list[float] = setting(
        lambda: [45.0, 135.0],
        Interval(Range("deg", 0.0, 180.0)),
        "crossing: the angle to the path at the meeting point",
    )
    speed: list[float] = setting(
        lambda: [0.3, 1.2],
        Interval(Range("m/s", 0.0, 50.0)),
        "the obstacle's speed at t_c",
    )
    acceleration: list[float] = setting(
        lambda: [-0.1, 0.1],
        Interval(Range("m/s^2", -100.0, 100.0)),
        "the obstacle's acceleration along its line",
    )
    speed_fraction: list[float] = setting(
        lambda: [0.2, 0.6],
        Interval(Range("", 0.0, 1.0, lo_open=True, hi_open=True)),
        "slower_ahead: the obstacle's speed over the robot's mean nominal speed",
    )
    time_offset: list[float] = setting(
        lambda: [1.0, 3.0],
        Interval(Range("s", 0.0, 3600.0, lo_open=True)),
        "near_miss: the crossing's shift in time (random sign)",
    )
    min_nominal_clearance: float = setting(
        0.3,
        Range("m", 0.0, 100.0),
        "near_miss: redrawn until the nominal plan keeps this clearance",
    )
    offset: list[float] = setting(
        lambda: [0.0, 0.0],
        Interval(Range("m", 0.0, 10.0)),
        "every family: the meeting point moved off the path's normal by this "
        "(random side); [0, 0]: through it",
    )


@dataclass
class ReferenceConfig:
    """The optimal reference search over the s-t graph (`campaign.reference`)."""

    layer_dt: float = setting(
        0.05, Range("s", 0.0, 0.05, lo_open=True), "the search's time layer"
    )
    substeps: int = setting(
        5, Range("", 1, 1000), "clearance checks per layer (between the layers)"
    )
    ds: float = setting(0.1, _POSITIVE_M, "the search's arc-length cell")
    dv: float = setting(
        0.2, Range("m/s", 0.0, 50.0, lo_open=True), "the search's speed cell"
    )
    controls: int = setting(
        5, Range("", 2, 1000), "inputs per layer, evenly spaced in [-U2, U1]"
    )
    occupancy_ds: float = setting(
        0.02, _POSITIVE_M, "the arc-length grid of the distance table"
    )


@dataclass
class CampaignSpec:
    """A whole campaign."""

    name: str = setting("campaign", Text(200), "the campaign's name")
    description: str = setting("", Text(10_000), "free text")
    seed: int = setting(
        0,
        Range("", 0, 2**63 - 1),
        "the master seed: every scenario's seed derives from it",
    )
    controllers: list[str] = setting(
        lambda: ["nominal", "pfs"],
        Size(1, 64, "controllers"),
        "the controllers to compare (sim.diagram.CONTROLLERS)",
        items=(Text(64),),
    )
    base: Scenario = setting(
        Scenario, None, "the base scenario (its path and obstacles unused)"
    )
    path: PathGenConfig = setting(PathGenConfig, None, "the path generator")
    families: list[FamilyConfig] = setting(
        list, Size(0, 1000, "families"), "the families and their counts"
    )
    # Recorded scenes instead of families (campaign.scenes): each imported
    # on the fly by pfs-drake import's rules (vehicle 2, its only planning
    # problem); the base scenario is then unused.
    scenes: list[str] = setting(
        list,
        Size(0, 1000, "scenes"),
        "CommonRoad XML files or globs, relative to the spec's folder, instead "
        "of families (empty: families)",
        items=(Text(4096),),
    )
    reference: ReferenceConfig = setting(
        ReferenceConfig, None, "the optimal reference search"
    )
    # Faults: empty, one run per scenario x controller; else one per scenario x
    # fault x controller (results.csv column `fault`).
    faults: list[FaultConfig] = setting(
        list,
        Size(0, 100, "faults"),
        "faults put into every scenario (pfs_drake/faults_config.py); empty: none",
    )
    # simulator.time_limit of each scenario: factor x its nominal T + margin [s].
    time_limit_factor: float = setting(
        2.0, Range("", 1.0, 1e4), "each scenario's time limit: factor x T + margin"
    )
    time_limit_margin: float = setting(
        5.0, Range("s", 0.0, 3600.0), "each scenario's time limit: factor x T + margin"
    )


def check_campaign(spec: CampaignSpec) -> None:
    """Every semantic check of a spec (ValueError naming the field): each
    field against its declaration (the base scenario and the faults by their
    own checks), then the relations."""
    from pfs_drake.sim.diagram import CONTROLLERS

    for f in dataclasses.fields(spec):
        if f.name == "base":
            continue  # checked below, with check_scenario
        if f.name == "faults":
            # The list's size here; each fault's fields in check_faults.
            declaration(f).spec.check("faults", spec.faults)
            continue
        value = getattr(spec, f.name)
        if dataclasses.is_dataclass(value):
            check_values(value, f.name)
        else:
            _check_value(value, f.name, declaration(f))
    for i, name in enumerate(spec.controllers):
        if name not in CONTROLLERS:
            raise ValueError(
                f"controllers[{i}]: unknown controller {name!r}; registered: "
                f"{sorted(CONTROLLERS)}"
            )
    if len(set(spec.controllers)) != len(spec.controllers):
        raise ValueError(f"controllers has duplicates: {spec.controllers}")
    if bool(spec.families) == bool(spec.scenes):
        raise ValueError(
            "families and scenes: give one (generated families or recorded scenes)"
        )
    if spec.scenes:
        if spec.faults:
            raise ValueError("faults: not supported with scenes (recorded scenes)")
        return  # each scene brings its scenario: the base is not used
    check_faults(spec.faults, spec.base.sensor.rate_hz)
    if spec.base.obstacles:
        raise ValueError("base.obstacles must be empty (the families add obstacles)")
    if spec.base.controller_name is not None:
        raise ValueError(
            "base.controller_name must be unset (the campaign runs the spec's "
            "controllers)"
        )
    if spec.base.verify is not None:
        raise ValueError("base.verify must be unset (a campaign does not verify)")
    if spec.base.plan.nominal_final_time is not None:
        raise ValueError(
            "base.plan.nominal_final_time must be unset (families set the nominal "
            "from nominal_stretch)"
        )
    base = copy.deepcopy(spec.base)
    if not base.path.waypoints:
        base.path.waypoints = [[0.0, 0.0], [10.0, 0.0]]  # only to check the rest
    try:
        check_scenario(base)
    except ValueError as e:
        raise ValueError(f"base: {e}") from None


def load_campaign(filename: str) -> CampaignSpec:
    """Load and check a campaign spec (ScenarioError naming the field).

    The same path as scenarios: the file (`scenario_yaml.read_document`), the
    document against the schema (`envelope.check_document`, full dotted
    paths), the typed loader, then `check_campaign` (which checks the base
    scenario with `check_scenario`)."""
    spec = load_typed_document(filename, CampaignSpec, check_campaign)
    if spec.scenes:
        from pfs_drake.campaign.scenes import expand_scenes

        spec.scenes = expand_scenes(spec.scenes, filename)
    return spec


def spec_digest(spec: CampaignSpec) -> str:
    """A hash of what the scenarios and their rows depend on: the spec without
    its name, description and controller list (resume refuses a different
    digest; adding a controller and resuming runs only its rows)."""
    scenarios = dataclasses.replace(
        copy.deepcopy(spec), name="", description="", controllers=[]
    )
    text = yaml_dump_typed(scenarios, schema=CampaignSpec)
    if not spec.faults:
        # A spec without faults keeps the digest it had before `faults` existed
        # (its earlier outputs stay resumable).
        text = "".join(line for line in text.splitlines(True) if line != "faults: []\n")
    # Likewise a spec without scenes keeps its digest from before `scenes`.
    text = "".join(line for line in text.splitlines(True) if line != "scenes: []\n")
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def dump_scenario(scenario: Scenario) -> str:
    """A scenario as typed YAML text that `load_scenario` reads back exactly."""
    return yaml_dump_typed(scenario, schema=Scenario)


def replace(spec: CampaignSpec, **changes) -> CampaignSpec:
    """A copy of `spec` with fields changed (tests, benchmarks)."""
    return dataclasses.replace(copy.deepcopy(spec), **changes)
