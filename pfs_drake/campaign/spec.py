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
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.yaml import yaml_dump_typed

# The fault specification lives with the configuration (verification.faults
# needs it too); FAULT_NAME is re-exported for the importers of this module.
from pfs_drake.campaign.registry import REGISTRY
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


@dataclass
class PathGenConfig:
    """Random paths: waypoints joined by equal segments with bounded turning."""

    length: list[float] = field(default_factory=lambda: [10.0, 20.0])  # range [m]
    segments: int = 4  # number of waypoint segments (waypoints: segments + 1)
    max_turn_deg: float = 30.0  # largest heading change at a waypoint [deg]


@dataclass
class FamilyConfig:
    """One scenario family and its parameter ranges ([lo, hi], drawn uniformly).

    Fields a family does not use are ignored (see `campaign.families`).
    """

    family: str = ""  # one of FAMILIES
    count: int = 0  # number of scenarios, > 0
    # Nominal plans, cycled over the family's scenarios: the time-optimal plan
    # stretched by each factor (1.0: time-optimal, 1.6: 60 % slack).
    nominal_stretch: list[float] = field(default_factory=lambda: [1.0])
    # "box" (random sides) | "polygon" (random convex polygon) | "mixed" (either,
    # drawn with equal probability per obstacle)
    shape: str = "box"
    size: list[float] = field(default_factory=lambda: [0.2, 0.5])  # side/diameter [m]
    polygon_vertices: list[int] = field(default_factory=lambda: [4, 8])  # range
    # Meeting time t_c on the nominal plan, as a fraction of its final time T.
    t_c_fraction: list[float] = field(default_factory=lambda: [0.3, 0.7])
    angle_deg: list[float] = field(default_factory=lambda: [45.0, 135.0])  # crossing
    speed: list[float] = field(default_factory=lambda: [0.3, 1.2])  # at t_c [m/s]
    acceleration: list[float] = field(default_factory=lambda: [-0.1, 0.1])  # [m/s^2]
    # slower_ahead: obstacle speed over the robot's mean nominal speed to t_c.
    speed_fraction: list[float] = field(default_factory=lambda: [0.2, 0.6])
    # near_miss: the crossing is shifted by this many seconds (random sign) ...
    time_offset: list[float] = field(default_factory=lambda: [1.0, 3.0])  # [s]
    # ... and redrawn until the nominal plan keeps at least this clearance [m].
    min_nominal_clearance: float = 0.3
    # Every family: the obstacle's position at its meeting time is moved off the
    # robot's nominal position by this distance along the path's normal there
    # (random side) [m]; [0, 0] (default): through it.
    offset: list[float] = field(default_factory=lambda: [0.0, 0.0])


@dataclass
class ReferenceConfig:
    """The optimal reference search over the s-t graph (`campaign.reference`)."""

    layer_dt: float = 0.05  # time layer [s], <= 0.05
    substeps: int = 5  # clearance checks per layer (between the layers)
    ds: float = 0.1  # arc-length cell of the search [m]
    dv: float = 0.2  # speed cell of the search [m/s]
    controls: int = 5  # inputs per layer, evenly spaced in [-U2, U1]
    occupancy_ds: float = 0.02  # arc-length grid of the distance table [m]


@dataclass
class CampaignSpec:
    """A whole campaign."""

    name: str = "campaign"
    description: str = ""
    seed: int = 0  # master seed: every scenario's seed derives from it
    controllers: list[str] = field(default_factory=lambda: ["nominal", "pfs"])
    base: Scenario = field(default_factory=Scenario)  # path and obstacles unused
    path: PathGenConfig = field(default_factory=PathGenConfig)
    families: list[FamilyConfig] = field(default_factory=list)
    reference: ReferenceConfig = field(default_factory=ReferenceConfig)
    # Faults: empty, one run per scenario x controller; else one per scenario x
    # fault x controller (results.csv column `fault`).
    faults: list[FaultConfig] = field(default_factory=list)
    # simulator.time_limit of each scenario: factor x its nominal T + margin [s].
    time_limit_factor: float = 2.0
    time_limit_margin: float = 5.0


def _range(value, where: str, positive=False, integer=False, lo_bound=None):
    if len(value) != 2:
        raise ValueError(f"{where} must be a range [lo, hi], got {value}")
    lo, hi = value
    if not (np.isfinite(lo) and np.isfinite(hi)):
        raise ValueError(f"{where} must be finite, got {value}")
    if lo > hi:
        raise ValueError(f"{where} is an empty range: lo {lo} > hi {hi}")
    if positive and lo <= 0:
        raise ValueError(f"{where} must be positive, got {value}")
    if lo_bound is not None and lo < lo_bound:
        raise ValueError(f"{where} must be >= {lo_bound}, got {value}")


# Scenarios per family: a million runs is days on a workstation; more is a typo.
MAX_COUNT = 1_000_000
# The random polygon's vertices are drawn on an ellipse and redrawn until no
# two are closer than a fifth of the mean angular gap: accepted with
# probability ~0.8^(n-1) (3.5 % at 16 vertices, 0.1 % at 32).
MAX_POLYGON_VERTICES = 16


