"""Falsification (issue 14 item 6): search a family's declared obstacle
envelope for the scenario that comes closest to violating the specification

    phi = always (d >= safety_distance)

where d(t) is the true robot-obstacle distance (log column `d`, the smallest
signed distance over the obstacles) and safety_distance is d^0 of the
controller section. Its Signal Temporal Logic robustness over a run is

    rho(phi) = min_k (d(t_k) - safety_distance)                       [m]

(for `always` the robustness is the minimum of the predicate's over the
trace; negative means violated, and a run with contact has rho <=
-safety_distance). It is computed by `rtamt` (the field's standard STL
monitor) when installed, `pip install -e '.[falsify]'`, else by that closed
form; `robustness` says which, and the tests check that the two agree.

Search: scipy's `differential_evolution` (seeded, deterministic, no
polishing) minimises rho over the obstacle parameters of one family, each
inside the family's ranges of the campaign spec (its declared envelope; the
parameters and the obstacles they make are the family's declaration in
`campaign.registry`, the one the generator draws from):

* `crossing`, `near_miss`: t_c (as a fraction of T: with the path it
  fixes the meeting point p_c, hence the obstacle's position), the crossing
  angle and side and the speed at t_c (its velocity), the acceleration along
  the line, the obstacle's size (and for `near_miss` the time shift, either
  sign);
* `two_crossings`: those of two obstacles (t_c in the lower and upper halves
  of the range);
* `head_on`: t_c, speed, size; `slower_ahead`: t_c, speed fraction, size;
  `stationary`: t_c, size (these families have no acceleration: the
  generator gives them none).

Size: the two sides of a box, or the two axes of the ellipse a polygon's
vertices lie on (`size`); with `shape: polygon` the polygon's vertex count
(an integer in `polygon_vertices`, searched as such), rotation and angular
gaps, with `shape: mixed` also the choice box or polygon
(`polygon_footprint`: every proposal is a polygon the generator can draw).
Position off the path: with a declared `offset` range (`families`), its
distance and side. A range of one value is held at that value.

The obstacle's position and velocity at t = 0 follow from those exactly as
in `campaign.families` (at t_c the obstacle is at the robot's nominal
position, moved by the offset if any). The path, nominal plan, robot,
gains and sensor are those of scenario k of the family (`families.generate`).
A draw whose obstacle overlaps the robot at its start pose (the generator
redraws those) is infeasible and scores +1 m without a simulation.

Budget: at most `budget` simulations (the objective refuses further ones,
scoring +inf, once the budget is spent); the population is 5 x the number of
parameters, or fewer for small budgets.

The worst scenario found is an ordinary scenario file (`worst.yaml`) that
`pfs-drake simulate` reruns (same plan, same sensor seed: same rho), and the
optimal reference (`campaign.reference.optimal_reference`, perfect knowledge)
says whether any speed profile avoids contact in it (`unavoidable`) and its
earliest arrival `T_star`.
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass, field

import numpy as np

from pfs_drake.campaign import registry
from pfs_drake.campaign.registry import (  # noqa: F401 (re-exported)
    Parameter,
    VectorValues,
    make_obstacles,
    polygon_footprint,
)
from pfs_drake.scenario import ObstacleConfig

SEARCHABLE = tuple(registry.REGISTRY)  # every registered family
INFEASIBLE_SCORE = 1.0  # [m] robustness given to a draw overlapping the start


def robustness_closed_form(t, d, safety_distance: float) -> float:
    """rho(always (d >= safety_distance)) = min_k (d_k - safety_distance) [m]."""
    d = np.asarray(d, dtype=float)
    if d.size == 0:
        return math.inf
    return float(np.min(d - safety_distance))


def robustness_rtamt(t, d, safety_distance: float) -> float:
    """The same robustness by rtamt's discrete-time STL monitor (its value at
    the first sample, where `always` covers the whole trace)."""
    import rtamt

    spec = rtamt.StlDiscreteTimeSpecification()
    spec.declare_var("d", "float")
    spec.spec = f"always (d >= {float(safety_distance)!r})"
    spec.parse()
    # rtamt's discrete-time semantics index samples, not times: pass 0..n-1.
    samples = np.asarray(d, dtype=float).tolist()
    if len(samples) == 1:
        # rtamt 0.4.10 raises UnboundLocalError on a one-sample trace; a
        # repeated sample leaves the minimum, hence rho, unchanged.
        samples = samples * 2
    out = spec.evaluate({"time": list(range(len(samples))), "d": samples})
    return float(out[0][1])


def robustness(t, d, safety_distance: float) -> tuple[float, str]:
    """(rho [m], "rtamt" or "closed_form"): rtamt when it is installed."""
    try:
        import rtamt  # noqa: F401
    except ImportError:
        return robustness_closed_form(t, d, safety_distance), "closed_form"
    return robustness_rtamt(t, d, safety_distance), "rtamt"


def parameters(fam) -> list[Parameter]:
    """The searched parameters of family config `fam` (see the module doc):
    its registered parameters (`campaign.registry`), in their declared order."""
    if fam.family not in registry.REGISTRY:
        raise ValueError(
            f"family: {fam.family!r} cannot be searched; one of {SEARCHABLE}"
        )
    return registry.parameters(fam)


def obstacles_of(fam, offline, x) -> list[ObstacleConfig]:
    """The obstacles of family `fam` for parameter vector `x` (in the order of
    `parameters(fam)`) on the nominal plan of `offline`: the family's
    registered maker reading `x` (`VectorValues`)."""
    parameters(fam)  # an unregistered family: the search's own error
    return make_obstacles(fam, offline, VectorValues(fam, x))


@dataclass
class FalsifyResult:
    """The outcome of `falsify`.

    Attributes:
        controller, family, budget: as requested; evaluations: simulations run.
        parameters: [Parameter]; best_x: the worst parameters found.
        robustness: rho of the worst run [m] (< 0: the specification is
            violated; <= -safety_distance: contact); method: "rtamt" or
            "closed_form".
        min_distance: its smallest true distance [m]; collided: d < 0 once.
        scenario: the worst `Scenario` (an ordinary scenario file).
        unavoidable, T_star, reference_arrived: the optimal reference on it.
        history: [(evaluation, rho)] of every simulation, in order.
        wall_time_s: the search's wall time [s].
        worst_columns, worst_log: the worst run's log.csv columns and rows
            (for its figures: `pfs-drake falsify` draws its s-t graph).
    """

    controller: str
    family: str
    budget: int
    evaluations: int
    parameters: list
    best_x: list
    robustness: float
    method: str
    min_distance: float
    collided: bool
    scenario: object
    unavoidable: bool | None
    T_star: float
    reference_arrived: bool | None
    history: list = field(default_factory=list)
    wall_time_s: float = 0.0
    worst_columns: list = field(default_factory=list)
    worst_log: object = None

    def summary(self) -> dict:
        """JSON-ready summary (falsify.json)."""
        return {
            "controller": self.controller,
            "family": self.family,
            "budget": self.budget,
            "evaluations": self.evaluations,
            "specification": "always (d >= safety_distance)",
            "robustness_m": self.robustness,
            "robustness_method": self.method,
            "violated": self.robustness < 0,
            "collided": self.collided,
            "min_distance_m": self.min_distance,
            "avoidable": None if self.unavoidable is None else not self.unavoidable,
            "unavoidable": self.unavoidable,
            "T_star_s": None if not np.isfinite(self.T_star) else self.T_star,
            "reference_arrived": self.reference_arrived,
            "worst_parameters": {
                p.name: {"value": float(v), "unit": p.unit, "range": [p.lo, p.hi]}
                for p, v in zip(self.parameters, self.best_x)
            },
            "wall_time_s": self.wall_time_s,
        }


def falsify(
    spec,
    controller: str,
    budget: int,
    *,
    family: str | None = None,
    scenario_index: int = 0,
    seed: int | None = None,
    log=None,
) -> FalsifyResult:
    """Search the envelope of `family` (default: the spec's first family) of
    campaign `spec` for the smallest robustness of `controller`, with at most
    `budget` simulations; `seed` (default the spec's) seeds the optimiser."""
    from scipy.optimize import differential_evolution

    from pfs_drake.campaign.families import generate, scenario_entry, scenario_list
    from pfs_drake.campaign.memory import release_systems
    from pfs_drake.campaign.reference import scenario_reference
    from pfs_drake.prediction.distance import polygon_distance
    from pfs_drake.scenario import build_obstacle_polygon
    from pfs_drake.sim.diagram import CONTROLLERS
    from pfs_drake.sim.simulate import simulate

    if controller not in CONTROLLERS:
        raise ValueError(
            f"--controller: unknown {controller!r}; one of {sorted(CONTROLLERS)}"
        )
    if budget < 1:
        raise ValueError(f"--budget must be >= 1, got {budget}")
    names = [f.family for f in spec.families]
    if family is None:
        family = names[0]
    if family not in names:
        raise ValueError(f"--family: {family!r} is not in the spec's families {names}")
    fi = names.index(family)
    fam = spec.families[fi]
    if not 0 <= scenario_index < fam.count:
        raise ValueError(
            f"--scenario: must be in [0, {fam.count}) (the family's count), got "
            f"{scenario_index}"
        )
    params = parameters(fam)
    index = next(
        i
        for i, (f, k, _) in enumerate(scenario_list(spec))
        if f == fi and k == scenario_index
    )
    sid = scenario_entry(spec, index)[2]
    g = generate(spec, fi, scenario_index, index, sid)
    base, offline = g.scenario, g.offline
    d0 = base.controller.safety_distance
    start_pose = offline.robot.footprint_polygon.posed(
        float(offline.path.theta(0.0)), offline.path.position(0.0)[:2]
    )

    def scenario_of(x):
        sc = copy.deepcopy(base)
        sc.obstacles = obstacles_of(fam, offline, x)
        sc.name = f"falsify-{controller}-{family}"
        sc.description = (
            f"Worst case found by pfs-drake falsify for controller {controller} in "
            f"family {family} (scenario {scenario_index} of campaign {spec.name!r})."
        )
        return sc

    def overlaps_start(sc) -> bool:
        for j, o in enumerate(sc.obstacles):
            poly = build_obstacle_polygon(o, f"obstacles[{j}]").posed(o.yaw, o.position)
            if polygon_distance(start_pose, poly).signed_distance <= 0.0:
                return True
        return False

    history, best = [], {"rho": math.inf, "x": None, "run": None}
    method_used = ["closed_form"]
    start = time.perf_counter()

    def objective(x):
        if len(history) >= budget:
            return math.inf  # budget spent: no more simulations
        sc = scenario_of(x)
        if overlaps_start(sc):
            return INFEASIBLE_SCORE
        run = simulate(sc, controller=controller, offline=offline)
        # pydrake keeps every diagram of Python systems alive (`memory`):
        # without this a budget-500 search in one process grew past 8 GB.
        # The result keeps its own log, which is all that is read later.
        release_systems(run.diagram)
        rho, method = robustness(run.column("t"), run.column("d"), d0)
        method_used[0] = method
        history.append((len(history) + 1, rho))
        if rho < best["rho"]:
            best.update(rho=rho, x=np.array(x, dtype=float), run=run)
        if log:
            log(
                f"falsify: {len(history)}/{budget} rho = {rho:+.4f} m "
                f"(best {best['rho']:+.4f} m)"
            )
        return rho

    # A range of one value (lo == hi) is that value, not a search dimension.
    free = [i for i, q in enumerate(params) if q.hi > q.lo]
    fixed = np.array([q.lo for q in params], dtype=float)

    def full(z):
        x = fixed.copy()
        x[free] = z
        return x

    dim = len(free)
    if dim == 0:
        raise ValueError(
            f"families[{fi}]: every searched range is a single value: nothing to search"
        )
    # Population 5 x dim (scipy's popsize multiplier 5), fewer for small budgets;
    # generations as many as the budget allows (the last one cut short by the
    # budget: its trials past the budget score +inf and replace nothing).
    popsize = max(1, min(5, budget // (2 * dim)))
    maxiter = max(0, math.ceil(budget / (popsize * dim)) - 1)
    differential_evolution(
        lambda z: objective(full(z)),
        [(params[i].lo, params[i].hi) for i in free],
        integrality=[params[i].integer for i in free],
        seed=spec.seed if seed is None else seed,
        popsize=popsize,
        maxiter=maxiter,
        polish=False,
        init="latinhypercube",
        updating="deferred",
        tol=0.0,
        atol=0.0,
    )
    if best["x"] is None:
        raise ValueError(
            "every draw overlapped the robot's start pose: no run to report"
        )
    worst = scenario_of(best["x"])
    d = best["run"].column("d")
    unavoidable = T_star = arrived = None
    ref = scenario_reference(worst, offline, spec.reference)
    unavoidable, T_star, arrived = bool(ref.unavoidable), ref.T_star, bool(ref.arrived)
    return FalsifyResult(
        controller=controller,
        family=family,
        budget=budget,
        evaluations=len(history),
        parameters=params,
        best_x=best["x"].tolist(),
        robustness=float(best["rho"]),
        method=method_used[0],
        min_distance=float(np.min(d)),
        collided=bool(np.min(d) < 0.0),
        scenario=worst,
        unavoidable=unavoidable,
        T_star=float(T_star) if T_star is not None else math.nan,
        reference_arrived=arrived,
        history=history,
        wall_time_s=time.perf_counter() - start,
        worst_columns=list(best["run"].columns),
        worst_log=best["run"].log,
    )
