"""Tests for the friction-consistent band (pfs_drake.offline.friction_band).

Oracles: the friction-limit programs (`FrictionLimits`, SOCPs) evaluated at
the band's own edge states, the paper's actuator band, and the bang-bang
closed form on a straight path.
"""

import dataclasses
import math

import numpy as np
import pytest

from pfs_drake.model.contact import FrictionLimits
from pfs_drake.offline.band import SigmaSteps
from pfs_drake.scenario import PathConfig, load_scenario, plan_offline

CASE = "diagrams/scenarios/kyriakopoulos1993.yaml"
# The edge forces come from inverting the exact constant-force map; the
# friction limits are SOCP optima (Clarabel, ~1e-8 relative): 1e-6 N is above
# both and far below any physical resolution.
FORCE_TOL = 1e-6


def _scenario(grid_points: int, band_limits: str, **path):
    scenario = load_scenario(CASE)
    plan = dataclasses.replace(
        scenario.plan, grid_points=grid_points, band_limits=band_limits
    )
    scenario = dataclasses.replace(scenario, plan=plan)
    if path:
        scenario = dataclasses.replace(
            scenario,
            path=PathConfig(**path),
            plan=dataclasses.replace(plan, nominal_final_time=None),
        )
    return scenario


@pytest.fixture(scope="module")
def case_bands():
    friction = plan_offline(_scenario(80, "friction"))
    actuator = plan_offline(_scenario(80, "actuator"))
    return friction, actuator


def test_friction_band_edges_are_reachable(case_bands):
    friction, _ = case_bands
    program = FrictionLimits(friction.path, friction.robot)
    robot = friction.robot
    steps = SigmaSteps(friction.profile)
    for band_v in (friction.band.v_max, friction.optimal.v_grid):
        sigma = band_v**2
        force = steps.interval_force(sigma[:-1], sigma[1:])
        for i, u in enumerate(force):
            for j in (i, i + 1):
                lo, hi = program.limits(friction.profile.s[j], band_v[j])
                # Feasible: some wheel forces within friction hold the path.
                assert math.isfinite(lo) and math.isfinite(hi)
                lo, hi = max(lo, -robot.U2), min(hi, robot.U1)
                assert lo - FORCE_TOL <= u <= hi + FORCE_TOL, (i, j, lo, u, hi)


def test_friction_band_never_above_the_actuator_band(case_bands):
    friction, actuator = case_bands
    assert np.all(friction.band.v_max <= actuator.band.v_max + 1e-12)
    assert np.all(friction.band.v_min >= 0.0)
    assert friction.band.v_max_mode == "friction"
    # The actuators' U1 = 140 N is twice what friction gives (70.6 N): the
    # friction plan is slower.
    assert friction.optimal.final_time > actuator.optimal.final_time
    # The stretched nominal keeps the scenario's T.
    assert friction.nominal.final_time == pytest.approx(12.1753)


def test_straight_path_matches_bang_bang():
    scenario = _scenario(200, "friction", waypoints=[[0.0, 0.0], [12.0, 0.0]])
    offline = plan_offline(scenario)
    robot = offline.robot
    g = robot.gravity
    # On a flat straight path the friction cones give eta m g in total
    # (70.6 N) whatever the load transfer, as long as each wheel's eta F_i
    # stays below its actuator limit (35 N accelerating, 15 N braking).
    a_acc = min(robot.U1, robot.friction * robot.mass * g) / robot.mass
    a_brk = min(robot.U2, robot.friction * robot.mass * g) / robot.mass
    L = offline.path.length
    v_peak = math.sqrt(2 * L * a_acc * a_brk / (a_acc + a_brk))
    T = v_peak / a_acc + v_peak / a_brk
    # The switch point falls inside one grid interval, driven by one
    # intermediate constant force: O(h^2) relative time error, h = 6 cm.
    assert offline.optimal.final_time == pytest.approx(T, rel=1e-3)
    s = offline.profile.s
    np.testing.assert_allclose(
        offline.band.v_max, np.sqrt(2 * a_brk * (L - s)), rtol=1e-9, atol=1e-9
    )