def check_campaign(spec: CampaignSpec) -> None:
    """Every semantic check of a spec (ValueError naming the field)."""
    from pfs_drake.sim.diagram import CONTROLLERS

    if not spec.controllers:
        raise ValueError("controllers must list at least one controller")
    for i, name in enumerate(spec.controllers):
        if name not in CONTROLLERS:
            raise ValueError(
                f"controllers[{i}]: unknown controller {name!r}; registered: "
                f"{sorted(CONTROLLERS)}"
            )
    if len(set(spec.controllers)) != len(spec.controllers):
        raise ValueError(f"controllers has duplicates: {spec.controllers}")
    if not 0 <= spec.seed < 2**63:
        raise ValueError(f"seed must be in [0, 2**63), got {spec.seed}")
    _range(spec.path.length, "path.length", positive=True)
    if spec.path.length[1] > MAX_PATH_LENGTH:
        raise ValueError(
            f"path.length must be at most {MAX_PATH_LENGTH:g} m (a scenario's "
            f"limit), got {spec.path.length}"
        )
    if spec.path.segments < 1:
        raise ValueError(f"path.segments must be >= 1, got {spec.path.segments}")
    if not 0 <= spec.path.max_turn_deg < 90:
        raise ValueError(
            f"path.max_turn_deg must be in [0, 90), got {spec.path.max_turn_deg}"
        )
    if not spec.families:
        raise ValueError("families must list at least one family")
    for k, f in enumerate(spec.families):
        w = f"families[{k}]"
        if f.family not in FAMILIES:
            raise ValueError(
                f"{w}.family: unknown family {f.family!r}; one of {list(FAMILIES)}"
            )
        if f.count <= 0:
            raise ValueError(f"{w}.count must be > 0, got {f.count}")
        if f.count > MAX_COUNT:
            raise ValueError(f"{w}.count must be at most {MAX_COUNT}, got {f.count}")
        if not f.nominal_stretch or any(
            not np.isfinite(x) or x < 1.0 for x in f.nominal_stretch
        ):
            raise ValueError(
                f"{w}.nominal_stretch must list factors >= 1, got {f.nominal_stretch}"
            )
        if f.shape not in SHAPES:
            raise ValueError(
                f"{w}.shape must be one of {list(SHAPES)}, got {f.shape!r}"
            )
        _range(f.size, f"{w}.size", positive=True)
        _range(f.polygon_vertices, f"{w}.polygon_vertices", lo_bound=3)
        if f.polygon_vertices[1] > MAX_POLYGON_VERTICES:
            raise ValueError(
                f"{w}.polygon_vertices must be at most {MAX_POLYGON_VERTICES}, "
                f"got {f.polygon_vertices}"
            )
        _range(f.t_c_fraction, f"{w}.t_c_fraction", positive=True)
        if f.t_c_fraction[1] >= 1.0:
            raise ValueError(
                f"{w}.t_c_fraction must lie in (0, 1), got {f.t_c_fraction}"
            )
        _range(f.angle_deg, f"{w}.angle_deg", lo_bound=0.0)
        if f.angle_deg[1] > 180.0:
            raise ValueError(f"{w}.angle_deg must lie in [0, 180], got {f.angle_deg}")
        _range(f.speed, f"{w}.speed", lo_bound=0.0)
        _range(f.acceleration, f"{w}.acceleration")
        _range(f.speed_fraction, f"{w}.speed_fraction", positive=True)
        if f.speed_fraction[1] >= 1.0:
            raise ValueError(
                f"{w}.speed_fraction must lie in (0, 1) (slower), "
                f"got {f.speed_fraction}"
            )
        _range(f.time_offset, f"{w}.time_offset", positive=True)
        _range(f.offset, f"{w}.offset", lo_bound=0.0)
        if f.offset[1] > 10.0:
            raise ValueError(f"{w}.offset must lie in [0, 10] m, got {f.offset}")
        if not (np.isfinite(f.min_nominal_clearance) and f.min_nominal_clearance >= 0):
            raise ValueError(
                f"{w}.min_nominal_clearance must be >= 0, got {f.min_nominal_clearance}"
            )
    check_faults(spec.faults, spec.base.sensor.rate_hz)
    r = spec.reference
    if not 0 < r.layer_dt <= 0.05:
        raise ValueError(f"reference.layer_dt must be in (0, 0.05] s, got {r.layer_dt}")
    if r.substeps < 1:
        raise ValueError(f"reference.substeps must be >= 1, got {r.substeps}")
    if r.controls < 2:
        raise ValueError(f"reference.controls must be >= 2, got {r.controls}")
    for name in ("ds", "dv", "occupancy_ds"):
        if not (np.isfinite(getattr(r, name)) and getattr(r, name) > 0):
            raise ValueError(
                f"reference.{name} must be positive, got {getattr(r, name)}"
            )
    if not (np.isfinite(spec.time_limit_factor) and spec.time_limit_factor >= 1.0):
        raise ValueError(
            f"time_limit_factor must be >= 1, got {spec.time_limit_factor}"
        )
    if not (np.isfinite(spec.time_limit_margin) and spec.time_limit_margin >= 0):
        raise ValueError(
            f"time_limit_margin must be >= 0, got {spec.time_limit_margin}"
        )
    if spec.base.obstacles:
        raise ValueError("base.obstacles must be empty (the families add obstacles)")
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
    return load_typed_document(filename, CampaignSpec, check_campaign)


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
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def dump_scenario(scenario: Scenario) -> str:
    """A scenario as typed YAML text that `load_scenario` reads back exactly."""
    return yaml_dump_typed(scenario, schema=Scenario)


def replace(spec: CampaignSpec, **changes) -> CampaignSpec:
    """A copy of `spec` with fields changed (tests, benchmarks)."""
    return dataclasses.replace(copy.deepcopy(spec), **changes)
